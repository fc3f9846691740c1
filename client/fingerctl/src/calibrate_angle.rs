//! `fingerctl calibrate-angle`: holds a finger at each of a list of pressures (pressure setpoints,
//! under a lease that a thread renews), waits for the pressure to settle, takes the angle measured
//! on the rig (asked for on the terminal, or given with `--angles-deg`), then fits the angle map
//! with the fit of `fingerd calibrate` and prints the `[finger.calibration]` snippet and its JSON.
//! The procedure is `softfinger::calibrate_angle`'s; this drives it over iceoryx2. The finger is
//! released (to its safe action) at the end, and on any error.

use std::io::{BufRead, Write};
use std::time::{Duration, Instant};

use softfinger::calibrate;
use softfinger::calibrate_angle::{AngleCalibration, SETTLE_TIMEOUT_S, Settling};
use softfinger_client::{ClientError, Hand, LeasedFinger};

/// Lease of the held pressure, ms: a fingerctl that dies lets go within this.
const LEASE_MS: u32 = 250;

/// What the arguments say by themselves (before connecting): pressures that are numbers above
/// zero, one finite angle per pressure if angles are given, a settle time in [0, 60] s.
pub fn check_arguments(pressures_kpa: &[f64], angles_deg: Option<&[f64]>, settle_s: f64) -> Result<(), ClientError> {
    if pressures_kpa.is_empty() {
        return Err(ClientError::Input("--pressures-kpa: give at least one pressure".into()));
    }
    if let Some(bad) = pressures_kpa.iter().find(|p| !(p.is_finite() && **p > 0.0)) {
        return Err(ClientError::Input(format!("--pressures-kpa: {bad} is not a pressure above 0 kPa")));
    }
    if let Some(angles) = angles_deg {
        if angles.len() != pressures_kpa.len() {
            return Err(ClientError::Input(format!(
                "--angles-deg has {} angles for {} pressures",
                angles.len(),
                pressures_kpa.len()
            )));
        }
        if let Some(bad) = angles.iter().find(|a| !a.is_finite()) {
            return Err(ClientError::Input(format!("--angles-deg: {bad} is not a finite number")));
        }
    }
    if !(settle_s.is_finite() && (0.0..=60.0).contains(&settle_s)) {
        return Err(ClientError::Input(format!("--settle-s must lie in [0, 60] s, got {settle_s}")));
    }
    Ok(())
}

/// Runs the recalibration of `finger` (its arguments checked by `check_arguments`).
pub fn run(
    hand: &Hand,
    instance: &str,
    finger: &str,
    pressures_kpa: &[f64],
    angles_deg: Option<&[f64]>,
    settle_s: f64,
    priority: u8,
) -> Result<(), ClientError> {
    let status = hand.status(Duration::from_secs(1))?;
    let fingers = softfinger_client::json::fingers(&status).collect::<Vec<_>>();
    let Some(index) = fingers.iter().position(|f| f.name.as_str() == finger) else {
        let names: Vec<&str> = fingers.iter().map(|f| f.name.as_str()).collect();
        return Err(ClientError::Input(format!("no finger {finger:?}; the hand has {names:?}")));
    };
    let limit = fingers[index].max_pressure_kpa;
    if let Some(p) = pressures_kpa.iter().find(|p| **p > limit) {
        return Err(ClientError::Input(format!("--pressures-kpa: {p} is outside (0, {limit}] kPa, {finger}'s limit")));
    }
    let (telemetry, _) = crate::telemetry_and_names(hand)?;
    let held = LeasedFinger::hold_pressure(instance, finger, pressures_kpa[0], priority, LEASE_MS)?;
    let mut stdin = std::io::stdin().lock();
    let mut calibration = AngleCalibration::new(pressures_kpa, settle_s);
    let mut i = 0;
    while let Some(pressure_kpa) = calibration.target_kpa() {
        held.set(pressure_kpa);
        calibration.hold_from(softfinger_client::monotonic_ns());
        let settled = settle(&telemetry, index, &mut calibration, settle_s, &held)?;
        let angle = match angles_deg {
            Some(angles) => angles[i],
            None => ask(&mut stdin, finger, settled)?,
        };
        calibration.measured(angle);
        i += 1;
    }
    drop(held);
    let (fit, dead_zone_mpa) = calibration.fit().map_err(|e| ClientError::Input(e.to_string()))?;
    softfinger::config::CalibrationConfig::from_fit(&fit, dead_zone_mpa).map_err(ClientError::Input)?;
    println!("{}", calibrate::snippet(&fit, dead_zone_mpa, &format!("{finger} on the rig")));
    println!("{}", calibrate::json(&fit, dead_zone_mpa));
    Ok(())
}

/// Feeds `calibration` the finger's readings until its pressure has settled; returns it, kPa.
fn settle(
    telemetry: &softfinger_client::TelemetryStream,
    index: usize,
    calibration: &mut AngleCalibration,
    settle_s: f64,
    held: &LeasedFinger,
) -> Result<f64, ClientError> {
    let target_kpa = calibration.target_kpa().unwrap_or(0.0);
    // The telemetry's own clock decides; this only ends a wait whose telemetry stopped.
    let give_up = Instant::now() + Duration::from_secs_f64(settle_s + SETTLE_TIMEOUT_S + 5.0);
    loop {
        if let Some(failure) = held.failure() {
            return Err(failure);
        }
        while let Some(sample) = telemetry.receive()? {
            let Some(f) = sample.finger.get(index) else { continue };
            match calibration.sample(sample.t_ns, f.p_meas_kpa) {
                Settling::Waiting => {}
                Settling::Settled { pressure_kpa } => return Ok(pressure_kpa),
                Settling::TimedOut { mean_kpa } => return Err(timed_out(target_kpa, mean_kpa)),
            }
        }
        if Instant::now() > give_up {
            return Err(ClientError::Timeout(format!("telemetry while the pressure settles at {target_kpa} kPa")));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn timed_out(target_kpa: f64, mean_kpa: f64) -> ClientError {
    ClientError::Timeout(format!(
        "the pressure to settle at {target_kpa} kPa (it reads {mean_kpa:.1} kPa): a leak, or a supply below it?"
    ))
}

/// Asks for the angle measured at a pressure until a number comes.
fn ask(stdin: &mut impl BufRead, finger: &str, pressure_kpa: f64) -> Result<f64, ClientError> {
    loop {
        eprint!("{finger} holds {pressure_kpa:.1} kPa: its measured angle, degrees? ");
        let _ = std::io::stderr().flush();
        let mut line = String::new();
        let read = stdin.read_line(&mut line).map_err(|e| ClientError::Input(format!("reading the angle: {e}")))?;
        if read == 0 {
            return Err(ClientError::Input("no angle given (end of input)".into()));
        }
        match line.trim().parse::<f64>() {
            Ok(angle) if angle.is_finite() => return Ok(angle),
            _ => eprintln!("{:?} is not a number of degrees; again", line.trim()),
        }
    }
}
