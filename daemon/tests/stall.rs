//! A loop thread stalled on purpose (its backend's read blocks) is caught by the supervisor: the
//! valves go to their shutdown values from the supervisor's thread while the loop is still stuck,
//! and once the loop runs again every finger is faulted (`loop stalled`) and vented. A loop stalled
//! with a K1 open is caught at that fill's deadline, long before the stall time. In wall time:
//! protocol and liveness are asserted, the timing printed.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use softfinger::config::{Config, SIM_CONFIG};
use softfinger::daemon::supervisor::Supervisor;
use softfinger::interface::{
    Backend, CycleTime, EmergencyStop, HardwareError, PressureInputs, ValveBank, ValveCommand,
};
use softfinger::rt::clock::{Clock, MonotonicClock};
use softfinger::rt::hand_loop::{FingerCommand, HandLoop, LoopFinger, LoopPorts, Target};
use softfinger::rt::stall_watch::Heartbeat;
use softfinger::rt::thread::{loop_channels, run_loop};
use softfinger::rt::truth::Truth;
use softfinger::sim::plant::{PlantTime, SimHand};
use softfinger_shared::{fault, mode};

/// The simulated hand, whose sensor read blocks while `stuck` is raised.
struct StallingHand {
    hand: SimHand,
    stuck: Arc<AtomicBool>,
}

/// Records whether the emergency stop came while the loop was stuck, and passes it on.
struct Recorder {
    inner: Arc<dyn EmergencyStop>,
    stuck: Arc<AtomicBool>,
    while_stuck: Arc<AtomicBool>,
}

impl EmergencyStop for Recorder {
    fn stop_valves(&self) {
        self.while_stuck.store(self.stuck.load(Ordering::SeqCst), Ordering::SeqCst);
        self.inner.stop_valves();
    }
}

impl ValveBank for StallingHand {
    fn write(&mut self, commands: &[ValveCommand]) -> Result<(), HardwareError> {
        self.hand.write(commands)
    }
}

impl PressureInputs for StallingHand {
    fn read(&mut self, time: &CycleTime, gauge_pa: &mut [f64]) -> Result<(), HardwareError> {
        while self.stuck.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(1));
        }
        self.hand.read(time, gauge_pa)
    }
}

impl Backend for StallingHand {
    fn emergency_stop(&self) -> Arc<dyn EmergencyStop> {
        self.hand.emergency_stop()
    }

    fn deactivate(self, vent: Duration) {
        self.hand.deactivate(vent);
    }
}

impl Truth for StallingHand {}

/// A loop on the simulated hand (in wall time) whose sensor reads block while the returned flag is
/// raised, supervised with `stall`; every finger is sent to `angle_deg`.
struct Rig {
    stuck: Arc<AtomicBool>,
    while_stuck: Arc<AtomicBool>,
    heartbeat: Arc<Heartbeat>,
    ports: LoopPorts,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    fingers: usize,
}

fn rig(stall: Duration, angle_deg: f64) -> Rig {
    let config = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
    let period_s = config.period_s();
    let fingers = config
        .fingers
        .iter()
        .map(|f| LoopFinger {
            controller: f.controller(period_s, f.controller.law, 380.0),
            safe_action: f.safe_action,
            latch_diagnosis: f.diagnosis.latch,
        })
        .collect();
    let stuck = Arc::new(AtomicBool::new(false));
    // In wall time: the plant runs on while the loop is stuck, as a finger would.
    let backend = StallingHand { hand: config.sim_hand_in(1, PlantTime::Wall), stuck: Arc::clone(&stuck) };
    let (hand, mut ports) = HandLoop::new(fingers, backend, 1, 1 << 16);
    let heartbeat = hand.heartbeat();
    let while_stuck = Arc::new(AtomicBool::new(false));
    let emergency = Arc::new(Recorder {
        inner: hand.emergency_stop(),
        stuck: Arc::clone(&stuck),
        while_stuck: Arc::clone(&while_stuck),
    });
    let (stop, mut stats_in, _stats_out) = loop_channels();
    let loop_stop = Arc::clone(&stop);
    let period_ns = (period_s * 1e9) as u64;
    let looping = std::thread::spawn(move || {
        run_loop(hand, &MonotonicClock, period_ns, &loop_stop, &mut stats_in);
    });
    let supervisor =
        Supervisor { heartbeat: Arc::clone(&heartbeat), emergency, stall, stop: Arc::clone(&stop) }.spawn().unwrap();
    for input in &mut ports.commands {
        input.write(FingerCommand {
            target: Target::Angle(angle_deg.to_radians()),
            lease_until_ns: 0,
            clear_faults: 0,
            stamp_ns: 0,
        });
    }
    let fingers = config.fingers.len();
    Rig { stuck, while_stuck, heartbeat, ports, stop, threads: vec![looping, supervisor], fingers }
}

impl Rig {
    fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        for thread in self.threads {
            thread.join().unwrap();
        }
    }
}

/// Waits on the loop's own progress, bounded so that a broken loop fails instead of hanging.
fn wait_for(what: &str, done: &dyn Fn() -> bool) {
    for _ in 0..20_000 {
        if done() {
            return;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    panic!("{what} did not happen");
}

#[test]
fn a_loop_stalled_with_k1_open_is_stopped_at_its_fill_deadline_not_its_stall_time() {
    // A stall time far beyond what an open K1 may last: only the fill deadline can stop it.
    let rig = rig(Duration::from_secs(5), 80.0);
    wait_for("K1 open", &|| rig.heartbeat.fill_deadline_ns() != 0);
    let clock = MonotonicClock;
    rig.stuck.store(true, Ordering::SeqCst);
    let stuck_ns = clock.now_ns();
    let deadline_ns = rig.heartbeat.fill_deadline_ns();
    wait_for("a trip", &|| rig.heartbeat.trips() > 0);
    let tripped_ms = (clock.now_ns() - stuck_ns) as f64 * 1e-6;
    let deadline_ms = deadline_ns.saturating_sub(stuck_ns) as f64 * 1e-6;
    println!(
        "FIGURE stall with K1 open: tripped {tripped_ms:.1} ms after the loop stuck (its fill deadline {deadline_ms:.1} ms after)"
    );
    assert!(rig.while_stuck.load(Ordering::SeqCst), "the valves were stopped while the loop was still stuck");
    // Liveness, loosely: well before the 5 s stall time.
    assert!(tripped_ms < 1000.0, "{tripped_ms} ms");
    rig.stuck.store(false, Ordering::SeqCst);
    rig.stop();
}

#[test]
fn a_stalled_loop_is_stopped_by_the_supervisor_and_faults_every_finger() {
    let rig = rig(Duration::from_millis(30), 30.0);
    let heartbeat = Arc::clone(&rig.heartbeat);
    wait_for("1000 cycles", &|| heartbeat.cycles() > 1000);
    assert_eq!(heartbeat.trips(), 0, "a loop that cycles is not stalled");

    rig.stuck.store(true, Ordering::SeqCst);
    wait_for("a trip", &|| heartbeat.trips() > 0);
    assert!(rig.while_stuck.load(Ordering::SeqCst), "the valves were stopped while the loop was still stuck");
    let stalled_at = heartbeat.cycles();
    rig.stuck.store(false, Ordering::SeqCst);
    wait_for("the loop to run again", &|| heartbeat.cycles() > stalled_at + 100);

    let mut last = None;
    while let Some(sample) = rig.ports.telemetry.pop() {
        last = Some(sample);
    }
    let sample = last.expect("telemetry after the stall");
    for f in &sample.finger[..rig.fingers] {
        assert_ne!(f.faults & fault::LOOP_STALLED, 0, "{f:?}");
        assert_eq!((f.mode, f.k1, f.k2), (mode::FAULTED, 0, 1), "{f:?}");
    }
    assert_eq!(heartbeat.trips(), 1, "one stall, one trip");
    rig.stop();
}
