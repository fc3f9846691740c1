//! Prints the robustness sweep: every plant's figures under ASMC-ESO and the hysteresis baseline,
//! what misses the targets, and the worst case of each range (the README's table).
//!
//! `cargo run --release -p softfinger-daemon --example robustness [-- CORNERS INSIDE SEEDS]`
//! (defaults: the sweep of `tests/tests/robustness.rs`).

use softfinger::config::{Config, SIM_CONFIG};
use softfinger::sim::robustness::{self, RANGES, Worst};

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let arg = |i: usize, default: usize| args.get(i).copied().unwrap_or(default);
    let (corners, inside, seeds) =
        (arg(0, robustness::SWEEP.corners), arg(1, robustness::SWEEP.inside), arg(2, robustness::SWEEP.seeds));
    let config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("the shipped configuration is valid");
    let plants = robustness::plants(corners, inside, robustness::SWEEP.seed);
    let seeds: Vec<u64> = (1..=seeds as u64).collect();
    let started = std::time::Instant::now();
    let results = robustness::sweep(&config, &plants, &seeds);
    println!(
        "| plant | steady | overshoot | settling | step op/s | sine RMS | sine op/s | leak | baseline steady | baseline sine | baseline leak | misses |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &results {
        let (o, b) = (&r.ours, &r.baseline);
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
            robustness::check(r).join("; ")
        );
    }
    println!();
    println!(
        "| range (alone, at both ends) | plants missing a target | worst steady, deg | worst overshoot, deg | worst sine RMS, deg | worst leak error, deg | most openings/s |"
    );
    println!("|---|---|---|---|---|---|---|");
    let row = |name: &str, w: Worst| {
        println!(
            "| {name} | {} of {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} |",
            w.missing,
            w.plants,
            w.steady_error_deg,
            w.overshoot_deg,
            w.sine_rms_error_deg,
            w.leak_error_deg,
            w.openings_per_s
        )
    };
    row("none (nominal)", robustness::worst(results.iter().take(1)));
    for (i, range) in RANGES.iter().enumerate() {
        row(&format!("{} {}–{}", range.name, range.low, range.high), robustness::worst(robustness::alone(&results, i)));
    }
    row("all combined (corners and inside points)", robustness::worst(robustness::combined(&results)));
    let worse: Vec<String> = results
        .iter()
        .filter(|r| {
            let (o, b) = (&r.ours, &r.baseline);
            o.steady_error_deg > b.steady_error_deg
                || o.sine_rms_error_deg > b.sine_rms_error_deg
                || o.leak_error_deg > b.leak_error_deg
        })
        .map(|r| r.plant.name.clone())
        .collect();
    println!(
        "\nworse than the hysteresis baseline on steady, sine or leak error: {} of {} plants",
        worse.len(),
        results.len()
    );
    println!("{} plants, {} seeds each, {:.1} s", results.len(), seeds.len(), started.elapsed().as_secs_f64());
    for r in robustness::combined(&results) {
        let values: Vec<String> =
            RANGES.iter().zip(r.plant.values).map(|(range, v)| format!("{}={v:.3}", range.name)).collect();
        println!("{}: {}", r.plant.name, values.join(" "));
    }
}
