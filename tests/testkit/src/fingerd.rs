//! `fingerd run` as a process of its own, on an instance no other test uses, its log written to a
//! scratch file (a pipe nobody reads would fill and stall the daemon's log); and connecting to a
//! daemon with a deadline.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use softfinger_client::Hand;

/// An instance name no other test of any process uses: `t<pid>_<n>_<tag>`, cut to the 32 bytes
/// an instance may have.
pub fn unique_instance(tag: &str) -> String {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let mut name = format!("t{}_{}_{tag}", std::process::id(), NEXT.fetch_add(1, Ordering::Relaxed));
    name.truncate(32);
    name
}

/// Connects to the daemon of `instance`, trying again while it creates its services, until
/// `within` has passed; the last error then.
pub fn connect(instance: &str, within: Duration) -> Result<Hand, softfinger_client::ClientError> {
    let deadline = Instant::now() + within;
    loop {
        match Hand::connect(instance) {
            Ok(hand) => return Ok(hand),
            Err(e) if Instant::now() >= deadline => return Err(e),
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// A running `fingerd run`. Dropping it kills the daemon if it still runs.
pub struct Fingerd {
    pub child: Child,
    pub instance: String,
    log_path: PathBuf,
    _scratch: tempfile::TempDir,
}

impl Fingerd {
    /// Starts `fingerd` (the binary at `exe`) with `run --instance <a new instance>` and `args`.
    pub fn start(exe: &str, tag: &str, args: &[&str]) -> Self {
        Self::start_on(exe, unique_instance(tag), args)
    }

    /// The same on a given instance (a restart on the instance of a killed daemon).
    pub fn start_on(exe: &str, instance: String, args: &[&str]) -> Self {
        let scratch = crate::scratch();
        let log_path = scratch.path().join("fingerd.log");
        let log = std::fs::File::create(&log_path).expect("the daemon's log file");
        let child = Command::new(exe)
            .args(["run", "--instance", &instance])
            .args(args)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("{exe} does not start: {e}"));
        Self { child, instance, log_path, _scratch: scratch }
    }

    /// Wraps a daemon started otherwise (under `sh`, say), its stderr going to `log_path`.
    pub fn adopt(child: Child, instance: String, log_path: &Path, scratch: tempfile::TempDir) -> Self {
        Self { child, instance, log_path: log_path.to_owned(), _scratch: scratch }
    }

    /// Connects within 10 s, or fails the test with the daemon's log.
    pub fn connect(&self) -> Hand {
        connect(&self.instance, Duration::from_secs(10))
            .unwrap_or_else(|e| panic!("no daemon on {}: {e}\nfingerd's log:\n{}", self.instance, self.log()))
    }

    /// What the daemon has logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log_path).unwrap_or_default()
    }

    pub fn pid(&self) -> Pid {
        Pid::from_raw(self.child.id() as i32)
    }

    /// SIGTERM, then waits for the exit: its status, how long it took, and the log.
    pub fn terminate(&mut self) -> (ExitStatus, Duration, String) {
        let started = Instant::now();
        kill(self.pid(), Signal::SIGTERM).expect("SIGTERM to fingerd");
        let status = self.child.wait().expect("fingerd's exit");
        (status, started.elapsed(), self.log())
    }

    /// SIGKILL, and waits for it to be gone.
    pub fn kill(&mut self) {
        self.child.kill().expect("SIGKILL to fingerd");
        self.child.wait().expect("fingerd's exit");
    }
}

/// How long a dropped daemon is given to stop on SIGTERM before it is killed.
const STOP_PATIENCE: Duration = Duration::from_secs(5);

impl Drop for Fingerd {
    /// A test, failed or not, leaves neither its daemon running nor its instance's leftovers: the
    /// daemon is stopped (SIGTERM, then SIGKILL), and what dead processes of the instance left is
    /// removed (each is listed by every later node's creation: hundreds made the daemon's start
    /// take 6 s under the arm64 emulator).
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = kill(self.pid(), Signal::SIGTERM);
            let deadline = Instant::now() + STOP_PATIENCE;
            while matches!(self.child.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        if let Ok(config) = softfinger_shared::iceoryx_config(&self.instance) {
            softfinger_shared::remove_dead_nodes(&config);
        }
    }
}
