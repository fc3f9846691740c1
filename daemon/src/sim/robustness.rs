//! The robustness sweep: simulated plants that differ from the controller's model by what a real
//! rig differs from a data sheet, each range alone at its ends and all of them combined (random
//! corners and random points inside), with the controller left as configured. Every plant runs
//! the step, sine and leak scenarios under ASMC-ESO and under the hysteresis baseline; `check`
//! holds the figures against the robustness targets.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::config::{Config, ControllerKind};
use crate::sim::batch::{mean, openings_per_s};
use crate::sim::metrics::{self, Metrics};
use crate::sim::runner::{self, Setup};
use crate::sim::scenario::{LeakEvent, Scenario};

/// One way a plant departs from the model, with its range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub name: &'static str,
    pub low: f64,
    pub nominal: f64,
    pub high: f64,
}

/// The ranges a default controller must hold over. Scales multiply the model's value; the others
/// are the plant's own value.
pub const RANGES: [Range; 10] = [
    Range { name: "conductance_scale", low: 0.6, nominal: 1.0, high: 1.4 },
    Range { name: "critical_ratio", low: 0.2, nominal: 0.3, high: 0.5 },
    Range { name: "valve_delay_ms", low: 0.5, nominal: 1.0, high: 3.0 },
    Range { name: "valve_min_on_ms", low: 0.5, nominal: 1.0, high: 2.5 },
    Range { name: "dead_volume_ml", low: 0.5, nominal: 2.0, high: 5.0 },
    Range { name: "natural_scale", low: 0.8, nominal: 1.0, high: 1.2 },
    Range { name: "damping_scale", low: 0.7, nominal: 1.0, high: 1.3 },
    Range { name: "sensor_noise_kpa", low: 0.0, nominal: 0.3, high: 1.0 },
    Range { name: "supply_kpa", low: 300.0, nominal: 380.0, high: 500.0 },
    Range { name: "leak_ratio", low: 0.005, nominal: 0.02, high: 0.05 },
];

/// The plausible rig of the sweep, one value per range of `RANGES`.
const PLAUSIBLE_RIG: [(&str, f64); RANGES.len()] = [
    ("conductance_scale", 0.8),
    ("critical_ratio", 0.3),
    ("valve_delay_ms", 2.0),
    ("valve_min_on_ms", 1.0),
    ("dead_volume_ml", 2.0),
    ("natural_scale", 10.5 / 12.0),
    ("damping_scale", 0.33 / 0.4),
    ("sensor_noise_kpa", 0.6),
    ("supply_kpa", 380.0),
    ("leak_ratio", 0.02),
];

/// Indices into `RANGES`, by meaning.
const NATURAL: usize = 5;
const DAMPING: usize = 6;

/// A plant of the sweep: one value per range.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Variation {
    pub name: String,
    pub values: [f64; RANGES.len()],
}

impl Variation {
    fn nominal(name: &str) -> Self {
        Self { name: name.to_owned(), values: RANGES.map(|r| r.nominal) }
    }

    /// Whether the finger's natural frequency or damping differs from the model.
    pub fn dynamics_off(&self) -> bool {
        self.values[NATURAL] != 1.0 || self.values[DAMPING] != 1.0
    }

    /// The configuration with this plant (the controller's settings are left alone).
    pub fn apply(&self, base: &Config) -> Config {
        let mut config = base.clone();
        let [conductance, ratio, delay, min_on, dead, natural, damping, noise, supply, _] = self.values;
        let p = &mut config.plant;
        p.valve_conductance *= conductance;
        p.valve_critical_ratio = ratio;
        p.valve_delay_ms = delay;
        p.valve_min_on_ms = min_on;
        p.dead_volume_ml = dead;
        p.finger_natural_hz *= natural;
        p.finger_damping *= damping;
        p.sensor_noise_kpa = noise;
        config.supply.pressure_kpa = supply;
        config
    }

    pub fn supply_kpa(&self) -> f64 {
        self.values[8]
    }

    pub fn leak_ratio(&self) -> f64 {
        self.values[9]
    }
}

/// The sweep that the test runs and the README reports.
pub struct Sweep {
    pub corners: usize,
    pub inside: usize,
    pub seeds: usize,
    /// Seed of the random corners and points.
    pub seed: u64,
}

pub const SWEEP: Sweep = Sweep { corners: 16, inside: 24, seeds: 3, seed: 7 };

/// The plants of the sweep: the nominal one, each range's two ends alone, a plausible rig,
/// `corners` random corners (every range at one of its ends) and `inside` random points inside
/// every range.
pub fn plants(corners: usize, inside: usize, seed: u64) -> Vec<Variation> {
    let mut list = vec![Variation::nominal("nominal")];
    for (i, range) in RANGES.iter().enumerate() {
        for (end, value) in [("low", range.low), ("high", range.high)] {
            if value == range.nominal {
                continue;
            }
            let mut v = Variation::nominal(&format!("{} {end} ({value})", range.name));
            v.values[i] = value;
            list.push(v);
        }
    }
    // A plausible rig: valves 20 % weaker and 1 ms slower than their data sheet, a softer finger,
    // a noisier sensor.
    let mut plausible = Variation::nominal("plausible rig");
    for (value, (name, to)) in plausible.values.iter_mut().zip(RANGES.iter().map(|r| r.name).zip(PLAUSIBLE_RIG)) {
        debug_assert_eq!(name, to.0);
        *value = to.1;
    }
    list.push(plausible);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for k in 0..corners {
        let mut v = Variation::nominal(&format!("corner {k}"));
        for (value, range) in v.values.iter_mut().zip(RANGES) {
            *value = if rng.random::<bool>() { range.high } else { range.low };
        }
        list.push(v);
    }
    for k in 0..inside {
        let mut v = Variation::nominal(&format!("inside {k}"));
        for (value, range) in v.values.iter_mut().zip(RANGES) {
            *value = range.low + (range.high - range.low) * rng.random::<f64>();
        }
        list.push(v);
    }
    list
}

/// A law's figures on one plant, each the mean over the seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Figures {
    pub steady_error_deg: f64,
    pub overshoot_deg: f64,
    pub settling_time_s: f64,
    pub step_openings_per_s: f64,
    pub sine_rms_error_deg: f64,
    pub sine_openings_per_s: f64,
    pub leak_error_deg: f64,
    /// Every fault bit the diagnosis found in any period of any run (a healthy plant: none).
    pub diagnosis_faults: u32,
}

/// Both laws on one plant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlantResult {
    pub plant: Variation,
    pub ours: Figures,
    pub baseline: Figures,
}

/// The scenarios of the sweep: the paper's step and sine, and its leak scenario with the plant's leak.
fn scenarios(leak_ratio: f64) -> [Scenario; 3] {
    let built_in = |name| Scenario::built_in(name).expect("built in");
    let mut leak = built_in("leak");
    leak.leaks = vec![LeakEvent { at_s: 0.5, conductance_ratio: Some(leak_ratio), mass_flow_kg_s: None }];
    [built_in("step"), built_in("sine"), leak]
}

/// The figures of `law` on the plant of `config` over `seeds`.
pub fn figures(config: &Config, plant: &Variation, law: ControllerKind, seeds: &[u64]) -> Figures {
    let [step, sine, leak] = scenarios(plant.leak_ratio());
    let finger = &config.fingers[0];
    let supply_kpa = plant.supply_kpa();
    let run = |scenario: &Scenario| -> Vec<Metrics> {
        seeds
            .iter()
            .map(|&seed| {
                let setup = Setup { config, finger, law, supply_kpa, seed };
                metrics::compute(&runner::run_collect(&setup, scenario).0, scenario)
            })
            .collect()
    };
    let (step_runs, sine_runs, leak_runs) = (run(&step), run(&sine), run(&leak));
    let figure = |runs: &[Metrics], f: fn(&Metrics) -> Option<f64>| mean(runs, f).unwrap_or(f64::NAN);
    Figures {
        steady_error_deg: figure(&step_runs, |m| m.steady_error_deg),
        overshoot_deg: figure(&step_runs, |m| m.overshoot_deg),
        settling_time_s: figure(&step_runs, |m| m.settling_time_s),
        step_openings_per_s: figure(&step_runs, openings_per_s),
        sine_rms_error_deg: figure(&sine_runs, |m| m.sine_rms_error_deg),
        sine_openings_per_s: figure(&sine_runs, openings_per_s),
        leak_error_deg: figure(&leak_runs, |m| m.steady_error_deg),
        diagnosis_faults: [&step_runs, &sine_runs, &leak_runs]
            .iter()
            .flat_map(|runs| runs.iter())
            .fold(0, |all, m| all | m.diagnosis_faults),
    }
}

/// Runs every plant under both laws, spread over the machine's cores.
pub fn sweep(base: &Config, plants: &[Variation], seeds: &[u64]) -> Vec<PlantResult> {
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get()).min(plants.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<PlantResult>> = vec![None; plants.len()];
    let slots = std::sync::Mutex::new(&mut results);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(plant) = plants.get(i) else { break };
                    let config = plant.apply(base);
                    let result = PlantResult {
                        plant: plant.clone(),
                        ours: figures(&config, plant, ControllerKind::AsmcEso, seeds),
                        baseline: figures(&config, plant, ControllerKind::Hysteresis, seeds),
                    };
                    slots.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(result);
                }
            });
        }
    });
    results.into_iter().flatten().collect()
}

/// The robustness targets.
pub mod target {
    pub const STEADY_ERROR_DEG: f64 = 0.05;
    pub const OVERSHOOT_DEG: f64 = 0.3;
    pub const SINE_RMS_DEG: f64 = 0.10;
    /// Where the finger's natural frequency or damping differs from the model.
    pub const SINE_RMS_DYNAMICS_OFF_DEG: f64 = 0.15;
    pub const LEAK_ERROR_DEG: f64 = 0.08;
    pub const OPENINGS_PER_S: f64 = 80.0;
}

/// What one plant's figures miss of the targets, one line each (empty: every target met).
pub fn check(result: &PlantResult) -> Vec<String> {
    let (o, b) = (&result.ours, &result.baseline);
    let sine_limit = if result.plant.dynamics_off() { target::SINE_RMS_DYNAMICS_OFF_DEG } else { target::SINE_RMS_DEG };
    let mut misses = Vec::new();
    let mut at_most = |what: &str, value: f64, limit: f64| {
        // A NaN misses too.
        if value.is_nan() || value > limit {
            misses.push(format!("{what} {value:.4} > {limit}"));
        }
    };
    at_most("steady error", o.steady_error_deg, target::STEADY_ERROR_DEG);
    at_most("overshoot", o.overshoot_deg, target::OVERSHOOT_DEG);
    at_most("sine RMS", o.sine_rms_error_deg, sine_limit);
    at_most("leak error", o.leak_error_deg, target::LEAK_ERROR_DEG);
    at_most("step openings/s", o.step_openings_per_s, target::OPENINGS_PER_S);
    at_most("sine openings/s", o.sine_openings_per_s, target::OPENINGS_PER_S);
    at_most("steady error vs baseline", o.steady_error_deg, b.steady_error_deg);
    at_most("sine RMS vs baseline", o.sine_rms_error_deg, b.sine_rms_error_deg);
    at_most("leak error vs baseline", o.leak_error_deg, b.leak_error_deg);
    if o.diagnosis_faults != 0 {
        misses.push(format!("false alarm: {}", softfinger_shared::fault::describe(o.diagnosis_faults)));
    }
    misses
}

/// Bounds that every plant of the sweep stays within: not the targets, but what the README
/// reports as the worst the sweep has shown, with a margin. A plant beyond them is a regression.
pub mod envelope {
    pub const STEADY_ERROR_DEG: f64 = 0.5;
    pub const OVERSHOOT_DEG: f64 = 2.2;
    pub const SINE_RMS_DEG: f64 = 0.8;
    pub const LEAK_ERROR_DEG: f64 = 0.8;
}

/// The worst figures of a group of plants, and how many of them miss some target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Worst {
    pub plants: usize,
    pub missing: usize,
    pub steady_error_deg: f64,
    pub overshoot_deg: f64,
    pub sine_rms_error_deg: f64,
    pub leak_error_deg: f64,
    pub openings_per_s: f64,
}

/// The worst of `results` (every figure its own worst).
pub fn worst<'a>(results: impl IntoIterator<Item = &'a PlantResult>) -> Worst {
    let mut w = Worst {
        plants: 0,
        missing: 0,
        steady_error_deg: 0.0,
        overshoot_deg: 0.0,
        sine_rms_error_deg: 0.0,
        leak_error_deg: 0.0,
        openings_per_s: 0.0,
    };
    for r in results {
        let o = &r.ours;
        w.plants += 1;
        w.missing += usize::from(!check(r).is_empty());
        w.steady_error_deg = w.steady_error_deg.max(o.steady_error_deg);
        w.overshoot_deg = w.overshoot_deg.max(o.overshoot_deg);
        w.sine_rms_error_deg = w.sine_rms_error_deg.max(o.sine_rms_error_deg);
        w.leak_error_deg = w.leak_error_deg.max(o.leak_error_deg);
        w.openings_per_s = w.openings_per_s.max(o.step_openings_per_s).max(o.sine_openings_per_s);
    }
    w
}

/// The plants of `results` that differ from the nominal one in range `index` alone.
pub fn alone(results: &[PlantResult], index: usize) -> impl Iterator<Item = &PlantResult> {
    results.iter().filter(move |r| {
        r.plant.values.iter().zip(RANGES).enumerate().all(|(i, (&v, range))| (i == index) != (v == range.nominal))
    })
}

/// The plants of `results` that combine departures (the random corners and inside points).
pub fn combined(results: &[PlantResult]) -> impl Iterator<Item = &PlantResult> {
    results.iter().filter(|r| r.plant.values.iter().zip(RANGES).filter(|(v, range)| **v != range.nominal).count() > 1)
}
