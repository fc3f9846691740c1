//! `fingerctl`: the command-line client of fingerd. A skeleton: the daemon and its IPC come with the
//! daemon issue, and until then every command says so and exits non-zero.

use clap::Parser;

#[derive(Parser)]
#[command(name = "fingerctl", version, about = "Command-line client of fingerd (skeleton: no daemon IPC yet)")]
struct Cli {
    /// The command and its arguments (status, set, step, sine, record, monitor, vent, clear-fault).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    command: Vec<String>,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let name = cli.command.first().map_or("(none)", String::as_str);
    eprintln!(
        "fingerctl: command {name:?} is not available: this build has no daemon IPC yet (protocol v{} is being defined); \
         use `fingerd simulate` to run the controller against the simulated plant",
        softfinger_client::PROTOCOL_VERSION
    );
    std::process::ExitCode::from(2)
}
