//! The gate of a live `fingerd run` (`softfinger_shared::gate`), spoken frame by frame by this
//! process: a connection gets the status at once, its setpoints' verdicts, the telemetry it asks
//! for and the configuration; each connection is a client of its own, so that one cannot release
//! a finger another holds; the watch socket refuses commands (but root's); at SIGTERM every
//! connection is told and the sockets go. The users and groups of the access model are
//! tests/access/run.sh's (they need root to make users).

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use softfinger_shared::gate::{self, Access, Decoder, closed, kind};
use softfinger_shared::{FingerName, PROTOCOL_VERSION, Setpoint, SetpointReply, Status, event, refusal, setpoint_kind};
use softfinger_testkit::{Fingerd, scratch, unique_instance};

const FINGERD: &str = env!("CARGO_BIN_EXE_fingerd");
const PATIENCE: Duration = Duration::from_secs(10);

/// A gate connection, as a client of another user would have it.
struct Link {
    stream: UnixStream,
    decoder: Decoder,
}

impl Link {
    fn open(dir: &Path, instance: &str, access: Access) -> Self {
        let path = gate::socket_path(dir, instance, access);
        let deadline = Instant::now() + PATIENCE;
        loop {
            match UnixStream::connect(&path) {
                Ok(stream) => return Self { stream, decoder: Decoder::default() },
                Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
                Err(e) => panic!("{} takes no connection: {e}", path.display()),
            }
        }
    }

    fn send(&mut self, frame: u32, payload: &[u8]) {
        let mut bytes = Vec::new();
        gate::encode(frame, payload, &mut bytes);
        self.stream.write_all(&bytes).expect("the gate takes the frame");
    }

    /// The next frame of `wanted` kind (others are passed over), within `PATIENCE`.
    fn next(&mut self, wanted: u32) -> Vec<u8> {
        let deadline = Instant::now() + PATIENCE;
        let mut buffer = [0u8; 65536];
        loop {
            while let Some((frame, payload)) = self.decoder.next_frame().expect("frames of the gate") {
                if frame == wanted {
                    return payload;
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            assert!(!left.is_zero(), "no frame of kind {wanted} within {PATIENCE:?}");
            self.stream.set_read_timeout(Some(left)).unwrap();
            match self.stream.read(&mut buffer) {
                Ok(0) => panic!("the gate closed before a frame of kind {wanted}"),
                Ok(n) => self.decoder.push(&buffer[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) => panic!("reading the gate: {e}"),
            }
        }
    }

    fn status(&mut self) -> Status {
        gate::read(&self.next(kind::STATUS)).expect("a status payload")
    }

    fn command(&mut self, setpoint: &Setpoint) -> SetpointReply {
        self.send(kind::SETPOINT, gate::bytes_of(setpoint));
        loop {
            let reply: SetpointReply = gate::read(&self.next(kind::REPLY)).expect("a reply payload");
            if reply.sequence == setpoint.sequence {
                return reply;
            }
        }
    }
}

fn setpoint(kind: u8, angle_deg: f64, priority: u8, sequence: u64, epoch: u32) -> Setpoint {
    Setpoint {
        version: PROTOCOL_VERSION,
        kind,
        priority,
        lease_ms: 0,
        finger: FingerName::new("index").unwrap(),
        client_id: 0x5eed,
        sequence,
        timestamp_ns: softfinger_client::monotonic_ns(),
        angle_deg,
        pressure_kpa: 0.0,
        epoch,
        _reserved: 0,
    }
}

/// A daemon whose gate is in a folder of the test's own.
fn daemon_with_gate(dir: &Path) -> Fingerd {
    let instance = unique_instance("gate");
    let logs = scratch();
    let log_path = logs.path().join("fingerd.log");
    let child = Command::new(FINGERD)
        .args(["run", "--instance", &instance])
        .env(gate::SOCKET_DIR_ENV, dir)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log_path).unwrap())
        .spawn()
        .expect("fingerd starts");
    Fingerd::adopt(child, instance, &log_path, logs)
}

#[test]
fn the_gate_serves_each_connection_as_a_client_of_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = daemon_with_gate(dir.path());
    let instance = daemon.instance.clone();
    let mut holder = Link::open(dir.path(), &instance, Access::Command);
    let epoch = holder.status().epoch;
    let held = holder.command(&setpoint(setpoint_kind::ANGLE, 30.0, 200, 1, epoch));
    assert_eq!((held.accepted, held.reason_text()), (1, ""), "a command connection commands");

    // Another connection with the same client id and a later sequence is another client.
    let mut other = Link::open(dir.path(), &instance, Access::Command);
    let release = other.command(&setpoint(setpoint_kind::RELEASE, 0.0, 255, 2, epoch));
    assert_eq!(release.accepted, 1, "a release is accepted; it frees only its own client's finger");
    let lower = other.command(&setpoint(setpoint_kind::ANGLE, 10.0, 100, 3, epoch));
    assert_eq!(lower.reason_code, refusal::LOWER_PRIORITY, "{}", lower.reason_text());
    let status = loop {
        let status = other.status();
        if status.cycles > 0 {
            break status;
        }
    };
    assert_eq!(status.finger[1].owner_priority, 200, "the holder still holds index");

    holder.send(kind::WATCH_TELEMETRY, &[]);
    let sample: softfinger_shared::Telemetry = gate::read(&holder.next(kind::TELEMETRY)).expect("telemetry");
    assert_eq!(sample.finger_count, 5);
    holder.send(kind::CONFIG_REQUEST, &[]);
    let config = String::from_utf8(holder.next(kind::CONFIG)).unwrap();
    assert!(config.contains("[loop]"), "the configuration in effect:\n{config}");

    let mut watcher = Link::open(dir.path(), &instance, Access::Watch);
    let watched = watcher.command(&setpoint(setpoint_kind::VENT, 0.0, 255, 1, epoch));
    if nix::unistd::geteuid().is_root() {
        assert_eq!(watched.accepted, 1, "root's commands pass the watch socket");
    } else {
        assert_eq!((watched.accepted, watched.reason_code), (0, refusal::WATCH_ONLY), "{}", watched.reason_text());
    }

    let (status, _, log) = daemon.terminate();
    assert!(status.success(), "{log}");
    while gate::read::<u64>(&holder.next(kind::EVENT)) != Some(event::SHUTDOWN as u64) {}
    assert_eq!(holder.next(kind::CLOSED)[0], closed::SHUTDOWN, "the last frame says why");
    for access in [Access::Command, Access::Watch] {
        assert!(!gate::socket_path(dir.path(), &instance, access).exists(), "the daemon removes its sockets\n{log}");
    }
}

#[test]
fn a_client_that_breaks_the_protocol_is_told_and_closed_and_others_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let daemon = daemon_with_gate(dir.path());
    let mut broken = Link::open(dir.path(), &daemon.instance, Access::Command);
    let mut good = Link::open(dir.path(), &daemon.instance, Access::Watch);
    broken.send(kind::SETPOINT, &[0; 5]);
    let closing = broken.next(kind::CLOSED);
    assert_eq!(closing[0], closed::PROTOCOL);
    let why = String::from_utf8_lossy(&closing[1..]).into_owned();
    assert!(why.contains("a setpoint frame of 5 bytes"), "{why}");
    let first = good.status().cycles;
    assert!(good.status().cycles > first, "the other connection is still served");
}
