//! Recalibrating fingers whose simulated plants bend along true angle maps other than their
//! calibration (`[finger.plant]` of two fingers): each prompt for an angle is answered with the
//! plant's true angle, as a person with a protractor would, then the fitted calibration runs on
//! the same plant and the finger must go where it is told. In virtual time (the procedure of
//! `fingerctl calibrate-angle` on `VirtualDaemon`) this is asserted to 0.1°, bit for bit the same on
//! every run; `fingerctl calibrate-angle` itself, against a live daemon, must give a calibration
//! good to the live tolerance and prints how good.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::Duration;

use softfinger::calibrate_angle::{AngleCalibration, SETTLE_TIMEOUT_S, Settling};
use softfinger::config::{Config, ControllerKind};
use softfinger::sim::{batch, scenario::Scenario};
use softfinger_client::Hand;
use softfinger_shared::setpoint_kind;
use softfinger_testkit::{
    CALIBRATION_PRESSURES_KPA, CALIBRATION_SETTLE_S, LIVE_TOLERANCE_DEG, TRUE_ANGLE_MAPS, VirtualClient, VirtualDaemon,
    config_with_true_angle_maps,
};

/// How close the finger recalibrated in virtual time must hold its angle, deg.
const STEADY_ERROR_BOUND_DEG: f64 = 0.1;

/// The steady error of the step scenario on finger `index`'s plant, calibrated as given (mean
/// over the seeds of `batch::SEEDS`).
fn steady_error(config: &Config, index: usize, calibration: Option<(f64, f64, f64)>) -> f64 {
    let mut config = config.clone();
    config.fingers.swap(0, index);
    if let Some((mu1, mu2, dead_zone_mpa)) = calibration {
        let c = &mut config.fingers[0].calibration;
        (c.mu1, c.mu2, c.dead_zone_mpa) = (mu1, mu2, dead_zone_mpa);
    }
    let runs = batch::run_seeds(&config, &Scenario::built_in("step").unwrap(), ControllerKind::AsmcEso, None);
    batch::mean(&runs, |m| m.steady_error_deg).unwrap()
}

fn connect(instance: &str) -> Hand {
    for _ in 0..200 {
        if let Ok(hand) = Hand::connect(instance) {
            return hand;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    panic!("no daemon on {instance}");
}

/// Runs `fingerctl calibrate-angle` on `finger`, answering with its true angle; returns the fit.
fn calibrate(instance: &str, finger: &str, index: usize) -> (f64, f64, f64) {
    let hand = connect(instance);
    let pressures = CALIBRATION_PRESSURES_KPA.map(|p| p.to_string()).join(",");
    let telemetry = hand.telemetry().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_fingerctl"))
        .args(["--instance", instance, "calibrate-angle", finger, "--pressures-kpa", &pressures])
        .args(["--settle-s", &CALIBRATION_SETTLE_S.to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut answers = child.stdin.take().unwrap();
    let mut prompts = BufReader::new(child.stderr.take().unwrap());
    let (mut prompt, mut answered) = (Vec::new(), 0);
    // A prompt ends in "? " without a newline: read up to the '?'.
    while prompts.read_until(b'?', &mut prompt).unwrap() > 0 {
        let asked = String::from_utf8_lossy(&prompt).contains("measured angle");
        prompt.clear();
        if !asked {
            continue;
        }
        let mut true_angle = f64::NAN;
        while let Some(sample) = telemetry.receive().unwrap() {
            true_angle = sample.finger[index].theta_true_deg;
        }
        writeln!(answers, "{true_angle}").unwrap();
        answered += 1;
    }
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success(), "fingerctl calibrate-angle {finger} failed");
    assert_eq!(answered, 6, "one prompt per pressure");
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert!(stdout.contains("[finger.calibration]"), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    (json["mu1"].as_f64().unwrap(), json["mu2"].as_f64().unwrap(), json["dead_zone_mpa"].as_f64().unwrap())
}

/// Runs the procedure of `fingerctl calibrate-angle` on `finger` of a virtual daemon, answering
/// with its true angle; returns the fit.
fn calibrate_in_virtual_time(daemon: &mut VirtualDaemon, finger: &str) -> (f64, f64, f64) {
    let index = daemon.finger(finger);
    let mut client = VirtualClient::new(1 + index as u64);
    let mut calibration = AngleCalibration::new(&CALIBRATION_PRESSURES_KPA, CALIBRATION_SETTLE_S);
    while let Some(pressure_kpa) = calibration.target_kpa() {
        client.command(daemon, finger, setpoint_kind::PRESSURE, pressure_kpa, 1, 0).expect("a pressure to hold");
        calibration.hold_from(daemon.now_ns());
        let mut settled = None;
        daemon.run_until(CALIBRATION_SETTLE_S + SETTLE_TIMEOUT_S, |s| {
            settled = match calibration.sample(s.t_ns, s.finger[index].p_meas_kpa) {
                Settling::Waiting => None,
                done => Some((done, s.finger[index].theta_true_deg)),
            };
            settled.is_some()
        });
        match settled {
            Some((Settling::Settled { .. }, true_angle_deg)) => calibration.measured(true_angle_deg),
            other => panic!("{finger} at {pressure_kpa} kPa: {other:?}\n{}", daemon.describe()),
        }
    }
    client.command(daemon, finger, setpoint_kind::RELEASE, 0.0, 1, 0).expect("released");
    let (fit, dead_zone_mpa) = calibration.fit().expect("a calibration");
    (fit.mu1, fit.mu2, dead_zone_mpa)
}

#[test]
fn a_finger_recalibrated_in_virtual_time_goes_where_it_is_told() {
    let config = Config::parse(&config_with_true_angle_maps(), "true-maps.toml").unwrap();
    let mut daemon = VirtualDaemon::new(&config, &[]);
    let fits: Vec<_> = TRUE_ANGLE_MAPS.iter().map(|(name, ..)| calibrate_in_virtual_time(&mut daemon, name)).collect();
    for (i, ((name, mu1, mu2, dead_zone), fitted)) in TRUE_ANGLE_MAPS.into_iter().zip(fits).enumerate() {
        let (before, after) = (steady_error(&config, i, None), steady_error(&config, i, Some(fitted)));
        eprintln!(
            "virtual time, {name}: true map ({mu1:.1}, {mu2:.2}, {dead_zone}), fitted {fitted:?}; steady error {before:.3}° → {after:.4}°"
        );
        assert!(after <= STEADY_ERROR_BOUND_DEG, "{name}: steady error {after}° after recalibration (was {before}°)");
    }
}

#[test]
fn fingerctl_calibrate_angle_recalibrates_a_finger_of_a_live_daemon() {
    let config = Config::parse(&config_with_true_angle_maps(), "true-maps.toml").unwrap();
    let instance = softfinger_testkit::unique_instance("cal");
    let (daemon_instance, daemon_config) = (instance.clone(), config.clone());
    let daemon = std::thread::spawn(move || softfinger::daemon::run::run(&daemon_config, &daemon_instance, &[]));
    let fits: Vec<_> =
        TRUE_ANGLE_MAPS.iter().enumerate().map(|(i, (name, ..))| calibrate(&instance, name, i)).collect();
    nix::sys::signal::raise(nix::sys::signal::Signal::SIGTERM).unwrap();
    daemon.join().unwrap().expect("the daemon stops cleanly on SIGTERM");

    for (i, ((name, mu1, mu2, dead_zone), fitted)) in TRUE_ANGLE_MAPS.into_iter().zip(fits).enumerate() {
        let (before, after) = (steady_error(&config, i, None), steady_error(&config, i, Some(fitted)));
        eprintln!(
            "FIGURE live daemon, {name}: true map ({mu1:.1}, {mu2:.2}, {dead_zone}), fitted {fitted:?}; steady error {before:.3}° → {after:.4}°"
        );
        assert!(after <= LIVE_TOLERANCE_DEG, "{name}: steady error {after}° after recalibration (was {before}°)");
    }
}
