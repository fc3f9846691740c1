//! The loop's periodic schedule on absolute deadlines: how late each wake-up was, and overruns
//! handled by skipping whole periods, so that the loop keeps its phase instead of drifting.

/// What one cycle of the loop looked like.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CycleTiming {
    /// The deadline this cycle was scheduled for, ns.
    pub deadline_ns: u64,
    /// How late it woke, ns.
    pub wake_latency_ns: u64,
    /// How long its work took, ns.
    pub execution_ns: u64,
    /// Periods skipped after it because it ended past the next deadline.
    pub skipped_periods: u64,
}

/// A periodic schedule: cycle k is due at start + k·period, minus the periods skipped on overruns.
#[derive(Debug, Clone)]
pub struct PeriodicSchedule {
    period_ns: u64,
    next_deadline_ns: u64,
    cycles: u64,
    overruns: u64,
}

impl PeriodicSchedule {
    /// The first cycle is due at `start_ns`.
    pub fn new(start_ns: u64, period_ns: u64) -> Self {
        Self { period_ns: period_ns.max(1), next_deadline_ns: start_ns, cycles: 0, overruns: 0 }
    }

    /// When the next cycle is due, ns.
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_deadline_ns
    }

    /// Closes a cycle that woke at `woke_ns` and finished at `done_ns`, and moves the deadline on:
    /// one period, or as many whole periods as it takes to be ahead of `done_ns` again.
    pub fn complete(&mut self, woke_ns: u64, done_ns: u64) -> CycleTiming {
        let deadline = self.next_deadline_ns;
        let mut next = deadline + self.period_ns;
        let mut skipped = 0;
        if done_ns >= next {
            skipped = (done_ns - next) / self.period_ns + 1;
            next += skipped * self.period_ns;
        }
        self.next_deadline_ns = next;
        self.cycles += 1;
        self.overruns += skipped;
        CycleTiming {
            deadline_ns: deadline,
            wake_latency_ns: woke_ns.saturating_sub(deadline),
            execution_ns: done_ns.saturating_sub(woke_ns),
            skipped_periods: skipped,
        }
    }

    /// Cycles completed.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// Periods skipped on overruns, in all.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rt::clock::Clock;
    use std::cell::{Cell, RefCell};

    /// A clock that jumps to each deadline plus an injected lateness, and advances by an injected
    /// amount of work when told.
    pub(crate) struct FakeClock {
        pub now: Cell<u64>,
        pub lateness_ns: RefCell<Vec<u64>>,
    }

    impl Clock for FakeClock {
        fn now_ns(&self) -> u64 {
            self.now.get()
        }

        fn sleep_until_ns(&self, deadline_ns: u64) {
            let late = self.lateness_ns.borrow_mut().pop().unwrap_or(0);
            self.now.set(self.now.get().max(deadline_ns) + late);
        }
    }

    fn run(clock: &FakeClock, schedule: &mut PeriodicSchedule, work_ns: &[u64]) -> Vec<CycleTiming> {
        work_ns
            .iter()
            .map(|&work| {
                clock.sleep_until_ns(schedule.next_deadline_ns());
                let woke = clock.now_ns();
                clock.now.set(woke + work);
                schedule.complete(woke, clock.now_ns())
            })
            .collect()
    }

    #[test]
    fn deadlines_are_absolute_so_jitter_does_not_accumulate() {
        let clock =
            FakeClock { now: Cell::new(1_000), lateness_ns: RefCell::new(vec![30_000, 5_000, 90_000, 0, 12_000]) };
        let mut schedule = PeriodicSchedule::new(1_000, 200_000);
        let timings = run(&clock, &mut schedule, &[50_000; 5]);
        let deadlines: Vec<u64> = timings.iter().map(|t| t.deadline_ns).collect();
        assert_eq!(deadlines, [1_000, 201_000, 401_000, 601_000, 801_000]);
        let latencies: Vec<u64> = timings.iter().map(|t| t.wake_latency_ns).collect();
        assert_eq!(latencies, [12_000, 0, 90_000, 5_000, 30_000], "the lateness popped from the back");
        assert!(timings.iter().all(|t| t.execution_ns == 50_000 && t.skipped_periods == 0));
        assert_eq!(schedule.overruns(), 0);
    }

    #[test]
    fn an_overrun_skips_whole_periods_and_keeps_the_phase() {
        let clock = FakeClock { now: Cell::new(0), lateness_ns: RefCell::new(vec![]) };
        let mut schedule = PeriodicSchedule::new(0, 200_000);
        // The second cycle works 450 µs: it ends at 650 µs, past the deadlines at 400 and 600 µs.
        let timings = run(&clock, &mut schedule, &[10_000, 450_000, 10_000]);
        assert_eq!(timings[1].skipped_periods, 2);
        assert_eq!(timings[2].deadline_ns, 800_000);
        assert_eq!(schedule.overruns(), 2);
        assert_eq!(schedule.cycles(), 3);
    }

    #[test]
    fn a_late_wake_up_that_finishes_in_time_is_not_an_overrun() {
        let clock = FakeClock { now: Cell::new(0), lateness_ns: RefCell::new(vec![150_000]) };
        let mut schedule = PeriodicSchedule::new(0, 200_000);
        let timings = run(&clock, &mut schedule, &[40_000]);
        assert_eq!((timings[0].wake_latency_ns, timings[0].skipped_periods), (150_000, 0));
        assert_eq!(schedule.next_deadline_ns(), 200_000);
    }
}
