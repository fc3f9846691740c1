//! Turns a desired valve command (or a demanded pressure rate) into what the valves are told: a deadband
//! on the flow so that the loop can hold, a minimum on-time so that no pulse is shorter than the
//! valve can make, pulses that aim where the reference is going (so that a train of them straddles a
//! moving reference), a budget of openings per valve (valve life), a bar on K1 that the
//! over-pressure guard sets (it closes K1 at once, minimum on-time or not), and counters of valve
//! openings.

use crate::interface::ValveCommand;

/// When valves open and close, in the pressure domain. `demand` is the pressure rate the law asks
/// the valves for (Pa/s) and `gain` the law's K (1/s): a demand of K·Δ means "Δ Pa away".
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoldBand {
    /// A closed valve opens when the demand is worth more than this pressure (Pa). At half the
    /// larger of the two valves' minimum-pulse steps or more, no minimum pulse can overshoot the
    /// band and the loop never dithers between K1 and K2; below, it dithers, which the finger
    /// averages out (finer hold, more valve openings).
    pub open_pa: f64,
    /// Reversing — opening the valve opposite to the one that opened last — within `rest_periods`
    /// of its closing needs a demand worth more than this (Pa): it paces the dither.
    pub reverse_pa: f64,
    pub rest_periods: u32,
    /// An open valve closes when the demand is worth less than this many periods of its own flow:
    /// 0.5 rounds the end of a fill or vent to the nearest period.
    pub close_periods: f64,
    /// How far past the reference an open K1 (K2) aims, Pa: where the reference is heading, so that
    /// the next pulse is due about one pulse gap later.
    pub lead_fill_pa: f64,
    pub lead_vent_pa: f64,
}

/// How often a valve may open: a bucket of `burst` openings per valve, refilled at
/// `openings_per_s`. Over any stretch of time T a valve opens at most burst + openings_per_s·T
/// times; safety overrides are never held back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pacing {
    pub openings_per_s: f64,
    pub burst: f64,
}

/// State of one finger's valve realisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValveRealiser {
    min_on_periods: u32,
    command: ValveCommand,
    periods_in_command: u32,
    openings_k1: u64,
    openings_k2: u64,
    /// The valve that opened last (Hold before any has).
    last_opened: ValveCommand,
    pacing: Pacing,
    /// Openings each valve may still make now (K1, K2).
    tokens: [f64; 2],
    tokens_per_period: f64,
    /// K1 may not be open (`fill_guard`).
    fill_barred: bool,
}

impl ValveRealiser {
    /// `min_on_periods`: the shortest time a valve stays open, in control periods.
    pub fn new(min_on_periods: u32, pacing: Pacing, period_s: f64) -> Self {
        Self {
            min_on_periods,
            command: ValveCommand::Hold,
            periods_in_command: 0,
            openings_k1: 0,
            openings_k2: 0,
            last_opened: ValveCommand::Hold,
            pacing,
            tokens: [pacing.burst; 2],
            tokens_per_period: pacing.openings_per_s * period_s,
            fill_barred: false,
        }
    }

    /// The shortest time a valve stays open, in control periods, from now on.
    pub fn set_min_on_periods(&mut self, periods: u32) {
        self.min_on_periods = periods;
    }

    /// Chooses Fill, Vent or Hold for a demanded pressure rate `demand` (Pa/s), given the law's
    /// gain K, the pressure rates the open K1 and K2 would give now (Pa/s, ≥ 0) and the control
    /// period.
    pub fn realise(
        &mut self,
        demand: f64,
        gain: f64,
        fill_rate: f64,
        vent_rate: f64,
        band: HoldBand,
        period_s: f64,
    ) -> ValveCommand {
        let worth_pa = demand / gain;
        let (fill_ready, vent_ready) = (self.tokens[0] >= 1.0, self.tokens[1] >= 1.0);
        let desired = match self.command {
            ValveCommand::Fill if worth_pa > band.close_periods * fill_rate * period_s - band.lead_fill_pa => {
                ValveCommand::Fill
            }
            ValveCommand::Vent if -worth_pa > band.close_periods * vent_rate * period_s - band.lead_vent_pa => {
                ValveCommand::Vent
            }
            _ if fill_ready && fill_rate > 0.0 && worth_pa > self.threshold(ValveCommand::Fill, band) => {
                ValveCommand::Fill
            }
            _ if vent_ready && vent_rate > 0.0 && -worth_pa > self.threshold(ValveCommand::Vent, band) => {
                ValveCommand::Vent
            }
            _ => ValveCommand::Hold,
        };
        self.apply(desired)
    }

    fn threshold(&self, opening: ValveCommand, band: HoldBand) -> f64 {
        let reversing = self.last_opened != ValveCommand::Hold && self.last_opened != opening;
        // Switching straight from the other valve, or soon after it closed.
        let resting = self.command != ValveCommand::Hold || self.periods_in_command <= band.rest_periods;
        // A pulse of the other valve aims past the reference by its lead on purpose: this valve
        // answers only beyond that.
        let (lead, other_lead) = if opening == ValveCommand::Fill {
            (band.lead_fill_pa, band.lead_vent_pa)
        } else {
            (band.lead_vent_pa, band.lead_fill_pa)
        };
        let open = band.open_pa.max(lead) + other_lead;
        if reversing && resting { band.reverse_pa.max(open) } else { open }
    }

    /// Bars K1 from the coming periods (`true`) or lets it open again: a barred K1 closes at once.
    pub fn bar_fill(&mut self, barred: bool) {
        self.fill_barred = barred;
    }

    /// Applies a desired command, keeping an open valve open until its minimum on-time has passed.
    pub fn apply(&mut self, desired: ValveCommand) -> ValveCommand {
        if self.fill_barred && (desired == ValveCommand::Fill || self.command == ValveCommand::Fill) {
            let desired = if desired == ValveCommand::Fill { ValveCommand::Hold } else { desired };
            return self.force(desired);
        }
        self.refill();
        let held_open = self.command != ValveCommand::Hold && self.periods_in_command < self.min_on_periods;
        if desired == self.command || held_open {
            self.periods_in_command = self.periods_in_command.saturating_add(1);
            return self.command;
        }
        self.switch(desired)
    }

    /// Switches at once, ignoring the minimum on-time and the pacing (safety overrides).
    pub fn force(&mut self, command: ValveCommand) -> ValveCommand {
        self.refill();
        self.switch(command)
    }

    /// One period's worth of openings back into each valve's budget.
    fn refill(&mut self) {
        for tokens in &mut self.tokens {
            *tokens = (*tokens + self.tokens_per_period).min(self.pacing.burst);
        }
    }

    fn switch(&mut self, command: ValveCommand) -> ValveCommand {
        if command != self.command {
            match command {
                ValveCommand::Fill => {
                    self.openings_k1 += 1;
                    self.tokens[0] = (self.tokens[0] - 1.0).max(0.0);
                }
                ValveCommand::Vent => {
                    self.openings_k2 += 1;
                    self.tokens[1] = (self.tokens[1] - 1.0).max(0.0);
                }
                ValveCommand::Hold => {}
            }
            if command != ValveCommand::Hold {
                self.last_opened = command;
            }
            self.command = command;
            self.periods_in_command = 0;
        }
        self.periods_in_command = self.periods_in_command.saturating_add(1);
        command
    }

    /// How often K1 has opened.
    pub fn openings_k1(&self) -> u64 {
        self.openings_k1
    }

    /// How often K2 has opened.
    pub fn openings_k2(&self) -> u64 {
        self.openings_k2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNPACED: Pacing = Pacing { openings_per_s: 1e9, burst: 1e9 };
    const NO_LEAD: HoldBand = HoldBand {
        open_pa: 0.0,
        reverse_pa: 0.0,
        rest_periods: 0,
        close_periods: 0.5,
        lead_fill_pa: 0.0,
        lead_vent_pa: 0.0,
    };

    #[test]
    fn an_open_valve_aims_past_the_reference_by_its_lead() {
        let band = HoldBand { open_pa: 300.0, lead_fill_pa: 800.0, ..NO_LEAD };
        let (k, rate, h) = (1000.0, 1e6, 2e-4);
        let mut r = ValveRealiser::new(0, UNPACED, h);
        assert_eq!(r.realise(k * 700.0, k, rate, rate, band, h), ValveCommand::Hold, "the lead sets the opening too");
        assert_eq!(r.realise(k * 900.0, k, rate, rate, band, h), ValveCommand::Fill);
        assert_eq!(r.realise(-k * 500.0, k, rate, rate, band, h), ValveCommand::Fill, "still short of the lead");
        assert_eq!(r.realise(-k * 800.0, k, rate, rate, band, h), ValveCommand::Hold);
        assert_eq!(
            r.realise(-k * 900.0, k, rate, rate, band, h),
            ValveCommand::Hold,
            "K2 waits beyond the lead K1 aimed at"
        );
        assert_eq!(r.realise(-k * 1200.0, k, rate, rate, band, h), ValveCommand::Vent);
    }

    #[test]
    fn pacing_holds_a_valve_to_its_budget_of_openings() {
        let band = HoldBand { open_pa: 100.0, ..NO_LEAD };
        let h = 2e-4;
        let mut r = ValveRealiser::new(0, Pacing { openings_per_s: 50.0, burst: 3.0 }, h);
        // Asked to open every other period for 2 s: 3 at once, then 50 a second.
        for k in 0..10_000 {
            let demand = if k % 2 == 0 { 1e3 * 1e3 } else { 0.0 };
            r.realise(demand, 1e3, 1e6, 1e6, band, h);
        }
        assert!((102..=103).contains(&r.openings_k1()), "{} openings", r.openings_k1());
        assert!(r.tokens[0] < 1.0);
        assert_eq!(r.force(ValveCommand::Fill), ValveCommand::Fill, "overrides are never paced");
    }

    #[test]
    fn deadband_holds_small_demands() {
        // K = 1000/s, 1 kPa/ms valves, 0.2 ms period: one period of flow is 200 Pa.
        let band = HoldBand { open_pa: 500.0, reverse_pa: 500.0, rest_periods: 0, close_periods: 0.5, ..NO_LEAD };
        let (k, rate, h) = (1000.0, 1e6, 2e-4);
        let mut r = ValveRealiser::new(0, UNPACED, 2e-4);
        assert_eq!(r.realise(k * 400.0, k, rate, rate, band, h), ValveCommand::Hold);
        assert_eq!(r.realise(k * 600.0, k, rate, rate, band, h), ValveCommand::Fill);
        assert_eq!(
            r.realise(k * 150.0, k, rate, rate, band, h),
            ValveCommand::Fill,
            "open until within half a period of flow"
        );
        assert_eq!(r.realise(k * 50.0, k, rate, rate, band, h), ValveCommand::Hold);
        assert_eq!(r.realise(-k * 400.0, k, rate, rate, band, h), ValveCommand::Hold);
        assert_eq!(r.realise(-k * 600.0, k, rate, rate, band, h), ValveCommand::Vent);
        assert_eq!(r.realise(k * 600.0, k, 0.0, rate, band, h), ValveCommand::Hold, "no flow, no opening");
    }

    #[test]
    fn a_reversal_waits_out_the_rest_unless_the_demand_is_large() {
        let band = HoldBand { open_pa: 300.0, reverse_pa: 600.0, rest_periods: 3, close_periods: 0.5, ..NO_LEAD };
        let (k, rate, h) = (1000.0, 1e6, 2e-4);
        let mut r = ValveRealiser::new(0, UNPACED, 2e-4);
        assert_eq!(r.realise(k * 400.0, k, rate, rate, band, h), ValveCommand::Fill);
        assert_eq!(r.realise(0.0, k, rate, rate, band, h), ValveCommand::Hold);
        assert_eq!(
            r.realise(-k * 400.0, k, rate, rate, band, h),
            ValveCommand::Hold,
            "resting: a small reversal waits"
        );
        assert_eq!(r.realise(k * 400.0, k, rate, rate, band, h), ValveCommand::Fill, "the same valve may open again");
        assert_eq!(r.realise(0.0, k, rate, rate, band, h), ValveCommand::Hold);
        assert_eq!(
            r.realise(-k * 700.0, k, rate, rate, band, h),
            ValveCommand::Vent,
            "a large demand reverses at once"
        );
        assert_eq!(r.realise(0.0, k, rate, rate, band, h), ValveCommand::Hold);
        for _ in 0..3 {
            assert_eq!(r.realise(0.0, k, rate, rate, band, h), ValveCommand::Hold);
        }
        assert_eq!(r.realise(k * 400.0, k, rate, rate, band, h), ValveCommand::Fill, "after the rest, the narrow band");
    }

    #[test]
    fn minimum_on_time_keeps_a_valve_open() {
        let mut r = ValveRealiser::new(5, UNPACED, 2e-4);
        assert_eq!(r.apply(ValveCommand::Fill), ValveCommand::Fill);
        for _ in 0..4 {
            assert_eq!(r.apply(ValveCommand::Hold), ValveCommand::Fill);
        }
        assert_eq!(r.apply(ValveCommand::Vent), ValveCommand::Vent);
        assert_eq!((r.openings_k1(), r.openings_k2()), (1, 1));
        assert_eq!(r.force(ValveCommand::Hold), ValveCommand::Hold);
    }

    #[test]
    fn counts_openings_not_periods() {
        let mut r = ValveRealiser::new(0, UNPACED, 2e-4);
        for _ in 0..10 {
            r.apply(ValveCommand::Fill);
        }
        r.apply(ValveCommand::Hold);
        r.apply(ValveCommand::Fill);
        assert_eq!(r.openings_k1(), 2);
    }
}
