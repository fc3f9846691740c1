//! The comms thread: it owns every iceoryx2 port and speaks the wire for the daemon's core
//! (`core`). An iceoryx2 WaitSet wakes it when a client notifies `command_ready` after sending a
//! command, and on a 1 ms interval. On a wake it answers every pending command (request-response:
//! each verdict reaches only its client); on the interval it also runs the core's tick (lapsed
//! leases, the loop's telemetry, faults, owners), refuses protocol-1 setpoints, publishes the status
//! (ten times a second, the latest kept for late subscribers) and removes what dead clients left.
//! On every wake it also serves the gate (`gate`): other users' connections, their setpoints judged
//! by the same core, the status, telemetry and events copied to them. Nothing on the command path
//! sleeps. The daemon creates every service with explicit QoS; clients open them.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use softfinger_shared::limits::{MAX_CLIENTS, MAX_CONFIG_CLIENTS, MAX_NODES, MAX_PENDING_COMMANDS, MAX_SUBSCRIBERS};
use softfinger_shared::{
    CONFIG_TEXT_LEN, ConfigRequest, ConfigText, LegacySetpoint, PROTOCOL_VERSION, Setpoint, SetpointReply, Status,
    Telemetry, event, iceoryx_config, refusal, service, text_field,
};

use crate::daemon::arbiter::ClientPort;
use crate::daemon::core::{Core, Outbox, reply};
use crate::daemon::files::{self, NotOwned};
use crate::daemon::gate::{Gate, GateError, Opened};
use crate::daemon::housekeeping::Report;
use crate::rt::clock::Clock;
use crate::rt::thread::StatsOutput;

/// The comms thread's interval: telemetry reaches subscribers within it, and leases, faults and
/// protocol-1 setpoints are looked at on it.
pub const TICK: Duration = Duration::from_millis(1);
/// How often the status is published, in ticks (100 ms).
const STATUS_TICKS: u64 = 100;
/// How often the loop's statistics are logged, in ticks (10 s).
const STATS_LOG_TICKS: u64 = 10_000;
/// How often what dead clients left behind is removed, in ticks (5 s).
const CLEANUP_TICKS: u64 = 5_000;
/// A wait of the comms thread longer than this is a pause of the daemon, logged (its waits last a
/// tick, ten at most).
const PAUSE_NS: u64 = 500_000_000;

/// What a protocol-1 client is told about each of its setpoints.
const RETIRED: &str = "protocol 1 (pub-sub `setpoint`) is retired: send requests on `command` (protocol 2)";

/// The daemon's iceoryx2 node and ports.
pub struct Ports {
    instance: String,
    node: Node<ipc::Service>,
    commands: Server<ipc::Service, Setpoint, (), SetpointReply, ()>,
    /// The command service, whose connected clients tell which ports' state to keep.
    command_service:
        iceoryx2::service::port_factory::request_response::PortFactory<ipc::Service, Setpoint, (), SetpointReply, ()>,
    command_ready: Listener<ipc::Service>,
    config: Server<ipc::Service, ConfigRequest, (), ConfigText, ()>,
    legacy_setpoints: Subscriber<ipc::Service, LegacySetpoint, ()>,
    legacy_replies: Publisher<ipc::Service, SetpointReply, ()>,
    telemetry: Publisher<ipc::Service, Telemetry, ()>,
    status: Publisher<ipc::Service, Status, ()>,
    events: Notifier<ipc::Service>,
}

impl Ports {
    /// The instance's iceoryx2 configuration.
    pub fn config(&self) -> &iceoryx2::config::Config {
        self.node.config()
    }
}

/// Creates the services of `instance` with the daemon's QoS, after removing what dead processes of
/// the instance left. A service that outlived its daemon because a client still holds it is opened
/// again with the same QoS (only the daemon ever creates them, so the QoS always agree).
pub fn create(instance: &str) -> Result<Ports, CommsError> {
    let config = iceoryx_config(instance)?;
    softfinger_shared::remove_dead_nodes(&config);
    if softfinger_shared::live_daemons(&config) > 0 {
        return Err(CommsError::AlreadyRunning { instance: instance.to_owned() });
    }
    files::check_owned(&config).map_err(|source| CommsError::NotOwned { instance: instance.to_owned(), source })?;
    if let Some(lacking) = softfinger_shared::shared_memory::lacking(softfinger_shared::shared_memory::DAEMON_NEEDS) {
        return Err(CommsError::NoSharedMemory { instance: instance.to_owned(), lacking });
    }
    let node_name = NodeName::new(service::DAEMON_NODE).map_err(fail("node name", instance))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .config(&config)
        .create::<ipc::Service>()
        .map_err(fail("node", instance))?;
    files::keep_to_user(&config).map_err(fail("node counter", instance))?;
    let name = |s: &'static str| ServiceName::new(s).map_err(fail(s, instance));
    let command_service = node
        .service_builder(&name(service::COMMAND)?)
        .request_response::<Setpoint, SetpointReply>()
        .max_clients(MAX_CLIENTS)
        .max_servers(1)
        .max_nodes(MAX_NODES)
        .max_active_requests_per_client(MAX_PENDING_COMMANDS)
        .max_response_buffer_size(2)
        .max_loaned_requests(2)
        .enable_safe_overflow_for_requests(true)
        .enable_safe_overflow_for_responses(true)
        .enable_fire_and_forget_requests(true)
        .open_or_create()
        .map_err(fail(service::COMMAND, instance))?;
    let ready_service = node
        .service_builder(&name(service::COMMAND_READY)?)
        .event()
        .max_notifiers(MAX_CLIENTS)
        .max_listeners(1)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(fail(service::COMMAND_READY, instance))?;
    let config_service = node
        .service_builder(&name(service::CONFIG)?)
        .request_response::<ConfigRequest, ConfigText>()
        .max_clients(MAX_CONFIG_CLIENTS)
        .max_servers(1)
        .max_nodes(MAX_NODES)
        .max_active_requests_per_client(1)
        .max_response_buffer_size(1)
        .max_borrowed_responses_per_pending_response(1)
        .open_or_create()
        .map_err(fail(service::CONFIG, instance))?;
    let legacy_service = node
        .service_builder(&name(service::SETPOINT)?)
        .publish_subscribe::<LegacySetpoint>()
        .max_publishers(MAX_CLIENTS)
        .max_subscribers(1)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(64)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(fail(service::SETPOINT, instance))?;
    let legacy_reply_service = node
        .service_builder(&name(service::SETPOINT_REPLY)?)
        .publish_subscribe::<SetpointReply>()
        .max_publishers(1)
        .max_subscribers(MAX_CLIENTS)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(64)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(fail(service::SETPOINT_REPLY, instance))?;
    let telemetry_service = node
        .service_builder(&name(service::TELEMETRY)?)
        .publish_subscribe::<Telemetry>()
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(1024)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(fail(service::TELEMETRY, instance))?;
    let status_service = node
        .service_builder(&name(service::STATUS)?)
        .publish_subscribe::<Status>()
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(4)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(fail(service::STATUS, instance))?;
    let event_service = node
        .service_builder(&name(service::EVENTS)?)
        .event()
        .max_notifiers(1)
        .max_listeners(MAX_NODES)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(fail(service::EVENTS, instance))?;
    Ok(Ports {
        commands: command_service
            .server_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(fail(service::COMMAND, instance))?,
        command_service,
        command_ready: ready_service.listener_builder().create().map_err(fail(service::COMMAND_READY, instance))?,
        config: config_service
            .server_builder()
            .max_loaned_responses_per_request(1)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(fail(service::CONFIG, instance))?,
        legacy_setpoints: legacy_service.subscriber_builder().create().map_err(fail(service::SETPOINT, instance))?,
        legacy_replies: legacy_reply_service
            .publisher_builder()
            .create()
            .map_err(fail(service::SETPOINT_REPLY, instance))?,
        telemetry: telemetry_service
            .publisher_builder()
            .max_loaned_samples(4)
            .create()
            .map_err(fail(service::TELEMETRY, instance))?,
        status: status_service.publisher_builder().create().map_err(fail(service::STATUS, instance))?,
        events: event_service.notifier_builder().create().map_err(fail(service::EVENTS, instance))?,
        node,
        instance: instance.to_owned(),
    })
}

/// Why the daemon's services could not be set up or served.
#[derive(Debug, thiserror::Error)]
pub enum CommsError {
    #[error("instance {instance:?} already has a running fingerd")]
    AlreadyRunning { instance: String },
    #[error("the services of instance {instance:?} cannot be made: {lacking}")]
    NoSharedMemory { instance: String, lacking: softfinger_shared::shared_memory::Lacking },
    #[error(transparent)]
    Instance(#[from] softfinger_shared::InstanceNameError),
    #[error("instance {instance:?}: {source}")]
    NotOwned {
        instance: String,
        #[source]
        source: NotOwned,
    },
    #[error("the gate of instance {instance:?}: {source}")]
    Gate {
        instance: String,
        #[source]
        source: GateError,
    },
    #[error("iceoryx2 {what} of instance {instance:?}: {source}")]
    Iceoryx {
        what: &'static str,
        instance: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// `failure` as a `map_err` argument.
fn fail<'a, E: std::error::Error + Send + Sync + 'static>(
    what: &'static str,
    instance: &'a str,
) -> impl FnOnce(E) -> CommsError + 'a {
    move |e| failure(what, instance, e)
}

fn failure(what: &'static str, instance: &str, error: impl std::error::Error + Send + Sync + 'static) -> CommsError {
    CommsError::Iceoryx { what, instance: instance.to_owned(), source: Box::new(error) }
}

/// Errors on the comms thread: counted and logged by the caller, never fatal to the loop.
#[derive(Debug, Default, Clone, Copy)]
pub struct CommsCounters {
    pub send_errors: u64,
    pub receive_errors: u64,
}

/// Opens the gate of `instance` in the socket folder (`softfinger_shared::gate::socket_dir`), once
/// `create` has made sure that no other daemon serves the instance.
pub fn open_gate(instance: &str) -> Result<(Gate, Opened), CommsError> {
    Gate::open(&softfinger_shared::gate::socket_dir(), instance)
        .map_err(|source| CommsError::Gate { instance: instance.to_owned(), source })
}

/// The core's outbox on the wire: telemetry on its publisher and the gate, events on the notifier
/// and the gate, reports to the housekeeping thread; a failed send is counted.
struct Wire<'a> {
    ports: &'a Ports,
    gate: &'a mut Gate,
    log: &'a std::sync::mpsc::Sender<Report>,
    counters: &'a mut CommsCounters,
}

impl Outbox for Wire<'_> {
    fn telemetry(&mut self, sample: &Telemetry) {
        if self.ports.telemetry.send_copy(*sample).is_err() {
            self.counters.send_errors += 1;
        }
        self.gate.telemetry(sample);
    }

    fn event(&mut self, id: usize) {
        notify(self.ports, id, self.counters);
        self.gate.event(id);
    }

    fn report(&mut self, report: Report) {
        let _ = self.log.send(report);
    }
}

/// Serves `core` until `stop` is raised, on `clock` (the loop's); the loop's statistics reach the
/// status and the log, and the log's lines go to `log`. Fails only if the WaitSet cannot be set up.
pub fn serve<C: Clock>(
    ports: &Ports,
    gate: &mut Gate,
    core: &mut Core,
    stats: &mut StatsOutput,
    log: &std::sync::mpsc::Sender<Report>,
    clock: &C,
    stop: &AtomicBool,
) -> Result<CommsCounters, CommsError> {
    let mut counters = CommsCounters::default();
    let instance = ports.instance.as_str();
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(fail("waitset", instance))?;
    let ready = waitset.attach_notification(&ports.command_ready).map_err(fail("waitset", instance))?;
    let tick = waitset.attach_interval(TICK).map_err(fail("waitset", instance))?;
    let mut ticks: u64 = 0;
    let mut last_wake_ns = clock.now_ns();
    notify(ports, event::STARTED, &mut counters);
    while !stop.load(Ordering::Relaxed) {
        let (mut woken, mut ticked) = (false, false);
        let waited = waitset.wait_and_process_once_with_timeout(
            |id| {
                woken |= id.has_event_from(&ready);
                ticked |= id.has_event_from(&tick);
                CallbackProgression::Continue
            },
            10 * TICK,
        );
        if waited.is_err() {
            counters.receive_errors += 1;
            ticked = true;
        }
        if woken && ports.command_ready.try_wait(|_| {}).is_err() {
            counters.receive_errors += 1;
        }
        // Commands are answered on every wake, whoever woke the thread: a client that sends
        // without notifying is still served within a tick.
        answer_commands(ports, gate, core, log, clock, &mut counters);
        answer_gate(ports, gate, core, log, clock, &mut counters);
        let now = clock.now_ns();
        if now.saturating_sub(last_wake_ns) > PAUSE_NS {
            let _ = log.send(Report::Paused { ms: (now - last_wake_ns) / 1_000_000 });
        }
        last_wake_ns = now;
        if !ticked {
            gate.flush();
            continue;
        }
        ticks += 1;
        refuse_legacy_setpoints(ports, core.epoch(), &mut counters);
        answer_config_requests(ports, &core.template().config_toml, &mut counters);
        core.tick(now, &mut Wire { ports, gate: &mut *gate, log, counters: &mut counters });
        if ticks % CLEANUP_TICKS == 0 {
            // Clients that died (SIGKILL, a crash) leave their nodes' files behind.
            softfinger_shared::remove_dead_nodes(ports.node.config());
            let connected = connected_clients(ports);
            core.forget_ports(|port| match port {
                ClientPort::Ipc(_) => connected.contains(&port),
                ClientPort::Gate(id) => gate.connected(id),
            });
        }
        if ticks % STATS_LOG_TICKS == 0 {
            let _ = log.send(Report::Stats(*stats.read()));
        }
        if ticks % STATUS_TICKS == 1 {
            let status = core.status(now, stats.read());
            if ports.status.send_copy(status).is_err() {
                counters.send_errors += 1;
            }
            gate.status(&status);
            notify(ports, event::STATUS_PUBLISHED, &mut counters);
        }
        gate.flush();
    }
    notify(ports, event::SHUTDOWN, &mut counters);
    gate.event(event::SHUTDOWN);
    gate.shut_down();
    Ok(counters)
}

/// The client ports connected to the command service now.
fn connected_clients(ports: &Ports) -> Vec<ClientPort> {
    let mut connected = Vec::new();
    ports.command_service.dynamic_config().list_clients(|client| {
        connected.push(ClientPort::Ipc(client.client_id.value()));
        CallbackProgression::Continue
    });
    connected
}

fn notify(ports: &Ports, id: usize, counters: &mut CommsCounters) {
    if ports.events.notify_with_custom_event_id(EventId::new(id)).is_err() {
        counters.send_errors += 1;
    }
}

/// Judges every command waiting on the server, each at the time it is taken (a receive may first
/// connect to a new client), answers each on its own request, and tells waiting clients that
/// verdicts are there.
fn answer_commands<C: Clock>(
    ports: &Ports,
    gate: &mut Gate,
    core: &mut Core,
    log: &std::sync::mpsc::Sender<Report>,
    clock: &C,
    counters: &mut CommsCounters,
) {
    let answered = drain(
        || ports.commands.receive(),
        |request, counters| {
            let port = ClientPort::Ipc(request.origin().value());
            let wire = &mut Wire { ports, gate: &mut *gate, log, counters };
            let reply = core.command(request.payload(), port, clock.now_ns(), wire);
            if request.send_copy(reply).is_err() {
                counters.send_errors += 1;
            }
        },
        counters,
    );
    if answered > 0 {
        notify(ports, event::REPLIED, counters);
    }
}

/// Judges every setpoint that arrived through the gate and queues each verdict for its connection.
fn answer_gate<C: Clock>(
    ports: &Ports,
    gate: &mut Gate,
    core: &mut Core,
    log: &std::sync::mpsc::Sender<Report>,
    clock: &C,
    counters: &mut CommsCounters,
) {
    for (id, setpoint) in gate.take_setpoints(core.epoch(), &core.template().config_toml) {
        let wire = &mut Wire { ports, gate: &mut *gate, log, counters: &mut *counters };
        let verdict = core.command(&setpoint, ClientPort::Gate(id), clock.now_ns(), wire);
        gate.reply(id, &verdict);
    }
}

/// Hands `each` everything `receive` has waiting; a receive error is counted and ends the pass.
/// Returns how many were handed.
fn drain<T, E>(
    mut receive: impl FnMut() -> Result<Option<T>, E>,
    mut each: impl FnMut(T, &mut CommsCounters),
    counters: &mut CommsCounters,
) -> usize {
    let mut taken = 0;
    loop {
        match receive() {
            Ok(Some(item)) => {
                each(item, counters);
                taken += 1;
            }
            Ok(None) => return taken,
            Err(_) => {
                counters.receive_errors += 1;
                return taken;
            }
        }
    }
}

/// Sends the configuration text to every client that asked for it.
fn answer_config_requests(ports: &Ports, config_toml: &str, counters: &mut CommsCounters) {
    let answered = drain(
        || ports.config.receive(),
        |request, counters| {
            let mut len = config_toml.len().min(CONFIG_TEXT_LEN);
            while !config_toml.is_char_boundary(len) {
                len -= 1;
            }
            let sent = request.loan_uninit().map(|response| {
                let response = response.write_payload(ConfigText {
                    version: PROTOCOL_VERSION,
                    truncated: u8::from(len < config_toml.len()),
                    _reserved: 0,
                    len: len as u32,
                    text: text_field::<CONFIG_TEXT_LEN>(config_toml),
                });
                response.send()
            });
            if !matches!(sent, Ok(Ok(()))) {
                counters.send_errors += 1;
            }
        },
        counters,
    );
    if answered > 0 {
        notify(ports, event::REPLIED, counters);
    }
}

/// Answers every protocol-1 setpoint with a refusal that says where commands go now.
fn refuse_legacy_setpoints(ports: &Ports, epoch: u32, counters: &mut CommsCounters) {
    drain(
        || ports.legacy_setpoints.receive(),
        |old, counters| {
            let refused = reply(old.client_id, old.sequence, old.finger, (0, refusal::WRONG_VERSION, RETIRED), epoch);
            if ports.legacy_replies.send_copy(refused).is_err() {
                counters.send_errors += 1;
            }
        },
        counters,
    );
}
