//! The housekeeping thread: it writes the daemon's log (tracing, to stderr) from reports that the
//! comms thread sends it, so that neither the loop nor the comms thread ever waits on a log write.

use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

use crate::rt::thread::LoopStats;

/// Something worth a line in the log.
#[derive(Debug, Clone)]
pub enum Report {
    /// The loop's statistics since start, periodically.
    Stats(LoopStats),
    /// A setpoint was refused.
    Refused { finger: String, client_id: u64, reason: String },
    /// A finger latched or cleared faults (the new flags).
    Faults { finger: String, flags: u32 },
    /// A finger's owner changed (0: none).
    Owner { finger: String, client_id: u64 },
    /// The comms thread did not run for this long: the process was stopped (SIGSTOP, a debugger)
    /// or starved, and the loop with it.
    Paused { ms: u64 },
}

/// Starts the housekeeping thread; it ends when every sender is dropped.
pub fn spawn() -> std::io::Result<(Sender<Report>, JoinHandle<()>)> {
    let (tx, rx) = channel();
    let handle = std::thread::Builder::new().name("fingerd-housekeeping".into()).spawn(move || write_log(&rx))?;
    Ok((tx, handle))
}

fn write_log(reports: &Receiver<Report>) {
    for report in reports {
        match report {
            Report::Stats(s) => tracing::info!(
                cycles = s.cycles,
                overruns = s.overruns,
                max_wake_latency_us = s.max_wake_latency_ns / 1000,
                max_execution_us = s.max_execution_ns / 1000,
                telemetry_dropped = s.telemetry_dropped,
                hardware_errors = s.hardware_errors,
                "loop"
            ),
            Report::Refused { finger, client_id, reason } => {
                tracing::info!(finger, client = format_args!("{client_id:#x}"), "setpoint refused: {reason}");
            }
            Report::Faults { finger, flags: 0 } => tracing::info!(finger, "faults cleared"),
            Report::Faults { finger, flags } => {
                let why = softfinger_shared::fault::describe(flags);
                tracing::warn!(
                    finger,
                    flags,
                    "fault latched ({why}): the finger is at its safe action until clear-fault"
                )
            }
            Report::Paused { ms } => tracing::warn!(
                ms,
                "the daemon did not run for {ms} ms (stopped, or starved of CPU): clients saw no status meanwhile"
            ),
            Report::Owner { finger, client_id: 0 } => tracing::info!(finger, "released: vented"),
            Report::Owner { finger, client_id } => {
                tracing::info!(finger, client = format_args!("{client_id:#x}"), "taken")
            }
        }
    }
}
