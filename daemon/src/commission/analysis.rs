//! What a commissioning record says about the finger: each valve's flow characteristic (ISO 6358
//! shape: a choked part and a subsonic part past the critical ratio) from the pressure rate along
//! full fills and vents, the valve delays from where the pressure ramps start and stop, the
//! minimum useful pulse from pulses of growing length, the leak from holds, and the noise from a
//! vented rest. Pressure alone sees each valve's conductance only over the chamber's volume (the
//! energy equation has C/V): the volume is taken from the configuration.

use crate::commission::procedure::{Record, Segment, Step, Valve};
use crate::model::valve_flow::IsoValve;
use crate::units::ATMOSPHERE_PA;

/// A valve's flow as pressure sees it: ṗ = `gain`·q(b) with q the ISO 6358 mass flow of a unit
/// conductance, so `gain` = k·R·T·C/V.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowFit {
    /// k·R·T·C/V, Pa/s per (kg/s of a unit conductance).
    pub gain: f64,
    pub critical_ratio: f64,
    /// Rate samples the fit used.
    pub points: usize,
}

impl FlowFit {
    /// ṗ (Pa/s, signed: K1 fills, K2 vents) at a gauge pressure.
    pub fn rate(&self, valve: Valve, supply_pa: f64, gauge_pa: f64, temperature_k: f64) -> f64 {
        self.gain * unit_flow(valve, self.critical_ratio, supply_pa, gauge_pa, temperature_k)
    }
}

/// The signed mass flow (kg/s) of a valve of unit conductance at a chamber gauge pressure.
fn unit_flow(valve: Valve, critical_ratio: f64, supply_pa: f64, gauge_pa: f64, temperature_k: f64) -> f64 {
    let unit = IsoValve { conductance: 1.0, critical_ratio };
    let chamber = gauge_pa + ATMOSPHERE_PA;
    match valve {
        Valve::Fill => unit.mass_flow(supply_pa + ATMOSPHERE_PA, chamber, temperature_k),
        Valve::Vent => -unit.mass_flow(chamber, ATMOSPHERE_PA, temperature_k),
    }
}

/// Least-squares line through `y` (one sample per period from `start`): (value at `start`,
/// slope per period).
fn line(y: &[f64]) -> Option<(f64, f64)> {
    let n = y.len();
    if n < 3 {
        return None;
    }
    let mean_x = (n - 1) as f64 / 2.0;
    let mean_y = y.iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in y.iter().enumerate() {
        let dx = i as f64 - mean_x;
        sxy += dx * (v - mean_y);
        sxx += dx * dx;
    }
    let slope = sxy / sxx;
    Some((mean_y - slope * mean_x, slope))
}

fn mean(y: &[f64]) -> f64 {
    y.iter().sum::<f64>() / y.len().max(1) as f64
}

/// Periods in `seconds` at the record's period.
fn periods(record: &Record, seconds: f64) -> usize {
    (seconds / record.period_s).round() as usize
}

/// The open-valve segments of one valve.
fn openings(record: &Record, valve: Valve) -> impl Iterator<Item = &Segment> {
    record.segments.iter().filter(move |s| matches!(s.step, Step::Open { valve: v, .. } if v == valve))
}

/// The sensor's noise, Pa: the standard deviation about a line over the second half of the first
/// hold after a fill (under pressure, where the sensor's range does not clip it).
pub fn noise(record: &Record) -> f64 {
    let hold = record.segments.windows(2).find_map(|w| {
        let after_fill = matches!(w[0].step, Step::Open { valve: Valve::Fill, .. });
        (after_fill && matches!(w[1].step, Step::Hold { .. })).then_some(w[1])
    });
    let Some(hold) = hold else { return 0.0 };
    let y = &record.measured_pa[(hold.start + hold.end) / 2..hold.end];
    let Some((at, slope)) = line(y) else { return 0.0 };
    let residual: f64 = y.iter().enumerate().map(|(i, v)| (v - at - slope * i as f64).powi(2)).sum();
    (residual / (y.len() - 2) as f64).sqrt()
}

/// The leak's pressure rate at a gauge pressure (≤ 0), as one more vent-like orifice of
/// `gain` on the vent's critical ratio.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeakFit {
    pub gain: f64,
}

/// Fits a valve's flow along its open segments, corrected for the leak: the rate of each 5 ms
/// window past the valve's delay against the pressure, the critical ratio by search and the gain
/// by least squares for each ratio.
pub fn fit_flow(
    record: &Record,
    valve: Valve,
    supply_pa: f64,
    temperature_k: f64,
    leak: Option<(LeakFit, f64)>,
) -> Option<FlowFit> {
    let window = periods(record, 5e-3).max(3);
    let skip = periods(record, 5e-3);
    let mut samples = Vec::new();
    for segment in openings(record, valve) {
        let y = &record.measured_pa[segment.start..segment.end];
        let mut i = skip;
        while i + window <= y.len() {
            if let Some((at, slope)) = line(&y[i..i + window]) {
                let pressure = at + slope * (window - 1) as f64 / 2.0;
                let leak_rate =
                    leak.map_or(0.0, |(l, b)| l.gain * unit_flow(Valve::Vent, b, supply_pa, pressure, temperature_k));
                samples.push((pressure, slope / record.period_s - leak_rate));
            }
            i += window;
        }
    }
    if samples.len() < 4 {
        return None;
    }
    let mut best: Option<(f64, FlowFit)> = None;
    for step in 1..=190 {
        let b = step as f64 * 0.005;
        let (mut su, mut suu) = (0.0, 0.0);
        for &(p, rate) in &samples {
            let u = unit_flow(valve, b, supply_pa, p, temperature_k);
            su += rate * u;
            suu += u * u;
        }
        if suu <= 0.0 {
            continue;
        }
        let gain = su / suu;
        let residual: f64 = samples
            .iter()
            .map(|&(p, rate)| (rate - gain * unit_flow(valve, b, supply_pa, p, temperature_k)).powi(2))
            .sum();
        if best.as_ref().is_none_or(|(r, _)| residual < *r) {
            best = Some((residual, FlowFit { gain, critical_ratio: b, points: samples.len() }));
        }
    }
    best.map(|(_, fit)| fit)
}

/// The leak from the holds that follow a fill: each hold's slope past the closing delay, as an
/// orifice on the vent's critical ratio.
pub fn fit_leak(record: &Record, vent_critical_ratio: f64, supply_pa: f64, temperature_k: f64) -> LeakFit {
    let skip = periods(record, 20e-3);
    let (mut su, mut suu) = (0.0, 0.0);
    for (i, segment) in record.segments.iter().enumerate() {
        let after_fill = i > 0 && matches!(record.segments[i - 1].step, Step::Open { valve: Valve::Fill, .. });
        if !(after_fill && matches!(segment.step, Step::Hold { .. })) || segment.end < segment.start + 2 * skip {
            continue;
        }
        let y = &record.measured_pa[segment.start + skip..segment.end];
        let Some((at, slope)) = line(y) else { continue };
        let pressure = at + slope * (y.len() - 1) as f64 / 2.0;
        let u = unit_flow(Valve::Vent, vent_critical_ratio, supply_pa, pressure, temperature_k);
        su += slope / record.period_s * u;
        suu += u * u;
    }
    LeakFit { gain: if suu > 0.0 { (su / suu).max(0.0) } else { 0.0 } }
}

/// The time (s) the valve takes, along its fitted flow, to move the pressure from `from` to `to`.
fn time_along(fit: &FlowFit, valve: Valve, supply_pa: f64, temperature_k: f64, from: f64, to: f64) -> Option<f64> {
    const STEPS: usize = 64;
    let dp = (to - from) / STEPS as f64;
    let mut t = 0.0;
    for i in 0..STEPS {
        let rate = fit.rate(valve, supply_pa, from + (i as f64 + 0.5) * dp, temperature_k);
        if rate == 0.0 || rate.signum() != dp.signum() && dp != 0.0 {
            return None;
        }
        t += dp / rate;
    }
    Some(t)
}

/// Opening and closing delays of a valve, s. The level before each open segment, the pressure its
/// ramp has reached a little after the command (a short line fit) and the fitted flow between the
/// two say when the flow began; the pressure at the close command, the plateau after it and the
/// flow between them say when it stopped.
pub fn delays(
    record: &Record,
    valve: Valve,
    fit: &FlowFit,
    supply_pa: f64,
    temperature_k: f64,
) -> (Option<f64>, Option<f64>) {
    let h = record.period_s;
    let (skip, ramp, level) = (periods(record, 5e-3), periods(record, 4e-3).max(3), periods(record, 4e-3).max(3));
    let y = &record.measured_pa;
    let along = |from: f64, to: f64| time_along(fit, valve, supply_pa, temperature_k, from, to);
    let (mut opening, mut closing) = (Vec::new(), Vec::new());
    for segment in openings(record, valve) {
        let (s, e) = (segment.start, segment.end);
        if e >= s + skip + ramp && s >= level {
            let before = mean(&y[s - level..s]);
            if let Some((at, slope)) = line(&y[s + skip..s + skip + ramp]) {
                let reached = at + slope * (ramp - 1) as f64 / 2.0;
                let middle = (s + skip) as f64 + (ramp - 1) as f64 / 2.0;
                if let Some(took) = along(before, reached) {
                    opening.push((middle - s as f64) * h - took);
                }
            }
        }
        let hold_after = record.segments.iter().find(|n| n.start == e && matches!(n.step, Step::Hold { .. }));
        let Some(hold) = hold_after else { continue };
        let plateau_from = e + skip;
        if e < s + ramp || hold.end < plateau_from + ramp {
            continue;
        }
        let (Some((ramp_at, ramp_slope)), Some((flat_at, flat_slope))) =
            (line(&y[e - ramp..e]), line(&y[plateau_from..plateau_from + ramp]))
        else {
            continue;
        };
        // The ramp's level at the middle of its window, and the plateau drawn back to then.
        let middle = (e - ramp) as f64 + (ramp - 1) as f64 / 2.0;
        let level_at = ramp_at + ramp_slope * (ramp - 1) as f64 / 2.0;
        let plateau = flat_at + flat_slope * (middle - plateau_from as f64);
        if let Some(took) = along(level_at, plateau) {
            closing.push(took - (e as f64 - middle) * h);
        }
    }
    let middle = |mut v: Vec<f64>| -> Option<f64> {
        v.retain(|x| x.is_finite());
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| v[v.len() / 2])
    };
    (middle(opening), middle(closing))
}

/// The shortest pulse (periods) of `valve` that moved air, such that every longer pulse tried did
/// too: each pulse's change between the holds around it, against the noise and the rate the fit
/// expects.
pub fn min_pulse(
    record: &Record,
    valve: Valve,
    fit: &FlowFit,
    supply_pa: f64,
    temperature_k: f64,
    noise_pa: f64,
) -> Option<u32> {
    let tail = periods(record, 12e-3).max(3);
    let y = &record.measured_pa;
    // Per pulse length: the changes seen and the changes a whole pulse would give.
    let mut by_length: std::collections::BTreeMap<u32, (f64, f64, usize)> = std::collections::BTreeMap::new();
    for (i, segment) in record.segments.iter().enumerate() {
        let Step::Pulse { valve: v, periods } = segment.step else { continue };
        if v != valve || i == 0 || i + 1 >= record.segments.len() {
            continue;
        }
        let (before, after) = (&record.segments[i - 1], &record.segments[i + 1]);
        if before.end - before.start < tail || after.end - after.start < tail {
            continue;
        }
        let (Some((_, drift_before)), Some((at_after, drift_after))) =
            (line(&y[before.end - tail..before.end]), line(&y[after.end - tail..after.end]))
        else {
            continue;
        };
        let level_before = mean(&y[before.end - tail..before.end]);
        let level_after = at_after + drift_after * (tail - 1) as f64 / 2.0;
        // The leak's drift over the time between the two levels' middles.
        let elapsed = (after.end - tail / 2) as f64 - (before.end - tail / 2) as f64;
        let change = level_after - level_before - 0.5 * (drift_before + drift_after) * elapsed;
        let full = fit.rate(valve, supply_pa, level_before, temperature_k) * record.period_s * f64::from(periods);
        let entry = by_length.entry(periods).or_insert((0.0, 0.0, 0));
        entry.0 += change;
        entry.1 += full;
        entry.2 += 1;
    }
    let level_error = noise_pa * (2.0 / tail as f64).sqrt();
    let moved = |&(change, full, n): &(f64, f64, usize)| {
        let n = n.max(1) as f64;
        (change / n).abs() > 4.0 * level_error / n.sqrt() && change / full > 0.15
    };
    let mut shortest = None;
    for (&length, entry) in by_length.iter().rev() {
        if moved(entry) {
            shortest = Some(length);
        } else {
            break;
        }
    }
    shortest
}
