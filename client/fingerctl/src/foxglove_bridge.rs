//! `fingerctl foxglove`: a Foxglove WebSocket server (the `foxglove` crate) that shows the hand
//! live: per finger its telemetry (decimated to `--rate-hz`), the loop's timing, the status and the
//! daemon's events, as JSON with JSON schemas. With `--allow-commands`, Foxglove may publish
//! commands on `/softfinger/command`; they are sent to the daemon like any client's (the same
//! arbitration), at a priority of at most `MAX_PRIORITY`, and each verdict comes back on
//! `/softfinger/command_reply`. A setpoint without a lease of its own is held by the bridge under
//! `HOLD_LEASE_MS`, renewed while it runs: when the bridge stops or dies, the finger goes to its
//! safe action. Without `--allow-commands` the server does not offer client publishing, and any
//! message is dropped.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::{Duration, Instant};

use foxglove::websocket::{Capability, Client, ClientChannel, ServerListener};
use foxglove::{ChannelBuilder, PartialMetadata, RawChannel, Schema, WebSocketServer};
use serde_json::json;
use softfinger_client::{ClientError, Hand, event, setpoint_kind};

use softfinger_client::json::{
    EVENTS_TOPIC, FaultWatch, JsonCommand, LOOP_TOPIC, STATUS_TOPIC, event_name, event_schema, finger_message,
    finger_schema, finger_topic, loop_message, loop_schema, status_schema, wall_offset_ns,
};
use softfinger_client::json::{fingers, status_json};

/// Where Foxglove publishes commands, and where their verdicts go.
pub const COMMAND_TOPIC: &str = "/softfinger/command";
pub const COMMAND_REPLY_TOPIC: &str = "/softfinger/command_reply";

/// The highest priority a command from Foxglove may carry: whoever reaches the port may send one,
/// so it may not outrank what the hand's own clients use (a vent is anyone's anyway).
pub const MAX_PRIORITY: u8 = 100;
/// The lease under which the bridge holds a finger for a Foxglove setpoint with none of its own,
/// and the longest a setpoint may ask for.
pub const HOLD_LEASE_MS: u32 = 250;

/// A finger the bridge holds for a Foxglove setpoint, renewing its lease.
struct Hold {
    finger: String,
    kind: u8,
    value: f64,
    priority: u8,
    renewed: Instant,
}

/// The fingers held for Foxglove.
#[derive(Default)]
struct Holds(Vec<Hold>);

impl Holds {
    /// Sends a command from Foxglove: a setpoint without a lease is held, a vent ends the hold.
    fn command(&mut self, hand: &mut Hand, c: &JsonCommand) -> Result<(), String> {
        let finger = c.finger.as_deref().ok_or("name the finger: \"finger\": \"index\"")?;
        let (kind, value) = c.kind().map_err(|e| e.to_string())?;
        if c.priority > MAX_PRIORITY {
            return Err(format!(
                "priority {} is above {MAX_PRIORITY}, the most a command from Foxglove may carry",
                c.priority
            ));
        }
        if c.lease_ms > HOLD_LEASE_MS {
            return Err(format!(
                "lease_ms must lie in [0, {HOLD_LEASE_MS}] (0: held while the bridge runs), got {}",
                c.lease_ms
            ));
        }
        let held = kind != setpoint_kind::VENT && c.lease_ms == 0;
        // A refused command leaves the finger as it was, held or not.
        hand.command(finger, kind, value, c.priority, if held { HOLD_LEASE_MS } else { c.lease_ms })
            .map_err(|e| e.to_string())?;
        self.0.retain(|h| h.finger != finger);
        if held {
            self.0.push(Hold { finger: finger.to_owned(), kind, value, priority: c.priority, renewed: Instant::now() });
        }
        Ok(())
    }

    /// Renews the leases a quarter of which has passed; returns the fingers whose renewal was
    /// refused (another client took them), with why: they are no longer held.
    fn renew(&mut self, hand: &mut Hand) -> Vec<(String, String)> {
        let mut lost = Vec::new();
        self.0.retain_mut(|h| {
            if h.renewed.elapsed() < Duration::from_millis(u64::from(HOLD_LEASE_MS / 4)) {
                return true;
            }
            h.renewed = Instant::now();
            match hand.command(&h.finger, h.kind, h.value, h.priority, HOLD_LEASE_MS) {
                Ok(()) => true,
                Err(e) => {
                    lost.push((h.finger.clone(), e.to_string()));
                    false
                }
            }
        });
        lost
    }
}

/// Hands what Foxglove publishes to the thread that owns the iceoryx2 ports.
struct Listener {
    allow_commands: bool,
    commands: std::sync::Mutex<Sender<Vec<u8>>>,
}

impl ServerListener for Listener {
    fn on_message_data(&self, _client: Client, channel: &ClientChannel, payload: &[u8]) {
        if self.allow_commands && channel.topic == COMMAND_TOPIC {
            let _ = self.commands.lock().unwrap_or_else(|p| p.into_inner()).send(payload.to_vec());
        }
    }
}

fn json_channel(topic: &str, schema: &serde_json::Value) -> Result<Arc<RawChannel>, ClientError> {
    let name = schema["title"].as_str().unwrap_or("softfinger").to_owned();
    let data = serde_json::to_vec(schema).expect("a schema is JSON");
    ChannelBuilder::new(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", data))
        .build_raw()
        .map_err(|e| ClientError::Input(format!("the Foxglove channel {topic}: {e}")))
}

fn log(channel: &RawChannel, message: &impl serde::Serialize, wall_ns: u64) {
    let data = serde_json::to_vec(message).expect("a message is JSON");
    channel.log_with_meta(&data, PartialMetadata { log_time: Some(wall_ns) });
}

/// Serves the hand to Foxglove until the process is stopped.
pub fn run(mut hand: Hand, host: &str, port: u16, rate_hz: f64, allow_commands: bool) -> Result<(), ClientError> {
    let (tx, commands): (Sender<Vec<u8>>, Receiver<Vec<u8>>) = channel();
    let listener = Arc::new(Listener { allow_commands, commands: std::sync::Mutex::new(tx) });
    let mut server = WebSocketServer::new().name("softfinger").bind(host, port).listener(listener);
    if allow_commands {
        server = server.capabilities([Capability::ClientPublish]).supported_encodings(["json"]);
    }
    let server = server
        .start_blocking()
        .map_err(|e| ClientError::Input(format!("the Foxglove server on {host}:{port}: {e}")))?;
    let status = hand.status(Duration::from_secs(1))?;
    let names: Vec<String> = fingers(&status).map(|f| f.name.as_str().to_owned()).collect();
    let finger_channels: Vec<Arc<RawChannel>> =
        names.iter().map(|n| json_channel(&finger_topic(n), &finger_schema())).collect::<Result<_, _>>()?;
    let loop_channel = json_channel(LOOP_TOPIC, &loop_schema())?;
    let status_channel = json_channel(STATUS_TOPIC, &status_schema())?;
    let event_channel = json_channel(EVENTS_TOPIC, &event_schema())?;
    let reply_channel = json_channel(
        COMMAND_REPLY_TOPIC,
        &json!({ "title": "softfinger.CommandReply", "type": "object", "properties": {
            "command": { "type": "string" }, "accepted": { "type": "boolean" }, "reason": { "type": "string" },
        }}),
    )?;
    eprintln!(
        "fingerctl: Foxglove WebSocket server on ws://{host}:{} ({} Hz per finger, commands {})",
        server.port(),
        rate_hz,
        if allow_commands { "allowed" } else { "refused" }
    );
    let loopback = host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback());
    if allow_commands && !loopback {
        eprintln!(
            "fingerctl: warning: anyone who reaches {host}:{} may command the hand (at priority {MAX_PRIORITY} at most)",
            server.port()
        );
    }
    let telemetry = hand.telemetry()?;
    let events = hand.events()?;
    let offset_ns = wall_offset_ns();
    let wall = |t_ns: u64| (i128::from(t_ns) + offset_ns).max(0) as u64;
    let decimation_ns = (1e9 / rate_hz) as u64;
    let (mut t0, mut last_sent_ns, mut last_status_cycles) = (None, 0u64, 0u64);
    let mut faults = FaultWatch::default();
    let mut holds = Holds::default();
    loop {
        while let Some(sample) = telemetry.receive()? {
            let t0 = *t0.get_or_insert(sample.t_ns);
            // Every sample is looked at for a fault that rose or fell, whatever the decimation.
            for change in faults.changes(&sample, &names) {
                log(&event_channel, &change, wall(sample.t_ns));
            }
            if sample.t_ns < last_sent_ns + decimation_ns {
                continue;
            }
            last_sent_ns = sample.t_ns;
            for (i, f) in sample.finger.iter().take(usize::from(sample.finger_count).min(names.len())).enumerate() {
                log(&finger_channels[i], &finger_message(&sample, f, t0), wall(sample.t_ns));
            }
            log(&loop_channel, &loop_message(&sample), wall(sample.t_ns));
        }
        if let Ok(status) = hand.status(Duration::ZERO)
            && status.cycles != last_status_cycles
        {
            last_status_cycles = status.cycles;
            log(&status_channel, &status_json(&status), wall(softfinger_client::monotonic_ns()));
        }
        for id in events.wait(Duration::from_millis(2))? {
            if id != event::REPLIED && id != event::STATUS_PUBLISHED {
                log(
                    &event_channel,
                    &json!({ "id": id, "name": event_name(id) }),
                    wall(softfinger_client::monotonic_ns()),
                );
            }
        }
        let now_ns = softfinger_client::monotonic_ns();
        for (finger, why) in holds.renew(&mut hand) {
            let reply = json!({ "command": format!("(holding {finger})"), "accepted": false, "reason": why });
            log(&reply_channel, &reply, wall(now_ns));
        }
        while let Ok(payload) = commands.try_recv() {
            let text = String::from_utf8_lossy(&payload).into_owned();
            let verdict = serde_json::from_str::<JsonCommand>(&text)
                .map_err(|e| e.to_string())
                .and_then(|c| holds.command(&mut hand, &c));
            if verdict.as_ref().is_err_and(|e| e.contains("restarted")) {
                // The daemon restarted: commands go to the new one from now on, and it holds nothing.
                let instance = hand.instance().to_owned();
                hand = Hand::connect(&instance)?;
                holds = Holds::default();
            }
            let reply =
                json!({ "command": text, "accepted": verdict.is_ok(), "reason": verdict.err().unwrap_or_default() });
            log(&reply_channel, &reply, wall(softfinger_client::monotonic_ns()));
        }
    }
}
