//! `fingerd run` on the simulated hand, through real iceoryx2 shared memory, each test under an
//! instance of its own: a setpoint reaches its angle, bad setpoints are refused while the daemon
//! runs on, and SIGTERM vents the hand and exits 0.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use softfinger_client::{ClientError, Hand, setpoint_kind};
use softfinger_shared::{mode, refusal};

struct Daemon {
    child: Child,
    instance: String,
}

impl Daemon {
    fn start(tag: &str) -> Self {
        let instance = format!("t{}_{tag}", std::process::id());
        let child = Command::new(env!("CARGO_BIN_EXE_fingerd"))
            .args(["run", "--instance", &instance])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("fingerd starts");
        Self { child, instance }
    }

    /// Connects, retrying while the daemon creates its services.
    fn connect(&self) -> Hand {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match Hand::connect(&self.instance) {
                Ok(hand) => return hand,
                Err(e) if Instant::now() > deadline => panic!("no daemon on {}: {e}", self.instance),
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }

    fn terminate(&mut self) -> (std::process::ExitStatus, Duration, String) {
        let started = Instant::now();
        kill(Pid::from_raw(self.child.id() as i32), Signal::SIGTERM).unwrap();
        let status = self.child.wait().unwrap();
        let mut log = String::new();
        std::io::Read::read_to_string(self.child.stderr.as_mut().unwrap(), &mut log).unwrap();
        (status, started.elapsed(), log)
    }
}

impl Drop for Daemon {
    /// A failed test must not leave its daemon running.
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn refusal_code(result: Result<(), ClientError>) -> u8 {
    match result {
        Err(ClientError::Refused { code, .. }) => code,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[test]
fn a_setpoint_reaches_its_angle_bad_ones_are_refused_and_sigterm_vents() {
    let mut daemon = Daemon::start("reach");
    let mut hand = daemon.connect();
    let telemetry = hand.telemetry().unwrap();
    hand.command("index", setpoint_kind::ANGLE, 30.0, 1, 0).expect("a valid setpoint is accepted");

    assert_eq!(refusal_code(hand.command("index", setpoint_kind::ANGLE, f64::NAN, 1, 0)), refusal::NOT_A_NUMBER);
    assert_eq!(refusal_code(hand.command("index", setpoint_kind::ANGLE, f64::INFINITY, 1, 0)), refusal::NOT_A_NUMBER);
    assert_eq!(refusal_code(hand.command("index", setpoint_kind::ANGLE, 95.0, 1, 0)), refusal::OUT_OF_LIMITS);
    assert_eq!(refusal_code(hand.command("pinky", setpoint_kind::ANGLE, 10.0, 1, 0)), refusal::UNKNOWN_FINGER);

    // The finger gets there and holds (the telemetry's estimate; the simulated truth is in the CSV tests).
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut held = 0;
    while held < 500 {
        assert!(Instant::now() < deadline, "index never held 30°");
        while let Some(sample) = telemetry.receive().unwrap() {
            let index = &sample.finger[1];
            held = if index.mode == mode::TRACKING && (index.theta_est_deg - 30.0).abs() < 0.5 { held + 1 } else { 0 };
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let status = hand.status(Duration::from_secs(2)).unwrap();
    assert_eq!(status.finger[1].owner_client_id, hand.client_id());
    assert!(status.finger[1].setpoints_refused >= 3);
    assert_eq!(status.finger[0].mode, mode::VENTED, "the other fingers stay vented");

    let (exit, took, log) = daemon.terminate();
    eprintln!("SIGTERM to exit: {took:?}");
    assert!(exit.success(), "fingerd exited {exit:?}: {log}");
    assert!(log.contains("every finger vented"), "{log}");
}
