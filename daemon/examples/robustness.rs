//! Prints the robustness sweep: every plant's figures under ASMC-ESO and the hysteresis baseline,
//! what misses the targets, and the worst case of each range.
//!
//! `cargo run --release -p softfinger-daemon --example robustness [-- CORNERS INSIDE SEEDS]`

use softfinger::config::{Config, SIM_CONFIG};
use softfinger::sim::robustness::{self, RANGES};

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let (corners, inside, seeds) =
        (args.first().copied().unwrap_or(16), args.get(1).copied().unwrap_or(24), args.get(2).copied().unwrap_or(3));
    let config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("valid");
    let plants = robustness::plants(corners, inside, 7);
    let seeds: Vec<u64> = (1..=seeds as u64).collect();
    let started = std::time::Instant::now();
    let results = robustness::sweep(&config, &plants, &seeds);
    println!(
        "| plant | steady | overshoot | settling | step op/s | sine RMS | sine op/s | leak | base steady | base sine | base leak | misses |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut failing = 0;
    for r in &results {
        let (o, b) = (&r.ours, &r.baseline);
        let misses = robustness::check(r);
        failing += usize::from(!misses.is_empty());
        println!(
            "| {} | {:.4} | {:.3} | {:.3} | {:.0} | {:.4} | {:.0} | {:.4} | {:.4} | {:.4} | {:.4} | {} |",
            r.plant.name,
            o.steady_error_deg,
            o.overshoot_deg,
            o.settling_time_s,
            o.step_openings_per_s,
            o.sine_rms_error_deg,
            o.sine_openings_per_s,
            o.leak_error_deg,
            b.steady_error_deg,
            b.sine_rms_error_deg,
            b.leak_error_deg,
            misses.join("; ")
        );
    }
    println!("\n{failing} of {} plants miss a target ({:.1} s)", results.len(), started.elapsed().as_secs_f64());
    for r in results.iter().filter(|r| r.plant.name.starts_with("corner") || r.plant.name.starts_with("inside")) {
        let values: Vec<String> =
            RANGES.iter().zip(r.plant.values).map(|(range, v)| format!("{}={v:.3}", range.name)).collect();
        println!("{}: {}", r.plant.name, values.join(" "));
    }
}
