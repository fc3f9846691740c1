//! The JSON messages and JSON schemas that `fingerctl record --out FILE.mcap` and `fingerctl
//! foxglove` send: one finger's telemetry, the loop's timing, the status and the daemon's events,
//! on the topics below (Foxglove reads JSON with a JSON schema).

use serde_json::json;
use softfinger_client::{Telemetry, event};

use crate::mode_name;

/// Topic names: one telemetry channel per finger, then the hand's.
pub const LOOP_TOPIC: &str = "/softfinger/loop";
pub const STATUS_TOPIC: &str = "/softfinger/status";
pub const EVENTS_TOPIC: &str = "/softfinger/events";

pub fn finger_topic(finger: &str) -> String {
    format!("/softfinger/{finger}/telemetry")
}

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
    }})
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

/// CLOCK_REALTIME − CLOCK_MONOTONIC, ns: moves the daemon's stamps to the wall clock.
pub fn wall_offset_ns() -> i128 {
    let realtime = nix::time::clock_gettime(nix::time::ClockId::CLOCK_REALTIME)
        .map_or(0, |t| i128::from(t.tv_sec()) * 1_000_000_000 + i128::from(t.tv_nsec()));
    realtime - i128::from(softfinger_client::monotonic_ns())
}
