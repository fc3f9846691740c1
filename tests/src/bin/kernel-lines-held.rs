//! A helper of the kernel-device tests (`sigkill_releases_the_lines`): opens every K1 of the five
//! fingers on the gpio-sim lines, prints `ready`, and waits to be killed.

use std::time::Duration;

use softfinger::hw::gpio_valves::GpioValveBank;
use softfinger::interface::{ValveBank, ValveCommand};
use softfinger_tests::kernel::five_fingers;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut bank = GpioValveBank::open(&five_fingers(), ValveCommand::Vent, "kernel-test")?;
    bank.write(&[ValveCommand::Fill; 5])?;
    println!("ready");
    std::thread::sleep(Duration::from_secs(60));
    Ok(())
}
