//! A client's connection through the gate (`softfinger_shared::gate`): how a process of another
//! user than the daemon's reaches a hand. It is taken when the instance's command socket belongs
//! to another user; the command socket is tried first, the watch socket after it, and a user the
//! kernel lets into neither is told which group to join. A connection keeps what arrived on it,
//! by kind, until it is asked for.

use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::os::unix::fs::{FileTypeExt, MetadataExt};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use softfinger_shared::gate::{self, Access, Decoder, closed, kind};
use softfinger_shared::{Setpoint, SetpointReply, Status, Telemetry};

use crate::ClientError;

/// A connection through the gate.
pub struct GateLink {
    stream: UnixStream,
    decoder: Decoder,
    access: Access,
    statuses: VecDeque<Status>,
    replies: VecDeque<SetpointReply>,
    telemetry: VecDeque<Telemetry>,
    events: VecDeque<usize>,
    config: Option<String>,
    /// Why the connection ended, once it did: every later call fails so.
    ended: Option<ClientError>,
    socket: PathBuf,
    instance: String,
}

/// Most statuses, verdicts and events kept unread.
const KEPT: usize = 64;
/// Most telemetry samples kept unread (a second at 4 kHz): older ones are lost, as a gap.
pub(crate) const TELEMETRY_KEPT: usize = 4096;

impl GateLink {
    /// The connection to `instance` through the gate, if this process must take it: when the
    /// instance's command socket is there and another user's (the daemon's).
    pub fn for_instance(instance: &str) -> Result<Option<Self>, ClientError> {
        let dir = gate::socket_dir();
        let command = gate::socket_path(&dir, instance, Access::Command);
        let me = nix::unistd::geteuid().as_raw();
        match std::fs::symlink_metadata(&command) {
            Ok(meta) if meta.file_type().is_socket() && meta.uid() != me => {}
            _ => return Ok(None),
        }
        let watch = gate::socket_path(&dir, instance, Access::Watch);
        let refused = |socket: PathBuf| ClientError::NotAMember { instance: instance.to_owned(), socket };
        let (stream, access, socket) = match UnixStream::connect(&command) {
            Ok(stream) => (stream, Access::Command, command),
            Err(e) if e.kind() == ErrorKind::PermissionDenied => match UnixStream::connect(&watch) {
                Ok(stream) => (stream, Access::Watch, watch),
                Err(e) if e.kind() == ErrorKind::PermissionDenied => return Err(refused(command)),
                Err(e) => return Err(unreachable(instance, &watch, e)),
            },
            Err(e) => return Err(unreachable(instance, &command, e)),
        };
        Ok(Some(Self::over(stream, access, socket, instance)))
    }

    /// A link over a connected stream, nothing received yet.
    fn over(stream: UnixStream, access: Access, socket: PathBuf, instance: &str) -> Self {
        Self {
            stream,
            decoder: Decoder::default(),
            access,
            statuses: VecDeque::new(),
            replies: VecDeque::new(),
            telemetry: VecDeque::new(),
            events: VecDeque::new(),
            config: None,
            ended: None,
            socket,
            instance: instance.to_owned(),
        }
    }

    /// Another connection to the same socket (for a telemetry stream, or events).
    pub fn again(&self) -> Result<Self, ClientError> {
        Self::for_instance(&self.instance)?.ok_or_else(|| self.gone())
    }

    /// What the connection may do: command, or only watch.
    pub fn access(&self) -> Access {
        self.access
    }

    /// Sends a setpoint.
    pub fn send(&mut self, setpoint: &Setpoint) -> Result<(), ClientError> {
        self.send_frame(kind::SETPOINT, gate::bytes_of(setpoint))
    }

    /// Asks for the telemetry: every sample from now on.
    pub fn watch_telemetry(&mut self) -> Result<(), ClientError> {
        self.send_frame(kind::WATCH_TELEMETRY, &[])
    }

    /// Sends a frame. A daemon gone is an error here, never a SIGPIPE (which fingerctl restores
    /// to end quietly on a closed stdout): std sends on Unix sockets with MSG_NOSIGNAL.
    fn send_frame(&mut self, frame: u32, payload: &[u8]) -> Result<(), ClientError> {
        self.failed()?;
        let mut bytes = Vec::with_capacity(gate::HEADER_LEN + payload.len());
        gate::encode(frame, payload, &mut bytes);
        if self.stream.write_all(&bytes).is_err() {
            self.ended = Some(self.ending());
            self.failed()?;
        }
        Ok(())
    }

    /// The verdict on the setpoint of `sequence`, waiting up to `timeout`.
    pub fn verdict(&mut self, sequence: u64, timeout: Duration) -> Result<SetpointReply, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(at) = self.replies.iter().position(|r| r.sequence == sequence) {
                return Ok(self.replies.remove(at).expect("the position is in the queue"));
            }
            self.wait(deadline, |_| format!("fingerd's verdict on command {sequence}"))?;
        }
    }

    /// The verdicts that arrived and were not asked for.
    pub fn replies(&mut self) -> Result<Vec<SetpointReply>, ClientError> {
        self.poll()?;
        Ok(self.replies.drain(..).collect())
    }

    /// The latest status not returned before, waiting up to `timeout` for one.
    pub fn status(&mut self, timeout: Duration) -> Result<Status, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.statuses.drain(..).next_back() {
                return Ok(status);
            }
            self.wait(deadline, |instance| format!("the status of instance {instance:?}"))?;
        }
    }

    /// The statuses that arrived, oldest first, without waiting.
    pub fn statuses(&mut self) -> Result<Vec<Status>, ClientError> {
        self.poll()?;
        Ok(self.statuses.drain(..).collect())
    }

    /// The oldest telemetry sample not returned before, without waiting.
    pub fn telemetry(&mut self) -> Result<Option<Telemetry>, ClientError> {
        if self.telemetry.is_empty() {
            self.poll()?;
        }
        Ok(self.telemetry.pop_front())
    }

    /// The events that arrive within `timeout` (none if none do).
    pub fn events(&mut self, timeout: Duration) -> Result<Vec<usize>, ClientError> {
        let deadline = Instant::now() + timeout;
        while self.events.is_empty() && Instant::now() < deadline {
            self.read(Some(deadline))?;
        }
        self.failed()?;
        Ok(self.events.drain(..).collect())
    }

    /// The daemon's configuration, as TOML, waiting up to `timeout`.
    pub fn config_toml(&mut self, timeout: Duration) -> Result<String, ClientError> {
        self.send_frame(kind::CONFIG_REQUEST, &[])?;
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(text) = self.config.take() {
                return Ok(text);
            }
            self.wait(deadline, |instance| format!("the configuration of instance {instance:?}"))?;
        }
    }

    /// Reads what arrived, without waiting; fails once the connection has ended.
    pub fn poll(&mut self) -> Result<(), ClientError> {
        self.read(None)?;
        self.failed()
    }

    /// Sleeps until something arrives or `until` passes: what the caller waits for is looked at
    /// again then.
    pub fn sleep(&mut self, until: Instant) -> Result<(), ClientError> {
        self.read(Some(until))?;
        self.failed()
    }

    /// Reads once: without waiting (`None`), or waiting until `until`.
    fn read(&mut self, until: Option<Instant>) -> Result<(), ClientError> {
        if self.ended.is_some() {
            return Ok(());
        }
        let wait = until.map(|until| until.saturating_duration_since(Instant::now()));
        if wait.is_some_and(|w| w.is_zero()) {
            return Ok(());
        }
        let mut buffer = [0u8; 16384];
        let result = match wait {
            None => {
                self.stream.set_nonblocking(true).map_err(|_| self.gone())?;
                let result = self.stream.read(&mut buffer);
                self.stream.set_nonblocking(false).map_err(|_| self.gone())?;
                result
            }
            Some(wait) => {
                self.stream.set_read_timeout(Some(wait)).map_err(|_| self.gone())?;
                self.stream.read(&mut buffer)
            }
        };
        match result {
            Ok(0) => self.ended = Some(self.ending()),
            Ok(n) => self.decoder.push(&buffer[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted) => {}
            Err(_) => self.ended = Some(self.ending()),
        }
        loop {
            match self.decoder.next_frame() {
                Ok(Some((frame, payload))) => self.take(frame, &payload),
                Ok(None) => return Ok(()),
                Err(e) => {
                    self.ended = Some(ClientError::Gate { instance: self.instance.clone(), why: e.to_string() });
                    return Ok(());
                }
            }
        }
    }

    /// Reads once, waiting until `deadline`; past it, a time-out for `what`.
    fn wait(&mut self, deadline: Instant, what: impl Fn(&str) -> String) -> Result<(), ClientError> {
        if Instant::now() >= deadline {
            self.poll()?;
            return Err(ClientError::Timeout(what(&self.instance)));
        }
        self.sleep(deadline)
    }

    fn take(&mut self, frame: u32, payload: &[u8]) {
        match frame {
            kind::STATUS => keep(&mut self.statuses, gate::read::<Status>(payload), KEPT),
            kind::REPLY => keep(&mut self.replies, gate::read::<SetpointReply>(payload), KEPT),
            kind::TELEMETRY => keep(&mut self.telemetry, gate::read::<Telemetry>(payload), TELEMETRY_KEPT),
            kind::EVENT => keep(&mut self.events, gate::read::<u64>(payload).map(|id| id as usize), KEPT),
            kind::CONFIG => self.config = Some(String::from_utf8_lossy(payload).into_owned()),
            kind::CLOSED => {
                let why = String::from_utf8_lossy(payload.get(1..).unwrap_or_default()).into_owned();
                let instance = self.instance.clone();
                self.ended = Some(match payload.first().copied() {
                    Some(closed::SHUTDOWN) => ClientError::DaemonGone { instance },
                    Some(closed::LIMIT) => ClientError::Limit {
                        what: "gate connections on one socket",
                        limit: gate::MAX_CONNECTIONS,
                        instance,
                    },
                    _ => ClientError::Gate { instance, why },
                });
            }
            _ => {}
        }
    }

    /// The error the connection ended with, if it did.
    fn failed(&mut self) -> Result<(), ClientError> {
        match &self.ended {
            None => Ok(()),
            Some(ended) => Err(same(ended, &self.instance)),
        }
    }

    /// Why a connection closed with no word: a daemon listens on the socket again (it restarted),
    /// or none does (it has gone).
    fn ending(&self) -> ClientError {
        if UnixStream::connect(&self.socket).is_ok() {
            ClientError::DaemonRestarted { instance: self.instance.clone() }
        } else {
            self.gone()
        }
    }

    fn gone(&self) -> ClientError {
        ClientError::DaemonGone { instance: self.instance.clone() }
    }
}

/// The error a connection ended with, once more (the ends a connection has are plain values).
fn same(ended: &ClientError, instance: &str) -> ClientError {
    match ended {
        ClientError::DaemonGone { instance } => ClientError::DaemonGone { instance: instance.clone() },
        ClientError::DaemonRestarted { instance } => ClientError::DaemonRestarted { instance: instance.clone() },
        ClientError::Limit { what, limit, instance } => {
            ClientError::Limit { what, limit: *limit, instance: instance.clone() }
        }
        ClientError::Gate { why, .. } => ClientError::Gate { instance: instance.to_owned(), why: why.clone() },
        other => ClientError::Gate { instance: instance.to_owned(), why: other.to_string() },
    }
}

fn keep<T>(queue: &mut VecDeque<T>, item: Option<T>, most: usize) {
    if let Some(item) = item {
        if queue.len() == most {
            queue.pop_front();
        }
        queue.push_back(item);
    }
}

/// A socket that is there but takes no connection: the daemon that made it has gone.
fn unreachable(instance: &str, socket: &std::path::Path, error: std::io::Error) -> ClientError {
    ClientError::NoDaemon {
        instance: instance.to_owned(),
        detail: format!("{} takes no connection: {error}", socket.display()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A link over one end of a socket pair whose other end is closed.
    fn orphaned() -> GateLink {
        let (ours, theirs) = UnixStream::pair().unwrap();
        drop(theirs);
        GateLink::over(ours, Access::Command, PathBuf::from("/nonexistent/hand.command"), "hand")
    }

    #[test]
    fn a_send_to_a_gone_daemon_is_an_error_not_a_sigpipe() {
        // SIGPIPE as fingerctl has it: a write that raised it would end this test binary.
        // SAFETY: setting a signal's disposition to its default.
        unsafe { nix::sys::signal::signal(nix::sys::signal::Signal::SIGPIPE, nix::sys::signal::SigHandler::SigDfl) }
            .unwrap();
        let mut link = orphaned();
        assert!(matches!(link.watch_telemetry(), Err(ClientError::DaemonGone { .. })));
        assert!(matches!(link.status(Duration::from_millis(10)), Err(ClientError::DaemonGone { .. })));
    }
}
