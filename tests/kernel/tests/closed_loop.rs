//! The whole daemon on the hardware backend, closed through the kernel: `fingerd run` drives the
//! gpio-sim lines and reads the emulated ADCs, while a plant process reads those lines from
//! gpio-sim, integrates the simulated fingers (valves, chamber, bending) and writes their sensor
//! voltages into the ADCs' registers (the MCP3208's through spi-adc-sim, the ADS1115's into
//! i2c-stub). A client's setpoints must reach their angles within a loose bound; how close they
//! come is printed.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use softfinger_client::{ClientError, Hand, setpoint_kind};
use softfinger_shared::{mode, refusal};
use softfinger_tests::kernel::devices::sim_lines;
use softfinger_tests::kernel::{KERNEL_HAND, helper};

/// How close each finger's true angle must come to its target in the guest, deg (mean over a
/// round's third second): a bound of liveness, not of precision. Under TCG the loop misses periods
/// (a late wake-up stretches a valve pulse), the plant process sees the valve lines only every
/// ~0.5 ms, and a busy host starves the whole guest: the arm64 guest's error went from 0.6–1.1° on
/// an idle host to 1.95° beside two idle-priority busy loops, and past the testkit's 2° once in CI.
/// A finger wired to another's lines or not driven at all misses by its whole step (10–40°); the
/// ADCs' scaling is asserted exactly by the `adcs` tests, the precision in virtual time
/// (`daemon/tests/virtual_time.rs`). The error is printed (FIGURE).
const GUEST_TOLERANCE_DEG: f64 = 5.0;

/// One report of the plant: its time, s; the true angles, deg; its longest step since the last, ms.
struct PlantReport {
    t_s: f64,
    angles_deg: [f64; 3],
    longest_step_ms: f64,
}

/// The plant's reports, from its output.
type PlantReports = Arc<Mutex<Vec<PlantReport>>>;

fn start_plant() -> (Child, PlantReports) {
    let mut child = helper("kernel-plant").stderr(Stdio::inherit()).spawn().unwrap();
    let angles: PlantReports = Arc::default();
    let sink = Arc::clone(&angles);
    let out = BufReader::new(child.stdout.take().unwrap());
    std::thread::spawn(move || {
        for line in out.lines().map_while(Result::ok) {
            let fields: Vec<f64> = line.split_whitespace().skip(1).filter_map(|f| f.parse().ok()).collect();
            if line.starts_with("angles ") && fields.len() == 5 {
                let report = PlantReport {
                    t_s: fields[0],
                    angles_deg: [fields[1], fields[2], fields[3]],
                    longest_step_ms: fields[4],
                };
                sink.lock().unwrap().push(report);
            }
        }
    });
    (child, angles)
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn connect(instance: &str) -> Result<Hand, String> {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        match Hand::connect(instance) {
            Ok(hand) => return Ok(hand),
            Err(e) if Instant::now() > deadline => return Err(format!("no daemon on {instance}: {e}")),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// Mean |θ − target| of the plant's true angles over the `window_s` before its latest report.
fn steady_errors(angles: &PlantReports, targets: [f64; 3], window_s: f64) -> [f64; 3] {
    let reports = angles.lock().unwrap();
    let end = reports.last().expect("plant reports").t_s;
    let window: Vec<_> = reports.iter().filter(|r| r.t_s > end - window_s).collect();
    let mut errors = [0.0; 3];
    for (f, e) in errors.iter_mut().enumerate() {
        *e = window.iter().map(|r| (r.angles_deg[f] - targets[f]).abs()).sum::<f64>() / window.len() as f64;
    }
    errors
}

/// The plant's longest integration step over the `window_s` before its latest report, ms.
fn longest_plant_step_ms(angles: &PlantReports, window_s: f64) -> f64 {
    let reports = angles.lock().unwrap();
    let end = reports.last().expect("plant reports").t_s;
    reports.iter().filter(|r| r.t_s > end - window_s).map(|r| r.longest_step_ms).fold(0.0, f64::max)
}

/// Sends an angle setpoint. The emulated guest can stall for over a second (seen once in about ten
/// runs of the arm64 guest, at the first setpoint after the daemon started), and the daemon then
/// rightly refuses the setpoint as stale; it is stamped and sent again, at most twice, and the
/// retry is printed. Any other refusal is returned.
fn command_through_stalls(hand: &mut Hand, finger: &str, angle_deg: f64) -> Result<(), ClientError> {
    for _ in 0..2 {
        match hand.command(finger, setpoint_kind::ANGLE, angle_deg, 1, 0) {
            Err(ClientError::Refused { code: refusal::STALE_TIMESTAMP, reason }) => {
                println!("NOTE closed_loop: {finger} to {angle_deg}° refused as stale ({reason}); sent again");
            }
            verdict => return verdict,
        }
    }
    hand.command(finger, setpoint_kind::ANGLE, angle_deg, 1, 0)
}

type TelemetrySubscriber = softfinger_client::TelemetryStream;

/// What one round measured.
struct Round {
    /// Mean |true angle − target| over the third second, deg.
    errors: [f64; 3],
    /// Mean |daemon's estimate − target| over the third second, deg.
    estimate_errors: [f64; 3],
    estimates: u32,
    /// The plant's longest integration step over the round, ms.
    longest_plant_step_ms: f64,
    /// Periods the daemon's loop missed during the round.
    overruns: u64,
}

/// Sends every finger to 10° and holds it there for a second, so that a round starts with a step.
fn hold_at_start(hand: &mut Hand, telemetry: &TelemetrySubscriber, log: &dyn Fn() -> String) {
    for finger in ["thumb", "index", "middle"] {
        command_through_stalls(hand, finger, 10.0)
            .unwrap_or_else(|e| panic!("{finger} to 10°: {e:?}; fingerd's log:\n{}", log()));
    }
    std::thread::sleep(Duration::from_secs(1));
    while telemetry.receive().unwrap().is_some() {}
}

/// How long a round lasts, s: two seconds to settle and one measured.
const ROUND_S: f64 = 3.0;

/// Sends `targets` to thumb, index and middle, lets them settle for two seconds and measures the
/// third.
fn run_round(
    hand: &mut Hand,
    telemetry: &TelemetrySubscriber,
    angles: &PlantReports,
    targets: [f64; 3],
    log: &dyn Fn() -> String,
) -> Round {
    let overruns_before = hand.status(Duration::from_secs(2)).expect("a status").overruns;
    let sent = Instant::now();
    for (finger, angle) in ["thumb", "index", "middle"].into_iter().zip(targets) {
        command_through_stalls(hand, finger, angle)
            .unwrap_or_else(|e| panic!("{finger} to {angle}°: {e:?}; fingerd's log:\n{}", log()));
    }
    // Two seconds to settle (the simulated hand settles in 0.15 s), then the plant's true angles
    // over the last second, and the daemon's view of it.
    let mut last = None;
    let mut estimate_errors = [0.0f64; 3];
    let mut estimates = 0;
    while sent.elapsed() < Duration::from_secs_f64(ROUND_S) {
        while let Some(s) = telemetry.receive().unwrap() {
            if sent.elapsed() > Duration::from_secs(2) {
                for (f, e) in estimate_errors.iter_mut().enumerate() {
                    *e += (s.finger[f].theta_est_deg - targets[f]).abs();
                }
                estimates += 1;
            }
            last = Some(s);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let last = last.expect("telemetry");
    for (f, e) in estimate_errors.iter_mut().enumerate() {
        let finger = &last.finger[f];
        assert_eq!(finger.mode, mode::TRACKING, "finger {f} faults {:#x}; fingerd's log:\n{}", finger.faults, log());
        *e /= f64::from(estimates.max(1));
    }
    let overruns = hand.status(Duration::from_secs(2)).expect("a status").overruns - overruns_before;
    Round {
        errors: steady_errors(angles, targets, 1.0),
        estimate_errors,
        estimates,
        longest_plant_step_ms: longest_plant_step_ms(angles, ROUND_S),
        overruns,
    }
}

#[test]
fn closed_loop_setpoints_reach_their_angles_through_the_kernel() {
    softfinger::hw::gpio_valves::release_held_lines();
    let config_path = "/tmp/kernel-hand.toml";
    std::fs::write(config_path, KERNEL_HAND).unwrap();
    let (plant, angles) = start_plant();
    let _plant = Killed(plant);
    std::thread::sleep(Duration::from_millis(200));
    let fingerd = std::env::var("SOFTFINGER_FINGERD").unwrap_or_else(|_| "/bin/fingerd".into());
    let instance = "kernel";
    let log_path = "/tmp/fingerd-kernel.log";
    let daemon = Command::new(&fingerd)
        .args(["run", "--config", config_path, "--instance", instance])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log_path).unwrap())
        .spawn()
        .unwrap_or_else(|e| panic!("{fingerd}: {e}"));
    let mut daemon = Killed(daemon);
    let log = || std::fs::read_to_string(log_path).unwrap_or_default();
    let mut hand = connect(instance).unwrap_or_else(|e| panic!("{e}; fingerd's log:\n{}", log()));
    let telemetry = hand.telemetry().unwrap();

    // The daemon's first seconds in the guest, while it locks and maps its memory, are its
    // slowest: the arm64 guest has stalled for over a second then, and a round measured from there
    // missed by up to 4.8°. The rounds start once a first setpoint has been taken and held for a
    // second.
    hold_at_start(&mut hand, &telemetry, &log);

    for (round, targets) in [[30.0, 50.0, 20.0], [60.0, 15.0, 45.0]].into_iter().enumerate() {
        let result = run_round(&mut hand, &telemetry, &angles, targets, &log);
        println!(
            "FIGURE closed_loop round {round}: targets {targets:?} deg; over the third second, mean |true angle - target| {:.4} / {:.4} / {:.4} deg, mean |daemon's estimate - target| {:.4} / {:.4} / {:.4} deg ({} telemetry samples); the plant's longest step {:.1} ms, the loop's overruns {}",
            result.errors[0],
            result.errors[1],
            result.errors[2],
            result.estimate_errors[0],
            result.estimate_errors[1],
            result.estimate_errors[2],
            result.estimates,
            result.longest_plant_step_ms,
            result.overruns
        );
        for (f, e) in result.errors.iter().enumerate() {
            assert!(
                *e < GUEST_TOLERANCE_DEG,
                "round {round}, finger {f}: mean error {e:.4} deg (the plant's longest step {:.1} ms, the loop's overruns {}); fingerd's log:\n{}",
                result.longest_plant_step_ms,
                result.overruns,
                log()
            );
        }
    }

    // SIGTERM: every finger vents on its lines while the daemon shuts down, then the lines are
    // released to gpio-sim's pull (down).
    let lines = sim_lines(6);
    let values = || lines.iter().map(|l| l.value()).collect::<Vec<_>>();
    kill(Pid::from_raw(daemon.0.id() as i32), Signal::SIGTERM).unwrap();
    let signalled = Instant::now();
    let mut vented_after = None;
    while signalled.elapsed() < Duration::from_secs(5) && vented_after.is_none() {
        if values() == [0, 1, 0, 1, 0, 1] {
            vented_after = Some(signalled.elapsed());
        }
    }
    let vented_after = vented_after.expect("every finger vented after SIGTERM");
    let status = daemon.0.wait().unwrap();
    let exited_after = signalled.elapsed();
    assert!(status.success(), "fingerd exited {status:?}: {}", log());
    assert_eq!(values(), [0; 6], "released after the exit");
    println!(
        "FIGURE shutdown: vented on the lines {} us after SIGTERM, exit after {} ms",
        vented_after.as_micros(),
        exited_after.as_millis()
    );
}
