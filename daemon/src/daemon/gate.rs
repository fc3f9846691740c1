//! The gate's server (`softfinger_shared::gate`): the comms thread's sockets for processes of
//! other users. It opens the instance's two sockets in the socket folder, each file given to its
//! group with mode 0660, and refuses to start on a folder or a socket of another user's; on every
//! wake it takes new connections and their frames, hands their setpoints to the comms thread
//! (a watch connection's it refuses itself, unless root's), and sends what is queued: verdicts,
//! every status, telemetry to those who asked. Nothing waits: the sockets do not block, and a
//! client that stops reading loses telemetry, then its connection.

use std::io::{ErrorKind, Read, Write};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};

use nix::sys::socket::{self, AddressFamily, Backlog, SockFlag, SockType, UnixAddr, sockopt};
use softfinger_shared::gate::{self, Access, Decoder, MAX_CONNECTIONS, MAX_QUEUED_BYTES, closed, kind};
use softfinger_shared::{Setpoint, SetpointReply, Status, Telemetry, refusal};

use crate::daemon::core::reply;
use crate::daemon::files::NotOwned;

/// Most bytes read from one connection per wake.
const READ_PER_WAKE: usize = 64 * 1024;

/// Why the gate cannot open: the daemon does not start.
#[derive(Debug, thiserror::Error)]
pub enum GateError {
    #[error(transparent)]
    NotOwned(#[from] NotOwned),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// What the gate opened, for the log.
#[derive(Debug, Clone, PartialEq)]
pub enum Opened {
    /// The socket folder cannot hold the daemon's sockets (it is not there and cannot be made, as
    /// for a user without one; or it is another user's, or others may write in it): only this
    /// user's processes reach the daemon.
    Off { dir: PathBuf, why: String },
    /// The sockets, each with the group that may use it, or why it has none (then it is 0600).
    On { sockets: Vec<(PathBuf, Result<String, String>)> },
}

struct Listening {
    listener: UnixListener,
    access: Access,
    path: PathBuf,
}

struct Connection {
    stream: UnixStream,
    access: Access,
    uid: u32,
    id: u64,
    decoder: Decoder,
    queued: Vec<u8>,
    telemetry: bool,
    /// Closed after what is queued is sent (or at once, if it cannot be).
    closing: bool,
}

/// The gate: its sockets and connections. `Gate::off()` has none.
#[derive(Default)]
pub struct Gate {
    listening: Vec<Listening>,
    connections: Vec<Connection>,
    next_id: u64,
    latest_status: Option<Status>,
    /// Telemetry samples not sent to a connection that did not read them.
    pub telemetry_dropped: u64,
}

impl Gate {
    /// A gate with no sockets.
    pub fn off() -> Self {
        Self::default()
    }

    /// Opens the sockets of `instance` in `dir`, after the caller made sure no daemon of the
    /// instance runs (a socket of this user left there is a killed daemon's, and is replaced).
    pub fn open(dir: &Path, instance: &str) -> Result<(Self, Opened), GateError> {
        let me = nix::unistd::geteuid().as_raw();
        let io = |path: &Path| {
            let path = path.to_owned();
            move |source| GateError::Io { path, source }
        };
        let off = |why: String| Ok((Self::off(), Opened::Off { dir: dir.to_owned(), why }));
        match std::fs::symlink_metadata(dir) {
            Err(e) if e.kind() == ErrorKind::NotFound => {
                if let Err(e) = std::fs::create_dir(dir) {
                    return off(format!("it cannot be made: {e}"));
                }
                std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755)).map_err(io(dir))?;
            }
            Err(e) => return off(e.to_string()),
            Ok(meta) if !meta.is_dir() => return off("it is not a folder".into()),
            Ok(meta) if meta.uid() != me => {
                return off(format!("it belongs to uid {}, not to this daemon's user (uid {me})", meta.uid()));
            }
            Ok(meta) if meta.mode() & 0o022 != 0 => {
                return off(format!(
                    "others may write in it (mode {:o}), and so put a socket of theirs in the daemon's place",
                    meta.mode() & 0o7777
                ));
            }
            Ok(_) => {}
        }
        let mut gate = Self::off();
        let mut sockets = Vec::new();
        for access in [Access::Command, Access::Watch] {
            let path = gate::socket_path(dir, instance, access);
            match std::fs::symlink_metadata(&path) {
                Ok(meta) if meta.uid() != me => {
                    return Err(NotOwned { path, owner: meta.uid(), me }.into());
                }
                Ok(_) => std::fs::remove_file(&path).map_err(io(&path))?,
                Err(e) if e.kind() == ErrorKind::NotFound => {}
                Err(e) => return Err(GateError::Io { path, source: e }),
            }
            let listener = listen(&path).map_err(io(&path))?;
            let group = give_to_group(&path, access.group());
            let mode = if group.is_ok() { 0o660 } else { 0o600 };
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).map_err(io(&path))?;
            socket::listen(&listener, Backlog::new(16).expect("16 is a valid backlog"))
                .map_err(|e| GateError::Io { path: path.clone(), source: e.into() })?;
            gate.listening.push(Listening { listener: UnixListener::from(listener), access, path: path.clone() });
            sockets.push((path, group));
        }
        Ok((gate, Opened::On { sockets }))
    }

    /// Takes new connections and the frames that arrived; returns the setpoints to judge, each
    /// with its connection. A watch connection's setpoint is refused here, unless root's.
    /// A client that asks for the configuration is sent `config_toml`.
    pub fn take_setpoints(&mut self, epoch: u32, config_toml: &str) -> Vec<(u64, Setpoint)> {
        self.accept();
        let mut setpoints = Vec::new();
        for connection in &mut self.connections {
            connection.read(&mut Answers { epoch, config_toml, setpoints: &mut setpoints });
        }
        setpoints
    }

    /// Queues the verdict on a setpoint of connection `id`.
    pub fn reply(&mut self, id: u64, verdict: &SetpointReply) {
        if let Some(connection) = self.connections.iter_mut().find(|c| c.id == id) {
            connection.queue(kind::REPLY, gate::bytes_of(verdict), false);
        }
    }

    /// Queues a status for every connection (and keeps it for those to come).
    pub fn status(&mut self, status: &Status) {
        self.latest_status = Some(*status);
        for connection in &mut self.connections {
            connection.queue(kind::STATUS, gate::bytes_of(status), false);
        }
    }

    /// Queues a telemetry sample for the connections that asked for it.
    pub fn telemetry(&mut self, sample: &Telemetry) {
        for connection in self.connections.iter_mut().filter(|c| c.telemetry) {
            if !connection.queue(kind::TELEMETRY, gate::bytes_of(sample), true) {
                self.telemetry_dropped += 1;
            }
        }
    }

    /// Queues an event for every connection.
    pub fn event(&mut self, id: usize) {
        for connection in &mut self.connections {
            connection.queue(kind::EVENT, &(id as u64).to_le_bytes(), false);
        }
    }

    /// Tells every connection that the daemon stops, and closes it after.
    pub fn shut_down(&mut self) {
        for connection in &mut self.connections {
            connection.close(closed::SHUTDOWN, "fingerd is shutting down");
        }
        self.flush();
    }

    /// Sends what is queued, as far as the sockets take it, and drops closed connections.
    pub fn flush(&mut self) {
        for connection in &mut self.connections {
            connection.flush();
        }
        self.connections.retain(|c| !(c.closing && c.queued.is_empty()));
    }

    /// Whether connection `id` is open (the arbiter keeps its sequence while it is).
    pub fn connected(&self, id: u64) -> bool {
        self.connections.iter().any(|c| c.id == id)
    }

    fn accept(&mut self) {
        for listening in &self.listening {
            while let Ok((stream, _)) = listening.listener.accept() {
                let uid = socket::getsockopt(&stream, sockopt::PeerCredentials).map_or(u32::MAX, |c| c.uid());
                if stream.set_nonblocking(true).is_err() {
                    continue;
                }
                self.next_id += 1;
                let mut connection = Connection {
                    stream,
                    access: listening.access,
                    uid,
                    id: self.next_id,
                    decoder: Decoder::default(),
                    queued: Vec::new(),
                    telemetry: false,
                    closing: false,
                };
                if self.connections.iter().filter(|c| c.access == listening.access).count() >= MAX_CONNECTIONS {
                    let why = format!("the gate serves {MAX_CONNECTIONS} connections at most on each socket");
                    connection.close(closed::LIMIT, &why);
                    connection.flush();
                    continue;
                }
                if let Some(status) = &self.latest_status {
                    connection.queue(kind::STATUS, gate::bytes_of(status), false);
                }
                tracing::debug!(socket = %listening.path.display(), uid, id = connection.id, "gate: connected");
                self.connections.push(connection);
            }
        }
    }
}

impl Drop for Gate {
    /// Removes the sockets: what the daemon made, it takes away.
    fn drop(&mut self) {
        for listening in &self.listening {
            let _ = std::fs::remove_file(&listening.path);
        }
    }
}

/// What a connection's frames are answered with, and where the setpoints to judge go.
struct Answers<'a> {
    epoch: u32,
    config_toml: &'a str,
    setpoints: &'a mut Vec<(u64, Setpoint)>,
}

impl Connection {
    /// Reads what arrived and acts on its frames.
    fn read(&mut self, answers: &mut Answers) {
        let mut buffer = [0u8; 4096];
        let mut read = 0;
        while !self.closing && read < READ_PER_WAKE {
            match self.stream.read(&mut buffer) {
                Ok(0) => {
                    self.closing = true;
                    self.queued.clear();
                }
                Ok(n) => {
                    read += n;
                    self.decoder.push(&buffer[..n]);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => {
                    self.closing = true;
                    self.queued.clear();
                }
            }
        }
        loop {
            match self.decoder.next_frame() {
                Ok(None) => return,
                Ok(Some((frame, payload))) => self.act(frame, &payload, answers),
                Err(e) => return self.close(closed::PROTOCOL, &e.to_string()),
            }
            if self.closing {
                return;
            }
        }
    }

    fn act(&mut self, frame: u32, payload: &[u8], answers: &mut Answers) {
        match frame {
            kind::SETPOINT => match gate::read::<Setpoint>(payload) {
                Some(setpoint) if self.access == Access::Watch && self.uid != 0 => {
                    let why = format!("this connection only watches: join group {} to command", gate::COMMAND_GROUP);
                    let refused = reply(
                        setpoint.client_id,
                        setpoint.sequence,
                        setpoint.finger,
                        (0, refusal::WATCH_ONLY, &why),
                        answers.epoch,
                    );
                    self.queue(kind::REPLY, gate::bytes_of(&refused), false);
                }
                Some(setpoint) => answers.setpoints.push((self.id, setpoint)),
                None => self.close(
                    closed::PROTOCOL,
                    &format!("a setpoint frame of {} bytes: a setpoint has {}", payload.len(), size_of::<Setpoint>()),
                ),
            },
            kind::WATCH_TELEMETRY => self.telemetry = true,
            kind::CONFIG_REQUEST => {
                let mut len = answers.config_toml.len().min(softfinger_shared::CONFIG_TEXT_LEN);
                while !answers.config_toml.is_char_boundary(len) {
                    len -= 1;
                }
                self.queue(kind::CONFIG, &answers.config_toml.as_bytes()[..len], false);
            }
            other => self.close(closed::PROTOCOL, &format!("frame kind {other} is not one a client sends")),
        }
    }

    /// Queues a frame; one that does not fit is dropped (`droppable`: telemetry, which may take
    /// half the room, and false returned) or closes the connection. Returns whether it was queued.
    fn queue(&mut self, frame: u32, payload: &[u8], droppable: bool) -> bool {
        if self.closing {
            return false;
        }
        let room = if droppable { MAX_QUEUED_BYTES / 2 } else { MAX_QUEUED_BYTES };
        if self.queued.len() + gate::HEADER_LEN + payload.len() > room {
            if !droppable {
                self.closing = true;
                self.queued.clear();
            }
            return false;
        }
        gate::encode(frame, payload, &mut self.queued);
        true
    }

    fn close(&mut self, code: u8, why: &str) {
        if !self.closing {
            tracing::debug!(id = self.id, uid = self.uid, why, "gate: closing");
            let payload: Vec<u8> = std::iter::once(code).chain(why.bytes()).collect();
            gate::encode(kind::CLOSED, &payload, &mut self.queued);
            self.closing = true;
        }
    }

    fn flush(&mut self) {
        while !self.queued.is_empty() {
            match self.stream.write(&self.queued) {
                Ok(0) => break,
                Ok(n) => {
                    self.queued.drain(..n);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
        if !self.queued.is_empty() {
            // The peer is gone: nothing more can reach it.
            self.closing = true;
            self.queued.clear();
        }
    }
}

/// A bound, not yet listening, socket at `path`: nobody can connect before it is given its mode.
fn listen(path: &Path) -> std::io::Result<std::os::fd::OwnedFd> {
    let fd =
        socket::socket(AddressFamily::Unix, SockType::Stream, SockFlag::SOCK_CLOEXEC | SockFlag::SOCK_NONBLOCK, None)?;
    socket::bind(std::os::fd::AsRawFd::as_raw_fd(&fd), &UnixAddr::new(path)?)?;
    Ok(fd)
}

/// Gives the socket at `path` to `group`; returns the group's name, or why it could not.
fn give_to_group(path: &Path, group: &str) -> Result<String, String> {
    let found = nix::unistd::Group::from_name(group).map_err(|e| format!("group {group}: {e}"))?;
    let found = found.ok_or_else(|| format!("there is no group {group} on this machine"))?;
    nix::unistd::chown(path, None, Some(found.gid))
        .map_err(|e| format!("this daemon's user cannot give it to group {group} ({e}): make the user a member"))?;
    Ok(group.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use softfinger_shared::{FingerName, PROTOCOL_VERSION, setpoint_kind};

    /// A gate with one connection of `access` from a process of `uid`, and the client's end.
    fn connected(access: Access, uid: u32) -> (Gate, UnixStream) {
        let (server, client) = UnixStream::pair().unwrap();
        server.set_nonblocking(true).unwrap();
        let mut gate = Gate::off();
        gate.next_id = 1;
        gate.connections.push(Connection {
            stream: server,
            access,
            uid,
            id: 1,
            decoder: Decoder::default(),
            queued: Vec::new(),
            telemetry: false,
            closing: false,
        });
        (gate, client)
    }

    fn send(client: &mut UnixStream, frame: u32, payload: &[u8]) {
        let mut bytes = Vec::new();
        gate::encode(frame, payload, &mut bytes);
        client.write_all(&bytes).unwrap();
    }

    /// Every frame the client has been sent, until the gate's end closes or nothing more comes.
    fn frames(client: &mut UnixStream) -> Vec<(u32, Vec<u8>)> {
        client.set_read_timeout(Some(std::time::Duration::from_millis(50))).unwrap();
        let mut decoder = Decoder::default();
        let mut buffer = [0u8; 65536];
        while let Ok(n @ 1..) = client.read(&mut buffer) {
            decoder.push(&buffer[..n]);
        }
        std::iter::from_fn(|| decoder.next_frame().unwrap()).collect()
    }

    fn setpoint() -> Setpoint {
        Setpoint {
            version: PROTOCOL_VERSION,
            kind: setpoint_kind::VENT,
            priority: 255,
            lease_ms: 0,
            finger: FingerName::new("index").unwrap(),
            client_id: 7,
            sequence: 1,
            timestamp_ns: 0,
            angle_deg: 0.0,
            pressure_kpa: 0.0,
            epoch: 0,
            _reserved: 0,
        }
    }

    #[test]
    fn a_watch_connection_only_watches_unless_root_s() {
        for (uid, judged) in [(1000, false), (0, true)] {
            let (mut gate, mut client) = connected(Access::Watch, uid);
            send(&mut client, kind::SETPOINT, gate::bytes_of(&setpoint()));
            let taken = gate.take_setpoints(5, "");
            gate.flush();
            assert_eq!(taken.len(), usize::from(judged), "uid {uid}: its setpoint goes to the arbiter or not");
            let replies: Vec<SetpointReply> = frames(&mut client)
                .iter()
                .filter_map(|(k, p)| (*k == kind::REPLY).then(|| gate::read(p)).flatten())
                .collect();
            if judged {
                assert!(replies.is_empty(), "root's setpoint is judged by the arbiter, not here");
            } else {
                assert_eq!(replies.len(), 1);
                assert_eq!((replies[0].accepted, replies[0].reason_code), (0, refusal::WATCH_ONLY));
                assert!(replies[0].reason_text().contains("join group softfinger"), "{}", replies[0].reason_text());
            }
        }
        let (mut gate, mut client) = connected(Access::Command, 1000);
        send(&mut client, kind::SETPOINT, gate::bytes_of(&setpoint()));
        assert_eq!(gate.take_setpoints(5, "").len(), 1, "a command connection's setpoint is judged");
    }

    #[test]
    fn a_broken_frame_closes_the_connection_with_its_reason() {
        for (frame, payload, said) in [
            (kind::SETPOINT, vec![0u8; 3], "a setpoint frame of 3 bytes"),
            (kind::STATUS, vec![], "frame kind 3 is not one a client sends"),
        ] {
            let (mut gate, mut client) = connected(Access::Command, 1000);
            send(&mut client, frame, &payload);
            gate.take_setpoints(5, "");
            gate.flush();
            let received = frames(&mut client);
            let (last_kind, last) = received.last().expect("a CLOSED frame");
            assert_eq!((*last_kind, last[0]), (kind::CLOSED, closed::PROTOCOL));
            assert!(String::from_utf8_lossy(&last[1..]).contains(said), "{:?}", String::from_utf8_lossy(&last[1..]));
            assert!(!gate.connected(1), "the connection is dropped once its last frame is sent");
        }
    }

    #[test]
    fn telemetry_goes_only_to_who_asked_and_is_dropped_before_anything_else() {
        let (mut gate, mut client) = connected(Access::Watch, 1000);
        let sample: Telemetry = gate::read(&[0u8; size_of::<Telemetry>()]).unwrap();
        gate.telemetry(&sample);
        gate.flush();
        assert!(frames(&mut client).is_empty(), "no telemetry before WATCH_TELEMETRY");
        send(&mut client, kind::WATCH_TELEMETRY, &[]);
        gate.take_setpoints(5, "");
        // The client reads nothing: the queue fills with telemetry, which is dropped, not the link,
        // and a status still finds room.
        let fits = MAX_QUEUED_BYTES / 2 / (gate::HEADER_LEN + size_of::<Telemetry>());
        for _ in 0..fits + 10 {
            gate.telemetry(&sample);
        }
        assert_eq!(gate.telemetry_dropped, 10);
        let status: Status = gate::read(&[0u8; size_of::<Status>()]).unwrap();
        gate.status(&status);
        assert!(gate.connected(1), "dropping telemetry keeps the connection");
        let mut received = Vec::new();
        loop {
            gate.flush();
            let more = frames(&mut client);
            if more.is_empty() {
                break;
            }
            received.extend(more);
        }
        assert_eq!(received.iter().filter(|(k, _)| *k == kind::TELEMETRY).count(), fits);
        assert_eq!(received.last().map(|(k, _)| *k), Some(kind::STATUS));
        assert!(gate.connected(1));
    }

    #[test]
    fn the_configuration_is_sent_to_who_asks() {
        let (mut gate, mut client) = connected(Access::Watch, 1000);
        send(&mut client, kind::CONFIG_REQUEST, &[]);
        gate.take_setpoints(5, "[loop]\nrate_hz = 5000.0\n");
        gate.flush();
        assert_eq!(frames(&mut client), vec![(kind::CONFIG, b"[loop]\nrate_hz = 5000.0\n".to_vec())]);
    }

    #[test]
    fn a_connection_beyond_the_limit_is_told_so_and_closed_and_watchers_leave_commanders_room() {
        let dir = tempfile::tempdir().unwrap();
        let (mut gate, _) = Gate::open(dir.path(), "hand").unwrap();
        let path = gate::socket_path(dir.path(), "hand", Access::Watch);
        let mut clients = Vec::new();
        for _ in 0..=MAX_CONNECTIONS {
            // Taken one by one: a connect waits while the listen backlog is full.
            clients.push(UnixStream::connect(&path).unwrap());
            gate.take_setpoints(5, "");
        }
        assert_eq!(gate.connections.len(), MAX_CONNECTIONS);
        let last = frames(clients.last_mut().unwrap());
        assert_eq!(last.len(), 1);
        assert_eq!((last[0].0, last[0].1[0]), (kind::CLOSED, closed::LIMIT));
        assert!(frames(&mut clients[0]).is_empty(), "the others stay, sent nothing yet");
        let mut commander = UnixStream::connect(gate::socket_path(dir.path(), "hand", Access::Command)).unwrap();
        gate.take_setpoints(5, "");
        assert_eq!(gate.connections.len(), MAX_CONNECTIONS + 1, "the command socket has room of its own");
        assert!(frames(&mut commander).is_empty(), "and is not closed");
    }

    #[test]
    fn sockets_are_made_for_their_groups_or_for_this_user_alone_and_removed_after() {
        let dir = tempfile::tempdir().unwrap();
        let (gate, opened) = Gate::open(dir.path(), "hand").unwrap();
        let Opened::On { sockets } = opened else { panic!("a folder of this user's opens the gate") };
        assert_eq!(sockets.len(), 2);
        for (path, group) in &sockets {
            let mode = std::fs::metadata(path).unwrap().mode() & 0o777;
            assert_eq!(mode, if group.is_ok() { 0o660 } else { 0o600 }, "{}: {group:?}", path.display());
        }
        assert!(UnixStream::connect(&sockets[0].0).is_ok(), "it listens");
        drop(gate);
        assert!(sockets.iter().all(|(path, _)| !path.exists()), "the sockets go with the gate");
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
        let (_, opened) = Gate::open(dir.path(), "hand").unwrap();
        assert!(
            matches!(&opened, Opened::Off { why, .. } if why.contains("others may write in it (mode 777)")),
            "{opened:?}"
        );
    }
}
