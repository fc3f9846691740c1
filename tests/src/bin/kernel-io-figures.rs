//! The I/O figures of the hardware backend, measured in the guest (`tests/kernel/run.sh --figures`
//! runs it after the tests): for a five-finger hand, the time of one
//! cycle's valve write (one set_values ioctl for ten lines of one chip), of one MCP3208 sweep over
//! five channels (one SPI message), of one ADS1015 conversion read (one SMBus word read), and of
//! the loop's read of the five sampled pressures.

use std::sync::Arc;
use std::time::Instant;

use softfinger::hw::adc::{Ads1x15, Mcp320x};
use softfinger::hw::ads1x15_i2c::Ads1x15I2c;
use softfinger::hw::gpio_valves::{FingerValveLines, GpioValveBank, LineId, release_held_lines};
use softfinger::hw::mcp320x_spi::Mcp320xSpi;
use softfinger::hw::sampler::{AdcDevice, SampleSlot, SampledPressures};
use softfinger::interface::{CycleTime, PressureInputs, ValveBank, ValveCommand};

use softfinger_tests::kernel::devices::{GPIO_CHIP, I2C_ADDRESS, I2C_BUS, SPI_DEVICE};

const SAMPLES: usize = 20_000;

fn report(what: &str, ns: Vec<u64>) {
    let mut histogram = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds");
    for sample in &ns {
        histogram.saturating_record((*sample).max(1));
    }
    let at = |q: f64| histogram.value_at_quantile(q) as f64 / 1e3;
    println!(
        "FIGURE io {what}: p50 {:.2} us, p99 {:.2} us, p99.9 {:.2} us, max {:.2} us ({} samples)",
        at(0.5),
        at(0.99),
        at(0.999),
        histogram.max() as f64 / 1e3,
        ns.len()
    );
}

fn time(mut f: impl FnMut()) -> Vec<u64> {
    for _ in 0..100 {
        f();
    }
    (0..SAMPLES)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_nanos() as u64
        })
        .collect()
}

fn main() {
    release_held_lines();
    let fingers: Vec<FingerValveLines> = (0..5u32)
        .map(|i| FingerValveLines {
            finger: format!("f{i}"),
            chip: GPIO_CHIP.into(),
            k1: LineId::Offset(2 * i),
            k2: LineId::Offset(2 * i + 1),
        })
        .collect();
    let mut bank = GpioValveBank::open(&fingers, ValveCommand::Vent, "io-figures").unwrap();
    let patterns = [[ValveCommand::Fill; 5], [ValveCommand::Hold; 5], [ValveCommand::Vent; 5]];
    let mut k = 0;
    report(
        "valve write, 5 fingers (10 lines, 1 ioctl)",
        time(|| {
            k += 1;
            bank.write(&patterns[k % 3]).unwrap();
        }),
    );
    drop(bank);
    release_held_lines();

    let mut mcp = Mcp320xSpi::open(SPI_DEVICE, Mcp320x::Mcp3208, 1_000_000, 3.3, &[0, 1, 2, 3, 4]).unwrap();
    let mut volts = [0.0; 5];
    report("MCP3208 sweep, 5 channels (1 SPI message)", time(|| mcp.sweep(&mut volts).unwrap()));

    let mut ads = Ads1x15I2c::open(I2C_BUS, I2C_ADDRESS, Ads1x15::Ads1015, &[0]).unwrap();
    let mut one = [0.0];
    let sleep = std::time::Duration::from_secs_f64(1.1 / Ads1x15::Ads1015.samples_per_s());
    let read = time(|| ads.sweep(&mut one).unwrap());
    report("ADS1015 sweep, 1 channel (conversion wait + 1 SMBus read)", read.clone());
    report(
        "ADS1015 read alone (sweep minus the nominal wait: the SMBus read and the sleep's overshoot)",
        read.iter().map(|ns| ns.saturating_sub(sleep.as_nanos() as u64)).collect(),
    );

    let slots: Arc<[SampleSlot]> = (0..5).map(|_| SampleSlot::default()).collect();
    let mut inputs = SampledPressures::new(slots, u32::MAX);
    let mut p = [0.0; 5];
    let any_time = CycleTime { now_ns: 0, elapsed_s: 0.0 };
    report("loop's read of 5 sampled pressures", time(|| inputs.read(&any_time, &mut p).unwrap()));
}
