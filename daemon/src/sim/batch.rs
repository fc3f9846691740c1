//! Runs a scenario over several noise seeds and averages its figures: how the targets are judged.

use crate::config::{Config, ControllerKind};
use crate::sim::metrics::{self, Metrics};
use crate::sim::runner::{self, Setup};
use crate::sim::scenario::Scenario;

/// The seeds the targets are judged on.
pub const SEEDS: std::ops::RangeInclusive<u64> = 1..=6;

/// The figures of `scenario` on the first finger of `config` for every seed in `SEEDS`; the supply
/// is `supply_kpa`, else the scenario's, else the configuration's.
pub fn run_seeds(config: &Config, scenario: &Scenario, law: ControllerKind, supply_kpa: Option<f64>) -> Vec<Metrics> {
    let finger = &config.fingers[0];
    let supply_kpa = supply_kpa.or(scenario.supply_kpa).unwrap_or(config.supply.pressure_kpa);
    SEEDS
        .map(|seed| {
            let setup = Setup { config, finger, law, supply_kpa, seed };
            let (rows, _) = runner::run_collect(&setup, scenario);
            metrics::compute(&rows, scenario)
        })
        .collect()
}

/// The mean of one figure over runs; None if a run lacks it.
pub fn mean(runs: &[Metrics], figure: impl Fn(&Metrics) -> Option<f64>) -> Option<f64> {
    let values: Option<Vec<f64>> = runs.iter().map(figure).collect();
    values.filter(|v| !v.is_empty()).map(|v| v.iter().sum::<f64>() / v.len() as f64)
}

/// The larger of a run's two valves' openings per second.
pub fn openings_per_s(m: &Metrics) -> Option<f64> {
    Some(m.openings_per_s_k1.max(m.openings_per_s_k2))
}
