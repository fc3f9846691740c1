//! `fingerctl`: the command-line client of fingerd, built on the client library.

use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use softfinger_client::{ClientError, Hand, Status, setpoint_kind};

#[derive(Parser)]
#[command(name = "fingerctl", version, about = "Command-line client of fingerd")]
struct Cli {
    /// The daemon's instance [default: $SOFTFINGER_INSTANCE, else "softfinger"].
    #[arg(long, global = true)]
    instance: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The hand's fingers, limits, owners, faults and loop statistics.
    Status {
        #[arg(long)]
        json: bool,
    },
    /// Hold FINGER at ANGLE_DEG (it stays there after the command exits).
    Set {
        finger: String,
        angle_deg: f64,
        #[arg(long, default_value_t = 1)]
        priority: u8,
    },
    /// Vent FINGER, or every finger.
    Vent {
        finger: Option<String>,
        #[arg(long)]
        all: bool,
    },
    /// Clear FINGER's latched faults.
    ClearFault { finger: String },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let instance = cli
        .instance
        .or_else(|| std::env::var("SOFTFINGER_INSTANCE").ok())
        .unwrap_or_else(|| softfinger_client::service::DEFAULT_INSTANCE.to_owned());
    match execute(&instance, cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fingerctl: {e}");
            ExitCode::from(match e {
                ClientError::Input(_) => 2,
                ClientError::Refused { .. } => 3,
                _ => 1,
            })
        }
    }
}

fn execute(instance: &str, command: Command) -> Result<(), ClientError> {
    let mut hand = Hand::connect(instance)?;
    match command {
        Command::Status { json } => {
            let status = hand.status(Duration::from_secs(1))?;
            if json {
                println!("{}", status_json(&status));
            } else {
                print_status(&status);
            }
            Ok(())
        }
        Command::Set { finger, angle_deg, priority } => {
            hand.command(&finger, setpoint_kind::ANGLE, angle_deg, priority, 0)
        }
        Command::Vent { finger, all } => {
            let names: Vec<String> = match (finger, all) {
                (Some(f), false) => vec![f],
                (None, true) => {
                    let status = hand.status(Duration::from_secs(1))?;
                    fingers(&status).map(|f| f.name.as_str().to_owned()).collect()
                }
                _ => return Err(ClientError::Input("give a FINGER or --all".into())),
            };
            names.iter().try_for_each(|f| hand.command(f, setpoint_kind::VENT, 0.0, 255, 0))
        }
        Command::ClearFault { finger } => hand.command(&finger, setpoint_kind::CLEAR_FAULT, 0.0, 255, 0),
    }
}

fn fingers(status: &Status) -> impl Iterator<Item = &softfinger_shared::FingerStatus> {
    status.finger.iter().take(usize::from(status.finger_count))
}

fn status_json(status: &Status) -> serde_json::Value {
    let fingers: Vec<serde_json::Value> = fingers(status)
        .map(|f| {
            serde_json::json!({
                "name": f.name.as_str(),
                "min_angle_deg": f.min_angle_deg,
                "max_angle_deg": f.max_angle_deg,
                "max_pressure_kpa": f.max_pressure_kpa,
                "setpoint_deg": f.setpoint_deg,
                "mode": match f.mode { 0 => "vented", 1 => "tracking", _ => "faulted" },
                "faults": f.faults,
                "owner_client_id": f.owner_client_id,
                "owner_priority": f.owner_priority,
                "lease_left_ms": f.lease_left_ms,
                "setpoints_accepted": f.setpoints_accepted,
                "setpoints_refused": f.setpoints_refused,
            })
        })
        .collect();
    serde_json::json!({
        "protocol_version": status.version,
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

fn print_status(status: &Status) {
    println!(
        "{} Hz{}, {} cycles, {} overruns, max wake-up latency {:.0} µs, max execution {:.0} µs",
        status.rate_hz,
        if status.real_time == 1 { " (real time)" } else { "" },
        status.cycles,
        status.overruns,
        status.max_wake_latency_ns as f64 / 1e3,
        status.max_execution_ns as f64 / 1e3,
    );
    println!("{:<8} {:>9} {:>9} {:>8} {:>7} {:>10}", "finger", "setpoint", "limits", "mode", "faults", "owner");
    for f in fingers(status) {
        println!(
            "{:<8} {:>8.2}° {:>3.0}–{:<3.0}° {:>8} {:>7} {:>10}",
            f.name.as_str(),
            f.setpoint_deg,
            f.min_angle_deg,
            f.max_angle_deg,
            match f.mode {
                0 => "vented",
                1 => "tracking",
                _ => "faulted",
            },
            f.faults,
            if f.owner_client_id == 0 { "-".to_owned() } else { format!("{:#x}", f.owner_client_id) },
        );
    }
}
