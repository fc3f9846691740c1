//! The client library of fingerd: connect to a hand by instance, send setpoints and read the
//! daemon's verdict, read the status and the telemetry, and notice a daemon that restarted or went
//! (`Hand`); or only command it, taking no status or telemetry slot (`Commander`).

mod error;
mod gate_link;
pub mod json;
mod watching;

use std::cell::{Cell, RefCell};
use std::time::{Duration, Instant};

pub use error::{ClientError, ipc};
use error::{opening, port};
pub use gate_link::GateLink;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use softfinger_shared::limits::{MAX_CLIENTS, MAX_CONFIG_CLIENTS, MAX_NODES, MAX_SUBSCRIBERS};
pub use softfinger_shared::{
    FingerName, PROTOCOL_VERSION, Setpoint, SetpointReply, Status, Telemetry, UNBOUND_EPOCH, event, refusal, service,
    setpoint_kind,
};
pub use watching::{Events, TelemetryStream};

/// Opens one of the daemon's publish-subscribe services; a missing one means no daemon.
fn open<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &'static str,
    instance: &str,
) -> Result<PortFactory<ipc::Service, T, ()>, ClientError> {
    let service_name = ServiceName::new(name).map_err(ipc("service name"))?;
    node.service_builder(&service_name).publish_subscribe::<T>().open().map_err(opening(instance, name))
}

/// A connection to one hand: over iceoryx2 for a process of the daemon's user, through the gate
/// (`GateLink`) for one of another user.
pub struct Hand {
    link: Link,
    /// What the statuses received so far say of the daemon's life.
    watch: DaemonWatch,
    client_id: u64,
    sequence: u64,
    /// The daemon's run this connection was made to (`Status::epoch`).
    epoch: u32,
    instance: String,
}

/// How a `Hand` reaches its daemon.
enum Link {
    Ipc(Box<IpcLink>),
    Gate(Box<RefCell<GateLink>>),
}

/// A hand's iceoryx2 ports.
struct IpcLink {
    node: Node<ipc::Service>,
    status: Subscriber<ipc::Service, Status, ()>,
    /// The daemon's events, as wake-ups: a new status, a verdict. Every wait of this connection
    /// sleeps on it and looks again at what it waits for.
    wake: iceoryx2::port::listener::Listener<ipc::Service>,
    /// Made at the first command: a monitor that only reads takes no command slot.
    commands: Option<CommandPorts>,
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

/// How long a daemon may publish no status (it publishes one every 100 ms) before a client looks
/// whether its process still lives: a client notices a dead daemon within this and a look.
const SILENCE_BEFORE_LOOKING: Duration = Duration::from_millis(250);
/// How often a client whose daemon is silent looks for its process (a look lists the instance's
/// iceoryx2 nodes).
const LOOK_INTERVAL: Duration = Duration::from_millis(50);
/// How long a daemon whose process lives may publish no status before its clients stop as from a
/// hung daemon (a SIGSTOP, a stall).
const SILENCE_BEFORE_GIVING_UP: Duration = Duration::from_secs(2);

/// The daemon's life as the statuses tell it: when one last came with new cycles, its epoch, the
/// latest status not yet returned by `Hand::status`.
struct DaemonWatch {
    heard: Cell<Instant>,
    cycles: Cell<u64>,
    epoch: Cell<u32>,
    looked: Cell<Instant>,
    unread: Cell<Option<Status>>,
}

impl DaemonWatch {
    fn new() -> Self {
        let now = Instant::now();
        Self {
            heard: Cell::new(now),
            cycles: Cell::new(0),
            epoch: Cell::new(0),
            looked: Cell::new(now),
            unread: Cell::new(None),
        }
    }

    /// Takes a status in: a daemon that counted cycles since the last is alive.
    fn saw(&self, status: &Status) {
        if status.cycles != self.cycles.get() || status.epoch != self.epoch.get() {
            self.heard.set(Instant::now());
        }
        self.cycles.set(status.cycles);
        self.epoch.set(status.epoch);
        self.unread.set(Some(*status));
    }
}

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
            .map_err(opening(instance, service::COMMAND))?
            .client_builder()
            .create()
            .map_err(port("command clients", MAX_CLIENTS, instance))?;
        let ready = node
            .service_builder(&ServiceName::new(service::COMMAND_READY).map_err(ipc("service name"))?)
            .event()
            .open()
            .map_err(opening(instance, service::COMMAND_READY))?
            .notifier_builder()
            .create()
            .map_err(port("command notifiers", MAX_CLIENTS, instance))?;
        Ok(Self {
            client,
            ready,
            pending: std::collections::VecDeque::with_capacity(MAX_OUTSTANDING),
            answered: std::collections::VecDeque::with_capacity(MAX_UNCLAIMED),
        })
    }

    /// Sends `setpoint` (forgetting the verdict of the oldest command kept waiting if there are
    /// `MAX_OUTSTANDING`) and wakes the daemon.
    fn send(&mut self, setpoint: Setpoint) -> Result<(), ClientError> {
        if self.pending.len() == MAX_OUTSTANDING {
            self.pending.pop_front();
        }
        let pending = self.client.send_copy(setpoint).map_err(ipc("sending a command"))?;
        self.pending.push_back((setpoint.sequence, pending));
        self.ready.notify().map_err(ipc("waking the daemon"))?;
        Ok(())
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
        .map_err(opening(instance, service::EVENTS))?
        .listener_builder()
        .create()
        .map_err(port("event listeners", MAX_NODES, instance))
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

/// A command to the daemon, stamped now; `value` as for `Hand::send`.
fn setpoint(
    finger: FingerName,
    kind: u8,
    value: f64,
    priority: u8,
    lease_ms: u32,
    (client_id, sequence): (u64, u64),
    epoch: u32,
) -> Setpoint {
    Setpoint {
        version: PROTOCOL_VERSION,
        kind,
        priority,
        lease_ms,
        finger,
        client_id,
        sequence,
        timestamp_ns: monotonic_ns(),
        angle_deg: if kind == setpoint_kind::ANGLE { value } else { 0.0 },
        pressure_kpa: if kind == setpoint_kind::PRESSURE { value } else { 0.0 },
        epoch,
        _reserved: 0,
    }
}

/// A client's iceoryx2 node on `instance`.
fn client_node(instance: &str) -> Result<Node<ipc::Service>, ClientError> {
    let config = softfinger_shared::iceoryx_config(instance).map_err(|e| ClientError::Input(e.to_string()))?;
    if let Some(lacking) = softfinger_shared::shared_memory::lacking(softfinger_shared::shared_memory::CLIENT_NEEDS) {
        return Err(lacking.into());
    }
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .config(&config)
        .create::<ipc::Service>()
        .map_err(error::node(instance))
}

/// A client id: the process and the clock's low bits, so that two connections of one process differ.
fn new_client_id() -> u64 {
    (u64::from(std::process::id()) << 32) | (monotonic_ns() & 0xffff_ffff)
}

impl Hand {
    /// Opens the services of the daemon serving `instance` (or its gate) and learns its epoch.
    pub fn connect(instance: &str) -> Result<Self, ClientError> {
        let link = match GateLink::for_instance(instance)? {
            Some(link) => Link::Gate(Box::new(RefCell::new(link))),
            None => {
                let node = client_node(instance)?;
                let status = open::<Status>(&node, service::STATUS, instance)?
                    .subscriber_builder()
                    .create()
                    .map_err(port("status subscribers", MAX_SUBSCRIBERS, instance))?;
                let wake = events_listener(&node, instance)?;
                Link::Ipc(Box::new(IpcLink { node, status, wake, commands: None }))
            }
        };
        let client_id = new_client_id();
        let mut hand =
            Self { link, watch: DaemonWatch::new(), client_id, sequence: 0, epoch: 0, instance: instance.to_owned() };
        hand.epoch = hand.wait_alive(Duration::from_millis(800))?;
        tracing::debug!(instance, client_id = format_args!("{:#x}", hand.client_id), epoch = hand.epoch, "connected");
        Ok(hand)
    }

    /// Waits for a status newer than the one the service kept (the services of a daemon that was
    /// killed can outlive it, and only a live daemon publishes a new status, ten times a second);
    /// returns its epoch. Through the gate, the first status is a live daemon's.
    fn wait_alive(&self, timeout: Duration) -> Result<u32, ClientError> {
        let own = match &self.link {
            Link::Ipc(own) => own,
            Link::Gate(link) => {
                return match link.borrow_mut().status(timeout) {
                    Ok(status) => {
                        self.watch.saw(&status);
                        Ok(status.epoch)
                    }
                    Err(ClientError::Timeout(_)) => Err(ClientError::NotResponding { instance: self.instance.clone() }),
                    Err(e) => Err(e),
                };
            }
        };
        let deadline = Instant::now() + timeout;
        let mut first_cycles = None;
        loop {
            while let Some(sample) = own.status.receive().map_err(ipc("status"))? {
                self.watch.saw(&sample);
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
        if softfinger_shared::live_daemons(own.node.config()) > 0 {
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
    pub fn telemetry(&self) -> Result<TelemetryStream, ClientError> {
        match &self.link {
            Link::Ipc(own) => Ok(TelemetryStream::over_ipc(
                open::<Telemetry>(&own.node, service::TELEMETRY, &self.instance)?
                    .subscriber_builder()
                    .buffer_size(1024)
                    .create()
                    .map_err(port("telemetry subscribers", MAX_SUBSCRIBERS, &self.instance))?,
            )),
            Link::Gate(link) => {
                let mut own = link.borrow().again()?;
                own.watch_telemetry()?;
                Ok(TelemetryStream::through_gate(own))
            }
        }
    }

    /// Opens the daemon's event service: wait for faults, status changes, restarts and shutdown
    /// instead of polling.
    pub fn events(&self) -> Result<Events, ClientError> {
        match &self.link {
            Link::Ipc(own) => Ok(Events::over_ipc(events_listener(&own.node, &self.instance)?)),
            Link::Gate(link) => Ok(Events::through_gate(link.borrow().again()?)),
        }
    }

    /// Reads the statuses that have arrived into the watch.
    fn read_statuses(&self) -> Result<(), ClientError> {
        match &self.link {
            Link::Ipc(own) => {
                while let Some(sample) = own.status.receive().map_err(ipc("status"))? {
                    self.watch.saw(&sample);
                }
            }
            Link::Gate(link) => {
                for status in link.borrow_mut().statuses()? {
                    self.watch.saw(&status);
                }
            }
        }
        Ok(())
    }

    /// The latest status not returned before, waiting up to `timeout` for one.
    pub fn status(&self, timeout: Duration) -> Result<Status, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.read_statuses()?;
            if let Some(status) = self.watch.unread.take() {
                return Ok(status);
            }
            if Instant::now() >= deadline {
                return Err(ClientError::Timeout(format!("the status of instance {:?}", self.instance)));
            }
            self.sleep_until_woken(deadline)?;
        }
    }

    /// Whether the daemon this connection was made to still serves: `DaemonRestarted` once a status
    /// of another run came, `DaemonGone` once it has published nothing for
    /// `SILENCE_BEFORE_LOOKING` and its process has ended, `NotResponding` once its process lives
    /// but has published nothing for `SILENCE_BEFORE_GIVING_UP`. Through the gate, a closed
    /// connection tells a daemon gone or restarted at once. Costs a look at the statuses
    /// received; streaming and recording clients call it as often as they like.
    pub fn check_daemon(&self) -> Result<(), ClientError> {
        self.read_statuses()?;
        if self.watch.epoch.get() != self.epoch {
            return Err(ClientError::DaemonRestarted { instance: self.instance.clone() });
        }
        let silent = self.watch.heard.get().elapsed();
        if silent < SILENCE_BEFORE_LOOKING || self.watch.looked.get().elapsed() < LOOK_INTERVAL {
            return Ok(());
        }
        self.watch.looked.set(Instant::now());
        if let Link::Ipc(own) = &self.link
            && softfinger_shared::live_daemons(own.node.config()) == 0
        {
            return Err(ClientError::DaemonGone { instance: self.instance.clone() });
        }
        if silent >= SILENCE_BEFORE_GIVING_UP {
            return Err(ClientError::NotResponding { instance: self.instance.clone() });
        }
        Ok(())
    }

    /// The configuration the daemon runs with, every default written out, as TOML.
    pub fn config_toml(&self, timeout: Duration) -> Result<String, ClientError> {
        let own = match &self.link {
            Link::Ipc(own) => own,
            Link::Gate(link) => return link.borrow_mut().config_toml(timeout),
        };
        let client = own
            .node
            .service_builder(&ServiceName::new(service::CONFIG).map_err(ipc("service name"))?)
            .request_response::<softfinger_shared::ConfigRequest, softfinger_shared::ConfigText>()
            .open()
            .map_err(opening(&self.instance, service::CONFIG))?
            .client_builder()
            .create()
            .map_err(port("configuration clients", MAX_CONFIG_CLIENTS, &self.instance))?;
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
        let (client_id, epoch) = (self.client_id, self.epoch);
        let stamp = |sequence| setpoint(finger, kind, value, priority, lease_ms, (client_id, sequence), epoch);
        self.sequence += 1;
        let sequence = self.sequence;
        match &mut self.link {
            Link::Ipc(own) => {
                // The ports first (the first command opens them, which may take a while): the
                // stamp is taken just before the send, as the daemon judges its age.
                let ports = own.command_ports(&self.instance)?;
                ports.collect()?;
                ports.send(stamp(sequence))?;
            }
            Link::Gate(link) => link.get_mut().send(&stamp(sequence))?,
        }
        Ok(sequence)
    }

    /// Waits up to `timeout` for the verdict on command `sequence`, on the daemon's notification
    /// that it answered.
    pub fn verdict(&mut self, sequence: u64, timeout: Duration) -> Result<(), ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            let reply = match &mut self.link {
                Link::Ipc(own) => {
                    let ports = own.command_ports(&self.instance)?;
                    ports.collect()?;
                    ports.take(sequence)
                }
                Link::Gate(link) => match link.get_mut().verdict(sequence, timeout) {
                    Ok(reply) => Some(reply),
                    Err(ClientError::Timeout(_)) => None,
                    Err(e) => return Err(e),
                },
            };
            if let Some(reply) = reply {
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
        if left.is_zero() {
            return Ok(());
        }
        match &self.link {
            Link::Ipc(own) => {
                interruptible(own.wake.timed_wait(|_| {}, left)).map_err(ipc("waiting for the daemon"))?;
                Ok(())
            }
            Link::Gate(link) => link.borrow_mut().sleep(Instant::now() + left),
        }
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
        let replies: Vec<SetpointReply> = match &mut self.link {
            Link::Ipc(own) => {
                let Some(ports) = own.commands.as_mut() else { return Ok(None) };
                ports.collect()?;
                ports.answered.drain(..).collect()
            }
            Link::Gate(link) => link.get_mut().replies()?,
        };
        let mut refused = None;
        for reply in replies {
            if let Err(e) = outcome(&reply, &self.instance)
                && (refused.is_none() || matches!(e, ClientError::DaemonRestarted { .. }))
            {
                refused = Some(e);
            }
        }
        Ok(refused)
    }
}

impl IpcLink {
    fn command_ports(&mut self, instance: &str) -> Result<&mut CommandPorts, ClientError> {
        if self.commands.is_none() {
            self.commands = Some(CommandPorts::open(&self.node, instance)?);
        }
        Ok(self.commands.as_mut().expect("opened above"))
    }
}

/// How long a `Commander` waits for a verdict before it looks whether the daemon lives.
const COMMANDER_VERDICT_TIMEOUT: Duration = Duration::from_secs(1);
/// How often a `Commander` looks for its verdict (it has no event listener to wake it).
const COMMANDER_POLL: Duration = Duration::from_millis(1);

/// A connection that only commands (`fingerctl set`, `vent`, `clear-fault`, `hold-pressure`): it
/// takes no status, telemetry or event slot, so that a hand watched by as many observers as the
/// daemon allows can still be commanded, vented above all. Its commands are for whichever run of
/// the daemon answers them (`UNBOUND_EPOCH`) and so carry no lease: a client that streams or holds
/// a finger under a lease watches the status, and is a `Hand`. A process of another user than the
/// daemon's commands through the gate (`GateLink`).
pub struct Commander {
    route: Route,
    client_id: u64,
    sequence: u64,
    instance: String,
}

/// How a `Commander` reaches its daemon.
enum Route {
    Ipc(Box<(Node<ipc::Service>, CommandPorts)>),
    Gate(Box<GateLink>),
}

impl Commander {
    /// Opens the command ports of the daemon serving `instance`, or its gate.
    pub fn connect(instance: &str) -> Result<Self, ClientError> {
        let route = match GateLink::for_instance(instance)? {
            Some(link) => Route::Gate(Box::new(link)),
            None => {
                let node = client_node(instance)?;
                let ports = CommandPorts::open(&node, instance)?;
                if softfinger_shared::live_daemons(node.config()) == 0 {
                    return Err(ClientError::NoDaemon {
                        instance: instance.to_owned(),
                        detail: "its services exist but no daemon holds them (a killed daemon's leftovers?)".into(),
                    });
                }
                Route::Ipc(Box::new((node, ports)))
            }
        };
        Ok(Self { route, client_id: new_client_id(), sequence: 0, instance: instance.to_owned() })
    }

    /// Sends a command (`value` as for `Hand::send`) and waits for its verdict.
    pub fn command(&mut self, finger: &str, kind: u8, value: f64, priority: u8) -> Result<(), ClientError> {
        let finger = FingerName::new(finger).map_err(|e| ClientError::Input(e.to_string()))?;
        self.command_named(finger, kind, value, priority)
    }

    /// Vents every finger of the hand (`FingerName::ALL`).
    pub fn vent_all(&mut self) -> Result<(), ClientError> {
        self.command_named(FingerName::ALL, setpoint_kind::VENT, 0.0, 255)
    }

    fn command_named(&mut self, finger: FingerName, kind: u8, value: f64, priority: u8) -> Result<(), ClientError> {
        self.sequence += 1;
        let sequence = self.sequence;
        let command = setpoint(finger, kind, value, priority, 0, (self.client_id, sequence), UNBOUND_EPOCH);
        let verdict = match &mut self.route {
            Route::Ipc(ipc) => verdict_over_ipc(&ipc.0, &mut ipc.1, command, &self.instance),
            Route::Gate(link) => {
                link.send(&command)?;
                link.verdict(sequence, COMMANDER_VERDICT_TIMEOUT).and_then(|reply| outcome(&reply, &self.instance))
            }
        };
        tracing::debug!(finger = finger.as_str(), kind, value, priority, sequence, ?verdict, "command");
        verdict
    }
}

/// Sends `command` on the command ports and waits for its verdict.
fn verdict_over_ipc(
    node: &Node<ipc::Service>,
    ports: &mut CommandPorts,
    command: Setpoint,
    instance: &str,
) -> Result<(), ClientError> {
    ports.send(command)?;
    let deadline = Instant::now() + COMMANDER_VERDICT_TIMEOUT;
    loop {
        ports.collect()?;
        if let Some(reply) = ports.take(command.sequence) {
            return outcome(&reply, instance);
        }
        if Instant::now() >= deadline {
            return Err(if softfinger_shared::live_daemons(node.config()) == 0 {
                ClientError::DaemonGone { instance: instance.to_owned() }
            } else {
                ClientError::NotResponding { instance: instance.to_owned() }
            });
        }
        std::thread::sleep(COMMANDER_POLL);
    }
}

/// The status of the daemon serving `instance`, through the gate for a process of another user,
/// else over a `Hand`.
pub fn read_status(instance: &str, timeout: Duration) -> Result<Status, ClientError> {
    match GateLink::for_instance(instance)? {
        Some(mut link) => link.status(timeout),
        None => Hand::connect(instance)?.status(timeout),
    }
}

/// A wait on a listener that a signal cut short is a wait that ended early: the caller, which looks
/// again at what it waits for, decides what the signal means (a recorder stops on SIGINT).
fn interruptible(wait: Result<u64, ListenerWaitError>) -> Result<u64, ListenerWaitError> {
    match wait {
        Err(ListenerWaitError::InterruptSignal) => Ok(0),
        other => other,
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
        self.hand.check_daemon()?;
        if let Some(refused) = self.hand.refusals()? {
            return Err(refused);
        }
        self.value = value;
        self.hand.send(&self.finger, self.kind, value, self.priority, self.lease_ms)?;
        self.last_sent = Instant::now();
        Ok(())
    }

    /// Renews the lease if a quarter of it has passed since the last setpoint; fails as `send`
    /// does, and as `Hand::check_daemon` on a daemon that restarted or went.
    pub fn keep_alive(&mut self) -> Result<(), ClientError> {
        self.hand.check_daemon()?;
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
