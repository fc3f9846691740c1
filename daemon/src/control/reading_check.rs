//! Whether the sensor's readings can be the chamber's: in one period the pressure cannot move by
//! more than the valves move it, so a reading further than `JUMP_MARGIN` times the model's fastest
//! fill or vent (plus the noise) from the last believable one, per period since, is suspect. While
//! a reading is suspect K1 stays shut; one that stays that far for `JUMP_S` is a sensor that jumped (a fault,
//! shown until `restart`), one that comes back was a spike and is forgotten. A sensor that fails
//! low in a step (an offset, a broken wire read as zero) would otherwise have the law fill the
//! chamber towards the supply, and the diagnosis name it K2 open.
//! Plain numbers, no allocation, no clock: time is counted in control periods.

use softfinger_shared::Faults;

use crate::control::valve_learning::GAIN_LIMITS;
use crate::interface::ValveCommand;
use crate::model::valve_flow::ValvePair;

/// A reading may move from the last believable one by this many times what the model's valves
/// (at the largest gain valve learning allows) move in a period, plus the noise bound, per period since.
const JUMP_MARGIN: f64 = 2.0;
/// ... plus this much, Pa,
const NOISE_PA: f64 = 5e3;
/// ... plus this many standard deviations of the sensor's noise.
const NOISE_SIGMAS: f64 = 12.0;
/// A reading that stays out of reach this long, and for `JUMP_READINGS` readings at least, has
/// jumped, s.
const JUMP_S: f64 = 0.001;
const JUMP_READINGS: u32 = 3;

/// What a reading is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reading {
    /// Within reach of the last believable one.
    Believable,
    /// Out of reach, not yet for long: K1 stays shut.
    Suspect,
    /// Out of reach for `JUMP_S`, or since: the sensor jumped.
    Jumped,
}

/// The check of one finger's readings.
#[derive(Clone, Debug)]
pub struct ReadingCheck {
    /// What the model's valves move at most in a period, Pa.
    valve_step_pa: f64,
    jump_readings: u32,
    last_believable_pa: Option<f64>,
    /// Periods since the last believable reading that was new (a late wake-up counts the periods
    /// it missed; so do the same reading again, an ADC that had no new conversion), and the
    /// suspect readings since.
    since_believable: f64,
    suspect_readings: u32,
    /// The periods the coming step covers.
    step_periods: f64,
    jumped: bool,
}

impl ReadingCheck {
    /// The check for a finger whose model is `valves` with b̂ = k·R·T/V0 and whose pressure limit
    /// is `limit_pa`, at a control period. K1 flows fastest into an empty chamber, K2 out of a full one.
    pub fn new(valves: ValvePair, b_hat: f64, limit_pa: f64, period_s: f64) -> Self {
        let fill = valves.flow(ValveCommand::Fill, 0.0);
        let vent = valves.flow(ValveCommand::Vent, limit_pa.max(valves.supply_pa));
        Self {
            valve_step_pa: GAIN_LIMITS.1 * b_hat * fill.max(vent) * period_s,
            jump_readings: ((JUMP_S / period_s).ceil() as u32).max(JUMP_READINGS),
            last_believable_pa: None,
            since_believable: 0.0,
            suspect_readings: 0,
            step_periods: 1.0,
            jumped: false,
        }
    }

    /// Forgets a jump (its fault was cleared): the next reading is believed.
    pub fn restart(&mut self) {
        (self.last_believable_pa, self.since_believable, self.suspect_readings, self.jumped) = (None, 0.0, 0, false);
    }

    /// The coming step covers this many periods (more than one after a late wake-up).
    pub fn elapsed(&mut self, periods: f64) {
        self.step_periods = periods.max(1.0);
    }

    /// The period's reading (gauge Pa, finite), with the sensor's noise (Pa).
    pub fn step(&mut self, measured_pa: f64, noise_pa: f64) -> Reading {
        if self.jumped {
            return Reading::Jumped;
        }
        let Some(last) = self.last_believable_pa else {
            self.last_believable_pa = Some(measured_pa);
            return Reading::Believable;
        };
        self.since_believable += self.step_periods;
        let reach = JUMP_MARGIN * self.valve_step_pa * self.since_believable + NOISE_PA + NOISE_SIGMAS * noise_pa;
        if (measured_pa - last).abs() <= reach {
            if measured_pa != last {
                // A new conversion: what the pressure did meanwhile shows in it. (The same reading
                // again is no news: the next one may show all the periods since.)
                self.since_believable = 0.0;
            }
            (self.last_believable_pa, self.suspect_readings) = (Some(measured_pa), 0);
            return Reading::Believable;
        }
        self.suspect_readings += 1;
        if self.suspect_readings >= self.jump_readings {
            self.jumped = true;
            return Reading::Jumped;
        }
        Reading::Suspect
    }

    /// The fault it shows.
    pub fn faults(&self) -> Faults {
        if self.jumped { Faults::SENSOR_JUMP } else { Faults::empty() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::valve_flow::test_valves;

    const H: f64 = 2e-4;
    const B_HAT: f64 = 3.0e10;
    const NOISE_PA: f64 = 300.0;

    fn check() -> ReadingCheck {
        ReadingCheck::new(test_valves(), B_HAT, 300e3, H)
    }

    #[test]
    fn a_fill_at_the_valves_pace_is_believed_and_a_step_down_that_stays_is_a_jump() {
        let mut c = check();
        let fastest_fill_per_period = B_HAT * 1e-10 * 481e3 * H;
        let mut p = 0.0;
        for _ in 0..1000 {
            p += fastest_fill_per_period;
            assert_eq!(c.step(p, NOISE_PA), Reading::Believable, "{p}");
        }
        let verdicts: Vec<Reading> = (0..6).map(|_| c.step(p - 60e3, NOISE_PA)).collect();
        assert_eq!(verdicts[..4], [Reading::Suspect; 4], "1 ms of suspicion at 5 kHz");
        assert_eq!(verdicts[4..], [Reading::Jumped; 2]);
        assert_eq!(c.faults(), Faults::SENSOR_JUMP);
        c.restart();
        assert_eq!((c.step(p - 60e3, NOISE_PA), c.faults()), (Reading::Believable, Faults::empty()), "cleared");
    }

    #[test]
    fn a_spike_is_forgotten_and_a_late_wake_up_widens_the_reach() {
        let mut c = check();
        c.step(100e3, NOISE_PA);
        assert_eq!(c.step(200e3, NOISE_PA), Reading::Suspect, "a spike");
        assert_eq!(c.step(100.5e3, NOISE_PA), Reading::Believable, "back: forgotten");
        assert_eq!(c.faults(), Faults::empty());
        // Fifty periods missed: what the valves could move meanwhile is believable.
        c.elapsed(50.0);
        assert_eq!(c.step(150e3, NOISE_PA), Reading::Believable);
    }
}
