//! The client library of fingerd: connect to a hand by instance, send setpoints and read the
//! daemon's verdict, read the status and the telemetry.

pub mod json;

use std::time::{Duration, Instant};

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
pub use softfinger_shared::{
    FingerName, PROTOCOL_VERSION, Setpoint, SetpointReply, Status, Telemetry, event, refusal, service, setpoint_kind,
};

/// Why a client call failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No daemon serves that instance.
    #[error(
        "no fingerd is running on instance {instance:?} (start one with `fingerd run --instance {instance}`; {detail})"
    )]
    NoDaemon { instance: String, detail: String },
    /// A daemon is there, alive to the system, but publishes nothing: stopped (SIGSTOP) or hung.
    #[error(
        "fingerd on {instance:?} is not responding (its process is alive but publishes no status: stopped or hung?)"
    )]
    NotResponding { instance: String },
    /// The daemon refused a setpoint, with its reason.
    #[error("refused by fingerd (code {code}): {reason}")]
    Refused { code: u8, reason: String },
    /// The daemon restarted since this client connected: its commands are refused until it
    /// connects again.
    #[error("fingerd on {instance:?} restarted since this client connected: connect again")]
    DaemonRestarted { instance: String },
    /// No answer in time.
    #[error("timed out waiting for {0}")]
    Timeout(String),
    /// Bad input to the library (a finger name, an instance name).
    #[error("{0}")]
    Input(String),
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The thread that renews a lease could not be started.
    #[error("starting the lease thread: {0}")]
    LeaseThread(#[source] std::io::Error),
    /// The thread that renews a lease ended before it started the stream.
    #[error("the lease thread died at start")]
    LeaseThreadDied,
    /// An iceoryx2 failure, with the port or service it happened on.
    #[error("iceoryx2 {what}: {source}")]
    Ipc {
        what: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl ClientError {
    /// A failure writing or reading `path`.
    pub fn io(path: &std::path::Path) -> impl Fn(Box<dyn std::error::Error + Send + Sync>) -> Self + '_ {
        move |source| Self::Io { path: path.display().to_string(), source }
    }
}

/// An iceoryx2 failure on `what`.
pub fn ipc<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl Fn(E) -> ClientError {
    move |e| ClientError::Ipc { what, source: Box::new(e) }
}

/// A daemon's service that could not be opened: no daemon serves the instance.
fn no_daemon<'a, E: std::fmt::Display>(instance: &'a str, service: &'a str) -> impl FnOnce(E) -> ClientError + 'a {
    move |e| ClientError::NoDaemon { instance: instance.to_owned(), detail: format!("{service}: {e}") }
}

/// Opens one of the daemon's publish-subscribe services; a missing one means no daemon.
fn open<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    instance: &str,
) -> Result<PortFactory<ipc::Service, T, ()>, ClientError> {
    let service_name = ServiceName::new(name).map_err(ipc("service name"))?;
    node.service_builder(&service_name).publish_subscribe::<T>().open().map_err(no_daemon(instance, name))
}

/// A connection to one hand.
pub struct Hand {
    node: Node<ipc::Service>,
    status: Subscriber<ipc::Service, Status, ()>,
    /// The daemon's events, as wake-ups: a new status, a verdict. Every wait of this connection
    /// sleeps on it and looks again at what it waits for.
    wake: iceoryx2::port::listener::Listener<ipc::Service>,
    /// Made at the first command: a monitor that only reads takes no command slot.
    commands: Option<CommandPorts>,
    client_id: u64,
    sequence: u64,
    /// The daemon's run this connection was made to (`Status::epoch`).
    epoch: u32,
    instance: String,
}

type PendingReply = iceoryx2::pending_response::PendingResponse<ipc::Service, Setpoint, (), SetpointReply, ()>;

/// Most commands a client keeps waiting for their verdicts; a stream that sends faster than it
/// reads forgets the verdicts of its oldest (the daemon still judges them).
const MAX_OUTSTANDING: usize = 8;
/// The longest a wait sleeps on the daemon's events before it looks again at what it waits for:
/// one status period. An event can be missed — a soak saw one `connect` in about 5700 sleep through
/// its whole 800 ms wait for the status while the daemon published it every 100 ms — and then costs
/// at most this.
const MISSED_WAKE_UP_BOUND: Duration = Duration::from_millis(100);
/// Most verdicts kept that nobody has asked for yet.
const MAX_UNCLAIMED: usize = 64;

/// The request-response client and the notifier that wakes the daemon.
struct CommandPorts {
    client: iceoryx2::port::client::Client<ipc::Service, Setpoint, (), SetpointReply, ()>,
    ready: iceoryx2::port::notifier::Notifier<ipc::Service>,
    /// Commands sent and not yet answered, oldest first, with their sequence numbers.
    pending: std::collections::VecDeque<(u64, PendingReply)>,
    /// Verdicts received and not yet claimed.
    answered: std::collections::VecDeque<SetpointReply>,
}

impl CommandPorts {
    fn open(node: &Node<ipc::Service>, instance: &str) -> Result<Self, ClientError> {
        let client = node
            .service_builder(&ServiceName::new(service::COMMAND).map_err(ipc("service name"))?)
            .request_response::<Setpoint, SetpointReply>()
            .open()
            .map_err(no_daemon(instance, service::COMMAND))?
            .client_builder()
            .create()
            .map_err(ipc("command client"))?;
        let ready = node
            .service_builder(&ServiceName::new(service::COMMAND_READY).map_err(ipc("service name"))?)
            .event()
            .open()
            .map_err(no_daemon(instance, service::COMMAND_READY))?
            .notifier_builder()
            .create()
            .map_err(ipc("command notifier"))?;
        Ok(Self {
            client,
            ready,
            pending: std::collections::VecDeque::with_capacity(MAX_OUTSTANDING),
            answered: std::collections::VecDeque::with_capacity(MAX_UNCLAIMED),
        })
    }

    /// Moves every verdict that has arrived from `pending` to `answered`.
    fn collect(&mut self) -> Result<(), ClientError> {
        let mut k = 0;
        while k < self.pending.len() {
            match self.pending[k].1.receive().map_err(ipc("verdicts"))? {
                Some(reply) => {
                    if self.answered.len() == MAX_UNCLAIMED {
                        self.answered.pop_front();
                    }
                    self.answered.push_back(*reply);
                    self.pending.remove(k);
                }
                None => k += 1,
            }
        }
        Ok(())
    }

    /// The verdict on `sequence`, if it has arrived.
    fn take(&mut self, sequence: u64) -> Option<SetpointReply> {
        let at = self.answered.iter().position(|r| r.sequence == sequence)?;
        self.answered.remove(at)
    }
}

/// The daemon's event service, as a listener.
fn events_listener(
    node: &Node<ipc::Service>,
    instance: &str,
) -> Result<iceoryx2::port::listener::Listener<ipc::Service>, ClientError> {
    node.service_builder(&ServiceName::new(service::EVENTS).map_err(ipc("service name"))?)
        .event()
        .open()
        .map_err(no_daemon(instance, service::EVENTS))?
        .listener_builder()
        .create()
        .map_err(ipc("event listener"))
}

/// A verdict as the caller's result.
fn outcome(reply: &SetpointReply, instance: &str) -> Result<(), ClientError> {
    match (reply.accepted, reply.reason_code) {
        (1, _) => Ok(()),
        (_, refusal::DAEMON_RESTARTED) => Err(ClientError::DaemonRestarted { instance: instance.to_owned() }),
        (_, code) => Err(ClientError::Refused { code, reason: reply.reason_text().to_owned() }),
    }
}

/// CLOCK_MONOTONIC, ns: what the daemon compares setpoint timestamps with.
pub fn monotonic_ns() -> u64 {
    nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC)
        .map_or(0, |t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
}

impl Hand {
    /// Opens the services of the daemon serving `instance` and learns its epoch.
    pub fn connect(instance: &str) -> Result<Self, ClientError> {
        let config = softfinger_shared::iceoryx_config(instance).map_err(|e| ClientError::Input(e.to_string()))?;
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .config(&config)
            .create::<ipc::Service>()
            .map_err(ipc("node"))?;
        let status = open::<Status>(&node, service::STATUS, instance)?
            .subscriber_builder()
            .create()
            .map_err(ipc("status subscriber"))?;
        let wake = events_listener(&node, instance)?;
        let client_id = (u64::from(std::process::id()) << 32) | (monotonic_ns() & 0xffff_ffff);
        let mut hand = Self {
            node,
            status,
            wake,
            commands: None,
            client_id,
            sequence: 0,
            epoch: 0,
            instance: instance.to_owned(),
        };
        hand.epoch = hand.wait_alive(Duration::from_millis(800))?;
        tracing::debug!(instance, client_id = format_args!("{:#x}", hand.client_id), epoch = hand.epoch, "connected");
        Ok(hand)
    }

    /// Waits for a status newer than the one the service kept (the services of a daemon that was
    /// killed can outlive it, and only a live daemon publishes a new status, ten times a second);
    /// returns its epoch.
    fn wait_alive(&self, timeout: Duration) -> Result<u32, ClientError> {
        let deadline = Instant::now() + timeout;
        let mut first_cycles = None;
        loop {
            while let Some(sample) = self.status.receive().map_err(ipc("status"))? {
                match first_cycles {
                    None => first_cycles = Some(sample.cycles),
                    Some(first) if sample.cycles > first => return Ok(sample.epoch),
                    Some(_) => {}
                }
            }
            // Looked once more after the last sleep: a status that came during it counts.
            if Instant::now() >= deadline {
                break;
            }
            self.sleep_until_woken(deadline)?;
        }
        if softfinger_shared::live_daemons(self.node.config()) > 0 {
            return Err(ClientError::NotResponding { instance: self.instance.clone() });
        }
        Err(ClientError::NoDaemon {
            instance: self.instance.clone(),
            detail: "its services exist but no daemon publishes a status (a killed daemon's leftovers?)".into(),
        })
    }

    pub fn client_id(&self) -> u64 {
        self.client_id
    }

    pub fn instance(&self) -> &str {
        &self.instance
    }

    /// The daemon's run this connection was made to; a daemon with another epoch refuses its
    /// commands (`ClientError::DaemonRestarted`).
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// Opens a telemetry stream.
    pub fn telemetry(&self) -> Result<Subscriber<ipc::Service, Telemetry, ()>, ClientError> {
        open::<Telemetry>(&self.node, service::TELEMETRY, &self.instance)?
            .subscriber_builder()
            .buffer_size(1024)
            .create()
            .map_err(ipc("telemetry subscriber"))
    }

    /// Opens the daemon's event service: wait for faults, status changes, restarts and shutdown
    /// instead of polling.
    pub fn events(&self) -> Result<Events, ClientError> {
        Ok(Events { listener: events_listener(&self.node, &self.instance)? })
    }

    /// The latest status, waiting up to `timeout` for one.
    pub fn status(&self, timeout: Duration) -> Result<Status, ClientError> {
        let deadline = Instant::now() + timeout;
        let mut latest = None;
        loop {
            while let Some(sample) = self.status.receive().map_err(ipc("status"))? {
                latest = Some(*sample);
            }
            if let Some(status) = latest {
                return Ok(status);
            }
            if Instant::now() >= deadline {
                return Err(ClientError::Timeout(format!("the status of instance {:?}", self.instance)));
            }
            self.sleep_until_woken(deadline)?;
        }
    }

    /// True if the latest status comes from another run of the daemon than this connection's.
    pub fn daemon_restarted(&self) -> Result<bool, ClientError> {
        Ok(self.status(Duration::from_millis(300))?.epoch != self.epoch)
    }

    /// The configuration the daemon runs with, every default written out, as TOML.
    pub fn config_toml(&self, timeout: Duration) -> Result<String, ClientError> {
        let client = self
            .node
            .service_builder(&ServiceName::new(service::CONFIG).map_err(ipc("service name"))?)
            .request_response::<softfinger_shared::ConfigRequest, softfinger_shared::ConfigText>()
            .open()
            .map_err(no_daemon(&self.instance, service::CONFIG))?
            .client_builder()
            .create()
            .map_err(ipc("config client"))?;
        let request = softfinger_shared::ConfigRequest { version: PROTOCOL_VERSION, _reserved: [0; 6] };
        let pending = client.send_copy(request).map_err(ipc("asking for the configuration"))?;
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(response) = pending.receive().map_err(ipc("the configuration"))? {
                return Ok(response.as_str().to_owned());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(ClientError::Timeout(format!("the configuration of instance {:?}", self.instance)));
            }
            self.sleep_until_woken(deadline)?;
        }
    }

    fn command_ports(&mut self) -> Result<&mut CommandPorts, ClientError> {
        if self.commands.is_none() {
            self.commands = Some(CommandPorts::open(&self.node, &self.instance)?);
        }
        Ok(self.commands.as_mut().expect("opened above"))
    }

    /// Sends a command without waiting for the verdict; returns its sequence number. `value` is
    /// the angle (deg) of an `ANGLE` setpoint, the pressure (kPa) of a `PRESSURE` one, and unused
    /// otherwise.
    pub fn send(
        &mut self,
        finger: &str,
        kind: u8,
        value: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Result<u64, ClientError> {
        let finger = FingerName::new(finger).map_err(|e| ClientError::Input(e.to_string()))?;
        // The ports first (the first command opens them, which may take a while): the stamp is taken
        // just before the send, as the daemon judges its age.
        let ports = self.command_ports()?;
        ports.collect()?;
        self.sequence += 1;
        let setpoint = Setpoint {
            version: PROTOCOL_VERSION,
            kind,
            priority,
            lease_ms,
            finger,
            client_id: self.client_id,
            sequence: self.sequence,
            timestamp_ns: monotonic_ns(),
            angle_deg: if kind == setpoint_kind::ANGLE { value } else { 0.0 },
            pressure_kpa: if kind == setpoint_kind::PRESSURE { value } else { 0.0 },
            epoch: self.epoch,
            _reserved: 0,
        };
        let sequence = self.sequence;
        let ports = self.commands.as_mut().expect("opened above");
        if ports.pending.len() == MAX_OUTSTANDING {
            ports.pending.pop_front();
        }
        let pending = ports.client.send_copy(setpoint).map_err(ipc("sending a command"))?;
        ports.pending.push_back((sequence, pending));
        ports.ready.notify().map_err(ipc("waking the daemon"))?;
        Ok(sequence)
    }

    /// Waits up to `timeout` for the verdict on command `sequence`, on the daemon's notification
    /// that it answered.
    pub fn verdict(&mut self, sequence: u64, timeout: Duration) -> Result<(), ClientError> {
        let deadline = Instant::now() + timeout;
        self.command_ports()?;
        loop {
            let ports = self.commands.as_mut().expect("opened above");
            ports.collect()?;
            if let Some(reply) = ports.take(sequence) {
                return outcome(&reply, &self.instance);
            }
            if Instant::now() >= deadline {
                return Err(ClientError::Timeout(format!("fingerd's verdict on command {sequence}")));
            }
            self.sleep_until_woken(deadline)?;
        }
    }

    /// Sleeps until the daemon raises an event (a status, a verdict, …) or `deadline` passes, or
    /// for `MISSED_WAKE_UP_BOUND` at most: what the caller waits for is looked at again then even
    /// if no event came.
    fn sleep_until_woken(&self, deadline: Instant) -> Result<(), ClientError> {
        let left = deadline.saturating_duration_since(Instant::now()).min(MISSED_WAKE_UP_BOUND);
        if !left.is_zero() {
            self.wake.timed_wait(|_| {}, left).map_err(ipc("waiting for the daemon"))?;
        }
        Ok(())
    }

    /// Sends a command (`value` as for `send`) and waits for its verdict.
    pub fn command(
        &mut self,
        finger: &str,
        kind: u8,
        value: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Result<(), ClientError> {
        let sequence = self.send(finger, kind, value, priority, lease_ms)?;
        let verdict = self.verdict(sequence, Duration::from_secs(1));
        tracing::debug!(finger, kind, value, priority, lease_ms, sequence, ?verdict, "command");
        verdict
    }

    /// Collects the verdicts that have arrived and returns the first refusal among them, if any
    /// (a restarted daemon first).
    pub fn refusals(&mut self) -> Result<Option<ClientError>, ClientError> {
        let instance = self.instance.clone();
        let Some(ports) = self.commands.as_mut() else { return Ok(None) };
        ports.collect()?;
        let mut refused = None;
        for reply in ports.answered.drain(..) {
            if let Err(e) = outcome(&reply, &instance)
                && (refused.is_none() || matches!(e, ClientError::DaemonRestarted { .. }))
            {
                refused = Some(e);
            }
        }
        Ok(refused)
    }
}

/// The daemon's events (`softfinger_shared::event`).
pub struct Events {
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
}

impl Events {
    /// Waits up to `timeout` for events; returns the ids that arrived (empty on timeout).
    pub fn wait(&self, timeout: Duration) -> Result<Vec<usize>, ClientError> {
        let mut ids = Vec::new();
        self.listener.timed_wait(|activation| ids.push(activation.id.as_value()), timeout).map_err(ipc("events"))?;
        Ok(ids)
    }

    /// The events that have arrived, without waiting.
    pub fn try_wait(&self) -> Result<Vec<usize>, ClientError> {
        let mut ids = Vec::new();
        self.listener.try_wait(|activation| ids.push(activation.id.as_value())).map_err(ipc("events"))?;
        Ok(ids)
    }
}

/// Streams a finger's angle under a lease: every `send` is a setpoint with the lease, and the lease
/// is renewed at least every quarter of it, so that the finger stays the client's while it streams
/// and falls to its safe action within one lease when the client stops (or dies).
pub struct Stream<'a> {
    hand: &'a mut Hand,
    finger: String,
    /// `setpoint_kind::ANGLE` or `setpoint_kind::PRESSURE`.
    kind: u8,
    priority: u8,
    lease_ms: u32,
    last_sent: Instant,
    /// The latest angle (deg) or pressure (kPa) sent.
    value: f64,
}

impl<'a> Stream<'a> {
    /// Starts streaming angles: the first setpoint's verdict is awaited, so a refusal is seen at once.
    pub fn start(
        hand: &'a mut Hand,
        finger: &str,
        angle_deg: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Result<Self, ClientError> {
        Self::start_kind(hand, finger, setpoint_kind::ANGLE, angle_deg, priority, lease_ms)
    }

    /// Starts streaming setpoints of `kind` (angles in degrees, or pressures in kPa).
    pub fn start_kind(
        hand: &'a mut Hand,
        finger: &str,
        kind: u8,
        value: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Result<Self, ClientError> {
        hand.command(finger, kind, value, priority, lease_ms)?;
        Ok(Self { hand, finger: finger.to_owned(), kind, priority, lease_ms, last_sent: Instant::now(), value })
    }

    /// Sends a new angle or pressure (and renews the lease); a refusal of an earlier one surfaces
    /// here.
    pub fn send(&mut self, value: f64) -> Result<(), ClientError> {
        if let Some(refused) = self.hand.refusals()? {
            return Err(refused);
        }
        self.value = value;
        self.hand.send(&self.finger, self.kind, value, self.priority, self.lease_ms)?;
        self.last_sent = Instant::now();
        Ok(())
    }

    /// Renews the lease if a quarter of it has passed since the last setpoint.
    pub fn keep_alive(&mut self) -> Result<(), ClientError> {
        if self.last_sent.elapsed() >= Duration::from_millis(u64::from(self.lease_ms) / 4) {
            self.send(self.value)?;
        }
        Ok(())
    }

    /// Gives the finger up: it goes to its safe action (vent).
    pub fn release(self) -> Result<(), ClientError> {
        self.hand.command(&self.finger, setpoint_kind::RELEASE, 0.0, self.priority, 0)
    }
}

/// A finger held (at an angle, or a pressure) under a lease that a thread of its own renews while
/// the handle lives: the finger
/// stays the client's as long as the handle exists (and the process with it), and goes to its safe
/// action within one lease when it does not. Dropping the handle releases the finger (it vents).
pub struct LeasedFinger {
    /// The angle or pressure to hold, as f64 bits.
    target_bits: std::sync::Arc<std::sync::atomic::AtomicU64>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    failure: std::sync::Arc<std::sync::Mutex<Option<ClientError>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl LeasedFinger {
    /// Takes `finger` to `angle_deg` at `priority` under a lease of `lease_ms`; fails at once if the
    /// daemon refuses the first setpoint.
    pub fn hold(
        instance: &str,
        finger: &str,
        angle_deg: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Result<Self, ClientError> {
        Self::hold_kind(instance, finger, setpoint_kind::ANGLE, angle_deg, priority, lease_ms)
    }

    /// Holds `finger` at a chamber pressure (kPa) instead of an angle.
    pub fn hold_pressure(
        instance: &str,
        finger: &str,
        pressure_kpa: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Result<Self, ClientError> {
        Self::hold_kind(instance, finger, setpoint_kind::PRESSURE, pressure_kpa, priority, lease_ms)
    }

    fn hold_kind(
        instance: &str,
        finger: &str,
        kind: u8,
        value: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Result<Self, ClientError> {
        use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
        use std::sync::{Arc, Mutex};
        let target_bits = Arc::new(AtomicU64::new(value.to_bits()));
        let stop = Arc::new(AtomicBool::new(false));
        let failure = Arc::new(Mutex::new(None));
        let (started_tx, started_rx) = std::sync::mpsc::channel();
        let (instance, finger) = (instance.to_owned(), finger.to_owned());
        let (bits, halt, failed) = (Arc::clone(&target_bits), Arc::clone(&stop), Arc::clone(&failure));
        let thread = std::thread::Builder::new()
            .name(format!("lease-{finger}"))
            .spawn(move || {
                // iceoryx2 ports stay on the thread that made them.
                let mut hand = match Hand::connect(&instance) {
                    Ok(hand) => hand,
                    Err(e) => return drop(started_tx.send(Err(e))),
                };
                let mut stream = match Stream::start_kind(
                    &mut hand,
                    &finger,
                    kind,
                    f64::from_bits(bits.load(Ordering::Relaxed)),
                    priority,
                    lease_ms,
                ) {
                    Ok(stream) => stream,
                    Err(e) => return drop(started_tx.send(Err(e))),
                };
                let _ = started_tx.send(Ok(()));
                let mut sent = stream.value;
                while !halt.load(Ordering::Relaxed) {
                    let angle = f64::from_bits(bits.load(Ordering::Relaxed));
                    let result = if angle == sent { stream.keep_alive() } else { stream.send(angle) };
                    sent = angle;
                    if let Err(e) = result {
                        *failed.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(2));
                }
                let _ = stream.release();
            })
            .map_err(ClientError::LeaseThread)?;
        match started_rx.recv() {
            Ok(Ok(())) => Ok(Self { target_bits, stop, failure, thread: Some(thread) }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(ClientError::LeaseThreadDied),
        }
    }

    /// A new angle (or pressure, for a handle from `hold_pressure`) for the finger.
    pub fn set(&self, value: f64) {
        self.target_bits.store(value.to_bits(), std::sync::atomic::Ordering::Relaxed);
    }

    /// Why the renewal stopped (a refusal, a lost daemon), if it did; told once.
    pub fn failure(&self) -> Option<ClientError> {
        self.failure.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

impl Drop for LeasedFinger {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}
