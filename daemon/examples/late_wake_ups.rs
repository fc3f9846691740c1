//! What late wake-ups of the loop do to the fingers, in virtual time: the daemon's core on the
//! simulated hand with its plant in wall time (a late wake-up lets the finger run on with its valves
//! as they were, as a real one would), the loop woken late on a deterministic share of its cycles.
//! For each pattern of late wake-ups: every finger held at a series of angles, the mean |true angle
//! − setpoint| over the last second of each 2 s hold and the largest overshoot; then the true
//! angle maps of `client/fingerctl/tests/calibrate_angle.rs` recalibrated under the same pattern, and the
//! steady error of the finger so calibrated (the simulator's step scenario). The same figures on
//! every run and machine.
//!
//! `cargo run --profile test -p softfinger-daemon --example late_wake_ups [-- CONFIG]`: the holds on
//! the hand of CONFIG (default: the built-in config/sim.toml, at 5 kHz).

use softfinger::calibrate_angle::{AngleCalibration, SETTLE_TIMEOUT_S, Settling};
use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::sim::plant::PlantTime;
use softfinger::sim::{batch, scenario::Scenario};
use softfinger_shared::setpoint_kind;
use softfinger_testkit::{
    CALIBRATION_PRESSURES_KPA, CALIBRATION_SETTLE_S, TRUE_ANGLE_MAPS, VirtualClient, VirtualDaemon,
    config_with_true_angle_maps,
};

/// A share of the cycles woken late, and by how many periods at most.
struct Pattern {
    name: &'static str,
    /// Late on `share` of the cycles (in 1/1000), by 1 to `most` periods.
    share_per_mille: u64,
    most: u64,
}

const PATTERNS: [Pattern; 5] = [
    Pattern { name: "none", share_per_mille: 0, most: 0 },
    Pattern { name: "5 % of cycles, 1-2 periods late", share_per_mille: 50, most: 2 },
    Pattern { name: "5 % of cycles, 1-5 periods late", share_per_mille: 50, most: 5 },
    Pattern { name: "8 % of cycles, 1-10 periods late", share_per_mille: 80, most: 10 },
    Pattern { name: "12.5 % of cycles, 1-300 periods late", share_per_mille: 125, most: 300 },
];

impl Pattern {
    /// How late cycle `k` wakes, periods.
    fn late(&self, k: u64) -> u64 {
        let h = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
        if self.share_per_mille > 0 && h % 1000 < self.share_per_mille { 1 + (h >> 10) % self.most } else { 0 }
    }
}

/// Runs `daemon` for `seconds` of virtual time under `pattern` from cycle `*k`, handing `each` the
/// daemon after every cycle, until it returns true.
fn run(
    daemon: &mut VirtualDaemon,
    pattern: &Pattern,
    k: &mut u64,
    seconds: f64,
    mut each: impl FnMut(&VirtualDaemon) -> bool,
) {
    let end = daemon.now_ns() + (seconds * 1e9) as u64;
    while daemon.now_ns() < end {
        daemon.cycle_late(pattern.late(*k));
        *k += 1;
        if each(daemon) {
            return;
        }
    }
}

/// Every finger through a series of angles: (mean steady error, largest overshoot), deg.
fn holds(config: &Config, pattern: &Pattern) -> (f64, f64) {
    let mut daemon = VirtualDaemon::with_plant_time(config, PlantTime::Wall, &[]);
    let mut client = VirtualClient::new(1);
    let names: Vec<String> = config.fingers.iter().map(|f| f.name.clone()).collect();
    let (mut error_sum, mut samples, mut overshoot) = (0.0, 0u64, 0.0f64);
    let mut k = 0;
    let mut previous = vec![0.0; names.len()];
    for step in 0..5 {
        let targets: Vec<f64> = (0..names.len()).map(|i| 10.0 + ((7 * step + 3 * i) % 6) as f64 * 10.0).collect();
        for (name, target) in names.iter().zip(&targets) {
            client.set_angle(&mut daemon, name, *target, 1, 0);
        }
        run(&mut daemon, pattern, &mut k, 1.0, |d| {
            for (i, target) in targets.iter().enumerate() {
                let e = d.true_angle_deg(i) - target;
                let past = if target > &previous[i] { e } else { -e };
                overshoot = overshoot.max(past);
            }
            false
        });
        run(&mut daemon, pattern, &mut k, 1.0, |d| {
            for (i, target) in targets.iter().enumerate() {
                error_sum += (d.true_angle_deg(i) - target).abs();
                samples += 1;
            }
            false
        });
        previous = targets;
    }
    (error_sum / samples as f64, overshoot)
}

/// The shipped configuration with the true maps of `client/fingerctl/tests/calibrate_angle.rs`.
fn with_true_maps() -> Config {
    Config::parse(&config_with_true_angle_maps(), "true-maps.toml").expect("a valid configuration")
}

/// Recalibrates thumb and index under `pattern`; the steady error of each so calibrated, deg.
fn recalibrated(config: &Config, pattern: &Pattern) -> Vec<f64> {
    let mut daemon = VirtualDaemon::with_plant_time(config, PlantTime::Wall, &[]);
    let mut k = 0;
    TRUE_ANGLE_MAPS
        .iter()
        .enumerate()
        .map(|(index, (name, ..))| {
            let mut client = VirtualClient::new(1 + index as u64);
            let mut calibration = AngleCalibration::new(&CALIBRATION_PRESSURES_KPA, CALIBRATION_SETTLE_S);
            while let Some(pressure_kpa) = calibration.target_kpa() {
                client.command(&mut daemon, name, setpoint_kind::PRESSURE, pressure_kpa, 1, 0).expect("accepted");
                calibration.hold_from(daemon.now_ns());
                let (mut settled, mut last_t_ns) = (None, 0);
                run(&mut daemon, pattern, &mut k, CALIBRATION_SETTLE_S + SETTLE_TIMEOUT_S, |d| {
                    let s = d.latest();
                    if s.t_ns != last_t_ns {
                        last_t_ns = s.t_ns;
                        if let Settling::Settled { .. } = calibration.sample(s.t_ns, s.finger[index].p_meas_kpa) {
                            settled = Some(s.finger[index].theta_true_deg);
                        }
                    }
                    settled.is_some()
                });
                calibration.measured(settled.expect("settled"));
            }
            client.command(&mut daemon, name, setpoint_kind::RELEASE, 0.0, 1, 0).expect("released");
            let (fit, dead_zone_mpa) = calibration.fit().expect("a fit");
            let mut calibrated = config.clone();
            calibrated.fingers.swap(0, index);
            let c = &mut calibrated.fingers[0].calibration;
            (c.mu1, c.mu2, c.dead_zone_mpa) = (fit.mu1, fit.mu2, dead_zone_mpa);
            let step = Scenario::built_in("step").expect("built in");
            let runs = batch::run_seeds(&calibrated, &step, ControllerKind::AsmcEso, None);
            batch::mean(&runs, |m| m.steady_error_deg).expect("a steady error")
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = match std::env::args().nth(1) {
        Some(path) => Config::parse(&std::fs::read_to_string(&path)?, &path)?,
        None => Config::parse(SIM_CONFIG, "sim.toml")?,
    };
    let true_maps = with_true_maps();
    println!("| late wake-ups | holds: mean steady error | largest overshoot | recalibrated thumb / index |");
    println!("|---|---|---|---|");
    for pattern in &PATTERNS {
        let (error, overshoot) = holds(&config, pattern);
        let recalibrated = recalibrated(&true_maps, pattern);
        println!(
            "| {} | {error:.4}° | {overshoot:.3}° | {:.4}° / {:.4}° |",
            pattern.name, recalibrated[0], recalibrated[1]
        );
    }
    Ok(())
}
