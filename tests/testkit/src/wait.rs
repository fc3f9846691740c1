//! Waiting on a live daemon's telemetry for a condition, bounded in wall time; a wait that times out
//! fails the test with every finger's mode, faults and angles and the daemon's log. (The closures
//! are `dyn`: iceoryx2's generic code is then compiled once, here, not in every test.)

use std::time::{Duration, Instant};

use softfinger_shared::Telemetry;

/// A telemetry stream of `Hand::telemetry`.
pub type TelemetrySubscriber = softfinger_client::TelemetryStream;

/// Reads telemetry until `done` holds for `samples` samples in a row and returns the last of
/// them; after `within` the test fails, naming `what`, with the fingers (`names`) as the last
/// sample showed them and `log()` (the daemon's log).
pub fn wait_for(
    telemetry: &TelemetrySubscriber,
    within: Duration,
    samples: u32,
    what: &str,
    names: &[&str],
    log: &dyn Fn() -> String,
    done: &mut dyn FnMut(&Telemetry) -> bool,
) -> Telemetry {
    let deadline = Instant::now() + within;
    let (mut run, mut last) = (0, None);
    loop {
        while let Some(sample) = telemetry.receive().expect("a telemetry sample") {
            last = Some(sample);
            run = if done(&sample) { run + 1 } else { 0 };
            if run >= samples {
                return sample;
            }
        }
        if Instant::now() >= deadline {
            let names: Vec<String> = names.iter().map(|n| (*n).to_owned()).collect();
            let fingers =
                last.map_or_else(|| "no telemetry at all\n".to_owned(), |s| crate::describe_fingers(&s, &names));
            panic!("never within {within:?}: {what}; the fingers last:\n{fingers}fingerd's log:\n{}", log());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Hands `each` every telemetry sample that arrives within `duration`.
pub fn watch(telemetry: &TelemetrySubscriber, duration: Duration, each: &mut dyn FnMut(&Telemetry)) {
    let until = Instant::now() + duration;
    while Instant::now() < until {
        while let Some(sample) = telemetry.receive().expect("a telemetry sample") {
            each(&sample);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// Drops every telemetry sample that has arrived.
pub fn drain(telemetry: &TelemetrySubscriber) {
    while telemetry.receive().expect("a telemetry sample").is_some() {}
}
