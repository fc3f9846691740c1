//! Whether the loop still cycles: the loop thread publishes its cycle count and, while a K1 is
//! open, the time by which the model's fill reaches its finger's pressure limit (two
//! relaxed atomic stores per cycle, nothing else), and a supervising thread decides from them, with
//! its own clock, when the loop has stalled: when it has not cycled for the stall time, or since
//! that fill deadline passed. A stall trips once: the supervisor then brings the valves to their
//! shutdown values from its own thread and counts a trip, which the loop (when it runs again)
//! latches as a fault on every finger, and the comms thread reports.
//!
//! The decision is a plain struct with `check()`: time comes in as an argument.

use std::sync::atomic::{AtomicU64, Ordering};

/// What the loop and its supervisor share.
#[derive(Debug, Default)]
pub struct Heartbeat {
    cycles: AtomicU64,
    trips: AtomicU64,
    /// CLOCK_MONOTONIC ns; 0: no K1 open.
    fill_deadline_ns: AtomicU64,
}

impl Heartbeat {
    /// The loop thread, once per cycle: the cycles begun (0 until the loop starts).
    pub fn beat(&self, cycles: u64) {
        self.cycles.store(cycles, Ordering::Relaxed);
    }

    pub fn cycles(&self) -> u64 {
        self.cycles.load(Ordering::Relaxed)
    }

    /// The loop thread, once per cycle: the time by which an open K1 fills its finger to the limit
    /// at the model's flow (`FillGuard::seconds_to_limit`; 0: no K1 open).
    pub fn set_fill_deadline(&self, deadline_ns: u64) {
        self.fill_deadline_ns.store(deadline_ns, Ordering::Relaxed);
    }

    pub fn fill_deadline_ns(&self) -> u64 {
        self.fill_deadline_ns.load(Ordering::Relaxed)
    }

    /// The supervisor, at a stall.
    pub fn trip(&self) {
        self.trips.fetch_add(1, Ordering::Relaxed);
    }

    /// How many stalls have tripped since start.
    pub fn trips(&self) -> u64 {
        self.trips.load(Ordering::Relaxed)
    }
}

/// The supervisor's view of one loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StallWatch {
    stall_ns: u64,
    last_cycles: Option<u64>,
    last_advance_ns: u64,
    tripped: bool,
}

/// What a check found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// The loop cycled since the last check (or within `stall_ns`).
    Cycling,
    /// The loop has not cycled for `stall_ns`, or since its fill deadline passed: act now
    /// (reported once per stall).
    Stalled,
    /// Still stalled, already acted on.
    StillStalled,
}

impl StallWatch {
    /// A loop that stalls when it does not cycle for `stall_ns`.
    pub fn new(stall_ns: u64) -> Self {
        Self { stall_ns, last_cycles: None, last_advance_ns: 0, tripped: false }
    }

    /// A check at `now_ns` that found the loop at `cycles` (0: not started yet, which is no stall)
    /// and its fill deadline (0: none). A loop that cycled since the last check has not stalled.
    pub fn check(&mut self, now_ns: u64, cycles: u64, fill_deadline_ns: u64) -> Check {
        if cycles == 0 {
            return Check::Cycling;
        }
        if self.last_cycles != Some(cycles) {
            self.last_cycles = Some(cycles);
            self.last_advance_ns = now_ns;
            self.tripped = false;
            return Check::Cycling;
        }
        let filling_past = fill_deadline_ns != 0 && now_ns >= fill_deadline_ns;
        if now_ns.saturating_sub(self.last_advance_ns) < self.stall_ns && !filling_past {
            return Check::Cycling;
        }
        if std::mem::replace(&mut self.tripped, true) { Check::StillStalled } else { Check::Stalled }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_loop_that_stops_cycling_trips_once_per_stall() {
        let mut watch = StallWatch::new(50 * MS);
        let mut cycles = 1;
        // Checks every 10 ms with jitter of up to 4 ms; the loop advances until 200 ms.
        let mut verdicts = Vec::new();
        for k in 0..60u64 {
            let now = k * 10 * MS + (k * 7919 % 5) * MS;
            if now < 200 * MS {
                cycles += 37;
            }
            verdicts.push((now, watch.check(now, cycles, 0)));
        }
        let stalled: Vec<u64> = verdicts.iter().filter(|(_, v)| *v == Check::Stalled).map(|(t, _)| *t).collect();
        assert_eq!(stalled.len(), 1, "{verdicts:?}");
        let last_advance = verdicts.iter().filter(|(t, _)| *t < 200 * MS).map(|(t, _)| *t).max().unwrap();
        assert!(stalled[0] >= last_advance + 50 * MS && stalled[0] < last_advance + 50 * MS + 15 * MS, "{stalled:?}");
        assert!(verdicts.iter().filter(|(t, _)| *t > stalled[0]).all(|(_, v)| *v == Check::StillStalled));
    }

    #[test]
    fn a_loop_that_cycles_again_can_trip_again_and_slow_checks_do_not_trip_it() {
        let mut watch = StallWatch::new(50 * MS);
        assert_eq!(watch.check(0, 0, 0), Check::Cycling);
        assert_eq!(watch.check(500 * MS, 0, 0), Check::Cycling, "a loop that has not started has not stalled");
        assert_eq!(watch.check(0, 1, 0), Check::Cycling);
        assert_eq!(watch.check(60 * MS, 1, 0), Check::Stalled);
        assert_eq!(watch.check(70 * MS, 2, 0), Check::Cycling);
        assert_eq!(watch.check(130 * MS, 2, 0), Check::Stalled);
        // A supervisor that itself ran late sees a loop that advanced: no trip.
        assert_eq!(watch.check(900 * MS, 3, 0), Check::Cycling);
    }

    #[test]
    fn a_loop_stalled_with_k1_open_trips_at_its_fill_deadline() {
        let mut watch = StallWatch::new(100 * MS);
        let deadline = 12 * MS;
        assert_eq!(watch.check(0, 1, deadline), Check::Cycling);
        assert_eq!(watch.check(11 * MS, 1, deadline), Check::Cycling, "before the deadline");
        assert_eq!(watch.check(12 * MS, 1, deadline), Check::Stalled, "long before the stall time");
        assert_eq!(watch.check(13 * MS, 1, deadline), Check::StillStalled);
        // A loop that cycles is its own guard: a deadline it has passed while cycling is no stall.
        assert_eq!(watch.check(20 * MS, 2, deadline), Check::Cycling);
    }
}
