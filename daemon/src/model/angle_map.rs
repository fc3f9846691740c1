//! The calibrated map between chamber pressure and bending angle (paper Eq. 9 and 48), its inverse,
//! and the least-squares fit that produces it from a calibration table.
//!
//! Above the dead-zone pressure p_dz the angle is θ = μ1·p² + μ2·p. The paper sets θ = 0 below p_dz,
//! which makes the map jump by θ(p_dz) ≈ 3° and leaves small setpoints without a pressure. This crate
//! instead joins the origin to (p_dz, θ(p_dz)) with a straight line: the map stays continuous,
//! monotone and invertible, so an angle below θ(p_dz) asks for a proportionally small pressure and the
//! finger is never commanded across a jump. Angles below θ(p_dz) are the least accurate part of the map.

use crate::units::{deg_to_rad, mpa_to_pa};

/// Pressure (gauge, Pa) ↔ angle (rad) map of one finger.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AngleMap {
    mu1: f64,
    mu2: f64,
    dead_zone_pa: f64,
    dead_zone_angle: f64,
}

/// Why a calibration does not describe a usable finger.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AngleMapError {
    #[error("mu1 = {0} deg/MPa² must be finite and ≥ 0")]
    NegativeMu1(f64),
    #[error("mu2 = {0} deg/MPa must be finite")]
    NonFiniteMu2(f64),
    #[error("dead_zone_mpa = {0} must be finite and ≥ 0")]
    BadDeadZone(f64),
    #[error(
        "the map is not increasing at the dead zone (θ = {angle_deg:.3}°, slope {slope_deg_per_mpa:.3}°/MPa): raise dead_zone_mpa or check mu1 and mu2"
    )]
    NotIncreasing { angle_deg: f64, slope_deg_per_mpa: f64 },
}

impl AngleMap {
    /// Builds the map from the paper's units: μ1 in deg/MPa², μ2 in deg/MPa, dead zone in MPa.
    pub fn from_calibration(
        mu1_deg_per_mpa2: f64,
        mu2_deg_per_mpa: f64,
        dead_zone_mpa: f64,
    ) -> Result<Self, AngleMapError> {
        if !(mu1_deg_per_mpa2.is_finite() && mu1_deg_per_mpa2 >= 0.0) {
            return Err(AngleMapError::NegativeMu1(mu1_deg_per_mpa2));
        }
        if !mu2_deg_per_mpa.is_finite() {
            return Err(AngleMapError::NonFiniteMu2(mu2_deg_per_mpa));
        }
        if !(dead_zone_mpa.is_finite() && dead_zone_mpa >= 0.0) {
            return Err(AngleMapError::BadDeadZone(dead_zone_mpa));
        }
        let angle_deg = (mu1_deg_per_mpa2 * dead_zone_mpa + mu2_deg_per_mpa) * dead_zone_mpa;
        let slope_deg_per_mpa = 2.0 * mu1_deg_per_mpa2 * dead_zone_mpa + mu2_deg_per_mpa;
        let increasing = slope_deg_per_mpa > 0.0 && (dead_zone_mpa == 0.0 || angle_deg > 0.0);
        if !increasing {
            return Err(AngleMapError::NotIncreasing { angle_deg, slope_deg_per_mpa });
        }
        let mu1 = deg_to_rad(mu1_deg_per_mpa2) / 1e12;
        let mu2 = deg_to_rad(mu2_deg_per_mpa) / 1e6;
        let dead_zone_pa = mpa_to_pa(dead_zone_mpa);
        Ok(Self { mu1, mu2, dead_zone_pa, dead_zone_angle: (mu1 * dead_zone_pa + mu2) * dead_zone_pa })
    }

    /// Static bending angle (rad) at a gauge pressure (Pa).
    pub fn angle(&self, pressure_pa: f64) -> f64 {
        if pressure_pa <= 0.0 {
            0.0
        } else if pressure_pa < self.dead_zone_pa {
            self.dead_zone_angle * pressure_pa / self.dead_zone_pa
        } else {
            (self.mu1 * pressure_pa + self.mu2) * pressure_pa
        }
    }

    /// dθ/dp (rad/Pa) at a gauge pressure (Pa); always positive.
    pub fn slope(&self, pressure_pa: f64) -> f64 {
        if pressure_pa < self.dead_zone_pa {
            self.dead_zone_angle / self.dead_zone_pa
        } else {
            2.0 * self.mu1 * pressure_pa + self.mu2
        }
    }

    /// Gauge pressure (Pa) that holds the finger at an angle (rad); 0 for angles ≤ 0.
    pub fn pressure(&self, angle: f64) -> f64 {
        if angle <= 0.0 {
            0.0
        } else if angle < self.dead_zone_angle {
            self.dead_zone_pa * angle / self.dead_zone_angle
        } else if self.mu1 == 0.0 {
            angle / self.mu2
        } else {
            (-self.mu2 + (self.mu2 * self.mu2 + 4.0 * self.mu1 * angle).sqrt()) / (2.0 * self.mu1)
        }
    }
}

/// Result of fitting θ = μ1·p² + μ2·p to a calibration table, in the paper's units (deg, MPa).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadraticFit {
    pub mu1: f64,
    pub mu2: f64,
    /// Coefficient of determination against the mean of the angles.
    pub r2: f64,
    /// Root-mean-square residual, degrees.
    pub rmse_deg: f64,
    pub points: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("at least 2 points with distinct non-zero pressures are needed, got {0} usable")]
    TooFewPoints(usize),
    #[error("the pressures do not determine both coefficients (all points on one pressure?)")]
    Singular,
}

/// Least squares of θ = μ1·p² + μ2·p (no constant term) over (pressure MPa, angle deg) points.
pub fn fit_quadratic(points: &[(f64, f64)]) -> Result<QuadraticFit, FitError> {
    let (mut s2, mut s3, mut s4, mut sy1, mut sy2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(p, y) in points {
        s2 += p * p;
        s3 += p * p * p;
        s4 += p * p * p * p;
        sy1 += p * y;
        sy2 += p * p * y;
    }
    let informative = points.iter().filter(|(p, _)| *p != 0.0).count();
    if informative < 2 {
        return Err(FitError::TooFewPoints(informative));
    }
    let det = s4 * s2 - s3 * s3;
    if det.abs() <= 1e-12 * s4 * s2 {
        return Err(FitError::Singular);
    }
    let mu1 = (sy2 * s2 - sy1 * s3) / det;
    let mu2 = (s4 * sy1 - s3 * sy2) / det;
    let n = points.len() as f64;
    let mean = points.iter().map(|(_, y)| y).sum::<f64>() / n;
    let (mut ss_res, mut ss_tot) = (0.0, 0.0);
    for &(p, y) in points {
        let r = y - (mu1 * p * p + mu2 * p);
        ss_res += r * r;
        ss_tot += (y - mean) * (y - mean);
    }
    let r2 = if ss_tot > 0.0 { 1.0 - ss_res / ss_tot } else { f64::NAN };
    Ok(QuadraticFit { mu1, mu2, r2, rmse_deg: (ss_res / n).sqrt(), points: points.len() })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::units::rad_to_deg;

    /// Table 1 of the paper.
    pub const TABLE_1: [(f64, f64); 11] = [
        (0.0, 0.0),
        (0.06, 4.281),
        (0.08, 8.191),
        (0.10, 10.221),
        (0.12, 17.01),
        (0.14, 21.275),
        (0.16, 30.634),
        (0.18, 39.901),
        (0.20, 46.989),
        (0.22, 54.484),
        (0.24, 68.077),
    ];

    fn paper_map() -> AngleMap {
        AngleMap::from_calibration(1176.96, 1.61, 0.05).unwrap()
    }

    #[test]
    fn angle_matches_the_paper_above_the_dead_zone() {
        // 1176.96·0.2² + 1.61·0.2 = 47.0784 + 0.322 = 47.4004°
        assert!((rad_to_deg(paper_map().angle(200e3)) - 47.4004).abs() < 1e-9);
    }

    #[test]
    fn map_is_continuous_at_the_dead_zone() {
        let m = paper_map();
        let below = m.angle(50e3 - 1e-6);
        let above = m.angle(50e3 + 1e-6);
        assert!((below - above).abs() < 1e-9);
        // θ(0.05 MPa) = 1176.96·0.0025 + 1.61·0.05 = 3.0229°
        assert!((rad_to_deg(m.angle(50e3)) - 3.0229).abs() < 1e-9);
        assert!((rad_to_deg(m.angle(25e3)) - 3.0229 / 2.0).abs() < 1e-9);
    }

    #[test]
    fn inverse_round_trips_over_the_whole_range() {
        let m = paper_map();
        for i in 0..=400 {
            let p = i as f64 * 1e3;
            let back = m.pressure(m.angle(p));
            assert!((back - p).abs() < 1e-6, "p = {p}, back = {back}");
        }
        assert_eq!(m.pressure(-0.1), 0.0);
    }

    #[test]
    fn slope_is_the_derivative() {
        let m = paper_map();
        for p in [10e3, 60e3, 150e3, 300e3] {
            let numeric = (m.angle(p + 1.0) - m.angle(p - 1.0)) / 2.0;
            assert!((numeric - m.slope(p)).abs() < 1e-6 * m.slope(p));
        }
    }

    #[test]
    fn a_calibration_that_decreases_is_refused() {
        assert!(matches!(AngleMap::from_calibration(1000.0, -10.0, 0.0), Err(AngleMapError::NotIncreasing { .. })));
        assert!(AngleMap::from_calibration(1177.64, -1.833, 0.05).is_ok());
        assert!(matches!(AngleMap::from_calibration(-1.0, 1.0, 0.0), Err(AngleMapError::NegativeMu1(_))));
    }

    #[test]
    fn fit_reproduces_table_1_figures_of_model_md() {
        let fit = fit_quadratic(&TABLE_1).unwrap();
        assert!((fit.mu1 - 1177.64).abs() < 0.01, "mu1 {}", fit.mu1);
        assert!((fit.mu2 - -1.833).abs() < 0.001, "mu2 {}", fit.mu2);
        assert!((fit.r2 - 0.99703).abs() < 1e-5, "r2 {}", fit.r2);
    }

    #[test]
    fn fit_is_exact_on_exact_data() {
        let pts: Vec<(f64, f64)> = (1..6).map(|i| i as f64 * 0.05).map(|p| (p, 900.0 * p * p + 20.0 * p)).collect();
        let fit = fit_quadratic(&pts).unwrap();
        assert!((fit.mu1 - 900.0).abs() < 1e-9 && (fit.mu2 - 20.0).abs() < 1e-9 && fit.rmse_deg < 1e-9);
    }

    #[test]
    fn fit_needs_two_pressures() {
        assert_eq!(fit_quadratic(&[(0.0, 0.0), (0.1, 10.0)]), Err(FitError::TooFewPoints(1)));
    }
}
