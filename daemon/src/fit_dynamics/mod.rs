//! `fingerd fit-dynamics` without its I/O: fits the finger's bending, ωn and ζ of `model::finger`,
//! to a recording of its chamber pressure and its angle measured over the same time by a camera or
//! an IMU on a clock of its own.
//!
//! The model is the one the controller shapes its reference with: the finger follows the static
//! angle of the calibrated map, θ̈ = ωn²·(θ_s(p) − θ) − 2·ζ·ωn·θ̇, driven here by the recorded
//! pressure. The measured angle may have a zero of its own (a camera's), taken out as a constant.
//! The fit is a least-squares one over (ωn, ζ, clock offset) by nested grids: first the
//! offset alone with the configured dynamics, then a coarse grid of ωn and ζ over the whole
//! search, each point with its own best offset, then grids that zoom in on the best point. No
//! gradient and no starting guess to get wrong: the coarse grid sees every basin.

pub mod inputs;

use crate::model::angle_map::AngleMap;
use crate::model::finger::FingerDynamics;

/// Samples of one quantity, their times strictly increasing (s).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    t_s: Vec<f64>,
    value: Vec<f64>,
}

/// Where a series is not one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeriesError {
    #[error("sample {index}: its time {t_s} s is not after the one before ({before} s)")]
    NotIncreasing { index: usize, t_s: f64, before: f64 },
    #[error("sample {index}: its time or value is not a finite number")]
    NotFinite { index: usize },
}

impl Series {
    /// Appends a sample; it must come after the last one.
    pub fn push(&mut self, t_s: f64, value: f64) -> Result<(), SeriesError> {
        let index = self.t_s.len();
        if !(t_s.is_finite() && value.is_finite()) {
            return Err(SeriesError::NotFinite { index });
        }
        if let Some(&before) = self.t_s.last()
            && t_s <= before
        {
            return Err(SeriesError::NotIncreasing { index, t_s, before });
        }
        self.t_s.push(t_s);
        self.value.push(value);
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// First and last time, s (0, 0 when empty).
    pub fn span_s(&self) -> (f64, f64) {
        (self.t_s.first().copied().unwrap_or(0.0), self.t_s.last().copied().unwrap_or(0.0))
    }

    /// The median interval between samples, s.
    fn median_interval_s(&self) -> f64 {
        let mut intervals: Vec<f64> = self.t_s.windows(2).map(|w| w[1] - w[0]).collect();
        if intervals.is_empty() {
            return f64::INFINITY;
        }
        let middle = intervals.len() / 2;
        *intervals.select_nth_unstable_by(middle, f64::total_cmp).1
    }

    fn value_span(&self) -> f64 {
        span(&self.value)
    }

    /// The value at `t_s`, linear between samples (`t_s` within the span).
    fn at(&self, t_s: f64) -> f64 {
        let i = self.t_s.partition_point(|&t| t <= t_s).clamp(1, self.t_s.len() - 1);
        let (t0, t1) = (self.t_s[i - 1], self.t_s[i]);
        let w = ((t_s - t0) / (t1 - t0)).clamp(0.0, 1.0);
        self.value[i - 1] + w * (self.value[i] - self.value[i - 1])
    }
}

/// What the fit needs of its inputs.
pub mod needs {
    /// Samples of the pressure recording, and its slowest median rate, Hz.
    pub const PRESSURE_SAMPLES: usize = 200;
    pub const PRESSURE_RATE_HZ: f64 = 100.0;
    /// Samples of the measured angle, and its slowest median rate, Hz.
    pub const ANGLE_SAMPLES: usize = 60;
    pub const ANGLE_RATE_HZ: f64 = 60.0;
    /// How far the angle must move over the recording, deg: steps, not a hold.
    pub const MOTION_DEG: f64 = 5.0;
}

/// The search: ωn from this fraction to this multiple of the configured one, and ζ over this range.
const NATURAL_SPAN: (f64, f64) = (1.0 / 3.0, 3.0);
const DAMPING_SPAN: (f64, f64) = (0.02, 2.0);
/// The model's first this long is left out: it starts at rest on the first pressure's angle, s.
const WARM_UP_S: f64 = 0.3;
/// The model's integration step, s: the recorded pressure is taken at this interval.
const STEP_S: f64 = 1e-3;

/// Why the fit could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("{what} holds {samples} samples; the fit needs at least {needed}")]
    TooFew { what: &'static str, samples: usize, needed: usize },
    #[error("{what} comes at {rate_hz:.1} Hz (its median interval); the fit needs at least {needed_hz} Hz")]
    TooSlow { what: &'static str, rate_hz: f64, needed_hz: f64 },
    #[error(
        "{what} moves over {span_deg:.2}° only; the fit needs steps of at least {}° (docs/bring-up.md, \"The finger's dynamics\")",
        needs::MOTION_DEG
    )]
    NoMotion { what: &'static str, span_deg: f64 },
    #[error(
        "the best fit lies at the edge of the search ({parameter} = {value:.3}, searched {low:.3}–{high:.3}): the recording does not show the finger's dynamics, or [finger.calibration] is far from this finger"
    )]
    AtEdge { parameter: &'static str, value: f64, low: f64, high: f64 },
}

/// What the fit found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fitted {
    pub dynamics: FingerDynamics,
    /// Add it to a time of the measured angles to get the recording's time, s.
    pub clock_offset_s: f64,
    /// The measured angle's RMS distance from the fitted model's (its mean taken out), deg.
    pub rmse_deg: f64,
    /// The measured angle's mean distance from the model's: a camera's zero that is not the
    /// calibration's, deg (taken out of the fit).
    pub angle_offset_deg: f64,
    /// The measured angles the RMS is over (those inside the recording).
    pub samples: usize,
}

/// Fits the dynamics that carry `pressure_pa` through `map` to `angle_rad`, and the offset between
/// their clocks; `configured` sets the range of the search around it.
pub fn fit(
    map: &AngleMap,
    pressure_pa: &Series,
    angle_rad: &Series,
    configured: FingerDynamics,
) -> Result<Fitted, FitError> {
    check(pressure_pa, "the recording", needs::PRESSURE_SAMPLES, needs::PRESSURE_RATE_HZ)?;
    check(angle_rad, "the measured angle", needs::ANGLE_SAMPLES, needs::ANGLE_RATE_HZ)?;
    let span_deg = angle_rad.value_span().to_degrees();
    if span_deg < needs::MOTION_DEG {
        return Err(FitError::NoMotion { what: "the measured angle", span_deg });
    }
    let problem = Problem::new(map, pressure_pa, angle_rad);
    let static_span_deg = problem.static_span().to_degrees();
    if static_span_deg < needs::MOTION_DEG {
        return Err(FitError::NoMotion {
            what: "the recording's pressure, through the angle map,",
            span_deg: static_span_deg,
        });
    }
    let ln_wn = configured.natural_frequency.ln();
    let ln_range = (ln_wn + NATURAL_SPAN.0.ln(), ln_wn + NATURAL_SPAN.1.ln());
    let z_range = DAMPING_SPAN;

    // The offset alone, with the configured dynamics, over every offset that leaves enough overlap.
    let response = problem.respond(configured);
    let (low, high) = problem.offset_range();
    let coarse = ((high - low) / 2e-3).ceil().max(1.0) as usize;
    let offset = zoom_1d(|c| problem.cost(&response, c), (low, high), coarse + 1, 1).0;
    let offset = zoom_1d(|c| problem.cost(&response, c), (offset - 2e-3, offset + 2e-3), 21, 3).0;

    // ωn and ζ, each point with its own offset near that one.
    let cost = |ln_w: f64, z: f64| -> (f64, f64) {
        let response = problem.respond(FingerDynamics { natural_frequency: ln_w.exp(), damping: z });
        let (c, cost) = zoom_1d(|c| problem.cost(&response, c), (offset - 0.03, offset + 0.03), 25, 3);
        (cost, c)
    };
    let (mut best, mut best_cost, mut best_offset) = ((ln_wn, configured.damping), f64::INFINITY, offset);
    const COARSE: usize = 25;
    let at = |range: (f64, f64), k: usize, n: usize| range.0 + (range.1 - range.0) * k as f64 / (n - 1) as f64;
    for i in 0..COARSE {
        for j in 0..COARSE {
            let point = (at(ln_range, i, COARSE), at(z_range, j, COARSE));
            let (c, o) = cost(point.0, point.1);
            if c < best_cost {
                (best, best_cost, best_offset) = (point, c, o);
            }
        }
    }
    let mut half = ((ln_range.1 - ln_range.0) / (COARSE - 1) as f64, (z_range.1 - z_range.0) / (COARSE - 1) as f64);
    while half.0 > 1e-5 || half.1 > 1e-5 {
        let center = best;
        for i in 0..5 {
            for j in 0..5 {
                let ln_w = (center.0 + half.0 * (i as f64 - 2.0) / 2.0).clamp(ln_range.0, ln_range.1);
                let z = (center.1 + half.1 * (j as f64 - 2.0) / 2.0).clamp(z_range.0, z_range.1);
                let (c, o) = cost(ln_w, z);
                if c < best_cost {
                    (best, best_cost, best_offset) = ((ln_w, z), c, o);
                }
            }
        }
        half = (half.0 / 2.0, half.1 / 2.0);
    }
    let edge = |value: f64, (low, high): (f64, f64)| (value - low).abs() < 1e-9 || (high - value).abs() < 1e-9;
    let hz = |ln_w: f64| ln_w.exp() / std::f64::consts::TAU;
    if edge(best.0, ln_range) {
        return Err(FitError::AtEdge {
            parameter: "natural_hz",
            value: hz(best.0),
            low: hz(ln_range.0),
            high: hz(ln_range.1),
        });
    }
    if edge(best.1, z_range) {
        return Err(FitError::AtEdge { parameter: "damping", value: best.1, low: z_range.0, high: z_range.1 });
    }
    let dynamics = FingerDynamics { natural_frequency: best.0.exp(), damping: best.1 };
    let inside = problem.inside(best_offset);
    let samples = inside.len();
    let (bias, _) = problem.residuals(&problem.respond(dynamics), best_offset, inside);
    Ok(Fitted {
        dynamics,
        clock_offset_s: best_offset,
        rmse_deg: best_cost.to_degrees(),
        angle_offset_deg: bias.to_degrees(),
        samples,
    })
}

fn check(series: &Series, what: &'static str, needed: usize, needed_hz: f64) -> Result<(), FitError> {
    if series.len() < needed {
        return Err(FitError::TooFew { what, samples: series.len(), needed });
    }
    let rate_hz = 1.0 / series.median_interval_s();
    // A camera's "60 Hz" may be 59.94: a rate within 1 % of the one needed passes.
    if rate_hz < 0.99 * needed_hz {
        return Err(FitError::TooSlow { what, rate_hz, needed_hz });
    }
    Ok(())
}

/// The recording on a uniform grid, and the measured angles to hold the model against.
struct Problem<'a> {
    /// The static angle of the recorded pressure at t0 + k·step, rad.
    static_angle: Vec<f64>,
    t0: f64,
    step: f64,
    angle: &'a Series,
    /// Fewest measured angles an offset must leave inside the recording.
    min_overlap: usize,
}

impl<'a> Problem<'a> {
    fn new(map: &AngleMap, pressure_pa: &Series, angle: &'a Series) -> Self {
        let (t0, t1) = pressure_pa.span_s();
        let step = STEP_S;
        let points = ((t1 - t0) / step).floor() as usize + 1;
        let static_angle = (0..points).map(|k| map.angle(pressure_pa.at(t0 + k as f64 * step))).collect();
        let (a0, a1) = angle.span_s();
        let recording_s = t1 - t0 - WARM_UP_S;
        let angle_rate = (angle.len() - 1) as f64 / (a1 - a0);
        let shorter = (recording_s * angle_rate).min(angle.len() as f64);
        Self { static_angle, t0, step, angle, min_overlap: ((shorter / 2.0) as usize).max(needs::ANGLE_SAMPLES / 2) }
    }

    fn static_span(&self) -> f64 {
        span(&self.static_angle)
    }

    /// The model's angle on the grid, from rest on the first static angle (classic Runge–Kutta, the
    /// static angle linear within a step).
    fn respond(&self, dynamics: FingerDynamics) -> Vec<f64> {
        let (wn, z) = (dynamics.natural_frequency, dynamics.damping);
        let substeps = (wn * self.step / 0.2).ceil().max(1.0) as usize;
        let h = self.step / substeps as f64;
        let accel = |x: f64, v: f64, u: f64| wn * wn * (u - x) - 2.0 * z * wn * v;
        let mut out = Vec::with_capacity(self.static_angle.len());
        let (mut x, mut v) = (self.static_angle[0], 0.0);
        out.push(x);
        for w in self.static_angle.windows(2) {
            for s in 0..substeps {
                let u = |f: f64| w[0] + (w[1] - w[0]) * (s as f64 + f) / substeps as f64;
                let (u0, um, u1) = (u(0.0), u(0.5), u(1.0));
                let (k1x, k1v) = (v, accel(x, v, u0));
                let (k2x, k2v) = (v + 0.5 * h * k1v, accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v, um));
                let (k3x, k3v) = (v + 0.5 * h * k2v, accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v, um));
                let (k4x, k4v) = (v + h * k3v, accel(x + h * k3x, v + h * k3v, u1));
                x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
                v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            }
            out.push(x);
        }
        out
    }

    /// The offsets that leave `min_overlap` measured angles inside the recording (past its warm-up).
    fn offset_range(&self) -> (f64, f64) {
        let first = self.t0 + WARM_UP_S;
        let last = self.t0 + (self.static_angle.len() - 1) as f64 * self.step;
        let times = &self.angle.t_s;
        let n = self.min_overlap.min(times.len());
        // Earliest: the last n angles start at the recording's first usable time; latest: the first
        // n end at its end.
        (first - times[times.len() - n], last - times[n - 1])
    }

    /// The measured angles inside the recording at offset `c`, as a range of indices.
    fn inside(&self, c: f64) -> std::ops::Range<usize> {
        let first = self.t0 + WARM_UP_S;
        let last = self.t0 + (self.static_angle.len() - 1) as f64 * self.step;
        let times = &self.angle.t_s;
        times.partition_point(|&t| t + c < first)..times.partition_point(|&t| t + c <= last)
    }

    /// The RMS distance, rad, between the measured angles and the model's `response` at offset
    /// `c`; infinite where too few overlap.
    fn cost(&self, response: &[f64], c: f64) -> f64 {
        let inside = self.inside(c);
        if inside.len() < self.min_overlap {
            return f64::INFINITY;
        }
        let (bias, square) = self.residuals(response, c, inside);
        (square - bias * bias).max(0.0).sqrt()
    }

    /// The mean residual (the measured angle's zero against the map's) and the mean square one at
    /// offset `c` over the measured angles `inside`.
    fn residuals(&self, response: &[f64], c: f64, inside: std::ops::Range<usize>) -> (f64, f64) {
        let n = inside.len() as f64;
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for j in inside {
            let x = (self.angle.t_s[j] + c - self.t0) / self.step;
            let i = (x.floor() as usize).min(response.len() - 2);
            let w = x - i as f64;
            let model = response[i] + w * (response[i + 1] - response[i]);
            let r = self.angle.value[j] - model;
            sum += r;
            sum_sq += r * r;
        }
        (sum / n, sum_sq / n)
    }
}

/// The highest value less the lowest.
fn span(values: &[f64]) -> f64 {
    let (low, high) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
    high - low
}

/// The least of `f` over `range` by nested grids of `points` points, `levels` deep: (x, f(x)).
fn zoom_1d(f: impl Fn(f64) -> f64, range: (f64, f64), points: usize, levels: usize) -> (f64, f64) {
    let (mut low, mut high) = range;
    let (mut best, mut best_cost) = (0.5 * (low + high), f64::INFINITY);
    for _ in 0..levels {
        let step = (high - low) / (points - 1).max(1) as f64;
        for k in 0..points {
            let x = low + step * k as f64;
            let cost = f(x);
            if cost < best_cost {
                (best, best_cost) = (x, cost);
            }
        }
        (low, high) = ((best - step).max(range.0), (best + step).min(range.1));
    }
    (best, best_cost)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A finger driven through steps of pressure at 1 kHz, and its angle seen at 60 Hz on a clock
    /// `offset_s` behind, from a zero 2° below the calibration's.
    fn traces(truth: FingerDynamics, offset_s: f64) -> (AngleMap, Series, Series) {
        let map = AngleMap::from_calibration(255.0, 182.0, 0.026).unwrap();
        let mut pressure = Series::default();
        let mut angle = Series::default();
        let mut state = crate::model::finger::FingerState::default();
        let levels: [f64; 7] = [0.0, 150e3, 60e3, 250e3, 100e3, 200e3, 0.0];
        let mut next_camera = 0.0;
        for k in 0..7000u32 {
            let t = f64::from(k) * 1e-3;
            // Each level reached at 2 MPa/s, as valves fill.
            let level = levels[(k / 1000) as usize];
            let before = levels[((k / 1000) as usize).saturating_sub(1)];
            let ramp = (f64::from(k % 1000) * 1e-3 * 2e6).min((level - before).abs());
            let p = before + ramp.copysign(level - before);
            pressure.push(t, p).unwrap();
            for s in 0..50u32 {
                truth.step(&mut state, map.angle(p), 20e-6);
                let now = t + f64::from(s + 1) * 20e-6;
                if now >= next_camera {
                    angle.push(now - offset_s, state.angle + 2f64.to_radians()).unwrap();
                    next_camera += 1.0 / 60.0;
                }
            }
        }
        (map, pressure, angle)
    }

    #[test]
    fn finds_the_dynamics_and_the_clock_of_a_noiseless_finger() {
        let truth = FingerDynamics { natural_frequency: std::f64::consts::TAU * 9.0, damping: 0.3 };
        let (map, pressure, angle) = traces(truth, -1.234);
        let configured = FingerDynamics { natural_frequency: std::f64::consts::TAU * 12.0, damping: 0.4 };
        let fitted = fit(&map, &pressure, &angle, configured).unwrap();
        let hz = fitted.dynamics.natural_frequency / std::f64::consts::TAU;
        assert!((hz - 9.0).abs() < 0.05, "{fitted:?}");
        assert!((fitted.dynamics.damping - 0.3).abs() < 0.005, "{fitted:?}");
        assert!((fitted.clock_offset_s + 1.234).abs() < 1e-3, "{fitted:?}");
        assert!(fitted.rmse_deg < 0.05, "{fitted:?}");
        assert!((fitted.angle_offset_deg - 2.0).abs() < 0.01, "{fitted:?}");
    }

    #[test]
    fn refuses_what_cannot_be_fitted_by_name() {
        let truth = FingerDynamics { natural_frequency: std::f64::consts::TAU * 12.0, damping: 0.4 };
        let (map, pressure, angle) = traces(truth, 0.0);
        let mut slow = Series::default();
        for k in 0..100 {
            slow.push(f64::from(k) / 30.0, f64::from(k % 2) * 0.5).unwrap();
        }
        assert!(
            matches!(fit(&map, &pressure, &slow, truth), Err(FitError::TooSlow { rate_hz, .. }) if (rate_hz - 30.0).abs() < 0.01)
        );
        let mut still = Series::default();
        for k in 0..100 {
            still.push(f64::from(k) / 60.0, 0.01).unwrap();
        }
        assert!(matches!(fit(&map, &pressure, &still, truth), Err(FitError::NoMotion { .. })));
        assert!(matches!(fit(&map, &Series::default(), &angle, truth), Err(FitError::TooFew { samples: 0, .. })));
        let mut series = Series::default();
        series.push(1.0, 0.0).unwrap();
        assert_eq!(series.push(1.0, 0.0), Err(SeriesError::NotIncreasing { index: 1, t_s: 1.0, before: 1.0 }));
        assert_eq!(series.push(2.0, f64::NAN), Err(SeriesError::NotFinite { index: 1 }));
    }
}
