//! The command-line contracts of `fingerd`: `simulate`, `calibrate` and `check-config` — files,
//! columns, exit codes and the JSON last line.

use std::path::Path;
use std::process::{Command, Output};

fn fingerd(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fingerd")).args(args).current_dir(cwd).output().expect("fingerd runs")
}

fn last_json(output: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    let last = stdout.lines().last().expect("stdout has a last line");
    serde_json::from_str(last).unwrap_or_else(|e| panic!("last line {last:?} is not JSON: {e}"))
}

fn repo_file(path: &str) -> String {
    format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn simulate_writes_csv_png_and_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let out = fingerd(&["simulate", "--scenario", "leak", "--seed", "3", "--out", "run"], dir.path());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let metrics = last_json(&out);
    assert_eq!(metrics["scenario"], "leak");
    assert_eq!(metrics["controller"], "asmc-eso");
    assert!(metrics["steady_error_deg"].as_f64().unwrap() < 0.5);

    let csv = std::fs::read_to_string(dir.path().join("run/leak.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("t_s,theta_ref_deg,theta_deg,theta_est_deg,p_ref_kpa,p_kpa,p_meas_kpa,k1,k2"),
        "{header}"
    );
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 10_000, "one row per 0.2 ms period over 2 s");
    assert!((rows[1][0] - rows[0][0] - 2e-4).abs() < 1e-12);
    assert!(rows.iter().all(|r| (r[7] == 0.0 || r[7] == 1.0) && (r[8] == 0.0 || r[8] == 1.0) && r[7] + r[8] < 2.0));
    assert!(rows.iter().all(|r| r[1] == 30.0));

    let png = std::fs::read(dir.path().join("run/leak.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn simulate_names_outputs_after_a_scenario_file_and_takes_its_supply() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = "duration_s = 1.0\nsupply_kpa = 420.0\n[[setpoint]]\nat_s = 0.0\nangle_deg = 25.0\n[[leak]]\nat_s = 0.4\nmass_flow_kg_s = 5e-7\n";
    std::fs::write(dir.path().join("my_case.toml"), scenario).unwrap();
    let out = fingerd(&["simulate", "--scenario", "my_case.toml", "--controller", "hysteresis"], dir.path());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let metrics = last_json(&out);
    assert_eq!(metrics["scenario"], "my_case");
    assert_eq!(metrics["controller"], "hysteresis");
    assert_eq!(metrics["supply_kpa"], 420.0);
    assert!(dir.path().join("my_case.csv").exists() && dir.path().join("my_case.png").exists());
}

#[test]
fn bad_scenarios_exit_2_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("duration_s = 0.0\n", "duration_s"),
        ("duration_s = 1.0\n[[setpoint]]\nat_s = 2.0\nangle_deg = 10.0\n", "setpoint[0].at_s"),
        ("duration_s = 1.0\n[[setpoint]]\nat_s = 0.0\nangle_deg = nan\n", "setpoint[0].angle_deg"),
        ("duration_s = 1.0\n[[setpoint]]\nat_s = 0.0\nangle_deg = 91.0\n", "setpoint[0].angle_deg"),
        ("duration_s = 1.0\nwind = 3\n", "wind"),
        ("duration_s = 1.0\n[[leak]]\nat_s = 0.5\nconductance_ratio = 0.1\nmass_flow_kg_s = 1e-6\n", "leak[0]"),
    ];
    for (text, key) in cases {
        std::fs::write(dir.path().join("bad.toml"), text).unwrap();
        let out = fingerd(&["simulate", "--scenario", "bad.toml"], dir.path());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text:?}: {stderr}");
        assert!(stderr.contains(key), "{text:?}: {stderr} should name {key}");
        assert!(!dir.path().join("bad.csv").exists(), "nothing is written for a bad scenario");
    }
}

#[test]
fn check_config_accepts_the_shipped_config_and_refuses_bad_ones() {
    let dir = tempfile::tempdir().unwrap();
    for shipped in ["config/sim.toml", "config/rpi-hand.toml", "tests/kernel/kernel-hand.toml"] {
        let ok = fingerd(&["check-config", &repo_file(shipped)], dir.path());
        assert_eq!(ok.status.code(), Some(0), "{shipped}: {}", String::from_utf8_lossy(&ok.stderr));
    }
    let cases = [
        ("[loop]\nrate_hz = 5000.0\nspeed = 2\n", "loop.speed", ":3:"),
        (
            "[[finger]]\nname = \"a\"\n[finger.controller]\nsliding_gain_per_s = -1.0\n",
            "finger[0].controller.sliding_gain_per_s",
            ":4:",
        ),
        ("[[finger]]\nname = \"a\"\n[[finger]]\nname = \"a\"\n", "finger[1].name", ":4:"),
        ("[[finger]]\nname = \"a_name_far_too_long_for_ipc\"\n", "finger[0].name", ":2:"),
        ("[[finger]]\nname = \"a\"\n[finger.limits]\nmax_angle_deg = 150.0\n", "finger[0].limits.max_angle_deg", ":4:"),
        ("[supply]\npressure_kpa = \"high\"\n", "supply.pressure_kpa", ":2:"),
    ];
    for (text, key, line) in cases {
        std::fs::write(dir.path().join("bad.toml"), text).unwrap();
        let out = fingerd(&["check-config", "bad.toml"], dir.path());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text:?}: {stderr}");
        assert!(stderr.contains(key) && stderr.contains(line), "{text:?}: {stderr} should name {key} at {line}");
    }
}

#[test]
fn run_on_missing_hardware_fails_at_start_naming_the_device() {
    let dir = tempfile::tempdir().unwrap();
    let hand = std::fs::read_to_string(repo_file("config/rpi-hand.toml")).unwrap();
    let absent = hand.replace("chip = \"gpiochip0\"", "chip = \"/nonexistent/gpiochip9\"");
    std::fs::write(dir.path().join("hand.toml"), absent).unwrap();
    let out =
        fingerd(&["run", "--config", "hand.toml", "--instance", &format!("cli{}", std::process::id())], dir.path());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("finger thumb") && stderr.contains("/nonexistent/gpiochip9"), "{stderr}");
}

#[test]
fn calibrate_fits_table_1_and_reports_errors_by_line() {
    let dir = tempfile::tempdir().unwrap();
    let table = "pressure_mpa,angle_deg\n0,0\n0.06,4.281\n0.08,8.191\n0.10,10.221\n0.12,17.01\n0.14,21.275\n0.16,30.634\n0.18,39.901\n0.20,46.989\n0.22,54.484\n0.24,68.077\n";
    std::fs::write(dir.path().join("table.csv"), table).unwrap();
    let out = fingerd(&["calibrate", "table.csv"], dir.path());
    assert!(out.status.success());
    let fit = last_json(&out);
    assert!((fit["mu1"].as_f64().unwrap() - 1177.64).abs() < 0.01);
    assert!((fit["mu2"].as_f64().unwrap() + 1.833).abs() < 0.001);
    assert!((fit["r2"].as_f64().unwrap() - 0.99703).abs() < 1e-5);
    assert!(fit["rmse_deg"].as_f64().unwrap() > 0.0);
    let snippet = String::from_utf8_lossy(&out.stdout);
    assert!(snippet.contains("[finger.calibration]") && snippet.contains("mu1 = 1177.6"));

    std::fs::write(dir.path().join("bad.csv"), "pressure_mpa,angle_deg\n0.1,10\n0.2,?\n").unwrap();
    let out = fingerd(&["calibrate", "bad.csv"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.csv:3"));
}

/// One case of `tests/corpus/corpus.toml`.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    file: Option<String>,
    base: Option<String>,
    replace: Option<[String; 2]>,
    special: Option<String>,
    run: String,
    refused: Option<String>,
}

/// Runs `fingerd` with `args` in `cwd`, killed if it takes over `within`: a hang fails the case.
fn fingerd_within(args: &[&str], cwd: &Path, within: std::time::Duration) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_fingerd"))
        .args(args)
        .current_dir(cwd)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("fingerd runs");
    let deadline = std::time::Instant::now() + within;
    while child.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!("fingerd {args:?} still ran after {within:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn the_adversarial_corpus_is_refused_by_name_or_runs() {
    #[derive(serde::Deserialize)]
    struct Corpus {
        case: Vec<Case>,
    }
    let corpus: Corpus =
        toml::from_str(&std::fs::read_to_string(repo_file("tests/corpus/corpus.toml")).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for (i, case) in corpus.case.iter().enumerate() {
        let input = match (&case.file, &case.base, &case.replace, case.special.as_deref()) {
            (Some(file), None, None, None) => repo_file(file),
            (None, Some(base), Some([from, to]), None) => {
                let text = std::fs::read_to_string(repo_file(base)).unwrap();
                assert!(text.contains(from.as_str()), "case {i}: {base} has no {from:?}");
                let path = dir.path().join(format!("case-{i}.toml"));
                std::fs::write(&path, text.replacen(from.as_str(), to, 1)).unwrap();
                path.display().to_string()
            }
            (None, None, None, Some("fifo")) => {
                let path = dir.path().join(format!("case-{i}.fifo"));
                assert!(Command::new("mkfifo").arg(&path).status().unwrap().success());
                path.display().to_string()
            }
            (None, None, None, Some("/dev/zero")) => "/dev/zero".to_owned(),
            _ => panic!("case {i}: give a file, a base and its replace, or a special input"),
        };
        let args: Vec<&str> = match case.run.as_str() {
            "check-config" => vec!["check-config", &input],
            "simulate" => vec!["simulate", "--scenario", &input, "--out", "out"],
            "calibrate" => vec!["calibrate", &input],
            other => panic!("case {i}: no way to run {other:?}"),
        };
        let out = fingerd_within(&args, dir.path(), std::time::Duration::from_secs(60));
        let said = String::from_utf8_lossy(&out.stderr);
        let what = case.file.as_deref().or(case.base.as_deref()).or(case.special.as_deref()).unwrap_or("?");
        assert!(!said.contains("panicked"), "case {i} ({what}) panicked: {said}");
        match &case.refused {
            Some(words) => {
                assert_eq!(out.status.code(), Some(2), "case {i} ({what}) is refused with exit 2: {said}");
                assert!(said.contains(words.as_str()), "case {i} ({what}) should say {words:?}: {said}");
            }
            None => assert!(out.status.success(), "case {i} ({what}) runs: {said}"),
        }
    }
}

#[test]
fn clean_names_an_unknown_owner_and_leaves_an_instance_of_its_own_alone() {
    let dir = tempfile::tempdir().unwrap();
    let out = fingerd(&["clean", "--instance", "cli-clean", "--owner", "no-such-user-here"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--owner: there is no user \"no-such-user-here\""));
    let shm = format!("/dev/shm/sf_cli-clean_{}", std::process::id());
    std::fs::write(&shm, b"").unwrap();
    let me = nix::unistd::User::from_uid(nix::unistd::geteuid()).unwrap().expect("this user has a name");
    let out = fingerd(&["clean", "--instance", "cli-clean", "--owner", &me.name], dir.path());
    let kept = Path::new(&shm).exists();
    let _ = std::fs::remove_file(&shm);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.stdout.is_empty() && kept, "a file of the owner's own is not removed");
}

#[test]
fn a_closed_stdout_ends_a_command_quietly_not_with_a_panic() {
    let (read, write) = nix::unistd::pipe().unwrap();
    drop(read);
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_fingerd"))
        .args(["check-config", &repo_file("config/sim.toml")])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::from(write))
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(out.status.signal(), Some(nix::sys::signal::Signal::SIGPIPE as i32), "{:?}: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// `simulate`'s CSV of steps on a finger that bends at 9.6 Hz (its model says 12), and its true
/// angle as a 60 Hz camera on a clock 0.25 s behind would give it (`t_s,angle_deg`).
fn steps_and_camera(dir: &Path) -> (String, String) {
    let config = "# a softer finger than the model\n[plant]\nfinger_natural_hz = 9.6\n\n[[finger]]\nname = \"index\"\n";
    std::fs::write(dir.join("hand.toml"), config).unwrap();
    let scenario = "name = \"steps\"\nduration_s = 4.0\n[[setpoint]]\nat_s = 0.0\nangle_deg = 0.0\n\
                    [[setpoint]]\nat_s = 0.5\nangle_deg = 50.0\n[[setpoint]]\nat_s = 1.5\nangle_deg = 15.0\n\
                    [[setpoint]]\nat_s = 2.5\nangle_deg = 60.0\n";
    std::fs::write(dir.join("steps.toml"), scenario).unwrap();
    let out = fingerd(&["simulate", "--scenario", "steps.toml", "--config", "hand.toml", "--out", "."], dir);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("steps.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (t, theta) =
        (header.iter().position(|&h| h == "t_s").unwrap(), header.iter().position(|&h| h == "theta_deg").unwrap());
    let mut camera = String::from("t_s,angle_deg\n");
    for (k, line) in lines.enumerate().filter(|(k, _)| k % 83 == 0) {
        let fields: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        assert!((fields[t] - k as f64 * 2e-4).abs() < 1e-9);
        camera += &format!("{},{}\n", fields[t] - 0.25, fields[theta]);
    }
    std::fs::write(dir.join("camera.csv"), &camera).unwrap();
    (config.to_owned(), camera)
}

#[test]
fn fit_dynamics_writes_the_fitted_bending_into_a_copy_and_prints_its_json() {
    let dir = tempfile::tempdir().unwrap();
    let (config, _) = steps_and_camera(dir.path());
    let args = ["fit-dynamics", "--record", "steps.csv", "--angles", "camera.csv", "--config", "hand.toml"];
    let out = fingerd(&[&args[..], &["--out", "fitted.toml"]].concat(), dir.path());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let fit = last_json(&out);
    for key in ["natural_hz", "damping", "clock_offset_s", "rmse_deg", "finger", "samples", "out", "angle_offset_deg"] {
        assert!(fit.get(key).is_some(), "no {key:?} in {fit}");
    }
    let natural_hz = fit["natural_hz"].as_f64().unwrap();
    assert!((natural_hz / 9.6 - 1.0).abs() < 0.05, "{fit}");
    assert!((fit["damping"].as_f64().unwrap() - 0.4).abs() < 0.03, "{fit}");
    // A camera frame every 83 periods of 0.2 ms: its times are the recording's to 1 µs.
    assert!((fit["clock_offset_s"].as_f64().unwrap() - 0.25).abs() < 1e-3, "{fit}");
    let written = std::fs::read_to_string(dir.path().join("fitted.toml")).unwrap();
    assert!(written.starts_with(&config[..config.len() - 1]), "the user's file is kept: {written}");
    assert!(written.contains(&format!("natural_hz = {natural_hz:.3}")), "{written}");
    assert_eq!(std::fs::read_to_string(dir.path().join("hand.toml")).unwrap(), config, "the original is left alone");
    let check = fingerd(&["check-config", "fitted.toml"], dir.path());
    assert!(check.status.success(), "{}", String::from_utf8_lossy(&check.stderr));
}

#[test]
fn fit_dynamics_refuses_bad_inputs_by_name_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (_, camera) = steps_and_camera(dir.path());
    let slow: String = camera.lines().enumerate().filter(|(k, _)| k % 2 == 0).map(|(_, l)| format!("{l}\n")).collect();
    std::fs::write(dir.path().join("slow.csv"), slow).unwrap();
    std::fs::write(dir.path().join("columns.csv"), "time,angle\n0,1\n").unwrap();
    std::fs::write(dir.path().join("still.csv"), "t_s,angle_deg\n0,1\n0.01,1\n").unwrap();
    let fit = |record: &str, angles: &str, finger: &str, out: &str| {
        let out = fingerd(
            &[
                "fit-dynamics",
                "--record",
                record,
                "--angles",
                angles,
                "--config",
                "hand.toml",
                "--finger",
                finger,
                "--out",
                out,
            ],
            dir.path(),
        );
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    for (record, angles, finger, out, words) in [
        ("steps.csv", "slow.csv", "index", "o.toml", "the measured angle comes at 30.1 Hz"),
        ("steps.csv", "columns.csv", "index", "o.toml", "columns.csv:1: no column \"t_s\" (columns: time,angle)"),
        ("steps.csv", "still.csv", "index", "o.toml", "the measured angle holds 2 samples"),
        ("steps.csv", "camera.csv", "thumb", "o.toml", "no finger named \"thumb\""),
        ("missing.csv", "camera.csv", "index", "o.toml", "missing.csv"),
        ("steps.csv", "camera.csv", "index", "hand.toml", "is the configuration itself"),
        ("steps.csv", "camera.csv", "index", "camera.csv", "is the --angles file"),
        ("hand.toml", "camera.csv", "index", "o.toml", "hand.toml:1: no column \"t_s\""),
    ] {
        let (code, stderr) = fit(record, angles, finger, out);
        assert_eq!(code, Some(2), "{record} {angles} {finger} {out}: {stderr}");
        assert!(stderr.contains(words), "{record} {angles} {finger} {out}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    assert!(!dir.path().join("o.toml").exists(), "a refused fit writes nothing");
}
