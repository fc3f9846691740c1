//! The gate: how a process of another user reaches a daemon. The daemon's iceoryx2 files are its
//! user's alone, so it also listens on two Unix stream sockets, `<dir>/<instance>.command` and
//! `<dir>/<instance>.watch`, whose files' groups (`COMMAND_GROUP`, `WATCH_GROUP`, mode 0660) say
//! who may connect: the kernel refuses everyone else. A connection to the command socket commands
//! and watches; one to the watch socket only watches (its commands are refused with
//! `refusal::WATCH_ONLY`), but root's. Each connection is one client: the ownership and sequences
//! of its commands are the connection's. `docs/access.md` tells the model; this is its protocol.
//!
//! Frames go both ways: a header of two little-endian u32, the frame's kind and its payload's
//! length, then the payload: one wire type's bytes, as in shared memory (`docs/ipc.md`).

use std::path::{Path, PathBuf};

use bytemuck::Pod;

/// Where the daemon puts its sockets (systemd's `RuntimeDirectory=softfinger`).
pub const SOCKET_DIR: &str = "/run/softfinger";
/// Names another folder for the sockets, to the daemon and to its clients alike.
pub const SOCKET_DIR_ENV: &str = "SOFTFINGER_SOCKET_DIR";
/// The group whose members may command a hand (and watch it).
pub const COMMAND_GROUP: &str = "softfinger";
/// The group whose members may watch a hand.
pub const WATCH_GROUP: &str = "softfinger-watch";
/// Most connections the gate serves at once on each socket: watchers cannot take the command
/// socket's, so that a commander (root's vent above all) always finds room.
pub const MAX_CONNECTIONS: usize = 32;
/// Most bytes waiting to be sent to one connection: a client that reads no more loses telemetry
/// once half of it is taken, and is closed when even its status and verdicts no longer fit.
pub const MAX_QUEUED_BYTES: usize = 256 * 1024;

/// What a socket lets its clients do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    Command,
    Watch,
}

impl Access {
    /// The group whose members the socket admits.
    pub fn group(self) -> &'static str {
        match self {
            Access::Command => COMMAND_GROUP,
            Access::Watch => WATCH_GROUP,
        }
    }

    fn suffix(self) -> &'static str {
        match self {
            Access::Command => "command",
            Access::Watch => "watch",
        }
    }
}

/// The folder of the sockets: `SOCKET_DIR_ENV`, or `SOCKET_DIR`.
pub fn socket_dir() -> PathBuf {
    std::env::var_os(SOCKET_DIR_ENV).filter(|dir| !dir.is_empty()).map_or_else(|| SOCKET_DIR.into(), PathBuf::from)
}

/// The socket of `instance` for `access`, in `dir`.
pub fn socket_path(dir: &Path, instance: &str, access: Access) -> PathBuf {
    dir.join(format!("{instance}.{}", access.suffix()))
}

/// Kinds of frames.
pub mod kind {
    /// Client to daemon: a `Setpoint`, answered by a `REPLY`.
    pub const SETPOINT: u32 = 1;
    /// Daemon to client: a `SetpointReply`.
    pub const REPLY: u32 = 2;
    /// Daemon to client: a `Status`, each one the daemon publishes (the first at once).
    pub const STATUS: u32 = 3;
    /// Daemon to client: a `Telemetry` sample, each one published after a `WATCH_TELEMETRY`.
    pub const TELEMETRY: u32 = 4;
    /// Client to daemon, no payload: send me the telemetry too.
    pub const WATCH_TELEMETRY: u32 = 5;
    /// Daemon to client: an event id (`crate::event`), a little-endian u64.
    pub const EVENT: u32 = 6;
    /// Daemon to client: why it closes the connection, one of `closed` then UTF-8 text; the last
    /// frame.
    pub const CLOSED: u32 = 7;
    /// Client to daemon, no payload: send me the configuration.
    pub const CONFIG_REQUEST: u32 = 8;
    /// Daemon to client: the configuration in effect, UTF-8 TOML (`crate::CONFIG_TEXT_LEN` bytes
    /// at most).
    pub const CONFIG: u32 = 9;
}

/// Why the daemon closed a connection: the first byte of a `CLOSED` frame.
pub mod closed {
    /// The client sent what is not a frame a client sends.
    pub const PROTOCOL: u8 = 1;
    /// The gate serves `MAX_CONNECTIONS` on that socket already.
    pub const LIMIT: u8 = 2;
    /// The daemon is stopping.
    pub const SHUTDOWN: u8 = 3;
}

/// Bytes of a frame's header.
pub const HEADER_LEN: usize = 8;
/// The longest payload of any kind: the configuration's.
pub const MAX_PAYLOAD: usize = crate::CONFIG_TEXT_LEN;

/// Appends a frame of `kind` carrying `payload` to `out`.
pub fn encode(kind: u32, payload: &[u8], out: &mut Vec<u8>) {
    out.extend_from_slice(&kind.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(payload);
}

/// A wire type's bytes, as a payload.
pub fn bytes_of<T: Pod>(value: &T) -> &[u8] {
    bytemuck::bytes_of(value)
}

/// The wire type a payload holds, if it is one's size.
pub fn read<T: Pod>(payload: &[u8]) -> Option<T> {
    bytemuck::try_pod_read_unaligned(payload).ok()
}

/// A frame that cannot be one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a frame of kind {kind} claims {len} bytes, more than the {MAX_PAYLOAD} any frame has")]
pub struct FrameTooLong {
    pub kind: u32,
    pub len: usize,
}

/// Cuts a byte stream into frames.
#[derive(Debug, Default)]
pub struct Decoder {
    buffer: Vec<u8>,
}

impl Decoder {
    /// Takes bytes as they arrived.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
    }

    /// The next whole frame, its kind and payload, if one has arrived.
    pub fn next_frame(&mut self) -> Result<Option<(u32, Vec<u8>)>, FrameTooLong> {
        if self.buffer.len() < HEADER_LEN {
            return Ok(None);
        }
        let word = |at: usize| u32::from_le_bytes([0, 1, 2, 3].map(|k| self.buffer[at + k]));
        let (kind, len) = (word(0), word(4) as usize);
        if len > MAX_PAYLOAD {
            return Err(FrameTooLong { kind, len });
        }
        if self.buffer.len() < HEADER_LEN + len {
            return Ok(None);
        }
        let payload = self.buffer[HEADER_LEN..HEADER_LEN + len].to_vec();
        self.buffer.drain(..HEADER_LEN + len);
        Ok(Some((kind, payload)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Status, Telemetry};

    #[test]
    fn every_payload_fits_a_frame() {
        assert!(size_of::<Status>() <= MAX_PAYLOAD, "status: {} bytes", size_of::<Status>());
        assert!(size_of::<Telemetry>() <= MAX_PAYLOAD, "telemetry: {} bytes", size_of::<Telemetry>());
    }

    #[test]
    fn frames_are_cut_out_of_a_stream_however_it_arrives() {
        let mut stream = Vec::new();
        encode(kind::EVENT, &7u64.to_le_bytes(), &mut stream);
        encode(kind::WATCH_TELEMETRY, &[], &mut stream);
        let mut decoder = Decoder::default();
        let mut frames = Vec::new();
        for byte in &stream {
            decoder.push(std::slice::from_ref(byte));
            while let Some(frame) = decoder.next_frame().unwrap() {
                frames.push(frame);
            }
        }
        assert_eq!(frames, vec![(kind::EVENT, 7u64.to_le_bytes().to_vec()), (kind::WATCH_TELEMETRY, vec![])]);
    }

    #[test]
    fn a_frame_longer_than_any_is_refused_before_it_is_read() {
        let mut decoder = Decoder::default();
        decoder.push(&kind::SETPOINT.to_le_bytes());
        decoder.push(&u32::MAX.to_le_bytes());
        assert_eq!(decoder.next_frame(), Err(FrameTooLong { kind: kind::SETPOINT, len: u32::MAX as usize }));
    }

    #[test]
    fn a_payload_of_the_wrong_size_is_no_wire_type() {
        assert_eq!(read::<u64>(&[0; 7]), None);
        assert_eq!(read::<u64>(&5u64.to_le_bytes()), Some(5));
    }

    #[test]
    fn the_python_client_speaks_the_same_gate() {
        let python = include_str!("../../client/python/src/softfinger/_gate.py");
        let has = |name: &str, value: String| {
            let line = format!("{name} = {value}");
            assert!(python.lines().any(|l| l == line), "_gate.py lacks the line {line}");
        };
        for (name, value) in [
            ("SOCKET_DIR", SOCKET_DIR),
            ("SOCKET_DIR_ENV", SOCKET_DIR_ENV),
            ("COMMAND_GROUP", COMMAND_GROUP),
            ("WATCH_GROUP", WATCH_GROUP),
        ] {
            has(name, format!("{value:?}"));
        }
        has("MAX_CONNECTIONS", MAX_CONNECTIONS.to_string());
        has("HEADER_LEN", HEADER_LEN.to_string());
        for (name, value) in [
            ("SETPOINT", kind::SETPOINT),
            ("REPLY", kind::REPLY),
            ("STATUS", kind::STATUS),
            ("TELEMETRY", kind::TELEMETRY),
            ("WATCH_TELEMETRY", kind::WATCH_TELEMETRY),
            ("EVENT", kind::EVENT),
            ("CLOSED", kind::CLOSED),
            ("CONFIG_REQUEST", kind::CONFIG_REQUEST),
            ("CONFIG", kind::CONFIG),
        ] {
            has(name, value.to_string());
        }
        for (name, value) in [
            ("CLOSED_PROTOCOL", closed::PROTOCOL),
            ("CLOSED_LIMIT", closed::LIMIT),
            ("CLOSED_SHUTDOWN", closed::SHUTDOWN),
        ] {
            has(name, value.to_string());
        }
    }

    #[test]
    fn sockets_are_named_by_instance_and_access() {
        let dir = Path::new("/run/softfinger");
        assert_eq!(socket_path(dir, "hand", Access::Command), Path::new("/run/softfinger/hand.command"));
        assert_eq!(socket_path(dir, "hand", Access::Watch), Path::new("/run/softfinger/hand.watch"));
    }
}
