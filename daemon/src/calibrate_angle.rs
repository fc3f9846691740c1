//! The procedure of `fingerctl calibrate-angle`, without its I/O: each pressure of a list is held
//! until it has settled (`settle_s` after it was asked for, and the mean of the last 0.2 s of
//! readings within 1 kPa or 1 % of it), then paired with the angle measured on the rig; the pairs
//! and the origin are fitted as `fingerd calibrate` fits a table. Its time is the telemetry's, so
//! that it runs alike on a live daemon and on a virtual clock.

use std::collections::VecDeque;

use crate::calibrate::{self, CalibrationError};
use crate::model::angle_map::QuadraticFit;

/// The pressure counts as settled within this of its setpoint (the larger of the two), kPa, %.
const SETTLED_KPA: f64 = 1.0;
const SETTLED_FRACTION: f64 = 0.01;
/// The readings averaged into the settled pressure, ns.
const WINDOW_NS: u64 = 200_000_000;
/// How long a pressure may take to settle past `settle_s` before the calibration gives up, s.
pub const SETTLE_TIMEOUT_S: f64 = 15.0;

/// Where a held pressure stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Settling {
    Waiting,
    /// Settled at this mean pressure, kPa: time to measure the angle.
    Settled {
        pressure_kpa: f64,
    },
    /// Not settled within `SETTLE_TIMEOUT_S` past `settle_s`; the mean it reads, kPa.
    TimedOut {
        mean_kpa: f64,
    },
}

/// A calibration under way.
#[derive(Debug, Clone)]
pub struct AngleCalibration {
    pressures_kpa: Vec<f64>,
    settle_ns: u64,
    /// When the pressure under way was asked for, ns.
    held_since_ns: u64,
    window: VecDeque<(u64, f64)>,
    settled_kpa: Option<f64>,
    /// (pressure MPa, angle deg), starting at the origin.
    points: Vec<(f64, f64)>,
}

impl AngleCalibration {
    /// A calibration over `pressures_kpa`, each held at least `settle_s` before it may count as
    /// settled.
    pub fn new(pressures_kpa: &[f64], settle_s: f64) -> Self {
        Self {
            pressures_kpa: pressures_kpa.to_vec(),
            settle_ns: (settle_s * 1e9).round() as u64,
            held_since_ns: 0,
            window: VecDeque::new(),
            settled_kpa: None,
            points: vec![(0.0, 0.0)],
        }
    }

    /// The pressure to hold now, kPa; None once every angle is measured.
    pub fn target_kpa(&self) -> Option<f64> {
        self.pressures_kpa.get(self.points.len() - 1).copied()
    }

    /// The target was asked for at `t_ns`: its settling starts.
    pub fn hold_from(&mut self, t_ns: u64) {
        self.held_since_ns = t_ns;
        self.window.clear();
        self.settled_kpa = None;
    }

    /// A reading of the finger's pressure at `t_ns` (the telemetry's time).
    pub fn sample(&mut self, t_ns: u64, p_meas_kpa: f64) -> Settling {
        let Some(target_kpa) = self.target_kpa() else { return Settling::Waiting };
        if let Some(pressure_kpa) = self.settled_kpa {
            return Settling::Settled { pressure_kpa };
        }
        self.window.push_back((t_ns, p_meas_kpa));
        while self.window.front().is_some_and(|&(at, _)| t_ns.saturating_sub(at) > WINDOW_NS) {
            self.window.pop_front();
        }
        let mean = self.window.iter().map(|(_, p)| p).sum::<f64>() / self.window.len() as f64;
        let waited_ns = t_ns.saturating_sub(self.held_since_ns);
        let close = (mean - target_kpa).abs() <= SETTLED_KPA.max(SETTLED_FRACTION * target_kpa);
        if waited_ns >= self.settle_ns && close {
            self.settled_kpa = Some(mean);
            Settling::Settled { pressure_kpa: mean }
        } else if waited_ns as f64 * 1e-9 > self.settle_ns as f64 * 1e-9 + SETTLE_TIMEOUT_S {
            Settling::TimedOut { mean_kpa: mean }
        } else {
            Settling::Waiting
        }
    }

    /// The angle measured at the settled pressure: the point is kept and the next pressure is due.
    /// The pressure kept is the one the finger held (the mean of its last 0.2 s of readings), not
    /// the one asked for: they differ by the hold's last pulse.
    pub fn measured(&mut self, angle_deg: f64) {
        if let Some(pressure_kpa) = self.settled_kpa.take() {
            self.points.push((pressure_kpa * 1e-3, angle_deg));
        }
    }

    /// The points so far: (pressure MPa, angle deg), the origin first.
    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }

    /// The angle map the points give, and its dead zone, MPa.
    pub fn fit(&self) -> Result<(QuadraticFit, f64), CalibrationError> {
        calibrate::fit_table(&self.points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_pressure_settles_after_settle_s_once_its_mean_is_close_then_the_next_is_due() {
        let mut calibration = AngleCalibration::new(&[100.0, 200.0], 0.5);
        assert_eq!(calibration.target_kpa(), Some(100.0));
        calibration.hold_from(1000 * MS);
        // Close at once, but not before settle_s.
        assert_eq!(calibration.sample(1100 * MS, 100.2), Settling::Waiting);
        assert_eq!(calibration.sample(1499 * MS, 100.2), Settling::Waiting);
        assert_eq!(calibration.sample(1500 * MS, 99.8), Settling::Settled { pressure_kpa: 100.0 });
        calibration.measured(12.0);
        assert_eq!(calibration.target_kpa(), Some(200.0));
        calibration.hold_from(2000 * MS);
        // Far from 200 kPa: it waits, then gives up past the timeout with what it reads.
        assert_eq!(calibration.sample(2600 * MS, 150.0), Settling::Waiting);
        let late = 2000 * MS + 500 * MS + (SETTLE_TIMEOUT_S * 1e9) as u64 + MS;
        assert_eq!(calibration.sample(late, 150.0), Settling::TimedOut { mean_kpa: 150.0 });
        assert_eq!(calibration.points(), &[(0.0, 0.0), (0.1, 12.0)]);
    }

    #[test]
    fn the_settled_pressure_is_the_mean_of_the_last_two_tenths_of_a_second() {
        let mut calibration = AngleCalibration::new(&[100.0], 0.3);
        calibration.hold_from(0);
        // Far off for 0.1 s, then a hold that dithers between 99.4 and 100.2 kPa (its mean 99.8).
        let mut settled = None;
        for k in 0..1000u64 {
            let p = if k < 100 {
                50.0
            } else if k % 2 == 0 {
                99.4
            } else {
                100.2
            };
            if let Settling::Settled { pressure_kpa } = calibration.sample(k * MS, p) {
                settled = Some((k, pressure_kpa));
                break;
            }
        }
        let (k, pressure_kpa) = settled.expect("settled");
        assert_eq!(k, 300, "at settle_s: the 50 kPa readings have left the window by then");
        assert!((pressure_kpa - 99.8).abs() < 0.01, "{pressure_kpa}");
    }
}
