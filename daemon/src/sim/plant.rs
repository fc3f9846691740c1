//! The simulated plant: valves with delay and minimum on-time, the chamber's energy equation, leaks,
//! the finger's second-order bending and the pressure sensor, and the faults they can suffer
//! (stuck valves, a lost supply, a stuck or offset sensor), scheduled in plant time. It implements
//! the same `ValveBank` and `PressureInputs` traits as the hardware drivers, and is deterministic
//! for a given seed. Its time passes when it is read: by one loop period per read in lockstep,
//! whenever the loop wakes, or by the time the loop measured since its last cycle (`PlantTime`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::interface::{Backend, CycleTime, EmergencyStop, HardwareError, PressureInputs, ValveBank, ValveCommand};
use crate::model::angle_map::AngleMap;
use crate::model::chamber::Chamber;
use crate::model::finger::{FingerDynamics, FingerState};
use crate::model::leak::Leaks;
use crate::model::sensor::SensorModel;
use crate::model::valve_actuator::ValveActuator;
use crate::model::valve_flow::ValvePair;
use crate::rt::truth::Truth;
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

/// A fault a simulated finger can suffer; it lasts to the end of the run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlantFault {
    /// K1 stays open (`true`) or closed (`false`) whatever it is commanded.
    K1Stuck(bool),
    K2Stuck(bool),
    /// The supply falls to this gauge pressure, Pa (0: gone).
    SupplyLoss {
        to_pa: f64,
    },
    /// The sensor keeps its last reading.
    SensorStuck,
    /// The sensor reads this much high (Pa; negative: low), on top of any earlier offset.
    SensorOffset {
        offset_pa: f64,
    },
}

/// What can happen to a simulated finger at a chosen time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlantEvent {
    /// A further leak opens.
    Leak(Leaks),
    Fault(PlantFault),
}

/// One simulated finger.
#[derive(Clone, Debug)]
pub struct FingerPlant {
    params: FingerPlantParams,
    k1: ValveActuator,
    k2: ValveActuator,
    /// A stuck valve's position, whatever it is commanded.
    k1_stuck: Option<bool>,
    k2_stuck: Option<bool>,
    leaks: Leaks,
    bending: FingerState,
    pressure_pa: f64,
    sensor_offset_pa: f64,
    /// The reading a stuck sensor keeps.
    sensor_stuck_at: Option<f64>,
    last_reading_pa: f64,
    rng: ChaCha8Rng,
}

impl FingerPlant {
    /// A vented finger at rest.
    pub fn new(params: FingerPlantParams, seed: u64) -> Self {
        Self {
            params,
            k1: ValveActuator::new(params.valve_delay_s, params.valve_min_on_s),
            k2: ValveActuator::new(params.valve_delay_s, params.valve_min_on_s),
            k1_stuck: None,
            k2_stuck: None,
            leaks: Leaks::default(),
            bending: FingerState::default(),
            pressure_pa: 0.0,
            sensor_offset_pa: 0.0,
            sensor_stuck_at: None,
            last_reading_pa: 0.0,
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
        (self.k1_stuck.unwrap_or(self.k1.was_open()), self.k2_stuck.unwrap_or(self.k2.was_open()))
    }

    /// What happens to the finger now: a further leak (leaks add up), or a fault.
    pub fn suffer(&mut self, event: PlantEvent) {
        match event {
            PlantEvent::Leak(leak) => {
                self.leaks.orifice_conductance += leak.orifice_conductance;
                self.leaks.mass_flow += leak.mass_flow;
            }
            PlantEvent::Fault(PlantFault::K1Stuck(open)) => self.k1_stuck = Some(open),
            PlantEvent::Fault(PlantFault::K2Stuck(open)) => self.k2_stuck = Some(open),
            PlantEvent::Fault(PlantFault::SupplyLoss { to_pa }) => self.params.valves.supply_pa = to_pa,
            PlantEvent::Fault(PlantFault::SensorStuck) => self.sensor_stuck_at = Some(self.last_reading_pa),
            PlantEvent::Fault(PlantFault::SensorOffset { offset_pa }) => self.sensor_offset_pa += offset_pa,
        }
    }

    /// The supply valve's conductance, which leaks are sized against.
    pub fn inlet_conductance(&self) -> f64 {
        self.params.valves.inlet.conductance
    }

    fn command(&mut self, now_s: f64, command: ValveCommand) {
        self.k1.command(now_s, command.k1());
        self.k2.command(now_s, command.k2());
    }

    fn sense(&mut self) -> f64 {
        let noise: f64 = StandardNormal.sample(&mut self.rng);
        let reading = self.params.sensor.read(self.pressure_pa + self.sensor_offset_pa, noise);
        self.last_reading_pa = self.sensor_stuck_at.unwrap_or(reading);
        self.last_reading_pa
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
        // The actuators run on their commands even when stuck, so that a stuck valve's is_open
        // keeps its queue of commands moving.
        let (k1_commanded, k2_commanded) = (self.k1.is_open(now_s), self.k2.is_open(now_s));
        if self.k1_stuck.unwrap_or(k1_commanded) {
            flow += valves.inlet_flow(p);
        }
        if self.k2_stuck.unwrap_or(k2_commanded) {
            flow += valves.outlet_flow(p);
        }
        flow -= self.leaks.outflow(p, valves.outlet.critical_ratio, valves.temperature_k);
        let rate = self.params.chamber.pressure_rate(p, p + ATMOSPHERE_PA, flow);
        self.pressure_pa = (p + rate * dt).clamp(0.0, valves.supply_pa.max(p));
        let static_angle = self.params.map.angle(self.pressure_pa);
        self.params.dynamics.step(&mut self.bending, static_angle, dt);
    }
}

/// How much plant time passes between two reads of a simulated hand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlantTime {
    /// One loop period of `period_s` per read, however late the loop woke: the plant's physics
    /// depend on the cycles run, never on the host's scheduler.
    Lockstep { period_s: f64 },
    /// The time the loop measured since its previous cycle: a late wake-up lets the plant run on
    /// with the valves as they were, as a real finger would (to study late wake-ups).
    Wall,
}

/// A simulated hand: its fingers, the plant's clock and what is to happen to the fingers.
#[derive(Clone, Debug)]
pub struct SimHand {
    fingers: Vec<FingerPlant>,
    time: PlantTime,
    /// Whether it has been read: the first read finds the plant at rest, at time 0.
    read_once: bool,
    now_s: f64,
    /// Scheduled events in time order, as (at_s, finger, event); the first `applied` have happened.
    events: Vec<(f64, usize, PlantEvent)>,
    applied: usize,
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
    /// A hand of `fingers` at rest, whose time passes by `time` at every read after the first.
    pub fn new(fingers: Vec<FingerPlant>, time: PlantTime) -> Self {
        Self {
            fingers,
            time,
            read_once: false,
            now_s: 0.0,
            events: Vec::new(),
            applied: 0,
            stopped: Arc::new(AtomicBool::new(false)),
        }
    }

    /// Schedules `event` for finger `finger` at plant time `at_s` (set up before the run: this
    /// allocates; applying the events later does not).
    pub fn schedule(&mut self, at_s: f64, finger: usize, event: PlantEvent) {
        assert!(finger < self.fingers.len(), "finger {finger} of a hand of {}", self.fingers.len());
        let position = self.events.partition_point(|&(t, _, _)| t <= at_s);
        self.events.insert(position, (at_s, finger, event));
    }

    /// Applies the scheduled events due by `horizon_s`.
    pub fn apply_due(&mut self, horizon_s: f64) {
        while let Some(&(at_s, finger, event)) = self.events.get(self.applied)
            && at_s <= horizon_s
        {
            self.fingers[finger].suffer(event);
            self.applied += 1;
        }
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
        self.apply_due(self.now_s);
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
    /// Advances the plant by the time `time` stands for (none at the first read), applies the
    /// events due, then senses. In lockstep an event is due within half a period of the read.
    fn read(&mut self, time: &CycleTime, gauge_pa: &mut [f64]) -> Result<(), HardwareError> {
        if gauge_pa.len() != self.fingers.len() {
            return Err(HardwareError::WrongCount { count: gauge_pa.len(), fingers: self.fingers.len() });
        }
        let (step_s, horizon_s) = match self.time {
            PlantTime::Lockstep { period_s } => (period_s, 0.5 * period_s),
            PlantTime::Wall => (time.elapsed_s, 0.0),
        };
        if self.read_once {
            self.advance(step_s);
        }
        self.read_once = true;
        self.apply_due(self.now_s + horizon_s);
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
}

impl Truth for SimHand {
    fn true_angle_rad(&self, finger: usize) -> f64 {
        self.finger(finger).angle()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, SIM_CONFIG};

    const PERIOD_S: f64 = 5e-4;

    /// One finger of config/sim.toml at a 400 kPa supply, in lockstep with periods of 0.5 ms.
    fn hand() -> SimHand {
        let config = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
        let plant = FingerPlant::new(config.plant_params(&config.fingers[0], 400.0), 7);
        let mut hand = SimHand::new(vec![plant], PlantTime::Lockstep { period_s: PERIOD_S });
        read(&mut hand, 0.0);
        hand
    }

    fn read(hand: &mut SimHand, elapsed_s: f64) -> f64 {
        let mut reading = [0.0];
        hand.read(&CycleTime { now_ns: 0, elapsed_s }, &mut reading).unwrap();
        reading[0]
    }

    /// Holds `command` for `seconds` in periods; returns the last reading, Pa.
    fn hold(hand: &mut SimHand, command: ValveCommand, seconds: f64) -> f64 {
        let mut reading = 0.0;
        for _ in 0..(seconds / PERIOD_S).round() as usize {
            hand.write(&[command]).unwrap();
            reading = read(hand, PERIOD_S);
        }
        reading
    }

    fn fault(at_s: f64, fault: PlantFault) -> (f64, usize, PlantEvent) {
        (at_s, 0, PlantEvent::Fault(fault))
    }

    #[test]
    fn a_stuck_valve_ignores_its_commands() {
        let mut healthy = hand();
        hold(&mut healthy, ValveCommand::Fill, 0.3);
        let filled = healthy.finger(0).pressure_pa();
        assert!(filled > 100e3, "{filled}");

        for (stuck, command, check) in [
            (PlantFault::K1Stuck(false), ValveCommand::Fill, "K1 stuck closed: no air in"),
            (PlantFault::K1Stuck(true), ValveCommand::Hold, "K1 stuck open: air in while holding"),
            (PlantFault::K2Stuck(true), ValveCommand::Fill, "K2 stuck open: less air in than healthy"),
        ] {
            let mut hand = hand();
            let (at_s, finger, event) = fault(0.0, stuck);
            hand.schedule(at_s, finger, event);
            hand.apply_due(0.0);
            hold(&mut hand, command, 0.3);
            let p = hand.finger(0).pressure_pa();
            let ok = match stuck {
                PlantFault::K1Stuck(false) => p == 0.0,
                PlantFault::K1Stuck(true) => p > 100e3,
                _ => p > 0.0 && p < 0.8 * filled,
            };
            assert!(ok, "{check}: {p} Pa (healthy fill {filled} Pa)");
            let k1_open = hand.finger(0).valves_open().0;
            assert_eq!(k1_open, stuck != PlantFault::K1Stuck(false), "{check}: the plant reports K1 as it is");
        }
    }

    #[test]
    fn a_lost_supply_drains_the_finger_through_an_open_inlet() {
        let mut hand = hand();
        hold(&mut hand, ValveCommand::Fill, 0.3);
        hold(&mut hand, ValveCommand::Hold, 0.05);
        let filled = hand.finger(0).pressure_pa();
        hand.schedule(0.36, 0, PlantEvent::Fault(PlantFault::SupplyLoss { to_pa: 0.0 }));
        hold(&mut hand, ValveCommand::Hold, 0.1);
        assert_eq!(hand.finger(0).pressure_pa(), filled, "closed valves hold the air");
        hold(&mut hand, ValveCommand::Fill, 0.3);
        assert!(hand.finger(0).pressure_pa() < 0.2 * filled, "{} Pa", hand.finger(0).pressure_pa());
    }

    #[test]
    fn a_stuck_sensor_keeps_its_reading_and_an_offset_adds() {
        let mut hand = hand();
        hold(&mut hand, ValveCommand::Fill, 0.1);
        hand.schedule(0.1, 0, PlantEvent::Fault(PlantFault::SensorOffset { offset_pa: 20e3 }));
        let reading = hold(&mut hand, ValveCommand::Hold, 0.05);
        let truth = hand.finger(0).pressure_pa();
        assert!((reading - truth - 20e3).abs() < 2e3, "read {reading} Pa at {truth} Pa");
        hand.schedule(0.2, 0, PlantEvent::Fault(PlantFault::SensorStuck));
        let stuck = hold(&mut hand, ValveCommand::Hold, 0.1);
        assert_eq!(hold(&mut hand, ValveCommand::Fill, 0.1), stuck);
        assert!(hand.finger(0).pressure_pa() > truth + 50e3, "the pressure moved; the reading did not");
    }

    #[test]
    fn a_late_read_advances_a_lockstep_plant_by_one_period_and_a_wall_time_one_by_the_time_passed() {
        let mut lockstep = hand();
        let mut wall = hand();
        wall.time = PlantTime::Wall;
        for hand in [&mut lockstep, &mut wall] {
            hand.write(&[ValveCommand::Fill]).unwrap();
            read(hand, 20.0 * PERIOD_S);
        }
        assert_eq!(lockstep.now_s(), PERIOD_S, "one period, however late the read");
        assert_eq!(wall.now_s(), 20.0 * PERIOD_S, "the time the loop measured");
        // The same pressure after the same plant time, whichever way it passed.
        let mut step_by_step = hand();
        hold(&mut step_by_step, ValveCommand::Fill, 20.0 * PERIOD_S);
        assert!(wall.finger(0).pressure_pa() > 10.0 * lockstep.finger(0).pressure_pa());
        assert!((wall.finger(0).pressure_pa() / step_by_step.finger(0).pressure_pa() - 1.0).abs() < 1e-3);
    }

    #[test]
    fn events_happen_when_plant_time_reaches_them() {
        let mut hand = hand();
        hand.schedule(0.2, 0, PlantEvent::Fault(PlantFault::K1Stuck(false)));
        hand.schedule(0.1, 0, PlantEvent::Leak(Leaks { orifice_conductance: 0.0, mass_flow: 1e-5 }));
        hold(&mut hand, ValveCommand::Fill, 0.19);
        assert_eq!(hand.applied, 1, "the leak at 0.1 s, not yet the valve at 0.2 s");
        let before = hand.finger(0).pressure_pa();
        hold(&mut hand, ValveCommand::Fill, 0.02);
        assert_eq!(hand.applied, 2);
        hold(&mut hand, ValveCommand::Fill, 0.1);
        assert!(hand.finger(0).pressure_pa() < before, "K1 closed for good, the leak goes on");
    }
}
