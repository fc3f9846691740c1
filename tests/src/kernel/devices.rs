//! The guest's test devices as `tests/kernel/run.sh` creates them, seen from outside the drivers
//! under test: the gpio-sim chip `/dev/gpiochip0` (16 lines, lines 0–9 named `valve0`…`valve9`,
//! what an output is driven to in `sim_gpioN/value`), the emulated MCP3208 (its channel codes and a
//! failure switch in `/sys/devices/platform/spi-adc-sim/`), and the i2c-stub registers at 0x48 on
//! `/dev/i2c-0`.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::os::unix::fs::FileExt;

use i2cdev::core::I2CDevice;
use i2cdev::linux::LinuxI2CDevice;

pub const GPIO_CHIP: &str = "/dev/gpiochip0";
pub const SPI_DEVICE: &str = "/dev/spidev0.0";
pub const I2C_BUS: &str = "/dev/i2c-0";
pub const I2C_ADDRESS: u16 = 0x48;
const SPI_SIM: &str = "/sys/devices/platform/spi-adc-sim";

/// What gpio-sim says a line is driven to; the file stays open (a reopen costs ~0.4 ms).
pub struct SimLine {
    file: File,
}

impl SimLine {
    pub fn open(offset: u32) -> Self {
        let path = format!("/sys/bus/gpio/devices/gpiochip0/sim_gpio{offset}/value");
        Self { file: File::open(&path).unwrap_or_else(|e| panic!("{path}: {e}")) }
    }

    pub fn value(&self) -> u8 {
        let mut buf = [0u8; 4];
        let n = self.file.read_at(&mut buf, 0).expect("gpio-sim value");
        assert!(n >= 1, "empty gpio-sim value");
        buf[0] - b'0'
    }
}

/// The lines 0..n, open.
pub fn sim_lines(n: u32) -> Vec<SimLine> {
    (0..n).map(SimLine::open).collect()
}

/// The emulated MCP3208's channel codes and failure switch.
pub struct SpiAdcSim {
    codes: File,
}

impl SpiAdcSim {
    pub fn open() -> Self {
        let codes = OpenOptions::new().write(true).open(format!("{SPI_SIM}/codes")).expect("spi-adc-sim codes");
        Self { codes }
    }

    /// Sets channels 0.. to `codes` (12-bit).
    pub fn set_codes(&mut self, codes: &[u16]) {
        let mut line = String::with_capacity(64);
        for code in codes {
            line.push_str(&code.to_string());
            line.push(' ');
        }
        self.codes.write_all(line.as_bytes()).expect("writing spi-adc-sim codes");
    }

    /// Makes every transfer fail with EIO (or work again).
    pub fn set_failing(failing: bool) {
        std::fs::write(format!("{SPI_SIM}/fail"), if failing { "1" } else { "0" }).expect("spi-adc-sim fail");
    }

    pub fn conversions() -> u64 {
        std::fs::read_to_string(format!("{SPI_SIM}/conversions")).unwrap().trim().parse().unwrap()
    }
}

/// The i2c-stub chip's registers.
pub struct I2cStub {
    device: LinuxI2CDevice,
}

impl I2cStub {
    pub fn open() -> Self {
        Self { device: LinuxI2CDevice::new(I2C_BUS, I2C_ADDRESS).expect("i2c-stub at 0x48") }
    }

    /// Writes a register as the ADS1x15 holds it (big-endian).
    pub fn set_register(&mut self, register: u8, value: u16) {
        self.device.smbus_write_word_data(register, value.swap_bytes()).expect("i2c-stub write");
    }

    pub fn register(&mut self, register: u8) -> u16 {
        self.device.smbus_read_word_data(register).expect("i2c-stub read").swap_bytes()
    }
}

/// The ADS1115's conversion register for `volts` (±4.096 V full scale).
pub fn ads1115_register(volts: f64) -> u16 {
    (volts / 4.096 * 32768.0).round().clamp(0.0, 32767.0) as u16
}

/// The MCP3208 code for `volts` at a 3.3 V reference.
pub fn mcp_code(volts: f64) -> u16 {
    (volts / 3.3 * 4096.0).round().clamp(0.0, 4095.0) as u16
}
