//! Online identification of a finger's valves from what the pressure shows, so that a controller
//! configured from a data sheet adapts to the valves it really has:
//! - **Delay and flow gains.** A bank of open-loop predictors, one per candidate delay, each fed
//!   the model's pressure increments (K1 up, K2 down) that many periods late and pulled slowly
//!   toward the measurement. A predictor is linear in the valves' gains (true flow over the
//!   model's), so for each candidate the least-squares gains over the recent activity, and what
//!   error is left with them, follow from a handful of running sums. The candidate that leaves the
//!   least error has the delay, and its gains are the valves' gains. Fitting the gains per
//!   candidate keeps a wrong gain from passing for a wrong delay.
//! - **Opening lag.** A coil whose pick-up time is longer than the delay opens later than it
//!   closes: the first periods of every opening move no air (`delivers`). A second bank, one
//!   predictor per candidate lag at the chosen delay, finds it the same way.
//! - **Minimum useful pulse.** An opening that the model says should have moved the pressure
//!   clearly, and that did not, was shorter than the valve's pick-up time: the shortest pulse the
//!   controller commands is raised past it.
//! - **Noise** of the measurement: from the differences of successive readings while no valve acts.
//!
//! Plain arrays, no allocation, no clock: time is counted in control periods.

use crate::interface::ValveCommand;

/// The longest delay the bank considers, periods.
pub const MAX_LAG: usize = 40;
/// Increments kept per valve, by age.
const RING: usize = 64;
/// Measurements averaged for a level before and after an opening.
const LEVEL: usize = 8;
/// How strongly each candidate predictor is pulled toward the measurement per period.
const PULL: f64 = 0.02;
/// Periods after the last valve activity during which the bank still learns.
const QUIET_PERIODS: u32 = 150;
/// Active periods over which the bank's sums are kept (its memory).
const BANK_MEMORY_PERIODS: f64 = 5000.0;
/// A valve's gain is fitted once its sensitivity sum reaches this many periods of full excitation
/// (model increments of the order of the current one): before, the prior holds.
const GAIN_EVIDENCE_PERIODS: f64 = 30.0;
/// The candidates are compared every this many active periods.
const CHOICE_PERIODS: u32 = 10;
/// A candidate replaces the current delay once it has left the least error at this many
/// comparisons in a row.
const DELAY_PERSISTENCE: u32 = 20;
/// An opening is informative when the model expects this many standard errors of the level
/// difference.
const INFORMATIVE_SIGMAS: f64 = 6.0;
/// An informative opening that moved less than this fraction of what the model (with the learned
/// gain) expects was swallowed.
const SWALLOWED_RATIO: f64 = 0.3;
/// Periods of margin, beyond the believed delay, before an opening's effect counts as complete.
const COMPLETION_MARGIN: usize = 6;
/// Gain estimates are kept within these bounds (true over model flow).
pub const GAIN_LIMITS: (f64, f64) = (0.25, 4.0);

/// The longest opening lag the second bank considers, periods.
const MAX_OPENING_LAG: usize = 40;

/// Whether a command to open, issued after the valve had been commanded open for `run` periods
/// (itself included), reaches the chamber after the delay: only once the coil has picked up, that
/// is past the opening lag.
pub fn delivers(run: u32, opening_lag_periods: u32) -> bool {
    run > opening_lag_periods
}

/// What has been learned of a finger's valves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearnedValves {
    /// Response delay, periods.
    pub delay_periods: usize,
    /// True flow over model flow, K1 and K2.
    pub gain: [f64; 2],
    /// Shortest pulse worth commanding, periods: the model's minimum pulse, or the valve's pick-up
    /// time once a shorter pulse was seen to move no air. Always longer than the opening lag.
    pub min_on_periods: u32,
    /// Periods at the start of each opening that move no air beyond the delay: the coil's pick-up
    /// time less the delay, when it is longer.
    pub opening_lag_periods: u32,
    /// Standard deviation of the pressure measurement, Pa.
    pub noise_pa: f64,
}

/// The bounds within which learning moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearningLimits {
    /// The longest delay considered, periods (at most `MAX_LAG`).
    pub max_delay_periods: usize,
    /// The longest minimum pulse learned, periods.
    pub max_min_on_periods: u32,
}

/// One candidate delay: its predictor with unit gains, the predictor's sensitivity to each valve's
/// gain, and the running sums of the least-squares fit of the two gains.
#[derive(Clone, Copy, Debug, Default)]
struct Candidate {
    predicted: f64,
    sensitivity: [f64; 2],
    /// Σe², Σe·s1, Σe·s2, Σs1², Σs2², Σs1·s2 over the active periods (e: measurement − prediction).
    sums: [f64; 6],
}

impl Candidate {
    /// The gains' corrections from unity that fit best, and the squared error they leave.
    fn fit(&self, evidence: [f64; 2]) -> ([f64; 2], f64) {
        let [ee, e1, e2, s11, s22, s12] = self.sums;
        let fitted = [evidence[0] > 0.0 && s11 >= evidence[0], evidence[1] > 0.0 && s22 >= evidence[1]];
        let correction = match fitted {
            [true, true] => {
                let det = s11 * s22 - s12 * s12;
                if det > 1e-9 * s11 * s22 {
                    [(e1 * s22 - e2 * s12) / det, (e2 * s11 - e1 * s12) / det]
                } else {
                    [e1 / s11, e2 / s22]
                }
            }
            [true, false] => [e1 / s11, 0.0],
            [false, true] => [0.0, e2 / s22],
            [false, false] => [0.0, 0.0],
        };
        let left = ee - 2.0 * (correction[0] * e1 + correction[1] * e2)
            + correction[0] * correction[0] * s11
            + correction[1] * correction[1] * s22
            + 2.0 * correction[0] * correction[1] * s12;
        (correction, left)
    }
}

/// One opening being followed to see whether it moved any air.
#[derive(Clone, Copy, Debug)]
struct Opening {
    valve: usize,
    /// Mean measurement before the opening, Pa.
    level_before: f64,
    /// The leak's pressure change per period before it (≤ 0 for a leak), Pa.
    drift: f64,
    /// Periods since the opening began: the level's middle has moved this far since the level
    /// before.
    age: u32,
    /// Periods the valve has been commanded open.
    periods_open: u32,
    /// Periods since it closed (None while open).
    closed_for: Option<u32>,
    /// The model's increments (with the learned gain) delivered during the opening, Pa.
    expected: f64,
}

#[derive(Clone, Debug)]
pub struct ValveLearning {
    limits: LearningLimits,
    prior: LearnedValves,
    learned: LearnedValves,
    /// The model's increment of each valve's command, by age (index `newest` is the latest), and
    /// for how many periods (itself included) that valve had then been commanded open.
    increments: [[f64; RING]; 2],
    runs: [[u32; RING]; 2],
    newest: usize,
    /// The latest measurements.
    recent: [f64; LEVEL],
    recent_count: usize,
    last_measurement: Option<f64>,
    /// Candidate delays at the learned opening lag.
    bank: [Candidate; MAX_LAG + 1],
    /// Candidate opening lags at the learned delay.
    lag_bank: [Candidate; MAX_OPENING_LAG + 1],
    /// The delay and the opening lag that leave the least error now, and for how many comparisons
    /// they have.
    leading: Leading,
    leading_lag: Leading,
    /// The largest model increment seen per valve, Pa (scales the evidence needed for a gain).
    typical_increment: [f64; 2],
    quiet_for: u32,
    active_periods: u32,
    /// The leak's pressure change per period, last taken while the valves rested, Pa.
    drift: f64,
    noise_variance: f64,
    noise_samples: u32,
    opening: Option<Opening>,
    /// Short openings judged together until they are informative: their measured and expected
    /// changes, the variance of the measured sum, and the longest of them.
    short_openings: ShortOpenings,
    last_command: ValveCommand,
}

/// The candidate of (candidate, error) pairs that leaves the least error (0 if there are none).
fn least_error(errors: impl Iterator<Item = (usize, f64)>) -> usize {
    errors.min_by(|a, b| a.1.total_cmp(&b.1)).map_or(0, |(candidate, _)| candidate)
}

/// The candidate of a bank that left the least error at the latest comparisons.
#[derive(Clone, Copy, Debug)]
struct Leading {
    candidate: usize,
    comparisons: u32,
}

impl Leading {
    /// Counts a comparison that `best` won; true once it has won enough in a row to be adopted.
    fn won_by(&mut self, best: usize) -> bool {
        if best == self.candidate {
            self.comparisons = self.comparisons.saturating_add(1);
        } else {
            *self = Leading { candidate: best, comparisons: 0 };
        }
        self.comparisons >= DELAY_PERSISTENCE
    }
}

/// Short openings pooled: one alone may be lost in the noise, a few together are not.
#[derive(Clone, Copy, Debug, Default)]
struct ShortOpenings {
    measured: f64,
    expected: f64,
    variance: f64,
    longest: u32,
}

impl ValveLearning {
    /// Starts from the model's values.
    pub fn new(prior: LearnedValves, limits: LearningLimits) -> Self {
        let limits = LearningLimits { max_delay_periods: limits.max_delay_periods.min(MAX_LAG), ..limits };
        let opening_lag_periods = prior.opening_lag_periods.min(MAX_OPENING_LAG as u32);
        let prior = LearnedValves {
            delay_periods: prior.delay_periods.min(limits.max_delay_periods),
            opening_lag_periods,
            ..prior
        };
        Self {
            limits,
            prior,
            learned: prior,
            increments: [[0.0; RING]; 2],
            runs: [[0; RING]; 2],
            newest: 0,
            recent: [0.0; LEVEL],
            recent_count: 0,
            last_measurement: None,
            bank: [Candidate::default(); MAX_LAG + 1],
            lag_bank: [Candidate::default(); MAX_OPENING_LAG + 1],
            leading: Leading { candidate: prior.delay_periods, comparisons: 0 },
            leading_lag: Leading { candidate: prior.opening_lag_periods as usize, comparisons: 0 },
            typical_increment: [0.0; 2],
            quiet_for: u32::MAX,
            active_periods: 0,
            drift: 0.0,
            noise_variance: prior.noise_pa * prior.noise_pa,
            noise_samples: 0,
            opening: None,
            short_openings: ShortOpenings::default(),
            last_command: ValveCommand::Hold,
        }
    }

    pub fn learned(&self) -> LearnedValves {
        self.learned
    }

    /// Forgets the measurements (after a vent or a fault), keeping what was learned.
    pub fn restart(&mut self) {
        self.last_measurement = None;
        self.recent_count = 0;
        self.opening = None;
        self.increments = [[0.0; RING]; 2];
        self.runs = [[0; RING]; 2];
        self.quiet_for = u32::MAX;
        self.last_command = ValveCommand::Hold;
    }

    /// The increment of valve `valve`'s command `delay` periods ago, if it reaches the chamber now
    /// with that delay and an opening lag of `lag` periods (0 if the valve was closed, or not yet
    /// picked up).
    fn delivered(&self, valve: usize, delay: usize, lag: u32) -> f64 {
        let slot = (self.newest + RING - delay) % RING;
        if delivers(self.runs[valve][slot], lag) { self.increments[valve][slot] } else { 0.0 }
    }

    /// One period: the measurement, the command just issued, the pressure change per period each
    /// valve would give now by the model (K1 ≥ 0, K2 ≤ 0), and the leak's change per period as
    /// the observer sees it (taken only while the valves rest: during a pulse the observer's
    /// disturbance holds the valves' own errors).
    pub fn observe(&mut self, measured_pa: f64, command: ValveCommand, model_increments: [f64; 2], drift: f64) {
        let resting = self.resting();
        if resting {
            self.drift = drift;
        }
        let drift = self.drift;
        match self.last_measurement {
            None => {
                for candidate in self.bank.iter_mut().chain(&mut self.lag_bank) {
                    *candidate = Candidate { predicted: measured_pa, ..*candidate };
                }
            }
            Some(previous) => {
                self.update_bank(measured_pa, previous, drift);
                if resting {
                    self.update_noise(measured_pa - previous);
                }
            }
        }
        self.last_measurement = Some(measured_pa);
        self.recent[self.recent_count % LEVEL] = measured_pa;
        self.recent_count += 1;
        self.follow_opening(command, drift);

        let previous = self.newest;
        self.newest = (self.newest + 1) % RING;
        let open = [command == ValveCommand::Fill, command == ValveCommand::Vent];
        for valve in 0..2 {
            let increment = if open[valve] { model_increments[valve] } else { 0.0 };
            self.increments[valve][self.newest] = increment;
            self.runs[valve][self.newest] = if open[valve] { self.runs[valve][previous].saturating_add(1) } else { 0 };
            self.typical_increment[valve] = self.typical_increment[valve].max(increment.abs());
        }
        self.quiet_for = if command == ValveCommand::Hold { self.quiet_for.saturating_add(1) } else { 0 };
        self.last_command = command;
    }

    /// Whether no valve has acted within the longest delay considered.
    fn resting(&self) -> bool {
        (0..=self.limits.max_delay_periods + 1).all(|age| {
            let slot = (self.newest + RING - age) % RING;
            self.increments[0][slot] == 0.0 && self.increments[1][slot] == 0.0
        })
    }

    fn update_noise(&mut self, difference: f64) {
        // The difference of two readings carries twice the noise's variance.
        let sample = 0.5 * difference * difference;
        self.noise_samples = self.noise_samples.saturating_add(1);
        let weight = (1.0 / f64::from(self.noise_samples)).max(1.0 / 1000.0);
        self.noise_variance += weight * (sample - self.noise_variance);
        self.learned.noise_pa = self.noise_variance.sqrt();
    }

    /// `drift`: the leak's pressure change per period, which every candidate adds.
    fn update_bank(&mut self, measured: f64, previous: f64, drift: f64) {
        let active = self.quiet_for < QUIET_PERIODS;
        let advance = |c: &mut Candidate, delivered: [f64; 2]| {
            c.predicted += delivered[0] + delivered[1] + drift + PULL * (previous - c.predicted);
            for (s, d) in c.sensitivity.iter_mut().zip(delivered) {
                *s = (1.0 - PULL) * *s + d;
            }
            if active {
                let forget = 1.0 - 1.0 / BANK_MEMORY_PERIODS;
                let e = measured - c.predicted;
                let [s1, s2] = c.sensitivity;
                for (sum, term) in c.sums.iter_mut().zip([e * e, e * s1, e * s2, s1 * s1, s2 * s2, s1 * s2]) {
                    *sum = forget * *sum + term;
                }
            }
        };
        let (delay, lag) = (self.learned.delay_periods, self.learned.opening_lag_periods);
        for candidate in 0..=self.limits.max_delay_periods {
            // The increments that reached the chamber during the last period, were the delay this.
            let delivered = [self.delivered(0, candidate, lag), self.delivered(1, candidate, lag)];
            advance(&mut self.bank[candidate], delivered);
        }
        for candidate in 0..=self.max_opening_lag() {
            let delivered = [self.delivered(0, delay, candidate as u32), self.delivered(1, delay, candidate as u32)];
            advance(&mut self.lag_bank[candidate], delivered);
        }
        if active {
            self.active_periods = self.active_periods.wrapping_add(1);
            if self.active_periods % CHOICE_PERIODS == 0 {
                self.choose();
            }
        }
    }

    /// The candidates that leave the least error give the delay, the opening lag and the gains.
    fn choose(&mut self) {
        let evidence = self.typical_increment.map(|i| GAIN_EVIDENCE_PERIODS * i * i);
        let fits: [([f64; 2], f64); MAX_LAG + 1] = std::array::from_fn(|lag| self.bank[lag].fit(evidence));
        let best_delay = least_error((0..=self.limits.max_delay_periods).map(|d| (d, fits[d].1)));
        if self.leading.won_by(best_delay) {
            self.learned.delay_periods = best_delay;
        }
        let best_lag = least_error((0..=self.max_opening_lag()).map(|l| (l, self.lag_bank[l].fit(evidence).1)));
        if self.leading_lag.won_by(best_lag) {
            self.learned.opening_lag_periods = best_lag as u32;
        }
        self.keep_min_on_past_lag();
        let (correction, _) = fits[self.learned.delay_periods];
        for ((gain, prior), c) in self.learned.gain.iter_mut().zip(self.prior.gain).zip(correction) {
            // An unfitted valve (no evidence yet) keeps the prior.
            *gain = if c != 0.0 && c.is_finite() { (1.0 + c).clamp(GAIN_LIMITS.0, GAIN_LIMITS.1) } else { prior };
        }
    }

    /// The longest opening lag considered: one that leaves a pulse of the longest minimum pulse.
    fn max_opening_lag(&self) -> usize {
        (self.limits.max_min_on_periods.saturating_sub(1) as usize).min(MAX_OPENING_LAG)
    }

    /// The shortest pulse must let some air through by the model: were it no longer than the
    /// opening lag, the shortest pulses would be expected to move nothing and could never show
    /// that they are too short.
    fn keep_min_on_past_lag(&mut self) {
        let shortest = (self.learned.opening_lag_periods + 1).min(self.limits.max_min_on_periods);
        self.learned.min_on_periods = self.learned.min_on_periods.max(shortest);
    }

    /// The mean of the latest measurements (fewer than LEVEL at the start).
    fn level(&self) -> Option<f64> {
        let n = self.recent_count.min(LEVEL);
        (n > 0).then(|| self.recent[..n].iter().sum::<f64>() / n as f64)
    }

    /// Follows short openings to their end to see whether they moved any air.
    fn follow_opening(&mut self, command: ValveCommand, drift: f64) {
        let delay = self.learned.delay_periods;
        // The latest level's middle is LEVEL/2 periods back; it includes what was issued
        // `delay + 1` periods before that.
        let reach = delay + 1 + LEVEL / 2;
        if command != ValveCommand::Hold && command != self.last_command {
            // A new opening ends the one being followed; it is followed itself only if nothing was
            // in flight before it, so that its level before is its own.
            let quiet = self.quiet_for as usize >= reach + LEVEL / 2 + COMPLETION_MARGIN;
            self.opening = self.level().filter(|_| quiet).map(|level_before| Opening {
                valve: usize::from(command == ValveCommand::Vent),
                level_before,
                drift,
                age: 0,
                periods_open: 0,
                closed_for: None,
                expected: 0.0,
            });
        }
        let Some(mut opening) = self.opening else { return };
        match opening.closed_for.as_mut() {
            None if command != ValveCommand::Hold => opening.periods_open += 1,
            None => opening.closed_for = Some(0),
            Some(closed_for) => *closed_for += 1,
        }
        if opening.periods_open > self.limits.max_min_on_periods {
            // Long enough to open any valve this learning considers.
            self.opening = None;
            return;
        }
        if opening.age as usize > delay {
            let lag = self.learned.opening_lag_periods;
            opening.expected += self.learned.gain[opening.valve] * self.delivered(opening.valve, delay, lag);
        }
        let complete = opening.closed_for.is_some_and(|c| c as usize >= reach + LEVEL / 2 + COMPLETION_MARGIN);
        if complete {
            self.judge(opening);
        }
        opening.age += 1;
        self.opening = (!complete).then_some(opening);
    }

    /// Pools a short opening with the others since the last verdict; once together they are
    /// informative, raises the minimum pulse past them if they moved no air.
    fn judge(&mut self, opening: Opening) {
        let Some(level) = self.level() else { return };
        // Only the shortest pulses say whether the shortest pulse works.
        if opening.expected == 0.0 || opening.periods_open > self.learned.min_on_periods {
            return;
        }
        let pool = &mut self.short_openings;
        pool.measured += level - opening.level_before - opening.drift * f64::from(opening.age);
        pool.expected += opening.expected;
        pool.variance += 2.0 * self.noise_variance / LEVEL as f64;
        pool.longest = pool.longest.max(opening.periods_open);
        if pool.expected.abs() < INFORMATIVE_SIGMAS * pool.variance.sqrt() {
            return;
        }
        let pool = std::mem::take(&mut self.short_openings);
        if pool.measured / pool.expected < SWALLOWED_RATIO {
            let shortest = (pool.longest + 1).min(self.limits.max_min_on_periods);
            if shortest > self.learned.min_on_periods {
                self.learned.min_on_periods = shortest;
                // The banks' evidence holds pulses that the model took for delivered.
                for candidate in self.bank.iter_mut().chain(&mut self.lag_bank) {
                    candidate.sums = [0.0; 6];
                }
                self.leading.comparisons = 0;
                self.leading_lag.comparisons = 0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chamber filled and vented by valves with a true delay, gain and pick-up time; the
    /// learning is told the model (unit gains, its own delay and minimum pulse) and must find the
    /// truth.
    struct Truth {
        delay: usize,
        gain: [f64; 2],
        min_on: u32,
    }

    fn learn(truth: &Truth, prior: LearnedValves, noise_pa: f64, periods: u32) -> LearnedValves {
        let mut learning =
            ValveLearning::new(prior, LearningLimits { max_delay_periods: MAX_LAG, max_min_on_periods: 30 });
        let (mut pressure, mut history, mut runs) = (100e3, [ValveCommand::Hold; RING], [0u32; RING]);
        let mut noise = 0x2545_f491_4f6c_dd1du64;
        let mut normal = || {
            // A sum of uniforms: close enough to Gaussian for a test, and deterministic.
            (0..12)
                .map(|_| {
                    noise ^= noise << 13;
                    noise ^= noise >> 7;
                    noise ^= noise << 17;
                    (noise >> 11) as f64 / (1u64 << 53) as f64
                })
                .sum::<f64>()
                - 6.0
        };
        let model = [300.0, -200.0];
        let mut length = 0;
        for k in 0..periods {
            // Pulses of 4 to 12 periods, a fill and then a vent every 200 periods, never shorter
            // than the minimum pulse learned so far (as the controller commands them).
            let phase = k % 200;
            if phase == 0 {
                length = (4 + (k / 200) % 9).max(learning.learned().min_on_periods);
            }
            let command = match phase {
                p if p < length => ValveCommand::Fill,
                p if (100..100 + length).contains(&p) => ValveCommand::Vent,
                _ => ValveCommand::Hold,
            };
            learning.observe(pressure + noise_pa * normal(), command, model, 0.0);
            let newest = k as usize % RING;
            let older = (newest + RING - 1) % RING;
            runs[newest] = if command != ValveCommand::Hold && command == history[older] { runs[older] + 1 } else { 1 };
            history[newest] = command;
            // What reaches the chamber until the next reading: the command `delay` periods before
            // this one, once picked up; a pulse shorter than the pick-up time moves no air at all.
            let slot = (newest + RING - truth.delay) % RING;
            let delivered = history[slot];
            let lag = truth.min_on.saturating_sub(truth.delay as u32);
            let picked_up = length >= truth.min_on && delivers(runs[slot], lag);
            if delivered != ValveCommand::Hold && picked_up {
                let valve = usize::from(delivered == ValveCommand::Vent);
                pressure += truth.gain[valve] * model[valve];
            }
        }
        learning.learned()
    }

    const PRIOR: LearnedValves =
        LearnedValves { delay_periods: 5, gain: [1.0; 2], min_on_periods: 5, opening_lag_periods: 0, noise_pa: 0.0 };

    #[test]
    fn finds_the_delay_and_the_gains_of_the_valves() {
        for truth in [
            Truth { delay: 15, gain: [0.8, 0.8], min_on: 5 },
            Truth { delay: 3, gain: [1.5, 1.3], min_on: 3 },
            Truth { delay: 9, gain: [0.35, 0.5], min_on: 5 },
        ] {
            let learned = learn(&truth, PRIOR, 300.0, 20_000);
            assert_eq!(learned.delay_periods, truth.delay, "{learned:?}");
            for valve in 0..2 {
                let error = learned.gain[valve] / truth.gain[valve] - 1.0;
                assert!(error.abs() < 0.05, "valve {valve}: {learned:?}");
            }
        }
    }

    #[test]
    fn finds_the_pick_up_time_of_a_coil_slower_than_the_delay() {
        // A pick-up time of 8 periods, beyond the delay of 5: pulses of 4 to 7 periods vanish and
        // every longer one opens 3 periods late. The minimum pulse rises past the vanishing ones,
        // the opening lag is found, and the delay stays the closing's.
        let learned = learn(&Truth { delay: 5, gain: [1.0; 2], min_on: 8 }, PRIOR, 300.0, 40_000);
        assert_eq!(learned.delay_periods, 5, "{learned:?}");
        assert_eq!(learned.opening_lag_periods, 3, "{learned:?}");
        assert!((8..=9).contains(&learned.min_on_periods), "{learned:?}");
    }

    #[test]
    fn measures_the_noise_while_the_valves_rest() {
        let learned = learn(&Truth { delay: 5, gain: [1.0; 2], min_on: 5 }, PRIOR, 700.0, 20_000);
        assert!((learned.noise_pa / 700.0 - 1.0).abs() < 0.1, "{learned:?}");
    }
}
