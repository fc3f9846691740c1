//! The configuration file: its schema (every key documented in `config/README.md`), parsing with
//! unknown keys refused, and validation that names the offending key and its line.

mod build;
mod hardware;
mod plant;
mod validate;

use serde::Deserialize;

use crate::control::input_shaper::ShaperKind;
use crate::rt::hand_loop::SafeAction;
use crate::toml_input::{InputError, Source, read_file};

pub use build::ControllerKind;
pub use hardware::{AdcConfig, AdcKind, BackendKind, HardwareConfig, SensorConfig, ShutdownValves, ValvesConfig};
pub use plant::{PlantConfig, PlantOverrides};

/// The simulated finger of `config/sim.toml`, built in: what `fingerd simulate` uses without
/// `--config`.
pub const SIM_CONFIG: &str = include_str!("../../../config/sim.toml");

/// A whole configuration.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    #[serde(default, rename = "loop")]
    pub control_loop: LoopConfig,
    #[serde(default)]
    pub supply: SupplyConfig,
    #[serde(default)]
    pub plant: PlantConfig,
    #[serde(default)]
    pub hardware: HardwareConfig,
    #[serde(default, rename = "finger")]
    pub fingers: Vec<FingerConfig>,
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    pub rate_hz: f64,
    /// SCHED_FIFO priority of the loop thread.
    pub priority: u8,
    /// A CPU to pin the loop thread to.
    pub cpu: Option<usize>,
    /// Refuse to run when SCHED_FIFO or mlockall is refused (else warn and run on).
    pub require_real_time: bool,
    /// Publish telemetry every this many cycles.
    pub telemetry_decimation: u32,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self { rate_hz: 5000.0, priority: 80, cpu: None, require_real_time: false, telemetry_decimation: 1 }
    }
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SupplyConfig {
    pub pressure_kpa: f64,
}

impl Default for SupplyConfig {
    fn default() -> Self {
        Self { pressure_kpa: 380.0 }
    }
}

/// One finger: its name, calibration, limits, what the controller knows of it, and the gains.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FingerConfig {
    pub name: String,
    /// What the finger does when nobody holds it, and while a fault is latched.
    #[serde(default)]
    pub safe_action: SafeAction,
    #[serde(default)]
    pub calibration: CalibrationConfig,
    #[serde(default)]
    pub limits: LimitsConfig,
    #[serde(default)]
    pub model: ModelConfig,
    #[serde(default)]
    pub controller: ControllerConfig,
    /// Its valve lines (hardware backend).
    pub valves: Option<ValvesConfig>,
    /// Its pressure sensor (hardware backend).
    pub sensor: Option<SensorConfig>,
    /// Where this finger's simulated physics departs from `[plant]`.
    #[serde(default)]
    pub plant: PlantOverrides,
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationConfig {
    pub mu1: f64,
    pub mu2: f64,
    pub dead_zone_mpa: f64,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self { mu1: 1176.96, mu2: 1.61, dead_zone_mpa: 0.05 }
    }
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub max_pressure_kpa: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self { min_angle_deg: 0.0, max_angle_deg: 90.0, max_pressure_kpa: 300.0 }
    }
}

/// The controller's model of the finger's valves, chamber and bending.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    pub valve_conductance: f64,
    pub valve_critical_ratio: f64,
    /// K2's own conductance and critical ratio, where they differ from K1's.
    pub vent_valve_conductance: Option<f64>,
    pub vent_valve_critical_ratio: Option<f64>,
    pub valve_delay_ms: f64,
    pub valve_min_on_ms: f64,
    pub volume_ml: f64,
    pub polytropic_k: f64,
    pub gas_temperature_k: f64,
    pub natural_hz: f64,
    pub damping: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            valve_conductance: 1e-10,
            valve_critical_ratio: 0.3,
            vent_valve_conductance: None,
            vent_valve_critical_ratio: None,
            valve_delay_ms: 1.0,
            valve_min_on_ms: 1.0,
            volume_ml: 3.98,
            polytropic_k: 1.4,
            gas_temperature_k: 297.0,
            natural_hz: 12.0,
            damping: 0.4,
        }
    }
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    pub law: ControllerKind,
    pub observer_bandwidth_rad_s: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub sliding_gain_per_s: f64,
    pub adaptation_gain: f64,
    pub adaptation_leakage_per_s: f64,
    pub robust_gain_max_kpa_per_s: f64,
    pub hold_band_pulses: f64,
    pub close_periods: f64,
    pub reverse_rest_ms: f64,
    pub flow_margin: f64,
    pub shaper: ShaperKind,
    pub shaper_frequency_ratio: f64,
    pub pulse_gap_ms: f64,
    pub max_openings_per_s: f64,
    pub opening_burst: f64,
    pub noise_band_sigmas: f64,
    pub learn_valves: bool,
    pub max_learned_min_on_ms: f64,
    pub hysteresis_band_kpa: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            law: ControllerKind::AsmcEso,
            observer_bandwidth_rad_s: 300.0,
            beta1: 2.0,
            beta2: 1.0,
            sliding_gain_per_s: 2000.0,
            adaptation_gain: 1e3,
            adaptation_leakage_per_s: 2.0,
            robust_gain_max_kpa_per_s: 85.0,
            hold_band_pulses: 0.3,
            close_periods: 1.0,
            reverse_rest_ms: 2.0,
            flow_margin: 0.85,
            shaper: ShaperKind::Zvd,
            shaper_frequency_ratio: 0.9,
            pulse_gap_ms: 10.0,
            max_openings_per_s: 70.0,
            opening_burst: 40.0,
            noise_band_sigmas: 3.0,
            learn_valves: true,
            max_learned_min_on_ms: 5.0,
            hysteresis_band_kpa: 1.0,
        }
    }
}

impl Config {
    /// Parses and validates a configuration; `source_name` names it in errors (a file path).
    pub fn parse(text: &str, source_name: &str) -> Result<Self, InputError> {
        let source = Source::new(text, source_name);
        let config: Config = source.parse()?;
        config.validate().map_err(|(key, message)| source.error_at(key, message))?;
        Ok(config)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &std::path::Path) -> Result<Self, InputError> {
        Self::parse(&read_file(path)?, &path.display().to_string())
    }

    /// The finger of that name, or the first one.
    pub fn finger(&self, name: Option<&str>) -> Result<&FingerConfig, String> {
        match name {
            None => self.fingers.first().ok_or_else(|| "the configuration has no [[finger]]".to_owned()),
            Some(name) => self.fingers.iter().find(|f| f.name == name).ok_or_else(|| {
                let names: Vec<&str> = self.fingers.iter().map(|f| f.name.as_str()).collect();
                format!("no finger named {name:?}; the configuration has {names:?}")
            }),
        }
    }
}
