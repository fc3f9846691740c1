//! `fingerd calibrate`: reads a table of (pressure MPa, angle deg) and fits the finger's map.

use crate::model::angle_map::{FitError, QuadraticFit, fit_quadratic};

/// The header a calibration table must start with.
pub const HEADER: [&str; 2] = ["pressure_mpa", "angle_deg"];

/// Why a calibration table could not be read; `at` is the file and the line (`table.csv:3`).
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{source_name}: {source}")]
    Csv {
        source_name: String,
        #[source]
        source: csv::Error,
    },
    #[error("{at}: the header must be `{}`, got `{got}`", HEADER.join(","))]
    Header { at: String, got: String },
    #[error("{at}: expected 2 fields (pressure_mpa,angle_deg), got {count}")]
    FieldCount { at: String, count: usize },
    #[error("{at}: {field} {text:?} is not a number")]
    NotANumber { at: String, field: &'static str, text: String },
    #[error("{at}: {field} {text:?} is not finite")]
    NotFinite { at: String, field: &'static str, text: String },
    #[error("{at}: pressure_mpa {pressure_mpa} must lie in [0, 10] MPa (gauge)")]
    PressureRange { at: String, pressure_mpa: f64 },
    #[error("{source_name}: no data rows after the header")]
    NoRows { source_name: String },
}

/// Why a table gives no usable angle map.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error(transparent)]
    Fit(#[from] FitError),
    #[error("the fit θ = {mu1:.4}·p² + {mu2:.4}·p does not increase with pressure: check the table")]
    NotIncreasing { mu1: f64, mu2: f64 },
}

/// Reads a calibration table; errors name the file and the line.
pub fn read_table(text: &str, source_name: &str) -> Result<Vec<(f64, f64)>, TableError> {
    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).trim(csv::Trim::All).flexible(true).from_reader(text.as_bytes());
    let mut points = Vec::new();
    for (index, record) in reader.records().enumerate() {
        let record = record.map_err(|source| TableError::Csv { source_name: source_name.to_owned(), source })?;
        let line = record.position().map_or(index as u64 + 1, |p| p.line());
        let at = || format!("{source_name}:{line}");
        let fields: Vec<&str> = record.iter().collect();
        if index == 0 {
            if fields != HEADER {
                return Err(TableError::Header { at: at(), got: fields.join(",") });
            }
            continue;
        }
        if fields.iter().all(|f| f.is_empty()) {
            continue;
        }
        if fields.len() != 2 {
            return Err(TableError::FieldCount { at: at(), count: fields.len() });
        }
        let number = |field: &'static str, text: &str| -> Result<f64, TableError> {
            let value: f64 =
                text.parse().map_err(|_| TableError::NotANumber { at: at(), field, text: text.to_owned() })?;
            if value.is_finite() {
                Ok(value)
            } else {
                Err(TableError::NotFinite { at: at(), field, text: text.to_owned() })
            }
        };
        let pressure = number("pressure_mpa", fields[0])?;
        let angle = number("angle_deg", fields[1])?;
        if !(0.0..=10.0).contains(&pressure) {
            return Err(TableError::PressureRange { at: at(), pressure_mpa: pressure });
        }
        points.push((pressure, angle));
    }
    if points.is_empty() {
        return Err(TableError::NoRows { source_name: source_name.to_owned() });
    }
    Ok(points)
}

/// Fits a table and its dead zone. The quadratic θ = μ1·p² + μ2·p through every point comes
/// first, with a suggested dead zone (0 where it rises from the origin, else twice the pressure
/// where it crosses zero). Points taken inside the finger's dead zone, where the map is the line
/// from the origin to θ(p_dz) (see `angle_map`), bend that quadratic: so the dead zone is also
/// searched, the points below it fitted on its line and those above on the quadratic, and the
/// search's fit is taken where it halves the squared error.
pub fn fit_table(points: &[(f64, f64)]) -> Result<(QuadraticFit, f64), CalibrationError> {
    let fit = fit_quadratic(points)?;
    let quadratic = (fit, if fit.mu2 >= 0.0 { 0.0 } else { 2.0 * -fit.mu2 / fit.mu1 });
    let (fit, dead_zone_mpa) = match fit_with_dead_zone(points) {
        Some((piecewise, dead_zone)) if piecewise.rmse_deg.powi(2) < 0.5 * fit.rmse_deg.powi(2) => {
            (piecewise, dead_zone)
        }
        _ => quadratic,
    };
    if fit.mu1 < 0.0 || (fit.mu1 == 0.0 && fit.mu2 <= 0.0) {
        return Err(CalibrationError::NotIncreasing { mu1: fit.mu1, mu2: fit.mu2 });
    }
    Ok((fit, dead_zone_mpa))
}

/// The best fit of the map with its dead zone among dead zones that put at least one point on
/// the line and two on the quadratic (every 2.5 kPa), if any gives a valid map.
fn fit_with_dead_zone(points: &[(f64, f64)]) -> Option<(QuadraticFit, f64)> {
    let highest = points.iter().map(|(p, _)| *p).fold(0.0, f64::max);
    let mut best: Option<(QuadraticFit, f64)> = None;
    for step in 1.. {
        let dead_zone = step as f64 * 0.0025;
        if dead_zone >= highest {
            break;
        }
        let below = points.iter().filter(|(p, _)| *p > 0.0 && *p < dead_zone).count();
        let above = points.iter().filter(|(p, _)| *p >= dead_zone).count();
        if below == 0 || above < 2 {
            continue;
        }
        // θ = μ1·x1 + μ2·x2 with (x1, x2) = (p², p) above the dead zone and (p_dz·p, p) below.
        let regressors = |p: f64| if p >= dead_zone { (p * p, p) } else { (dead_zone * p, p) };
        let (mut s11, mut s12, mut s22, mut s1y, mut s2y) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(p, y) in points {
            let (x1, x2) = regressors(p);
            (s11, s12, s22, s1y, s2y) = (s11 + x1 * x1, s12 + x1 * x2, s22 + x2 * x2, s1y + x1 * y, s2y + x2 * y);
        }
        let det = s11 * s22 - s12 * s12;
        if det.abs() <= 1e-12 * s11 * s22 {
            continue;
        }
        let (mu1, mu2) = ((s1y * s22 - s2y * s12) / det, (s11 * s2y - s12 * s1y) / det);
        if crate::model::angle_map::AngleMap::from_calibration(mu1, mu2, dead_zone).is_err() {
            continue;
        }
        let n = points.len() as f64;
        let mean = points.iter().map(|(_, y)| y).sum::<f64>() / n;
        let (mut ss_res, mut ss_tot) = (0.0, 0.0);
        for &(p, y) in points {
            let (x1, x2) = regressors(p);
            ss_res += (y - mu1 * x1 - mu2 * x2).powi(2);
            ss_tot += (y - mean).powi(2);
        }
        let fit = QuadraticFit {
            mu1,
            mu2,
            r2: if ss_tot > 0.0 { 1.0 - ss_res / ss_tot } else { f64::NAN },
            rmse_deg: (ss_res / n).sqrt(),
            points: points.len(),
        };
        if best.as_ref().is_none_or(|(b, _)| fit.rmse_deg < b.rmse_deg) {
            best = Some((fit, dead_zone));
        }
    }
    best
}

/// The `[finger.calibration]` snippet for a fit of `points` points of `source`, with its R² and
/// RMSE in comments, ready to paste.
pub fn snippet(fit: &QuadraticFit, dead_zone_mpa: f64, source: &str) -> String {
    format!(
        "# θ = μ1·p² + μ2·p fitted by least squares to {} points of {source}\n\
         # R² = {:.5}, RMSE = {:.3} deg; paste into the finger's section:\n\
         [finger.calibration]\nmu1 = {:.4}\nmu2 = {:.4}\ndead_zone_mpa = {dead_zone_mpa:.4}",
        fit.points, fit.r2, fit.rmse_deg, fit.mu1, fit.mu2
    )
}

/// The one-line JSON of a fit that tools read: `mu1`, `mu2`, `r2`, `rmse_deg`, `points`,
/// `dead_zone_mpa`.
pub fn json(fit: &QuadraticFit, dead_zone_mpa: f64) -> serde_json::Value {
    serde_json::json!({
        "mu1": fit.mu1,
        "mu2": fit.mu2,
        "r2": fit.r2,
        "rmse_deg": fit.rmse_deg,
        "points": fit.points,
        "dead_zone_mpa": dead_zone_mpa,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::angle_map::AngleMap;

    #[test]
    fn reads_and_fits_a_table() {
        let text = "pressure_mpa,angle_deg\n0,0\n0.1,10.221\n0.2,46.989\n";
        let points = read_table(text, "t.csv").unwrap();
        assert_eq!(points.len(), 3);
        let (fit, dead_zone) = fit_table(&points).unwrap();
        assert!(AngleMap::from_calibration(fit.mu1, fit.mu2, dead_zone).is_ok());
    }

    #[test]
    fn points_inside_the_dead_zone_are_fitted_on_its_line() {
        let truth = AngleMap::from_calibration(1353.5, 4.61, 0.08).unwrap();
        let points: Vec<(f64, f64)> =
            [0.0, 0.06, 0.10, 0.14, 0.18, 0.22, 0.26].iter().map(|&p| (p, truth.angle(p * 1e6).to_degrees())).collect();
        let (fit, dead_zone) = fit_table(&points).unwrap();
        assert!((fit.mu1 - 1353.5).abs() < 1e-6 && (fit.mu2 - 4.61).abs() < 1e-6, "{fit:?}");
        assert!((dead_zone - 0.08).abs() < 0.02, "{dead_zone}");
        // Table 1 has no point inside a dead zone that the quadratic misses: its fit stands.
        let (table_1, _) = fit_table(&crate::model::angle_map::tests::TABLE_1).unwrap();
        assert!((table_1.mu1 - 1177.64).abs() < 0.01, "{table_1:?}");
    }

    #[test]
    fn errors_carry_line_numbers() {
        assert!(read_table("p,a\n", "t.csv").unwrap_err().to_string().contains("t.csv:1: the header"));
        let e = read_table("pressure_mpa,angle_deg\n0.1,1\n0.2,abc\n", "t.csv").unwrap_err().to_string();
        assert!(e.starts_with("t.csv:3: angle_deg"), "{e}");
        let e = read_table("pressure_mpa,angle_deg\n0.1,1,3\n", "t.csv").unwrap_err().to_string();
        assert!(e.starts_with("t.csv:2: expected 2 fields"), "{e}");
        let e = read_table("pressure_mpa,angle_deg\n-0.1,1\n", "t.csv").unwrap_err().to_string();
        assert!(e.starts_with("t.csv:2: pressure_mpa"), "{e}");
    }
}
