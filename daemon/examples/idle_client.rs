//! A helper of the daemon tests: connects to the daemon, prints `connected`, and waits to be
//! killed.
//!
//! `idle_client INSTANCE`

fn main() -> Result<(), softfinger_client::ClientError> {
    let instance = std::env::args().nth(1).expect("usage: idle_client INSTANCE");
    let _hand = softfinger_client::Hand::connect(&instance)?;
    println!("connected");
    loop {
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
}
