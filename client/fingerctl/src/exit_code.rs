//! fingerctl's exit codes, one meaning each: the table that `fingerctl --help` prints and
//! docs/fingerctl.md shows (a test compares them), and the code of each failure.

use softfinger_client::ClientError;

/// The exit codes: the code, its name, what it means.
pub const TABLE: [(u8, &str, &str); 13] = [
    (0, "done", "the command did what it was asked (a recording stopped by SIGINT or SIGTERM too)"),
    (1, "no-daemon", "no fingerd serves the instance"),
    (2, "bad-arguments", "an argument is wrong, named with its range; checked before anything connects"),
    (3, "refused", "fingerd refused the command, with its reason"),
    (4, "restarted", "fingerd restarted while the command used it; connect again"),
    (5, "gone", "fingerd's process ended while the command used it"),
    (6, "not-responding", "fingerd's process lives but publishes nothing (stopped or hung)"),
    (7, "permission", "the instance's files or the gate's sockets refuse this user (the groups to join are named)"),
    (8, "limit", "a limit is reached, named: too many clients of one kind, or no room left in /dev/shm"),
    (9, "timed-out", "an answer (a verdict, the status, the configuration, telemetry) did not come in time"),
    (10, "file", "a file could not be read or written"),
    (11, "ipc", "another iceoryx2 failure, with the port or service it happened on, or the gate's protocol broken"),
    (12, "internal", "a thread of fingerctl's own could not start or died"),
];

/// The exit code of a failure.
pub fn of(error: &ClientError) -> u8 {
    match error {
        ClientError::NoDaemon { .. } => 1,
        ClientError::Input(_) => 2,
        ClientError::Refused { .. } => 3,
        ClientError::DaemonRestarted { .. } => 4,
        ClientError::DaemonGone { .. } => 5,
        ClientError::NotResponding { .. } => 6,
        ClientError::Permission { .. } | ClientError::NotAMember { .. } => 7,
        ClientError::Limit { .. } | ClientError::NoSharedMemory(_) => 8,
        ClientError::Timeout(_) => 9,
        ClientError::Io { .. } => 10,
        ClientError::Ipc { .. } | ClientError::Gate { .. } => 11,
        ClientError::LeaseThread(_) | ClientError::LeaseThreadDied => 12,
    }
}

/// The table as `fingerctl --help` ends.
pub fn help() -> String {
    let rows: Vec<String> =
        TABLE.iter().map(|(code, name, meaning)| format!("  {code:>2}  {name:<15} {meaning}")).collect();
    format!("Exit codes:\n{}", rows.join("\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_is_in_the_table_once_and_the_docs_show_the_table() {
        let codes: Vec<u8> = TABLE.iter().map(|row| row.0).collect();
        assert_eq!(codes, (0..TABLE.len() as u8).collect::<Vec<_>>(), "codes 0, 1, 2, … in order");
        let docs = include_str!("../../../docs/fingerctl.md");
        for (code, name, meaning) in TABLE {
            let row = format!("| {code} | `{name}` | {meaning} |");
            assert!(docs.contains(&row), "docs/fingerctl.md lacks the row {row}");
        }
    }
}
