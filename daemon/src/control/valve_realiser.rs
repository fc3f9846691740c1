//! Turns a desired valve command (or a demanded pressure rate) into what the valves are told: a deadband
//! on the flow so that the loop can hold, a minimum on-time so that no pulse is shorter than the
//! valve can make, and counters of valve openings (valve life).

use crate::control::valve_command::ValveCommand;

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
}

impl ValveRealiser {
    /// `min_on_periods`: the shortest time a valve stays open, in control periods.
    pub fn new(min_on_periods: u32) -> Self {
        Self {
            min_on_periods,
            command: ValveCommand::Hold,
            periods_in_command: 0,
            openings_k1: 0,
            openings_k2: 0,
            last_opened: ValveCommand::Hold,
        }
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
        let desired = match self.command {
            ValveCommand::Fill if worth_pa > band.close_periods * fill_rate * period_s => ValveCommand::Fill,
            ValveCommand::Vent if -worth_pa > band.close_periods * vent_rate * period_s => ValveCommand::Vent,
            _ if fill_rate > 0.0 && worth_pa > self.threshold(ValveCommand::Fill, band) => ValveCommand::Fill,
            _ if vent_rate > 0.0 && -worth_pa > self.threshold(ValveCommand::Vent, band) => ValveCommand::Vent,
            _ => ValveCommand::Hold,
        };
        self.apply(desired)
    }

    fn threshold(&self, opening: ValveCommand, band: HoldBand) -> f64 {
        let reversing = self.last_opened != ValveCommand::Hold && self.last_opened != opening;
        // Switching straight from the other valve, or soon after it closed.
        let resting = self.command != ValveCommand::Hold || self.periods_in_command <= band.rest_periods;
        if reversing && resting { band.reverse_pa.max(band.open_pa) } else { band.open_pa }
    }

    /// Applies a desired command, keeping an open valve open until its minimum on-time has passed.
    pub fn apply(&mut self, desired: ValveCommand) -> ValveCommand {
        let held_open = self.command != ValveCommand::Hold && self.periods_in_command < self.min_on_periods;
        if desired == self.command || held_open {
            self.periods_in_command = self.periods_in_command.saturating_add(1);
            return self.command;
        }
        self.force(desired)
    }

    /// Switches at once, ignoring the minimum on-time (safety overrides).
    pub fn force(&mut self, command: ValveCommand) -> ValveCommand {
        if command != self.command {
            match command {
                ValveCommand::Fill => self.openings_k1 += 1,
                ValveCommand::Vent => self.openings_k2 += 1,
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

    #[test]
    fn deadband_holds_small_demands() {
        // K = 1000/s, 1 kPa/ms valves, 0.2 ms period: one period of flow is 200 Pa.
        let band = HoldBand { open_pa: 500.0, reverse_pa: 500.0, rest_periods: 0, close_periods: 0.5 };
        let (k, rate, h) = (1000.0, 1e6, 2e-4);
        let mut r = ValveRealiser::new(0);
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
        let band = HoldBand { open_pa: 300.0, reverse_pa: 600.0, rest_periods: 3, close_periods: 0.5 };
        let (k, rate, h) = (1000.0, 1e6, 2e-4);
        let mut r = ValveRealiser::new(0);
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
        let mut r = ValveRealiser::new(5);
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
        let mut r = ValveRealiser::new(0);
        for _ in 0..10 {
            r.apply(ValveCommand::Fill);
        }
        r.apply(ValveCommand::Hold);
        r.apply(ValveCommand::Fill);
        assert_eq!(r.openings_k1(), 2);
    }
}
