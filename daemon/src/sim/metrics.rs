//! Figures of merit of a run, computed from its CSV rows and its scenario: per-step steady error,
//! overshoot and 2 % settling time, the sine's RMS error, valve openings per second.

use serde::Serialize;

use crate::sim::runner::Row;
use crate::sim::scenario::Scenario;

/// Figures of one step (a change of the angle setpoint outside sine windows).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepMetrics {
    pub at_s: f64,
    pub from_deg: f64,
    pub to_deg: f64,
    /// Mean |θ − θ_ref| over the last 0.5 s of the step.
    pub steady_error_deg: f64,
    /// Largest excursion past the new setpoint, in the direction of the step.
    pub overshoot_deg: f64,
    /// Time until |θ − θ_ref| stays within 2 % of the step; the step's length if it never does.
    pub settling_time_s: f64,
    pub settled: bool,
}

/// Figures of a whole run. Absent figures (no step, no sine) are null in JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Mean over the steps of their steady error (for `leak`: the error over 1.5–2 s).
    pub steady_error_deg: Option<f64>,
    pub max_steady_error_deg: Option<f64>,
    pub overshoot_deg: Option<f64>,
    /// Largest 2 % settling time of the steps.
    pub settling_time_s: Option<f64>,
    /// RMS of θ − θ_ref over each sine window but its first second.
    pub sine_rms_error_deg: Option<f64>,
    pub mean_abs_error_deg: f64,
    pub openings_per_s_k1: f64,
    pub openings_per_s_k2: f64,
    pub max_pressure_kpa: f64,
    /// Every fault bit the diagnosis found in any period (a healthy plant: none).
    pub diagnosis_faults: u32,
    pub steps: Vec<StepMetrics>,
}

/// Computes the figures of `rows`, one per control period of `scenario`.
pub fn compute(rows: &[Row], scenario: &Scenario) -> Metrics {
    let steps = step_windows(scenario)
        .into_iter()
        .filter_map(|(start, end, from, to)| step_metrics(rows, start, end, from, to))
        .collect::<Vec<_>>();
    let moving: Vec<&StepMetrics> = steps.iter().filter(|s| s.from_deg != s.to_deg).collect();
    let mean = |values: &[f64]| (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64);
    let max = |values: &[f64]| values.iter().copied().reduce(f64::max);
    let steady: Vec<f64> = steps.iter().map(|s| s.steady_error_deg).collect();
    let overshoot: Vec<f64> = moving.iter().map(|s| s.overshoot_deg).collect();
    let settling: Vec<f64> = moving.iter().map(|s| s.settling_time_s).collect();
    let duration = scenario.duration_s;
    let mut sine_sq = (0.0, 0usize);
    for window in &scenario.sines {
        let from = if window.to_s - window.from_s > 1.0 { window.from_s + 1.0 } else { window.from_s };
        for row in rows.iter().filter(|r| r.t_s >= from && r.t_s < window.to_s) {
            sine_sq.0 += (row.theta_deg - row.theta_ref_deg).powi(2);
            sine_sq.1 += 1;
        }
    }
    let count_openings = |valve: fn(&Row) -> u8| {
        rows.windows(2).filter(|w| valve(&w[0]) == 0 && valve(&w[1]) == 1).count()
            + rows.first().map_or(0, |r| valve(r) as usize)
    };
    Metrics {
        steady_error_deg: mean(&steady),
        max_steady_error_deg: max(&steady),
        overshoot_deg: max(&overshoot),
        settling_time_s: max(&settling),
        sine_rms_error_deg: (sine_sq.1 > 0).then(|| (sine_sq.0 / sine_sq.1 as f64).sqrt()),
        mean_abs_error_deg: rows.iter().map(|r| (r.theta_deg - r.theta_ref_deg).abs()).sum::<f64>()
            / rows.len().max(1) as f64,
        openings_per_s_k1: count_openings(|r| r.k1) as f64 / duration,
        openings_per_s_k2: count_openings(|r| r.k2) as f64 / duration,
        max_pressure_kpa: rows.iter().map(|r| r.p_kpa).fold(0.0, f64::max),
        diagnosis_faults: rows.iter().fold(0, |all, r| all | r.faults),
        steps,
    }
}

/// The steps of a scenario as (start, end, from, to): each setpoint holds until the next setpoint or
/// sine window or the end, starting from the angle that held before it (0 at the start).
fn step_windows(scenario: &Scenario) -> Vec<(f64, f64, f64, f64)> {
    let mut windows = Vec::new();
    for (i, s) in scenario.setpoints.iter().enumerate() {
        if scenario.in_sine(s.at_s) {
            continue;
        }
        let next_setpoint = scenario.setpoints.get(i + 1).map_or(scenario.duration_s, |n| n.at_s);
        let next_sine = scenario.sines.iter().map(|w| w.from_s).filter(|&f| f > s.at_s).fold(f64::INFINITY, f64::min);
        let end = next_setpoint.min(next_sine).min(scenario.duration_s);
        if end <= s.at_s {
            continue;
        }
        let from = if s.at_s > 0.0 { scenario.angle_deg_at(s.at_s - 1e-9) } else { 0.0 };
        windows.push((s.at_s, end, from, s.angle_deg));
    }
    windows
}

fn step_metrics(rows: &[Row], start: f64, end: f64, from: f64, to: f64) -> Option<StepMetrics> {
    let in_step: Vec<&Row> = rows.iter().filter(|r| r.t_s >= start && r.t_s < end).collect();
    let last = in_step.last()?;
    let steady_from = (end - 0.5).max(start);
    let tail: Vec<f64> = in_step.iter().filter(|r| r.t_s >= steady_from).map(|r| (r.theta_deg - to).abs()).collect();
    let direction = if to >= from { 1.0 } else { -1.0 };
    let overshoot = in_step.iter().map(|r| direction * (r.theta_deg - to)).fold(0.0, f64::max);
    let band = 0.02 * (to - from).abs();
    let last_outside = in_step.iter().rev().find(|r| (r.theta_deg - to).abs() > band);
    let period = if in_step.len() > 1 { in_step[1].t_s - in_step[0].t_s } else { 0.0 };
    let (settling_time_s, settled) = match last_outside {
        None => (0.0, true),
        Some(r) if r.t_s >= last.t_s => (end - start, false),
        Some(r) => (r.t_s + period - start, true),
    };
    Some(StepMetrics {
        at_s: start,
        from_deg: from,
        to_deg: to,
        steady_error_deg: tail.iter().sum::<f64>() / tail.len().max(1) as f64,
        overshoot_deg: overshoot,
        settling_time_s,
        settled,
    })
}
