//! The over-pressure guard that does not take the sensor's word alone (Klipper's `max_duration`,
//! for an air valve): an opening of K1 lasts at most as long as the model says the chamber takes to
//! reach the pressure limit from the reading at the opening's start (a reading below 0 counts as 0),
//! with K1 flowing `FLOW_MARGIN` times what the model says at each pressure on the way (at K1's
//! learned gain, or the model's if that is higher), and flowing from the first period (its believed
//! delay is not counted): the guard integrates that fastest believable fill along the opening.
//! When the budget is spent K1 closes whatever the law asks, and the opening is judged: a reading
//! that rose by less than `SEEN_RATIO` of what the model's K1 (at its learned gain) filled past its
//! delay means that the fill went unseen (a sensor that reads low or stuck, K1 stuck closed, or no
//! supply), and K1 stays shut until `restart`, or until a later reading shows that rise after all. For a loop that stalls with K1 open, the guard also
//! tells how long the model's K1 takes to the limit (`seconds_to_limit`), the supervisor's deadline.
//! Plain numbers, no allocation, no clock: time is counted in control periods.

use softfinger_shared::Faults;

use crate::control::valve_learning::LearnedValves;
use crate::interface::ValveCommand;
use crate::model::valve_flow::ValvePair;

/// The budget assumes K1 fills this many times faster than the model (at its learned gain) says: a
/// real valve, a supply above its configured pressure or a chamber smaller than modelled may.
pub const FLOW_MARGIN: f64 = 2.0;
/// An opening that used its whole budget and raised the reading by less than this fraction of what
/// the model's K1 filled went unseen. Low, as `diagnosis`'s `NO_FLOW_RATIO` is: a rig's valve may
/// move a third of its data sheet's flow into a chamber twice the modelled volume.
pub const SEEN_RATIO: f64 = 0.1;
/// The model's fill must be worth this much, plus `INFORMATIVE_SIGMAS` of the sensor's noise, for
/// an unseen fill to be told from noise, Pa.
const INFORMATIVE_PA: f64 = 5e3;
const INFORMATIVE_SIGMAS: f64 = 12.0;

/// The guard of one finger's K1.
#[derive(Clone, Debug)]
pub struct FillGuard {
    valves: ValvePair,
    b_hat: f64,
    limit_pa: f64,
    period_s: f64,
    /// The opening under way: the periods it has lasted and the reading at its start;
    open_periods: u32,
    start_pa: f64,
    /// K1's learned gain, or the model's (1) if that is higher, and the pressure K1 flowing that
    /// much, and `FLOW_MARGIN` times as much, would have reached from the first period;
    model_gain: f64,
    model_pa: f64,
    fastest_pa: f64,
    /// the pressure the model's K1 at its learned gain would have reached past its delay, and
    /// what it filled meanwhile.
    predicted_pa: f64,
    filled_pa: f64,
    /// A fill went unseen (so far): K1 stays shut.
    unseen: bool,
    /// The periods the coming step covers.
    step_periods: f64,
}

impl FillGuard {
    /// The guard for a finger whose model is `valves` with b̂ = k·R·T/V0 and whose pressure limit is
    /// `limit_pa` (gauge), at a control period.
    pub fn new(valves: ValvePair, b_hat: f64, limit_pa: f64, period_s: f64) -> Self {
        Self {
            valves,
            b_hat,
            limit_pa,
            period_s,
            open_periods: 0,
            start_pa: 0.0,
            model_gain: 1.0,
            model_pa: 0.0,
            fastest_pa: 0.0,
            predicted_pa: 0.0,
            filled_pa: 0.0,
            unseen: false,
            step_periods: 1.0,
        }
    }

    /// Whether K1 may be open in the coming period: not once another period of the fastest
    /// believable fill would pass the limit.
    pub fn fill_allowed(&self) -> bool {
        !self.unseen
            && (self.open_periods == 0 || self.fastest_pa + self.fastest_step_pa(self.fastest_pa) <= self.limit_pa)
    }

    /// While K1 is open, how long the model's K1 (at its learned gain, or the model's if higher)
    /// takes from where it has filled the chamber to the limit, at least, s (at its present rate,
    /// which only falls as the chamber fills): the deadline of a loop that stalls with K1 open. (A
    /// loop that cycles closes K1 sooner, at the fastest believable fill.) None while K1 is
    /// closed, or when the model's fill would never reach the limit.
    pub fn seconds_to_limit(&self) -> Option<f64> {
        let rate_pa_per_s = self.step_pa(self.model_gain, self.model_pa) / self.period_s;
        (self.open_periods > 0 && rate_pa_per_s > 0.0).then(|| (self.limit_pa - self.model_pa).max(0.0) / rate_pa_per_s)
    }

    /// What the fastest believable fill adds in a period at `pressure_pa`, Pa.
    fn fastest_step_pa(&self, pressure_pa: f64) -> f64 {
        self.step_pa(FLOW_MARGIN * self.model_gain, pressure_pa)
    }

    /// What K1 flowing `gain` times the model adds in a period at `pressure_pa`, Pa.
    fn step_pa(&self, gain: f64, pressure_pa: f64) -> f64 {
        gain * self.b_hat * self.valves.flow(ValveCommand::Fill, pressure_pa) * self.period_s
    }

    /// The coming step covers this many periods (more than one after a late wake-up: K1 stayed
    /// open meanwhile).
    pub fn elapsed(&mut self, periods: f64) {
        self.step_periods = periods.max(1.0);
    }

    /// Forgets an unseen fill (its fault was cleared: K1 may open again, with a budget of its own).
    pub fn restart(&mut self) {
        self.unseen = false;
        self.open_periods = 0;
    }

    /// The period's reading (gauge Pa, finite) and the command issued for it; what the guard finds.
    pub fn step(&mut self, measured_pa: f64, issued: ValveCommand, known: &LearnedValves) -> Faults {
        let gain = known.gain[0];
        if self.unseen && measured_pa - self.start_pa >= SEEN_RATIO * self.filled_pa {
            // The fill shows after all, late (a sensor whose conversions stalled): K1 may open again.
            self.unseen = false;
        }
        if issued == ValveCommand::Fill {
            if self.open_periods == 0 {
                let start_pa = measured_pa.max(0.0);
                (self.start_pa, self.fastest_pa, self.model_pa, self.predicted_pa, self.filled_pa) =
                    (start_pa, start_pa, start_pa, start_pa, 0.0);
                self.model_gain = gain.max(1.0);
            }
            self.open_periods += 1;
            // Over a late wake-up's periods at the flow of the first: more than the fill was.
            self.fastest_pa += self.step_periods * self.fastest_step_pa(self.fastest_pa);
            self.model_pa += self.step_periods * self.step_pa(self.model_gain, self.model_pa);
            if self.open_periods as usize > known.delay_periods {
                let fill = self.step_pa(gain, self.predicted_pa);
                self.predicted_pa += fill;
                self.filled_pa += fill;
            }
        } else if self.open_periods > 0 {
            if !self.fill_allowed() {
                let informative = INFORMATIVE_PA + INFORMATIVE_SIGMAS * known.noise_pa;
                let risen = measured_pa - self.start_pa;
                if self.filled_pa > informative && risen < SEEN_RATIO * self.filled_pa {
                    self.unseen = true;
                }
            }
            self.open_periods = 0;
        }
        if self.unseen { Faults::FILL_UNSEEN } else { Faults::empty() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::valve_flow::test_valves;

    const H: f64 = 2e-4;
    const B_HAT: f64 = 3.0e10;
    const LIMIT_PA: f64 = 300e3;

    fn guard() -> FillGuard {
        FillGuard::new(test_valves(), B_HAT, LIMIT_PA, H)
    }

    fn known() -> LearnedValves {
        LearnedValves { delay_periods: 5, gain: [1.0; 2], min_on_periods: 5, opening_lag_periods: 0, noise_pa: 300.0 }
    }

    /// Keeps K1 open while the guard allows, the reading following `reading(period)`; returns the
    /// periods it stayed open and what the guard found once it closed.
    fn open_until_barred(g: &mut FillGuard, reading: impl Fn(u32) -> f64) -> (u32, Faults) {
        let mut periods = 0;
        while g.fill_allowed() {
            g.step(reading(periods), ValveCommand::Fill, &known());
            periods += 1;
            assert!(periods < 100_000, "never barred");
        }
        (periods, g.step(reading(periods), ValveCommand::Hold, &known()))
    }

    #[test]
    fn a_reading_that_never_rises_gets_the_budget_to_the_limit_then_k1_stays_shut() {
        let mut g = guard();
        let (periods, found) = open_until_barred(&mut g, |_| 20e3);
        // The model's K1 takes this long from 20 kPa to the limit; filling FLOW_MARGIN times as
        // fast at every pressure takes 1/FLOW_MARGIN of it.
        let (mut p, mut model_s) = (20e3, 0.0);
        while p < LIMIT_PA {
            p += B_HAT * g.valves.flow(ValveCommand::Fill, p) * H;
            model_s += H;
        }
        let opened_s = f64::from(periods) * H;
        assert!((opened_s * FLOW_MARGIN / model_s - 1.0).abs() < 0.01, "open {opened_s} s, the model {model_s} s");
        assert_eq!(found, Faults::FILL_UNSEEN);
        assert!(!g.fill_allowed(), "K1 shut");
        g.restart();
        assert!(g.fill_allowed(), "cleared");
    }

    #[test]
    fn a_fill_that_shows_late_lets_k1_open_again() {
        let mut g = guard();
        let (_, found) = open_until_barred(&mut g, |_| 20e3);
        assert_eq!(found, Faults::FILL_UNSEEN, "the conversions stalled");
        assert_eq!(g.step(20e3, ValveCommand::Hold, &known()), Faults::FILL_UNSEEN, "still no rise");
        assert_eq!(g.step(150e3, ValveCommand::Hold, &known()), Faults::empty(), "the rise shows");
        assert!(g.fill_allowed());
    }

    #[test]
    fn a_fill_that_shows_is_cut_at_the_budget_and_may_go_on() {
        let mut g = guard();
        let model_rate = B_HAT * 1e-10 * 481e3;
        let (periods, found) = open_until_barred(&mut g, |k| 20e3 + model_rate * H * f64::from(k));
        assert!(periods > 100, "{periods}");
        assert_eq!(found, Faults::empty(), "the reading rose as the model says");
        assert!(g.fill_allowed(), "a new opening may start from the new reading");
        // Near the limit the budget is short.
        let (near, _) = open_until_barred(&mut g, |_| 290e3);
        assert!(near < periods / 10, "{near} periods from 290 kPa");
    }
}
