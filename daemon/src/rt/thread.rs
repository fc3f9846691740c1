//! The loop thread: SCHED_FIFO at the configured priority, memory locked and the stack pre-faulted,
//! optionally pinned to a CPU, woken on absolute deadlines. What it cannot get it reports once, at
//! start, with the errno text; it never logs while it runs. Loop statistics go out through a triple
//! buffer; a stop flag ends it, venting every finger.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use softfinger_shared::LoopTiming;
use triple_buffer::{Input, Output, triple_buffer};

use crate::interface::Backend;
use crate::rt::clock::Clock;
use crate::rt::hand_loop::HandLoop;
use crate::rt::schedule::PeriodicSchedule;
use crate::rt::truth::Truth;

/// How the loop thread asks for real time.
#[derive(Debug, Clone, PartialEq)]
pub struct RealTimeSettings {
    /// SCHED_FIFO priority, 1–99.
    pub priority: u8,
    /// A CPU to pin the thread to.
    pub cpu: Option<usize>,
    /// Lock all memory (mlockall) and pre-fault the stack.
    pub lock_memory: bool,
}

/// What the loop thread got of what it asked for: None, or why not.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RealTimeReport {
    pub fifo_refused: Option<String>,
    pub mlock_refused: Option<String>,
    pub affinity_refused: Option<String>,
}

impl RealTimeReport {
    /// Whether SCHED_FIFO and locked memory were both granted.
    pub fn real_time(&self) -> bool {
        self.fifo_refused.is_none() && self.mlock_refused.is_none()
    }
}

/// Loop statistics since start.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopStats {
    pub cycles: u64,
    pub overruns: u64,
    pub last: LoopTiming,
    pub max_wake_latency_ns: u64,
    pub max_execution_ns: u64,
    pub telemetry_dropped: u64,
    /// Cycles whose valve or sensor access failed.
    pub hardware_errors: u64,
}

/// Applies the real-time settings to the calling thread.
pub fn make_real_time(settings: &RealTimeSettings) -> RealTimeReport {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy, set_thread_priority_and_policy,
        thread_native_id,
    };
    let mut report = RealTimeReport::default();
    if settings.lock_memory {
        use nix::sys::mman::{MlockAllFlags, mlockall};
        if let Err(e) = mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
            report.mlock_refused = Some(format!("mlockall: {}", e.desc()));
        }
        prefault_stack();
    }
    let priority =
        ThreadPriority::Crossplatform(settings.priority.clamp(1, 99).try_into().expect("1..=99 is a valid priority"));
    let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    if let Err(e) = set_thread_priority_and_policy(thread_native_id(), priority, policy) {
        report.fifo_refused = Some(format!("SCHED_FIFO priority {}: {e}", settings.priority));
    }
    if let Some(cpu) = settings.cpu {
        let mut set = nix::sched::CpuSet::new();
        let pinned = set.set(cpu).and_then(|()| nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set));
        if let Err(e) = pinned {
            report.affinity_refused = Some(format!("CPU {cpu}: {}", e.desc()));
        }
    }
    report
}

/// Touches 256 KiB of stack so that its pages are mapped (and locked) before the loop starts.
fn prefault_stack() {
    let mut page = [0u8; 256 * 1024];
    std::hint::black_box(&mut page);
}

/// The statistics' reading end, for the comms thread.
pub type StatsOutput = Output<LoopStats>;

/// Runs `hand` on `clock` every `period_ns` until `stop` is raised, then vents every finger.
pub fn run_loop<B: Backend + Truth, C: Clock>(
    mut hand: HandLoop<B>,
    clock: &C,
    period_ns: u64,
    stop: &AtomicBool,
    stats_out: &mut Input<LoopStats>,
) -> HandLoop<B> {
    let mut schedule = PeriodicSchedule::new(clock.now_ns() + period_ns, period_ns);
    let mut stats = LoopStats::default();
    let mut previous_start = schedule.next_deadline_ns().saturating_sub(period_ns);
    while !stop.load(Ordering::Relaxed) {
        clock.sleep_until_ns(schedule.next_deadline_ns());
        let woke = clock.now_ns();
        let elapsed_s = woke.saturating_sub(previous_start) as f64 * 1e-9;
        previous_start = woke;
        hand.cycle(woke, elapsed_s, stats.last);
        let timing = schedule.complete(woke, clock.now_ns());
        stats.cycles = schedule.cycles();
        stats.overruns = schedule.overruns();
        stats.last = LoopTiming {
            period_ns: (elapsed_s * 1e9) as u64,
            wake_latency_ns: timing.wake_latency_ns,
            execution_ns: timing.execution_ns,
            overruns: schedule.overruns(),
        };
        stats.max_wake_latency_ns = stats.max_wake_latency_ns.max(timing.wake_latency_ns);
        stats.max_execution_ns = stats.max_execution_ns.max(timing.execution_ns);
        stats.telemetry_dropped = hand.dropped();
        stats.hardware_errors = hand.hardware_errors();
        stats_out.write(stats);
    }
    hand.vent_all();
    hand
}

/// A stop flag and a statistics buffer for a loop thread.
pub fn loop_channels() -> (Arc<AtomicBool>, Input<LoopStats>, StatsOutput) {
    let (input, output) = triple_buffer(&LoopStats::default());
    (Arc::new(AtomicBool::new(false)), input, output)
}
