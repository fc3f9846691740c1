//! The soak's two telemetry subscribers (bench/soak.sh): one that keeps up and counts the samples it
//! lost (gaps in the cycle numbers), and one that never reads, so that the daemon must cope with a
//! subscriber whose buffer stays full.
//!
//! `soak_subscribers INSTANCE DURATION_S` prints `received R lost L` at the end (exit 1 on error).

use std::time::{Duration, Instant};

use softfinger_client::Hand;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(instance), Some(duration_s)) = (args.get(1), args.get(2).and_then(|s| s.parse::<f64>().ok())) else {
        eprintln!("usage: soak_subscribers INSTANCE DURATION_S");
        std::process::exit(2);
    };
    let result = (|| {
        let hand = Hand::connect(instance)?;
        let reader = hand.telemetry()?;
        let _never_read = hand.telemetry()?;
        let (mut received, mut lost, mut last) = (0u64, 0u64, None::<u64>);
        let end = Instant::now() + Duration::from_secs_f64(duration_s);
        while Instant::now() < end {
            while let Some(sample) = reader.receive().map_err(softfinger_client::ipc("telemetry"))? {
                received += 1;
                if let Some(previous) = last {
                    lost += sample.cycle.saturating_sub(previous + 1);
                }
                last = Some(sample.cycle);
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        Ok::<_, softfinger_client::ClientError>((received, lost))
    })();
    match result {
        Ok((received, lost)) => println!("received {received} lost {lost}"),
        Err(e) => {
            eprintln!("soak_subscribers: {e}");
            std::process::exit(1);
        }
    }
}
