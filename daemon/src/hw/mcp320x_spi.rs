//! The MCP3204/MCP3208 over spidev: one SPI message per sweep converts every channel of the hand
//! (one 3-byte transfer per channel, chip select released between them), so a sweep costs one
//! ioctl. Conversions are as fast as the bus: the sampler paces the sweeps.

use spidev::{SpiModeFlags, Spidev, SpidevOptions, SpidevTransfer};

use crate::hw::adc::Mcp320x;
use crate::hw::error::HwError;
use crate::hw::sampler::AdcDevice;

/// At most this many channels (an MCP3208's eight).
const MAX_CHANNELS: usize = 8;

pub struct Mcp320xSpi {
    spi: Spidev,
    vref_v: f64,
    channels: Vec<u8>,
    requests: [[u8; 3]; MAX_CHANNELS],
    responses: [[u8; 3]; MAX_CHANNELS],
}

impl Mcp320xSpi {
    /// Opens `device` (`/dev/spidevB.C`) at `speed_hz`, SPI mode 0, for `channels`.
    pub fn open(device: &str, chip: Mcp320x, speed_hz: u32, vref_v: f64, channels: &[u8]) -> Result<Self, HwError> {
        let mut requests = [[0u8; 3]; MAX_CHANNELS];
        for (request, &channel) in requests.iter_mut().zip(channels) {
            *request = chip.request(channel).ok_or_else(|| HwError::NoChannel {
                device: device.to_owned(),
                chip: format!("{chip:?}"),
                channel,
                channels: format!("0–{}", chip.channels() - 1),
            })?;
        }
        if channels.is_empty() || channels.len() > MAX_CHANNELS {
            return Err(HwError::ChannelCount { device: device.to_owned(), max: MAX_CHANNELS, count: channels.len() });
        }
        let device_name = || device.to_owned();
        let mut spi = Spidev::open(device).map_err(|source| HwError::OpenSpi { device: device_name(), source })?;
        let options =
            SpidevOptions::new().bits_per_word(8).max_speed_hz(speed_hz).mode(SpiModeFlags::SPI_MODE_0).build();
        spi.configure(&options).map_err(|source| HwError::ConfigureSpi { device: device_name(), source })?;
        Ok(Self { spi, vref_v, channels: channels.to_vec(), requests, responses: [[0; 3]; MAX_CHANNELS] })
    }
}

impl AdcDevice for Mcp320xSpi {
    fn channels(&self) -> &[u8] {
        &self.channels
    }

    fn sweep(&mut self, volts: &mut [f64]) -> std::io::Result<()> {
        let n = self.channels.len();
        let requests = self.requests.each_ref();
        let mut k = 0;
        let mut transfers = self.responses.each_mut().map(|response| {
            let mut transfer = SpidevTransfer::read_write(requests[k], response);
            k += 1;
            // Release chip select after each conversion but the last: the MCP320x starts a new
            // conversion on every falling edge of CS.
            transfer.cs_change = u8::from(k < n);
            transfer
        });
        self.spi.transfer_multiple(&mut transfers[..n])?;
        let scale = self.vref_v / f64::from(Mcp320x::FULL_SCALE + 1);
        for (v, response) in volts.iter_mut().zip(&self.responses[..n]) {
            *v = f64::from(Mcp320x::code(*response)) * scale;
        }
        Ok(())
    }
}
