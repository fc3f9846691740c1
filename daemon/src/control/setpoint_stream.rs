//! Splits the setpoint, sampled every control period but updated by its source at any rate (every
//! period in the simulator, every few milliseconds over IPC), into motion the valves can follow and
//! jumps. Each update carries the time its source computed it (the client's timestamp over IPC), so
//! rates come from the source's clock, not from when updates happen to arrive. A change whose implied
//! rate — the change over the source time since the previous update — is
//! within what the valves can follow is *motion*: it is held with that rate and extrapolated until
//! the next update (a first-order hold ahead), with the acceleration spread over the interval, so a
//! streamed sine is tracked without a staircase and without lag. Anything else is a *jump*, summed
//! for the rate limiter and the input shaper. If updates stop, what the extrapolation ran ahead of
//! the setpoint is handed back as a (small) jump. Motion stays motion up to `KEEP_MOVING` times
//! what the valves can follow (their planned rate keeps a margin): a motion at the edge of what the
//! valves give does not flicker between the two, and an acceleration is only ever taken between two
//! updates that were both motion.

/// Updates further apart than this many periods are never motion.
const MAX_INTERVAL_PERIODS: u32 = 100;
/// Motion already followed stays motion up to this multiple of the rates the valves can follow.
const KEEP_MOVING: f64 = 1.25;

/// One period's split of the setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Split {
    /// The followed part, rad (setpoint = followed + jumps, up to the extrapolation).
    pub followed: f64,
    /// Its rate and acceleration, rad/s and rad/s².
    pub rate: f64,
    pub accel: f64,
    /// The running sum of jumps, rad.
    pub jumps: f64,
}

#[derive(Debug, Clone, Default)]
pub struct SetpointStream {
    last: f64,
    last_stamp_s: f64,
    since: u32,
    interval: u32,
    anchor: f64,
    rate: f64,
    accel: f64,
    jumps: f64,
    /// Whether the last update was motion.
    moving: bool,
}

impl SetpointStream {
    /// Starts over at rest with all of `setpoint` still to travel as a jump.
    pub fn restart(&mut self, setpoint: f64) {
        *self = Self { last: setpoint, interval: 1, jumps: setpoint, ..Self::default() };
    }

    /// One period with the current `setpoint`, stamped `stamp_s` by its source; `rate_up` and
    /// `rate_down` (rad/s, ≥ 0) are what the valves can follow now.
    pub fn step(&mut self, setpoint: f64, stamp_s: f64, period_s: f64, rate_up: f64, rate_down: f64) -> Split {
        self.since = self.since.saturating_add(1);
        let change = setpoint - self.last;
        if change != 0.0 {
            let arrival_dt = f64::from(self.since) * period_s;
            let stamp_dt = stamp_s - self.last_stamp_s;
            // The source's clock, unless its stamps are missing (equal) or make no sense.
            let max_dt = f64::from(MAX_INTERVAL_PERIODS) * period_s;
            let dt = if stamp_dt > 0.0 && stamp_dt <= max_dt { stamp_dt } else { arrival_dt };
            let rate = change / dt;
            let tolerance = if self.moving { KEEP_MOVING } else { 1.0 };
            let motion = dt <= max_dt && rate <= tolerance * rate_up && rate >= -tolerance * rate_down;
            if motion {
                self.accel = if self.moving { (rate - self.rate) / dt } else { 0.0 };
                self.rate = rate;
                self.anchor = setpoint - self.jumps;
            } else {
                self.freeze(period_s);
                self.jumps = setpoint - self.anchor;
            }
            self.moving = motion;
            self.interval = ((dt / period_s).round() as u32).clamp(1, MAX_INTERVAL_PERIODS);
            self.last = setpoint;
            self.last_stamp_s = stamp_s;
            self.since = 0;
        } else if self.rate != 0.0 && self.since > 2 * self.interval {
            // The updates stopped: keep where the extrapolation got to and let the jumps take the rest.
            self.freeze(period_s);
            self.jumps = setpoint - self.anchor;
        }
        let extrapolating = self.since < self.interval;
        Split {
            followed: self.followed(period_s),
            rate: if extrapolating { self.rate } else { 0.0 },
            accel: if extrapolating { self.accel } else { 0.0 },
            jumps: self.jumps,
        }
    }

    fn followed(&self, period_s: f64) -> f64 {
        self.anchor + self.rate * f64::from(self.since.min(self.interval)) * period_s
    }

    /// Stops the motion where it has got to.
    fn freeze(&mut self, period_s: f64) {
        self.anchor = self.followed(period_s);
        self.rate = 0.0;
        self.accel = 0.0;
        self.moving = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 2e-4;
    const FAST: f64 = 10.0; // rad/s the valves can follow

    #[test]
    fn a_big_change_is_a_jump() {
        let mut s = SetpointStream::default();
        let split = s.step(0.5, H, H, FAST, FAST);
        assert_eq!((split.followed, split.jumps, split.rate), (0.0, 0.5, 0.0));
    }

    #[test]
    fn updates_every_ten_periods_are_extrapolated_between_updates() {
        let mut s = SetpointStream::default();
        let rate = 0.5; // rad/s, within what the valves follow
        let mut worst: f64 = 0.0;
        for k in 1..=1000u32 {
            // The source updates every 10 periods with the value of a ramp.
            let t_update = f64::from(k / 10 * 10) * H;
            let split = s.step(rate * t_update, t_update, H, FAST, FAST);
            let truth = rate * f64::from(k) * H;
            if k > 20 {
                worst = worst.max((split.followed + split.jumps - truth).abs());
                assert!((split.rate - rate).abs() < 1e-9);
            }
        }
        assert!(worst < 1e-9, "a ramp streamed at a tenth of the rate is followed exactly, off by {worst}");
    }

    #[test]
    fn rates_come_from_the_source_stamps_not_from_arrival_jitter() {
        let mut s = SetpointStream::default();
        let rate = 0.5;
        // Updates computed every 10 periods but arriving 9 or 11 periods apart.
        let mut k = 0u32;
        for i in 1..=60u32 {
            let stamp = f64::from(i * 10) * H;
            let arrival = i * 10 + if i % 2 == 0 { 1 } else { 0 };
            while k < arrival {
                k += 1;
                s.step(
                    if k == arrival { rate * stamp } else { s.last },
                    if k == arrival { stamp } else { s.last_stamp_s },
                    H,
                    FAST,
                    FAST,
                );
            }
            if i > 3 {
                assert!((s.rate - rate).abs() < 1e-9, "update {i}: rate {}", s.rate);
            }
        }
    }

    #[test]
    fn motion_at_the_edge_of_what_the_valves_follow_does_not_flicker() {
        let mut s = SetpointStream::default();
        // A ramp at the limit, whose limit wobbles by a few percent from period to period.
        let rate = 1.0;
        let mut modes = Vec::new();
        for k in 1..=2000u32 {
            let t = f64::from(k) * H;
            let limit = if k % 2 == 0 { 0.97 } else { 1.03 };
            let split = s.step(rate * t, t, H, limit, limit);
            if k > 10 {
                modes.push(split.rate != 0.0);
                assert!(split.accel.abs() < 1e-6, "period {k}: accel {}", split.accel);
            }
        }
        assert!(modes.iter().all(|&m| m), "once followed, the ramp stays followed");
    }

    #[test]
    fn when_updates_stop_the_overshoot_of_the_extrapolation_is_handed_back() {
        let mut s = SetpointStream::default();
        for k in 1..=100u32 {
            s.step(0.01 * f64::from(k / 10), f64::from(k / 10 * 10) * H, H, FAST, FAST);
        }
        let mut last = Split::default();
        for _ in 0..100 {
            last = s.step(0.1, 100.0 * H, H, FAST, FAST);
        }
        assert!((last.followed + last.jumps - 0.1).abs() < 1e-12, "the parts add up to the setpoint again");
        assert_eq!((last.rate, last.accel), (0.0, 0.0));
    }
}
