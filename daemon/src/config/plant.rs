//! `[plant]` and `[finger.plant]`: the physical truth of the simulated rig, which the controller does
//! not see. Every key is declared once below, with its default; a finger's `[finger.plant]` may set
//! any of them for that finger alone. The true angle map defaults to the finger's calibration, so a
//! simulated finger bends as its calibration says unless the plant is told otherwise.

use serde::Deserialize;

use super::CalibrationConfig;
use super::schema::{Range, config_table};
use super::validate::{Failure, within};
use crate::model::angle_map::AngleMap;

/// Declares the plant's keys once (`config_table!`): `PlantConfig` (every key, with its default and
/// range), `PlantOverrides` (every key optional) and the merge of the two.
macro_rules! plant_keys {
    ($($(#[doc = $doc:literal])* $key:ident: $ty:ty = $default:expr, $range:expr;)*) => {
        config_table! {
            /// `[plant]`: the physics of the simulated rig (the simulated backend only).
            pub struct PlantConfig {
                $($(#[doc = $doc])* $key: $ty = $default, $range;)*
            }
        }

        /// A finger's departures from `[plant]`: any plant key, for that finger alone.
        #[derive(Debug, Clone, Default, Deserialize, serde::Serialize, PartialEq)]
        #[serde(deny_unknown_fields)]
        pub struct PlantOverrides {
            $(#[serde(default)] pub $key: Option<$ty>,)*
        }

        impl PlantOverrides {
            /// Whether the finger sets `key` itself.
            fn sets(&self, key: &str) -> bool {
                false $(|| (key == stringify!($key) && self.$key.is_some()))*
            }
        }

        impl PlantConfig {
            /// This plant with a finger's overrides applied.
            pub fn with(&self, overrides: &PlantOverrides) -> Self {
                Self { $($key: overrides.$key.unwrap_or(self.$key),)* }
            }
        }
    };
}

// Bounds wide enough for any rig, narrow enough that the integration stays meaningful.
plant_keys! {
    /// Integration step of the plant, µs (at most one control period).
    step_us: f64 = 20.0, Range::Within(0.1, 10_000.0);
    /// ISO 6358 sonic conductance C of K1 and K2, m³/(s·Pa).
    valve_conductance: f64 = 1e-10, Range::Within(1e-13, 1e-7);
    /// ISO 6358 critical pressure ratio b.
    valve_critical_ratio: f64 = 0.3, Range::Within(0.0, 0.99);
    /// Valve response delay (both edges), ms.
    valve_delay_ms: f64 = 1.0, Range::Within(0.0, 100.0);
    /// Minimum useful pulse (the coil's pick-up time): a shorter pulse does not open the valve;
    /// when longer than the delay it also delays the opening (a pulse of T then lets air through
    /// for T − (T_min − delay)), ms.
    valve_min_on_ms: f64 = 1.0, Range::Within(0.0, 100.0);
    /// Tubing, fittings and sensor port, mL.
    dead_volume_ml: f64 = 2.0, Range::Within(0.0, 1000.0);
    /// Air chamber length at rest, mm.
    chamber_length_mm: f64 = 70.0, Range::Within(1.0, 1000.0);
    /// Air chamber diameter, mm.
    chamber_diameter_mm: f64 = 6.0, Range::Within(0.1, 100.0);
    /// Finger body diameter (its cross-section less the chamber's carries the load), mm; more
    /// than `chamber_diameter_mm`.
    body_diameter_mm: f64 = 32.0, Range::Within(0.1, 500.0);
    /// Young's modulus of the silicone, MPa (elongation, paper Eq. 5).
    young_modulus_mpa: f64 = 0.6, Range::Within(0.01, 1000.0);
    /// Polytropic exponent k of the energy equation (1.0 isothermal … 1.67).
    polytropic_k: f64 = 1.4, Range::Within(1.0, 1.67);
    /// Gas temperature, K.
    gas_temperature_k: f64 = 297.0, Range::Within(200.0, 400.0);
    /// Natural frequency of the finger's bending, Hz.
    finger_natural_hz: f64 = 12.0, Range::Within(0.1, 1000.0);
    /// Damping ratio of the finger's bending.
    finger_damping: f64 = 0.4, Range::Within(0.01, 10.0);
    /// ADC resolution, bits.
    sensor_bits: u32 = 12, Range::Within(4.0, 24.0);
    /// Sensor range 0 … full scale, kPa gauge.
    sensor_full_scale_kpa: f64 = 1000.0, Range::Within(1.0, 100_000.0);
    /// Standard deviation of the sensor noise, kPa.
    sensor_noise_kpa: f64 = 0.3, Range::Within(0.0, 100.0);
    /// The finger's true angle map: μ1, deg/MPa² (absent: the finger's `calibration.mu1`).
    angle_mu1: Option<f64> = None, Range::Within(0.0, 100_000.0);
    /// μ2, deg/MPa (absent: the finger's `calibration.mu2`).
    angle_mu2: Option<f64> = None, Range::Within(-10_000.0, 10_000.0);
    /// Its dead zone, MPa (absent: the finger's `calibration.dead_zone_mpa`).
    angle_dead_zone_mpa: Option<f64> = None, Range::Within(0.0, 1.0);
}

impl PlantConfig {
    /// The true angle map: the plant's keys where set, else the finger's calibration.
    pub fn angle_map(
        &self,
        calibration: &CalibrationConfig,
    ) -> Result<AngleMap, crate::model::angle_map::AngleMapError> {
        AngleMap::from_calibration(
            self.angle_mu1.unwrap_or(calibration.mu1),
            self.angle_mu2.unwrap_or(calibration.mu2),
            self.angle_dead_zone_mpa.unwrap_or(calibration.dead_zone_mpa),
        )
    }

    /// Checks every key but the angle map; `key` names a key for the error (`plant.…` or
    /// `finger[i].plant.…`).
    pub(super) fn validate(&self, rate_hz: f64, key: &dyn Fn(&str) -> String) -> Result<(), Failure> {
        self.check_ranges(key)?;
        within(key("step_us"), self.step_us, 0.1, 1e6 / rate_hz)?;
        if self.body_diameter_mm <= self.chamber_diameter_mm {
            return Err((key("body_diameter_mm"), format!("must exceed {}", key("chamber_diameter_mm"))));
        }
        Ok(())
    }
}

/// The plant of finger `at` (`finger[i]`): `[plant]` with its `[finger.plant]`, every key checked
/// and named where it was set.
pub(super) fn finger_plant(
    plant: &PlantConfig,
    overrides: &PlantOverrides,
    calibration: &CalibrationConfig,
    rate_hz: f64,
    at: &str,
) -> Result<PlantConfig, Failure> {
    let merged = plant.with(overrides);
    let key = |name: &str| if overrides.sets(name) { format!("{at}.plant.{name}") } else { format!("plant.{name}") };
    merged.validate(rate_hz, &key)?;
    merged.angle_map(calibration).map_err(|e| {
        let set = ["angle_mu1", "angle_mu2", "angle_dead_zone_mpa"]
            .into_iter()
            .find(|k| overrides.sets(k) || plant_sets(plant, k));
        (set.map_or_else(|| format!("{at}.calibration"), key), format!("the true angle map: {e}"))
    })?;
    Ok(merged)
}

/// Whether `[plant]` itself sets one of the optional angle keys.
fn plant_sets(plant: &PlantConfig, key: &str) -> bool {
    match key {
        "angle_mu1" => plant.angle_mu1.is_some(),
        "angle_mu2" => plant.angle_mu2.is_some(),
        "angle_dead_zone_mpa" => plant.angle_dead_zone_mpa.is_some(),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use crate::config::Config;

    fn parse(text: &str) -> Result<Config, crate::toml_input::InputError> {
        Config::parse(text, "t.toml")
    }

    #[test]
    fn a_finger_overrides_plant_keys_for_itself_alone() {
        let config = parse(
            "[plant]\nvalve_delay_ms = 2.0\n[[finger]]\nname = \"a\"\n[finger.plant]\nvalve_conductance = 7e-11\n\
             angle_mu1 = 1000.0\n[[finger]]\nname = \"b\"\n",
        )
        .unwrap();
        let a = config.finger_plant(&config.fingers[0]);
        let b = config.finger_plant(&config.fingers[1]);
        assert_eq!((a.valve_conductance, a.valve_delay_ms, a.angle_mu1), (7e-11, 2.0, Some(1000.0)));
        assert_eq!((b.valve_conductance, b.valve_delay_ms, b.angle_mu1), (1e-10, 2.0, None));
    }

    #[test]
    fn the_true_map_defaults_to_the_calibration() {
        let config = parse("[[finger]]\nname = \"a\"\n[finger.calibration]\nmu1 = 1300.0\n").unwrap();
        let plant = config.finger_plant(&config.fingers[0]);
        assert_eq!(plant.angle_map(&config.fingers[0].calibration).unwrap(), config.fingers[0].angle_map());
        let config = parse("[plant]\nangle_mu2 = 4.0\n[[finger]]\nname = \"a\"\n").unwrap();
        let plant = config.finger_plant(&config.fingers[0]);
        assert_ne!(plant.angle_map(&config.fingers[0].calibration).unwrap(), config.fingers[0].angle_map());
    }

    #[test]
    fn bad_plant_keys_are_named_where_they_were_set() {
        let e = parse("[[finger]]\nname = \"a\"\n[finger.plant]\nvalve_delay_ms = -1.0\n").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("finger[0].plant.valve_delay_ms", Some(4)));
        let e = parse("[plant]\nvalve_conductance = 1e308\n[[finger]]\nname = \"a\"\n").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("plant.valve_conductance", Some(2)));
        let e = parse("[[finger]]\nname = \"a\"\n[finger.plant]\nangle_mu2 = -500.0\n").unwrap_err();
        assert_eq!(e.key, "finger[0].plant.angle_mu2");
        assert!(e.message.contains("true angle map"), "{}", e.message);
        let e = parse("[[finger]]\nname = \"a\"\n[finger.plant]\nspeed = 1.0\n").unwrap_err();
        assert_eq!(e.key, "finger[0].plant.speed");
    }

    #[test]
    fn a_simulated_sensor_that_saturates_below_the_pressure_limit_is_refused() {
        let e = parse("[plant]\nsensor_full_scale_kpa = 200.0\n[[finger]]\nname = \"a\"\n").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("plant.sensor_full_scale_kpa", Some(2)));
        assert!(e.message.contains("below finger[0].limits.max_pressure_kpa (300 kPa)"), "{}", e.message);
        let e = parse("[[finger]]\nname = \"a\"\n[finger.plant]\nsensor_full_scale_kpa = 250.0\n").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("finger[0].plant.sensor_full_scale_kpa", Some(4)));
        let config = "[plant]\nsensor_full_scale_kpa = 200.0\n[[finger]]\nname = \"a\"\n[finger.limits]\nmax_pressure_kpa = 150.0\nmax_angle_deg = 10.0\n";
        assert!(parse(config).is_ok(), "a limit below the full scale");
    }
}
