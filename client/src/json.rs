//! The hand as JSON, for the bridges (`fingerctl record --out FILE.mcap`, `fingerctl foxglove`,
//! `softfinger-zenoh`) and `fingerctl status --json`: one finger's telemetry, the loop's timing,
//! the status and the daemon's events with their JSON schemas (Foxglove reads JSON with a JSON
//! schema), the topic names, and the JSON command that a bridge turns into a setpoint.

use crate::{ClientError, Status, Telemetry, event, setpoint_kind};
use serde_json::json;

pub use softfinger_shared::topic::{EVENTS_TOPIC, LOOP_TOPIC, STATUS_TOPIC, finger_topic};

fn number() -> serde_json::Value {
    json!({ "type": ["number", "null"] })
}

fn integer() -> serde_json::Value {
    json!({ "type": "integer" })
}

/// The JSON schema of one finger's telemetry message.
pub fn finger_schema() -> serde_json::Value {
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
        "leak_ratio",
    ] {
        properties.insert(key.into(), number());
    }
    properties.insert("mode_name".into(), json!({ "type": "string" }));
    properties.insert("fault_names".into(), json!({ "type": "string" }));
    json!({ "title": "softfinger.FingerTelemetry", "type": "object", "properties": properties })
}

pub fn loop_schema() -> serde_json::Value {
    json!({
        "title": "softfinger.LoopTiming",
        "type": "object",
        "properties": {
            "cycle": integer(), "period_us": number(), "wake_latency_us": number(),
            "execution_us": number(), "overruns": integer(),
        },
    })
}

pub fn status_schema() -> serde_json::Value {
    json!({ "title": "softfinger.Status", "type": "object", "properties": {
        "epoch": integer(), "rate_hz": number(), "cycles": integer(), "overruns": integer(),
        "telemetry_dropped": integer(), "fingers": { "type": "array" },
    }})
}

pub fn event_schema() -> serde_json::Value {
    json!({ "title": "softfinger.Event", "type": "object", "properties": {
        "id": integer(), "name": { "type": "string" },
        "finger": { "type": "string" }, "fault": { "type": "string" }, "bit": integer(),
    }})
}

/// Each finger's fault bits as the telemetry last showed them, and what changed since: one event
/// per fault bit that rose ("fault raised") or fell ("fault cleared"), with the finger and the
/// fault's name. The daemon's own fault event says only that some finger latched something.
#[derive(Debug, Default)]
pub struct FaultWatch {
    last: [u32; softfinger_shared::MAX_FINGERS],
}

impl FaultWatch {
    /// The events of `sample` against the previous one, fingers named by `names`.
    pub fn changes(&mut self, sample: &Telemetry, names: &[String]) -> Vec<serde_json::Value> {
        let mut events = Vec::new();
        let count = usize::from(sample.finger_count).min(softfinger_shared::MAX_FINGERS);
        for (i, (f, last)) in sample.finger[..count].iter().zip(&mut self.last).enumerate() {
            let changed = f.faults ^ *last;
            for &(bit, fault) in softfinger_shared::fault::NAMES.iter().filter(|(bit, _)| changed & bit != 0) {
                let raised = f.faults & bit != 0;
                events.push(json!({
                    "id": event::FAULT,
                    "name": if raised { "fault raised" } else { "fault cleared" },
                    "finger": names.get(i).map_or("?", String::as_str),
                    "fault": fault,
                    "bit": bit.trailing_zeros(),
                }));
            }
            *last = f.faults;
        }
        events
    }
}

pub fn event_name(id: usize) -> &'static str {
    match id {
        event::FAULT => "fault",
        event::STATUS => "status changed",
        event::SHUTDOWN => "shutting down",
        event::STARTED => "daemon started",
        event::REPLIED => "replied",
        event::STATUS_PUBLISHED => "status published",
        _ => "unknown",
    }
}

/// One finger's telemetry message (the fields of `finger_schema`; NaN is written as null).
#[derive(serde::Serialize)]
pub struct FingerMessage<'a> {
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
    leak_ratio: f64,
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
pub struct LoopMessage {
    cycle: u64,
    period_us: f64,
    wake_latency_us: f64,
    execution_us: f64,
    overruns: u64,
}

pub fn finger_message<'a>(sample: &Telemetry, f: &softfinger_shared::FingerTelemetry, t0_ns: u64) -> FingerMessage<'a> {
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
        leak_ratio: f.leak_ratio,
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

/// The loop's timing in `sample`.
pub fn loop_message(sample: &Telemetry) -> LoopMessage {
    let timing = &sample.timing;
    LoopMessage {
        cycle: sample.cycle,
        period_us: timing.period_ns as f64 / 1e3,
        wake_latency_us: timing.wake_latency_ns as f64 / 1e3,
        execution_us: timing.execution_ns as f64 / 1e3,
        overruns: timing.overruns,
    }
}

/// A command as a bridge receives it (JSON): `{"angle_deg": 30}`, or `"pressure_kpa"`, or `"vent":
/// true`, with `priority` (default 1) and `lease_ms` (default 0: hold). `finger` may be left out
/// where the topic names it.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JsonCommand {
    pub finger: Option<String>,
    pub angle_deg: Option<f64>,
    pub pressure_kpa: Option<f64>,
    #[serde(default)]
    pub vent: bool,
    #[serde(default = "default_priority")]
    pub priority: u8,
    #[serde(default)]
    pub lease_ms: u32,
    /// Who sends it, where one bridge serves several senders (`softfinger-zenoh`).
    pub client: Option<String>,
}

fn default_priority() -> u8 {
    1
}

impl JsonCommand {
    /// (kind, value) for the daemon, or why the message is not a command.
    pub fn kind(&self) -> Result<(u8, f64), ClientError> {
        match (self.angle_deg, self.pressure_kpa, self.vent) {
            (Some(angle), None, false) => Ok((setpoint_kind::ANGLE, angle)),
            (None, Some(pressure), false) => Ok((setpoint_kind::PRESSURE, pressure)),
            (None, None, true) => Ok((setpoint_kind::VENT, 0.0)),
            _ => Err(ClientError::Input("give exactly one of angle_deg, pressure_kpa or vent: true".into())),
        }
    }
}

/// CLOCK_REALTIME − CLOCK_MONOTONIC, ns: moves the daemon's stamps to the wall clock.
pub fn wall_offset_ns() -> i128 {
    let realtime = nix::time::clock_gettime(nix::time::ClockId::CLOCK_REALTIME)
        .map_or(0, |t| i128::from(t.tv_sec()) * 1_000_000_000 + i128::from(t.tv_nsec()));
    realtime - i128::from(crate::monotonic_ns())
}

pub fn mode_name(mode: u8) -> &'static str {
    match mode {
        softfinger_shared::mode::VENTED => "vented",
        softfinger_shared::mode::TRACKING => "tracking",
        softfinger_shared::mode::FAULTED => "faulted",
        softfinger_shared::mode::HOLDING => "holding",
        softfinger_shared::mode::TRACKING_PRESSURE => "pressure",
        _ => "unknown",
    }
}

pub fn fingers(status: &Status) -> impl Iterator<Item = &softfinger_shared::FingerStatus> {
    status.finger.iter().take(usize::from(status.finger_count))
}

pub fn status_json(status: &Status) -> serde_json::Value {
    let fingers: Vec<serde_json::Value> = fingers(status)
        .map(|f| {
            json!({
                "name": f.name.as_str(),
                "min_angle_deg": f.min_angle_deg,
                "max_angle_deg": f.max_angle_deg,
                "max_pressure_kpa": f.max_pressure_kpa,
                "setpoint_deg": f.setpoint_deg,
                "mode": mode_name(f.mode),
                "faults": f.faults,
                "fault_names": softfinger_shared::fault::describe(f.faults),
                "owner_client_id": f.owner_client_id,
                "owner_priority": f.owner_priority,
                "lease_left_ms": f.lease_left_ms,
                "setpoints_accepted": f.setpoints_accepted,
                "setpoints_refused": f.setpoints_refused,
            })
        })
        .collect();
    json!({
        "protocol_version": status.version,
        "epoch": status.epoch,
        "rate_hz": status.rate_hz,
        "real_time": status.real_time == 1,
        "cycles": status.cycles,
        "overruns": status.overruns,
        "max_wake_latency_us": status.max_wake_latency_ns as f64 / 1e3,
        "max_execution_us": status.max_execution_ns as f64 / 1e3,
        "telemetry_dropped": status.telemetry_dropped,
        "fingers": fingers,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use softfinger_shared::{FingerTelemetry, LoopTiming, MAX_FINGERS, PROTOCOL_VERSION, fault};

    fn sample(faults: [u32; 2]) -> Telemetry {
        let mut finger = [FingerTelemetry::default(); MAX_FINGERS];
        finger[0].faults = faults[0];
        finger[1].faults = faults[1];
        Telemetry {
            version: PROTOCOL_VERSION,
            finger_count: 2,
            _reserved: [0; 5],
            cycle: 0,
            t_ns: 0,
            timing: LoopTiming::default(),
            finger,
        }
    }

    #[test]
    fn a_fault_watch_tells_each_fault_that_rose_or_fell_with_its_finger() {
        let names = ["index".to_owned(), "middle".to_owned()];
        let mut watch = FaultWatch::default();
        assert!(watch.changes(&sample([0, 0]), &names).is_empty());
        let rose = watch.changes(&sample([0, fault::K1_NO_FLOW | fault::LEAK_WARNING]), &names);
        assert_eq!(rose.len(), 2, "{rose:?}");
        assert_eq!(rose[0]["name"], "fault raised");
        assert_eq!(rose[0]["finger"], "middle");
        assert_eq!(rose[0]["fault"], "K1 moves no air (stuck closed, or no supply)");
        assert_eq!(rose[0]["bit"], 10);
        assert!(watch.changes(&sample([0, fault::K1_NO_FLOW | fault::LEAK_WARNING]), &names).is_empty());
        let fell = watch.changes(&sample([0, fault::K1_NO_FLOW]), &names);
        assert_eq!(
            (fell.len(), &fell[0]["name"], &fell[0]["fault"]),
            (1, &json!("fault cleared"), &json!("leak above leak_warn"))
        );
    }
}
