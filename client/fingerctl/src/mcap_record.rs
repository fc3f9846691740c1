//! `fingerctl record --out FILE.mcap`: every finger's telemetry, the loop's timing, the status and
//! the daemon's events as JSON messages with JSON schemas (which Foxglove reads), the daemon's
//! configuration in effect as an attachment and the hand as metadata. Lossless at the loop rate
//! while the recorder keeps up; the samples it lost are counted and written in the metadata at the
//! end. Message times are the daemon's CLOCK_MONOTONIC moved to the wall clock at the start.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;
use std::time::Duration;

use serde_json::json;
use softfinger_client::{ClientError, Hand, Status, event};

use crate::recording::{Ending, SampleCount, Watch};
use softfinger_client::json::{
    EVENTS_TOPIC, FaultWatch, LOOP_TOPIC, STATUS_TOPIC, event_name, event_schema, finger_message, finger_schema,
    finger_topic, loop_message, loop_schema, status_schema, wall_offset_ns,
};
use softfinger_client::json::{fingers, status_json};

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

/// Records for `duration_s` into `out`; prints what it wrote and lost.
pub fn record(hand: &Hand, duration_s: f64, out: &Path) -> Result<(), ClientError> {
    let status: Status = hand.status(Duration::from_secs(1))?;
    let names: Vec<String> = fingers(&status).map(|f| f.name.as_str().to_owned()).collect();
    let config_toml = hand.config_toml(Duration::from_secs(2))?;
    let telemetry = hand.telemetry()?;
    let events = hand.events()?;
    let watch = Watch::start(duration_s)?;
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

    let mut samples = SampleCount::new(status.rate_hz);
    let mut t0 = None;
    let mut last_status_cycles = 0;
    let mut faults = FaultWatch::default();
    let ending = 'recording: loop {
        if let Some(ending) = watch.ending(hand) {
            break ending;
        }
        // At most a quarter of the subscriber's buffer per pass, so that status and events are
        // looked at even while telemetry keeps the recorder busy.
        for _ in 0..256 {
            let Some(sample) = telemetry.receive()? else { break };
            if watch.past_deadline() {
                break 'recording Ending::Done;
            }
            if !samples.saw(sample.cycle, sample.t_ns) {
                break 'recording Ending::restarted(hand);
            }
            let t0 = *t0.get_or_insert(sample.t_ns);
            for (i, f) in sample.finger.iter().take(usize::from(sample.finger_count).min(names.len())).enumerate() {
                rec.write(finger_channels[i], sample.t_ns, &finger_message(&sample, f, t0))?;
            }
            for change in faults.changes(&sample, &names) {
                rec.write(event_channel, sample.t_ns, &change)?;
            }
            rec.write(loop_channel, sample.t_ns, &loop_message(&sample))?;
        }
        if let Ok(status) = hand.status(Duration::ZERO)
            && status.cycles != last_status_cycles
            && status.epoch == hand.epoch()
        {
            last_status_cycles = status.cycles;
            rec.write(status_channel, softfinger_client::monotonic_ns(), &status_json(&status))?;
        }
        let left = Duration::from_millis(2).min(watch.left());
        if left.is_zero() {
            continue;
        }
        for id in events.wait(left)? {
            if id != event::REPLIED && id != event::STATUS_PUBLISHED {
                rec.write(
                    event_channel,
                    softfinger_client::monotonic_ns(),
                    &json!({ "id": id, "name": event_name(id) }),
                )?;
            }
        }
    };
    let recorded_s = watch.elapsed_s();
    let summary = BTreeMap::from([
        ("samples".to_owned(), samples.received.to_string()),
        ("lost".to_owned(), samples.lost().to_string()),
        ("duration_s".to_owned(), duration_s.to_string()),
        ("recorded_s".to_owned(), format!("{recorded_s:.3}")),
        ("ended".to_owned(), ending.name().to_owned()),
    ]);
    rec.writer
        .write_metadata(&mcap::records::Metadata { name: "softfinger.recording".into(), metadata: summary })
        .map_err(io)?;
    rec.writer.finish().map_err(io)?;
    eprintln!(
        "fingerctl: wrote {} samples ({} lost) of {} fingers to {}{}",
        samples.received,
        samples.lost(),
        names.len(),
        out.display(),
        ending.describe(recorded_s, duration_s)
    );
    ending.into_result()
}
