//! The command-line contracts of `fingerctl` against a daemon run in this test process (on the
//! simulated hand, under an instance of its own): status JSON, set, refusals, record CSV, vent, and
//! the messages and exit codes without a daemon or with bad arguments; and, against a daemon run as
//! a process of its own, that a streaming command stops when its daemon is killed and restarted.

use std::process::{Command, Output};
use std::time::Duration;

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

fn start_daemon(instance: &str) -> std::process::Child {
    let child = softfinger_testkit::example("sim_daemon")
        .arg(instance)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    for _ in 0..400 {
        if fingerctl(instance, &["status"]).status.success() {
            return child;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    let mut child = child;
    let _ = child.kill();
    let _ = child.wait();
    panic!("no daemon on {instance}");
}

fn status_json(instance: &str) -> serde_json::Value {
    let status = fingerctl(instance, &["status", "--json"]);
    assert!(status.status.success(), "{}", text(&status.stderr));
    serde_json::from_slice(&status.stdout).unwrap()
}

#[test]
fn a_streaming_command_stops_when_its_daemon_restarts() {
    let instance = softfinger_testkit::unique_instance("restart");
    let mut first = start_daemon(&instance);
    let first_epoch = status_json(&instance)["epoch"].as_u64().unwrap();
    let sine = Command::new(env!("CARGO_BIN_EXE_fingerctl"))
        .args(["--instance", &instance, "sine", "index", "--bias-deg", "30", "--amp-deg", "5"])
        .args(["--freq-hz", "0.5", "--duration-s", "60"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let owned = |json: &serde_json::Value| json["fingers"][1]["owner_client_id"].as_u64().is_some_and(|o| o != 0);
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while !owned(&status_json(&instance)) {
        assert!(std::time::Instant::now() < deadline, "the sine never took index");
        std::thread::sleep(Duration::from_millis(20));
    }
    first.kill().unwrap();
    first.wait().unwrap();
    let mut second = start_daemon(&instance);
    let stopped = sine.wait_with_output().unwrap();
    let said = text(&stopped.stderr);
    assert_eq!(stopped.status.code(), Some(4), "{said}");
    assert!(said.contains("restarted"), "{said}");
    let json = status_json(&instance);
    assert_ne!(json["epoch"].as_u64().unwrap(), first_epoch, "a fresh epoch");
    let index = &json["fingers"][1];
    assert!(!owned(&json), "nobody commanded the new daemon's index: {index}");
    assert_eq!(index["mode"], "vented", "{index}");
    assert_eq!(index["setpoints_accepted"], 0, "{index}");
    // SIGTERM: a daemon that stops cleanly leaves nothing behind; the first one's leftovers went
    // when the second started.
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(second.id() as i32), nix::sys::signal::Signal::SIGTERM).unwrap();
    assert!(second.wait().unwrap().success(), "the second daemon stops cleanly on SIGTERM");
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
