//! What both recorders (`record` to CSV and to MCAP) share: when a recording ends — its duration,
//! SIGINT or SIGTERM, or a daemon that restarted or went — and how many samples it missed.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use signal_hook::consts::{SIGINT, SIGTERM};
use softfinger_client::{ClientError, Hand};

/// Why a recording ended.
pub enum Ending {
    /// Its duration passed.
    Done,
    /// SIGINT or SIGTERM asked it to stop: the file is closed as at the end of its duration.
    Signal(&'static str),
    /// The daemon restarted or went: nothing after this belongs to the recording.
    Daemon(ClientError),
}

impl Ending {
    /// What the summary line adds after what was written: why the recording ended before its time.
    pub fn describe(&self, recorded_s: f64, duration_s: f64) -> String {
        match self {
            Self::Done => String::new(),
            Self::Signal(name) => format!("; stopped by {name} after {recorded_s:.1} s of {duration_s} s"),
            Self::Daemon(_) => format!("; ended after {recorded_s:.1} s of {duration_s} s, fingerd stopped serving"),
        }
    }

    /// The end of a recording at a sample of another run of `hand`'s daemon.
    pub fn restarted(hand: &Hand) -> Self {
        Self::Daemon(ClientError::DaemonRestarted { instance: hand.instance().to_owned() })
    }

    /// Its name in an MCAP recording's summary (`ended`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Done => "duration",
            Self::Signal(name) => name,
            Self::Daemon(ClientError::DaemonRestarted { .. }) => "daemon restarted",
            Self::Daemon(ClientError::NotResponding { .. }) => "daemon not responding",
            Self::Daemon(_) => "daemon gone",
        }
    }

    /// The recorder's result once its file is closed: a signal ends it as well as its duration.
    pub fn into_result(self) -> Result<(), ClientError> {
        match self {
            Self::Done | Self::Signal(_) => Ok(()),
            Self::Daemon(e) => Err(e),
        }
    }
}

/// When a recording ends: its deadline, the signals that stop it, the daemon's life.
pub struct Watch {
    started: Instant,
    deadline: Instant,
    /// The number of the signal that came (0: none).
    signal: Arc<AtomicUsize>,
}

impl Watch {
    /// Starts the clock of a recording of `duration_s` and takes SIGINT and SIGTERM over.
    pub fn start(duration_s: f64) -> Result<Self, ClientError> {
        let signal = Arc::new(AtomicUsize::new(0));
        for number in [SIGINT, SIGTERM] {
            signal_hook::flag::register_usize(number, Arc::clone(&signal), number as usize)
                .map_err(|e| ClientError::Io { path: "the SIGINT and SIGTERM handlers".into(), source: Box::new(e) })?;
        }
        let started = Instant::now();
        Ok(Self { started, deadline: started + Duration::from_secs_f64(duration_s), signal })
    }

    /// Why the recording ends now, if it does.
    pub fn ending(&self, hand: &Hand) -> Option<Ending> {
        match self.signal.load(Ordering::Relaxed) {
            0 => {}
            number if number == SIGINT as usize => return Some(Ending::Signal("SIGINT")),
            _ => return Some(Ending::Signal("SIGTERM")),
        }
        if let Err(e) = hand.check_daemon() {
            return Some(Ending::Daemon(e));
        }
        self.past_deadline().then_some(Ending::Done)
    }

    pub fn past_deadline(&self) -> bool {
        Instant::now() >= self.deadline
    }

    /// Time left until the deadline.
    pub fn left(&self) -> Duration {
        self.deadline.saturating_duration_since(Instant::now())
    }

    /// Seconds since the recording started.
    pub fn elapsed_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}

/// A pause between two samples longer than this, beyond the time of the cycles between them, is a
/// hole in the recording (a loop stalled, a daemon stopped); the daemon's default stall limit. The
/// late wake-ups of a loaded host, a period or a few, count in the status's overruns instead.
const HOLE_NS: f64 = 100e6;

/// The telemetry samples received and those missed: the gaps in their cycle numbers (samples come
/// every `decimation` cycles: the smallest gap seen), and the holes in their times (a loop that
/// stalled counted no cycles, and the recording misses that time all the same).
pub struct SampleCount {
    period_ns: f64,
    pub received: u64,
    /// The first sample's cycle.
    first: Option<u64>,
    /// The last sample's cycle and time, ns.
    last: (u64, u64),
    stride: Option<u64>,
    hole_ns: f64,
}

impl SampleCount {
    /// Counts the samples of a loop that runs at `rate_hz`.
    pub fn new(rate_hz: f64) -> Self {
        Self { period_ns: 1e9 / rate_hz, received: 0, first: None, last: (0, 0), stride: None, hole_ns: 0.0 }
    }

    /// Counts a sample in; false, and not counted, if it cannot come from the run counted so far:
    /// a cycle not after the last (a daemon that started again counts from 0).
    pub fn saw(&mut self, cycle: u64, t_ns: u64) -> bool {
        if self.first.is_some() {
            if cycle <= self.last.0 {
                return false;
            }
            let gap = cycle - self.last.0;
            self.stride = Some(self.stride.map_or(gap, |s| s.min(gap)));
            let pause_ns = t_ns.saturating_sub(self.last.1) as f64 - gap as f64 * self.period_ns;
            if pause_ns > HOLE_NS {
                self.hole_ns += pause_ns;
            }
        }
        self.first.get_or_insert(cycle);
        self.last = (cycle, t_ns);
        self.received += 1;
        true
    }

    /// The samples missing between the first and the last received.
    pub fn lost(&self) -> u64 {
        let (Some(first), Some(stride)) = (self.first, self.stride) else { return 0 };
        let by_cycles = ((self.last.0 - first) / stride + 1).saturating_sub(self.received);
        by_cycles + (self.hole_ns / (stride as f64 * self.period_ns)).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples every 10 cycles of a 1 kHz loop, at the times the cycles say.
    fn count(samples: &[(u64, u64)]) -> SampleCount {
        let mut count = SampleCount::new(1000.0);
        for &(cycle, t_ms) in samples {
            assert!(count.saw(cycle, t_ms * 1_000_000));
        }
        count
    }

    #[test]
    fn samples_missing_from_the_cycles_are_lost() {
        assert_eq!(count(&[(0, 0), (10, 10), (20, 20), (30, 30)]).lost(), 0);
        assert_eq!(count(&[(0, 0), (10, 10), (40, 40), (50, 50)]).lost(), 2);
    }

    #[test]
    fn a_hole_in_time_is_lost_though_the_cycles_run_on() {
        // The loop stalled 190 ms between cycles 20 and 30: nineteen samples' time with none made.
        assert_eq!(count(&[(0, 0), (10, 10), (20, 20), (30, 220), (40, 230)]).lost(), 19);
        // Late by a few periods: the status counts those as overruns.
        assert_eq!(count(&[(0, 0), (10, 10), (20, 20), (30, 65), (40, 75)]).lost(), 0);
    }

    #[test]
    fn a_cycle_not_after_the_last_is_another_run() {
        let mut count = count(&[(18170, 0), (18180, 10)]);
        assert!(!count.saw(0, 2_800_000_000), "a daemon that started again counts from 0");
        assert!(!count.saw(18180, 20_000_000), "a cycle seen already");
        assert_eq!((count.received, count.lost()), (2, 0));
    }
}
