//! A solenoid valve as the plant sees it: the command reaches the poppet after a response delay, and
//! once open the valve stays open for at least its minimum on-time (a shorter pulse does not close
//! it earlier). Allocation-free: commands in flight sit in a fixed ring.

const IN_FLIGHT: usize = 64;

/// One ON/OFF valve with response delay and minimum on-time.
#[derive(Clone, Debug)]
pub struct ValveActuator {
    delay_s: f64,
    min_on_s: f64,
    in_flight: [(f64, bool); IN_FLIGHT],
    head: usize,
    len: usize,
    last_commanded: bool,
    open: bool,
    opened_at_s: f64,
    close_requested: bool,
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
            opened_at_s: 0.0,
            close_requested: false,
        }
    }

    /// The controller's command at time `now_s`.
    pub fn command(&mut self, now_s: f64, open: bool) {
        if open == self.last_commanded {
            return;
        }
        self.last_commanded = open;
        if self.len == IN_FLIGHT {
            let (at, level) = self.pop();
            self.apply(at, level);
        }
        let tail = (self.head + self.len) % IN_FLIGHT;
        self.in_flight[tail] = (now_s + self.delay_s, open);
        self.len += 1;
    }

    /// Whether the valve is open at time `now_s` (times must not go backwards).
    pub fn is_open(&mut self, now_s: f64) -> bool {
        while self.len > 0 && self.in_flight[self.head].0 <= now_s {
            let (at, level) = self.pop();
            self.apply(at, level);
        }
        if self.open && self.close_requested && now_s >= self.opened_at_s + self.min_on_s {
            self.open = false;
            self.close_requested = false;
        }
        self.open
    }

    fn pop(&mut self) -> (f64, bool) {
        let event = self.in_flight[self.head];
        self.head = (self.head + 1) % IN_FLIGHT;
        self.len -= 1;
        event
    }

    fn apply(&mut self, at_s: f64, open: bool) {
        if open {
            if !self.open {
                self.open = true;
                self.opened_at_s = at_s;
            }
            self.close_requested = false;
        } else if self.open {
            self.close_requested = true;
        }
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
    fn a_short_pulse_is_stretched_to_the_minimum_on_time() {
        let mut v = ValveActuator::new(1e-3, 1e-3);
        v.command(0.0, true);
        v.command(0.2e-3, false);
        assert!(v.is_open(1.5e-3));
        assert!(v.is_open(1.99e-3));
        assert!(!v.is_open(2.0e-3));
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
