//! `fingerd run`'s core on the simulated hand in virtual time (`softfinger_testkit::VirtualDaemon`):
//! what the daemon achieves, asserted exactly and repeatable bit for bit, since no scheduler is
//! involved. Setpoints reach their angles and hold them (one client, three at once), priorities
//! and leases arbitrate a finger to the period, a client that stops renewing loses its finger when
//! its lease ends, a scenario's faults are found and latched (or only reported), and the status
//! counts every verdict. The same behaviours over iceoryx2, in wall time, are `daemon.rs`'s.

use softfinger::config::{Config, SIM_CONFIG};
use softfinger::daemon::housekeeping::Report;
use softfinger::sim::plant::{PlantEvent, PlantFault};
use softfinger_shared::{Telemetry, event, fault, mode, refusal, setpoint_kind};
use softfinger_testkit::{VirtualClient, VirtualDaemon};

fn sim() -> Config {
    Config::parse(SIM_CONFIG, "sim.toml").unwrap()
}

/// The mean |true angle − target| of `finger` over `seconds` of the daemon's run, deg.
fn steady_error(daemon: &mut VirtualDaemon, finger: usize, target_deg: f64, seconds: f64) -> f64 {
    let (mut sum, mut n) = (0.0, 0u32);
    daemon.run_for(seconds, |s: &Telemetry| {
        sum += (s.finger[finger].theta_true_deg - target_deg).abs();
        n += 1;
    });
    sum / f64::from(n)
}

/// How far below or above its target a finger went over `seconds`: (most below, most above), deg.
fn excursion(daemon: &mut VirtualDaemon, finger: usize, target_deg: f64, seconds: f64) -> (f64, f64) {
    let (mut below, mut above) = (0.0f64, 0.0f64);
    daemon.run_for(seconds, |s: &Telemetry| {
        let e = s.finger[finger].theta_true_deg - target_deg;
        below = below.max(-e);
        above = above.max(e);
    });
    (below, above)
}

#[test]
fn a_setpoint_reaches_its_angle_quickly_without_overshoot_and_holds_it() {
    let mut daemon = VirtualDaemon::new(&sim(), &[]);
    let mut client = VirtualClient::new(1);
    let index = daemon.finger("index");
    daemon.run(0.1);
    client.set_angle(&mut daemon, "index", 30.0, 1, 0);
    let reached = daemon
        .run_until(2.0, |s| (s.finger[index].theta_true_deg - 30.0).abs() < 0.5)
        .unwrap_or_else(|| panic!("index never came within 0.5° of 30°:\n{}", daemon.describe()));
    let (_, overshoot) = excursion(&mut daemon, index, 30.0, 1.0);
    let error = steady_error(&mut daemon, index, 30.0, 1.0);
    eprintln!("index to 30°: within 0.5° after {reached:.4} s, overshoot {overshoot:.4}°, steady error {error:.4}°");
    assert!(reached < 0.3, "{reached} s to come within 0.5°");
    assert!(overshoot < 0.3, "overshoot {overshoot}°");
    assert!(error < 0.05, "steady error {error}°");
    let latest = daemon.latest();
    assert_eq!(latest.finger[index].mode, mode::TRACKING);
    for (i, f) in latest.finger[..5].iter().enumerate() {
        if i != index {
            assert_eq!((f.mode, f.k2), (mode::VENTED, 1), "the other fingers stay vented");
            assert!(daemon.true_pressure_kpa(i) < 0.1, "finger {i} holds {} kPa", daemon.true_pressure_kpa(i));
        }
    }
}

#[test]
fn bad_setpoints_are_refused_and_counted_while_the_finger_holds() {
    let mut daemon = VirtualDaemon::new(&sim(), &[]);
    let mut client = VirtualClient::new(1);
    client.set_angle(&mut daemon, "index", 30.0, 1, 0);
    daemon.run(0.5);
    let refused = |client: &mut VirtualClient, daemon: &mut VirtualDaemon, finger: &str, value: f64| {
        client.command(daemon, finger, setpoint_kind::ANGLE, value, 1, 0).expect_err("refused").0
    };
    assert_eq!(refused(&mut client, &mut daemon, "index", f64::NAN), refusal::NOT_A_NUMBER);
    assert_eq!(refused(&mut client, &mut daemon, "index", f64::INFINITY), refusal::NOT_A_NUMBER);
    assert_eq!(refused(&mut client, &mut daemon, "index", 95.0), refusal::OUT_OF_LIMITS);
    assert_eq!(refused(&mut client, &mut daemon, "pinky", 10.0), refusal::UNKNOWN_FINGER);
    let index = daemon.finger("index");
    let error = steady_error(&mut daemon, index, 30.0, 0.5);
    assert!(error < 0.05, "the refusals moved index: {error}°");
    let status = daemon.status();
    assert_eq!((status.finger[index].setpoints_accepted, status.finger[index].setpoints_refused), (1, 3));
    assert_eq!(status.finger[index].owner_client_id, 1);
    assert!(daemon.events().contains(&event::STATUS), "the new owner raised a status event");
}

#[test]
fn three_clients_drive_three_fingers_at_once() {
    let mut daemon = VirtualDaemon::new(&sim(), &[]);
    let targets = [("thumb", 20.0), ("middle", 45.0), ("little", 60.0)];
    for (id, (finger, angle)) in (10..).zip(targets) {
        VirtualClient::new(id).set_angle(&mut daemon, finger, angle, 1, 0);
    }
    daemon.run(1.0);
    for (finger, angle) in targets {
        let i = daemon.finger(finger);
        let mut probe = MeanError::default();
        daemon.run_for(0.5, |s| probe.add(s.finger[i].theta_true_deg - angle));
        eprintln!("{finger} at {angle}°: steady error {:.4}°", probe.mean());
        // Each finger's plant has its own noise: one seed's error, not the targets' mean of six.
        assert!(probe.mean() < 0.1, "{finger}: steady error {}°\n{}", probe.mean(), daemon.describe());
        assert_eq!(
            daemon.status().finger[i].owner_client_id,
            10 + targets.iter().position(|t| t.0 == finger).unwrap() as u64
        );
    }
    assert_eq!(daemon.latest().finger[daemon.finger("index")].mode, mode::VENTED);
}

/// The mean absolute value of what it was given.
#[derive(Default)]
struct MeanError {
    sum: f64,
    n: u32,
}

impl MeanError {
    fn add(&mut self, error: f64) {
        self.sum += error.abs();
        self.n += 1;
    }

    fn mean(&self) -> f64 {
        self.sum / f64::from(self.n.max(1))
    }
}

#[test]
fn priority_and_lease_arbitrate_one_finger_to_the_period() {
    let mut daemon = VirtualDaemon::new(&sim(), &[]);
    let ring = daemon.finger("ring");
    let (mut high, mut low) = (VirtualClient::new(1), VirtualClient::new(2));
    high.set_angle(&mut daemon, "ring", 40.0, 5, 300);
    let sent_ns = daemon.now_ns();
    let code = low.command(&mut daemon, "ring", setpoint_kind::ANGLE, 10.0, 2, 0).expect_err("refused").0;
    assert_eq!(code, refusal::LOWER_PRIORITY);
    // The high-priority client stops renewing: the loop lets go of the finger in the cycle its
    // lease ends, not one later.
    let lapsed = daemon
        .run_until(1.0, |s| s.finger[ring].mode == mode::VENTED && s.finger[ring].faults & fault::LEASE_EXPIRED != 0)
        .expect("the lease ended");
    let lapsed_ns = daemon.now_ns() - sent_ns;
    eprintln!("a 300 ms lease ended the hold {lapsed_ns} ns after its setpoint ({lapsed:.4} s of running)");
    assert!(lapsed_ns >= 300_000_000 && lapsed_ns < 300_000_000 + daemon.period_ns() + 1_000_000, "{lapsed_ns} ns");
    low.set_angle(&mut daemon, "ring", 10.0, 2, 0);
    daemon.run(1.0);
    let error = steady_error(&mut daemon, ring, 10.0, 0.5);
    assert!(error < 0.05, "ring at the lower priority's 10°: {error}°\n{}", daemon.describe());
}

#[test]
fn a_client_that_stops_renewing_loses_its_finger_when_its_lease_ends() {
    let mut daemon = VirtualDaemon::new(&sim(), &[]);
    let index = daemon.finger("index");
    let mut streamer = VirtualClient::new(7);
    // A stream under a 250 ms lease, a setpoint every 20 ms, for a second; then the client dies.
    for k in 0..50 {
        let angle = 30.0 + 5.0 * (std::f64::consts::PI * f64::from(k) * 0.02).sin();
        streamer.set_angle(&mut daemon, "index", angle, 1, 250);
        daemon.run(0.02);
        assert_eq!(daemon.latest().finger[index].mode, mode::TRACKING, "renewed in time");
    }
    let last_ns = daemon.now_ns() - 20_000_000;
    daemon.run_until(1.0, |s| s.finger[index].mode == mode::VENTED).expect("index vented");
    let after_ns = daemon.now_ns() - last_ns;
    eprintln!("vented {after_ns} ns after the last setpoint (lease 250 ms)");
    assert!((250_000_000..251_000_000 + daemon.period_ns()).contains(&after_ns), "{after_ns} ns");
    assert_ne!(daemon.latest().finger[index].faults & fault::LEASE_EXPIRED, 0, "it was the lease that ended");
    daemon.run(0.5);
    assert!(daemon.true_pressure_kpa(index) < 2.0, "vented: {} kPa", daemon.true_pressure_kpa(index));
}

#[test]
fn a_valve_that_moves_no_air_is_found_and_latched_or_only_reported() {
    let k1_dead = [(0.0, 1, PlantEvent::Fault(PlantFault::K1Stuck(false)))];
    let mut latched = VirtualDaemon::new(&sim(), &k1_dead);
    let index = latched.finger("index");
    VirtualClient::new(1).set_angle(&mut latched, "index", 30.0, 1, 0);
    let found = latched
        .run_until(1.0, |s| s.finger[index].mode == mode::FAULTED && (s.finger[index].k1, s.finger[index].k2) == (0, 1))
        .expect("index faulted and vented");
    eprintln!("K1 moving no air: latched {:.1} ms after the setpoint", found * 1e3);
    assert!(found < 0.05, "{found} s");
    assert_ne!(latched.latest().finger[index].faults & fault::K1_NO_FLOW, 0);
    assert!(latched.events().contains(&event::FAULT), "a fault event");

    let mut config = sim();
    for f in &mut config.fingers {
        f.diagnosis.latch = false;
    }
    let mut reported = VirtualDaemon::new(&config, &k1_dead);
    let mut client = VirtualClient::new(1);
    client.set_angle(&mut reported, "index", 30.0, 1, 0);
    client.set_angle(&mut reported, "middle", 30.0, 1, 0);
    let found = reported
        .run_until(1.0, |s| s.finger[index].faults & fault::K1_NO_FLOW != 0)
        .expect("K1 moving no air reported");
    let f = reported.latest().finger[index];
    assert!(f.mode == mode::TRACKING && f.k1 == 1 && f.p_meas_kpa < 1.0, "asks for air that never comes: {f:?}");
    // K1 open as long as the model allows to reach the pressure limit, and no rise seen: the fill
    // guard shuts K1 (a sensor stuck low would look the same), which the diagnosis's latch does not
    // change.
    let shut = reported
        .run_until(1.0, |s| s.finger[index].faults & fault::FILL_UNSEEN != 0 && s.finger[index].k1 == 0)
        .expect("the fill guard shuts K1");
    eprintln!(
        "K1 moving no air, not latched: reported after {:.1} ms, K1 shut {:.1} ms later",
        found * 1e3,
        shut * 1e3
    );
    reported.run(1.0);
    let sample = reported.latest();
    let (index, middle) = (&sample.finger[index], &sample.finger[reported.finger("middle")]);
    assert!(index.mode == mode::TRACKING && index.k1 == 0, "not latched, K1 shut: {index:?}");
    assert_eq!((middle.mode, middle.faults), (mode::TRACKING, 0), "middle is healthy");
    assert!((middle.theta_true_deg - 30.0).abs() < 0.3, "middle at {}°", middle.theta_true_deg);
}

#[test]
fn a_fault_shows_in_the_status_the_log_and_an_event_at_once_whatever_the_decimation() {
    let mut config = sim();
    // The accepted maximum: a telemetry sample every 20 s at 5 kHz.
    config.control_loop.telemetry_decimation = 100_000;
    let k1_dead = [(0.0, 1, PlantEvent::Fault(PlantFault::K1Stuck(false)))];
    let mut daemon = VirtualDaemon::new(&config, &k1_dead);
    let index = daemon.finger("index");
    let mut client = VirtualClient::new(1);
    client.set_angle(&mut daemon, "index", 30.0, 1, 0);
    let start_ns = daemon.now_ns();
    while daemon.status().finger[index].mode != mode::FAULTED {
        assert!(daemon.now_ns() - start_ns < 50_000_000, "no fault in the status 50 ms after the setpoint");
        daemon.cycle_late(0);
    }
    let shown_ms = (daemon.now_ns() - start_ns) as f64 * 1e-6;
    eprintln!("K1 moving no air, decimation 100000: in the status {shown_ms:.1} ms after the setpoint");
    let status = daemon.status().finger[index];
    assert_ne!(status.faults & fault::K1_NO_FLOW, 0, "{}", fault::describe(status.faults));
    assert!(daemon.events().contains(&event::FAULT), "a fault event");
    let latched = daemon
        .reports()
        .iter()
        .any(|r| matches!(r, Report::Faults { finger, flags } if finger == "index" && flags & fault::K1_NO_FLOW != 0));
    assert!(latched, "a log line for the latch: {:?}", daemon.reports());
    // The clear shows at once too: a finger whose cause the safe state cannot show is tested again.
    client.command(&mut daemon, "index", setpoint_kind::CLEAR_FAULT, 0.0, 1, 0).expect("the clear accepted");
    let cleared_ns = daemon.now_ns();
    while daemon.status().finger[index].mode == mode::FAULTED {
        assert!(daemon.now_ns() - cleared_ns < 2_000_000, "still faulted 2 ms after the clear");
        daemon.cycle_late(0);
    }
    assert!(matches!(daemon.reports().last(), Some(Report::Faults { flags: 0, .. })), "{:?}", daemon.reports());
}

/// The highest true pressure of `finger` over `seconds`, kPa.
fn highest_true_pressure_kpa(daemon: &mut VirtualDaemon, finger: usize, seconds: f64) -> f64 {
    let mut highest = f64::MIN;
    let end_ns = daemon.now_ns() + (seconds * 1e9) as u64;
    while daemon.now_ns() < end_ns {
        daemon.cycle_late(0);
        highest = highest.max(daemon.true_pressure_kpa(finger));
    }
    highest
}

#[test]
fn the_pressure_never_passes_its_limit_for_lack_of_a_reading() {
    let offset = |kpa: f64| PlantFault::SensorOffset { offset_pa: kpa * 1e3 };
    // (what, the angle held, the sensor's failure at 1 s, a step after it, the diagnosis latches,
    // the fault that must name it). An offset within the reading check's reach (5 kPa, 12 σ of the
    // noise, and twice what the valves can move the pressure in each period since the last new
    // reading) passes for motion: the chamber is over-filled by at most that offset.
    let cases = [
        ("an offset of -25 kPa holding 85° (within reach)", 85.0, offset(-25.0), None, true, 0),
        ("an offset of -50 kPa holding 85°", 85.0, offset(-50.0), None, true, fault::SENSOR_JUMP),
        ("an offset of -100 kPa holding 85°", 85.0, offset(-100.0), None, true, fault::SENSOR_JUMP),
        ("an offset of -300 kPa holding 30° (it reads 0)", 30.0, offset(-300.0), None, true, fault::SENSOR_JUMP),
        ("an offset of -100 kPa, findings not latched", 85.0, offset(-100.0), None, false, fault::SENSOR_JUMP),
        ("stuck at 10°, then a step to 85°", 10.0, PlantFault::SensorStuck, Some(85.0), true, fault::K1_NO_FLOW),
        ("the same, findings not latched", 10.0, PlantFault::SensorStuck, Some(85.0), false, fault::FILL_UNSEEN),
    ];
    for (what, held_deg, failure, step_deg, latch, cause) in cases {
        let mut config = sim();
        config.fingers[1].diagnosis.latch = latch;
        let limit_kpa = config.fingers[1].limits.max_pressure_kpa;
        let mut daemon = VirtualDaemon::new(&config, &[(1.0, 1, PlantEvent::Fault(failure))]);
        let mut client = VirtualClient::new(1);
        client.set_angle(&mut daemon, "index", held_deg, 1, 0);
        let mut highest_kpa = highest_true_pressure_kpa(&mut daemon, 1, 1.2);
        if let Some(step_deg) = step_deg {
            client.set_angle(&mut daemon, "index", step_deg, 1, 0);
        }
        highest_kpa = highest_kpa.max(highest_true_pressure_kpa(&mut daemon, 1, 2.0));
        let finger = daemon.status().finger[1];
        eprintln!(
            "{what}: the true pressure at most {highest_kpa:.1} kPa (limit {limit_kpa}); {}",
            fault::describe(finger.faults)
        );
        assert!(highest_kpa <= 1.05 * limit_kpa, "{what}: {highest_kpa} kPa");
        if cause != 0 {
            assert_ne!(finger.faults & cause, 0, "{what}: {}", fault::describe(finger.faults));
        }
        assert_eq!(finger.faults & fault::K2_STUCK_OPEN, 0, "{what}: misnamed: {}", fault::describe(finger.faults));
    }
}
