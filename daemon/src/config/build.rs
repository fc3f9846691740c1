//! Turns a validated configuration into the controller and the simulated plant of a finger.

use serde::Deserialize;

use super::{Config, FingerConfig, PlantConfig};
use crate::control::asmc_eso::{AsmcEso, AsmcEsoGains};
use crate::control::finger_controller::{FingerController, PressureLaw};
use crate::control::hysteresis::Hysteresis;
use crate::control::reference::{ReferenceShaper, ShaperParams};
use crate::control::valve_learning::{self, LearnedValves, LearningLimits};
use crate::control::valve_realiser::{Pacing, ValveRealiser};
use crate::model::angle_map::AngleMap;
use crate::model::finger::FingerDynamics;
use crate::model::valve_flow::{IsoValve, ValvePair};
use crate::sim::plant::{FingerPlant, FingerPlantParams, SimHand};
use crate::units::{AIR_GAS_CONSTANT, kpa_to_pa, ml_to_m3};

/// Which pressure law runs a finger.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Adaptive sliding mode with an extended state observer.
    AsmcEso,
    /// The hysteresis baseline of open-source pneumatic boards.
    Hysteresis,
}

impl ControllerKind {
    /// The name used in configurations, flags and outputs.
    pub fn name(self) -> &'static str {
        match self {
            Self::AsmcEso => "asmc-eso",
            Self::Hysteresis => "hysteresis",
        }
    }
}

impl Config {
    /// Control period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.control_loop.rate_hz
    }

    /// The simulated hand of this configuration at its supply, finger i's noise seeded `first_seed + i`.
    pub fn sim_hand(&self, first_seed: u64) -> SimHand {
        let supply = self.supply.pressure_kpa;
        let plants = (self.fingers.iter().zip(first_seed..))
            .map(|(f, seed)| FingerPlant::new(self.plant_params(f, supply), seed))
            .collect();
        SimHand::new(plants)
    }

    /// The plant of a finger: `[plant]` with the finger's `[finger.plant]`.
    pub fn finger_plant(&self, finger: &FingerConfig) -> PlantConfig {
        self.plant.with(&finger.plant)
    }

    /// The physical truth of a simulated finger at a supply pressure (kPa gauge).
    pub fn plant_params(&self, finger: &FingerConfig, supply_kpa: f64) -> FingerPlantParams {
        let plant = self.finger_plant(finger);
        let map = plant.angle_map(&finger.calibration).expect("the true angle map is validated with the configuration");
        plant.finger_params(map, supply_kpa)
    }
}

impl FingerConfig {
    /// The finger's calibrated angle map (validated with the configuration).
    pub fn angle_map(&self) -> AngleMap {
        let c = &self.calibration;
        AngleMap::from_calibration(c.mu1, c.mu2, c.dead_zone_mpa).expect("calibration validated with the configuration")
    }

    /// The controller of this finger for a loop period, a law and a supply pressure (kPa gauge).
    pub fn controller(&self, period_s: f64, law: ControllerKind, supply_kpa: f64) -> FingerController {
        let m = &self.model;
        let g = &self.controller;
        let inlet = IsoValve { conductance: m.valve_conductance, critical_ratio: m.valve_critical_ratio };
        let outlet = IsoValve {
            conductance: m.vent_valve_conductance.unwrap_or(m.valve_conductance),
            critical_ratio: m.vent_valve_critical_ratio.unwrap_or(m.valve_critical_ratio),
        };
        let valves = ValvePair { inlet, outlet, supply_pa: kpa_to_pa(supply_kpa), temperature_k: m.gas_temperature_k };
        let b_hat = m.polytropic_k * AIR_GAS_CONSTANT * m.gas_temperature_k / ml_to_m3(m.volume_ml);
        let finger =
            FingerDynamics { natural_frequency: 2.0 * std::f64::consts::PI * m.natural_hz, damping: m.damping };
        let max_pressure_pa = kpa_to_pa(self.limits.max_pressure_kpa.min(supply_kpa));
        let shaper_params = ShaperParams {
            flow_margin: g.flow_margin,
            max_pressure_pa,
            shaper: g.shaper,
            shaper_frequency_ratio: g.shaper_frequency_ratio,
            look_ahead_s: 0.5 * g.pulse_gap_ms * 1e-3,
        };
        let shaper = ReferenceShaper::new(self.angle_map(), finger, valves, b_hat, shaper_params, period_s);
        let periods = |ms: f64| (ms * 1e-3 / period_s).round() as usize;
        let pressure_law = match law {
            ControllerKind::AsmcEso => {
                let gains = AsmcEsoGains {
                    observer_bandwidth: g.observer_bandwidth_rad_s,
                    beta1: g.beta1,
                    beta2: g.beta2,
                    sliding_gain: g.sliding_gain_per_s,
                    adaptation_gain: g.adaptation_gain,
                    adaptation_leakage: g.adaptation_leakage_per_s,
                    robust_gain_max: kpa_to_pa(g.robust_gain_max_kpa_per_s),
                    hold_band_pulses: g.hold_band_pulses,
                    close_periods: g.close_periods,
                    reverse_rest_s: g.reverse_rest_ms * 1e-3,
                    noise_band_sigmas: g.noise_band_sigmas,
                    look_ahead_s: 0.5 * g.pulse_gap_ms * 1e-3,
                };
                let (delay_periods, min_on_periods) = (periods(m.valve_delay_ms), periods(m.valve_min_on_ms) as u32);
                let prior = LearnedValves {
                    delay_periods,
                    gain: [1.0; 2],
                    min_on_periods,
                    // A minimum pulse longer than the delay is the coil's pick-up time: it delays
                    // the opening (not the closing) by the difference.
                    opening_lag_periods: min_on_periods.saturating_sub(delay_periods as u32),
                    noise_pa: 0.0,
                };
                let limits = g.learn_valves.then(|| LearningLimits {
                    max_delay_periods: valve_learning::MAX_LAG,
                    max_min_on_periods: periods(g.max_learned_min_on_ms) as u32,
                });
                PressureLaw::AsmcEso(Box::new(AsmcEso::new(gains, valves, b_hat, period_s, prior, limits)))
            }
            ControllerKind::Hysteresis => {
                PressureLaw::Hysteresis(Hysteresis { band_pa: kpa_to_pa(g.hysteresis_band_kpa) })
            }
        };
        let pacing = Pacing { openings_per_s: g.max_openings_per_s, burst: g.opening_burst };
        let realiser = ValveRealiser::new(periods(m.valve_min_on_ms) as u32, pacing, period_s);
        FingerController::new(self.angle_map(), shaper, pressure_law, realiser, kpa_to_pa(self.limits.max_pressure_kpa))
    }
}
