//! `fingerd`: the softfinger daemon's command line: `run` (the daemon; plain `fingerd` runs the built-in
//! `config/sim.toml`), `simulate` (the offline simulator), `commission` (identify a finger's valves
//! and chamber), `calibrate` (fit a finger's angle map) and `check-config`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use softfinger::calibrate;
use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::daemon::files;
use softfinger::sim::{metrics, outputs, runner, scenario::Scenario};

#[derive(Parser)]
#[command(name = "fingerd", version, about = "Real-time control of soft pneumatic fingers")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run the daemon: the control loop of every finger and its iceoryx2 services.
    Run {
        /// Configuration file [default: the built-in config/sim.toml].
        #[arg(long)]
        config: Option<PathBuf>,
        /// Put every service under this instance name [default: $SOFTFINGER_INSTANCE, else "softfinger"].
        #[arg(long)]
        instance: Option<String>,
        /// A scenario file whose plant events (its leaks and faults) the simulated plant suffers,
        /// timed from the start; its setpoints are left to the clients.
        #[arg(long)]
        scenario: Option<String>,
        /// The finger that suffers the scenario's events [default: every finger].
        #[arg(long, requires = "scenario")]
        finger: Option<String>,
    },
    /// Run a scenario against the simulated plant; writes DIR/<name>.csv and DIR/<name>.png and
    /// prints its metrics as one JSON line last.
    Simulate {
        /// A built-in scenario (step, sine, leak) or a scenario file (TOML).
        #[arg(long)]
        scenario: String,
        /// Configuration file [default: the built-in config/sim.toml].
        #[arg(long)]
        config: Option<PathBuf>,
        /// Pressure law; default: the finger's configured law.
        #[arg(long, value_enum)]
        controller: Option<ControllerKind>,
        /// Supply pressure, kPa gauge [default: the scenario's, else the configuration's (380)].
        #[arg(long)]
        supply_kpa: Option<f64>,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output folder.
        #[arg(long, default_value = ".")]
        out: PathBuf,
        /// Finger of the configuration to simulate [default: the first].
        #[arg(long)]
        finger: Option<String>,
    },
    /// Identify a finger's valves and chamber on the configuration's backend (the simulated plant,
    /// or the real valves and sensor with the daemon stopped) and write a copy of the configuration
    /// with that finger's model set to what was found; prints one JSON line last.
    Commission {
        /// Configuration file [default: the built-in config/sim.toml].
        #[arg(long)]
        config: Option<PathBuf>,
        /// Finger to commission [default: the first].
        #[arg(long)]
        finger: Option<String>,
        /// Seed of the simulated sensor's noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where to write the commissioned configuration (TOML).
        #[arg(long)]
        out: PathBuf,
    },
    /// Fit the finger's bending, `natural_hz` and `damping` of `[finger.model]`, to a recording of
    /// its steps and its angle measured over the same time by a camera or an IMU (on a clock of its
    /// own: the offset is fitted too); write a copy of the configuration with them and print one
    /// JSON line last (docs/bring-up.md, "The finger's dynamics").
    FitDynamics {
        /// The recording: `fingerctl record`'s CSV or MCAP, or `fingerd simulate`'s CSV.
        #[arg(long)]
        record: PathBuf,
        /// The measured angle: a CSV with columns `t_s` and `angle_deg`, at 60 Hz or more.
        #[arg(long)]
        angles: PathBuf,
        /// The finger's configuration (its angle map, and the copy written) [default: the built-in
        /// config/sim.toml].
        #[arg(long)]
        config: Option<PathBuf>,
        /// Finger of the configuration and of the recording [default: the configuration's first].
        #[arg(long)]
        finger: Option<String>,
        /// Where to write the configuration with the fitted values (TOML).
        #[arg(long)]
        out: PathBuf,
    },
    /// Fit θ = μ1·p² + μ2·p to a table with header `pressure_mpa,angle_deg`.
    Calibrate {
        /// The calibration table (CSV).
        table: PathBuf,
    },
    /// Remove the files of an instance in /dev/shm that another user than OWNER made; run as root
    /// before the daemon starts (the unit does): such a file would keep OWNER's daemon from
    /// starting (docs/access.md). Prints each file removed.
    Clean {
        /// The instance [default: $SOFTFINGER_INSTANCE, else "softfinger"].
        #[arg(long)]
        instance: Option<String>,
        /// The user the daemon runs as.
        #[arg(long)]
        owner: String,
    },
    /// Check a configuration file: exit 0 if valid, 2 with the key and line if not.
    CheckConfig {
        /// The configuration file (TOML).
        file: PathBuf,
    },
}

/// How a command failed: bad input (exit 2) or a failure while doing valid work (exit 1).
enum Failure {
    Input(String),
    Runtime(String),
}

impl Failure {
    /// Bad input, in the error's own words.
    fn input(error: impl std::fmt::Display) -> Self {
        Self::Input(error.to_string())
    }

    /// A failure while doing valid work, in the error's own words.
    fn runtime(error: impl std::fmt::Display) -> Self {
        Self::Runtime(error.to_string())
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if !matches!(cli.command, None | Some(Command::Run { .. })) {
        // A closed pipe (`fingerd simulate … | head -1`) ends a command quietly, as it does any
        // Unix tool, instead of failing a print; the daemon keeps SIGPIPE ignored, as a gate
        // client that closes its socket must cost it a write error only.
        // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
        let _ = unsafe {
            nix::sys::signal::signal(nix::sys::signal::Signal::SIGPIPE, nix::sys::signal::SigHandler::SigDfl)
        };
    }
    softfinger_shared::logging::init(softfinger_shared::logging::DAEMON_DEFAULT);
    let result =
        match cli.command.unwrap_or(Command::Run { config: None, instance: None, scenario: None, finger: None }) {
            Command::Run { config, instance, scenario, finger } => {
                run(config.as_deref(), instance, scenario.as_deref(), finger.as_deref())
            }
            Command::Simulate { scenario, config, controller, supply_kpa, seed, out, finger } => {
                simulate(&scenario, config.as_deref(), controller, supply_kpa, seed, &out, finger.as_deref())
            }
            Command::Commission { config, finger, seed, out } => {
                commission(config.as_deref(), finger.as_deref(), seed, &out)
            }
            Command::FitDynamics { record, angles, config, finger, out } => {
                fit_dynamics(&record, &angles, config.as_deref(), finger.as_deref(), &out)
            }
            Command::Calibrate { table } => calibrate_table(&table),
            Command::Clean { instance, owner } => clean(instance, &owner),
            Command::CheckConfig { file } => check_config(&file),
        };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(message)) => {
            eprintln!("fingerd: error: {message}");
            ExitCode::from(2)
        }
        Err(Failure::Runtime(message)) => {
            eprintln!("fingerd: error: {message}");
            ExitCode::from(1)
        }
    }
}

fn simulate(
    scenario_name: &str,
    config_path: Option<&Path>,
    controller: Option<ControllerKind>,
    supply_kpa: Option<f64>,
    seed: u64,
    out: &Path,
    finger_name: Option<&str>,
) -> Result<(), Failure> {
    let config = load_config(config_path)?;
    let finger = config.finger(finger_name).map_err(Failure::input)?;
    let scenario = Scenario::resolve(scenario_name, finger).map_err(Failure::input)?;
    if let Some(s) = supply_kpa
        && !(s.is_finite() && s > 0.0 && s <= 1000.0)
    {
        return Err(Failure::Input(format!("--supply-kpa must lie in (0, 1000] kPa, got {s:?}")));
    }
    let supply = supply_kpa.or(scenario.supply_kpa).unwrap_or(config.supply.pressure_kpa);
    scenario
        .check_supply(supply)
        .map_err(|(key, message)| Failure::Input(format!("{scenario_name}: {key}: {message}")))?;
    let law = controller.unwrap_or(finger.controller.law);
    std::fs::create_dir_all(out).map_err(|e| Failure::Runtime(format!("{}: {e}", out.display())))?;

    let setup = runner::Setup { config: &config, finger, law, supply_kpa: supply, seed };
    let (rows, summary) = runner::run_collect(&setup, &scenario);
    let name = scenario.output_name();
    let csv_path = out.join(format!("{name}.csv"));
    let png_path = out.join(format!("{name}.png"));
    outputs::write_csv(&csv_path, &rows).map_err(Failure::runtime)?;
    if let Some(warning) =
        outputs::write_plot(&png_path, &rows, &format!("{name}: {}, supply {supply} kPa, seed {seed}", law.name()))
            .map_err(Failure::runtime)?
    {
        eprintln!("fingerd: warning: {warning}");
    }
    let figures = metrics::compute(&rows, &scenario);
    println!("wrote {} ({} rows) and {}", csv_path.display(), summary.periods, png_path.display());
    let mut json = serde_json::to_value(&figures).map_err(Failure::runtime)?;
    let extra = serde_json::json!({
        "scenario": name,
        "controller": law.name(),
        "finger": finger.name,
        "seed": seed,
        "supply_kpa": supply,
        "rate_hz": config.control_loop.rate_hz,
        "openings_k1": summary.openings_k1,
        "openings_k2": summary.openings_k2,
        "csv": csv_path.display().to_string(),
        "png": png_path.display().to_string(),
    });
    if let (Some(object), serde_json::Value::Object(extra)) = (json.as_object_mut(), extra) {
        object.extend(extra);
    }
    if let (Some(object), Some(known)) = (json.as_object_mut(), summary.valves_known) {
        let period_ms = 1e3 * config.period_s();
        object.insert("learned_delay_ms".into(), (known.delay_periods as f64 * period_ms).into());
        object.insert("learned_min_on_ms".into(), (f64::from(known.min_on_periods) * period_ms).into());
        object.insert("learned_opening_lag_ms".into(), (f64::from(known.opening_lag_periods) * period_ms).into());
        object.insert("learned_gain_k1".into(), known.gain[0].into());
        object.insert("learned_gain_k2".into(), known.gain[1].into());
        object.insert("learned_noise_kpa".into(), (known.noise_pa * 1e-3).into());
    }
    println!("{json}");
    Ok(())
}

fn commission(config_path: Option<&Path>, finger_name: Option<&str>, seed: u64, out: &Path) -> Result<(), Failure> {
    use softfinger::commission;
    let (text, source_name, config) = config_to_copy(config_path, out)?;
    let finger = config.finger(finger_name).map_err(Failure::input)?;
    let found = match config.hardware.backend {
        softfinger::config::BackendKind::Sim => commission::commission_simulated(&config, finger, seed),
        softfinger::config::BackendKind::Hardware => commission::commission_hardware(&config, finger),
    }
    .map_err(|e| Failure::Runtime(format!("commissioning {:?}: {e}", finger.name)))?;
    let edited =
        commission::config_edit::with_model(&text, &source_name, &finger.name, &found).map_err(Failure::input)?;
    std::fs::write(out, edited).map_err(|e| Failure::Runtime(format!("{}: {e}", out.display())))?;
    println!(
        "finger {:?}: K1 C = {:.3e} m³/(s·Pa), b = {:.3}; K2 C = {:.3e}, b = {:.3}; delay {:.2} ms (opening {:.2} ms); \
         minimum pulse {:.2} ms; leak {:.2} % of K2; noise {:.2} kPa; {:.1} s",
        finger.name,
        found.valve_conductance,
        found.valve_critical_ratio,
        found.vent_valve_conductance,
        found.vent_valve_critical_ratio,
        found.valve_delay_ms,
        found.valve_opening_delay_ms,
        found.valve_min_on_ms,
        100.0 * found.leak_ratio,
        found.noise_kpa,
        found.duration_s
    );
    println!(
        "pressure tells the conductances only over the volume: they assume volume_ml = {} of [finger.model]; wrote {}",
        found.volume_ml,
        out.display()
    );
    let mut json = serde_json::to_value(found).map_err(Failure::runtime)?;
    if let Some(object) = json.as_object_mut() {
        object.insert("finger".into(), finger.name.clone().into());
        object.insert("out".into(), out.display().to_string().into());
    }
    println!("{json}");
    Ok(())
}

/// The text, name and configuration of a configuration to be copied to `out` with some values
/// changed (`commission`, `fit-dynamics`): the built-in one if none is named; `out` may not be it.
fn config_to_copy(config_path: Option<&Path>, out: &Path) -> Result<(String, String, Config), Failure> {
    let (text, source_name) = match config_path {
        Some(path) => (softfinger::toml_input::read_file(path).map_err(Failure::input)?, path.display().to_string()),
        None => (SIM_CONFIG.to_owned(), "config/sim.toml (built in)".to_owned()),
    };
    let config = Config::parse(&text, &source_name).map_err(Failure::input)?;
    if let Some(path) = config_path
        && same_file(path, out)
    {
        return Err(Failure::Input(format!(
            "--out {} is the configuration itself: give another path (the original is kept as it is)",
            out.display()
        )));
    }
    Ok((text, source_name, config))
}

fn fit_dynamics(
    record: &Path,
    angles: &Path,
    config_path: Option<&Path>,
    finger_name: Option<&str>,
    out: &Path,
) -> Result<(), Failure> {
    use softfinger::fit_dynamics::{self, inputs};
    let (text, source_name, config) = config_to_copy(config_path, out)?;
    let finger = config.finger(finger_name).map_err(Failure::input)?;
    for (flag, input) in [("--record", record), ("--angles", angles)] {
        if same_file(input, out) {
            return Err(Failure::Input(format!("--out {} is the {flag} file: give another path", out.display())));
        }
    }
    let read = |path: &Path| softfinger::toml_input::read_bytes(path, inputs::MAX_BYTES).map_err(Failure::input);
    let record_name = record.display().to_string();
    let pressure = inputs::read_pressure(&read(record)?, &record_name, &finger.name).map_err(Failure::input)?;
    let angle = inputs::read_angles(&read(angles)?, &angles.display().to_string()).map_err(Failure::input)?;
    let configured = finger.dynamics();
    let fitted = fit_dynamics::fit(&finger.angle_map(), &pressure, &angle, configured).map_err(|e| {
        Failure::Input(format!("finger {:?}, {} and {}: {e}", finger.name, record.display(), angles.display()))
    })?;
    let natural_hz = fitted.dynamics.natural_frequency / std::f64::consts::TAU;
    let damping = fitted.dynamics.damping;
    let settings = [("natural_hz", format!("{natural_hz:.3}")), ("damping", format!("{damping:.3}"))];
    let edited = softfinger::config::edit::set_model_keys(&text, &source_name, &finger.name, &settings)
        .map_err(Failure::input)?;
    Config::parse(&edited, &out.display().to_string()).map_err(|e| {
        Failure::Runtime(format!(
            "the fit (natural_hz {natural_hz:.3}, damping {damping:.3}) is refused: {e}; nothing written"
        ))
    })?;
    std::fs::write(out, edited).map_err(|e| Failure::Runtime(format!("{}: {e}", out.display())))?;
    println!(
        "finger {:?}: natural frequency {natural_hz:.2} Hz, damping {damping:.3} (configured {:.2} Hz, {:.3}); \
         the angles' clock is {:+.4} s behind the recording's; RMS {:.3}° over {} angles; wrote {}",
        finger.name,
        configured.natural_frequency / std::f64::consts::TAU,
        configured.damping,
        fitted.clock_offset_s,
        fitted.rmse_deg,
        fitted.samples,
        out.display()
    );
    let json = serde_json::json!({
        "natural_hz": natural_hz,
        "damping": damping,
        "clock_offset_s": fitted.clock_offset_s,
        "rmse_deg": fitted.rmse_deg,
        "finger": finger.name,
        "samples": fitted.samples,
        "angle_offset_deg": fitted.angle_offset_deg,
        "out": out.display().to_string(),
    });
    println!("{json}");
    Ok(())
}

/// Whether two paths name the same file (when both exist).
fn same_file(a: &Path, b: &Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(a), Ok(b)) if a == b)
}

fn load_config(path: Option<&Path>) -> Result<Config, Failure> {
    match path {
        Some(path) => Config::load(path),
        None => Config::parse(SIM_CONFIG, "config/sim.toml (built in)"),
    }
    .map_err(Failure::input)
}

/// The instance named, else $SOFTFINGER_INSTANCE, else the default.
fn instance_or_default(instance: Option<String>) -> String {
    instance
        .or_else(|| std::env::var("SOFTFINGER_INSTANCE").ok())
        .unwrap_or_else(|| softfinger_shared::service::DEFAULT_INSTANCE.to_owned())
}

fn clean(instance: Option<String>, owner: &str) -> Result<(), Failure> {
    let instance = instance_or_default(instance);
    let config = softfinger_shared::iceoryx_config(&instance).map_err(Failure::input)?;
    let user = nix::unistd::User::from_name(owner)
        .map_err(Failure::runtime)?
        .ok_or_else(|| Failure::Input(format!("--owner: there is no user {owner:?} on this machine")))?;
    for removed in files::remove_foreign(&config, user.uid.as_raw()).map_err(Failure::runtime)? {
        println!("removed {} (uid {})", removed.path.display(), removed.owner);
    }
    Ok(())
}

fn run(
    config_path: Option<&Path>,
    instance: Option<String>,
    scenario: Option<&str>,
    finger: Option<&str>,
) -> Result<(), Failure> {
    let config = load_config(config_path)?;
    let instance = instance_or_default(instance);
    softfinger_shared::iceoryx_config(&instance).map_err(Failure::input)?;
    let mut plant_events = Vec::new();
    if let Some(scenario) = scenario {
        let suffering: Vec<usize> = match finger {
            Some(name) => {
                config.finger(Some(name)).map_err(Failure::input)?;
                config.fingers.iter().position(|f| f.name == name).into_iter().collect()
            }
            None => (0..config.fingers.len()).collect(),
        };
        for &i in &suffering {
            let finger = &config.fingers[i];
            let name = scenario;
            let scenario = Scenario::resolve(name, finger).map_err(Failure::input)?;
            scenario
                .check_supply(config.supply.pressure_kpa)
                .map_err(|(key, message)| Failure::Input(format!("{name}: {key}: {message}")))?;
            let inlet = config.plant_params(finger, config.supply.pressure_kpa).valves.inlet.conductance;
            plant_events.extend(scenario.plant_events(inlet).map(|(at_s, event)| (at_s, i, event)));
        }
    }
    softfinger::daemon::run::run(&config, &instance, &plant_events).map_err(Failure::runtime)
}

fn calibrate_table(path: &Path) -> Result<(), Failure> {
    let name = path.display().to_string();
    let text = softfinger::toml_input::read_file(path).map_err(Failure::input)?;
    let points = calibrate::read_table(&text, &name).map_err(Failure::input)?;
    let (fit, dead_zone_mpa) = calibrate::fit_table(&points).map_err(|e| Failure::Input(format!("{name}: {e}")))?;
    softfinger::config::CalibrationConfig::from_fit(&fit, dead_zone_mpa)
        .map_err(|e| Failure::Input(format!("{name}: {e}")))?;
    println!("{}", calibrate::snippet(&fit, dead_zone_mpa, &name));
    println!("{}", calibrate::json(&fit, dead_zone_mpa));
    Ok(())
}

fn check_config(path: &Path) -> Result<(), Failure> {
    let config = Config::load(path).map_err(Failure::input)?;
    let names: Vec<&str> = config.fingers.iter().map(|f| f.name.as_str()).collect();
    let backend = match config.hardware.backend {
        softfinger::config::BackendKind::Sim => "the simulated plant".to_owned(),
        softfinger::config::BackendKind::Hardware => {
            let adcs: Vec<String> = config.hardware.adcs.iter().map(|a| format!("{} ({})", a.name, a.device)).collect();
            format!("the hardware backend, ADCs {}", adcs.join(", "))
        }
    };
    println!(
        "{}: valid: {} finger(s) {:?} at {} Hz on {backend}",
        path.display(),
        names.len(),
        names,
        config.control_loop.rate_hz
    );
    Ok(())
}
