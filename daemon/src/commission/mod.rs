//! `fingerd commission`: identifies one finger's valves and chamber on the configuration's backend
//! (the simulated plant, or the real valves and sensor with the daemon stopped) and writes a copy of
//! the configuration with that finger's model set to what it found.
//!
//! - [`procedure`]: the experiment, period by period (vent, full fills and vents with holds, pulses
//!   of growing length), never above its ceiling.
//! - [`analysis`]: the fits.
//! - [`config_edit`]: the configuration copy, comments and layout kept.

pub mod analysis;
pub mod config_edit;
pub mod procedure;

use serde::Serialize;

use crate::config::{Config, FingerConfig};
use crate::interface::ValveCommand;
use crate::interface::{CycleTime, PressureInputs, ValveBank};
use crate::units::{AIR_GAS_CONSTANT, kpa_to_pa, ml_to_m3};
use analysis::FlowFit;
use procedure::{Experiment, Plan, Record, Step, Valve};

/// The longest pulse tried for the minimum useful pulse, s.
const LONGEST_PULSE_S: f64 = 5e-3;

/// What commissioning found, in the configuration's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Identified {
    /// K1's ISO 6358 conductance (over the configured volume), m³/(s·Pa).
    pub valve_conductance: f64,
    pub valve_critical_ratio: f64,
    /// K2's.
    pub vent_valve_conductance: f64,
    pub vent_valve_critical_ratio: f64,
    /// Closing delay (the delay the controller predicts with), ms.
    pub valve_delay_ms: f64,
    /// Opening delay, ms: longer than the closing one when the coil's pick-up time exceeds it.
    pub valve_opening_delay_ms: f64,
    /// The shortest pulse that moved air (the larger of K1's and K2's), ms.
    pub valve_min_on_ms: f64,
    /// The chamber and dead volume used to turn C/V into C (the configuration's), mL.
    pub volume_ml: f64,
    /// The leak as an orifice conductance, m³/(s·Pa), and as a fraction of K2's.
    pub leak_conductance: f64,
    pub leak_ratio: f64,
    pub noise_kpa: f64,
    /// Plant (or wall-clock) time the experiment took, s.
    pub duration_s: f64,
}

/// Why commissioning could not finish.
#[derive(Debug, thiserror::Error)]
pub enum CommissionError {
    #[error(transparent)]
    Experiment(#[from] procedure::ExperimentError),
    #[error("the hardware configuration: {0}")]
    Wiring(#[from] crate::assemble::WiringError),
    #[error("the hardware failed: {0}")]
    Hardware(#[from] crate::hw::error::HwError),
    #[error("the hardware failed: {0}")]
    Access(#[from] crate::interface::HardwareError),
    #[error("{0}: the record does not determine it (a valve that moves no air, or a sensor that does not move?)")]
    Unidentified(&'static str),
}

/// The experiment for `finger` at `supply_kpa` and a loop period: everything relative to the
/// finger's ceiling, the lower of its pressure limit and the supply, with a guard at 95 % of it
/// that openings of K1 keep below (anticipated by twice the configured valve delay at first, and
/// by what they overshoot after) and a floor at 5 % that pulses of K2 keep above.
pub fn plan(finger: &FingerConfig, supply_kpa: f64, period_s: f64) -> Plan {
    let ceiling_pa = kpa_to_pa(finger.limits.max_pressure_kpa.min(supply_kpa));
    let lead_periods = (2.0 * finger.model.valve_delay_ms * 1e-3 / period_s).max(1.0);
    let periods = |s: f64| (s / period_s).round().max(1.0) as u32;
    let (top, middle, low) = (0.85 * ceiling_pa, 0.4 * ceiling_pa, 0.15 * ceiling_pa);
    let restart = [0.6 * middle, 1.6 * middle];
    let mut steps = vec![Step::Vent { periods: periods(0.4) }];
    for _ in 0..3 {
        steps.extend([
            Step::Open { valve: Valve::Fill, until_pa: top, max_periods: periods(2.0) },
            Step::Hold { periods: periods(0.3) },
            Step::Open { valve: Valve::Vent, until_pa: low, max_periods: periods(3.0) },
            Step::Hold { periods: periods(0.1) },
            Step::Vent { periods: periods(0.4) },
        ]);
    }
    let longest = periods(LONGEST_PULSE_S);
    for valve in [Valve::Fill, Valve::Vent] {
        for _ in 0..2 {
            // Start the pulses of K1 below the middle and those of K2 above it, so both have room.
            let start = restart[valve as usize];
            steps.extend([
                Step::Open { valve: Valve::Fill, until_pa: start, max_periods: periods(2.0) },
                Step::Hold { periods: periods(0.05) },
            ]);
            for length in 1..=longest {
                steps.extend([Step::Pulse { valve, periods: length }, Step::Hold { periods: periods(0.03) }]);
            }
            steps.push(Step::Vent { periods: periods(0.4) });
        }
    }
    Plan {
        steps,
        ceiling_pa,
        guard_pa: 0.95 * ceiling_pa,
        floor_pa: 0.05 * ceiling_pa,
        restart_pa: restart,
        lead_periods,
        restart_periods: (periods(3.0), periods(0.05)),
    }
}

/// Runs the experiment on finger `index` of a hand (the other fingers vented), one period per
/// `pace` call, which waits for the next period on hardware (a simulated plant in lockstep
/// advances by a period at each read).
pub fn run<B: ValveBank + PressureInputs>(
    hand: &mut B,
    fingers: usize,
    index: usize,
    plan: Plan,
    period_s: f64,
    mut pace: impl FnMut(&mut B),
) -> Result<Record, CommissionError> {
    let mut experiment = Experiment::new(plan, period_s);
    let mut measured = vec![0.0; fingers];
    let mut commands = vec![ValveCommand::Vent; fingers];
    let period_ns = (period_s * 1e9).round() as u64;
    let mut cycle = 0;
    let outcome = loop {
        let time = CycleTime { now_ns: cycle * period_ns, elapsed_s: period_s };
        cycle += 1;
        if let Err(e) = hand.read(&time, &mut measured) {
            break Err(CommissionError::from(e));
        }
        match experiment.step(measured[index]) {
            Ok(Some(command)) => commands[index] = command,
            Ok(None) => break Ok(()),
            Err(e) => break Err(e.into()),
        }
        if let Err(e) = hand.write(&commands) {
            break Err(CommissionError::from(e));
        }
        pace(hand);
    };
    commands.fill(ValveCommand::Vent);
    let vented = hand.write(&commands);
    outcome?;
    vented?;
    Ok(experiment.into_record())
}

/// What the record says, with the finger's model for what pressure cannot tell (the volume, k, T).
pub fn identify(record: &Record, finger: &FingerConfig, supply_kpa: f64) -> Result<Identified, CommissionError> {
    let m = &finger.model;
    let (supply_pa, temperature) = (kpa_to_pa(supply_kpa), m.gas_temperature_k);
    let noise = analysis::noise(record);
    let first_vent = analysis::fit_flow(record, Valve::Vent, supply_pa, temperature, None)
        .ok_or(CommissionError::Unidentified("K2's flow"))?;
    let leak = analysis::fit_leak(record, first_vent.critical_ratio, supply_pa, temperature);
    let with_leak = Some((leak, first_vent.critical_ratio));
    let fill = analysis::fit_flow(record, Valve::Fill, supply_pa, temperature, with_leak)
        .ok_or(CommissionError::Unidentified("K1's flow"))?;
    let vent = analysis::fit_flow(record, Valve::Vent, supply_pa, temperature, with_leak).unwrap_or(first_vent);
    let (fill_open, fill_close) = analysis::delays(record, Valve::Fill, &fill, supply_pa, temperature);
    let (vent_open, vent_close) = analysis::delays(record, Valve::Vent, &vent, supply_pa, temperature);
    let both = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => Some(0.5 * (a + b)),
        (a, b) => a.or(b),
    };
    // A vent ends where its flow has slowed to little, which makes its end a poor clock: K1's
    // closing (at the top of a fill) gives the delay, K2's only when K1's is missing.
    let opening = both(fill_open, vent_open).filter(|d| *d >= 0.0);
    let closing = fill_close
        .or(vent_close)
        .filter(|d| *d >= 0.0)
        .or(opening)
        .ok_or(CommissionError::Unidentified("the valve delay"))?;
    // The valve cannot close later than it opens unless the coil's pick-up time delays the opening.
    let opening = opening.unwrap_or(closing).max(closing);
    let pulse = |valve, fit: &FlowFit| analysis::min_pulse(record, valve, fit, supply_pa, temperature, noise);
    let min_on_periods = pulse(Valve::Fill, &fill)
        .into_iter()
        .chain(pulse(Valve::Vent, &vent))
        .max()
        .ok_or(CommissionError::Unidentified("the minimum useful pulse"))?;
    // gain = k·R·T·C/V
    let volume = ml_to_m3(m.volume_ml);
    let k_r_t = m.polytropic_k * AIR_GAS_CONSTANT * temperature;
    let conductance = |fit: &FlowFit| fit.gain * volume / k_r_t;
    let leak_conductance = leak.gain * volume / k_r_t;
    Ok(Identified {
        valve_conductance: conductance(&fill),
        valve_critical_ratio: fill.critical_ratio,
        vent_valve_conductance: conductance(&vent),
        vent_valve_critical_ratio: vent.critical_ratio,
        valve_delay_ms: closing * 1e3,
        valve_opening_delay_ms: opening * 1e3,
        valve_min_on_ms: f64::from(min_on_periods) * record.period_s * 1e3,
        volume_ml: m.volume_ml,
        leak_conductance,
        leak_ratio: leak_conductance / conductance(&vent),
        noise_kpa: noise * 1e-3,
        duration_s: record.measured_pa.len() as f64 * record.period_s,
    })
}

/// Commissions finger `finger` of `config` on its simulated plant with noise seed `seed`.
pub fn commission_simulated(config: &Config, finger: &FingerConfig, seed: u64) -> Result<Identified, CommissionError> {
    use crate::sim::plant::{FingerPlant, PlantTime, SimHand};
    let supply = config.supply.pressure_kpa;
    let period = config.period_s();
    let plant = FingerPlant::new(config.plant_params(finger, supply), seed);
    let mut hand = SimHand::new(vec![plant], PlantTime::Lockstep { period_s: period });
    let record = run(&mut hand, 1, 0, plan(finger, supply, period), period, |_| {})?;
    identify(&record, finger, supply)
}

/// Commissions finger `finger` of `config` on the real valves and sensor (the daemon stopped), one
/// period of the loop's rate at a time; the other fingers are held vented.
pub fn commission_hardware(config: &Config, finger: &FingerConfig) -> Result<Identified, CommissionError> {
    let mut hand = crate::hw::hardware_hand::HardwareHand::open(&config.hand_spec()?)?;
    let index = config.fingers.iter().position(|f| f.name == finger.name).unwrap_or(0);
    let supply = config.supply.pressure_kpa;
    let period = config.period_s();
    let tick = std::time::Duration::from_secs_f64(period);
    let mut next = std::time::Instant::now() + tick;
    let record = run(&mut hand, config.fingers.len(), index, plan(finger, supply, period), period, |_| {
        std::thread::sleep(next.saturating_duration_since(std::time::Instant::now()));
        next += tick;
    })?;
    identify(&record, finger, supply)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> Config {
        Config::parse(crate::config::SIM_CONFIG, "config/sim.toml").unwrap()
    }

    #[test]
    fn finds_the_nominal_plant() {
        let mut config = config();
        if let Ok(n) = std::env::var("NOISE") {
            config.plant.sensor_noise_kpa = n.parse().unwrap();
        }
        let found = commission_simulated(&config, &config.fingers[0], 1).unwrap();
        eprintln!("{found:?}");
        assert!((found.valve_conductance / 1e-10 - 1.0).abs() < 0.1, "{found:?}");
        assert!((found.valve_critical_ratio - 0.3).abs() < 0.08, "{found:?}");
        assert!((found.valve_delay_ms - 1.0).abs() < 0.3, "{found:?}");
        assert!((found.valve_min_on_ms - 1.0).abs() < 0.3, "{found:?}");
        assert!(found.duration_s < 30.0, "{found:?}");
    }

    #[test]
    fn commissions_at_every_supply_and_writes_a_configuration_that_is_taken() {
        for supply_kpa in [380.0, 600.0, 1000.0] {
            let mut config = config();
            config.supply.pressure_kpa = supply_kpa;
            let finger = &config.fingers[0];
            let found = commission_simulated(&config, finger, 1).unwrap_or_else(|e| panic!("{supply_kpa} kPa: {e}"));
            assert!((found.valve_conductance / 1e-10 - 1.0).abs() < 0.1, "{supply_kpa} kPa: {found:?}");
            assert!((found.valve_min_on_ms - 1.0).abs() < 0.3, "{supply_kpa} kPa: {found:?}");
            let text = config_edit::with_model(crate::config::SIM_CONFIG, "sim.toml", &finger.name, &found).unwrap();
            Config::parse(&text, "commissioned.toml").unwrap_or_else(|e| panic!("{supply_kpa} kPa: {e}"));
        }
    }
}
