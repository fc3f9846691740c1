//! The supervisor thread: watches the loop's heartbeat, and when the loop stops cycling for
//! `loop.stall_ms`, or while a K1 is open past the time its finger takes to reach the pressure
//! limit at the model's fill, brings the valves to their shutdown values from its own thread (the
//! backend's emergency stop), counts a trip (the loop latches it on every finger, the comms thread
//! reports it) and logs it. Under systemd (`Type=notify`, `WatchdogSec=`) it says the daemon is ready as
//! it starts, then pings the watchdog only while the loop cycles, so that a hung daemon is killed
//! and restarted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::interface::EmergencyStop;
use crate::rt::clock::{Clock, MonotonicClock};
use crate::rt::stall_watch::{Check, Heartbeat, StallWatch};

/// How often the supervisor checks the heartbeat.
const CHECK_INTERVAL: Duration = Duration::from_millis(1);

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
        // The daemon serves once its supervisor watches: READY=1 first, from this thread, so that
        // no watchdog ping comes before it.
        notify_ready();
        // The watchdog is pinged twice per interval while the loop cycles.
        let ping_ns = watchdog_usec.saturating_mul(1000) / 2;
        let mut pinged_ns = 0;
        loop {
            // Far more often than the stall time needs: a K1 may open any time, and its fill
            // deadline is short near the limit.
            std::thread::sleep(CHECK_INTERVAL);
            // A loop told to stop stops cycling on purpose.
            if self.stop.load(Ordering::Relaxed) {
                break;
            }
            let now_ns = clock.now_ns();
            match watch.check(now_ns, self.heartbeat.cycles(), self.heartbeat.fill_deadline_ns()) {
                Check::Cycling => {
                    if watchdog && now_ns.saturating_sub(pinged_ns) >= ping_ns {
                        let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Watchdog]);
                        pinged_ns = now_ns;
                    }
                }
                Check::Stalled => {
                    self.emergency.stop_valves();
                    self.heartbeat.trip();
                    tracing::error!(
                        "the loop has not cycled for {} ms, or with a K1 open past its fill deadline (at cycle {}): \
                         valves set to their shutdown values; every finger is faulted (loop stalled) until cleared",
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
fn notify_ready() {
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Ready]);
}

/// Tells systemd that the daemon is stopping.
pub fn notify_stopping() {
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Stopping]);
}
