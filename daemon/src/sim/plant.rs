//! The simulated plant: valves with delay and minimum on-time, the chamber's energy equation, leaks,
//! the finger's second-order bending and the pressure sensor. It implements the same `ValveBank`
//! and `PressureInputs` traits as the hardware drivers, and is deterministic for a given seed.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::interface::{Backend, EmergencyStop, HardwareError, PressureInputs, ValveBank, ValveCommand};
use crate::model::angle_map::AngleMap;
use crate::model::chamber::Chamber;
use crate::model::finger::{FingerDynamics, FingerState};
use crate::model::leak::Leaks;
use crate::model::sensor::SensorModel;
use crate::model::valve_actuator::ValveActuator;
use crate::model::valve_flow::ValvePair;
use crate::units::ATMOSPHERE_PA;

/// The physical truth of one simulated finger.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FingerPlantParams {
    pub chamber: Chamber,
    pub valves: ValvePair,
    pub valve_delay_s: f64,
    pub valve_min_on_s: f64,
    pub dynamics: FingerDynamics,
    pub map: AngleMap,
    pub sensor: SensorModel,
    /// Integration step, s.
    pub step_s: f64,
}

/// One simulated finger.
#[derive(Clone, Debug)]
pub struct FingerPlant {
    params: FingerPlantParams,
    k1: ValveActuator,
    k2: ValveActuator,
    leaks: Leaks,
    bending: FingerState,
    pressure_pa: f64,
    rng: ChaCha8Rng,
}

impl FingerPlant {
    /// A vented finger at rest.
    pub fn new(params: FingerPlantParams, seed: u64) -> Self {
        Self {
            params,
            k1: ValveActuator::new(params.valve_delay_s, params.valve_min_on_s),
            k2: ValveActuator::new(params.valve_delay_s, params.valve_min_on_s),
            leaks: Leaks::default(),
            bending: FingerState::default(),
            pressure_pa: 0.0,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// True chamber gauge pressure, Pa.
    pub fn pressure_pa(&self) -> f64 {
        self.pressure_pa
    }

    /// True bending angle, rad.
    pub fn angle(&self) -> f64 {
        self.bending.angle
    }

    /// Whether K1 and K2 were open during the last integration step.
    pub fn valves_open(&self) -> (bool, bool) {
        (self.k1.was_open(), self.k2.was_open())
    }

    /// Opens a further leak (leaks add up).
    pub fn add_leak(&mut self, leak: Leaks) {
        self.leaks.orifice_conductance += leak.orifice_conductance;
        self.leaks.mass_flow += leak.mass_flow;
    }

    fn command(&mut self, now_s: f64, command: ValveCommand) {
        self.k1.command(now_s, command.k1());
        self.k2.command(now_s, command.k2());
    }

    fn sense(&mut self) -> f64 {
        let noise: f64 = StandardNormal.sample(&mut self.rng);
        self.params.sensor.read(self.pressure_pa, noise)
    }

    /// Integrates from `start_s` over `duration_s` in whole steps of about `step_s`.
    fn advance(&mut self, start_s: f64, duration_s: f64) {
        let steps = (duration_s / self.params.step_s).round().max(1.0) as u64;
        let dt = duration_s / steps as f64;
        for i in 0..steps {
            self.integrate(start_s + i as f64 * dt, dt);
        }
    }

    /// One step from `now_s` over `dt` (explicit Euler on the pressure, which cannot pass the
    /// supply nor fall below atmosphere).
    fn integrate(&mut self, now_s: f64, dt: f64) {
        let p = self.pressure_pa;
        let valves = &self.params.valves;
        let mut flow = 0.0;
        if self.k1.is_open(now_s) {
            flow += valves.inlet_flow(p);
        }
        if self.k2.is_open(now_s) {
            flow += valves.outlet_flow(p);
        }
        flow -= self.leaks.outflow(p, valves.outlet.critical_ratio, valves.temperature_k);
        let rate = self.params.chamber.pressure_rate(p, p + ATMOSPHERE_PA, flow);
        self.pressure_pa = (p + rate * dt).clamp(0.0, valves.supply_pa.max(p));
        let static_angle = self.params.map.angle(self.pressure_pa);
        self.params.dynamics.step(&mut self.bending, static_angle, dt);
    }
}

/// A simulated hand: its fingers and the plant's clock.
#[derive(Clone, Debug)]
pub struct SimHand {
    fingers: Vec<FingerPlant>,
    now_s: f64,
    /// Raised by the emergency stop: the valves vent from the moment it acted (the simulated time
    /// of the next advance) until the loop writes again.
    stopped: Arc<AtomicBool>,
}

/// The simulated hand's emergency stop: its valves vent until the loop writes them again.
struct SimEmergencyStop(Arc<AtomicBool>);

impl EmergencyStop for SimEmergencyStop {
    fn stop_valves(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl SimHand {
    pub fn new(fingers: Vec<FingerPlant>) -> Self {
        Self { fingers, now_s: 0.0, stopped: Arc::new(AtomicBool::new(false)) }
    }

    pub fn finger(&self, index: usize) -> &FingerPlant {
        &self.fingers[index]
    }

    pub fn finger_mut(&mut self, index: usize) -> &mut FingerPlant {
        &mut self.fingers[index]
    }

    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// Advances the plant by `duration_s`, each finger in whole steps of its own.
    pub fn advance(&mut self, duration_s: f64) {
        // A plain load every period; the read-modify-write only once the stop has acted.
        if self.stopped.load(Ordering::Relaxed) && self.stopped.swap(false, Ordering::Relaxed) {
            // Stopped while the loop stood still: the valves vented since, until the loop writes.
            for finger in &mut self.fingers {
                finger.command(self.now_s, ValveCommand::Vent);
            }
        }
        for finger in &mut self.fingers {
            finger.advance(self.now_s, duration_s);
        }
        self.now_s += duration_s;
    }
}

impl ValveBank for SimHand {
    fn write(&mut self, commands: &[ValveCommand]) -> Result<(), HardwareError> {
        if commands.len() != self.fingers.len() {
            return Err(HardwareError::WrongCount { count: commands.len(), fingers: self.fingers.len() });
        }
        let now = self.now_s;
        for (finger, &command) in self.fingers.iter_mut().zip(commands) {
            finger.command(now, command);
        }
        Ok(())
    }
}

impl PressureInputs for SimHand {
    fn read(&mut self, gauge_pa: &mut [f64]) -> Result<(), HardwareError> {
        if gauge_pa.len() != self.fingers.len() {
            return Err(HardwareError::WrongCount { count: gauge_pa.len(), fingers: self.fingers.len() });
        }
        for (finger, out) in self.fingers.iter_mut().zip(gauge_pa) {
            *out = finger.sense();
        }
        Ok(())
    }
}

impl Backend for SimHand {
    fn emergency_stop(&self) -> Arc<dyn EmergencyStop> {
        Arc::new(SimEmergencyStop(Arc::clone(&self.stopped)))
    }

    /// A simulated hand has nothing to let go: no time passes for it outside the loop.
    fn deactivate(self, _vent: std::time::Duration) {}

    fn elapse(&mut self, elapsed_s: f64) {
        self.advance(elapsed_s);
    }

    fn true_angle(&self, finger: usize) -> f64 {
        self.finger(finger).angle()
    }
}
