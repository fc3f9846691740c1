//! The bridge's loop: the hand's telemetry (decimated), status and events out to Zenoh as JSON,
//! and remote setpoints in, each remote client a client of the daemon of its own, so that the
//! daemon's arbitration, priorities and leases judge it as they judge a local one. A remote
//! angle or pressure must carry a lease: a remote client that goes silent, or whose network goes,
//! loses its finger to the safe action within that lease, as a local client would.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;
use serde_json::json;
use softfinger_client::json::{
    FaultWatch, JsonCommand, event_name, finger_message, fingers, loop_message, status_json, wall_offset_ns,
};
use softfinger_client::{ClientError, Events, Hand, event, setpoint_kind};
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;

use crate::config::{BridgeConfig, keys};
use crate::payload::{self, MessageFormat};

/// Why the bridge stopped.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("Zenoh: {0}")]
    Zenoh(String),
    #[error(transparent)]
    Client(#[from] ClientError),
}

fn zenoh_error(what: &'static str) -> impl Fn(zenoh::Error) -> BridgeError {
    move |e| BridgeError::Zenoh(format!("{what}: {e}"))
}

/// How long the loop waits for a remote setpoint before it looks at the hand again.
const POLL: Duration = Duration::from_millis(1);
/// Remote setpoints kept waiting for the loop (more are dropped by Zenoh's channel).
const SETPOINT_QUEUE: usize = 256;

/// A JSON message with the bridge's count of messages on its key (a gap is a message lost) and
/// the wall-clock time, ns since the Unix epoch.
#[derive(Serialize)]
struct Stamped<T: Serialize> {
    seq: u64,
    wall_ns: u64,
    #[serde(flatten)]
    message: T,
}

/// A publisher, the form it writes and the count of what it sent.
struct Outlet {
    publisher: Publisher<'static>,
    format: MessageFormat,
    seq: u64,
}

impl Outlet {
    fn new(session: &zenoh::Session, key: String, format: MessageFormat) -> Result<Self, BridgeError> {
        let publisher =
            session.declare_publisher(key).encoding(format.encoding()).wait().map_err(zenoh_error("publisher"))?;
        Ok(Self { publisher, format, seq: 0 })
    }

    fn send(&mut self, message: impl Serialize, wall_ns: u64) -> Result<(), BridgeError> {
        self.seq += 1;
        self.publisher.put(stamped(self.format, self.seq, wall_ns, message)).wait().map_err(zenoh_error("put"))
    }
}

/// A message's bytes: stamped with its count and time, in `format`.
fn stamped(format: MessageFormat, seq: u64, wall_ns: u64, message: impl Serialize) -> Vec<u8> {
    format.encode(serde_json::to_vec(&Stamped { seq, wall_ns, message }).expect("a message is JSON"))
}

/// The daemon as the bridge reads it, and the keys it publishes it on.
struct HandOut {
    hand: Hand,
    telemetry: softfinger_client::TelemetryStream,
    events: Events,
    fingers: Vec<Outlet>,
    names: Vec<String>,
    faults: FaultWatch,
    loop_timing: Outlet,
    status: Outlet,
    events_out: Outlet,
    decimation_ns: u64,
    last_sent_ns: u64,
    t0_ns: Option<u64>,
    wall_offset_ns: i128,
}

impl HandOut {
    fn connect(config: &BridgeConfig, session: &zenoh::Session) -> Result<Self, BridgeError> {
        let instance = &config.instance;
        let hand = Hand::connect(instance)?;
        let status = hand.status(Duration::from_secs(1))?;
        let format = config.message_format;
        let names: Vec<String> = fingers(&status).map(|f| f.name.as_str().to_owned()).collect();
        let fingers = names
            .iter()
            .map(|name| Outlet::new(session, keys::telemetry(instance, name), format))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            telemetry: hand.telemetry()?,
            events: hand.events()?,
            hand,
            fingers,
            names,
            faults: FaultWatch::default(),
            loop_timing: Outlet::new(session, keys::loop_timing(instance), format)?,
            status: Outlet::new(session, keys::status(instance), format)?,
            events_out: Outlet::new(session, keys::events(instance), format)?,
            decimation_ns: (1e9 / config.telemetry.rate_hz) as u64,
            last_sent_ns: 0,
            t0_ns: None,
            wall_offset_ns: wall_offset_ns(),
        })
    }

    fn wall(&self, t_ns: u64) -> u64 {
        (i128::from(t_ns) + self.wall_offset_ns).max(0) as u64
    }

    /// Publishes what arrived since the last call; returns the epoch of a new status, if any.
    fn forward(&mut self) -> Result<Option<u32>, BridgeError> {
        while let Some(sample) = self.telemetry.receive()? {
            let t0_ns = *self.t0_ns.get_or_insert(sample.t_ns);
            // Every sample is looked at for a fault that rose or fell, whatever the decimation.
            for change in self.faults.changes(&sample, &self.names) {
                self.events_out.send(change, self.wall(sample.t_ns))?;
            }
            if sample.t_ns < self.last_sent_ns + self.decimation_ns {
                continue;
            }
            self.last_sent_ns = sample.t_ns;
            let wall_ns = self.wall(sample.t_ns);
            let count = usize::from(sample.finger_count).min(self.fingers.len());
            for (outlet, finger) in self.fingers.iter_mut().zip(&sample.finger[..count]) {
                outlet.send(finger_message(&sample, finger, t0_ns), wall_ns)?;
            }
            self.loop_timing.send(loop_message(&sample), wall_ns)?;
        }
        let mut epoch = None;
        if let Ok(status) = self.hand.status(Duration::ZERO) {
            let wall_ns = self.wall(softfinger_client::monotonic_ns());
            self.status.send(status_json(&status), wall_ns)?;
            epoch = Some(status.epoch);
        }
        for id in self.events.try_wait()? {
            if id != event::REPLIED && id != event::STATUS_PUBLISHED {
                let wall_ns = self.wall(softfinger_client::monotonic_ns());
                self.events_out.send(json!({ "id": id, "name": event_name(id) }), wall_ns)?;
            }
        }
        Ok(epoch)
    }
}

/// One remote client: its own connection to the daemon, and when it was last heard.
struct Remote {
    hand: Hand,
    last_heard: Instant,
}

/// The remote clients, and the count of the refusals sent to them.
struct Remotes {
    clients: HashMap<String, Remote>,
    /// Refusals are put on each client's key as they come (a publisher declared per name would
    /// grow with every name a remote makes up); their `seq` counts all the bridge's refusals.
    refusals_sent: u64,
    max_clients: usize,
    max_lease_ms: u32,
    format: MessageFormat,
}

/// A remote command that cannot be sent, and why (the client's name, if it gave a usable one).
struct Refusal {
    client: Option<String>,
    reason: String,
}

fn refuse(client: Option<&str>, reason: impl Into<String>) -> Refusal {
    Refusal { client: client.map(str::to_owned), reason: reason.into() }
}

/// A client's name: it is a key chunk and a map key, so letters, digits, '_' and '-'.
fn valid_client_name(name: &str) -> bool {
    (1..=32).contains(&name.len()) && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

impl Remotes {
    fn new(config: &BridgeConfig) -> Self {
        Self {
            clients: HashMap::new(),
            refusals_sent: 0,
            max_clients: config.commands.max_clients,
            max_lease_ms: config.commands.max_lease_ms,
            format: config.message_format,
        }
    }

    /// Checks a remote setpoint and sends it to the daemon under its client's connection.
    fn command(&mut self, instance: &str, sample: &Sample) -> Result<(), Refusal> {
        let key = sample.key_expr().as_str();
        let finger = key.rsplit('/').next().unwrap_or_default();
        let payload = sample.payload().to_bytes();
        let text = payload::decode(&payload).map_err(|e| refuse(None, e.to_string()))?;
        let command: JsonCommand =
            serde_json::from_str(text).map_err(|e| refuse(None, format!("not a command: {e}")))?;
        let client =
            command.client.as_deref().ok_or_else(|| refuse(None, "name the client: \"client\": \"planner\""))?;
        if !valid_client_name(client) {
            return Err(refuse(None, format!("client {client:?} is not 1 to 32 letters, digits, '_' or '-'")));
        }
        let at = Some(client);
        if command.finger.as_deref().is_some_and(|f| f != finger) {
            return Err(refuse(at, format!("the key names finger {finger:?}, the payload another")));
        }
        let (kind, value) = command.kind().map_err(|e| refuse(at, e.to_string()))?;
        if kind != setpoint_kind::VENT && !(1..=self.max_lease_ms).contains(&command.lease_ms) {
            return Err(refuse(
                at,
                format!(
                    "a remote setpoint needs a lease_ms of 1 to {} (it had {})",
                    self.max_lease_ms, command.lease_ms
                ),
            ));
        }
        if !self.clients.contains_key(client) {
            if self.clients.len() >= self.max_clients {
                return Err(refuse(at, format!("the bridge serves {} remote clients at most", self.max_clients)));
            }
            let hand = Hand::connect(instance).map_err(|e| refuse(at, e.to_string()))?;
            self.clients.insert(client.to_owned(), Remote { hand, last_heard: Instant::now() });
        }
        let remote = self.clients.get_mut(client).expect("inserted above");
        remote.last_heard = Instant::now();
        remote
            .hand
            .send(finger, kind, value, command.priority, command.lease_ms)
            .map(drop)
            .map_err(|e| refuse(at, e.to_string()))
    }

    /// Publishes a refusal on `softfinger/<instance>/refused/<client>` (`.../refused/unknown` when
    /// the command named no usable client).
    fn publish(&mut self, session: &zenoh::Session, instance: &str, refusal: Refusal) -> Result<(), BridgeError> {
        let client = refusal.client.unwrap_or_else(|| "unknown".into());
        tracing::debug!(client, reason = refusal.reason, "remote command refused");
        self.refusals_sent += 1;
        let wall_ns = (i128::from(softfinger_client::monotonic_ns()) + wall_offset_ns()).max(0) as u64;
        let message = json!({ "client": client, "reason": refusal.reason });
        session
            .put(keys::refused(instance, &client), stamped(self.format, self.refusals_sent, wall_ns, message))
            .encoding(self.format.encoding())
            .wait()
            .map_err(zenoh_error("put"))
    }

    /// The daemon's refusals of what the remote clients sent, as `(client, reason)`; a client whose
    /// daemon restarted is dropped (it connects again at its next command).
    fn refusals(&mut self) -> Vec<Refusal> {
        let mut out = Vec::new();
        self.clients.retain(|client, remote| match remote.hand.refusals() {
            Ok(None) => true,
            Ok(Some(e)) => {
                let restarted = matches!(e, ClientError::DaemonRestarted { .. });
                out.push(refuse(Some(client), e.to_string()));
                !restarted
            }
            Err(e) => {
                out.push(refuse(Some(client), e.to_string()));
                false
            }
        });
        out
    }

    /// Forgets the clients not heard from for longer than any lease they could hold.
    fn forget_silent(&mut self) {
        let silence = Duration::from_millis(u64::from(self.max_lease_ms)) + Duration::from_secs(1);
        self.clients.retain(|_, remote| remote.last_heard.elapsed() < silence);
    }
}

/// How often the bridge tries to reach a daemon that is not there.
const RECONNECT: Duration = Duration::from_millis(500);

/// Runs the bridge until `stop` is set. `ready` is called once the session is open and serving.
pub fn run(
    config: &BridgeConfig,
    stop: &Arc<AtomicBool>,
    ready: impl FnOnce(&zenoh::Session),
) -> Result<(), BridgeError> {
    let session = zenoh::open(config.zenoh_config()?).wait().map_err(zenoh_error("opening the session"))?;
    let instance = config.instance.as_str();
    let mut hand_out = Some(HandOut::connect(config, &session)?);
    let _alive =
        session.liveliness().declare_token(keys::bridge(instance)).wait().map_err(zenoh_error("liveliness token"))?;
    let setpoints: Option<Subscriber<FifoChannelHandler<Sample>>> = if config.accepts_commands() {
        let key = format!("{}/*", keys::setpoint_prefix(instance));
        Some(
            session
                .declare_subscriber(key)
                .with(zenoh::handlers::FifoChannel::new(SETPOINT_QUEUE))
                .wait()
                .map_err(zenoh_error("setpoint subscriber"))?,
        )
    } else {
        None
    };
    let mut remotes = Remotes::new(config);
    ready(&session);
    let mut last_attempt = Instant::now();
    let mut last_cleanup = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        match &setpoints {
            Some(subscriber) => {
                let mut next = subscriber.recv_timeout(POLL).map_err(zenoh_error("setpoints"))?;
                while let Some(sample) = next {
                    if let Err(refusal) = remotes.command(instance, &sample) {
                        remotes.publish(&session, instance, refusal)?;
                    }
                    next = subscriber.try_recv().map_err(zenoh_error("setpoints"))?;
                }
            }
            None => std::thread::sleep(POLL),
        }
        for refusal in remotes.refusals() {
            remotes.publish(&session, instance, refusal)?;
        }
        let restarted = match &mut hand_out {
            Some(out) => match out.forward() {
                Ok(epoch) => epoch.is_some_and(|e| e != out.hand.epoch()),
                Err(e) => {
                    tracing::warn!("reading the hand: {e}");
                    true
                }
            },
            None => false,
        };
        if restarted {
            tracing::info!("fingerd on {instance:?} restarted: connecting again");
            hand_out = None;
            remotes.clients.clear();
        }
        if hand_out.is_none() && last_attempt.elapsed() >= RECONNECT {
            last_attempt = Instant::now();
            match HandOut::connect(config, &session) {
                Ok(out) => hand_out = Some(out),
                Err(e) => tracing::debug!("fingerd on {instance:?} not reachable yet: {e}"),
            }
        }
        if last_cleanup.elapsed() >= Duration::from_secs(1) {
            last_cleanup = Instant::now();
            remotes.forget_silent();
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn client_names_are_key_chunks() {
        assert!(valid_client_name("planner-1_a"));
        for bad in ["", "a/b", "a*", "ü", &"x".repeat(33)] {
            assert!(!valid_client_name(bad), "{bad:?}");
        }
    }

    #[test]
    fn a_message_carries_its_count_and_time() {
        let text = serde_json::to_string(&Stamped { seq: 3, wall_ns: 7, message: json!({ "a": 1 }) }).unwrap();
        assert_eq!(text, r#"{"seq":3,"wall_ns":7,"a":1}"#);
    }
}
