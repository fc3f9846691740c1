//! A helper of the daemon tests: streams a sine (30 ± 5°, 0.5 Hz) to finger `index` under a
//! 250 ms lease until it is killed.
//!
//! `stream_client INSTANCE`

use std::time::{Duration, Instant};

use softfinger_client::{Hand, Stream};

fn main() -> Result<(), softfinger_client::ClientError> {
    let instance = std::env::args().nth(1).expect("usage: stream_client INSTANCE");
    let mut hand = Hand::connect(&instance)?;
    let mut stream = Stream::start(&mut hand, "index", 30.0, 1, 250)?;
    let start = Instant::now();
    loop {
        let t = start.elapsed().as_secs_f64();
        stream.send(30.0 + 5.0 * (std::f64::consts::PI * t).sin())?;
        std::thread::sleep(Duration::from_millis(2));
    }
}
