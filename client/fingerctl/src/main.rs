//! `fingerctl`: the command-line client of fingerd, built on the client library.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};

mod calibrate_angle;
mod csv_record;
mod exit_code;
mod foxglove_bridge;
mod mcap_record;
mod monitor;
mod recording;
use softfinger_client::json::{fingers, mode_name, status_json};
use softfinger_client::{ClientError, Commander, Hand, Status, Stream, TelemetryStream, setpoint_kind};

#[derive(Parser)]
#[command(name = "fingerctl", version, about = "Command-line client of fingerd", after_help = exit_code::help())]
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
        #[arg(allow_negative_numbers = true)]
        angle_deg: f64,
        #[arg(long, default_value_t = 1)]
        priority: u8,
    },
    /// Hold FINGER's chamber at PRESSURE_KPA, whatever its angle map says (it stays there after the
    /// command exits).
    HoldPressure {
        finger: String,
        #[arg(allow_negative_numbers = true)]
        pressure_kpa: f64,
        #[arg(long, default_value_t = 1)]
        priority: u8,
    },
    /// Calibrate FINGER's angle map on the rig: hold each pressure, take the finger's measured
    /// angle (asked for, or --angles-deg), fit θ = μ1·p² + μ2·p and print the [finger.calibration]
    /// snippet, then one JSON line.
    CalibrateAngle {
        finger: String,
        /// Pressures to hold, kPa, comma-separated.
        #[arg(long, value_delimiter = ',', num_args = 1.., required = true)]
        pressures_kpa: Vec<f64>,
        /// The measured angles at those pressures, degrees (for scripts; else each is asked for).
        #[arg(long, value_delimiter = ',', num_args = 1.., allow_negative_numbers = true)]
        angles_deg: Option<Vec<f64>>,
        /// How long each pressure is held before its angle is taken, s.
        #[arg(long, default_value_t = 1.5)]
        settle_s: f64,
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
    /// Step FINGER through angles A1,A2,… holding each DWELL seconds (streamed under a lease).
    Step {
        finger: String,
        /// Angles, degrees, comma-separated.
        #[arg(value_delimiter = ',', num_args = 1.., allow_negative_numbers = true)]
        angles_deg: Vec<f64>,
        #[arg(long)]
        dwell_s: f64,
        #[command(flatten)]
        lease: LeaseArgs,
    },
    /// Stream a sine B + A·sin(2π·F·t) to FINGER for D seconds (under a lease).
    Sine {
        finger: String,
        #[arg(long, allow_negative_numbers = true)]
        bias_deg: f64,
        #[arg(long, allow_negative_numbers = true)]
        amp_deg: f64,
        #[arg(long)]
        freq_hz: f64,
        #[arg(long)]
        duration_s: f64,
        #[command(flatten)]
        lease: LeaseArgs,
    },
    /// Record every finger's telemetry for S seconds to a CSV file, or, for a FILE.mcap, an MCAP
    /// recording of telemetry, loop timing, status, events and the configuration (Foxglove reads it).
    Record {
        #[arg(long)]
        duration_s: f64,
        #[arg(long)]
        out: std::path::PathBuf,
    },
    /// Serve the hand live to Foxglove over its WebSocket protocol (open ws://HOST:PORT in
    /// Foxglove, with docs/foxglove-layout.json).
    Foxglove {
        /// Address to listen on (0.0.0.0 to reach it from another machine).
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        #[arg(long, default_value_t = 8765)]
        port: u16,
        /// Telemetry messages per second and finger.
        #[arg(long, default_value_t = 200.0)]
        rate_hz: f64,
        /// Take commands that Foxglove publishes on /softfinger/command.
        #[arg(long)]
        allow_commands: bool,
    },
    /// A live dashboard of every finger (q to leave; v vents the selected finger, a every finger).
    Monitor {
        /// Refreshes per second.
        #[arg(long, default_value_t = 5.0)]
        rate_hz: f64,
    },
}

#[derive(clap::Args)]
struct LeaseArgs {
    #[arg(long, default_value_t = 1)]
    priority: u8,
    /// Lease of the streamed setpoints, ms (at most 250).
    #[arg(long, default_value_t = 250)]
    lease_ms: u32,
    /// Setpoints per second while streaming.
    #[arg(long, default_value_t = 500.0)]
    stream_hz: f64,
}

impl LeaseArgs {
    fn check(&self) -> Result<(), ClientError> {
        if !(1..=250).contains(&self.lease_ms) {
            return Err(ClientError::Input(format!("--lease-ms must lie in [1, 250], got {}", self.lease_ms)));
        }
        if !(self.stream_hz.is_finite() && (1.0..=5000.0).contains(&self.stream_hz)) {
            return Err(ClientError::Input(format!("--stream-hz must lie in [1, 5000], got {}", self.stream_hz)));
        }
        // A lease shorter than two of the stream's periods lapses between setpoints: the finger
        // would vent and be taken again, over and over.
        let period_ms = 1e3 / self.stream_hz;
        if f64::from(self.lease_ms) < 2.0 * period_ms {
            return Err(ClientError::Input(format!(
                "--lease-ms {} lapses between two setpoints of --stream-hz {} (one every {period_ms:.1} ms): \
                 a lease must cover two; stream at {:.0} Hz or more, or give a longer lease (at most 250 ms)",
                self.lease_ms,
                self.stream_hz,
                (2e3 / f64::from(self.lease_ms)).ceil()
            )));
        }
        Ok(())
    }
}

fn positive(name: &str, value: f64) -> Result<(), ClientError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ClientError::Input(format!("{name} must be a finite number > 0, got {value}")))
    }
}

/// The refresh rates `monitor --rate-hz` takes, per second.
const MONITOR_RATE_HZ: (f64, f64) = (0.1, 60.0);
/// The telemetry rates per finger `foxglove --rate-hz` takes, per second.
const FOXGLOVE_RATE_HZ: (f64, f64) = (0.1, 1000.0);

/// A rate within `[low, high]` per second.
fn rate(name: &str, value: f64, (low, high): (f64, f64)) -> Result<(), ClientError> {
    if value.is_finite() && (low..=high).contains(&value) {
        Ok(())
    } else {
        Err(ClientError::Input(format!("{name} must lie in [{low}, {high}] per second, got {value:?}")))
    }
}

/// The longest any command runs: a day.
pub(crate) const MAX_DURATION_S: f64 = 86_400.0;

/// A duration in seconds: finite, positive and at most a day.
pub(crate) fn duration(name: &str, seconds: f64) -> Result<(), ClientError> {
    positive(name, seconds)?;
    if seconds > MAX_DURATION_S {
        return Err(ClientError::Input(format!("{name} must be at most {MAX_DURATION_S} s (24 h), got {seconds:?} s")));
    }
    Ok(())
}

/// Streams `angle(t)` for `duration_s`, then releases the finger.
fn stream(
    hand: &mut Hand,
    finger: &str,
    lease: &LeaseArgs,
    duration_s: f64,
    angle: impl Fn(f64) -> f64,
) -> Result<(), ClientError> {
    let start = Instant::now();
    let mut stream = Stream::start(hand, finger, angle(0.0), lease.priority, lease.lease_ms)?;
    let tick = Duration::from_secs_f64(1.0 / lease.stream_hz);
    let mut next = start + tick;
    loop {
        let t = start.elapsed().as_secs_f64();
        if t >= duration_s {
            break;
        }
        stream.send(angle(t))?;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        next += tick;
    }
    stream.release()
}

fn main() -> ExitCode {
    // A closed pipe (`fingerctl status | head -1`) ends the process quietly, as it does any Unix
    // tool, instead of failing a write.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    let _ =
        unsafe { nix::sys::signal::signal(nix::sys::signal::Signal::SIGPIPE, nix::sys::signal::SigHandler::SigDfl) };
    let cli = Cli::parse();
    softfinger_shared::logging::init(softfinger_shared::logging::CLIENT_DEFAULT);
    let instance = cli
        .instance
        .or_else(|| std::env::var("SOFTFINGER_INSTANCE").ok())
        .unwrap_or_else(|| softfinger_client::service::DEFAULT_INSTANCE.to_owned());
    match execute(&instance, cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fingerctl: {e}");
            ExitCode::from(exit_code::of(&e))
        }
    }
}

/// Checks what a command's arguments say by themselves, before anything connects: a bad argument
/// is exit 2 whether a daemon runs or not. What needs the hand (a finger's name, its limits) is
/// checked by the daemon, or once connected.
fn check_arguments(command: &Command) -> Result<(), ClientError> {
    match command {
        Command::Status { .. } | Command::Set { .. } | Command::ClearFault { .. } => Ok(()),
        Command::Vent { finger, all } => match (finger, all) {
            (Some(_), false) | (None, true) => Ok(()),
            _ => Err(ClientError::Input("give a FINGER or --all".into())),
        },
        Command::HoldPressure { pressure_kpa, .. } if !pressure_kpa.is_finite() => {
            Err(ClientError::Input(format!("the pressure must be a finite number, got {pressure_kpa}")))
        }
        Command::HoldPressure { .. } => Ok(()),
        Command::CalibrateAngle { pressures_kpa, angles_deg, settle_s, .. } => {
            calibrate_angle::check_arguments(pressures_kpa, angles_deg.as_deref(), *settle_s)
        }
        Command::Step { angles_deg, dwell_s, lease, .. } => {
            duration("--dwell-s", *dwell_s)?;
            if angles_deg.is_empty() {
                return Err(ClientError::Input("give at least one angle".into()));
            }
            let total = dwell_s * angles_deg.len() as f64;
            if total > MAX_DURATION_S {
                return Err(ClientError::Input(format!(
                    "{} angles of --dwell-s {dwell_s} make {total} s, more than {MAX_DURATION_S} s (24 h)",
                    angles_deg.len()
                )));
            }
            lease.check()
        }
        Command::Sine { bias_deg, amp_deg, freq_hz, duration_s, lease, .. } => {
            duration("--duration-s", *duration_s)?;
            lease.check()?;
            let nyquist_hz = lease.stream_hz / 2.0;
            if !(freq_hz.is_finite() && *freq_hz > 0.0 && *freq_hz <= nyquist_hz) {
                return Err(ClientError::Input(format!(
                    "--freq-hz must lie in (0, {nyquist_hz}] Hz (half of --stream-hz), got {freq_hz:?}"
                )));
            }
            if !(bias_deg.is_finite() && amp_deg.is_finite()) {
                return Err(ClientError::Input("--bias-deg and --amp-deg must be finite".into()));
            }
            Ok(())
        }
        Command::Record { duration_s, .. } => duration("--duration-s", *duration_s),
        Command::Foxglove { rate_hz, .. } => rate("--rate-hz", *rate_hz, FOXGLOVE_RATE_HZ),
        Command::Monitor { rate_hz } => rate("--rate-hz", *rate_hz, MONITOR_RATE_HZ),
    }
}

fn execute(instance: &str, command: Command) -> Result<(), ClientError> {
    check_arguments(&command)?;
    // One-shot commands take no status or telemetry slot (a `Commander`): they work however many
    // watch the hand. The others watch it, over a `Hand`.
    let commander = || Commander::connect(instance);
    let hand = || Hand::connect(instance);
    match command {
        Command::Set { finger, angle_deg, priority } => {
            commander()?.command(&finger, setpoint_kind::ANGLE, angle_deg, priority)
        }
        Command::Vent { finger: Some(finger), .. } => commander()?.command(&finger, setpoint_kind::VENT, 0.0, 255),
        Command::Vent { finger: None, .. } => commander()?.vent_all(),
        Command::ClearFault { finger } => commander()?.command(&finger, setpoint_kind::CLEAR_FAULT, 0.0, 255),
        Command::HoldPressure { finger, pressure_kpa, priority } => {
            commander()?.command(&finger, setpoint_kind::PRESSURE, pressure_kpa, priority)
        }
        Command::Status { json } => {
            let status = softfinger_client::read_status(instance, Duration::from_secs(1))?;
            if json {
                println!("{}", status_json(&status));
            } else {
                print_status(&status);
            }
            Ok(())
        }
        Command::CalibrateAngle { finger, pressures_kpa, angles_deg, settle_s, priority } => {
            calibrate_angle::run(&hand()?, instance, &finger, &pressures_kpa, angles_deg.as_deref(), settle_s, priority)
        }
        Command::Step { finger, angles_deg, dwell_s, lease } => {
            let total = dwell_s * angles_deg.len() as f64;
            stream(&mut hand()?, &finger, &lease, total, |t| {
                angles_deg[((t / dwell_s) as usize).min(angles_deg.len() - 1)]
            })
        }
        Command::Sine { finger, bias_deg, amp_deg, freq_hz, duration_s, lease } => {
            stream(&mut hand()?, &finger, &lease, duration_s, |t| {
                bias_deg + amp_deg * (2.0 * std::f64::consts::PI * freq_hz * t).sin()
            })
        }
        Command::Record { duration_s, out } if out.extension().is_some_and(|e| e == "mcap") => {
            mcap_record::record(&hand()?, duration_s, &out)
        }
        Command::Record { duration_s, out } => csv_record::record(&hand()?, duration_s, &out),
        Command::Foxglove { host, port, rate_hz, allow_commands } => {
            foxglove_bridge::run(hand()?, &host, port, rate_hz, allow_commands)
        }
        Command::Monitor { rate_hz } => monitor::run(hand()?, rate_hz),
    }
}

pub(crate) fn finger_names(status: &Status) -> Vec<String> {
    fingers(status).map(|f| f.name.as_str().to_owned()).collect()
}

/// A telemetry stream and the names of the fingers its samples carry, in order.
pub(crate) fn telemetry_and_names(hand: &Hand) -> Result<(TelemetryStream, Vec<String>), ClientError> {
    let telemetry = hand.telemetry()?;
    Ok((telemetry, finger_names(&hand.status(Duration::from_secs(1))?)))
}

fn print_status(status: &Status) {
    println!(
        "epoch {:#010x}: {} Hz{}, {} cycles, {} overruns, max wake-up latency {:.0} µs, max execution {:.0} µs",
        status.epoch,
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
            mode_name(f.mode),
            f.faults,
            if f.owner_client_id == 0 { "-".to_owned() } else { format!("{:#x}", f.owner_client_id) },
        );
    }
    for f in fingers(status).filter(|f| f.faults != 0) {
        println!("{}: {}", f.name.as_str(), softfinger_shared::fault::describe(f.faults));
    }
}
