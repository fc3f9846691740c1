//! Whether the loop still cycles: the loop thread publishes its cycle count (one relaxed atomic
//! store per cycle, nothing else), and a supervising thread decides from it, with its own clock,
//! when the loop has stalled. A stall trips once: the supervisor then brings the valves to their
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
}

impl Heartbeat {
    /// The loop thread, once per cycle: the cycles begun (0 until the loop starts).
    pub fn beat(&self, cycles: u64) {
        self.cycles.store(cycles, Ordering::Relaxed);
    }

    pub fn cycles(&self) -> u64 {
        self.cycles.load(Ordering::Relaxed)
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
    /// The loop has not cycled for `stall_ns`: act now (reported once per stall).
    Stalled,
    /// Still stalled, already acted on.
    StillStalled,
}

impl StallWatch {
    /// A loop that stalls when it does not cycle for `stall_ns`.
    pub fn new(stall_ns: u64) -> Self {
        Self { stall_ns, last_cycles: None, last_advance_ns: 0, tripped: false }
    }

    /// A check at `now_ns` that found the loop at `cycles` (0: not started yet, which is no stall).
    pub fn check(&mut self, now_ns: u64, cycles: u64) -> Check {
        if cycles == 0 {
            return Check::Cycling;
        }
        if self.last_cycles != Some(cycles) {
            self.last_cycles = Some(cycles);
            self.last_advance_ns = now_ns;
            self.tripped = false;
            return Check::Cycling;
        }
        if now_ns.saturating_sub(self.last_advance_ns) < self.stall_ns {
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
            verdicts.push((now, watch.check(now, cycles)));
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
        assert_eq!(watch.check(0, 0), Check::Cycling);
        assert_eq!(watch.check(500 * MS, 0), Check::Cycling, "a loop that has not started has not stalled");
        assert_eq!(watch.check(0, 1), Check::Cycling);
        assert_eq!(watch.check(60 * MS, 1), Check::Stalled);
        assert_eq!(watch.check(70 * MS, 2), Check::Cycling);
        assert_eq!(watch.check(130 * MS, 2), Check::Stalled);
        // A supervisor that itself ran late sees a loop that advanced: no trip.
        assert_eq!(watch.check(900 * MS, 3), Check::Cycling);
    }
}
