//! Measures a running fingerd through its telemetry: the loop's wake-up latency and execution time
//! (percentiles), overruns, setpoint-publish to valve-command latency, and the samples lost by
//! subscribers that keep up while others (up to 8 in all) read too.
//!
//! `cargo run --release -p softfinger-client --features figures --example loop_figures -- INSTANCE DURATION_S [SUBSCRIBERS [OUT_DIR]]`
//! against `fingerd run --instance INSTANCE` (see bench/latency.sh). With OUT_DIR it also writes
//! `rust_setpoint_latency_us.csv` (one latency per line) and `loop_wake_latency_hist.csv`
//! (`latency_us,count`), for the plot.

use std::time::{Duration, Instant};

use softfinger_client::{Hand, monotonic_ns, setpoint_kind};

/// Nanoseconds recorded with 3 significant digits, from 1 ns to an hour.
fn histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds")
}

/// The quantile `q` of `ns`, µs (NaN when nothing was recorded).
fn percentile(ns: &hdrhistogram::Histogram<u64>, q: f64) -> f64 {
    if ns.is_empty() { f64::NAN } else { ns.value_at_quantile(q) as f64 / 1e3 }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let instance = args.get(1).cloned().unwrap_or_else(|| "bench".into());
    let duration_s: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let subscribers: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(8).max(1);
    let out_dir = args.get(4).map(std::path::PathBuf::from);
    let mut hand = match Hand::connect(&instance) {
        Ok(hand) => hand,
        Err(e) => {
            eprintln!("loop_figures: {e}");
            std::process::exit(1);
        }
    };
    let readers: Vec<_> = (0..subscribers).map(|_| hand.telemetry().expect("telemetry")).collect();
    let mut last_cycle = vec![None::<u64>; subscribers];
    let mut lost = vec![0u64; subscribers];
    let mut received = vec![0u64; subscribers];
    let mut wake = histogram();
    let mut exec = histogram();
    let mut overruns = (None, 0u64);
    let mut setpoint_latency = histogram();
    let mut setpoint_latencies_us: Vec<f64> = Vec::new();
    let mut round_trip = histogram();
    let mut pending: Option<(f64, u64)> = None;
    let mut next_setpoint = Instant::now();
    let fingers = ["thumb", "index", "middle", "ring", "little"];
    for (i, finger) in fingers.iter().enumerate() {
        hand.command(finger, setpoint_kind::ANGLE, 20.0 + 5.0 * i as f64, 1, 0).expect("setpoint accepted");
    }
    let mut toggle = false;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < duration_s {
        if pending.is_none() && Instant::now() >= next_setpoint {
            toggle = !toggle;
            let angle = if toggle { 30.5 } else { 30.0 };
            let sent = monotonic_ns();
            let sequence = hand.send("index", setpoint_kind::ANGLE, angle, 1, 0).expect("send");
            hand.verdict(sequence, Duration::from_secs(1)).expect("accepted");
            round_trip.saturating_record(monotonic_ns().saturating_sub(sent).max(1));
            pending = Some((angle, sent));
            next_setpoint = Instant::now() + Duration::from_millis(20);
        }
        for (r, reader) in readers.iter().enumerate() {
            while let Some(sample) = reader.receive().expect("receive") {
                if let Some(previous) = last_cycle[r] {
                    lost[r] += sample.cycle.saturating_sub(previous + 1);
                }
                last_cycle[r] = Some(sample.cycle);
                received[r] += 1;
                if r == 0 {
                    wake.saturating_record(sample.timing.wake_latency_ns.max(1));
                    exec.saturating_record(sample.timing.execution_ns.max(1));
                    overruns.0.get_or_insert(sample.timing.overruns);
                    overruns.1 = sample.timing.overruns;
                    if let Some((angle, sent)) = pending
                        && (sample.finger[1].setpoint_deg - angle).abs() < 1e-9
                    {
                        let latency_ns = sample.t_ns.saturating_sub(sent).max(1);
                        setpoint_latency.saturating_record(latency_ns);
                        setpoint_latencies_us.push(latency_ns as f64 / 1e3);
                        pending = None;
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let _ = hand.refusals();
    println!("samples {} over {duration_s} s from {subscribers} subscribers", received[0]);
    println!(
        "wake-up latency µs: p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1}",
        percentile(&wake, 0.5),
        percentile(&wake, 0.99),
        percentile(&wake, 0.999),
        percentile(&wake, 1.0)
    );
    println!(
        "execution µs: p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1}",
        percentile(&exec, 0.5),
        percentile(&exec, 0.99),
        percentile(&exec, 0.999),
        percentile(&exec, 1.0)
    );
    println!("overruns during the run: {} (periods skipped)", overruns.1 - overruns.0.unwrap_or(0));
    println!(
        "setpoint publish → valve command µs ({} setpoints): p50 {:.0} p99 {:.0} max {:.0}",
        setpoint_latency.len(),
        percentile(&setpoint_latency, 0.5),
        percentile(&setpoint_latency, 0.99),
        percentile(&setpoint_latency, 1.0)
    );
    println!(
        "command → verdict round trip µs: p50 {:.0} p99 {:.0} max {:.0}",
        percentile(&round_trip, 0.5),
        percentile(&round_trip, 0.99),
        percentile(&round_trip, 1.0)
    );
    println!("telemetry samples lost per subscriber: {lost:?} (received {received:?})");
    if let Some(dir) = out_dir {
        let lines: String = setpoint_latencies_us.iter().map(|us| format!("{us:.1}\n")).collect();
        std::fs::write(dir.join("rust_setpoint_latency_us.csv"), lines).expect("writing the latencies");
        let mut hist = String::from("latency_us,count\n");
        for bucket in wake.iter_linear(1000) {
            if bucket.count_since_last_iteration() > 0 {
                hist += &format!("{},{}\n", bucket.value_iterated_to() / 1000, bucket.count_since_last_iteration());
            }
        }
        std::fs::write(dir.join("loop_wake_latency_hist.csv"), hist).expect("writing the histogram");
    }
}
