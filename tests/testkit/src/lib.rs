//! The support library of every Rust test of softfinger: the daemon's core on a virtual clock
//! (`VirtualDaemon`, where precision is asserted), `fingerd` as a process on an instance of its own
//! with its log kept (`Fingerd`), connecting with a deadline, waiting on telemetry with a dump of
//! every finger and the daemon's log when the wait times out, scratch folders, fingers with angle
//! maps other than their calibration, and the helper programs the tests start (the examples of
//! the crate under test).

mod fingerd;
pub mod raw;
mod true_maps;
mod virtual_daemon;
mod wait;

use std::path::PathBuf;
use std::process::Command;

pub use fingerd::{Fingerd, connect, unique_instance};
pub use true_maps::{CALIBRATION_PRESSURES_KPA, CALIBRATION_SETTLE_S, TRUE_ANGLE_MAPS, config_with_true_angle_maps};
pub use virtual_daemon::{VIRTUAL_EPOCH, VirtualClient, VirtualDaemon};
pub use wait::{TelemetrySubscriber, drain, wait_for, watch};

/// How close a live daemon's finger must come to its setpoint, deg: a loose bound of liveness that a
/// wrong wiring, scaling or law misses whatever the host's load. Precision is asserted in virtual
/// time; the live lanes print theirs. (The Python tests' `LIVE_TOLERANCE_DEG` is the same.)
pub const LIVE_TOLERANCE_DEG: f64 = 2.0;

/// A scratch folder, removed when dropped.
pub fn scratch() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("softfinger-test").tempdir().expect("a scratch folder in the temporary directory")
}

/// A helper program of the tests: the example `name` of the package under test, which `cargo test`
/// builds beside the test binaries (target/<profile>/examples/).
pub fn example(name: &str) -> Command {
    let exe = std::env::current_exe().expect("the test binary's path");
    let profile_dir = exe.parent().and_then(|deps| deps.parent()).expect("the test binary lies in <profile>/deps");
    let path: PathBuf = profile_dir.join("examples").join(name);
    assert!(
        path.is_file(),
        "no helper program {}: `cargo test -p PACKAGE` builds the package's examples, `--test NAME` alone does not \
         (build them first: `cargo build --profile test -p PACKAGE --examples`)",
        path.display()
    );
    Command::new(path)
}

/// Every finger of a telemetry sample, a line each: name, mode, faults, setpoint, estimate, truth.
pub fn describe_fingers(sample: &softfinger_shared::Telemetry, names: &[String]) -> String {
    let mut text = String::new();
    for (i, f) in sample.finger.iter().take(usize::from(sample.finger_count)).enumerate() {
        let name = names.get(i).map_or("?", String::as_str);
        text.push_str(&format!(
            "  {name}: mode {} faults [{}] setpoint {:.2}° estimate {:.2}° true {:.2}° p {:.1} kPa k1 {} k2 {}\n",
            softfinger_client::json::mode_name(f.mode),
            softfinger_shared::fault::describe(f.faults),
            f.setpoint_deg,
            f.theta_est_deg,
            f.theta_true_deg,
            f.p_meas_kpa,
            f.k1,
            f.k2
        ));
    }
    text
}
