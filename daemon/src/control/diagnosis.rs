//! What is wrong with a finger's pneumatics, from its pressure (smoothed over `SMOOTHING_S`) and
//! the valve commands that reached it, every period. Each kind of evidence is a sum with an exponential memory of
//! `EVIDENCE_MEMORY_S`; a verdict needs the model's share to be worth `INFORMATIVE_PA` plus
//! `INFORMATIVE_SIGMAS` of the sensor's noise.
//! - **A valve that moves no air.** While an opening of K1 (or K2) reaches the chamber, past its
//!   first `TAIL_S` (so that a valve slower or faster than believed flows by then), and while no
//!   opening of the other valve can still be on its way, the measured change is set against what
//!   the model's valve would have moved. Below `NO_FLOW_RATIO` of it, the valve does not open (K1:
//!   or the supply is gone). A pressure that clearly *fell* while K1 was open, by more than the
//!   largest leak allowed, is a supply that is gone: only a supply line below the chamber takes air
//!   back through K1.
//! - **A valve stuck open.** Once no opening has been issued for the believed delay plus `TAIL_S`,
//!   both valves are closed: a pressure that rises then can only come through K1, and one that
//!   falls faster than twice the largest leak allowed (and by `STUCK_OPEN_RATIO` of what K2 would
//!   vent) is K2 open or a tube off. A pressure that rose while only K2 was open is K1 too, and so
//!   is K2 a leak of `OPEN_K2_LEAK` of its conductance beyond what the valves' model error could
//!   explain, even while the valves are busy (with K2 stuck open the controller holds K1 open),
//!   on the leak's memory or on the valves' shorter one.
//! - **The leak**, as an orifice conductance to atmosphere over K1's: a mass balance over the
//!   periods above `LEAK_MIN_PRESSURE_PA`, what the valves delivered (the model times K1's learned
//!   gain, for K2 as well: what the two share, chamber volume and temperature, is learned through
//!   K1, which opens the more) less what the pressure shows, over what an orifice of K1's true size
//!   would drain (the model's times the same gain), with a memory of `LEAK_MEMORY_S`. It is
//!   reported only while the valves move little more than a leak makes them and the pressure stays
//!   (not during a step, nor while following a sine), and a verdict needs it above its limit for
//!   `LEAK_PERSISTENCE_S`, and the pressure to fall while the valves rest as such a leak would
//!   make it.
//!
//! A verdict stands until the evidence has stopped showing it for `EVIDENCE_MEMORY_S` (evidence
//! at a threshold does not make it blink); the hand loop may latch it. Plain numbers, no
//! allocation, no clock: time is counted in control periods. A step that comes late (the loop
//! woke up late: its pressure change covers periods whose commands the history counts as one), and
//! those until the commands then in flight have surely arrived, are no evidence: they neither add
//! to the sums nor age them.

use softfinger_shared::Faults;

use crate::control::command_history::{CommandHistory, MAX_DELAY_PERIODS};
use crate::control::valve_learning::LearnedValves;
use crate::interface::ValveCommand;
use crate::model::leak::Leaks;
use crate::model::valve_flow::ValvePair;

/// A valve's evidence covers about this long of its openings, s.
const EVIDENCE_MEMORY_S: f64 = 0.02;
/// How far a valve's true delay may be from the believed one, s: the first this long of an opening
/// says nothing of its flow, and no rest begins before this long after the last opening's
/// believed end.
const TAIL_S: f64 = 0.0025;
/// The pressure is smoothed over this long, s, so that the noise of single readings does not
/// pass for a valve's doing (a first-order low-pass; its lag is within `TAIL_S`).
const SMOOTHING_S: f64 = 0.001;
/// The sensor noise assumed until it has been measured, Pa.
const UNMEASURED_NOISE_PA: f64 = 1e3;
/// The evidence decides once the model's share is worth this much,
const INFORMATIVE_PA: f64 = 5e3;
/// plus this many standard deviations of the measurement's noise.
const INFORMATIVE_SIGMAS: f64 = 12.0;
/// An opening that moved less than this fraction of the model's share moved no air. Low, because a
/// rig's valve may well move a third of its data sheet's flow into a chamber twice the modelled
/// volume, while a slow, lightly damped finger bends and takes air (the robustness sweep has all).
const NO_FLOW_RATIO: f64 = 0.05;
/// A move with the valves closed of more than this fraction of what the stuck valve would move is
/// that valve.
const STUCK_OPEN_RATIO: f64 = 0.25;
/// A pressure change beyond `NOTICEABLE_PA` plus this many standard deviations of the noise is a
/// valve's doing, not the sensor's.
const NOTICEABLE_SIGMAS: f64 = 8.0;
const NOTICEABLE_PA: f64 = 5e3;
/// A leak of this fraction of K2's conductance or more is K2 open, or a tube off.
const OPEN_K2_LEAK: f64 = 0.3;
/// How far the valves' learned flow may be from their true one, as a fraction.
const MODEL_ERROR: f64 = 0.3;
/// The leak estimate's memory, s.
const LEAK_MEMORY_S: f64 = 0.15;
/// Periods below this gauge pressure say nothing of a leak, Pa.
const LEAK_MIN_PRESSURE_PA: f64 = 20e3;
/// A leak is reported once its estimate has stayed above `leak_warn` for this long, s: a step's
/// transient does not pass for one.
const LEAK_PERSISTENCE_S: f64 = 0.2;
/// The leak is estimated only while the valves have moved at most this much air (as a fraction of
/// a K1-sized orifice's drain over the memory), or twice `leak_fault`: while a step fills the
/// finger, the valves' model error outweighs any leak.
const LEAK_ACTIVITY: f64 = 0.5;
/// ... and while the pressure has moved by at most this fraction of that drain: a chamber whose
/// volume grows with its pressure takes more air than the model says while the pressure rises.
const LEAK_STILL: f64 = 0.02;
/// The leak estimate is known once an orifice of K1's size would have drained this much over its
/// memory, Pa.
const LEAK_EVIDENCE_PA: f64 = 50e3;

/// The faults of valves and supply, which the leak balance cannot see past.
const VALVE_FAULTS: Faults = Faults::K1_NO_FLOW
    .union(Faults::SUPPLY_LOST)
    .union(Faults::K2_NO_FLOW)
    .union(Faults::K1_STUCK_OPEN)
    .union(Faults::K2_STUCK_OPEN);

/// The leak sizes the diagnosis reports, as fractions of K1's conductance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeakLimits {
    /// A warning above this.
    pub warn: f64,
    /// A fault above this; also the largest leak that a fast fall of the pressure is told apart
    /// from.
    pub fault: f64,
}

/// What one period's diagnosis found.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Findings {
    /// The faults the evidence shows now.
    pub faults: Faults,
    /// The estimated leak conductance over K1's (NaN until the pressure has been high enough for
    /// long enough to tell).
    pub leak_ratio: f64,
}

/// Decayed sums over the periods an opening of one valve flowed into (or out of) the chamber.
#[derive(Clone, Copy, Debug, Default)]
struct Opening {
    /// What the model's valve would have moved, Pa (positive).
    expected: f64,
    /// What the pressure moved in the valve's direction, Pa.
    moved: f64,
    /// What the largest leak allowed would have drained meanwhile, Pa.
    leak_bound: f64,
}

/// Decayed sums over the periods both valves were closed.
#[derive(Clone, Copy, Debug, Default)]
struct Rest {
    /// What the pressure moved, Pa (up is positive).
    moved: f64,
    /// What an open K1 would have filled, and an open K2 vented, Pa (positive).
    fill_scale: f64,
    vent_scale: f64,
    leak_bound: f64,
}

/// A mass balance in pressure units (Pa, decayed sums over the periods above
/// `LEAK_MIN_PRESSURE_PA`), with the true valves (the model times K1's learned gain).
#[derive(Clone, Copy, Debug, Default)]
struct Balance {
    /// What the valves delivered less what the pressure shows.
    unexplained: f64,
    /// What an orifice of K1's size would have drained.
    scale: f64,
    /// What the valves moved, counted positive.
    activity: f64,
    /// The pressure's net change.
    motion: f64,
}

impl Balance {
    fn add(&mut self, keep: f64, delivered_pa: f64, step_pa: f64, unit_drain_pa: f64) {
        self.unexplained = keep * self.unexplained + delivered_pa - step_pa;
        self.activity = keep * self.activity + delivered_pa.abs();
        self.motion = keep * self.motion + step_pa;
        self.scale = keep * self.scale + unit_drain_pa;
    }

    /// Whether, once a K1-sized orifice would have drained `evidence_pa`, the air unexplained
    /// beyond what the valves' model error (`MODEL_ERROR` of what they moved) and the chamber's
    /// compliance (what the pressure moved) could account for is `OPEN_K2_LEAK` of an open K2
    /// (`k2_ratio` of K1's size) or more.
    fn open_k2(&self, k2_ratio: f64, evidence_pa: f64) -> bool {
        let explained = MODEL_ERROR * self.activity + self.motion.abs();
        self.scale >= evidence_pa && (self.unexplained - explained) / self.scale > OPEN_K2_LEAK * k2_ratio
    }
}

/// The diagnosis of one finger.
#[derive(Clone, Debug)]
pub struct Diagnosis {
    valves: ValvePair,
    b_hat: f64,
    period_s: f64,
    leak_limits: LeakLimits,
    keep_evidence: f64,
    keep_leak: f64,
    tail_periods: u32,
    history: CommandHistory,
    /// The pressure smoothed over `SMOOTHING_S`, Pa, and the share of a new reading in it.
    last_pa: Option<f64>,
    smoothing: f64,
    /// What reached the chamber last period, and for how many periods in a row.
    last_delivered: ValveCommand,
    delivered_run: u32,
    /// Periods since an opening of K1, and of K2, was last issued.
    since_fill_issued: u32,
    since_vent_issued: u32,
    fill: Opening,
    vent: Opening,
    rest: Rest,
    /// The mass balance over `LEAK_MEMORY_S`, which estimates the leak,
    leak: Balance,
    /// and over `EVIDENCE_MEMORY_S`, which finds an open K2 as fast as the valves' evidence.
    fast: Balance,
    /// Periods the estimate has stayed above `leak_warn` in a row.
    leak_over_periods: u32,
    /// The faults shown, the periods for which the evidence has not shown them all, and how many
    /// such periods end them.
    shown: Faults,
    unshown_periods: u32,
    hold_periods: u32,
    /// Whether the next step comes late, and the steps still to come that are no evidence.
    late: bool,
    blind_periods: u32,
}

impl Diagnosis {
    /// The diagnosis for a finger whose controller models its valves as `valves` with b̂ = k·R·T/V0,
    /// at a control period.
    pub fn new(valves: ValvePair, b_hat: f64, period_s: f64, leak_limits: LeakLimits) -> Self {
        let keep = |memory_s: f64| 1.0 - (period_s / memory_s).min(1.0);
        Self {
            valves,
            b_hat,
            period_s,
            leak_limits,
            keep_evidence: keep(EVIDENCE_MEMORY_S),
            keep_leak: keep(LEAK_MEMORY_S),
            tail_periods: (TAIL_S / period_s).ceil() as u32,
            history: CommandHistory::default(),
            last_pa: None,
            smoothing: (period_s / SMOOTHING_S).min(1.0),
            last_delivered: ValveCommand::Hold,
            delivered_run: 0,
            since_fill_issued: u32::MAX,
            since_vent_issued: u32::MAX,
            fill: Opening::default(),
            vent: Opening::default(),
            rest: Rest::default(),
            leak: Balance::default(),
            fast: Balance::default(),
            leak_over_periods: 0,
            shown: Faults::empty(),
            unshown_periods: 0,
            hold_periods: (EVIDENCE_MEMORY_S / period_s).ceil() as u32,
            late: false,
            blind_periods: 0,
        }
    }

    /// Forgets the evidence of valves and leak (a fault cleared: test again from here); what the
    /// valves were last told, and is still on its way, is kept.
    pub fn restart(&mut self) {
        (self.fill, self.vent, self.rest) = (Opening::default(), Opening::default(), Rest::default());
        self.forget_leak();
        self.leak_over_periods = 0;
        (self.shown, self.unshown_periods) = (Faults::empty(), 0);
    }

    fn forget_leak(&mut self) {
        (self.leak, self.fast) = (Balance::default(), Balance::default());
    }

    /// The next step is no evidence, nor are those until the commands then in flight have surely
    /// arrived: it comes late (the loop woke up late), or its reading is not to be believed
    /// (`reading_check`).
    pub fn skip_next_step(&mut self) {
        self.late = true;
    }

    /// One period: the measured gauge pressure (Pa), the command issued this period, and what is
    /// known of the valves (delay, opening lag, gains, noise).
    pub fn step(&mut self, measured_pa: f64, issued: ValveCommand, known: &LearnedValves) -> Findings {
        let lag = known.opening_lag_periods;
        let delay = known.delay_periods.min(MAX_DELAY_PERIODS);
        // The command that reached the chamber over the last period (as the observer sees it).
        let delivered = self.history.delivered(delay, lag);
        self.history.push(issued);
        if std::mem::take(&mut self.late) {
            // The valves kept their commands for periods the history counts as one, and what was in
            // flight arrived sooner than it counts: the filter starts again from this reading.
            self.blind_periods = 1 + delay as u32 + self.tail_periods;
            self.last_pa = self.last_pa.map(|_| measured_pa);
        }
        let blind = self.blind_periods > 0;
        self.blind_periods = self.blind_periods.saturating_sub(1);
        let previous = self.last_pa;
        let step_pa = match previous {
            Some(previous) if measured_pa.is_finite() && previous.is_finite() => {
                let step_pa = self.smoothing * (measured_pa - previous);
                self.last_pa = Some(previous + step_pa);
                step_pa
            }
            _ => {
                self.last_pa = Some(measured_pa);
                (self.since_fill_issued, self.since_vent_issued) = (u32::MAX, u32::MAX);
                let now = self.findings(known);
                return self.hold(now);
            }
        };
        let p = previous.unwrap_or(measured_pa).max(0.0);
        let h = self.period_s;
        // What the model's valves move in a period at this pressure (signed: into the chamber).
        let fill_pa = self.b_hat * self.valves.flow(ValveCommand::Fill, p) * h;
        let vent_pa = -self.b_hat * self.valves.flow(ValveCommand::Vent, p) * h;
        let delivered_pa = match delivered {
            ValveCommand::Fill => fill_pa,
            ValveCommand::Vent => -vent_pa,
            ValveCommand::Hold => 0.0,
        };
        // What an orifice of K1's size would drain in a period (orifices scale with their C).
        let unit_drain_pa = self.b_hat * h * self.orifice_flow(1.0, p);
        let leak_bound = self.leak_limits.fault * unit_drain_pa;

        self.delivered_run = if delivered == self.last_delivered { self.delivered_run.saturating_add(1) } else { 1 };
        self.last_delivered = delivered;
        // Past the first `tail_periods` of an opening, the valve flows whatever its true delay.
        let flowing = self.delivered_run > self.tail_periods;
        // No opening of that valve can still be on its way (a valve slower than believed).
        let settled = |since: u32| since > (delay as u32).saturating_add(self.tail_periods);
        let (fill_settled, vent_settled) = (settled(self.since_fill_issued), settled(self.since_vent_issued));
        let resting = fill_settled && vent_settled;
        // Every sum forgets at the same pace, so that what a valve did a while ago does not
        // outweigh what it does now. A blind period neither adds evidence nor ages it (as for the
        // balances below): a loop that often wakes late still gathers the memory's worth.
        if !blind {
            self.age_evidence();
        }
        match delivered {
            _ if blind => {}
            ValveCommand::Fill if flowing && vent_settled => {
                let o = &mut self.fill;
                o.expected += delivered_pa;
                o.moved += step_pa;
                o.leak_bound += leak_bound;
            }
            ValveCommand::Vent if flowing && fill_settled => {
                let o = &mut self.vent;
                o.expected -= delivered_pa;
                o.moved -= step_pa;
                o.leak_bound += leak_bound;
            }
            ValveCommand::Hold if resting => {
                let r = &mut self.rest;
                r.moved += step_pa;
                r.fill_scale += fill_pa;
                r.vent_scale += vent_pa;
                r.leak_bound += leak_bound;
            }
            _ => {}
        }
        let count = |since: u32, valve| if issued == valve { 0 } else { since.saturating_add(1) };
        self.since_fill_issued = count(self.since_fill_issued, ValveCommand::Fill);
        self.since_vent_issued = count(self.since_vent_issued, ValveCommand::Vent);

        if p > LEAK_MIN_PRESSURE_PA && !blind {
            // An orifice of K1's size drains as the model says times K1's learned gain (chamber
            // volume and temperature act on both alike): the leak is a fraction of the true K1.
            let (true_delivered_pa, true_drain_pa) = (known.gain[0] * delivered_pa, known.gain[0] * unit_drain_pa);
            self.leak.add(self.keep_leak, true_delivered_pa, step_pa, true_drain_pa);
            // The short memory counts only the periods whose air is known: not the first of an
            // opening of K1 (a valve slower than believed has not flowed yet), nor those just
            // after one of K2 (it may still flow).
            let known_flow = match delivered {
                ValveCommand::Fill => flowing,
                ValveCommand::Hold => vent_settled,
                ValveCommand::Vent => true,
            };
            if known_flow {
                self.fast.add(self.keep_evidence, true_delivered_pa, step_pa, true_drain_pa);
            }
        }
        self.leak_over_periods =
            if self.leak_ratio() > self.leak_limits.warn { self.leak_over_periods.saturating_add(1) } else { 0 };
        let findings = self.findings(known);
        if findings.faults.intersects(VALVE_FAULTS) && !findings.faults.contains(Faults::LEAK) {
            // What a valve that does not work fails to move is no leak: the balance starts again
            // (unless it is the balance that found K2 open).
            self.forget_leak();
        }
        self.hold(findings)
    }

    /// The valves' and the resting chamber's sums forget a period's share.
    fn age_evidence(&mut self) {
        let keep = self.keep_evidence;
        for o in [&mut self.fill, &mut self.vent] {
            *o = Opening { expected: keep * o.expected, moved: keep * o.moved, leak_bound: keep * o.leak_bound };
        }
        let r = &mut self.rest;
        *r = Rest {
            moved: keep * r.moved,
            fill_scale: keep * r.fill_scale,
            vent_scale: keep * r.vent_scale,
            leak_bound: keep * r.leak_bound,
        };
    }

    /// What is shown: a fault stands until the evidence has not shown all that is shown for
    /// `EVIDENCE_MEMORY_S`, so that evidence hovering at a threshold does not make it blink.
    fn hold(&mut self, now: Findings) -> Findings {
        if now.faults.contains(self.shown) {
            self.shown = now.faults;
            self.unshown_periods = 0;
        } else {
            self.unshown_periods += 1;
            if self.unshown_periods >= self.hold_periods {
                (self.shown, self.unshown_periods) = (now.faults, 0);
            }
        }
        Findings { faults: self.shown | now.faults, ..now }
    }

    /// The leak estimate (NaN until there is evidence enough, and while the valves move much more
    /// air than a leak: their model's error would pass for one).
    fn leak_ratio(&self) -> f64 {
        let b = &self.leak;
        let busy = b.activity > LEAK_ACTIVITY.max(2.0 * self.leak_limits.fault) * b.scale
            || b.motion.abs() > LEAK_STILL * b.scale;
        if b.scale < LEAK_EVIDENCE_PA || busy {
            return f64::NAN;
        }
        b.unexplained / b.scale
    }

    /// Whether air leaves as through `OPEN_K2_LEAK` of an open K2 or more, even while the valves
    /// are busy (K2 stuck open makes the controller hold K1 open), on either memory once a K1-sized
    /// orifice would have drained `evidence_pa` over it.
    /// The short memory decides only once K1 has been seen to move air (else a K1 that moves
    /// none would pass for air that leaves).
    fn open_k2_leak(&self, evidence_pa: f64) -> bool {
        let k2_ratio = self.valves.outlet.conductance / self.valves.inlet.conductance;
        let fill = self.fill;
        let k1_works = fill.expected >= 0.5 * evidence_pa && fill.moved >= NO_FLOW_RATIO * fill.expected;
        self.leak.open_k2(k2_ratio, LEAK_EVIDENCE_PA) || (k1_works && self.fast.open_k2(k2_ratio, evidence_pa))
    }

    /// Whether the pressure, while the valves rested, fell by less than half of what a leak of
    /// `leak_ratio` would have drained then, beyond its smoothed noise: air that the balance
    /// misses but the rest does not is no leak (pulses shorter than the valve's true minimum move
    /// none, for one).
    fn still_at_rest(&self, leak_ratio: f64, known: &LearnedValves) -> bool {
        let rest_drain_pa = known.gain[0] * self.rest.leak_bound / self.leak_limits.fault;
        let noise_pa = known.noise_pa * (2.0 * self.smoothing / (2.0 - self.smoothing)).sqrt();
        -self.rest.moved + 4.0 * noise_pa < 0.5 * leak_ratio * rest_drain_pa
    }

    /// Mass flow out through an orifice of `ratio` times K1's conductance, at a gauge pressure.
    fn orifice_flow(&self, ratio: f64, gauge_pa: f64) -> f64 {
        let leak = Leaks { orifice_conductance: ratio * self.valves.inlet.conductance, mass_flow: 0.0 };
        leak.outflow(gauge_pa, self.valves.outlet.critical_ratio, self.valves.temperature_k)
    }

    /// The verdicts of the evidence as it stands.
    fn findings(&self, known: &LearnedValves) -> Findings {
        // Until the sensor's noise has been measured (never, if the valves are not learned),
        // assume a noisy one.
        let noise_pa = if known.noise_pa > 0.0 { known.noise_pa } else { UNMEASURED_NOISE_PA };
        let informative = INFORMATIVE_PA + INFORMATIVE_SIGMAS * noise_pa;
        let noticeable = NOTICEABLE_PA + NOTICEABLE_SIGMAS * noise_pa;
        let mut faults = Faults::empty();
        let fill = self.fill;
        if fill.expected >= informative {
            if fill.moved < -fill.leak_bound - 0.5 * noticeable {
                faults |= Faults::SUPPLY_LOST;
            } else if fill.moved < NO_FLOW_RATIO * fill.expected && fill.moved > -0.5 * noticeable {
                // (A pressure that falls, but not yet clearly, may be the supply: wait.)
                faults |= Faults::K1_NO_FLOW;
            }
        }
        let vent = self.vent;
        if vent.moved < -0.5 * noticeable {
            // The pressure rose with only K2 open: nothing but K1 lets air in.
            faults |= Faults::K1_STUCK_OPEN;
        } else if vent.expected >= informative
            && vent.moved < NO_FLOW_RATIO * vent.expected
            && vent.moved > -0.5 * noticeable
        {
            // (A pressure that rises, but not yet clearly, may be K1 open: wait.)
            faults |= Faults::K2_NO_FLOW;
        }
        let rest = self.rest;
        if rest.fill_scale >= informative && rest.moved > noticeable && rest.moved > STUCK_OPEN_RATIO * rest.fill_scale
        {
            faults |= Faults::K1_STUCK_OPEN;
        } else if rest.vent_scale >= informative
            && -rest.moved > noticeable + 2.0 * rest.leak_bound
            && -rest.moved > STUCK_OPEN_RATIO * rest.vent_scale
        {
            faults |= Faults::K2_STUCK_OPEN;
        }
        let leak_ratio = self.leak_ratio();
        let suspect = |o: Opening| o.expected >= 0.5 * informative && o.moved < NO_FLOW_RATIO * o.expected;
        let persisted = self.leak_over_periods as f64 * self.period_s >= LEAK_PERSISTENCE_S;
        if !faults.is_empty() || suspect(fill) || suspect(vent) {
            // The leak balance assumes working valves: it says nothing while one may not be.
        } else if self.open_k2_leak(informative) {
            faults |= Faults::K2_STUCK_OPEN | Faults::LEAK;
        } else if !persisted || self.still_at_rest(leak_ratio, known) {
        } else if leak_ratio > self.leak_limits.fault {
            faults |= Faults::LEAK;
        } else if leak_ratio > self.leak_limits.warn {
            faults |= Faults::LEAK_WARNING;
        }
        Findings { faults, leak_ratio }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::valve_flow::test_valves as valves;

    const H: f64 = 2e-4;
    const B_HAT: f64 = 3.0e10;

    fn known() -> LearnedValves {
        LearnedValves { delay_periods: 5, gain: [1.0; 2], min_on_periods: 5, opening_lag_periods: 0, noise_pa: 300.0 }
    }

    fn diagnosis() -> Diagnosis {
        Diagnosis::new(valves(), B_HAT, H, LeakLimits { warn: 0.1, fault: 0.3 })
    }

    /// Runs `periods` periods of `command` on a chamber whose pressure moves by `rate(p, delivered)`
    /// Pa/s; returns the period at which any of `faults` was first found.
    fn first(
        d: &mut Diagnosis,
        p: &mut f64,
        command: ValveCommand,
        periods: usize,
        faults: Faults,
        rate: impl Fn(f64, ValveCommand) -> f64,
    ) -> Option<usize> {
        first_waking_late(d, p, command, periods, None, faults, rate)
    }

    /// `first`, with the loop waking late every `late_every` periods, if given.
    fn first_waking_late(
        d: &mut Diagnosis,
        p: &mut f64,
        command: ValveCommand,
        periods: usize,
        late_every: Option<usize>,
        faults: Faults,
        rate: impl Fn(f64, ValveCommand) -> f64,
    ) -> Option<usize> {
        let mut history = CommandHistory::default();
        let mut found = None;
        for k in 0..periods {
            if late_every.is_some_and(|every| k % every == 0) {
                d.skip_next_step();
            }
            let delivered = history.delivered(5, 0);
            history.push(command);
            *p += rate(*p, delivered) * H;
            if d.step(*p, command, &known()).faults.intersects(faults) && found.is_none() {
                found = Some(k);
            }
        }
        found
    }

    fn model_rate(p: f64, command: ValveCommand) -> f64 {
        B_HAT * valves().flow(command, p)
    }

    #[test]
    fn a_valve_that_moves_air_as_modelled_is_healthy_and_one_that_moves_none_is_found() {
        let (mut d, mut p) = (diagnosis(), 50e3);
        assert_eq!(first(&mut d, &mut p, ValveCommand::Fill, 200, VALVE_FAULTS, model_rate), None);
        let (mut d, mut p) = (diagnosis(), 50e3);
        let weak = |p, c| 0.4 * model_rate(p, c);
        assert_eq!(
            first(&mut d, &mut p, ValveCommand::Fill, 200, VALVE_FAULTS, weak),
            None,
            "a weak valve is no fault"
        );
        let (mut d, mut p) = (diagnosis(), 50e3);
        let found = first(&mut d, &mut p, ValveCommand::Fill, 200, Faults::K1_NO_FLOW, |_, _| 0.0);
        assert!(found.is_some_and(|k| k < 100), "found at {found:?}");
        let (mut d, mut p) = (diagnosis(), 150e3);
        let found = first(&mut d, &mut p, ValveCommand::Vent, 200, Faults::K2_NO_FLOW, |_, _| 0.0);
        assert!(found.is_some_and(|k| k < 100), "found at {found:?}");
    }

    #[test]
    fn a_loop_that_often_wakes_late_still_finds_a_valve_that_moves_no_air() {
        // A late wake-up every 22 periods blinds the diagnosis for 1 + delay + 2.5 ms (19 periods
        // here) of them: the other 3 still add up to the memory's worth (found at period 219; with
        // the blind periods aging the evidence, never in 6000).
        let (mut d, mut p) = (diagnosis(), 50e3);
        let found =
            first_waking_late(&mut d, &mut p, ValveCommand::Fill, 2000, Some(22), Faults::K1_NO_FLOW, |_, _| 0.0);
        assert!(found.is_some_and(|k| k < 500), "found at {found:?}");
        let (mut d, mut p) = (diagnosis(), 50e3);
        let found = first_waking_late(&mut d, &mut p, ValveCommand::Fill, 2000, Some(22), Faults::all(), model_rate);
        assert_eq!(found, None, "a working K1 is no fault");
    }

    #[test]
    fn a_pressure_that_falls_with_k1_open_is_a_lost_supply() {
        let (mut d, mut p) = (diagnosis(), 150e3);
        // The supply line at atmosphere: K1 lets the chamber out.
        let backflow = |p: f64, c| if c == ValveCommand::Fill { -model_rate(p, ValveCommand::Vent).abs() } else { 0.0 };
        let found = first(&mut d, &mut p, ValveCommand::Fill, 200, Faults::SUPPLY_LOST, backflow);
        assert!(found.is_some_and(|k| k < 100), "found at {found:?}");
    }

    #[test]
    fn air_that_comes_in_with_both_valves_closed_is_k1_stuck_open() {
        let (mut d, mut p) = (diagnosis(), 100e3);
        let healthy = |_, _| -500.0;
        assert_eq!(first(&mut d, &mut p, ValveCommand::Hold, 500, VALVE_FAULTS, healthy), None, "a small leak");
        let (mut d, mut p) = (diagnosis(), 100e3);
        let k1_open = |p, _| model_rate(p, ValveCommand::Fill);
        let found = first(&mut d, &mut p, ValveCommand::Hold, 200, Faults::K1_STUCK_OPEN, k1_open);
        assert!(found.is_some_and(|k| k < 100), "found at {found:?}");
    }

    /// The findings of each period of a controller that keeps the chamber, from 150 kPa, between
    /// `low_pa` and `high_pa` (K1 opens below, closes above) while `outflow(p)` Pa/s leaves it.
    fn held_between(low_pa: f64, high_pa: f64, periods: usize, outflow: impl Fn(f64) -> f64) -> Vec<Findings> {
        let (mut d, mut p) = (diagnosis(), 150e3);
        let (mut history, mut command) = (CommandHistory::default(), ValveCommand::Hold);
        (0..periods)
            .map(|_| {
                if p < low_pa {
                    command = ValveCommand::Fill;
                } else if p > high_pa {
                    command = ValveCommand::Hold;
                }
                let delivered = history.delivered(5, 0);
                history.push(command);
                p += (model_rate(p, delivered) - outflow(p)) * H;
                d.step(p, command, &known())
            })
            .collect()
    }

    #[test]
    fn an_open_k2_is_found_while_k1_fills_against_it() {
        // Holding 150 kPa within ±3 kPa, K2 open throughout.
        let findings = held_between(147e3, 153e3, 400, |p| model_rate(p, ValveCommand::Vent).abs());
        let found = findings.iter().position(|f| f.faults.contains(Faults::K2_STUCK_OPEN));
        assert!(found.is_some_and(|k| k < 100), "found at {found:?} (of 0.2 ms periods)");
    }

    #[test]
    fn a_leak_is_estimated_as_a_fraction_of_k1_while_the_finger_holds() {
        let mut d = diagnosis();
        let mut p = 150e3;
        let leak = |p: f64| -0.05 * B_HAT * Leaks { orifice_conductance: 1e-10, mass_flow: 0.0 }.outflow(p, 0.3, 297.0);
        let mut findings = Findings::default();
        for k in 0..5000 {
            // Make-up pulses of five periods whenever the pressure has fallen 2 kPa.
            let command =
                if p < 148e3 || (k % 1000 < 5 && p < 150e3) { ValveCommand::Fill } else { ValveCommand::Hold };
            p += (leak(p) + if command == ValveCommand::Fill { model_rate(p, command) } else { 0.0 }) * H;
            findings = d.step(p, command, &known());
        }
        assert!((findings.leak_ratio - 0.05).abs() < 0.0075, "{}", findings.leak_ratio);
        assert_eq!(findings.faults, Faults::empty());
    }

    /// The findings after 1 s of holding 148–150 kPa with make-up pulses against a leak of `ratio`.
    fn holding_against(ratio: f64) -> Findings {
        let leak = Leaks { orifice_conductance: 1e-10, mass_flow: 0.0 };
        let findings = held_between(148e3, 150e3, 5000, |p| ratio * B_HAT * leak.outflow(p, 0.3, 297.0));
        *findings.last().expect("5000 periods")
    }

    #[test]
    fn a_leak_above_leak_warn_is_a_warning_and_above_leak_fault_a_fault() {
        let findings = holding_against(0.15);
        assert_eq!(findings.faults, Faults::LEAK_WARNING, "{findings:?}");
        let findings = holding_against(0.4);
        assert_eq!(findings.faults, Faults::LEAK, "{findings:?}");
    }

    #[test]
    fn pulses_that_move_no_air_while_the_pressure_stays_are_no_leak() {
        // The balance counts the air of every commanded pulse, but these are shorter than the
        // valve's true minimum: none arrives, and the pressure stays where it is.
        let mut d = diagnosis();
        let mut findings = Findings::default();
        for k in 0..5000 {
            let command = if k % 100 < 6 { ValveCommand::Fill } else { ValveCommand::Hold };
            findings = d.step(150e3, command, &known());
        }
        assert!(findings.leak_ratio > 0.1, "the balance alone would call it a leak: {findings:?}");
        assert_eq!(findings.faults, Faults::empty(), "{findings:?}");
    }
}
