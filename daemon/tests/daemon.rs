//! `fingerd run` on the simulated hand, through real iceoryx2 shared memory and in wall time, each
//! test under an instance of its own: what only processes show. The protocol (refusals with their
//! codes, replies, events), a setpoint reached (within a loose 2°, its precision is printed:
//! precision is asserted in virtual time, `virtual_time.rs`), three clients at once, priorities and
//! leases between processes, a SIGKILLed streaming client's finger vents, a subscriber that never
//! reads costs the others nothing, SIGTERM vents the hand and exits 0, a SIGKILLed daemon restarts
//! on its instance, what killed clients leave is removed. Timeouts only bound a test that would
//! otherwise hang.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use softfinger_client::{ClientError, Hand, setpoint_kind};
use softfinger_shared::{Telemetry, mode, refusal};
use softfinger_testkit::{Fingerd, LIVE_TOLERANCE_DEG, TelemetrySubscriber, example, wait_for, watch};

const FINGERD: &str = env!("CARGO_BIN_EXE_fingerd");
/// The fingers of config/sim.toml, the built-in configuration.
const FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];
/// How long a live wait may take before the test fails.
const PATIENCE: Duration = Duration::from_secs(30);

fn refusal_code(result: Result<(), ClientError>) -> u8 {
    match result {
        Err(ClientError::Refused { code, .. }) => code,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

/// Waits on `telemetry` of `daemon` for `samples` samples in a row that satisfy `done`.
fn hold_until(
    daemon: &Fingerd,
    telemetry: &TelemetrySubscriber,
    samples: u32,
    what: &str,
    mut done: impl FnMut(&Telemetry) -> bool,
) -> Telemetry {
    wait_for(telemetry, PATIENCE, samples, what, &FINGERS, &|| daemon.log(), &mut done)
}

/// Whether `finger` tracks within the live tolerance of `angle` (its true angle).
fn near(sample: &Telemetry, finger: usize, angle: f64) -> bool {
    let f = &sample.finger[finger];
    f.mode == mode::TRACKING && (f.theta_true_deg - angle).abs() < LIVE_TOLERANCE_DEG
}

/// Prints how far `finger` is from `angle` over the next 0.5 s (true angle and estimate).
fn print_precision(telemetry: &TelemetrySubscriber, what: &str, finger: usize, angle: f64) {
    let (mut truth, mut estimate, mut n) = (0.0, 0.0, 0u32);
    watch(telemetry, Duration::from_millis(500), &mut |s| {
        truth += (s.finger[finger].theta_true_deg - angle).abs();
        estimate += (s.finger[finger].theta_est_deg - angle).abs();
        n += 1;
    });
    let n = f64::from(n.max(1));
    eprintln!("FIGURE {what}: mean |true - setpoint| {:.4}°, |estimate - setpoint| {:.4}°", truth / n, estimate / n);
}

#[test]
fn a_setpoint_reaches_its_angle_bad_ones_are_refused_and_sigterm_vents() {
    let mut daemon = Fingerd::start(FINGERD, "reach", &[]);
    let mut hand = daemon.connect();
    let telemetry = hand.telemetry().unwrap();
    let events = hand.events().unwrap();
    hand.command("index", setpoint_kind::ANGLE, 30.0, 1, 0).expect("a valid setpoint is accepted");
    let mut ids = Vec::new();
    let until = Instant::now() + Duration::from_secs(10);
    while !ids.contains(&softfinger_shared::event::STATUS) && Instant::now() < until {
        ids.extend(events.wait(Duration::from_millis(100)).unwrap());
    }
    assert!(ids.contains(&softfinger_shared::event::STATUS), "the new owner raised a status event: {ids:?}");

    assert_eq!(refusal_code(hand.command("index", setpoint_kind::ANGLE, f64::NAN, 1, 0)), refusal::NOT_A_NUMBER);
    assert_eq!(refusal_code(hand.command("index", setpoint_kind::ANGLE, f64::INFINITY, 1, 0)), refusal::NOT_A_NUMBER);
    assert_eq!(refusal_code(hand.command("index", setpoint_kind::ANGLE, 95.0, 1, 0)), refusal::OUT_OF_LIMITS);
    assert_eq!(refusal_code(hand.command("pinky", setpoint_kind::ANGLE, 10.0, 1, 0)), refusal::UNKNOWN_FINGER);

    // The finger gets there and holds.
    hold_until(&daemon, &telemetry, 500, "index at 30°", |s| near(s, 1, 30.0));
    print_precision(&telemetry, "live daemon, index at 30°", 1, 30.0);
    let status = hand.status(Duration::from_secs(2)).unwrap();
    assert_eq!(status.finger[1].owner_client_id, hand.client_id());
    assert!(status.finger[1].setpoints_refused >= 3);
    assert_eq!(status.finger[0].mode, mode::VENTED, "the other fingers stay vented");

    let (exit, took, log) = daemon.terminate();
    eprintln!("SIGTERM to exit: {took:?}");
    assert!(exit.success(), "fingerd exited {exit:?}: {log}");
    assert!(log.contains("every finger vented"), "{log}");
    let ids = events.wait(Duration::from_millis(500)).unwrap();
    assert!(ids.contains(&softfinger_shared::event::SHUTDOWN), "a shutdown event: {ids:?}");
}

#[test]
fn three_clients_drive_three_fingers_at_once() {
    let daemon = Fingerd::start(FINGERD, "three", &[]);
    let observer = daemon.connect();
    let telemetry = observer.telemetry().unwrap();
    let instance = daemon.instance.clone();
    let clients: Vec<_> = [("thumb", 20.0), ("middle", 45.0), ("little", 60.0)]
        .into_iter()
        .map(|(finger, angle)| {
            let instance = instance.clone();
            std::thread::spawn(move || {
                let mut hand = softfinger_testkit::connect(&instance, PATIENCE)?;
                hand.command(finger, setpoint_kind::ANGLE, angle, 1, 0)
            })
        })
        .collect();
    for client in clients {
        if let Err(e) = client.join().expect("a client thread") {
            panic!("a client's setpoint: {e}\nfingerd's log:\n{}", daemon.log());
        }
    }
    hold_until(&daemon, &telemetry, 200, "thumb 20°, middle 45°, little 60°", |s| {
        near(s, 0, 20.0) && near(s, 2, 45.0) && near(s, 4, 60.0) && s.finger[1].mode == mode::VENTED
    });
}

#[test]
fn a_scenario_s_faults_play_on_the_running_daemon() {
    let dir = softfinger_testkit::scratch();
    let scenario = dir.path().join("faults.toml");
    std::fs::write(&scenario, "duration_s = 60.0\n[[fault]]\nat_s = 0.0\nkind = \"k1_stuck_closed\"\n").unwrap();
    // By default the findings latch: index goes to its safe action and a fault event says so.
    let latched = Fingerd::start(FINGERD, "latched", &["--scenario", scenario.to_str().unwrap(), "--finger", "index"]);
    let mut hand = latched.connect();
    let telemetry = hand.telemetry().unwrap();
    let events = hand.events().unwrap();
    hand.command("index", setpoint_kind::ANGLE, 30.0, 1, 0).unwrap();
    let sample = hold_until(&latched, &telemetry, 50, "index faulted and vented", |s| {
        s.finger[1].mode == mode::FAULTED && (s.finger[1].k1, s.finger[1].k2) == (0, 1)
    });
    // K1 moving no air, or (a loop that often wakes late, under an emulator, gives the diagnosis
    // no evidence from its late periods, while the fill guard counts them) its fill unseen; which
    // comes first in time is asserted in virtual time (`virtual_time.rs`).
    let named = softfinger_shared::fault::K1_NO_FLOW | softfinger_shared::fault::FILL_UNSEEN;
    assert_ne!(sample.finger[1].faults & named, 0, "{:?}", sample.finger[1]);
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut seen = Vec::new();
    while !seen.contains(&softfinger_shared::event::FAULT) && Instant::now() < deadline {
        seen.extend(events.wait(Duration::from_millis(100)).unwrap());
    }
    assert!(seen.contains(&softfinger_shared::event::FAULT), "a fault event: {seen:?}");

    // With `latch = false` the diagnosis reports it and does not act on it.
    let config = dir.path().join("reported.toml");
    let fingers: String =
        ["thumb", "index", "middle"].iter().map(|f| format!("[[finger]]\nname = \"{f}\"\n")).collect();
    std::fs::write(&config, format!("[finger_defaults.diagnosis]\nlatch = false\n{fingers}")).unwrap();
    let reported = Fingerd::start(
        FINGERD,
        "reported",
        &["--config", config.to_str().unwrap(), "--scenario", scenario.to_str().unwrap(), "--finger", "index"],
    );
    let mut hand = reported.connect();
    let telemetry = hand.telemetry().unwrap();
    hand.command("index", setpoint_kind::ANGLE, 30.0, 1, 0).unwrap();
    hand.command("middle", setpoint_kind::ANGLE, 30.0, 1, 0).unwrap();
    // Both, in either order: a loop that often wakes late (under an emulator) finds the fault later.
    // The diagnosis reports K1 moving no air; once K1 has been open as long as the model allows to
    // reach the pressure limit, the fill guard shuts it (a stuck sensor would look the same).
    let sample = hold_until(&reported, &telemetry, 200, "middle at 30°, index's fill reported unseen", |s| {
        near(s, 2, 30.0) && s.finger[1].faults & softfinger_shared::fault::FILL_UNSEEN != 0
    });
    let index = &sample.finger[1];
    assert!(index.k1 == 0 && index.p_meas_kpa < 1.0, "index's K1 shut by the guard: {index:?}");
    assert_eq!((index.mode, sample.finger[2].faults), (mode::TRACKING, 0), "not latched; middle is healthy");

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "duration_s = 60.0\n[[fault]]\nat_s = 0.0\nkind = \"k3_stuck\"\n").unwrap();
    let refused = Command::new(env!("CARGO_BIN_EXE_fingerd"))
        .args(["run", "--instance", "unused", "--scenario", bad.to_str().unwrap()])
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{message}");
    assert!(message.contains("bad.toml:4: fault[0].kind: unknown variant `k3_stuck`"), "{message}");
}

#[test]
fn priority_and_lease_arbitrate_one_finger() {
    let daemon = Fingerd::start(FINGERD, "arbitrate", &[]);
    let mut high = daemon.connect();
    let mut low = daemon.connect();
    let telemetry = high.telemetry().unwrap();
    // A lease that outlasts the other client's first command, which opens its ports first (0.3 s
    // did not under the arm64 emulator); when it ends, to the period, is virtual_time.rs's.
    high.command("ring", setpoint_kind::ANGLE, 40.0, 5, 3000).unwrap();
    assert_eq!(refusal_code(low.command("ring", setpoint_kind::ANGLE, 10.0, 2, 0)), refusal::LOWER_PRIORITY);
    // The high-priority client stops renewing: once its lease ends the finger vents and is free.
    hold_until(&daemon, &telemetry, 1, "ring vented at the lease's end", |s| {
        s.finger[3].mode == mode::VENTED && s.finger[3].faults & softfinger_shared::fault::LEASE_EXPIRED != 0
    });
    let deadline = Instant::now() + Duration::from_secs(10);
    while let Err(e) = low.command("ring", setpoint_kind::ANGLE, 10.0, 2, 0) {
        assert!(Instant::now() < deadline, "the lower priority never got the finger: {e}");
        std::thread::sleep(Duration::from_millis(20));
    }
    hold_until(&daemon, &telemetry, 200, "ring at the lower priority's 10°", |s| near(s, 3, 10.0));
}

#[test]
fn a_killed_streaming_client_lets_its_finger_vent() {
    let daemon = Fingerd::start(FINGERD, "killed", &[]);
    let hand = daemon.connect();
    let telemetry = hand.telemetry().unwrap();
    let mut client = example("stream_client")
        .arg(&daemon.instance)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the client process starts");
    hold_until(&daemon, &telemetry, 100, "index tracking the stream", |s| s.finger[1].mode == mode::TRACKING);
    let killed = Instant::now();
    client.kill().unwrap();
    client.wait().unwrap();
    let vented =
        hold_until(&daemon, &telemetry, 1, "index vented after the client died", |s| s.finger[1].mode == mode::VENTED);
    eprintln!("FIGURE vented {:?} after SIGKILL (lease 250 ms)", killed.elapsed());
    assert_ne!(vented.finger[1].faults & softfinger_shared::fault::LEASE_EXPIRED, 0, "it was the lease that ended");
}

#[test]
fn a_subscriber_that_never_reads_costs_the_others_nothing() {
    let daemon = Fingerd::start(FINGERD, "stalled", &[]);
    let hand = daemon.connect();
    let _stalled = hand.telemetry().unwrap();
    let reader = hand.telemetry().unwrap();
    let mut last = None;
    let mut received = 0u64;
    let mut lost = 0u64;
    watch(&reader, Duration::from_secs(2), &mut |sample| {
        if let Some(previous) = last {
            lost += sample.cycle - previous - 1;
        }
        last = Some(sample.cycle);
        received += 1;
    });
    eprintln!("received {received} samples, lost {lost}, with a stalled subscriber beside");
    assert!(received > 1000, "only {received} samples in 2 s");
    assert_eq!(lost, 0);
    let status = hand.status(Duration::from_secs(2)).unwrap();
    assert_eq!(status.telemetry_dropped, 0, "the loop never dropped a sample");
}

#[test]
fn a_sigkilled_daemon_restarts_on_its_instance() {
    let mut first = Fingerd::start(FINGERD, "restart", &[]);
    let instance = first.instance.clone();
    first.connect();
    first.kill();
    let mut second = Fingerd::start_on(FINGERD, instance, &[]);
    let mut hand = second.connect();
    hand.command("thumb", setpoint_kind::ANGLE, 25.0, 1, 0).expect("the restarted daemon serves");
    let telemetry = hand.telemetry().unwrap();
    hold_until(&second, &telemetry, 100, "thumb at 25° after the restart", |s| near(s, 0, 25.0));
    let (exit, _, log) = second.terminate();
    assert!(exit.success(), "{log}");
}

#[test]
fn replayed_stale_and_foreign_setpoints_are_refused_over_ipc() {
    use softfinger_shared::{FingerName, LegacySetpoint, PROTOCOL_VERSION, Setpoint};
    use softfinger_testkit::raw::{LegacyClient, RawCommandClient};

    let daemon = Fingerd::start(FINGERD, "raw", &[]);
    let hand = daemon.connect();
    // A raw request-response client that never notifies `command_ready`: the daemon still answers
    // it, on its interval.
    let client = RawCommandClient::open(&daemon.instance);
    let now = softfinger_client::monotonic_ns();
    let base = Setpoint {
        version: PROTOCOL_VERSION,
        kind: setpoint_kind::ANGLE,
        priority: 1,
        lease_ms: 0,
        finger: FingerName::new("ring").unwrap(),
        client_id: 0xfeed,
        sequence: 1,
        timestamp_ns: now,
        angle_deg: 20.0,
        pressure_kpa: 0.0,
        epoch: hand.epoch(),
        _reserved: 0,
    };
    let cases = [
        (base, refusal::NONE),
        (Setpoint { angle_deg: 25.0, ..base }, refusal::STALE_SEQUENCE),
        (Setpoint { sequence: 2, version: 1, ..base }, refusal::WRONG_VERSION),
        (Setpoint { sequence: 3, timestamp_ns: now - 5_000_000_000, ..base }, refusal::STALE_TIMESTAMP),
        (Setpoint { sequence: 4, kind: 77, ..base }, refusal::UNKNOWN_KIND),
        (Setpoint { sequence: 5, epoch: hand.epoch().wrapping_add(1), ..base }, refusal::DAEMON_RESTARTED),
    ];
    for (setpoint, expected) in cases {
        let reply = client.send(&setpoint);
        assert_eq!((reply.client_id, reply.sequence), (setpoint.client_id, setpoint.sequence));
        assert_eq!(reply.reason_code, expected, "{setpoint:?}: {}", reply.reason_text());
        assert_eq!(reply.epoch, hand.epoch(), "every reply names the daemon's epoch");
    }
    // The counts reach the status at its next publish (10 Hz): wait for it, as a slow machine
    // (the arm64 emulator) may take a few.
    let deadline = Instant::now() + Duration::from_secs(5);
    let status = loop {
        let status = hand.status(Duration::from_secs(2)).unwrap();
        if status.finger[3].setpoints_refused >= 5 || Instant::now() >= deadline {
            break status;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.finger[3].setpoints_accepted, 1);
    assert!(status.finger[3].setpoints_refused >= 5, "{:?}", status.finger[3]);

    // A protocol-1 client, publishing setpoints: each one is refused, with where to go instead.
    let legacy = LegacyClient::open(&daemon.instance);
    let old = LegacySetpoint {
        version: 1,
        kind: setpoint_kind::ANGLE,
        priority: 1,
        lease_ms: 0,
        finger: FingerName::new("ring").unwrap(),
        client_id: 0xbeef,
        sequence: 7,
        timestamp_ns: now,
        angle_deg: 20.0,
        pressure_kpa: 0.0,
    };
    let reply = legacy.send(&old);
    assert_eq!((reply.client_id, reply.sequence, reply.accepted), (0xbeef, 7, 0));
    assert_eq!(reply.reason_code, refusal::WRONG_VERSION);
    assert!(reply.reason_text().contains("`command`"), "{}", reply.reason_text());
}

#[test]
fn a_client_id_claimed_by_another_process_neither_frees_its_finger_nor_locks_its_owner_out() {
    use softfinger_shared::{FingerName, PROTOCOL_VERSION, Setpoint};
    use softfinger_testkit::raw::RawCommandClient;

    let daemon = Fingerd::start(FINGERD, "forged", &[]);
    let hand = daemon.connect();
    let telemetry = hand.telemetry().unwrap();
    let held = softfinger_client::LeasedFinger::hold(&daemon.instance, "ring", 30.0, 200, 250).unwrap();
    hold_until(&daemon, &telemetry, 100, "ring at 30°", |s| near(s, 3, 30.0));
    let deadline = Instant::now() + Duration::from_secs(5);
    let owner = loop {
        let owner = hand.status(Duration::from_secs(2)).unwrap().finger[3].owner_client_id;
        if owner != 0 || Instant::now() >= deadline {
            break owner;
        }
    };
    assert_ne!(owner, 0, "the status names ring's owner");
    // Another process sends under the owner's client id, with the last sequences there are.
    let forger = RawCommandClient::open(&daemon.instance);
    let forged = |kind, sequence| Setpoint {
        version: PROTOCOL_VERSION,
        kind,
        priority: 200,
        lease_ms: 0,
        finger: FingerName::new("ring").unwrap(),
        client_id: owner,
        sequence,
        timestamp_ns: softfinger_client::monotonic_ns(),
        angle_deg: 0.0,
        pressure_kpa: 0.0,
        epoch: hand.epoch(),
        _reserved: 0,
    };
    let reply = forger.send(&forged(setpoint_kind::RELEASE, u64::MAX - 1));
    assert_eq!(reply.accepted, 1, "a release is accepted from anyone: {}", reply.reason_text());
    watch(&telemetry, Duration::from_millis(300), &mut |s| {
        assert_eq!(s.finger[3].mode, mode::TRACKING, "a release under a claimed id freed the finger");
    });
    // A vent is anyone's to send; the owner's next setpoints, numbered by its own port, take the
    // finger back.
    let reply = forger.send(&forged(setpoint_kind::VENT, u64::MAX));
    assert_eq!(reply.accepted, 1, "{}", reply.reason_text());
    held.set(35.0);
    hold_until(&daemon, &telemetry, 100, "ring at 35° again, under its owner", |s| near(s, 3, 35.0));
    assert!(held.failure().is_none(), "the owner was locked out: {:?}", held.failure());
}

#[test]
fn a_leased_handle_keeps_its_finger_while_it_lives_and_releases_it_when_dropped() {
    let daemon = Fingerd::start(FINGERD, "leased", &[]);
    let hand = daemon.connect();
    let telemetry = hand.telemetry().unwrap();
    // A lease of 250 ms, as the streaming tests use: the renewing thread runs at normal priority
    // beside several SCHED_FIFO daemons on two cores, and 100 ms lapsed about once in five runs.
    let held = softfinger_client::LeasedFinger::hold(&daemon.instance, "middle", 35.0, 1, 250).unwrap();
    hold_until(&daemon, &telemetry, 200, "middle at 35°", |s| near(s, 2, 35.0));
    // Four leases long: the handle's thread renews it.
    watch(&telemetry, Duration::from_secs(1), &mut |sample| {
        assert_eq!(
            sample.finger[2].mode,
            mode::TRACKING,
            "the lease lapsed while the handle lived (faults {:#x})",
            sample.finger[2].faults
        );
    });
    held.set(20.0);
    hold_until(&daemon, &telemetry, 200, "middle at 20°", |s| near(s, 2, 20.0));
    assert!(held.failure().is_none());
    drop(held);
    hold_until(&daemon, &telemetry, 1, "middle released and vented", |s| s.finger[2].mode == mode::VENTED);
}

#[test]
fn a_second_daemon_and_a_stopped_one_are_named_for_what_they_are() {
    let mut first = Fingerd::start(FINGERD, "twice", &[]);
    let instance = first.instance.clone();
    first.connect();
    let second = Command::new(FINGERD).args(["run", "--instance", &instance]).output().unwrap();
    assert!(!second.status.success());
    let said = String::from_utf8_lossy(&second.stderr);
    assert!(said.contains(&format!("instance \"{instance}\" already has a running fingerd")), "{said}");

    let pid = first.pid();
    kill(pid, Signal::SIGSTOP).unwrap();
    let stopped = Hand::connect(&instance).map(|_| ()).unwrap_err();
    kill(pid, Signal::SIGCONT).unwrap();
    assert!(matches!(stopped, ClientError::NotResponding { .. }), "{stopped}");
    assert!(stopped.to_string().contains("is not responding"), "{stopped}");
    first.connect();
    // The pause (at least the 800 ms the client waited) is in the daemon's log once it runs again.
    let deadline = Instant::now() + Duration::from_secs(5);
    while !first.log().contains("the daemon did not run for") {
        assert!(Instant::now() < deadline, "no log line of the pause: {}", first.log());
        std::thread::sleep(Duration::from_millis(20));
    }
    let (exit, _, log) = first.terminate();
    assert!(exit.success(), "{log}");
}

#[test]
fn under_systemd_the_daemon_says_ready_and_pings_the_watchdog_while_its_loop_cycles() {
    let dir = softfinger_testkit::scratch();
    let path = dir.path().join("notify.sock");
    let socket = std::os::unix::net::UnixDatagram::bind(&path).unwrap();
    socket.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let instance = softfinger_testkit::unique_instance("notify");
    let log_path = dir.path().join("fingerd.log");
    // As systemd does: the watchdog's interval, and the pid it is meant for (the shell's, which
    // exec hands to fingerd).
    let child = Command::new("sh")
        .args(["-c", "WATCHDOG_PID=$$ exec \"$0\" run --instance \"$1\"", FINGERD, &instance])
        .env("NOTIFY_SOCKET", &path)
        .env("WATCHDOG_USEC", "200000")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log_path).unwrap())
        .spawn()
        .unwrap();
    let mut daemon = Fingerd::adopt(child, instance, &log_path, softfinger_testkit::scratch());
    let mut messages = Vec::new();
    let mut buffer = [0u8; 256];
    while messages.iter().filter(|m: &&String| m.contains("WATCHDOG=1")).count() < 3 {
        let n = socket.recv(&mut buffer).expect("a message from fingerd within 10 s");
        messages.push(String::from_utf8_lossy(&buffer[..n]).into_owned());
    }
    assert!(messages[0].contains("READY=1"), "{messages:?}");
    let (exit, _, log) = daemon.terminate();
    assert!(exit.success(), "{log}");
    let mut stopping = false;
    while let Ok(n) = socket.recv(&mut buffer) {
        stopping |= String::from_utf8_lossy(&buffer[..n]).contains("STOPPING=1");
        if stopping {
            break;
        }
    }
    assert!(stopping, "STOPPING=1 at SIGTERM");
}

/// Files of an instance in iceoryx2's directories (nodes and services, under its root path).
fn iceoryx_files(instance: &str) -> usize {
    fn count(dir: &std::path::Path, prefix: &str) -> usize {
        let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
        entries
            .flatten()
            .map(|entry| {
                let path = entry.path();
                let own = usize::from(entry.file_name().to_string_lossy().contains(prefix));
                if path.is_dir() { own + count(&path, prefix) } else { own }
            })
            .sum()
    }
    let config = softfinger_shared::iceoryx_config(instance).unwrap();
    let root = config.global.root_path().to_string();
    count(std::path::Path::new(&root), &format!("sf_{instance}_"))
}

#[test]
fn the_daemon_removes_what_killed_clients_leave_while_it_runs() {
    let daemon = Fingerd::start(FINGERD, "leftovers", &[]);
    daemon.connect();
    let before = iceoryx_files(&daemon.instance);
    // Six rounds of ten clients (the daemon serves at most 16 status subscribers at once), each
    // connected, then SIGKILLed.
    let mut with_clients = 0;
    for _ in 0..6 {
        let mut clients: Vec<_> = (0..10)
            .map(|_| {
                example("idle_client")
                    .arg(&daemon.instance)
                    .stdout(Stdio::piped())
                    .stderr(Stdio::null())
                    .spawn()
                    .expect("a client process starts")
            })
            .collect();
        for client in &mut clients {
            let stdout = std::io::BufReader::new(client.stdout.take().unwrap());
            let said = std::io::BufRead::lines(stdout).next().and_then(Result::ok);
            assert_eq!(said.as_deref(), Some("connected"), "a client did not connect");
        }
        with_clients = with_clients.max(iceoryx_files(&daemon.instance));
        for client in &mut clients {
            client.kill().unwrap();
            client.wait().unwrap();
        }
    }
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut left = iceoryx_files(&daemon.instance);
    while left > before + 3 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(200));
        left = iceoryx_files(&daemon.instance);
    }
    eprintln!(
        "iceoryx2 files: {before} with the daemon, {with_clients} with 60 clients, {left} after they were killed"
    );
    assert!(with_clients > before + 10, "the clients had files of their own ({with_clients} vs {before})");
    assert!(left <= before + 3, "{left} files left 20 s after 60 clients were killed (daemon alone: {before})");
}
