//! The robustness sweep of `sim::robustness`: the default controller with the model of
//! `config/sim.toml`, on plants that differ from that model by what a real rig differs from a data
//! sheet — each range at both ends alone, random corners and random points inside all of them —
//! against the hysteresis baseline on the same plants. It asserts what the README claims: the
//! valve-life target on every plant, every target on the nominal plant, each range alone where
//! the README says it holds, and the README's envelope everywhere. It prints the whole table
//! (`-- --nocapture`; `cargo run --release -p softfinger-daemon --example robustness` prints the
//! same in the README's form).

use softfinger::config::{Config, SIM_CONFIG};
use softfinger::sim::robustness::{self, PlantResult, RANGES, SWEEP, envelope, target};

fn sweep() -> Vec<PlantResult> {
    let config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("the shipped configuration is valid");
    let plants = robustness::plants(SWEEP.corners, SWEEP.inside, SWEEP.seed);
    let seeds: Vec<u64> = (1..=SWEEP.seeds as u64).collect();
    robustness::sweep(&config, &plants, &seeds)
}

/// The ranges whose ends, alone, meet every target (README, "Robust by default").
const HOLDING_ALONE: [&str; 4] = ["critical_ratio", "valve_delay_ms", "sensor_noise_kpa", "leak_ratio"];

#[test]
#[cfg_attr(
    target_arch = "aarch64",
    ignore = "minutes of simulation under qemu-aarch64; tests/arm64/run.sh checks the simulator bit for bit against x86-64 instead (--include-ignored runs it)"
)]
fn the_default_controller_holds_over_the_sweep() {
    let results = sweep();
    for r in &results {
        let o = &r.ours;
        eprintln!("{}: {:?} misses {:?}", r.plant.name, o, robustness::check(r));
        for openings in [o.step_openings_per_s, o.sine_openings_per_s] {
            assert!(openings <= target::OPENINGS_PER_S, "{}: {openings} openings per second", r.plant.name);
        }
        assert!(o.steady_error_deg <= envelope::STEADY_ERROR_DEG, "{}: steady {}", r.plant.name, o.steady_error_deg);
        assert!(o.overshoot_deg <= envelope::OVERSHOOT_DEG, "{}: overshoot {}", r.plant.name, o.overshoot_deg);
        assert!(o.sine_rms_error_deg <= envelope::SINE_RMS_DEG, "{}: sine {}", r.plant.name, o.sine_rms_error_deg);
        assert!(o.leak_error_deg <= envelope::LEAK_ERROR_DEG, "{}: leak {}", r.plant.name, o.leak_error_deg);
    }
    // The diagnosis finds nothing on any of these healthy plants (README, "Diagnosis").
    let alarms: Vec<String> = results
        .iter()
        .filter(|r| r.ours.diagnosis_faults != 0)
        .map(|r| format!("{}: {}", r.plant.name, softfinger_shared::fault::describe(r.ours.diagnosis_faults)))
        .collect();
    assert!(alarms.is_empty(), "the diagnosis found faults on healthy plants: {alarms:#?}");
    let nominal = &results[0];
    assert_eq!(nominal.plant.name, "nominal");
    assert!(robustness::check(nominal).is_empty(), "nominal: {:?}", robustness::check(nominal));
    for (i, range) in RANGES.iter().enumerate() {
        if HOLDING_ALONE.contains(&range.name) {
            for r in robustness::alone(&results, i) {
                assert!(robustness::check(r).is_empty(), "{}: {:?}", r.plant.name, robustness::check(r));
            }
        }
    }
}
