//! Prints the control-core figures that the README reports: the targets on the default plant (mean
//! over 6 seeds, ASMC-ESO and the hysteresis baseline), and how they move when the controller's model
//! of the finger is wrong, with each input shaper.
//!
//! `cargo run --release -p softfinger-daemon --example figures`

use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::control::input_shaper::ShaperKind;
use softfinger::sim::batch::{mean, openings_per_s, run_seeds};
use softfinger::sim::scenario::Scenario;

fn scenario(name: &str) -> Scenario {
    Scenario::built_in(name).expect("built in")
}

/// Step, sine and leak figures of one configuration and law.
struct Figures {
    steady: f64,
    overshoot: f64,
    settling: f64,
    openings: f64,
    sine_rms: f64,
    leak_380: f64,
    leak_420: f64,
}

fn figures(config: &Config, law: ControllerKind) -> Figures {
    let step = run_seeds(config, &scenario("step"), law, None);
    let sine = run_seeds(config, &scenario("sine"), law, None);
    let leak = |supply| mean(&run_seeds(config, &scenario("leak"), law, Some(supply)), |m| m.steady_error_deg).unwrap();
    Figures {
        steady: mean(&step, |m| m.steady_error_deg).unwrap(),
        overshoot: mean(&step, |m| m.overshoot_deg).unwrap(),
        settling: mean(&step, |m| m.settling_time_s).unwrap(),
        openings: mean(&step, openings_per_s).unwrap(),
        sine_rms: mean(&sine, |m| m.sine_rms_error_deg).unwrap(),
        leak_380: leak(380.0),
        leak_420: leak(420.0),
    }
}

fn main() {
    let config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("valid");
    let ours = figures(&config, ControllerKind::AsmcEso);
    let base = figures(&config, ControllerKind::Hysteresis);
    let lower = |a: f64, b: f64| format!("{:.0} % lower", 100.0 * (1.0 - a / b));
    println!("| metric (mean of 6 seeds) | must | stretch | asmc-eso | hysteresis |");
    println!("|---|---|---|---|---|");
    println!("| step: steady error, deg | ≤ 0.05 | ≤ 0.03 | {:.4} | {:.4} |", ours.steady, base.steady);
    println!("| step: overshoot, deg | ≤ 0.25 | ≤ 0.1 | {:.4} | {:.4} |", ours.overshoot, base.overshoot);
    println!("| step: 2 % settling, s | ≤ 0.20 | ≤ 0.16 | {:.4} | {:.4} |", ours.settling, base.settling);
    println!("| step: openings per s per valve | ≤ 80 | ≤ 40 | {:.1} | {:.1} |", ours.openings, base.openings);
    println!(
        "| sine: RMS error 1–4 s, deg | ≤ 0.10 | ≤ 0.05 | {:.4} | {:.4} ({}) |",
        ours.sine_rms,
        base.sine_rms,
        lower(ours.sine_rms, base.sine_rms)
    );
    println!(
        "| leak 380 kPa: error 1.5–2 s, deg | ≤ 0.08 | ≤ 0.04 | {:.4} | {:.4} ({}) |",
        ours.leak_380,
        base.leak_380,
        lower(ours.leak_380, base.leak_380)
    );
    println!(
        "| leak 420 kPa: error 1.5–2 s, deg | ≤ 0.08 | ≤ 0.04 | {:.4} | {:.4} ({}) |",
        ours.leak_420,
        base.leak_420,
        lower(ours.leak_420, base.leak_420)
    );

    println!();
    println!(
        "| controller's model error | shaper | step steady, deg | overshoot, deg | settling, s | sine RMS, deg | leak 380, deg |"
    );
    println!("|---|---|---|---|---|---|---|");
    type Edit = fn(&mut softfinger::config::ModelConfig);
    let cases: [(&str, Edit); 9] = [
        ("none", |_| {}),
        ("C × 0.7", |m| m.valve_conductance *= 0.7),
        ("C × 1.3", |m| m.valve_conductance *= 1.3),
        ("V × 0.7", |m| m.volume_ml *= 0.7),
        ("V × 1.5", |m| m.volume_ml *= 1.5),
        ("ωn × 0.83", |m| m.natural_hz *= 10.0 / 12.0),
        ("ωn × 1.17", |m| m.natural_hz *= 14.0 / 12.0),
        ("ζ × 0.75", |m| m.damping *= 0.75),
        ("ζ × 1.25", |m| m.damping *= 1.25),
    ];
    for shaper in [ShaperKind::Zv, ShaperKind::Zvd] {
        for (name, edit) in cases {
            let mut varied = config.clone();
            varied.fingers[0].controller.shaper = shaper;
            edit(&mut varied.fingers[0].model);
            let step = run_seeds(&varied, &scenario("step"), ControllerKind::AsmcEso, None);
            let sine = run_seeds(&varied, &scenario("sine"), ControllerKind::AsmcEso, None);
            let leak = run_seeds(&varied, &scenario("leak"), ControllerKind::AsmcEso, Some(380.0));
            println!(
                "| {name} | {shaper:?} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |",
                mean(&step, |m| m.steady_error_deg).unwrap(),
                mean(&step, |m| m.overshoot_deg).unwrap(),
                mean(&step, |m| m.settling_time_s).unwrap(),
                mean(&sine, |m| m.sine_rms_error_deg).unwrap(),
                mean(&leak, |m| m.steady_error_deg).unwrap(),
            );
        }
    }
}
