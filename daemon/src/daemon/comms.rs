//! The comms thread: it owns every iceoryx2 port. It takes setpoints in, judges them with the
//! arbiter and hands the loop its commands; it publishes every verdict, the loop's telemetry, the
//! status (ten times a second, the latest kept for late subscribers) and fault events. The daemon
//! creates every service with explicit QoS; clients open them.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use softfinger_shared::{
    FingerStatus, MAX_FINGERS, PROTOCOL_VERSION, REASON_LEN, Setpoint, SetpointReply, Status, Telemetry, event, fault,
    iceoryx_config, refusal, service, text_field,
};

use crate::daemon::arbiter::{Arbiter, Verdict};
use crate::daemon::housekeeping::Report;
use crate::rt::clock::Clock;
use crate::rt::hand_loop::LoopPorts;
use crate::rt::stall_watch::Heartbeat;
use crate::rt::thread::StatsOutput;

/// Most clients that may publish setpoints at once.
pub const MAX_CLIENTS: usize = 32;
/// Most telemetry and status subscribers.
pub const MAX_SUBSCRIBERS: usize = 16;

/// The daemon's iceoryx2 node and ports.
pub struct Ports {
    node: Node<ipc::Service>,
    setpoints: Subscriber<ipc::Service, Setpoint, ()>,
    replies: Publisher<ipc::Service, SetpointReply, ()>,
    telemetry: Publisher<ipc::Service, Telemetry, ()>,
    status: Publisher<ipc::Service, Status, ()>,
    events: Notifier<ipc::Service>,
}

/// How often the comms thread removes what dead clients left behind.
const STALE_CLEANUP_NS: u64 = 5_000_000_000;

/// Removes what dead processes (a SIGKILLed daemon or client) of this instance left behind.
fn remove_stale_resources(config: &iceoryx2::config::Config) {
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
}

/// Creates the services of `instance` with the daemon's QoS, after removing what dead processes of
/// the instance left. A service that outlived its daemon because a client still holds it is opened
/// again with the same QoS (only the daemon ever creates them, so the QoS always agree).
pub fn create(instance: &str) -> Result<Ports, CommsError> {
    let config = iceoryx_config(instance)?;
    remove_stale_resources(&config);
    if softfinger_shared::live_daemons(&config) > 0 {
        return Err(CommsError::AlreadyRunning { instance: instance.to_owned() });
    }
    let node_name = NodeName::new(service::DAEMON_NODE).map_err(|e| failure("node name", instance, e))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| failure("node", instance, e))?;
    let name = |s: &'static str| ServiceName::new(s).map_err(|e| failure(s, instance, e));
    let setpoint_service = node
        .service_builder(&name(service::SETPOINT)?)
        .publish_subscribe::<Setpoint>()
        .max_publishers(MAX_CLIENTS)
        .max_subscribers(1)
        .subscriber_max_buffer_size(256)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| failure(service::SETPOINT, instance, e))?;
    let reply_service = node
        .service_builder(&name(service::SETPOINT_REPLY)?)
        .publish_subscribe::<SetpointReply>()
        .max_publishers(1)
        .max_subscribers(MAX_CLIENTS)
        .subscriber_max_buffer_size(64)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| failure(service::SETPOINT_REPLY, instance, e))?;
    let telemetry_service = node
        .service_builder(&name(service::TELEMETRY)?)
        .publish_subscribe::<Telemetry>()
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(1024)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| failure(service::TELEMETRY, instance, e))?;
    let status_service = node
        .service_builder(&name(service::STATUS)?)
        .publish_subscribe::<Status>()
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(4)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| failure(service::STATUS, instance, e))?;
    let event_service = node
        .service_builder(&name(service::EVENTS)?)
        .event()
        .max_notifiers(1)
        .max_listeners(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(|e| failure(service::EVENTS, instance, e))?;
    Ok(Ports {
        setpoints: setpoint_service
            .subscriber_builder()
            .create()
            .map_err(|e| failure(service::SETPOINT, instance, e))?,
        replies: reply_service
            .publisher_builder()
            .create()
            .map_err(|e| failure(service::SETPOINT_REPLY, instance, e))?,
        telemetry: telemetry_service
            .publisher_builder()
            .max_loaned_samples(4)
            .create()
            .map_err(|e| failure(service::TELEMETRY, instance, e))?,
        status: status_service.publisher_builder().create().map_err(|e| failure(service::STATUS, instance, e))?,
        events: event_service.notifier_builder().create().map_err(|e| failure(service::EVENTS, instance, e))?,
        node,
    })
}

/// Why the daemon's services could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum CommsError {
    #[error("instance {instance:?} already has a running fingerd")]
    AlreadyRunning { instance: String },
    #[error(transparent)]
    Instance(#[from] softfinger_shared::InstanceNameError),
    #[error("iceoryx2 {what} of instance {instance:?}: {source}")]
    Iceoryx {
        what: &'static str,
        instance: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

fn failure(what: &'static str, instance: &str, error: impl std::error::Error + Send + Sync + 'static) -> CommsError {
    CommsError::Iceoryx { what, instance: instance.to_owned(), source: Box::new(error) }
}

/// What the status reports that does not change while the daemon runs.
pub struct StatusTemplate {
    pub rate_hz: f64,
    pub real_time: bool,
    pub fingers: Vec<FingerStatus>,
}

/// Errors on the comms thread: counted and logged by the caller, never fatal to the loop.
#[derive(Debug, Default, Clone, Copy)]
pub struct CommsCounters {
    pub send_errors: u64,
    pub receive_errors: u64,
}

/// What the comms thread works with besides its ports.
pub struct Hand<'a> {
    pub arbiter: &'a mut Arbiter,
    /// The loop's ends of the exchange.
    pub loop_ports: &'a mut LoopPorts,
    pub stats: &'a mut StatsOutput,
    pub template: &'a StatusTemplate,
    /// To the housekeeping thread.
    pub log: &'a std::sync::mpsc::Sender<Report>,
    /// The loop's heartbeat: its supervisor's stall trips show here before the loop runs again.
    pub heartbeat: &'a Heartbeat,
}

/// Serves until `stop` is raised.
pub fn serve<C: Clock>(ports: &Ports, hand: Hand<'_>, clock: &C, stop: &AtomicBool) -> CommsCounters {
    let Hand { arbiter, loop_ports, stats, template, log, heartbeat } = hand;
    let mut trips_seen = 0;
    let mut counters = CommsCounters::default();
    let mut last_status_ns = 0;
    let mut last_stats_log_ns = clock.now_ns();
    let mut last_cleanup_ns = clock.now_ns();
    let mut owners = [0u64; MAX_FINGERS];
    let mut faults = [0u32; MAX_FINGERS];
    let mut modes = [0u8; MAX_FINGERS];
    let mut setpoints_deg = [0f64; MAX_FINGERS];
    while !stop.load(Ordering::Relaxed) {
        let now = clock.now_ns();
        loop {
            match ports.setpoints.receive() {
                Ok(Some(sample)) => {
                    let setpoint = *sample;
                    let (verdict, command) = arbiter.submit(&setpoint, now);
                    if let Some((index, command)) = command {
                        loop_ports.commands[index].write(command);
                    }
                    let (accepted, code, reason) = match &verdict {
                        Verdict::Accepted => (1, refusal::NONE, String::new()),
                        Verdict::Refused { code, reason } => {
                            let _ = log.send(Report::Refused {
                                finger: setpoint.finger.as_str().to_owned(),
                                client_id: setpoint.client_id,
                                reason: reason.clone(),
                            });
                            (0, *code, reason.clone())
                        }
                    };
                    let reply = SetpointReply {
                        version: PROTOCOL_VERSION,
                        accepted,
                        reason_code: code,
                        _reserved: 0,
                        client_id: setpoint.client_id,
                        sequence: setpoint.sequence,
                        finger: setpoint.finger,
                        reason: text_field::<REASON_LEN>(&reason),
                    };
                    if ports.replies.send_copy(reply).is_err() {
                        counters.send_errors += 1;
                    }
                }
                Ok(None) => break,
                Err(_) => {
                    counters.receive_errors += 1;
                    break;
                }
            }
        }
        for (index, command) in arbiter.expire(now) {
            loop_ports.commands[index].write(command);
        }
        let mut fault_rose = false;
        let trips = heartbeat.trips();
        if trips != trips_seen {
            // The loop stalled: every finger is faulted, though no telemetry says so yet.
            trips_seen = trips;
            fault_rose = true;
            for finger_faults in faults.iter_mut().take(template.fingers.len()) {
                *finger_faults |= fault::LOOP_STALLED;
            }
        }
        const LATCHING: u32 = fault::SENSOR_INVALID | fault::LOOP_STALLED;
        while let Some(sample) = loop_ports.telemetry.pop() {
            for i in 0..usize::from(sample.finger_count).min(MAX_FINGERS) {
                let f = &sample.finger[i];
                let latched = f.faults & LATCHING;
                fault_rose |= latched & !faults[i] != 0;
                if latched != faults[i] & LATCHING {
                    let finger = template.fingers.get(i).map_or("?", |t| t.name.as_str()).to_owned();
                    let flags = if latched == 0 { 0 } else { f.faults };
                    let _ = log.send(Report::Faults { finger, flags });
                }
                faults[i] = f.faults;
                modes[i] = f.mode;
                setpoints_deg[i] = f.setpoint_deg;
            }
            if ports.telemetry.send_copy(sample).is_err() {
                counters.send_errors += 1;
            }
        }
        if fault_rose && ports.events.notify_with_custom_event_id(EventId::new(event::FAULT)).is_err() {
            counters.send_errors += 1;
        }
        for (i, base) in template.fingers.iter().enumerate() {
            let owner = arbiter.report(i).owner.map_or(0, |o| o.client_id);
            if owner != owners[i] {
                owners[i] = owner;
                let _ = log.send(Report::Owner { finger: base.name.as_str().to_owned(), client_id: owner });
                if ports.events.notify_with_custom_event_id(EventId::new(event::STATUS)).is_err() {
                    counters.send_errors += 1;
                }
            }
        }
        if now.saturating_sub(last_cleanup_ns) >= STALE_CLEANUP_NS {
            // Clients that died (SIGKILL, a crash) leave their nodes' files behind.
            last_cleanup_ns = now;
            remove_stale_resources(ports.node.config());
        }
        if now.saturating_sub(last_stats_log_ns) >= 10_000_000_000 {
            last_stats_log_ns = now;
            let _ = log.send(Report::Stats(*stats.read()));
        }
        if now.saturating_sub(last_status_ns) >= 100_000_000 {
            last_status_ns = now;
            let loop_stats = *stats.read();
            let mut status = Status {
                version: PROTOCOL_VERSION,
                finger_count: template.fingers.len() as u8,
                real_time: template.real_time.into(),
                _reserved: 0,
                rate_hz: template.rate_hz,
                cycles: loop_stats.cycles,
                overruns: loop_stats.overruns,
                max_wake_latency_ns: loop_stats.max_wake_latency_ns,
                max_execution_ns: loop_stats.max_execution_ns,
                telemetry_dropped: loop_stats.telemetry_dropped,
                finger: [template.fingers[0]; MAX_FINGERS],
            };
            for (i, base) in template.fingers.iter().enumerate() {
                let report = arbiter.report(i);
                status.finger[i] = FingerStatus {
                    setpoint_deg: setpoints_deg[i],
                    owner_client_id: report.owner.map_or(0, |o| o.client_id),
                    owner_priority: report.owner.map_or(0, |o| o.priority),
                    lease_left_ms: report.owner.map_or(0, |o| o.lease_until_ns.saturating_sub(now) / 1_000_000),
                    setpoints_accepted: report.accepted,
                    setpoints_refused: report.refused,
                    faults: faults[i],
                    mode: modes[i],
                    ..*base
                };
            }
            if ports.status.send_copy(status).is_err() {
                counters.send_errors += 1;
            }
        }
        // A 1 ms cadence: setpoints reach the loop within about a millisecond.
        if ports.node.wait(Duration::from_millis(1)).is_err() {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let _ = ports.events.notify_with_custom_event_id(EventId::new(event::SHUTDOWN));
    counters
}
