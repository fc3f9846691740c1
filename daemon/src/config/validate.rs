//! Semantic checks of a parsed configuration. Each failure names the key path and what is wrong.

use super::{Config, FingerConfig, plant};
use crate::control::asmc_eso::MAX_DELAY_PERIODS;
use crate::model::angle_map::AngleMap;

pub(super) type Failure = (String, String);

pub(super) fn positive(key: String, value: f64) -> Result<(), Failure> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err((key, format!("must be a finite number > 0, got {value}")))
    }
}

pub(super) fn non_negative(key: String, value: f64) -> Result<(), Failure> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err((key, format!("must be a finite number ≥ 0, got {value}")))
    }
}

pub(super) fn within(key: String, value: f64, low: f64, high: f64) -> Result<(), Failure> {
    if value.is_finite() && value >= low && value <= high {
        Ok(())
    } else {
        Err((key, format!("must lie in [{low}, {high}], got {value}")))
    }
}

impl Config {
    pub(super) fn validate(&self) -> Result<(), Failure> {
        let rate = self.control_loop.rate_hz;
        within("loop.rate_hz".into(), rate, 100.0, 50_000.0)?;
        let l = &self.control_loop;
        if !(1..=99).contains(&l.priority) {
            return Err(("loop.priority".into(), format!("must lie in [1, 99], got {}", l.priority)));
        }
        if let Some(cpu) = l.cpu
            && cpu >= 1024
        {
            return Err(("loop.cpu".into(), format!("must be a CPU number below 1024, got {cpu}")));
        }
        if !(1..=100_000).contains(&l.telemetry_decimation) {
            return Err((
                "loop.telemetry_decimation".into(),
                format!("must lie in [1, 100000], got {}", l.telemetry_decimation),
            ));
        }
        if self.fingers.len() > softfinger_shared::MAX_FINGERS {
            return Err((
                "finger".into(),
                format!("at most {} fingers per hand, got {}", softfinger_shared::MAX_FINGERS, self.fingers.len()),
            ));
        }
        positive("supply.pressure_kpa".into(), self.supply.pressure_kpa)?;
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
            let limit = softfinger_shared::NAME_LEN;
            return Err((
                format!("{at}.name"),
                format!("must be 1 to {limit} ASCII letters, digits, '_' or '-', got {:?}", self.name),
            ));
        }
        let c = &self.calibration;
        let map = AngleMap::from_calibration(c.mu1, c.mu2, c.dead_zone_mpa)
            .map_err(|e| (format!("{at}.calibration"), e.to_string()))?;
        let l = &self.limits;
        within(format!("{at}.limits.min_angle_deg"), l.min_angle_deg, 0.0, 360.0)?;
        within(format!("{at}.limits.max_angle_deg"), l.max_angle_deg, l.min_angle_deg, 360.0)?;
        positive(format!("{at}.limits.max_pressure_kpa"), l.max_pressure_kpa)?;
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
        within(format!("{at}.model.valve_conductance"), m.valve_conductance, 1e-13, 1e-7)?;
        within(format!("{at}.model.valve_critical_ratio"), m.valve_critical_ratio, 0.0, 0.99)?;
        if let Some(c) = m.vent_valve_conductance {
            within(format!("{at}.model.vent_valve_conductance"), c, 1e-13, 1e-7)?;
        }
        if let Some(b) = m.vent_valve_critical_ratio {
            within(format!("{at}.model.vent_valve_critical_ratio"), b, 0.0, 0.99)?;
        }
        let period_ms = 1e3 / config.control_loop.rate_hz;
        within(format!("{at}.model.valve_delay_ms"), m.valve_delay_ms, 0.0, MAX_DELAY_PERIODS as f64 * period_ms)?;
        within(format!("{at}.model.valve_min_on_ms"), m.valve_min_on_ms, 0.0, 1000.0)?;
        positive(format!("{at}.model.volume_ml"), m.volume_ml)?;
        within(format!("{at}.model.polytropic_k"), m.polytropic_k, 1.0, 1.67)?;
        positive(format!("{at}.model.gas_temperature_k"), m.gas_temperature_k)?;
        positive(format!("{at}.model.natural_hz"), m.natural_hz)?;
        positive(format!("{at}.model.damping"), m.damping)?;
        let g = &self.controller;
        let nyquist_rad_s = std::f64::consts::PI * config.control_loop.rate_hz;
        within(
            format!("{at}.controller.observer_bandwidth_rad_s"),
            g.observer_bandwidth_rad_s,
            1.0,
            0.5 * nyquist_rad_s,
        )?;
        positive(format!("{at}.controller.beta1"), g.beta1)?;
        positive(format!("{at}.controller.beta2"), g.beta2)?;
        positive(format!("{at}.controller.sliding_gain_per_s"), g.sliding_gain_per_s)?;
        non_negative(format!("{at}.controller.adaptation_gain"), g.adaptation_gain)?;
        non_negative(format!("{at}.controller.adaptation_leakage_per_s"), g.adaptation_leakage_per_s)?;
        non_negative(format!("{at}.controller.robust_gain_max_kpa_per_s"), g.robust_gain_max_kpa_per_s)?;
        within(format!("{at}.controller.hold_band_pulses"), g.hold_band_pulses, 0.0, 10.0)?;
        within(format!("{at}.controller.reverse_rest_ms"), g.reverse_rest_ms, 0.0, 1000.0)?;
        within(format!("{at}.controller.close_periods"), g.close_periods, 0.0, 100.0)?;
        within(format!("{at}.controller.flow_margin"), g.flow_margin, 0.05, 1.0)?;
        within(format!("{at}.controller.shaper_frequency_ratio"), g.shaper_frequency_ratio, 0.5, 1.5)?;
        within(format!("{at}.controller.pulse_gap_ms"), g.pulse_gap_ms, 0.0, 100.0)?;
        within(format!("{at}.controller.max_openings_per_s"), g.max_openings_per_s, 1.0, 10_000.0)?;
        within(format!("{at}.controller.opening_burst"), g.opening_burst, 1.0, 1000.0)?;
        within(format!("{at}.controller.noise_band_sigmas"), g.noise_band_sigmas, 0.0, 20.0)?;
        within(format!("{at}.controller.max_learned_min_on_ms"), g.max_learned_min_on_ms, m.valve_min_on_ms, 100.0)?;
        positive(format!("{at}.controller.hysteresis_band_kpa"), g.hysteresis_band_kpa)?;
        Ok(())
    }
}
