//! The ADS1015/ADS1115 over I2C, by SMBus register access (what the kernel's i2c-dev offers on
//! every adapter): continuous conversion at the fastest rate, the multiplexer switched between the
//! hand's channels. After a switch the converter needs a whole conversion before the register holds
//! the new channel, so a sweep over several channels waits one conversion time per channel; with a
//! single channel the multiplexer never moves and a sweep is one register read, one conversion time
//! after the last.

use std::time::Duration;

use i2cdev::core::I2CDevice;
use i2cdev::linux::LinuxI2CDevice;

use crate::hw::adc::{ADS_CONFIG, ADS_CONVERSION, Ads1x15, swap_word};
use crate::hw::error::HwError;
use crate::hw::sampler::AdcDevice;

pub struct Ads1x15I2c {
    device: LinuxI2CDevice,
    chip: Ads1x15,
    channels: Vec<u8>,
    conversion: Duration,
}

fn io_error(e: i2cdev::linux::LinuxI2CError) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

impl Ads1x15I2c {
    /// Opens the converter at `address` on `bus` (`/dev/i2c-N`) and starts it on the first channel;
    /// an absent device fails here, naming the bus and the address.
    pub fn open(bus: &str, address: u16, chip: Ads1x15, channels: &[u8]) -> Result<Self, HwError> {
        if let Some(&channel) = channels.iter().find(|&&c| chip.continuous_config(c).is_none()) {
            let chip = format!("{chip:?} at {address:#04x}");
            return Err(HwError::NoChannel { device: bus.to_owned(), chip, channel, channels: "0–3".into() });
        }
        if channels.is_empty() {
            return Err(HwError::ChannelCount { device: bus.to_owned(), max: 4, count: 0 });
        }
        let device = LinuxI2CDevice::new(bus, address).map_err(|source| HwError::OpenI2c {
            bus: bus.to_owned(),
            address,
            source,
        })?;
        // 10 % over the nominal conversion time: the ADS1x15's oscillator is specified to ±10 %.
        let conversion = Duration::from_secs_f64(1.1 / chip.samples_per_s());
        let mut adc = Self { device, chip, channels: channels.to_vec(), conversion };
        adc.select(channels[0]).map_err(|source| HwError::NoAnswer { bus: bus.to_owned(), address, source })?;
        Ok(adc)
    }

    fn select(&mut self, channel: u8) -> std::io::Result<()> {
        let config = self.chip.continuous_config(channel).unwrap_or_default();
        self.device.smbus_write_word_data(ADS_CONFIG, swap_word(config)).map_err(io_error)
    }
}

impl AdcDevice for Ads1x15I2c {
    fn channels(&self) -> &[u8] {
        &self.channels
    }

    fn sweep(&mut self, volts: &mut [f64]) -> std::io::Result<()> {
        let several = self.channels.len() > 1;
        for (k, v) in volts.iter_mut().enumerate().take(self.channels.len()) {
            if several {
                self.select(self.channels[k])?;
            }
            std::thread::sleep(self.conversion);
            let register = swap_word(self.device.smbus_read_word_data(ADS_CONVERSION).map_err(io_error)?);
            *v = self.chip.volts(register);
        }
        Ok(())
    }
}
