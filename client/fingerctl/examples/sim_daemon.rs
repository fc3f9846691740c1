//! A helper of the client tests: `fingerd run` on the built-in simulated hand, as a process of its
//! own (the client's tests cannot name fingerd's binary), until it is killed or signalled.
//!
//! `sim_daemon INSTANCE`

use softfinger::config::{Config, SIM_CONFIG};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let instance = std::env::args().nth(1).ok_or("usage: sim_daemon INSTANCE")?;
    let config = Config::parse(SIM_CONFIG, "sim.toml")?;
    softfinger::daemon::run::run(&config, &instance, &[])?;
    Ok(())
}
