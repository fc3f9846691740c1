//! Logging of every program (fingerd, fingerctl, the Zenoh bridge): tracing to stderr, filtered by `RUST_LOG` (its directives, for
//! example `RUST_LOG=debug` or `RUST_LOG=softfinger=debug`), else by a default per binary.
//! iceoryx2 logs through tracing too (its target `iceoryx2_bb_loggers`), silent below errors unless
//! `RUST_LOG` asks for it.

use tracing_subscriber::EnvFilter;

/// fingerd's filter when `RUST_LOG` is unset.
pub const DAEMON_DEFAULT: &str = "info,iceoryx2_bb_loggers=error";
/// fingerctl's and the bridge's filter when `RUST_LOG` is unset: warnings only, so that its output is the command's.
pub const CLIENT_DEFAULT: &str = "warn,iceoryx2_bb_loggers=error";

/// Installs the subscriber once per process (later calls keep the first).
pub fn init(default_filter: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_filter));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(ansi)
        .try_init();
}
