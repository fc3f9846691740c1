//! Semantic checks of a parsed configuration. Each failure names the key path and what is wrong.

use super::{Config, FingerConfig, plant};
use crate::control::asmc_eso::MAX_DELAY_PERIODS;
use crate::control::eso::error_spectral_radius;
use crate::model::angle_map::AngleMap;

pub(super) type Failure = (String, String);

pub(super) fn positive(key: String, value: f64) -> Result<(), Failure> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err((key, format!("must be a finite number > 0, got {value:?}")))
    }
}

/// `value` (at `key`) within [`low`, `high`], where `low` is the value of another key, `low_key`:
/// a `low` above `high` is that key's error (an empty range is no range to ask for).
fn above(key: String, value: f64, (low_key, low): (String, f64), high: f64) -> Result<(), Failure> {
    if low > high {
        return Err((low_key, format!("must be at most {high:?} ({key} lies between it and {high:?}), got {low:?}")));
    }
    within(key, value, low, high)
}

pub(super) fn within(key: String, value: f64, low: f64, high: f64) -> Result<(), Failure> {
    if value.is_finite() && value >= low && value <= high {
        Ok(())
    } else {
        Err((key, format!("must lie in [{low}, {high}], got {value:?}")))
    }
}

impl Config {
    pub(super) fn validate(&self) -> Result<(), Failure> {
        self.control_loop.check_ranges(&|key| format!("loop.{key}"))?;
        self.supply.check_ranges(&|key| format!("supply.{key}"))?;
        let rate = self.control_loop.rate_hz;
        within("loop.stall_ms".into(), self.control_loop.stall_ms, 4e3 / rate, 10_000.0)?;
        let (loop_priority, comms_priority) = (self.control_loop.priority, self.control_loop.comms_priority);
        if comms_priority >= loop_priority {
            return Err((
                "loop.comms_priority".into(),
                format!("must be below loop.priority ({loop_priority}), got {comms_priority}"),
            ));
        }
        if self.fingers.len() > softfinger_shared::MAX_FINGERS {
            return Err((
                "finger".into(),
                format!("at most {} fingers per hand, got {}", softfinger_shared::MAX_FINGERS, self.fingers.len()),
            ));
        }
        self.plant.validate(rate, &|key| format!("plant.{key}"))?;
        if self.fingers.is_empty() {
            return Err(("finger".into(), "at least one [[finger]] is needed".into()));
        }
        for (i, finger) in self.fingers.iter().enumerate() {
            if let Some(j) = self.fingers[..i].iter().position(|f| f.name == finger.name) {
                return Err((
                    format!("finger[{i}].name"),
                    format!("{:?} is already the name of finger[{j}]", finger.name),
                ));
            }
            let at = format!("finger[{i}]");
            finger.validate(&at, self)?;
            plant::finger_plant(&self.plant, &finger.plant, &finger.calibration, rate, &at)?;
        }
        self.validate_hardware()
    }
}

impl FingerConfig {
    fn validate(&self, at: &str, config: &Config) -> Result<(), Failure> {
        if softfinger_shared::FingerName::new(&self.name).is_err() {
            return Err((
                format!("{at}.name"),
                format!("must be {}, got {:?}", softfinger_shared::NAME_RULE, self.name),
            ));
        }
        self.calibration.check_ranges(&|key| format!("{at}.calibration.{key}"))?;
        self.limits.check_ranges(&|key| format!("{at}.limits.{key}"))?;
        self.model.check_ranges(&|key| format!("{at}.model.{key}"))?;
        self.controller.check_ranges(&|key| format!("{at}.controller.{key}"))?;
        self.diagnosis.check_ranges(&|key| format!("{at}.diagnosis.{key}"))?;
        let d = &self.diagnosis;
        above(
            format!("{at}.diagnosis.leak_fault"),
            d.leak_fault,
            (format!("{at}.diagnosis.leak_warn"), d.leak_warn),
            10.0,
        )?;
        let c = &self.calibration;
        let map = AngleMap::from_calibration(c.mu1, c.mu2, c.dead_zone_mpa)
            .map_err(|e| (format!("{at}.calibration"), e.to_string()))?;
        let l = &self.limits;
        if c.dead_zone_mpa * 1e3 >= l.max_pressure_kpa {
            return Err((
                format!("{at}.calibration.dead_zone_mpa"),
                format!(
                    "{} MPa lies at or above limits.max_pressure_kpa ({} kPa): the finger could not bend",
                    c.dead_zone_mpa, l.max_pressure_kpa
                ),
            ));
        }
        above(
            format!("{at}.limits.max_angle_deg"),
            l.max_angle_deg,
            (format!("{at}.limits.min_angle_deg"), l.min_angle_deg),
            360.0,
        )?;
        let full_scale_kpa = config.finger_plant(self).sensor_full_scale_kpa;
        if full_scale_kpa < l.max_pressure_kpa {
            // A sensor that saturates below the limit reads "not there yet" while the chamber fills on.
            let key = if self.plant.sensor_full_scale_kpa.is_some() { format!("{at}.plant") } else { "plant".into() };
            return Err((
                format!("{key}.sensor_full_scale_kpa"),
                format!(
                    "{full_scale_kpa} kPa is below {at}.limits.max_pressure_kpa ({} kPa): the simulated sensor would saturate before the limit",
                    l.max_pressure_kpa
                ),
            ));
        }
        let supply = config.supply.pressure_kpa;
        let reachable_kpa = l.max_pressure_kpa.min(supply);
        let top_deg = map.angle(reachable_kpa * 1e3).to_degrees();
        if l.max_angle_deg > top_deg {
            return Err((
                format!("{at}.limits.max_angle_deg"),
                format!(
                    "{} deg needs more than {reachable_kpa} kPa (the lower of max_pressure_kpa and the supply); the calibration reaches {top_deg:.1} deg there",
                    l.max_angle_deg
                ),
            ));
        }
        let m = &self.model;
        let period_ms = 1e3 / config.control_loop.rate_hz;
        within(format!("{at}.model.valve_delay_ms"), m.valve_delay_ms, 0.0, MAX_DELAY_PERIODS as f64 * period_ms)?;
        let g = &self.controller;
        let nyquist_rad_s = std::f64::consts::PI * config.control_loop.rate_hz;
        within(
            format!("{at}.controller.observer_bandwidth_rad_s"),
            g.observer_bandwidth_rad_s,
            1.0,
            0.5 * nyquist_rad_s,
        )?;
        above(
            format!("{at}.controller.max_learned_min_on_ms"),
            g.max_learned_min_on_ms,
            (format!("{at}.model.valve_min_on_ms"), m.valve_min_on_ms),
            100.0,
        )?;
        let radius =
            error_spectral_radius(g.observer_bandwidth_rad_s, g.beta1, g.beta2, 1.0 / config.control_loop.rate_hz);
        if radius >= 0.999 {
            return Err((
                format!("{at}.controller.beta2"),
                format!(
                    "the observer (ω0 {} rad/s, β1 {}, β2 {}) does not converge at {} Hz (spectral radius {radius:.4}): \
                     it needs β2·ω0/rate_hz < β1; the defaults β1 = 2, β2 = 1 do",
                    g.observer_bandwidth_rad_s, g.beta1, g.beta2, config.control_loop.rate_hz
                ),
            ));
        }
        Ok(())
    }
}
