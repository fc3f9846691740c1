//! The offline simulator: one finger's controller against the simulated plant, period by period,
//! through the same `ValveBank` and `PressureInputs` traits a hardware backend implements.

use serde::Serialize;

use crate::config::{Config, ControllerKind, FingerConfig};
use crate::control::finger_controller::{FingerController, Override};
use crate::control::valve_learning::LearnedValves;
use crate::interface::{CycleTime, PressureInputs, ValveBank};
use crate::sim::plant::{FingerPlant, PlantTime, SimHand};
use crate::sim::scenario::Scenario;
use crate::units::{pa_to_kpa, rad_to_deg};

/// What a simulation runs: a configuration, one of its fingers, a law, a supply and a seed.
#[derive(Debug, Clone, Copy)]
pub struct Setup<'a> {
    pub config: &'a Config,
    pub finger: &'a FingerConfig,
    pub law: ControllerKind,
    pub supply_kpa: f64,
    pub seed: u64,
}

/// One control period, as written to the CSV. The first nine columns are a contract; further ones
/// are only ever added.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Row {
    pub t_s: f64,
    pub theta_ref_deg: f64,
    pub theta_deg: f64,
    pub theta_est_deg: f64,
    pub p_ref_kpa: f64,
    pub p_kpa: f64,
    pub p_meas_kpa: f64,
    /// The valve commands.
    pub k1: u8,
    pub k2: u8,
    /// The valves' physical states (after their delay and minimum pulse).
    pub k1_open: u8,
    pub k2_open: u8,
    /// The shaped angle plan the reference follows.
    pub theta_plan_deg: f64,
    /// ESO pressure estimate z1.
    pub z1_kpa: f64,
    /// ESO disturbance estimate z2.
    pub z2_kpa_per_s: f64,
    /// Adaptive robust gain Ê.
    pub e_hat_kpa_per_s: f64,
    /// 0 none, 1 invalid measurement, 2 over-pressure.
    pub safety: u8,
    /// The diagnosis's estimate of the leak: orifice conductance over K1's (empty until known).
    pub leak_ratio: f64,
    /// The fault bits the diagnosis finds this period (`fault` of the IPC protocol; the simulator
    /// reports them and runs on).
    pub faults: u32,
}

/// Totals of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSummary {
    pub periods: u64,
    pub openings_k1: u64,
    pub openings_k2: u64,
    /// What the controller believed of its valves at the end (None for the hysteresis law).
    pub valves_known: Option<LearnedValves>,
}

/// Runs `scenario` and hands every period's row to `sink`.
pub fn run(setup: &Setup<'_>, scenario: &Scenario, mut sink: impl FnMut(&Row)) -> RunSummary {
    let period = setup.config.period_s();
    let plant_params = setup.config.plant_params(setup.finger, setup.supply_kpa);
    let time = PlantTime::Lockstep { period_s: period };
    let mut hand = SimHand::new(vec![FingerPlant::new(plant_params, setup.seed)], time);
    let mut controller: FingerController = setup.finger.controller(period, setup.law, setup.supply_kpa);
    for (at_s, event) in scenario.plant_events(plant_params.valves.inlet.conductance) {
        hand.schedule(at_s, 0, event);
    }
    let periods = (scenario.duration_s / period).round() as u64;
    let mut measured = [0.0];
    for k in 0..periods {
        let t = k as f64 * period;
        let setpoint_deg = scenario.angle_deg_at(t);
        controller.set_setpoint(setpoint_deg.to_radians(), t);
        // The simulated backend cannot fail: a wrong channel count is a programming error here.
        let time = CycleTime { now_ns: (t * 1e9).round() as u64, elapsed_s: period };
        hand.read(&time, &mut measured).expect("one pressure channel per simulated finger");
        let out = controller.step(measured[0]);
        hand.write(&[out.command]).expect("one valve pair per simulated finger");
        let plant = hand.finger(0);
        let (k1_open, k2_open) = plant.valves_open();
        sink(&Row {
            t_s: t,
            theta_ref_deg: setpoint_deg,
            theta_deg: rad_to_deg(plant.angle()),
            theta_est_deg: rad_to_deg(out.estimated_angle),
            p_ref_kpa: pa_to_kpa(out.reference.pressure),
            p_kpa: pa_to_kpa(plant.pressure_pa()),
            p_meas_kpa: pa_to_kpa(measured[0]),
            k1: out.command.k1().into(),
            k2: out.command.k2().into(),
            k1_open: k1_open.into(),
            k2_open: k2_open.into(),
            theta_plan_deg: rad_to_deg(out.reference.plan_angle),
            z1_kpa: pa_to_kpa(out.law.z1),
            z2_kpa_per_s: pa_to_kpa(out.law.z2),
            e_hat_kpa_per_s: pa_to_kpa(out.law.e_hat),
            safety: match out.safety {
                Override::None => 0,
                Override::InvalidMeasurement => 1,
                Override::OverPressure => 2,
            },
            leak_ratio: out.diagnosis.leak_ratio,
            faults: out.diagnosis.faults.bits(),
        });
    }
    let realiser = controller.realiser();
    RunSummary {
        periods,
        openings_k1: realiser.openings_k1(),
        openings_k2: realiser.openings_k2(),
        valves_known: controller.valves_known(),
    }
}

/// Runs `scenario` and keeps every row.
pub fn run_collect(setup: &Setup<'_>, scenario: &Scenario) -> (Vec<Row>, RunSummary) {
    let mut rows = Vec::with_capacity((scenario.duration_s / setup.config.period_s()) as usize + 1);
    let summary = run(setup, scenario, |row| rows.push(*row));
    (rows, summary)
}
