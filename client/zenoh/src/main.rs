//! `softfinger-zenoh`: the hand on Zenoh, for machines other than the daemon's. Telemetry
//! (decimated), status and events go out on `softfinger/<instance>/…`; setpoints come in on
//! `softfinger/<instance>/setpoint/<finger>` from the clients on the configuration's allow list
//! only, enforced by Zenoh's access control. See docs/zenoh.md.

mod bridge;
mod config;
mod payload;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::Parser;

use crate::config::BridgeConfig;

#[derive(Parser)]
#[command(version, about = "A Zenoh bridge to fingerd: the hand's telemetry out, leased setpoints in")]
struct Cli {
    /// The bridge's configuration (TOML; see config/zenoh.toml). Without it, the defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// The daemon's instance, over the configuration's `instance`.
    #[arg(long)]
    instance: Option<String>,
    /// Endpoints to listen on, over the configuration's `zenoh.listen` (repeat for several).
    #[arg(long)]
    listen: Vec<String>,
    /// Endpoints to connect to, over the configuration's `zenoh.connect` (repeat for several).
    #[arg(long)]
    connect: Vec<String>,
    /// Print the Zenoh configuration the bridge would open its session with, and exit.
    #[arg(long)]
    print_zenoh_config: bool,
}

fn configuration(cli: &Cli) -> Result<BridgeConfig, config::ConfigError> {
    let mut config = match &cli.config {
        Some(path) => BridgeConfig::load(path)?,
        None => BridgeConfig::default(),
    };
    if let Some(instance) = &cli.instance {
        config.instance = instance.clone();
    }
    if !cli.listen.is_empty() {
        config.zenoh.listen = cli.listen.clone();
    }
    if !cli.connect.is_empty() {
        config.zenoh.connect = cli.connect.clone();
    }
    config.validate()?;
    Ok(config)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    softfinger_shared::logging::init(softfinger_shared::logging::CLIENT_DEFAULT);
    let config = match configuration(&cli) {
        Ok(config) => config,
        Err(e) => {
            eprintln!("softfinger-zenoh: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.print_zenoh_config {
        return match config.zenoh_config() {
            Ok(zenoh) => {
                println!("{zenoh}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("softfinger-zenoh: {e}");
                ExitCode::from(2)
            }
        };
    }
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        if let Err(e) = signal_hook::flag::register(signal, Arc::clone(&stop)) {
            eprintln!("softfinger-zenoh: handling signal {signal}: {e}");
            return ExitCode::FAILURE;
        }
    }
    let commands = &config.commands;
    let access = if config.accepts_commands() {
        format!(
            "setpoints from users {:?}, certificates {:?}, ids {:?}",
            commands.allow_usernames, commands.allow_cert_common_names, commands.allow_zids
        )
    } else {
        "read-only".into()
    };
    let result = bridge::run(&config, &stop, |session| {
        eprintln!(
            "softfinger-zenoh: instance {:?} on Zenoh {} ({}, listening on {:?}), telemetry {} Hz per finger, {access}",
            config.instance,
            session.zid(),
            config.zenoh.mode,
            config.zenoh.listen,
            config.telemetry.rate_hz
        );
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("softfinger-zenoh: {e}");
            ExitCode::FAILURE
        }
    }
}
