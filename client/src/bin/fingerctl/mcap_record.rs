//! `fingerctl record --out FILE.mcap`: every finger's telemetry, the loop's timing, the status and
//! the daemon's events as JSON messages with JSON schemas (which Foxglove reads), the daemon's
//! configuration in effect as an attachment and the hand as metadata. Lossless at the loop rate
//! while the recorder keeps up; the samples it lost are counted and written in the metadata at the
//! end. Message times are the daemon's CLOCK_MONOTONIC moved to the wall clock at the start.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::json;
use softfinger_client::{ClientError, Hand, Status, Telemetry, event};

use crate::{CycleCount, fingers, mode_name, receive, status_json};

/// Topic names: one telemetry channel per finger, then the hand's.
pub const LOOP_TOPIC: &str = "/softfinger/loop";
pub const STATUS_TOPIC: &str = "/softfinger/status";
pub const EVENTS_TOPIC: &str = "/softfinger/events";

fn finger_topic(finger: &str) -> String {
    format!("/softfinger/{finger}/telemetry")
}

fn number() -> serde_json::Value {
    json!({ "type": ["number", "null"] })
}

fn integer() -> serde_json::Value {
    json!({ "type": "integer" })
}

/// The JSON schema of one finger's telemetry message.
fn finger_schema() -> serde_json::Value {
    let mut properties = serde_json::Map::new();
    for key in ["cycle", "k1", "k2", "mode", "faults", "openings_k1", "openings_k2"] {
        properties.insert(key.into(), integer());
    }
    for key in [
        "t_s",
        "setpoint_deg",
        "plan_deg",
        "theta_est_deg",
        "theta_true_deg",
        "p_ref_kpa",
        "p_meas_kpa",
        "z1_kpa",
        "z2_kpa_per_s",
        "e_hat_kpa_per_s",
    ] {
        properties.insert(key.into(), number());
    }
    properties.insert("mode_name".into(), json!({ "type": "string" }));
    properties.insert("fault_names".into(), json!({ "type": "string" }));
    json!({ "title": "softfinger.FingerTelemetry", "type": "object", "properties": properties })
}

fn loop_schema() -> serde_json::Value {
    json!({
        "title": "softfinger.LoopTiming",
        "type": "object",
        "properties": {
            "cycle": integer(), "period_us": number(), "wake_latency_us": number(),
            "execution_us": number(), "overruns": integer(),
        },
    })
}

fn status_schema() -> serde_json::Value {
    json!({ "title": "softfinger.Status", "type": "object", "properties": {
        "epoch": integer(), "rate_hz": number(), "cycles": integer(), "overruns": integer(),
        "telemetry_dropped": integer(), "fingers": { "type": "array" },
    }})
}

fn event_schema() -> serde_json::Value {
    json!({ "title": "softfinger.Event", "type": "object", "properties": {
        "id": integer(), "name": { "type": "string" },
    }})
}

fn event_name(id: usize) -> &'static str {
    match id {
        event::FAULT => "fault",
        event::STATUS => "status changed",
        event::SHUTDOWN => "shutting down",
        event::STARTED => "daemon started",
        event::REPLIED => "replied",
        _ => "unknown",
    }
}

/// CLOCK_REALTIME − CLOCK_MONOTONIC, ns: moves the daemon's stamps to the wall clock.
fn wall_offset_ns() -> i128 {
    let realtime = nix::time::clock_gettime(nix::time::ClockId::CLOCK_REALTIME)
        .map_or(0, |t| i128::from(t.tv_sec()) * 1_000_000_000 + i128::from(t.tv_nsec()));
    realtime - i128::from(softfinger_client::monotonic_ns())
}

struct Recording<W: std::io::Write + std::io::Seek> {
    writer: mcap::Writer<W>,
    offset_ns: i128,
    sequence: u32,
    path: String,
}

impl<W: std::io::Write + std::io::Seek> Recording<W> {
    fn channel(&mut self, topic: &str, schema: &serde_json::Value) -> Result<u16, ClientError> {
        let name = schema["title"].as_str().unwrap_or("softfinger");
        let data = serde_json::to_vec(schema).expect("a schema is JSON");
        let path = self.path.clone();
        let fail = |e| ClientError::io(Path::new(&path))(Box::new(e));
        let schema_id = self.writer.add_schema(name, "jsonschema", &data).map_err(fail)?;
        self.writer.add_channel(schema_id, topic, "json", &BTreeMap::new()).map_err(fail)
    }

    /// Writes `message` on `channel` at the daemon's monotonic time `t_ns`.
    fn write(&mut self, channel: u16, t_ns: u64, message: &impl serde::Serialize) -> Result<(), ClientError> {
        self.sequence = self.sequence.wrapping_add(1);
        let time = (i128::from(t_ns) + self.offset_ns).max(0) as u64;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        let data = serde_json::to_vec(message).expect("a message is JSON");
        let path = self.path.clone();
        self.writer.write_to_known_channel(&header, &data).map_err(|e| ClientError::io(Path::new(&path))(Box::new(e)))
    }
}

/// One finger's telemetry message (the fields of `finger_schema`; NaN is written as null).
#[derive(serde::Serialize)]
struct FingerMessage<'a> {
    cycle: u64,
    t_s: f64,
    setpoint_deg: f64,
    plan_deg: f64,
    theta_est_deg: f64,
    theta_true_deg: f64,
    p_ref_kpa: f64,
    p_meas_kpa: f64,
    z1_kpa: f64,
    z2_kpa_per_s: f64,
    e_hat_kpa_per_s: f64,
    k1: u8,
    k2: u8,
    mode: u8,
    mode_name: &'a str,
    faults: u32,
    fault_names: String,
    openings_k1: u64,
    openings_k2: u64,
}

/// The loop's timing message (the fields of `loop_schema`).
#[derive(serde::Serialize)]
struct LoopMessage {
    cycle: u64,
    period_us: f64,
    wake_latency_us: f64,
    execution_us: f64,
    overruns: u64,
}

fn finger_message<'a>(sample: &Telemetry, f: &softfinger_shared::FingerTelemetry, t0_ns: u64) -> FingerMessage<'a> {
    FingerMessage {
        cycle: sample.cycle,
        t_s: sample.t_ns.saturating_sub(t0_ns) as f64 * 1e-9,
        setpoint_deg: f.setpoint_deg,
        plan_deg: f.plan_deg,
        theta_est_deg: f.theta_est_deg,
        theta_true_deg: f.theta_true_deg,
        p_ref_kpa: f.p_ref_kpa,
        p_meas_kpa: f.p_meas_kpa,
        z1_kpa: f.z1_kpa,
        z2_kpa_per_s: f.z2_kpa_per_s,
        e_hat_kpa_per_s: f.e_hat_kpa_per_s,
        k1: f.k1,
        k2: f.k2,
        mode: f.mode,
        mode_name: mode_name(f.mode),
        faults: f.faults,
        fault_names: if f.faults == 0 { String::new() } else { softfinger_shared::fault::describe(f.faults) },
        openings_k1: f.openings_k1,
        openings_k2: f.openings_k2,
    }
}

/// Records for `duration_s` into `out`; prints what it wrote and lost.
pub fn record(hand: &Hand, duration_s: f64, out: &Path) -> Result<(), ClientError> {
    let status: Status = hand.status(Duration::from_secs(1))?;
    let names: Vec<String> = fingers(&status).map(|f| f.name.as_str().to_owned()).collect();
    let config_toml = hand.config_toml(Duration::from_secs(2))?;
    let telemetry = hand.telemetry()?;
    let events = hand.events()?;
    let file = std::fs::File::create(out).map_err(|e| ClientError::io(out)(Box::new(e)))?;
    let writer = mcap::Writer::new(BufWriter::new(file)).map_err(|e| ClientError::io(out)(Box::new(e)))?;
    let mut rec = Recording { writer, offset_ns: wall_offset_ns(), sequence: 0, path: out.display().to_string() };

    let hand_metadata = BTreeMap::from([
        ("instance".to_owned(), hand.instance().to_owned()),
        ("epoch".to_owned(), format!("{:#010x}", status.epoch)),
        ("protocol_version".to_owned(), status.version.to_string()),
        ("rate_hz".to_owned(), status.rate_hz.to_string()),
        ("fingers".to_owned(), names.join(",")),
    ]);
    let path = rec.path.clone();
    let io = |e: mcap::McapError| ClientError::io(Path::new(&path))(Box::new(e));
    rec.writer
        .write_metadata(&mcap::records::Metadata { name: "softfinger".into(), metadata: hand_metadata })
        .map_err(io)?;
    let now = (i128::from(softfinger_client::monotonic_ns()) + rec.offset_ns) as u64;
    rec.writer
        .attach(&mcap::Attachment {
            log_time: now,
            create_time: now,
            name: "config.toml".into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Owned(config_toml.into_bytes()),
        })
        .map_err(io)?;

    let finger_channels: Vec<u16> =
        names.iter().map(|n| rec.channel(&finger_topic(n), &finger_schema())).collect::<Result<_, _>>()?;
    let loop_channel = rec.channel(LOOP_TOPIC, &loop_schema())?;
    let status_channel = rec.channel(STATUS_TOPIC, &status_schema())?;
    let event_channel = rec.channel(EVENTS_TOPIC, &event_schema())?;

    let deadline = Instant::now() + Duration::from_secs_f64(duration_s);
    let mut cycles = CycleCount::default();
    let mut t0 = None;
    let mut last_status_cycles = 0;
    'recording: while Instant::now() < deadline {
        // At most a quarter of the subscriber's buffer per pass, so that status and events are
        // looked at even while telemetry keeps the recorder busy.
        for _ in 0..256 {
            let Some(sample) = receive(&telemetry)? else { break };
            if Instant::now() >= deadline {
                break 'recording;
            }
            cycles.saw(sample.cycle);
            let t0 = *t0.get_or_insert(sample.t_ns);
            for (i, f) in sample.finger.iter().take(usize::from(sample.finger_count).min(names.len())).enumerate() {
                rec.write(finger_channels[i], sample.t_ns, &finger_message(&sample, f, t0))?;
            }
            let timing = &sample.timing;
            let loop_message = LoopMessage {
                cycle: sample.cycle,
                period_us: timing.period_ns as f64 / 1e3,
                wake_latency_us: timing.wake_latency_ns as f64 / 1e3,
                execution_us: timing.execution_ns as f64 / 1e3,
                overruns: timing.overruns,
            };
            rec.write(loop_channel, sample.t_ns, &loop_message)?;
        }
        if let Ok(status) = hand.status(Duration::ZERO)
            && status.cycles != last_status_cycles
        {
            last_status_cycles = status.cycles;
            rec.write(status_channel, softfinger_client::monotonic_ns(), &status_json(&status))?;
        }
        let left = Duration::from_millis(2).min(deadline.saturating_duration_since(Instant::now()));
        if left.is_zero() {
            break;
        }
        for id in events.wait(left)? {
            if id != event::REPLIED {
                rec.write(
                    event_channel,
                    softfinger_client::monotonic_ns(),
                    &json!({ "id": id, "name": event_name(id) }),
                )?;
            }
        }
    }
    let summary = BTreeMap::from([
        ("samples".to_owned(), cycles.received.to_string()),
        ("lost".to_owned(), cycles.lost().to_string()),
        ("duration_s".to_owned(), duration_s.to_string()),
    ]);
    rec.writer
        .write_metadata(&mcap::records::Metadata { name: "softfinger.recording".into(), metadata: summary })
        .map_err(io)?;
    rec.writer.finish().map_err(io)?;
    eprintln!(
        "fingerctl: wrote {} samples ({} lost) of {} fingers to {}",
        cycles.received,
        cycles.lost(),
        names.len(),
        out.display()
    );
    Ok(())
}
