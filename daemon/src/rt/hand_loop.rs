//! One hand's control cycle, read → update → write for every finger, with the safety that no
//! command can override: a finger starts vented, a lease that ends sends it to its safe action, a
//! measurement that is not a number latches a fault that holds it at its safe action (vented, or
//! both valves closed) until cleared, and the controller itself vents above the pressure limit. It
//! trades with the comms thread only through wait-free structures: a triple buffer per finger
//! brings the latest command in, another takes each cycle's state of every finger out (mode,
//! faults, setpoint: what the status and the fault events are made of, whatever the decimation),
//! and a bounded lock-free queue takes telemetry out (a full queue drops the sample and counts it).
//! After construction it does not allocate.

use std::sync::Arc;

use crossbeam::queue::ArrayQueue;
use softfinger_shared::{Faults, FingerTelemetry, LoopTiming, MAX_FINGERS, PROTOCOL_VERSION, Telemetry, fault, mode};
use triple_buffer::{Input, Output, triple_buffer};

use crate::control::finger_controller::{FingerController, Override};
use crate::interface::CycleTime;
use crate::interface::{Backend, ValveCommand};
use crate::rt::stall_watch::Heartbeat;
use crate::rt::truth::Truth;
use crate::units::{pa_to_kpa, rad_to_deg};

/// What a finger is to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Track an angle, rad.
    Angle(f64),
    /// Track a chamber pressure, gauge Pa.
    Pressure(f64),
    /// Vent (on request, and at start).
    Vent,
    /// The finger's configured safe action (no owner any more: released, or its lease ended).
    SafeAction,
}

/// What a finger does when nobody holds it, and while a fault is latched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SafeAction {
    /// Open K2: the finger relaxes.
    #[default]
    Vent,
    /// Close both valves: the finger keeps its pressure (and its grip) until commanded again.
    Hold,
}

/// A finger of the loop: its controller and its safe action.
pub struct LoopFinger {
    pub controller: FingerController,
    pub safe_action: SafeAction,
    /// Whether the diagnosis's findings latch (else they are only reported).
    pub latch_diagnosis: bool,
}

/// What the comms thread asks of one finger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerCommand {
    pub target: Target,
    /// The command lapses at this CLOCK_MONOTONIC time, ns (0: never).
    pub lease_until_ns: u64,
    /// Raised by one each time the client asks to clear the finger's latched faults.
    pub clear_faults: u64,
    /// When the client computed the angle (its CLOCK_MONOTONIC), ns.
    pub stamp_ns: u64,
}

impl FingerCommand {
    /// Vent, without a lease: the start and the safe action.
    pub const VENT: Self = Self { target: Target::Vent, lease_until_ns: 0, clear_faults: 0, stamp_ns: 0 };
}

/// What the loop says of one finger at the end of every cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FingerState {
    /// One of `mode`.
    pub mode: u8,
    /// Every flag of the cycle (latched, found, over-pressure, lease expired): `fault`'s bits.
    pub faults: u32,
    /// The faults latched: the finger is at its safe action until they are cleared.
    pub latched: u32,
    /// Raised by one each cycle that latched a fault not latched before, so that a fault latched
    /// and cleared between two looks of the comms thread is still seen.
    pub latches: u64,
    /// The setpoint in effect, deg (0 when there is none).
    pub setpoint_deg: f64,
}

/// Every finger's state, as the loop last published it.
pub type HandState = [FingerState; MAX_FINGERS];

/// The comms thread's ends of a hand loop's exchange.
pub struct LoopPorts {
    pub commands: Vec<Input<FingerCommand>>,
    pub state: Output<HandState>,
    pub telemetry: Arc<ArrayQueue<Telemetry>>,
}

struct FingerSlot {
    controller: FingerController,
    safe_action: SafeAction,
    latch_diagnosis: bool,
    commands: Output<FingerCommand>,
    cleared: u64,
    /// The faults that hold the finger at its safe action until cleared.
    latched: Faults,
    /// What the diagnosis found in the last cycle: a clear leaves those latched whose cause the
    /// safe state shows (a sensor fault needs no such memory: an invalid reading latches again in
    /// the very cycle).
    present: Faults,
    /// Cycles that latched a fault not latched before (`FingerState::latches`).
    latches: u64,
}

/// The control cycle of one hand.
pub struct HandLoop<B: Backend + Truth> {
    fingers: Vec<FingerSlot>,
    backend: B,
    measured: Vec<f64>,
    valves: Vec<ValveCommand>,
    state: Input<HandState>,
    telemetry: Arc<ArrayQueue<Telemetry>>,
    decimation: u64,
    cycle: u64,
    dropped: u64,
    hardware_errors: u64,
    /// The cycle count for the supervisor, and its stall trips (each latches a fault).
    heartbeat: Arc<Heartbeat>,
    trips_seen: u64,
}

impl<B: Backend + Truth> HandLoop<B> {
    /// A loop over `controllers` (at most `MAX_FINGERS`), every finger vented; telemetry every
    /// `decimation` cycles into a queue of `queue_len` samples.
    pub fn new(fingers: Vec<LoopFinger>, backend: B, decimation: u64, queue_len: usize) -> (Self, LoopPorts) {
        let n = fingers.len().min(MAX_FINGERS);
        let mut inputs = Vec::with_capacity(n);
        let fingers = fingers
            .into_iter()
            .take(n)
            .map(|finger| {
                let (input, output) = triple_buffer(&FingerCommand::VENT);
                inputs.push(input);
                FingerSlot {
                    controller: finger.controller,
                    safe_action: finger.safe_action,
                    latch_diagnosis: finger.latch_diagnosis,
                    commands: output,
                    cleared: 0,
                    latched: Faults::empty(),
                    present: Faults::empty(),
                    latches: 0,
                }
            })
            .collect();
        let telemetry = Arc::new(ArrayQueue::new(queue_len.max(1)));
        let initial = [FingerState { mode: mode::VENTED, ..FingerState::default() }; MAX_FINGERS];
        let (state, state_out) = triple_buffer(&initial);
        let hand = Self {
            fingers,
            backend,
            measured: vec![0.0; n],
            valves: vec![ValveCommand::Vent; n],
            state,
            telemetry: Arc::clone(&telemetry),
            decimation: decimation.max(1),
            cycle: 0,
            dropped: 0,
            hardware_errors: 0,
            heartbeat: Arc::new(Heartbeat::default()),
            trips_seen: 0,
        };
        (hand, LoopPorts { commands: inputs, state: state_out, telemetry })
    }

    /// The backend (a test's simulated plant: its truth, its scheduled events).
    pub fn backend(&self) -> &B {
        &self.backend
    }

    pub fn backend_mut(&mut self) -> &mut B {
        &mut self.backend
    }

    /// The backend, for the end of its lifecycle once the loop has stopped.
    pub fn into_backend(self) -> B {
        self.backend
    }

    /// What the loop shares with its supervisor.
    pub fn heartbeat(&self) -> Arc<Heartbeat> {
        Arc::clone(&self.heartbeat)
    }

    /// The backend's emergency stop, for the supervisor.
    pub fn emergency_stop(&self) -> Arc<dyn crate::interface::EmergencyStop> {
        self.backend.emergency_stop()
    }

    /// Telemetry samples dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Cycles whose valve or sensor access failed: a failed read makes that cycle's readings NaN
    /// (an ADC read error), a failed write latches every finger at its safe action.
    pub fn hardware_errors(&self) -> u64 {
        self.hardware_errors
    }

    /// One cycle at `now_ns`, `elapsed_s` after the previous one; `timing` describes the previous
    /// cycle and goes out with the telemetry.
    pub fn cycle(&mut self, now_ns: u64, elapsed_s: f64, timing: LoopTiming) {
        self.heartbeat.beat(self.cycle + 1);
        let trips = self.heartbeat.trips();
        if trips != self.trips_seen {
            // The supervisor found this loop stalled and stopped the valves: every finger keeps to
            // its safe action until its faults are cleared.
            self.trips_seen = trips;
            for slot in &mut self.fingers {
                slot.latch(Faults::LOOP_STALLED);
            }
        }
        let read = self.backend.read(&CycleTime { now_ns, elapsed_s }, &mut self.measured);
        if read.is_err() {
            self.hardware_errors += 1;
            self.measured.fill(f64::NAN);
        }
        let publish = self.cycle % self.decimation == 0;
        let mut sample = publish.then(|| Telemetry {
            version: PROTOCOL_VERSION,
            finger_count: self.fingers.len() as u8,
            _reserved: [0; 5],
            cycle: self.cycle,
            t_ns: now_ns,
            timing,
            finger: [FingerTelemetry::default(); MAX_FINGERS],
        });
        let state = self.state.input_buffer_mut();
        let mut fill_s = f64::INFINITY;
        for (i, slot) in self.fingers.iter_mut().enumerate() {
            let sensor_faults = match read {
                Ok(()) => self.backend.faults(i),
                Err(_) => Faults::SENSOR_READ_ERROR,
            };
            slot.controller.elapsed(elapsed_s);
            let (command, report) = slot.cycle(now_ns, self.measured[i], sensor_faults);
            self.valves[i] = command;
            if command == ValveCommand::Fill {
                fill_s = fill_s.min(slot.controller.fill_seconds_to_limit().unwrap_or(f64::INFINITY));
            }
            state[i] = FingerState {
                mode: report.mode,
                faults: report.faults,
                latched: slot.latched.bits(),
                latches: slot.latches,
                setpoint_deg: report.setpoint_deg,
            };
            if let Some(sample) = sample.as_mut() {
                sample.finger[i] =
                    FingerTelemetry { theta_true_deg: rad_to_deg(self.backend.true_angle_rad(i)), ..report };
            }
        }
        if self.backend.write(&self.valves).is_err() {
            // The error state: every finger keeps to its safe action until its faults are cleared.
            self.hardware_errors += 1;
            let state = self.state.input_buffer_mut();
            for (slot, state) in self.fingers.iter_mut().zip(state.iter_mut()) {
                slot.latch(Faults::VALVE_WRITE_FAILED);
                state.latched = slot.latched.bits();
                state.faults |= state.latched;
                state.mode = mode::FAULTED;
                state.latches = slot.latches;
            }
        }
        self.state.publish();
        // The supervisor's deadline while a K1 is open (0: none).
        let deadline_ns = if fill_s.is_finite() { now_ns.saturating_add((fill_s * 1e9) as u64).max(1) } else { 0 };
        self.heartbeat.set_fill_deadline(deadline_ns);
        if let Some(sample) = sample
            && self.telemetry.push(sample).is_err()
        {
            self.dropped += 1;
        }
        self.cycle += 1;
    }

    /// Vents every finger at once (shutdown).
    pub fn vent_all(&mut self) {
        self.valves.fill(ValveCommand::Vent);
        if self.backend.write(&self.valves).is_err() {
            self.hardware_errors += 1;
        }
    }
}

impl FingerSlot {
    /// Latches `faults`, counting the latch when one of them is new.
    fn latch(&mut self, faults: Faults) {
        if !self.latched.contains(faults) {
            self.latches += 1;
        }
        self.latched |= faults;
    }

    /// One finger's cycle, with the sensor's reasons for a NaN: the command to write and its
    /// telemetry.
    fn cycle(&mut self, now_ns: u64, measured_pa: f64, sensor_faults: Faults) -> (ValveCommand, FingerTelemetry) {
        let command = *self.commands.read();
        if command.clear_faults != self.cleared {
            // Clear what has gone: a fault whose cause still showed stays; those the safe state
            // cannot show go, and the diagnosis tests for them again.
            self.cleared = command.clear_faults;
            self.latched &= self.present - Faults::from_bits_retain(fault::RETESTED);
            self.controller.restart_diagnosis();
        }
        let lapsed = command.lease_until_ns != 0 && now_ns >= command.lease_until_ns;
        let faulted = !self.latched.is_empty() || !measured_pa.is_finite();
        let target = match command.target {
            _ if faulted => Target::SafeAction,
            Target::Angle(_) if lapsed => Target::SafeAction,
            target => target,
        };
        // With K1 stuck open, closing K2 as well would let the supply fill the finger: it vents.
        let holding = target == Target::SafeAction
            && self.safe_action == SafeAction::Hold
            && !self.latched.contains(Faults::K1_STUCK_OPEN);
        let stamp_s = command.stamp_ns as f64 * 1e-9;
        let mut out = match target {
            Target::Angle(angle) => {
                self.controller.set_setpoint(angle, stamp_s);
                self.controller.step(measured_pa)
            }
            Target::Pressure(pressure_pa) => {
                self.controller.set_pressure_setpoint(pressure_pa, stamp_s);
                self.controller.step(measured_pa)
            }
            _ if holding => self.controller.hold(measured_pa),
            _ => self.controller.vent(measured_pa),
        };
        if !measured_pa.is_finite() {
            out.safety = Override::InvalidMeasurement;
        }
        let found = out.diagnosis.faults;
        self.present = found;
        if self.latch_diagnosis {
            self.latch(found & Faults::from_bits_retain(fault::LATCHING));
        }
        let mut flags = self.latched | found;
        match out.safety {
            Override::InvalidMeasurement => {
                let sensor = Faults::SENSOR_INVALID | sensor_faults | (found & Faults::SENSOR_JUMP);
                self.latch(sensor);
                flags |= sensor;
            }
            Override::OverPressure => flags |= Faults::OVER_PRESSURE,
            Override::None => {}
        }
        if lapsed {
            flags |= Faults::LEASE_EXPIRED;
        }
        let valve = out.command;
        let report = FingerTelemetry {
            setpoint_deg: match target {
                Target::Angle(angle) => rad_to_deg(angle),
                Target::Pressure(pressure_pa) => rad_to_deg(self.controller.angle_map().angle(pressure_pa)),
                _ => 0.0,
            },
            plan_deg: rad_to_deg(out.reference.plan_angle),
            theta_est_deg: rad_to_deg(out.estimated_angle),
            p_ref_kpa: pa_to_kpa(out.reference.pressure),
            p_meas_kpa: pa_to_kpa(measured_pa),
            z1_kpa: pa_to_kpa(out.law.z1),
            z2_kpa_per_s: pa_to_kpa(out.law.z2),
            e_hat_kpa_per_s: pa_to_kpa(out.law.e_hat),
            openings_k1: self.controller.realiser().openings_k1(),
            openings_k2: self.controller.realiser().openings_k2(),
            faults: flags.bits(),
            mode: match target {
                _ if !self.latched.is_empty() => mode::FAULTED,
                Target::Angle(_) => mode::TRACKING,
                Target::Pressure(_) => mode::TRACKING_PRESSURE,
                _ if holding => mode::HOLDING,
                _ => mode::VENTED,
            },
            k1: valve.k1().into(),
            k2: valve.k2().into(),
            _reserved: 0,
            theta_true_deg: f64::NAN,
            leak_ratio: out.diagnosis.leak_ratio,
        };
        (valve, report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, ControllerKind, SIM_CONFIG};
    use crate::interface::{HardwareError, PressureInputs, ValveBank};
    use crate::sim::plant::{FingerPlant, PlantTime, SimHand};

    const PERIOD_NS: u64 = 200_000;

    /// The simulated hand, with switches that make every reading NaN and make every valve write
    /// fail (after leaving the valves at their shutdown value, vented, as the GPIO bank does).
    struct Rig {
        hand: SimHand,
        sensor_dead: bool,
        valves_refuse: bool,
    }

    impl ValveBank for Rig {
        fn write(&mut self, commands: &[ValveCommand]) -> Result<(), HardwareError> {
            if self.valves_refuse {
                self.hand.write(&vec![ValveCommand::Vent; commands.len()])?;
                return Err(HardwareError::Io(std::io::Error::other("the GPIO chip is gone")));
            }
            self.hand.write(commands)
        }
    }

    impl PressureInputs for Rig {
        fn read(&mut self, time: &CycleTime, gauge_pa: &mut [f64]) -> Result<(), HardwareError> {
            self.hand.read(time, gauge_pa)?;
            if self.sensor_dead {
                gauge_pa.fill(f64::NAN);
            }
            Ok(())
        }
    }

    impl Backend for Rig {
        fn emergency_stop(&self) -> Arc<dyn crate::interface::EmergencyStop> {
            self.hand.emergency_stop()
        }

        fn deactivate(self, vent: std::time::Duration) {
            self.hand.deactivate(vent);
        }
    }

    impl Truth for Rig {}

    fn rig(fingers: usize, queue_len: usize) -> (HandLoop<Rig>, LoopPorts) {
        rig_with(fingers, queue_len, SafeAction::Vent)
    }

    fn rig_with(fingers: usize, queue_len: usize, safe_action: SafeAction) -> (HandLoop<Rig>, LoopPorts) {
        let config = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
        let finger = &config.fingers[0];
        let controllers = (0..fingers)
            .map(|_| LoopFinger {
                controller: finger.controller(config.period_s(), ControllerKind::AsmcEso, 380.0),
                safe_action,
                latch_diagnosis: true,
            })
            .collect();
        let plants = (0..fingers).map(|i| FingerPlant::new(config.plant_params(finger, 380.0), i as u64)).collect();
        // The plant in wall time: the late wake-ups these tests inject let it run on.
        let rig = Rig { hand: SimHand::new(plants, PlantTime::Wall), sensor_dead: false, valves_refuse: false };
        HandLoop::new(controllers, rig, 1, queue_len)
    }

    /// Runs `cycles` cycles from cycle `start`; returns the last telemetry sample.
    fn run(hand: &mut HandLoop<Rig>, ports: &LoopPorts, start: u64, cycles: u64) -> Telemetry {
        let mut last = None;
        for k in start..start + cycles {
            hand.cycle(k * PERIOD_NS, PERIOD_NS as f64 * 1e-9, LoopTiming::default());
            while let Some(sample) = ports.telemetry.pop() {
                last = Some(sample);
            }
        }
        last.expect("telemetry every cycle")
    }

    fn angle_command(deg: f64, lease_until_ns: u64) -> FingerCommand {
        FingerCommand { target: Target::Angle(deg.to_radians()), lease_until_ns, clear_faults: 0, stamp_ns: 0 }
    }

    #[test]
    fn fingers_start_vented_and_reach_their_angle() {
        let (mut hand, mut ports) = rig(2, 16);
        let t = run(&mut hand, &ports, 0, 100);
        assert_eq!((t.finger[0].mode, t.finger[0].k1, t.finger[0].k2), (mode::VENTED, 0, 1));
        ports.commands[1].write(angle_command(30.0, 0));
        let t = run(&mut hand, &ports, 100, 5000);
        assert_eq!(t.finger[0].mode, mode::VENTED);
        assert_eq!(t.finger[1].mode, mode::TRACKING);
        assert!((t.finger[1].theta_est_deg - 30.0).abs() < 0.3, "{}", t.finger[1].theta_est_deg);
        assert!((hand.backend.hand.finger(1).angle().to_degrees() - 30.0).abs() < 0.3);
        assert!(hand.backend.hand.finger(0).pressure_pa() < 1.0);
    }

    #[test]
    fn a_lapsed_lease_vents_the_finger() {
        let (mut hand, mut ports) = rig(1, 16);
        ports.commands[0].write(angle_command(40.0, 600 * PERIOD_NS));
        let t = run(&mut hand, &ports, 0, 599);
        assert_eq!(t.finger[0].mode, mode::TRACKING);
        let t = run(&mut hand, &ports, 599, 2);
        assert_eq!((t.finger[0].mode, t.finger[0].k2), (mode::VENTED, 1));
        assert_ne!(t.finger[0].faults & fault::LEASE_EXPIRED, 0);
        run(&mut hand, &ports, 601, 5000);
        assert!(
            hand.backend.hand.finger(0).pressure_pa() < 2e3,
            "still {} Pa",
            hand.backend.hand.finger(0).pressure_pa()
        );
    }

    #[test]
    fn a_finger_whose_safe_action_is_hold_keeps_its_pressure_when_the_lease_ends() {
        let (mut hand, mut ports) = rig_with(1, 16, SafeAction::Hold);
        ports.commands[0].write(angle_command(40.0, 3000 * PERIOD_NS));
        run(&mut hand, &ports, 0, 3000);
        let before = hand.backend.hand.finger(0).pressure_pa();
        let t = run(&mut hand, &ports, 3000, 2000);
        assert_eq!((t.finger[0].mode, t.finger[0].k1, t.finger[0].k2), (mode::HOLDING, 0, 0));
        assert_ne!(t.finger[0].faults & fault::LEASE_EXPIRED, 0);
        let after = hand.backend.hand.finger(0).pressure_pa();
        assert!((after - before).abs() < 2e3, "held {before} Pa, now {after} Pa");
        // An explicit vent still vents.
        ports.commands[0].write(FingerCommand::VENT);
        let t = run(&mut hand, &ports, 5000, 10);
        assert_eq!((t.finger[0].mode, t.finger[0].k2), (mode::VENTED, 1));
    }

    #[test]
    fn a_dead_sensor_latches_a_fault_until_it_is_cleared() {
        let (mut hand, mut ports) = rig(1, 16);
        ports.commands[0].write(angle_command(30.0, 0));
        run(&mut hand, &ports, 0, 2000);
        hand.backend.sensor_dead = true;
        let t = run(&mut hand, &ports, 2000, 10);
        assert_eq!((t.finger[0].mode, t.finger[0].k1, t.finger[0].k2), (mode::FAULTED, 0, 1));
        hand.backend.sensor_dead = false;
        let t = run(&mut hand, &ports, 2010, 500);
        assert_eq!(t.finger[0].mode, mode::FAULTED, "the fault holds after the sensor recovers");
        assert_ne!(t.finger[0].faults & fault::SENSOR_INVALID, 0);
        ports.commands[0].write(FingerCommand { clear_faults: 1, ..angle_command(30.0, 0) });
        let t = run(&mut hand, &ports, 2510, 5000);
        assert_eq!((t.finger[0].mode, t.finger[0].faults), (mode::TRACKING, 0));
        assert!((t.finger[0].theta_est_deg - 30.0).abs() < 0.3);
    }

    #[test]
    fn a_stall_trip_latches_a_fault_on_every_finger_until_cleared() {
        let (mut hand, mut ports) = rig(2, 16);
        ports.commands[0].write(angle_command(30.0, 0));
        ports.commands[1].write(angle_command(20.0, 0));
        run(&mut hand, &ports, 0, 2000);
        let heartbeat = hand.heartbeat();
        assert_eq!(heartbeat.cycles(), 2000, "the loop beats once per cycle");
        // The loop stands still for 0.3 s; the supervisor finds it stalled, stops the valves and
        // counts a trip. The finger vents during the stall, not only once the loop runs again.
        let held_pa = hand.backend.hand.finger(0).pressure_pa();
        hand.emergency_stop().stop_valves();
        heartbeat.trip();
        hand.cycle(2000 * PERIOD_NS + 300_000_000, 0.3, LoopTiming::default());
        let vented_pa = hand.backend.hand.finger(0).pressure_pa();
        assert!(held_pa > 50e3 && vented_pa < 0.1 * held_pa, "{held_pa} Pa before the stall, {vented_pa} Pa after");
        let t = run(&mut hand, &ports, 3501, 10);
        for f in &t.finger[..2] {
            assert_eq!((f.mode, f.k1, f.k2), (mode::FAULTED, 0, 1));
            assert_ne!(f.faults & fault::LOOP_STALLED, 0);
        }
        ports.commands[0].write(FingerCommand { clear_faults: 1, ..angle_command(30.0, 0) });
        let t = run(&mut hand, &ports, 3511, 10);
        assert_eq!(t.finger[0].mode, mode::TRACKING, "cleared");
        assert_eq!(t.finger[1].mode, mode::FAULTED, "the other finger's fault holds until it is cleared too");
    }

    #[test]
    fn a_dead_sensor_holds_a_finger_whose_safe_action_is_hold() {
        let (mut hand, mut ports) = rig_with(1, 16, SafeAction::Hold);
        ports.commands[0].write(angle_command(40.0, 0));
        run(&mut hand, &ports, 0, 3000);
        let before = hand.backend.hand.finger(0).pressure_pa();
        hand.backend.sensor_dead = true;
        let t = run(&mut hand, &ports, 3000, 1000);
        assert_eq!((t.finger[0].mode, t.finger[0].k1, t.finger[0].k2), (mode::FAULTED, 0, 0));
        let after = hand.backend.hand.finger(0).pressure_pa();
        assert!((after - before).abs() < 2e3, "held {before} Pa, now {after} Pa");
        // Clearing with a working sensor tracks again.
        hand.backend.sensor_dead = false;
        ports.commands[0].write(FingerCommand { clear_faults: 1, ..angle_command(40.0, 0) });
        let t = run(&mut hand, &ports, 4000, 3000);
        assert_eq!((t.finger[0].mode, t.finger[0].faults), (mode::TRACKING, 0));
    }

    #[test]
    fn a_refused_valve_write_latches_every_finger_at_its_safe_action() {
        let (mut hand, mut ports) = rig(2, 16);
        ports.commands[0].write(angle_command(30.0, 0));
        ports.commands[1].write(angle_command(20.0, 0));
        run(&mut hand, &ports, 0, 3000);
        hand.backend.valves_refuse = true;
        run(&mut hand, &ports, 3000, 1);
        hand.backend.valves_refuse = false;
        let t = run(&mut hand, &ports, 3001, 2000);
        for f in &t.finger[..2] {
            assert_eq!((f.mode, f.k1, f.k2), (mode::FAULTED, 0, 1), "vented until cleared");
            assert_ne!(f.faults & fault::VALVE_WRITE_FAILED, 0);
        }
        assert!(hand.backend.hand.finger(0).pressure_pa() < 2e3, "the finger vented");
        assert_eq!(hand.hardware_errors(), 1);
        ports.commands[0].write(FingerCommand { clear_faults: 1, ..angle_command(30.0, 0) });
        let t = run(&mut hand, &ports, 5001, 3000);
        assert_eq!((t.finger[0].mode, t.finger[0].faults), (mode::TRACKING, 0), "cleared, it tracks again");
        assert!((hand.backend.hand.finger(0).angle().to_degrees() - 30.0).abs() < 0.3);
    }

    #[test]
    fn a_valve_that_moves_no_air_latches_and_a_clear_tests_it_again() {
        use crate::sim::plant::{PlantEvent, PlantFault};
        let (mut hand, mut ports) = rig(1, 16);
        ports.commands[0].write(angle_command(30.0, 0));
        let t = run(&mut hand, &ports, 0, 5000);
        assert_eq!((t.finger[0].mode, t.finger[0].faults), (mode::TRACKING, 0), "a healthy finger: no finding");
        assert!(t.finger[0].leak_ratio.abs() < 0.02, "no leak: {}", t.finger[0].leak_ratio);
        hand.backend.hand.finger_mut(0).suffer(PlantEvent::Fault(PlantFault::K1Stuck(false)));
        ports.commands[0].write(angle_command(40.0, 0));
        // Found within 20 ms (100 periods) of the first command K1 fails to carry out.
        let t = run(&mut hand, &ports, 5000, 100);
        assert_eq!(t.finger[0].mode, mode::FAULTED);
        assert_ne!(t.finger[0].faults & fault::K1_NO_FLOW, 0, "{}", fault::describe(t.finger[0].faults));
        assert_eq!((t.finger[0].k1, t.finger[0].k2), (0, 1), "vented");
        // The safe state cannot show a valve that moves no air: a clear clears it, and the first
        // opening finds it again.
        ports.commands[0].write(FingerCommand { clear_faults: 1, ..angle_command(40.0, 0) });
        let t = run(&mut hand, &ports, 5100, 1);
        assert_eq!(t.finger[0].mode, mode::TRACKING, "cleared: {}", fault::describe(t.finger[0].faults));
        let t = run(&mut hand, &ports, 5101, 200);
        assert_ne!(t.finger[0].faults & fault::K1_NO_FLOW, 0, "found again");
        assert_eq!(t.finger[0].mode, mode::FAULTED);
    }

    #[test]
    fn a_stuck_open_k1_vents_a_finger_whose_safe_action_is_hold() {
        use crate::sim::plant::{PlantEvent, PlantFault};
        let (mut hand, mut ports) = rig_with(1, 16, SafeAction::Hold);
        ports.commands[0].write(angle_command(30.0, 0));
        run(&mut hand, &ports, 0, 5000);
        hand.backend.hand.finger_mut(0).suffer(PlantEvent::Fault(PlantFault::K1Stuck(true)));
        let t = run(&mut hand, &ports, 5000, 100);
        assert_ne!(t.finger[0].faults & fault::K1_STUCK_OPEN, 0, "{}", fault::describe(t.finger[0].faults));
        assert_eq!((t.finger[0].mode, t.finger[0].k1, t.finger[0].k2), (mode::FAULTED, 0, 1), "vents, not holds");
    }

    #[test]
    fn a_stuck_open_k2_is_found_while_the_controller_fills_against_it() {
        use crate::sim::plant::{PlantEvent, PlantFault};
        let (mut hand, mut ports) = rig(1, 16);
        ports.commands[0].write(angle_command(30.0, 0));
        run(&mut hand, &ports, 0, 5000);
        hand.backend.hand.finger_mut(0).suffer(PlantEvent::Fault(PlantFault::K2Stuck(true)));
        // Within 30 ms (150 periods of 0.2 ms).
        let t = run(&mut hand, &ports, 5000, 150);
        assert_ne!(t.finger[0].faults & fault::K2_STUCK_OPEN, 0, "{}", fault::describe(t.finger[0].faults));
        assert_eq!(t.finger[0].mode, mode::FAULTED);
    }

    #[test]
    fn a_full_telemetry_queue_drops_samples_and_the_loop_runs_on() {
        let (mut hand, mut ports) = rig(1, 4);
        ports.commands[0].write(angle_command(20.0, 0));
        for k in 0..3000 {
            hand.cycle(k * PERIOD_NS, PERIOD_NS as f64 * 1e-9, LoopTiming::default());
        }
        assert_eq!(hand.dropped(), 3000 - 4);
        assert!((hand.backend.hand.finger(0).angle().to_degrees() - 20.0).abs() < 0.3);
    }

    /// Runs `cycles` cycles from `now_ns`, the loop waking `late(cycle)` periods late before some
    /// of them (an overrun: the valves keep their last command meanwhile, the plant runs on);
    /// moves `now_ns` on and returns every fault any telemetry sample showed.
    fn run_late(
        hand: &mut HandLoop<Rig>,
        ports: &LoopPorts,
        now_ns: &mut u64,
        cycles: u64,
        late: impl Fn(u64) -> u64,
    ) -> u32 {
        let mut seen = 0;
        for k in 0..cycles {
            let elapsed_ns = (1 + late(k)) * PERIOD_NS;
            *now_ns += elapsed_ns;
            hand.cycle(*now_ns, elapsed_ns as f64 * 1e-9, LoopTiming::default());
            while let Some(sample) = ports.telemetry.pop() {
                seen |= sample.finger[0].faults;
            }
        }
        seen
    }

    #[test]
    fn late_wake_ups_are_no_fault_of_the_finger() {
        // Steps, a lease that lapses (the finger vents), and steps again, as a loop starved by
        // other real-time work runs them: one cycle in eight wakes 1 to 300 periods (0.2–60 ms)
        // late. Before late wake-ups were told to the controller, the valve learning took such a
        // cycle's change for one period's, learned K1 at four times its flow, and the diagnosis
        // then found "K2 stuck open, leak above leak_fault" on this healthy finger.
        let (mut hand, mut ports) = rig(1, 4096);
        let late = |k: u64| {
            let h = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
            if h % 53 < 7 { 1 + h % 300 } else { 0 }
        };
        let mut now_ns = 0;
        let mut seen = 0;
        for (deg, lease_s) in [(30.0, 0.0), (10.0, 0.0), (50.0, 0.3), (10.0, 0.0), (40.0, 0.0)] {
            let lease_until_ns = if lease_s > 0.0 { now_ns + (lease_s * 1e9) as u64 } else { 0 };
            ports.commands[0].write(angle_command(deg, lease_until_ns));
            seen |= run_late(&mut hand, &ports, &mut now_ns, 4000, late);
        }
        let diagnosed = fault::K1_NO_FLOW
            | fault::SUPPLY_LOST
            | fault::K2_NO_FLOW
            | fault::K1_STUCK_OPEN
            | fault::K2_STUCK_OPEN
            | fault::LEAK_WARNING
            | fault::LEAK;
        let found = Faults::from_bits_retain(seen & diagnosed);
        assert!(found.is_empty(), "found {found:?} on a healthy finger");
        // (It does not track well so: 46.8° for 40° at the end; only the diagnosis is asserted.)
    }
}
