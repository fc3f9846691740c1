//! A solenoid valve as the plant sees it. A pulse shorter than the minimum on-time (the coil's
//! pick-up time) does not lift the poppet at all; a longer one opens the valve after the response
//! delay, or at the end of the pick-up time if that is later, and the valve closes one response
//! delay after the command to close. So with a minimum on-time up to the delay (the data-sheet
//! case) a pulse of T ≥ T_min lets air through for T; with a longer one, for T − (T_min − delay).
//! Allocation-free: commands in flight sit in a fixed ring.

const IN_FLIGHT: usize = 64;
/// Pulses within this of the minimum on-time count as long enough (period arithmetic is inexact).
const TIME_TOLERANCE_S: f64 = 1e-9;

/// One ON/OFF valve with response delay and minimum on-time.
#[derive(Clone, Debug)]
pub struct ValveActuator {
    delay_s: f64,
    min_on_s: f64,
    /// Commands in flight: when each was commanded, and whether it opens.
    in_flight: [(f64, bool); IN_FLIGHT],
    head: usize,
    len: usize,
    last_commanded: bool,
    open: bool,
}

impl ValveActuator {
    pub fn new(delay_s: f64, min_on_s: f64) -> Self {
        Self {
            delay_s,
            min_on_s,
            in_flight: [(0.0, false); IN_FLIGHT],
            head: 0,
            len: 0,
            last_commanded: false,
            open: false,
        }
    }

    /// The controller's command at time `now_s`.
    pub fn command(&mut self, now_s: f64, open: bool) {
        if open == self.last_commanded {
            return;
        }
        self.last_commanded = open;
        if self.len == IN_FLIGHT {
            self.open = self.pop().1;
        }
        let tail = (self.head + self.len) % IN_FLIGHT;
        self.in_flight[tail] = (now_s, open);
        self.len += 1;
    }

    /// When a command given at `commanded_s` reaches the poppet.
    fn takes_effect(&self, commanded_s: f64, open: bool) -> f64 {
        if open { commanded_s + self.delay_s.max(self.min_on_s) } else { commanded_s + self.delay_s }
    }

    /// Whether the valve is open at time `now_s` (times must not go backwards).
    pub fn is_open(&mut self, now_s: f64) -> bool {
        while self.len > 0 {
            let (at, open) = self.in_flight[self.head];
            if self.takes_effect(at, open) > now_s {
                break;
            }
            self.pop();
            // The command that ends this pulse, if it came before the coil picked up.
            let ended_early = open
                && self.len > 0
                && !self.in_flight[self.head].1
                && self.in_flight[self.head].0 < at + self.min_on_s - TIME_TOLERANCE_S;
            if ended_early {
                // Too short to lift the poppet: the pulse and its end both vanish.
                self.pop();
                continue;
            }
            self.open = open;
        }
        self.open
    }

    /// Whether the valve was open at the last `is_open` query.
    pub fn was_open(&self) -> bool {
        self.open
    }

    fn pop(&mut self) -> (f64, bool) {
        let event = self.in_flight[self.head];
        self.head = (self.head + 1) % IN_FLIGHT;
        self.len -= 1;
        event
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opens_and_closes_after_the_delay() {
        let mut v = ValveActuator::new(1e-3, 0.0);
        v.command(0.0, true);
        assert!(!v.is_open(0.999e-3));
        assert!(v.is_open(1.0e-3));
        v.command(5e-3, false);
        assert!(v.is_open(5.9e-3));
        assert!(!v.is_open(6.0e-3));
    }

    #[test]
    fn a_pulse_shorter_than_the_minimum_on_time_does_not_open_the_valve() {
        let mut v = ValveActuator::new(1e-3, 1e-3);
        v.command(0.0, true);
        v.command(0.8e-3, false);
        for i in 0..30 {
            assert!(!v.is_open(i as f64 * 0.1e-3));
        }
        v.command(3e-3, true);
        v.command(4e-3, false);
        assert!(!v.is_open(3.9e-3));
        assert!(v.is_open(4.0e-3));
        assert!(v.is_open(4.9e-3));
        assert!(!v.is_open(5.0e-3));
    }

    #[test]
    fn a_pick_up_time_longer_than_the_delay_opens_late_and_swallows_short_pulses() {
        // Delay 0.5 ms, pick-up 2 ms: a 1.5 ms pulse never opens; a 3 ms one opens 2 ms after its
        // command and closes 0.5 ms after its end.
        let mut v = ValveActuator::new(0.5e-3, 2e-3);
        v.command(0.0, true);
        v.command(1.5e-3, false);
        for i in 0..50 {
            assert!(!v.is_open(i as f64 * 0.1e-3));
        }
        v.command(10e-3, true);
        v.command(13e-3, false);
        assert!(!v.is_open(11.9e-3));
        assert!(v.is_open(12.0e-3));
        assert!(v.is_open(13.4e-3));
        assert!(!v.is_open(13.5e-3));
    }

    #[test]
    fn repeated_commands_do_not_fill_the_ring() {
        let mut v = ValveActuator::new(1e-3, 0.0);
        for i in 0..1000 {
            v.command(i as f64 * 1e-4, i % 2 == 0);
        }
        assert!(v.len <= IN_FLIGHT);
    }
}
