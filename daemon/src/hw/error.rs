//! Why the hardware backend could not be configured or activated. Each error names what the user
//! wired (the finger, the chip or device, the line, the ADC) and keeps the kernel's error as its
//! source; the loop's own per-cycle errors are `interface::HardwareError`.

use crate::interface::HardwareError;

/// A failure while opening and checking a hand's valves and ADCs, or while starting it.
#[derive(Debug, thiserror::Error)]
pub enum HwError {
    #[error("no GPIO chip is labelled {label:?}; the chips here are: {chips}")]
    NoChipLabelled { label: String, chips: String },
    #[error("cannot open GPIO chip {path}: {source}; the chips here are: {chips}")]
    OpenChip {
        path: String,
        chips: String,
        #[source]
        source: gpio_cdev::Error,
    },
    #[error("{path} has no line {offset} (it has {lines} lines)")]
    NoLineAt { path: String, offset: u32, lines: u32 },
    #[error("{path} has no line named {name:?}")]
    NoLineNamed { path: String, name: String },
    #[error("reading line {offset} of {path}: {source}")]
    LineInfo {
        path: String,
        offset: u32,
        #[source]
        source: gpio_cdev::Error,
    },
    #[error("line {offset} of {path} is busy (used by {consumer:?})")]
    LineBusy { path: String, offset: u32, consumer: String },
    #[error("line {offset} of {path} is already another valve's")]
    LineTaken { path: String, offset: u32 },
    #[error("requesting lines {offsets:?} of {path} as outputs: {source}")]
    RequestLines {
        path: String,
        offsets: Vec<u32>,
        #[source]
        source: gpio_cdev::Error,
    },
    /// A finger's valve chip's error.
    #[error("finger {finger}: {source}")]
    Finger {
        finger: String,
        #[source]
        source: Box<HwError>,
    },
    /// A valve line's error, with the finger and valve it belongs to.
    #[error("finger {finger} {valve}: {source}")]
    Valve {
        finger: String,
        valve: &'static str,
        #[source]
        source: Box<HwError>,
    },
    #[error("{device}: {chip} has no channel {channel} (it has {channels})")]
    NoChannel { device: String, chip: String, channel: u8, channels: String },
    #[error("{device}: 1 to {max} channels, got {count}")]
    ChannelCount { device: String, max: usize, count: usize },
    #[error("cannot open SPI device {device}: {source}")]
    OpenSpi {
        device: String,
        #[source]
        source: std::io::Error,
    },
    #[error("configuring SPI device {device}: {source}")]
    ConfigureSpi {
        device: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot open I2C device {address:#04x} on {bus}: {source}")]
    OpenI2c {
        bus: String,
        address: u16,
        #[source]
        source: i2cdev::linux::LinuxI2CError,
    },
    #[error("no ADC answers at {address:#04x} on {bus}: {source}")]
    NoAnswer {
        bus: String,
        address: u16,
        #[source]
        source: std::io::Error,
    },
    /// An ADC's error, with the ADC's name from the configuration.
    #[error("ADC {adc:?}: {source}")]
    Adc {
        adc: String,
        #[source]
        source: Box<HwError>,
    },
    #[error("venting every finger at start: {0}")]
    VentAtStart(#[source] HardwareError),
    #[error("starting the sampler thread of ADC {adc:?}: {source}")]
    SamplerThread {
        adc: String,
        #[source]
        source: std::io::Error,
    },
    #[error("no pressure reading from finger(s) {0:?} at start: is the ADC converting?")]
    NoReading(Vec<String>),
}

impl HwError {
    /// This error, as `finger`'s.
    pub fn of_finger(self, finger: &str) -> Self {
        Self::Finger { finger: finger.to_owned(), source: Box::new(self) }
    }

    /// This error, as one of `finger`'s `valve` lines.
    pub fn of_valve(self, finger: &str, valve: &'static str) -> Self {
        Self::Valve { finger: finger.to_owned(), valve, source: Box::new(self) }
    }

    /// This error, as ADC `adc`'s.
    pub fn of_adc(self, adc: &str) -> Self {
        Self::Adc { adc: adc.to_owned(), source: Box::new(self) }
    }
}
