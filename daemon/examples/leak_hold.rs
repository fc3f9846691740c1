//! Prints the hold under leaks: the default controller holding 15, 45 and 70° at supplies of 300,
//! 400 and 500 kPa on the nominal plant while a leak opens (orifices of 0.005–0.1 of K1's C, mass
//! flows of 1–3 mg/s), against the hysteresis baseline on the same runs. Each row: the mean of
//! |θ − θ_ref| from 0.3 s after the leak opens for 1 s, the peak from its opening to that end, and
//! each valve's openings per second over that second. Simulated time: the same on every run.
//!
//! `cargo run --release -p softfinger-daemon --example leak_hold`

use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::sim::runner::{self, Row, Setup};
use softfinger::sim::scenario::{LeakEvent, Scenario, SetpointEvent};

const LEAK_AT_S: f64 = 1.0;
const SETTLE_S: f64 = 0.3;
const HOLD_S: f64 = 1.0;

/// The figures of one run.
struct Hold {
    mean_deg: f64,
    peak_deg: f64,
    openings_per_s: [f64; 2],
}

fn hold(config: &Config, law: ControllerKind, angle_deg: f64, supply_kpa: f64, leak: LeakEvent) -> Hold {
    let scenario = Scenario {
        name: Some("leak hold".into()),
        duration_s: LEAK_AT_S + SETTLE_S + HOLD_S,
        supply_kpa: Some(supply_kpa),
        setpoints: vec![SetpointEvent { at_s: 0.0, angle_deg }],
        sines: vec![],
        leaks: vec![leak],
        faults: vec![],
    };
    let setup = Setup { config, finger: &config.fingers[0], law, supply_kpa, seed: 1 };
    let (rows, _) = runner::run_collect(&setup, &scenario);
    let error = |r: &&Row| (r.theta_deg - r.theta_ref_deg).abs();
    let held: Vec<&Row> = rows.iter().filter(|r| r.t_s >= LEAK_AT_S + SETTLE_S).collect();
    let openings = |valve: fn(&Row) -> u8| {
        held.windows(2).filter(|w| valve(w[0]) == 0 && valve(w[1]) == 1).count() as f64 / HOLD_S
    };
    Hold {
        mean_deg: held.iter().map(error).sum::<f64>() / held.len() as f64,
        peak_deg: rows.iter().filter(|r| r.t_s >= LEAK_AT_S).map(|r| error(&r)).fold(0.0, f64::max),
        openings_per_s: [openings(|r| r.k1), openings(|r| r.k2)],
    }
}

fn main() {
    let config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("the shipped configuration is valid");
    let leaks = [
        ("orifice 0.005", Some(0.005), None),
        ("orifice 0.02", Some(0.02), None),
        ("orifice 0.05", Some(0.05), None),
        ("orifice 0.1", Some(0.1), None),
        ("1 mg/s", None, Some(1e-6)),
        ("2 mg/s", None, Some(2e-6)),
        ("3 mg/s", None, Some(3e-6)),
    ];
    println!("| angle | supply | leak | mean | peak | K1, K2 op/s | baseline mean | baseline peak | baseline op/s |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let (mut runs, mut worse, mut worst_mean, mut worst_peak, mut most_openings) = (0, 0, 0.0f64, 0.0f64, 0.0f64);
    for angle_deg in [15.0, 45.0, 70.0] {
        for supply_kpa in [300.0, 400.0, 500.0] {
            for (name, conductance_ratio, mass_flow_kg_s) in leaks {
                let leak = LeakEvent { at_s: LEAK_AT_S, conductance_ratio, mass_flow_kg_s };
                let ours = hold(&config, ControllerKind::AsmcEso, angle_deg, supply_kpa, leak);
                let base = hold(&config, ControllerKind::Hysteresis, angle_deg, supply_kpa, leak);
                println!(
                    "| {angle_deg}° | {supply_kpa} kPa | {name} | {:.4} | {:.3} | {:.0}, {:.0} | {:.4} | {:.3} | {:.0}, {:.0} |",
                    ours.mean_deg,
                    ours.peak_deg,
                    ours.openings_per_s[0],
                    ours.openings_per_s[1],
                    base.mean_deg,
                    base.peak_deg,
                    base.openings_per_s[0],
                    base.openings_per_s[1]
                );
                runs += 1;
                worse += usize::from(ours.mean_deg > base.mean_deg);
                worst_mean = worst_mean.max(ours.mean_deg);
                worst_peak = worst_peak.max(ours.peak_deg);
                most_openings = most_openings.max(ours.openings_per_s[0].max(ours.openings_per_s[1]));
            }
        }
    }
    println!(
        "worst: mean {worst_mean:.4}°, peak {worst_peak:.3}°, {most_openings:.0} openings/s; worse than the baseline in {worse} of {runs}"
    );
}
