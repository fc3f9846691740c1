//! `fingerd commission` on simulated plants that differ from the configuration's model (each range
//! of the robustness sweep at both ends alone, and random combinations), against the plant's
//! truth. The finger's natural frequency and damping are left at the model's: pressure does not
//! see them, so commissioning cannot find them. What is asserted, and the misses the README
//! reports, are measured by this test (`-- --nocapture` prints every plant).

use softfinger::commission::{self, config_edit};
use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::sim::batch::{mean, openings_per_s};
use softfinger::sim::metrics::{self, Metrics};
use softfinger::sim::robustness::{self, RANGES, Variation};
use softfinger::sim::runner::{self, Setup};
use softfinger::sim::scenario::Scenario;

/// The plants: the robustness sweep's, with the finger's dynamics as the model has them.
fn plants() -> Vec<Variation> {
    let dynamics = ["natural_scale", "damping_scale"];
    robustness::plants(4, 6, 11)
        .into_iter()
        .filter(|p| !dynamics.iter().any(|d| p.name.starts_with(d)))
        .map(|mut p| {
            for (value, range) in p.values.iter_mut().zip(RANGES) {
                if dynamics.contains(&range.name) {
                    *value = range.nominal;
                }
            }
            p
        })
        .collect()
}

fn runs(config: &Config, scenario: &Scenario, supply_kpa: f64) -> Vec<Metrics> {
    (1..=3)
        .map(|seed| {
            let setup = Setup { config, finger: &config.fingers[0], law: ControllerKind::AsmcEso, supply_kpa, seed };
            metrics::compute(&runner::run_collect(&setup, scenario).0, scenario)
        })
        .collect()
}

/// Whether a plant differs from the nominal one in one range at most.
fn alone(plant: &Variation) -> bool {
    plant.values.iter().zip(RANGES).filter(|(v, r)| **v != r.nominal).count() <= 1
}

#[test]
#[cfg_attr(
    target_arch = "aarch64",
    ignore = "minutes of simulation under qemu-aarch64; tests/arm64/run.sh checks the simulator bit for bit against x86-64 instead (--include-ignored runs it)"
)]
fn commissioning_finds_what_pressure_tells() {
    let base = Config::parse(SIM_CONFIG, "config/sim.toml").unwrap();
    for plant in plants() {
        let config = plant.apply(&base);
        let finger = &config.fingers[0];
        let found = commission::commission_simulated(&config, finger, 1).unwrap();
        let truth = config.finger_plant(finger);
        // Pressure sees C over V: compare the conductance over the configured volume with the
        // truth's conductance over its volume (chamber 1.979 mL plus dead volume).
        let true_c_over_v = truth.valve_conductance / (truth.dead_volume_ml + 1.979);
        let c_over_v = found.valve_conductance / found.volume_ml / true_c_over_v - 1.0;
        let vent_c_over_v = found.vent_valve_conductance / found.volume_ml / true_c_over_v - 1.0;
        let name = &plant.name;
        let critical = found.valve_critical_ratio - truth.valve_critical_ratio;
        let delay = found.valve_delay_ms - truth.valve_delay_ms;
        // The plant swallows pulses shorter than its minimum pulse; at 5 kHz the shortest pulse
        // there is is one period.
        let min_on = found.valve_min_on_ms - truth.valve_min_on_ms.max(0.2);
        eprintln!(
            "{name}: C/V {:+.1} % (K2 {:+.1} %), b {critical:+.3} (K2 {:+.3}), delay {delay:+.2} ms, min pulse {min_on:+.2} ms, {:.1} s",
            100.0 * c_over_v,
            100.0 * vent_c_over_v,
            found.vent_valve_critical_ratio - truth.valve_critical_ratio,
            found.duration_s
        );
        assert!(
            c_over_v.abs() <= 0.10 && vent_c_over_v.abs() <= 0.10,
            "{name}: C/V off by {c_over_v} / {vent_c_over_v}"
        );
        assert!(found.duration_s < 30.0, "{name}: {} s", found.duration_s);
        if alone(&plant) {
            assert!(critical.abs() <= 0.08, "{name}: K1's critical ratio off by {critical}");
            assert!(min_on.abs() <= 0.3, "{name}: minimum pulse off by {min_on} ms");
            assert!(delay.abs() <= 0.4, "{name}: delay off by {delay} ms");
        }

        // The commissioned configuration on the same plant.
        let text = config_edit::with_model(SIM_CONFIG, "sim.toml", &finger.name, &found).unwrap();
        let mut commissioned = plant.apply(&Config::parse(&text, "commissioned.toml").unwrap());
        commissioned.fingers.truncate(1);
        let supply = plant.supply_kpa();
        let built_in = |n| Scenario::built_in(n).unwrap();
        let (step, sine, leak) = (
            runs(&commissioned, &built_in("step"), supply),
            runs(&commissioned, &built_in("sine"), supply),
            runs(&commissioned, &built_in("leak"), supply),
        );
        let figure = |r: &[Metrics], f: fn(&Metrics) -> Option<f64>| mean(r, f).unwrap();
        let (steady, overshoot, openings) =
            (figure(&step, |m| m.steady_error_deg), figure(&step, |m| m.overshoot_deg), figure(&step, openings_per_s));
        let (sine_rms, leak_error) = (figure(&sine, |m| m.sine_rms_error_deg), figure(&leak, |m| m.steady_error_deg));
        eprintln!(
            "  commissioned: steady {steady:.4} overshoot {overshoot:.3} openings {openings:.0}/s sine {sine_rms:.4} leak {leak_error:.4}"
        );
        assert!(openings <= 80.0, "{name}: {openings} openings per second");
        if alone(&plant) {
            assert!(steady <= 0.06 && sine_rms <= 0.10, "{name}: steady {steady}, sine {sine_rms}");
            assert!(overshoot <= 0.35 && leak_error <= 0.15, "{name}: overshoot {overshoot}, leak {leak_error}");
        }
    }
}
