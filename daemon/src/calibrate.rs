//! `fingerd calibrate`: reads a table of (pressure MPa, angle deg) and fits the finger's map.

use crate::model::angle_map::{QuadraticFit, fit_quadratic};

/// The header a calibration table must start with.
pub const HEADER: [&str; 2] = ["pressure_mpa", "angle_deg"];

/// Reads a calibration table; errors name the file and the line.
pub fn read_table(text: &str, source_name: &str) -> Result<Vec<(f64, f64)>, String> {
    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).trim(csv::Trim::All).flexible(true).from_reader(text.as_bytes());
    let mut points = Vec::new();
    for (index, record) in reader.records().enumerate() {
        let record = record.map_err(|e| format!("{source_name}: {e}"))?;
        let line = record.position().map_or(index as u64 + 1, |p| p.line());
        let fields: Vec<&str> = record.iter().collect();
        if index == 0 {
            if fields != HEADER {
                return Err(format!(
                    "{source_name}:{line}: the header must be `{}`, got `{}`",
                    HEADER.join(","),
                    fields.join(",")
                ));
            }
            continue;
        }
        if fields.iter().all(|f| f.is_empty()) {
            continue;
        }
        if fields.len() != 2 {
            return Err(format!(
                "{source_name}:{line}: expected 2 fields (pressure_mpa,angle_deg), got {}",
                fields.len()
            ));
        }
        let number = |name: &str, text: &str| -> Result<f64, String> {
            let value: f64 =
                text.parse().map_err(|_| format!("{source_name}:{line}: {name} {text:?} is not a number"))?;
            if value.is_finite() {
                Ok(value)
            } else {
                Err(format!("{source_name}:{line}: {name} {text:?} is not finite"))
            }
        };
        let pressure = number("pressure_mpa", fields[0])?;
        let angle = number("angle_deg", fields[1])?;
        if !(0.0..=10.0).contains(&pressure) {
            return Err(format!("{source_name}:{line}: pressure_mpa {pressure} must lie in [0, 10] MPa (gauge)"));
        }
        points.push((pressure, angle));
    }
    if points.is_empty() {
        return Err(format!("{source_name}: no data rows after the header"));
    }
    Ok(points)
}

/// Fits a table and suggests a dead zone: 0 where the quadratic rises from the origin, else twice
/// the pressure where it crosses zero (the map is linear below the dead zone, see `angle_map`).
pub fn fit_table(points: &[(f64, f64)]) -> Result<(QuadraticFit, f64), String> {
    let fit = fit_quadratic(points).map_err(|e| e.to_string())?;
    if fit.mu1 < 0.0 || (fit.mu1 == 0.0 && fit.mu2 <= 0.0) {
        return Err(format!(
            "the fit θ = {:.4}·p² + {:.4}·p does not increase with pressure: check the table",
            fit.mu1, fit.mu2
        ));
    }
    let dead_zone_mpa = if fit.mu2 >= 0.0 { 0.0 } else { 2.0 * -fit.mu2 / fit.mu1 };
    Ok((fit, dead_zone_mpa))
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
    fn errors_carry_line_numbers() {
        assert!(read_table("p,a\n", "t.csv").unwrap_err().contains("t.csv:1: the header"));
        let e = read_table("pressure_mpa,angle_deg\n0.1,1\n0.2,abc\n", "t.csv").unwrap_err();
        assert!(e.starts_with("t.csv:3: angle_deg"), "{e}");
        let e = read_table("pressure_mpa,angle_deg\n0.1,1,3\n", "t.csv").unwrap_err();
        assert!(e.starts_with("t.csv:2: expected 2 fields"), "{e}");
        let e = read_table("pressure_mpa,angle_deg\n-0.1,1\n", "t.csv").unwrap_err();
        assert!(e.starts_with("t.csv:2: pressure_mpa"), "{e}");
    }
}
