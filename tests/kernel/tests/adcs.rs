//! The pressure ADC drivers through the kernel: MCP3208 conversions through spidev and the
//! emulated converter, ADS1015/ADS1115 register access through i2c-stub, and the faults — a failing
//! bus, an absent device, out-of-range voltages, a stuck reading — up to the hand loop, which vents
//! the finger on its gpio-sim lines.

use std::sync::Arc;
use std::time::{Duration, Instant};

use softfinger::config::Config;
use softfinger::hw::adc::{Ads1x15, Mcp320x};
use softfinger::hw::ads1x15_i2c::Ads1x15I2c;
use softfinger::hw::gpio_valves::release_held_lines;
use softfinger::hw::hardware_hand::HardwareHand;
use softfinger::hw::mcp320x_spi::Mcp320xSpi;
use softfinger::hw::pressure_sensor::{SensorChannel, Transfer};
use softfinger::hw::sampler::{AdcDevice, SampleSlot, SampledChannel, SampledPressures, Sampler};
use softfinger::interface::PressureInputs;
use softfinger::rt::hand_loop::{FingerCommand, HandLoop, LoopFinger, Target};
use softfinger_shared::{LoopTiming, fault, mode};

use softfinger_tests::kernel::devices::{
    I2C_ADDRESS, I2C_BUS, I2cStub, SPI_DEVICE, SpiAdcSim, ads1115_register, mcp_code, sim_lines,
};
use softfinger_tests::kernel::{KERNEL_HAND, adc_volts};

use crate::allocations::allocations;

/// The sensors of kernel-hand.toml: 0.5–4.5 V over 1 MPa through a 0.667 divider.
const TRANSFER: Transfer =
    Transfer { volts_at_zero: 0.5, volts_at_full: 4.5, range_pa: 1e6, divider: 0.667, tolerance_v: 0.2 };

fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !done() {
        assert!(Instant::now() < deadline, "never: {what}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn mcp3208_conversions_through_spidev() {
    let mut sim = SpiAdcSim::open();
    let codes = [100, 500, 1000, 2000, 3000, 4000, 4095, 0];
    sim.set_codes(&codes);
    let mut adc = Mcp320xSpi::open(SPI_DEVICE, Mcp320x::Mcp3208, 1_000_000, 3.3, &[0, 1, 2, 3, 4, 5, 6, 7]).unwrap();
    let before = SpiAdcSim::conversions();
    let mut volts = [0.0; 8];
    adc.sweep(&mut volts).unwrap();
    assert_eq!(SpiAdcSim::conversions() - before, 8, "one conversion per channel, in one message");
    for (k, (&v, &code)) in volts.iter().zip(&codes).enumerate() {
        assert!((v - f64::from(code) * 3.3 / 4096.0).abs() < 1e-12, "channel {k}: {v} V for code {code}");
    }
    let mut some = Mcp320xSpi::open(SPI_DEVICE, Mcp320x::Mcp3208, 1_000_000, 3.3, &[5, 2]).unwrap();
    let mut two = [0.0; 2];
    some.sweep(&mut two).unwrap();
    assert_eq!(two.map(|v| (v * 4096.0 / 3.3).round() as u16), [4000, 1000], "channels in the configured order");

    SpiAdcSim::set_failing(true);
    let error = some.sweep(&mut two).expect_err("a failing bus is an error");
    SpiAdcSim::set_failing(false);
    println!("a failing SPI transfer: {error}");
    some.sweep(&mut two).unwrap();

    let error = Mcp320xSpi::open("/dev/spidev9.0", Mcp320x::Mcp3204, 1_000_000, 3.3, &[0]).err().unwrap().to_string();
    assert!(error.contains("/dev/spidev9.0"), "{error}");
    let error = Mcp320xSpi::open(SPI_DEVICE, Mcp320x::Mcp3204, 1_000_000, 3.3, &[4]).err().unwrap().to_string();
    assert!(error.contains("no channel 4"), "{error}");
}

#[test]
fn ads1x15_conversions_through_i2c_stub() {
    let mut stub = I2cStub::open();
    let mut adc = Ads1x15I2c::open(I2C_BUS, I2C_ADDRESS, Ads1x15::Ads1115, &[1]).unwrap();
    assert_eq!(stub.register(1), 0x52e3, "AIN1, ±4.096 V, continuous, 860 SPS, comparator off");
    stub.set_register(0, 0x4000);
    let mut volts = [0.0];
    adc.sweep(&mut volts).unwrap();
    assert!((volts[0] - 2.048).abs() < 1e-12, "{}", volts[0]);

    let mut adc = Ads1x15I2c::open(I2C_BUS, I2C_ADDRESS, Ads1x15::Ads1015, &[0, 2]).unwrap();
    stub.set_register(0, 0x2350);
    let mut volts = [0.0; 2];
    adc.sweep(&mut volts).unwrap();
    assert_eq!(stub.register(1), 0x62e3, "the multiplexer was left on AIN2");
    assert!((volts[1] - f64::from(0x235) * 0.002).abs() < 1e-12, "{volts:?}");

    let error = Ads1x15I2c::open(I2C_BUS, 0x49, Ads1x15::Ads1015, &[0]).err().expect("nobody at 0x49").to_string();
    assert!(error.contains("0x49") && error.contains(I2C_BUS), "{error}");
    let error = Ads1x15I2c::open("/dev/i2c-7", 0x48, Ads1x15::Ads1015, &[0]).err().expect("no bus 7").to_string();
    assert!(error.contains("/dev/i2c-7"), "{error}");
}

/// A sampler over `adc` feeding one slot; its sensor zeroes over 8 sweeps, sticks after 50.
fn sampled(adc: Box<dyn AdcDevice>, sample_hz: f64) -> (Sampler, SampledPressures) {
    let slots: Arc<[SampleSlot]> = [SampleSlot::default()].into_iter().collect();
    let channel = SampledChannel { slot: 0, sensor: SensorChannel::new(TRANSFER, 8, 20e3, 50) };
    let sampler =
        Sampler::spawn("test".into(), adc, vec![channel], Arc::clone(&slots), (1e9 / sample_hz) as u64, (10, None))
            .unwrap();
    (sampler, SampledPressures::new(slots, 1_000_000))
}

fn read_until(inputs: &mut SampledPressures, what: &str, mut done: impl FnMut(f64, u32) -> bool) {
    let mut p = [0.0];
    wait_for(what, || {
        inputs.read(&softfinger::interface::CycleTime { now_ns: 0, elapsed_s: 0.0 }, &mut p).unwrap();
        done(p[0], inputs.faults(0).bits())
    });
}

#[test]
fn spi_read_errors_out_of_range_and_stuck_readings_are_faults() {
    let mut sim = SpiAdcSim::open();
    let adc = Mcp320xSpi::open(SPI_DEVICE, Mcp320x::Mcp3208, 1_000_000, 3.3, &[3]).unwrap();
    // A live sensor: the code moves by a bit, at 0 kPa and then at 200 kPa. At 0 kPa before the
    // sampler starts, which takes its zero from its first readings (not the last test's codes).
    let live = |sim: &mut SpiAdcSim, pa: f64, k: u16| sim.set_codes(&[0, 0, 0, mcp_code(adc_volts(pa)) + k % 2]);
    live(&mut sim, 0.0, 0);
    let (sampler, mut inputs) = sampled(Box::new(adc), 1000.0);
    let mut k = 0;
    wait_for("a zero", || {
        k += 1;
        live(&mut sim, 0.0, k);
        inputs.waiting().is_empty()
    });
    read_until(&mut inputs, "200 kPa", |p, _| {
        k += 1;
        live(&mut sim, 200e3, k);
        (p - 200e3).abs() < 2e3
    });
    SpiAdcSim::set_failing(true);
    read_until(&mut inputs, "a read error", |p, f| p.is_nan() && f & fault::SENSOR_READ_ERROR != 0);
    SpiAdcSim::set_failing(false);
    sim.set_codes(&[0, 0, 0, 0]);
    read_until(&mut inputs, "an open wire", |p, f| p.is_nan() && f & fault::SENSOR_OUT_OF_RANGE != 0);
    sim.set_codes(&[0, 0, 0, 4095]);
    read_until(&mut inputs, "a short", |p, f| p.is_nan() && f & fault::SENSOR_OUT_OF_RANGE != 0);
    sim.set_codes(&[0, 0, 0, mcp_code(adc_volts(100e3))]);
    read_until(&mut inputs, "a stuck reading", |p, f| p.is_nan() && f & fault::SENSOR_STUCK != 0);
    drop(sampler);
}

#[test]
fn i2c_out_of_range_values_are_faults() {
    let mut stub = I2cStub::open();
    let adc = Ads1x15I2c::open(I2C_BUS, I2C_ADDRESS, Ads1x15::Ads1015, &[0]).unwrap();
    let register = |pa: f64, k: u16| (((adc_volts(pa) / 0.002).round() as u16) + k % 2) << 4;
    // At 0 kPa before the sampler starts: it takes its zero from its first readings, and the test
    // before left 1.13 V (about 300 kPa) in the register; a zero over 20 kPa is a fault for good.
    stub.set_register(0, register(0.0, 0));
    let (sampler, mut inputs) = sampled(Box::new(adc), 3000.0);
    let mut k = 0;
    wait_for("a zero", || {
        k += 1;
        stub.set_register(0, register(0.0, k));
        inputs.waiting().is_empty()
    });
    read_until(&mut inputs, "300 kPa", |p, _| {
        k += 1;
        stub.set_register(0, register(300e3, k));
        (p - 300e3).abs() < 5e3
    });
    stub.set_register(0, 0x7ff0);
    read_until(&mut inputs, "a short to the supply", |p, f| p.is_nan() && f & fault::SENSOR_OUT_OF_RANGE != 0);
    drop(sampler);
}

#[test]
fn a_sensor_fault_vents_its_finger_on_the_lines() {
    release_held_lines();
    let config = Config::parse(KERNEL_HAND, "kernel-hand.toml").unwrap();
    let mut sim = SpiAdcSim::open();
    let mut stub = I2cStub::open();
    // Live sensors at 0 kPa while the hand zeroes them.
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let wobble = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let mut k = 0u16;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                k = k.wrapping_add(1);
                let code = mcp_code(adc_volts(0.0)) + k % 2;
                sim.set_codes(&[code, code]);
                stub.set_register(0, ads1115_register(adc_volts(0.0)) + k % 2);
                std::thread::sleep(Duration::from_micros(300));
            }
        })
    };
    let backend = HardwareHand::open(&config.hand_spec().unwrap()).unwrap();
    let fingers = config
        .fingers
        .iter()
        .map(|f| LoopFinger {
            controller: f.controller(config.period_s(), f.controller.law, config.supply.pressure_kpa),
            safe_action: f.safe_action,
            latch_diagnosis: f.diagnosis.latch,
        })
        .collect();
    let (mut hand, mut ports) = HandLoop::new(fingers, backend, 1, 64);
    let lines = sim_lines(6);
    ports.commands[0].write(FingerCommand { target: Target::Angle(40f64.to_radians()), ..FingerCommand::VENT });
    let clock = softfinger::rt::clock::MonotonicClock;
    let cycle = |hand: &mut HandLoop<HardwareHand>| {
        use softfinger::rt::clock::Clock;
        hand.cycle(clock.now_ns(), 5e-4, LoopTiming::default());
        std::thread::sleep(Duration::from_micros(500));
    };
    // The sensor reads 0 kPa: the controller fills (until K1 has been open as long as the model
    // allows to reach the pressure limit: then the fill guard shuts it, fill unseen). From the
    // second cycle on (the first plans the move), a cycle allocates nothing.
    cycle(&mut hand);
    let before = allocations();
    for k in 0..200 {
        cycle(&mut hand);
        if k == 20 {
            assert_eq!((lines[0].value(), lines[1].value()), (1, 0), "thumb filling");
        }
    }
    assert_eq!(allocations() - before, 0, "allocations in 200 hardware loop cycles");
    SpiAdcSim::set_failing(true);
    let mut last = None;
    wait_for("the fault", || {
        cycle(&mut hand);
        while let Some(t) = ports.telemetry.pop() {
            last = Some(t);
        }
        last.is_some_and(|t| t.finger[0].mode == mode::FAULTED)
    });
    let t = last.unwrap();
    assert_ne!(t.finger[0].faults & fault::SENSOR_INVALID, 0);
    assert_ne!(t.finger[0].faults & fault::SENSOR_READ_ERROR, 0, "the reason: {:#x}", t.finger[0].faults);
    assert_eq!((lines[0].value(), lines[1].value()), (0, 1), "thumb vented on its lines");
    assert_eq!(t.finger[2].mode, mode::VENTED, "the finger on the I2C ADC is not affected");
    assert_eq!(t.finger[2].faults, 0);
    SpiAdcSim::set_failing(false);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    wobble.join().unwrap();
    drop(hand);
    assert_eq!(
        lines.iter().map(|l| l.value()).collect::<Vec<_>>(),
        [0, 1, 0, 1, 0, 1],
        "the shutdown values when the hand is dropped"
    );
    release_held_lines();
}
