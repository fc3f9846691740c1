//! What `fingerd simulate` writes: the CSV of every period and a PNG plot in the spirit of the
//! paper's Fig. 7 (angle, pressure, valve states).

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::sim::runner::Row;

/// Why an output file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Csv {
        path: String,
        #[source]
        source: csv::Error,
    },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Plot { path: String, message: String },
}

/// Writes the rows as CSV with a header row.
pub fn write_csv(path: &Path, rows: &[Row]) -> Result<(), OutputError> {
    let csv = |source| OutputError::Csv { path: path.display().to_string(), source };
    let mut writer = csv::Writer::from_path(path).map_err(csv)?;
    for row in rows {
        writer.serialize(row).map_err(csv)?;
    }
    writer.flush().map_err(|source| OutputError::Io { path: path.display().to_string(), source })
}

/// Fonts tried for the plot's text, in order; `SOFTFINGER_FONT` names another.
const FONT_PATHS: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers a sans-serif font with plotters once; false if none could be found.
fn register_font() -> bool {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *REGISTERED.get_or_init(|| {
        let custom = std::env::var("SOFTFINGER_FONT").ok();
        let found = custom.iter().map(String::as_str).chain(FONT_PATHS).find_map(|path| std::fs::read(path).ok());
        match found {
            Some(bytes) => {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
            }
            None => false,
        }
    })
}

/// Draws angle, pressure and valve states against time. Without a font the plot has no text, and
/// the returned warning says so.
pub fn write_plot(path: &Path, rows: &[Row], title: &str) -> Result<Option<String>, OutputError> {
    let labelled = register_font();
    // plotters' errors are generic over the backend; their text is what is kept.
    draw(path, rows, title, labelled)
        .map_err(|e| OutputError::Plot { path: path.display().to_string(), message: e.to_string() })?;
    Ok((!labelled)
        .then(|| format!("no TrueType font found (tried {FONT_PATHS:?} and $SOFTFINGER_FONT): the plot has no labels")))
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw(path: &Path, rows: &[Row], title: &str, labelled: bool) -> DrawResult {
    let root = BitMapBackend::new(path, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = if labelled { root.titled(title, ("sans-serif", 24))? } else { root };
    let panels = root.split_evenly((3, 1));
    let t_end = rows.last().map_or(1.0, |r| r.t_s).max(1e-3);
    let angle_max = rows.iter().map(|r| r.theta_ref_deg.max(r.theta_deg)).fold(1.0, f64::max) * 1.1;
    let pressure_max = rows.iter().map(|r| r.p_ref_kpa.max(r.p_meas_kpa)).fold(1.0, f64::max) * 1.1;
    series_panel(
        &panels[0],
        labelled,
        (t_end, angle_max),
        "angle (deg)",
        &[
            ("θ_ref (setpoint)", &BLACK, |r| r.theta_ref_deg),
            ("θ (true)", &RED, |r| r.theta_deg),
            ("θ_est (from the pressure estimate)", &BLUE, |r| r.theta_est_deg),
        ],
        rows,
    )?;
    series_panel(
        &panels[1],
        labelled,
        (t_end, pressure_max),
        "pressure (kPa)",
        &[("p_ref", &BLACK, |r| r.p_ref_kpa), ("p_meas", &GREEN, |r| r.p_meas_kpa), ("p (true)", &RED, |r| r.p_kpa)],
        rows,
    )?;
    valve_panel(&panels[2], labelled, t_end, rows)?;
    root.present()?;
    Ok(())
}

type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// A panel's axes, against time from 0 to `t_end`.
fn axes<'a, 'b>(
    area: &'a Area<'b>,
    labelled: bool,
    t_end: f64,
    y_max: f64,
    y_label: &str,
) -> Result<Chart<'a, 'b>, Box<dyn std::error::Error>> {
    let mut builder = ChartBuilder::on(area);
    builder.margin(12);
    if labelled {
        builder.x_label_area_size(36).y_label_area_size(64);
    }
    let mut chart = builder.build_cartesian_2d(0.0..t_end, 0.0..y_max)?;
    let mut mesh = chart.configure_mesh();
    if labelled {
        mesh.x_desc("t (s)").y_desc(y_label);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw()?;
    Ok(chart)
}

fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, labelled: bool) -> DrawResult {
    if labelled {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}

/// The valve states as filled bars: K1 on the lower lane, K2 on the upper.
fn valve_panel(area: &Area<'_>, labelled: bool, t_end: f64, rows: &[Row]) -> DrawResult {
    let mut chart = axes(area, labelled, t_end, 2.3, "valves: K1 low, K2 high")?;
    let lanes: [Lane<'_>; 2] = [("K1 (fill)", RED, |r| r.k1, 0.1), ("K2 (vent)", BLUE, |r| r.k2, 1.2)];
    for (name, color, open, base) in lanes {
        let mut bars = Vec::new();
        let mut opened_at = None;
        for row in rows {
            match (open(row) == 1, opened_at) {
                (true, None) => opened_at = Some(row.t_s),
                (false, Some(t0)) => {
                    bars.push(Rectangle::new([(t0, base), (row.t_s, base + 1.0)], color.filled()));
                    opened_at = None;
                }
                _ => {}
            }
        }
        if let Some(t0) = opened_at {
            bars.push(Rectangle::new([(t0, base), (t_end, base + 1.0)], color.filled()));
        }
        let drawn = chart.draw_series(bars)?;
        if labelled {
            drawn.label(name).legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.filled()));
        }
    }
    legend(&mut chart, labelled)
}

/// A valve lane: name, colour, the valve's state in a row, and the lane's base height.
type Lane<'a> = (&'a str, RGBColor, fn(&Row) -> u8, f64);

type Series<'a> = (&'a str, &'a RGBColor, fn(&Row) -> f64);

fn series_panel(
    area: &Area<'_>,
    labelled: bool,
    (t_end, y_max): (f64, f64),
    y_label: &str,
    series: &[Series<'_>],
    rows: &[Row],
) -> DrawResult {
    let mut chart = axes(area, labelled, t_end, y_max, y_label)?;
    for &(name, color, value) in series {
        let drawn =
            chart.draw_series(LineSeries::new(rows.iter().map(|r| (r.t_s, value(r))), color.stroke_width(1)))?;
        if labelled {
            drawn.label(name).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
    }
    legend(&mut chart, labelled)
}
