//! `fingerd`: the softfinger daemon's command line: `run` (the daemon; plain `fingerd` runs the built-in
//! `config/sim.toml`), `simulate` (the offline simulator), `calibrate` (fit a finger's angle map) and
//! `check-config`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use softfinger::calibrate;
use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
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
    /// Fit θ = μ1·p² + μ2·p to a table with header `pressure_mpa,angle_deg`.
    Calibrate {
        /// The calibration table (CSV).
        table: PathBuf,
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command.unwrap_or(Command::Run { config: None, instance: None }) {
        Command::Run { config, instance } => run(config.as_deref(), instance),
        Command::Simulate { scenario, config, controller, supply_kpa, seed, out, finger } => {
            simulate(&scenario, config.as_deref(), controller, supply_kpa, seed, &out, finger.as_deref())
        }
        Command::Calibrate { table } => calibrate_table(&table),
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
    let finger = config.finger(finger_name).map_err(Failure::Input)?;
    let scenario = Scenario::resolve(scenario_name, finger).map_err(|e| Failure::Input(e.to_string()))?;
    if let Some(s) = supply_kpa
        && !(s.is_finite() && s > 0.0 && s <= 1000.0)
    {
        return Err(Failure::Input(format!("--supply-kpa must lie in (0, 1000] kPa, got {s}")));
    }
    let supply = supply_kpa.or(scenario.supply_kpa).unwrap_or(config.supply.pressure_kpa);
    let law = controller.unwrap_or(finger.controller.law);
    std::fs::create_dir_all(out).map_err(|e| Failure::Runtime(format!("{}: {e}", out.display())))?;

    let setup = runner::Setup { config: &config, finger, law, supply_kpa: supply, seed };
    let (rows, summary) = runner::run_collect(&setup, &scenario);
    let name = scenario.output_name();
    let csv_path = out.join(format!("{name}.csv"));
    let png_path = out.join(format!("{name}.png"));
    outputs::write_csv(&csv_path, &rows).map_err(Failure::Runtime)?;
    if let Some(warning) =
        outputs::write_plot(&png_path, &rows, &format!("{name}: {}, supply {supply} kPa, seed {seed}", law.name()))
            .map_err(Failure::Runtime)?
    {
        eprintln!("fingerd: warning: {warning}");
    }
    let figures = metrics::compute(&rows, &scenario);
    println!("wrote {} ({} rows) and {}", csv_path.display(), summary.periods, png_path.display());
    let mut json = serde_json::to_value(&figures).map_err(|e| Failure::Runtime(e.to_string()))?;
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
        object.insert("learned_gain_k1".into(), known.gain[0].into());
        object.insert("learned_gain_k2".into(), known.gain[1].into());
        object.insert("learned_noise_kpa".into(), (known.noise_pa * 1e-3).into());
    }
    println!("{json}");
    Ok(())
}

fn load_config(path: Option<&Path>) -> Result<Config, Failure> {
    match path {
        Some(path) => Config::load(path),
        None => Config::parse(SIM_CONFIG, "config/sim.toml (built in)"),
    }
    .map_err(|e| Failure::Input(e.to_string()))
}

fn run(config_path: Option<&Path>, instance: Option<String>) -> Result<(), Failure> {
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt().with_writer(std::io::stderr).with_target(false).with_ansi(ansi).init();
    let config = load_config(config_path)?;
    let instance = instance
        .or_else(|| std::env::var("SOFTFINGER_INSTANCE").ok())
        .unwrap_or_else(|| softfinger_shared::service::DEFAULT_INSTANCE.to_owned());
    softfinger_shared::iceoryx_config(&instance).map_err(Failure::Input)?;
    softfinger::daemon::run::run(&config, &instance).map_err(Failure::Runtime)
}

fn calibrate_table(path: &Path) -> Result<(), Failure> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| Failure::Input(format!("{name}: cannot read: {e}")))?;
    let points = calibrate::read_table(&text, &name).map_err(Failure::Input)?;
    let (fit, dead_zone_mpa) = calibrate::fit_table(&points).map_err(|e| Failure::Input(format!("{name}: {e}")))?;
    println!("# θ = μ1·p² + μ2·p fitted by least squares to {} points of {name}", fit.points);
    println!("# R² = {:.5}, RMSE = {:.3} deg; paste into the finger's section:", fit.r2, fit.rmse_deg);
    println!("[finger.calibration]");
    println!("mu1 = {:.4}", fit.mu1);
    println!("mu2 = {:.4}", fit.mu2);
    println!("dead_zone_mpa = {dead_zone_mpa:.4}");
    let json = serde_json::json!({
        "mu1": fit.mu1,
        "mu2": fit.mu2,
        "r2": fit.r2,
        "rmse_deg": fit.rmse_deg,
        "points": fit.points,
        "dead_zone_mpa": dead_zone_mpa,
    });
    println!("{json}");
    Ok(())
}

fn check_config(path: &Path) -> Result<(), Failure> {
    let config = Config::load(path).map_err(|e| Failure::Input(e.to_string()))?;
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
