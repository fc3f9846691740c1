//! The command-line contracts of `fingerctl` against a daemon run in this test process (on the
//! simulated hand, under an instance of its own): status JSON, set, refusals, record CSV, vent, and
//! the messages and exit codes without a daemon or with bad arguments; and, against a daemon run as
//! a process of its own, that streaming and recording commands stop, their files whole, when their
//! daemon restarts or is killed, and that a recording stopped by SIGINT or SIGTERM is whole.

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::Signal;
use nix::unistd::Pid;

use softfinger::config::{Config, SIM_CONFIG};

fn fingerctl(instance: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fingerctl")).arg("--instance").arg(instance).args(args).output().unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn fingerctl_speaks_to_a_running_daemon() {
    let instance = softfinger_testkit::unique_instance("ctl");
    let daemon_instance = instance.clone();
    let daemon = std::thread::spawn(move || {
        let config = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
        softfinger::daemon::run::run(&config, &daemon_instance, &[])
    });
    // Wait for the daemon's services.
    let mut status = fingerctl(&instance, &["status", "--json"]);
    for _ in 0..200 {
        if status.status.success() {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
        status = fingerctl(&instance, &["status", "--json"]);
    }
    assert!(status.status.success(), "{}", text(&status.stderr));
    // One iceoryx2 configuration, set explicitly: nothing of iceoryx2's own (its "No config file
    // was loaded" warning) reaches a user.
    assert_eq!(text(&status.stderr), "", "a successful status says nothing on stderr");
    let json: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    let names: Vec<&str> = json["fingers"].as_array().unwrap().iter().map(|f| f["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["thumb", "index", "middle", "ring", "little"]);

    let set = fingerctl(&instance, &["set", "index", "30"]);
    assert!(set.status.success(), "{}", text(&set.stderr));
    let refused = fingerctl(&instance, &["set", "index", "120"]);
    assert_eq!(refused.status.code(), Some(3));
    assert!(text(&refused.stderr).contains("outside index's limits"), "{}", text(&refused.stderr));

    let held = fingerctl(&instance, &["hold-pressure", "middle", "120"]);
    assert!(held.status.success(), "{}", text(&held.stderr));
    let too_high = fingerctl(&instance, &["hold-pressure", "middle", "400"]);
    assert_eq!(too_high.status.code(), Some(3), "{}", text(&too_high.stderr));
    assert!(text(&too_high.stderr).contains("kPa is outside middle's limits"), "{}", text(&too_high.stderr));
    let status = fingerctl(&instance, &["status", "--json"]);
    let json: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap();
    assert_eq!(json["fingers"][2]["mode"], "pressure");

    let scratch = softfinger_testkit::scratch();
    let dir = scratch.path();
    let csv = dir.join("rec.csv");
    let record = fingerctl(&instance, &["record", "--duration-s", "0.5", "--out", csv.to_str().unwrap()]);
    assert!(record.status.success(), "{}", text(&record.stderr));
    let recorded = std::fs::read_to_string(&csv).unwrap();
    let mut lines = recorded.lines();
    assert!(lines.next().unwrap().starts_with("finger,t_s,theta_ref_deg,theta_est_deg,p_ref_kpa,p_meas_kpa,k1,k2"));
    let rows: Vec<&str> = lines.collect();
    assert!(rows.len() > 5 * 1000, "{} rows in 0.5 s", rows.len());
    let index_ref = |r: &&str| r.strip_prefix("index,").and_then(|rest| rest.split(',').nth(1)?.parse::<f64>().ok());
    assert!(rows.iter().filter_map(index_ref).any(|deg| (deg - 30.0).abs() < 1e-9), "index's setpoint is recorded");

    let bad_lease = fingerctl(&instance, &["step", "index", "10,20", "--dwell-s", "0.1", "--lease-ms", "900"]);
    assert_eq!(bad_lease.status.code(), Some(2));
    assert!(text(&bad_lease.stderr).contains("--lease-ms"));
    let vent = fingerctl(&instance, &["vent", "--all"]);
    assert!(vent.status.success(), "{}", text(&vent.stderr));

    // Bad input is named for what it is, and nothing runs unbounded.
    let negative = fingerctl(&instance, &["set", "index", "-1"]);
    assert_eq!(negative.status.code(), Some(3), "a negative angle is a value, refused by the limits");
    assert!(text(&negative.stderr).contains("-1 deg is outside index's limits"), "{}", text(&negative.stderr));
    let sine = ["sine", "index", "--bias-deg", "10", "--amp-deg", "5", "--duration-s", "1", "--freq-hz", "1e308"];
    let fast = fingerctl(&instance, &sine);
    assert_eq!(fast.status.code(), Some(2));
    assert!(text(&fast.stderr).contains("--freq-hz must lie in (0, 250] Hz"), "{}", text(&fast.stderr));
    for args in [
        &["sine", "index", "--bias-deg", "10", "--amp-deg", "5", "--freq-hz", "1", "--duration-s", "1e308"][..],
        &["record", "--duration-s", "1e308", "--out", "/nonexistent/never-written.csv"][..],
        &["step", "index", "10,20", "--dwell-s", "1e10"][..],
        &["step", "index", "10,20", "--dwell-s", "50000"][..],
    ] {
        let long = fingerctl(&instance, args);
        assert_eq!(long.status.code(), Some(2), "{args:?}");
        assert!(text(&long.stderr).contains("(24 h)"), "{args:?}: {}", text(&long.stderr));
    }
    // A closed pipe ends fingerctl quietly (SIGPIPE), without a panic message.
    let mut piped = Command::new(env!("CARGO_BIN_EXE_fingerctl"))
        .args(["--instance", &instance, "status"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(piped.stdout.take());
    let closed = piped.wait_with_output().unwrap();
    assert!(!text(&closed.stderr).contains("panicked"), "{}", text(&closed.stderr));
    // record reports what it received and lost.
    let counted = fingerctl(&instance, &["record", "--duration-s", "0.2", "--out", csv.to_str().unwrap()]);
    assert!(text(&counted.stderr).contains(" lost) to "), "{}", text(&counted.stderr));

    let nobody = fingerctl(&format!("{instance}x"), &["status"]);
    assert_eq!(nobody.status.code(), Some(1));
    assert!(text(&nobody.stderr).contains("no fingerd is running"));

    nix::sys::signal::raise(nix::sys::signal::Signal::SIGTERM).unwrap();
    daemon.join().unwrap().expect("the daemon stops cleanly on SIGTERM");
}

/// A daemon of the tests' own (the example `sim_daemon`), killed when dropped: a test that fails
/// leaves no SCHED_FIFO daemon behind to starve the tests after it.
struct SimDaemon(Child);

impl std::ops::Deref for SimDaemon {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for SimDaemon {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for SimDaemon {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn start_daemon(instance: &str) -> SimDaemon {
    let daemon = SimDaemon(
        softfinger_testkit::example("sim_daemon")
            .arg(instance)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    for _ in 0..400 {
        if fingerctl(instance, &["status"]).status.success() {
            return daemon;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    panic!("no daemon on {instance}");
}

fn status_json(instance: &str) -> serde_json::Value {
    let status = fingerctl(instance, &["status", "--json"]);
    assert!(status.status.success(), "{}", text(&status.stderr));
    serde_json::from_slice(&status.stdout).unwrap()
}

/// A `fingerctl` command of the instance, run in the background with its stderr kept.
fn spawn(instance: &str, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_fingerctl"))
        .args(["--instance", instance])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn signal(child: &Child, signal: Signal) {
    nix::sys::signal::kill(Pid::from_raw(child.id() as i32), signal).unwrap();
}

const SINE: [&str; 9] = ["sine", "index", "--bias-deg", "30", "--amp-deg", "5", "--freq-hz", "0.5", "--duration-s"];

fn record_args(out: &Path) -> Vec<String> {
    ["record", "--duration-s", "60", "--out"].iter().map(|s| s.to_string()).chain([out.display().to_string()]).collect()
}

fn spawn_record(instance: &str, out: &Path) -> Child {
    let args = record_args(out);
    spawn(instance, &args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// Waits until the sine holds index and the recording has written rows.
fn wait_streaming(instance: &str, csv: &Path) {
    let owned = |json: &serde_json::Value| json["fingers"][1]["owner_client_id"].as_u64().is_some_and(|o| o != 0);
    let deadline = Instant::now() + Duration::from_secs(10);
    while !owned(&status_json(instance)) || std::fs::metadata(csv).map_or(0, |m| m.len()) < 64 * 1024 {
        assert!(Instant::now() < deadline, "the sine never took index, or the recording wrote nothing");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The rows of a recorded CSV: every one whole (csv refuses a row of another width), the header
/// `record`'s.
fn csv_rows(path: &Path) -> Vec<csv::StringRecord> {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.ends_with('\n'), "{} ends on a whole row", path.display());
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    assert_eq!(reader.headers().unwrap().len(), 17, "record's 17 columns");
    reader.records().collect::<Result<Vec<_>, _>>().expect("every row whole")
}

/// Waits up to `within` for a child to end; its output and how long after `since` it ended.
fn ended(mut child: Child, since: Instant, within: Duration) -> (Output, Duration) {
    while Instant::now() < since + within {
        if child.try_wait().unwrap().is_some() {
            let took = since.elapsed();
            return (child.wait_with_output().unwrap(), took);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    panic!("still running {within:?} on; it said {}", text(&out.stderr));
}

#[test]
fn a_streaming_command_and_a_recording_stop_when_their_daemon_restarts() {
    let instance = softfinger_testkit::unique_instance("restart");
    let scratch = softfinger_testkit::scratch();
    let csv = scratch.path().join("across.csv");
    let mut first = start_daemon(&instance);
    let first_epoch = status_json(&instance)["epoch"].as_u64().unwrap();
    let sine = spawn(&instance, &[&SINE[..], &["60"]].concat());
    let record = spawn_record(&instance, &csv);
    wait_streaming(&instance, &csv);
    // The clients sleep through the restart, so that the first thing they see is the new daemon
    // (awake, they would notice the first one gone before the second started: exit 5, the next test).
    signal(&sine, Signal::SIGSTOP);
    signal(&record, Signal::SIGSTOP);
    first.kill().unwrap();
    first.wait().unwrap();
    let mut second = start_daemon(&instance);
    signal(&sine, Signal::SIGCONT);
    signal(&record, Signal::SIGCONT);
    let woken = Instant::now();
    for (name, client) in [("sine", sine), ("record", record)] {
        let (stopped, took) = ended(client, woken, Duration::from_secs(10));
        let said = text(&stopped.stderr);
        println!("{name} stopped {took:?} after it woke to a restarted daemon");
        assert_eq!(stopped.status.code(), Some(4), "{name}: {said}");
        assert!(said.contains("restarted"), "{name}: {said}");
    }
    let cycles: Vec<u64> = csv_rows(&csv).iter().map(|row| row[14].parse().unwrap()).collect();
    assert!(cycles.windows(2).all(|w| w[0] <= w[1]), "the recording holds one run of the daemon");
    let json = status_json(&instance);
    assert_ne!(json["epoch"].as_u64().unwrap(), first_epoch, "a fresh epoch");
    let index = &json["fingers"][1];
    assert!(
        json["fingers"][1]["owner_client_id"].as_u64() == Some(0),
        "nobody commanded the new daemon's index: {index}"
    );
    assert_eq!(index["mode"], "vented", "{index}");
    assert_eq!(index["setpoints_accepted"], 0, "{index}");
    // SIGTERM: a daemon that stops cleanly leaves nothing behind; the first one's leftovers went
    // when the second started.
    signal(&second, Signal::SIGTERM);
    assert!(second.wait().unwrap().success(), "the second daemon stops cleanly on SIGTERM");
}

#[test]
fn streaming_and_recording_clients_stop_at_once_when_their_daemon_is_killed() {
    let instance = softfinger_testkit::unique_instance("killed");
    let scratch = softfinger_testkit::scratch();
    let csv = scratch.path().join("cut.csv");
    let mcap = scratch.path().join("cut.mcap");
    let mut daemon = start_daemon(&instance);
    let sine = spawn(&instance, &[&SINE[..], &["60"]].concat());
    let record = spawn_record(&instance, &csv);
    let record_mcap = spawn_record(&instance, &mcap);
    wait_streaming(&instance, &csv);
    daemon.kill().unwrap();
    let killed = Instant::now();
    daemon.wait().unwrap();
    for (name, client) in [("sine", sine), ("record", record), ("record mcap", record_mcap)] {
        // The bound is liveness on a loaded host; a client notices within the status silence it
        // allows (250 ms) and a look, and prints how long it took.
        let (stopped, took) = ended(client, killed, Duration::from_secs(5));
        let said = text(&stopped.stderr);
        println!("{name} stopped {took:?} after its daemon was killed");
        assert_eq!(stopped.status.code(), Some(5), "{name}: {said}");
        assert!(said.contains("has gone"), "{name}: {said}");
        if name.starts_with("record") {
            assert!(said.contains("fingerd stopped serving"), "{name} prints its summary: {said}");
        }
    }
    assert!(!csv_rows(&csv).is_empty());
    let bytes = std::fs::read(&mcap).unwrap();
    assert_eq!(mcap_summary(&bytes)["ended"], "daemon gone");
    softfinger_shared::remove_dead_nodes(&softfinger_shared::iceoryx_config(&instance).unwrap());
}

/// The messages of an MCAP recording (it must be whole: summary and footer) and its
/// `softfinger.recording` metadata.
fn mcap_summary(bytes: &[u8]) -> std::collections::BTreeMap<String, String> {
    let summary = mcap::Summary::read(bytes).expect("a readable MCAP").expect("with its summary");
    let messages = mcap::MessageStream::new(bytes).unwrap().count();
    assert!(messages > 0, "messages recorded");
    let index =
        summary.metadata_indexes.iter().find(|m| m.name == "softfinger.recording").expect("the summary metadata");
    let metadata = mcap::read::metadata(bytes, index).unwrap().metadata;
    assert!(metadata["samples"].parse::<usize>().unwrap() > 0, "{metadata:?}");
    metadata
}

#[test]
fn a_recording_stopped_by_sigint_or_sigterm_closes_its_file_whole() {
    let instance = softfinger_testkit::unique_instance("signalled");
    let scratch = softfinger_testkit::scratch();
    let (csv, mcap, csv2) =
        (scratch.path().join("run.csv"), scratch.path().join("run.mcap"), scratch.path().join("again.csv"));
    let mut daemon = start_daemon(&instance);
    let cases =
        [(Signal::SIGINT, &csv, "SIGINT"), (Signal::SIGTERM, &mcap, "SIGTERM"), (Signal::SIGTERM, &csv2, "SIGTERM")];
    for (sent, out, name) in cases {
        let record = spawn_record(&instance, out);
        let deadline = Instant::now() + Duration::from_secs(10);
        while std::fs::metadata(out).map_or(0, |m| m.len()) < 64 * 1024 {
            assert!(Instant::now() < deadline, "{name}: the recording wrote nothing");
            std::thread::sleep(Duration::from_millis(20));
        }
        signal(&record, sent);
        let (stopped, took) = ended(record, Instant::now(), Duration::from_secs(5));
        let said = text(&stopped.stderr);
        println!("{name}: {} stopped {took:?} after the signal: {said}", out.display());
        assert_eq!(stopped.status.code(), Some(0), "{name}: {said}");
        assert!(said.contains(&format!("stopped by {name} after")), "{name}: {said}");
        if out == &mcap {
            assert_eq!(mcap_summary(&std::fs::read(out).unwrap())["ended"], name);
        } else {
            let rows = csv_rows(out);
            let written: usize =
                said.split("wrote ").nth(1).and_then(|s| s.split(' ').next()).unwrap().parse().unwrap();
            assert_eq!(rows.len(), written, "the summary counts the rows of the file");
        }
    }
    signal(&daemon, Signal::SIGTERM);
    assert!(daemon.wait().unwrap().success());
}

/// The angle a 60 Hz camera on a clock `behind_s` behind would see of `finger`: the recording's
/// true angle, between its rows.
fn camera_of(rows: &[csv::StringRecord], finger: &str, behind_s: f64) -> softfinger::fit_dynamics::Series {
    let samples: Vec<(f64, f64)> =
        rows.iter().filter(|r| &r[0] == finger).map(|r| (r[1].parse().unwrap(), r[15].parse().unwrap())).collect();
    let mut camera = softfinger::fit_dynamics::Series::default();
    let mut frame_s = samples[0].0;
    for pair in samples.windows(2) {
        let ((t0, a0), (t1, a1)) = (pair[0], pair[1]);
        while frame_s < t1 {
            let angle_deg: f64 = a0 + (a1 - a0) * (frame_s - t0) / (t1 - t0);
            camera.push(frame_s - behind_s, angle_deg.to_radians()).unwrap();
            frame_s += 1.0 / 60.0;
        }
    }
    camera
}

#[test]
fn a_recording_of_steps_as_csv_and_as_mcap_feeds_the_fit_of_the_fingers_dynamics() {
    use softfinger::fit_dynamics::{self, inputs};
    let instance = softfinger_testkit::unique_instance("fit");
    let scratch = softfinger_testkit::scratch();
    let (csv, mcap) = (scratch.path().join("steps.csv"), scratch.path().join("steps.mcap"));
    let mut daemon = start_daemon(&instance);
    let recorders: Vec<Child> = [&csv, &mcap]
        .iter()
        .map(|out| spawn(&instance, &["record", "--duration-s", "4.5", "--out", out.to_str().unwrap()]))
        .collect();
    let deadline = Instant::now() + Duration::from_secs(10);
    while [&csv, &mcap].iter().any(|out| std::fs::metadata(out).map_or(0, |m| m.len()) < 16 * 1024) {
        assert!(Instant::now() < deadline, "the recordings wrote nothing");
        std::thread::sleep(Duration::from_millis(20));
    }
    let steps = fingerctl(&instance, &["step", "index", "0,40,10,60,0", "--dwell-s", "0.7"]);
    assert!(steps.status.success(), "{}", text(&steps.stderr));
    for recorder in recorders {
        let (out, _) = ended(recorder, Instant::now(), Duration::from_secs(10));
        assert!(out.status.success(), "{}", text(&out.stderr));
    }
    let config = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
    let finger = config.finger(Some("index")).unwrap();
    let camera = camera_of(&csv_rows(&csv), "index", 0.3);
    for path in [&csv, &mcap] {
        let name = path.display().to_string();
        let pressure = inputs::read_pressure(&std::fs::read(path).unwrap(), &name, "index").unwrap();
        let fitted = fit_dynamics::fit(&finger.angle_map(), &pressure, &camera, finger.dynamics())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let hz = fitted.dynamics.natural_frequency / std::f64::consts::TAU;
        // Wall time: the telemetry's clock is the loop's wake-ups, the plant's the loop's periods.
        println!(
            "{name}: {} samples; {hz:.3} Hz, ζ {:.3}, clock {:+.4} s, RMS {:.3}° over {} (the plant: 12 Hz, 0.4)",
            pressure.len(),
            fitted.dynamics.damping,
            fitted.clock_offset_s,
            fitted.rmse_deg,
            fitted.samples
        );
        assert!((hz / 12.0 - 1.0).abs() < 0.15, "{name}: {fitted:?}");
        assert!((fitted.dynamics.damping - 0.4).abs() < 0.1, "{name}: {fitted:?}");
    }
    signal(&daemon, Signal::SIGTERM);
    assert!(daemon.wait().unwrap().success());
}

#[test]
fn one_shot_commands_work_with_every_status_and_telemetry_slot_taken() {
    use softfinger_shared::limits::MAX_SUBSCRIBERS;
    let instance = softfinger_testkit::unique_instance("crowded");
    let mut daemon = start_daemon(&instance);
    // As many watchers as the daemon allows, each with a status and a telemetry subscriber.
    let watchers: Vec<_> = (0..MAX_SUBSCRIBERS)
        .map(|_| {
            let hand = softfinger_testkit::connect(&instance, Duration::from_secs(10)).unwrap();
            let telemetry = hand.telemetry().unwrap();
            (hand, telemetry)
        })
        .collect();
    let refused = fingerctl(&instance, &["status"]);
    let said = text(&refused.stderr);
    assert_eq!(refused.status.code(), Some(8), "{said}");
    assert!(
        said.contains(&format!(
            "too many status subscribers on instance {instance:?}: fingerd allows {MAX_SUBSCRIBERS}"
        )),
        "{said}"
    );
    for args in [
        &["set", "index", "30"][..],
        &["hold-pressure", "thumb", "80"],
        &["clear-fault", "index"],
        &["vent", "index"],
        &["vent", "--all"],
    ] {
        let out = fingerctl(&instance, args);
        assert!(out.status.success(), "{args:?}: {}", text(&out.stderr));
    }
    // Every finger vented and counted the vent, in a status published since.
    let (hand, _) = &watchers[0];
    let vented = |status: &softfinger_shared::Status| {
        softfinger_client::json::fingers(status)
            .all(|f| f.mode == softfinger_shared::mode::VENTED && f.owner_client_id == 0 && f.setpoints_accepted >= 1)
    };
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut status = hand.status(Duration::from_secs(1)).unwrap();
    while !vented(&status) {
        assert!(Instant::now() < deadline, "vent --all vented every finger: {status:?}");
        status = hand.status(Duration::from_secs(1)).unwrap();
    }
    drop(watchers);
    signal(&daemon, Signal::SIGTERM);
    assert!(daemon.wait().unwrap().success());
}

#[test]
fn bad_arguments_are_named_with_exit_2_before_anything_connects() {
    // No daemon serves this instance: an argument check that came after connecting would say so
    // (exit 1) instead.
    let nobody = softfinger_testkit::unique_instance("nobody");
    let sine = ["sine", "index", "--bias-deg", "30", "--amp-deg", "5", "--duration-s", "5"];
    let cases: [(Vec<&str>, &str); 12] = [
        (vec!["monitor", "--rate-hz", "1e-300"], "--rate-hz must lie in [0.1, 60]"),
        (vec!["monitor", "--rate-hz", "1e308"], "--rate-hz must lie in [0.1, 60]"),
        (vec!["foxglove", "--rate-hz", "1e-300"], "--rate-hz must lie in [0.1, 1000]"),
        (
            [&sine[..], &["--freq-hz", "0.5", "--stream-hz", "1", "--lease-ms", "50"]].concat(),
            "--lease-ms 50 lapses between",
        ),
        ([&sine[..], &["--freq-hz", "300"]].concat(), "--freq-hz must lie in (0, 250]"),
        (vec!["step", "index", "10,20", "--dwell-s", "0.1", "--lease-ms", "900"], "--lease-ms must lie in [1, 250]"),
        (vec!["step", "index", "10,20", "--dwell-s", "nan"], "--dwell-s"),
        (vec!["record", "--duration-s", "-1", "--out", "unused.csv"], "--duration-s"),
        (vec!["vent"], "give a FINGER or --all"),
        (vec!["hold-pressure", "index", "nan"], "the pressure must be a finite number"),
        (vec!["calibrate-angle", "index", "--pressures-kpa", "50,-1"], "--pressures-kpa: -1 is not a pressure"),
        (
            vec!["calibrate-angle", "index", "--pressures-kpa", "50,80", "--angles-deg", "10"],
            "--angles-deg has 1 angles",
        ),
    ];
    for (args, named) in cases {
        let out = fingerctl(&nobody, &args);
        let said = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {said}");
        assert!(said.contains(named), "{args:?} should name {named:?}: {said}");
    }
}
