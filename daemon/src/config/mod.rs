//! The configuration file: its schema (every key documented in `config/README.md`), parsing with
//! unknown keys refused, and validation that names the offending key and its line.

pub mod edit;
mod finger_defaults;
mod hardware;
mod plant;
pub mod schema;
mod validate;

use serde::Deserialize;

use crate::control::input_shaper::ShaperKind;
use crate::model::angle_map::{AngleMap, QuadraticFit};
use crate::rt::hand_loop::SafeAction;
use crate::toml_input::{InputError, Source, read_file};
use schema::{Range, config_table};

pub use finger_defaults::FingerDefaults;
pub use hardware::{
    AdcConfig, AdcKind, BackendKind, HardwareConfig, SensorConfig, ShutdownValves, SimTime, ValvesConfig,
};
pub use plant::{PlantConfig, PlantOverrides};

/// The simulated finger of `config/sim.toml`, built in: what `fingerd simulate` uses without
/// `--config`.
pub const SIM_CONFIG: &str = include_str!("../../../config/sim.toml");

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

/// A whole configuration.
#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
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
    /// What every `[[finger]]` takes where it says nothing (already merged into `fingers`, so the
    /// effective configuration leaves it out).
    #[serde(default, skip_serializing)]
    pub finger_defaults: FingerDefaults,
    #[serde(default, rename = "finger")]
    pub fingers: Vec<FingerConfig>,
}

config_table! {
    /// `[loop]`: the control loop's rate, scheduling and telemetry.
    pub struct LoopConfig {
        /// Control loop rate, Hz.
        rate_hz: f64 = 5000.0, Range::Within(100.0, 50_000.0);
        /// SCHED_FIFO priority of the loop thread.
        priority: u8 = 80, Range::Within(1.0, 99.0);
        /// A CPU to pin the loop thread to.
        cpu: Option<usize> = None, Range::Within(0.0, 1023.0);
        /// SCHED_FIFO priority of the comms thread, which answers clients' commands and forwards
        /// telemetry (0: the normal scheduler); below `priority`, so it never delays the loop.
        comms_priority: u8 = 70, Range::Within(0.0, 98.0);
        /// Refuse to run when SCHED_FIFO or mlockall is refused; otherwise `fingerd run` warns with
        /// the errno text and runs on.
        require_real_time: bool = false, Range::Any;
        /// Publish telemetry every this many loop cycles.
        telemetry_decimation: u32 = 1, Range::Within(1.0, 100_000.0);
        /// A loop that has not cycled for this long has stalled, ms (at least 4 periods): a
        /// supervising thread sets the valves to their shutdown values and faults every finger
        /// (`loop stalled`) until cleared. Long enough for the worst wake-up latency of the
        /// machine (README, "The daemon's timing").
        stall_ms: f64 = 100.0, Range::Within(1.0, 10_000.0);
    }
}

config_table! {
    /// `[supply]`: the air the valves are fed.
    pub struct SupplyConfig {
        /// Supply pressure after the regulator, kPa gauge; the controller's valve model and the
        /// simulated plant both use it.
        pressure_kpa: f64 = 380.0, Range::Within(10.0, 1000.0);
    }
}

/// One finger: its name, calibration, limits, what the controller knows of it, and the gains.
#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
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
    #[serde(default)]
    pub diagnosis: DiagnosisConfig,
    /// Its valve lines (hardware backend).
    pub valves: Option<ValvesConfig>,
    /// Its pressure sensor (hardware backend).
    pub sensor: Option<SensorConfig>,
    /// Where this finger's simulated physics departs from `[plant]`.
    #[serde(default)]
    pub plant: PlantOverrides,
}

config_table! {
    /// `[finger.calibration]`: the angle map θ = μ1·p² + μ2·p.
    pub struct CalibrationConfig {
        /// μ1, deg/MPa² (the paper's fit).
        mu1: f64 = 1176.96, Range::Within(0.0, 100_000.0);
        /// μ2, deg/MPa.
        mu2: f64 = 1.61, Range::Within(-10_000.0, 10_000.0);
        /// Below this pressure the map is the straight line from the origin to θ(p_dz) (the paper
        /// sets θ = 0 there; a line keeps the map continuous and invertible, so a small setpoint
        /// asks for a small pressure), MPa. The map must increase at the dead zone, and the dead
        /// zone lie below `limits.max_pressure_kpa`.
        dead_zone_mpa: f64 = 0.05, Range::Within(0.0, 1.0);
    }
}

impl CalibrationConfig {
    /// The calibration a fit gives, if the configuration would take it: every number finite and
    /// in its range, and the map increasing (`fingerd calibrate` and `fingerctl calibrate-angle`
    /// print no calibration that `check-config` would refuse).
    pub fn from_fit(fit: &QuadraticFit, dead_zone_mpa: f64) -> Result<Self, String> {
        if !(fit.r2.is_finite() && fit.rmse_deg.is_finite()) {
            return Err(format!(
                "the points do not fit θ = μ1·p² + μ2·p (R² {:?}, RMSE {:?} deg): check the table's angles",
                fit.r2, fit.rmse_deg
            ));
        }
        let calibration = Self { mu1: fit.mu1, mu2: fit.mu2, dead_zone_mpa };
        calibration
            .check_ranges(&|key| format!("calibration.{key}"))
            .map_err(|(key, message)| format!("the fit is no calibration a configuration takes: {key} {message}"))?;
        AngleMap::from_calibration(fit.mu1, fit.mu2, dead_zone_mpa)
            .map_err(|e| format!("the fit is no calibration a configuration takes: {e}"))?;
        Ok(calibration)
    }
}

config_table! {
    /// `[finger.limits]`: what setpoints and pressures a finger accepts.
    pub struct LimitsConfig {
        /// Smallest setpoint accepted, deg.
        min_angle_deg: f64 = 0.0, Range::Within(0.0, 360.0);
        /// Largest setpoint accepted, deg; at least `min_angle_deg`, and reachable below
        /// `max_pressure_kpa` and the supply.
        max_angle_deg: f64 = 90.0, Range::Within(0.0, 360.0);
        /// Pressure limit, kPa gauge: a measurement above it vents the finger whatever the
        /// controller says, and the reference never exceeds it.
        max_pressure_kpa: f64 = 300.0, Range::AboveZero(1000.0);
    }
}

config_table! {
    /// `[finger.model]`: what the controller knows of its finger (defaults equal the default
    /// plant).
    pub struct ModelConfig {
        /// C of the valves (K1, and K2 unless set below), m³/(s·Pa).
        valve_conductance: f64 = 1e-10, Range::Within(1e-13, 1e-7);
        /// b of the valves (K1, and K2 unless set below).
        valve_critical_ratio: f64 = 0.3, Range::Within(0.0, 0.99);
        /// K2's own C, where it differs (`fingerd commission` sets it); absent: `valve_conductance`.
        vent_valve_conductance: Option<f64> = None, Range::Within(1e-13, 1e-7);
        /// K2's own b; absent: `valve_critical_ratio`.
        vent_valve_critical_ratio: Option<f64> = None, Range::Within(0.0, 0.99);
        /// Valve delay the controller compensates, ms (at most 64 control periods); learned online
        /// from there.
        valve_delay_ms: f64 = 1.0, Range::Within(0.0, 100.0);
        /// Shortest pulse the controller commands, ms; one longer than the delay is taken for the
        /// coil's pick-up time (it delays the opening too); raised online past pulses that move no
        /// air.
        valve_min_on_ms: f64 = 1.0, Range::Within(0.0, 1000.0);
        /// Chamber plus dead volume at rest V0, mL: b̂ = k·R·T/V0.
        volume_ml: f64 = 3.98, Range::Within(0.01, 10_000.0);
        /// k of b̂.
        polytropic_k: f64 = 1.4, Range::Within(1.0, 1.67);
        /// T of b̂ and of the valve model, K.
        gas_temperature_k: f64 = 297.0, Range::Within(200.0, 400.0);
        /// The finger's bending natural frequency, Hz (reference shaping).
        natural_hz: f64 = 12.0, Range::Within(0.1, 1000.0);
        /// The finger's bending damping ratio (reference shaping).
        damping: f64 = 0.4, Range::Within(0.01, 10.0);
    }
}

config_table! {
    /// `[finger.controller]`: the pressure law and how its commands become valve pulses.
    pub struct ControllerConfig {
        /// `"asmc-eso"` or `"hysteresis"` (the baseline); `fingerd simulate --controller`
        /// overrides it.
        law: ControllerKind = ControllerKind::AsmcEso, Range::Any;
        /// ESO bandwidth ω0, rad/s, at most π·rate_hz/2 (forward Euler needs ω0·h < 2).
        observer_bandwidth_rad_s: f64 = 300.0, Range::Within(1.0, 100_000.0);
        /// ESO gain d1 = β1·ω0 (2 with β2 = 1: both poles at −ω0).
        beta1: f64 = 2.0, Range::AboveZero(100.0);
        /// ESO gain d2 = β2·ω0².
        beta2: f64 = 1.0, Range::AboveZero(100.0);
        /// K of the sliding-mode law, 1/s.
        sliding_gain_per_s: f64 = 2000.0, Range::AboveZero(1e6);
        /// γ of Ê̇ = γ·\|s\| − σ·Ê, 1/s².
        adaptation_gain: f64 = 1e3, Range::Within(0.0, 1e9);
        /// σ, 1/s.
        adaptation_leakage_per_s: f64 = 2.0, Range::Within(0.0, 1e6);
        /// Upper bound of Ê, kPa/s (about 5 % of the fastest pressure rate).
        robust_gain_max_kpa_per_s: f64 = 85.0, Range::Within(0.0, 1e6);
        /// A closed valve opens when the law's demand is worth more than this fraction of the
        /// larger of the two valves' minimum-pulse pressure steps (or `noise_band_sigmas` of the
        /// estimate's noise, if more). Below 0.5 the loop may dither K1/K2 around the reference,
        /// which the finger averages out: finer hold, more openings.
        hold_band_pulses: f64 = 0.3, Range::Within(0.0, 10.0);
        /// An open valve closes when the demand left is worth less than this many control periods
        /// of its own flow.
        close_periods: f64 = 1.0, Range::Within(0.0, 100.0);
        /// For this long after a valve closes, opening the other valve needs a demand worth half a
        /// pulse: it paces the dither (fewer openings, and the finger sees a smoother pressure), ms.
        reverse_rest_ms: f64 = 2.0, Range::Within(0.0, 1000.0);
        /// Fraction of the valves' flow (the ISO model at the reference pressure, times the flow
        /// learned online) that a planned step may use.
        flow_margin: f64 = 0.85, Range::Within(0.05, 1.0);
        /// Input shaper for steps: `"zv"` (fastest; needs the finger's ωn and ζ to a few %) or
        /// `"zvd"` (one damped period long; tolerates ±20 % in ωn and ±30 % in ζ).
        shaper: ShaperKind = ShaperKind::Zvd, Range::Any;
        /// The shaper is designed for this fraction of `model.natural_hz`: a finger slower than its
        /// model overshoots more than a faster one, so ZVD's tolerance is centred a little low.
        shaper_frequency_ratio: f64 = 0.9, Range::Within(0.5, 1.5);
        /// While the reference moves (or a leak drains the chamber), pulses aim at the reference
        /// half this ahead, so that they come about this far apart and straddle it, ms.
        pulse_gap_ms: f64 = 10.0, Range::Within(0.0, 100.0);
        /// Valve life: each valve opens at most `opening_burst` + this × T times in any stretch of
        /// T seconds (safety overrides excepted).
        max_openings_per_s: f64 = 70.0, Range::Within(1.0, 10_000.0);
        /// The openings a valve may make at once on top of that rate.
        opening_burst: f64 = 40.0, Range::Within(1.0, 1000.0);
        /// The hold band is at least this many standard deviations of the pressure estimate's
        /// noise (the sensor's noise, measured online while the valves rest, through the observer).
        noise_band_sigmas: f64 = 3.0, Range::Within(0.0, 20.0);
        /// Learn the valves' delay and flow (true over model, K1 and K2), the coil's opening lag
        /// and pick-up time and the sensor's noise online, from the model's values; false keeps
        /// the model.
        learn_valves: bool = true, Range::Any;
        /// The longest minimum pulse learning may arrive at, ms (at least `model.valve_min_on_ms`).
        max_learned_min_on_ms: f64 = 5.0, Range::Within(0.0, 100.0);
        /// Half-width of the baseline's hold band, kPa.
        hysteresis_band_kpa: f64 = 1.0, Range::AboveZero(1000.0);
    }
}

config_table! {
    /// `[finger.diagnosis]`: what the loop reports of the finger's valves, supply and leak.
    pub struct DiagnosisConfig {
        /// Latch what the diagnosis finds (valves, supply, leak above `leak_fault`): the finger goes
        /// to its safe action until cleared, and with K1 stuck open it vents whatever its safe
        /// action. False reports the findings in telemetry and status without acting on them (for
        /// a rig whose findings are being checked by hand, README "Diagnosis").
        latch: bool = true, Range::Any;
        /// A leak estimated above this orifice conductance, as a fraction of K1's
        /// (`model.valve_conductance`), shows as a warning (`leak above leak_warn`, not latched).
        leak_warn: f64 = 0.1, Range::Within(0.0, 10.0);
        /// A leak estimated above this, as a fraction of K1's conductance, is a fault (`leak above
        /// leak_fault`): the finger goes to its safe action until cleared. Also the largest leak the
        /// valve diagnosis allows for: a faster fall with both valves closed is K2 stuck open. At
        /// least `leak_warn`.
        leak_fault: f64 = 0.3, Range::Within(0.0, 10.0);
    }
}

impl Config {
    /// Control period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.control_loop.rate_hz
    }

    /// The plant of a finger: `[plant]` with the finger's `[finger.plant]`.
    pub fn finger_plant(&self, finger: &FingerConfig) -> PlantConfig {
        self.plant.with(&finger.plant)
    }

    /// Parses and validates a configuration; `source_name` names it in errors (a file path).
    pub fn parse(text: &str, source_name: &str) -> Result<Self, InputError> {
        let source = Source::new(text, source_name);
        // Every table is checked where it is written first, so that errors carry their line.
        let mut config: Config = source.parse()?;
        if config.finger_defaults != FingerDefaults::default() {
            config = finger_defaults::merged(&source)?;
        }
        config.validate().map_err(|(key, message)| {
            // A key a finger inherits is reported on the line of `[finger_defaults]` that sets it.
            match key.split_once("].").filter(|_| key.starts_with("finger[")) {
                Some((finger, rest)) if source.error_at(key.clone(), String::new()).line.is_none() => {
                    let inherited = format!("finger_defaults.{rest}");
                    match source.error_at(inherited.clone(), String::new()).line {
                        Some(_) => source.error_at(inherited, format!("{message} (for {finger}])")),
                        None => source.error_at(key, message),
                    }
                }
                _ => source.error_at(key, message),
            }
        })?;
        Ok(config)
    }

    /// The configuration in effect, every default written out, as TOML (what the daemon serves
    /// on its `config` service).
    pub fn effective_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# the configuration could not be written as TOML: {e}\n"))
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &std::path::Path) -> Result<Self, InputError> {
        Self::parse(&read_file(path)?, &path.display().to_string())
    }

    /// The finger of that name, or the first one.
    pub fn finger(&self, name: Option<&str>) -> Result<&FingerConfig, NoSuchFinger> {
        match name {
            None => self.fingers.first().ok_or(NoSuchFinger::NoFingers),
            Some(name) => self.fingers.iter().find(|f| f.name == name).ok_or_else(|| NoSuchFinger::Named {
                name: name.to_owned(),
                names: self.fingers.iter().map(|f| f.name.clone()).collect(),
            }),
        }
    }
}

/// A finger asked for that the configuration does not have.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoSuchFinger {
    #[error("the configuration has no [[finger]]")]
    NoFingers,
    #[error("no finger named {name:?}; the configuration has {names:?}")]
    Named { name: String, names: Vec<String> },
}

impl FingerConfig {
    /// The finger's calibrated angle map (validated with the configuration).
    pub fn angle_map(&self) -> AngleMap {
        let c = &self.calibration;
        AngleMap::from_calibration(c.mu1, c.mu2, c.dead_zone_mpa).expect("calibration validated with the configuration")
    }
}

#[cfg(test)]
mod effective_tests {
    use super::*;

    #[test]
    fn the_effective_configuration_reads_back_as_the_same_configuration() {
        for (text, name) in [(SIM_CONFIG, "sim.toml"), (include_str!("../../../config/rpi-hand.toml"), "rpi-hand.toml")]
        {
            let config = Config::parse(text, name).unwrap();
            let written = config.effective_toml();
            let again = Config::parse(&written, "effective.toml").unwrap_or_else(|e| panic!("{name}: {e}\n{written}"));
            assert_eq!(again, config, "{name}");
        }
    }
}
