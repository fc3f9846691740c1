//! The supervisor thread: watches the loop's heartbeat, and when the loop stops cycling for
//! `loop.stall_ms` brings the valves to their shutdown values from its own thread (the backend's
//! emergency stop), counts a trip (the loop latches it on every finger, the comms thread reports
//! it) and logs it. Under systemd (`Type=notify`, `WatchdogSec=`) it pings the watchdog only while
//! the loop cycles, so that a hung daemon is killed and restarted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::interface::EmergencyStop;
use crate::rt::clock::{Clock, MonotonicClock};
use crate::rt::stall_watch::{Check, Heartbeat, StallWatch};

/// Watches one loop until `stop` is raised.
pub struct Supervisor {
    pub heartbeat: Arc<Heartbeat>,
    pub emergency: Arc<dyn EmergencyStop>,
    pub stall: Duration,
    pub stop: Arc<AtomicBool>,
}

impl Supervisor {
    /// Starts the thread.
    pub fn spawn(self) -> std::io::Result<std::thread::JoinHandle<()>> {
        std::thread::Builder::new().name("fingerd-supervisor".into()).spawn(move || self.watch())
    }

    fn watch(self) {
        let clock = MonotonicClock;
        let mut watch = StallWatch::new(self.stall.as_nanos() as u64);
        let mut watchdog_usec = 0;
        let watchdog = sd_notify::watchdog_enabled(false, &mut watchdog_usec);
        // Checks at a quarter of the stall time, and at least twice per watchdog interval.
        let mut interval = self.stall / 4;
        if watchdog {
            interval = interval.min(Duration::from_micros(watchdog_usec / 2));
        }
        let interval = interval.max(Duration::from_millis(1));
        loop {
            std::thread::sleep(interval);
            // A loop told to stop stops cycling on purpose.
            if self.stop.load(Ordering::Relaxed) {
                break;
            }
            match watch.check(clock.now_ns(), self.heartbeat.cycles()) {
                Check::Cycling => {
                    if watchdog {
                        let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Watchdog]);
                    }
                }
                Check::Stalled => {
                    self.emergency.stop_valves();
                    self.heartbeat.trip();
                    tracing::error!(
                        "the loop has not cycled for {} ms (at cycle {}): valves set to their shutdown values; \
                         every finger is faulted (loop stalled) until cleared",
                        self.stall.as_millis(),
                        self.heartbeat.cycles()
                    );
                }
                Check::StillStalled => {}
            }
        }
    }
}

/// Tells systemd (when it started the daemon with `Type=notify`) that the daemon serves.
pub fn notify_ready() {
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Ready]);
}

/// Tells systemd that the daemon is stopping.
pub fn notify_stopping() {
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Stopping]);
}
