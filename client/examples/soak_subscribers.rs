//! The soak's two telemetry subscribers (bench/soak.sh): one that keeps up and counts the samples it
//! lost (gaps in the cycle numbers), and one that never reads, so that the daemon must cope with a
//! subscriber whose buffer stays full. Of the lost samples, those lost while the reader was away
//! long enough to fill its buffer (a read that finds it full and a gap before its first sample:
//! the host did not run the reader for about 200 ms) are counted apart, as overflowed: the buffer
//! drops its oldest then by design. Any other gap is a sample the daemon did not deliver.
//!
//! `soak_subscribers INSTANCE DURATION_S` prints `received R lost L overflowed O longest_away_ms A`
//! at the end (exit 1 on error).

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
        let full = reader.buffer_size() as u64;
        let (mut received, mut lost, mut overflowed, mut last) = (0u64, 0u64, 0u64, None::<u64>);
        let mut longest_away = Duration::ZERO;
        let mut read_at = Instant::now();
        let end = Instant::now() + Duration::from_secs_f64(duration_s);
        while Instant::now() < end {
            longest_away = longest_away.max(read_at.elapsed());
            read_at = Instant::now();
            let (mut batch, mut first_gap) = (0u64, 0u64);
            while let Some(sample) = reader.receive()? {
                let gap = last.map_or(0, |previous| sample.cycle.saturating_sub(previous + 1));
                if batch == 0 {
                    first_gap = gap;
                }
                batch += 1;
                lost += gap;
                last = Some(sample.cycle);
            }
            if batch >= full {
                overflowed += first_gap;
            }
            received += batch;
            std::thread::sleep(Duration::from_micros(500));
        }
        Ok::<_, softfinger_client::ClientError>((received, lost, overflowed, longest_away))
    })();
    match result {
        Ok((received, lost, overflowed, away)) => {
            println!("received {received} lost {lost} overflowed {overflowed} longest_away_ms {}", away.as_millis())
        }
        Err(e) => {
            eprintln!("soak_subscribers: {e}");
            std::process::exit(1);
        }
    }
}
