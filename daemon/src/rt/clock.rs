//! Time for the loop, behind a trait so that tests inject it: CLOCK_MONOTONIC and an absolute
//! clock_nanosleep in the daemon, a fake clock with injected jitter in tests.

use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};

/// A monotonic clock the loop can sleep on.
pub trait Clock {
    /// Now, ns since an arbitrary epoch.
    fn now_ns(&self) -> u64;
    /// Sleeps until `deadline_ns` (returns at once if it has passed).
    fn sleep_until_ns(&self, deadline_ns: u64);
}

/// CLOCK_MONOTONIC, the clock that iceoryx2 clients also stamp setpoints with.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        // CLOCK_MONOTONIC cannot fail on Linux; a zero keeps the loop going if it ever did.
        clock_gettime(ClockId::CLOCK_MONOTONIC).map_or(0, |t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        let deadline = TimeSpec::new((deadline_ns / 1_000_000_000) as _, (deadline_ns % 1_000_000_000) as _);
        // EINTR (a signal) only wakes the loop early; it checks the time itself.
        let _ = clock_nanosleep(ClockId::CLOCK_MONOTONIC, ClockNanosleepFlags::TIMER_ABSTIME, &deadline);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_monotonic_clock_advances_and_sleeps_until_a_deadline() {
        let clock = MonotonicClock;
        let start = clock.now_ns();
        clock.sleep_until_ns(start + 2_000_000);
        assert!(clock.now_ns() >= start + 2_000_000);
        let before = clock.now_ns();
        clock.sleep_until_ns(before - 1);
        assert!(clock.now_ns() >= before);
    }
}
