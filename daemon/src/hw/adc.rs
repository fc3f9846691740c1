//! The pressure ADCs' wire formats, as pure functions: the SPI frames of the MCP3204/MCP3208
//! (12-bit, single-ended) and the registers of the ADS1015/ADS1115 (12/16-bit, I2C). The drivers put
//! these bytes on the bus; keeping them here lets them be checked against the data sheets.

/// An MCP3204 (4 channels) or MCP3208 (8 channels).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mcp320x {
    Mcp3204,
    Mcp3208,
}

impl Mcp320x {
    pub fn channels(self) -> u8 {
        match self {
            Self::Mcp3204 => 4,
            Self::Mcp3208 => 8,
        }
    }

    /// The 3-byte request for a single-ended conversion of `channel` (data sheet §6.1: a start bit,
    /// SGL/DIFF = 1, then D2 D1 D0, aligned so that the 12 result bits end the third byte).
    pub fn request(self, channel: u8) -> Option<[u8; 3]> {
        (channel < self.channels()).then_some([0x06 | (channel >> 2), (channel & 0x03) << 6, 0x00])
    }

    /// The 12-bit code in the 3 bytes clocked back during `request`.
    pub fn code(response: [u8; 3]) -> u16 {
        (u16::from(response[1] & 0x0f) << 8) | u16::from(response[2])
    }

    /// Full-scale code.
    pub const FULL_SCALE: u16 = 4095;
}

/// An ADS1015 (12-bit) or ADS1115 (16-bit).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ads1x15 {
    Ads1015,
    Ads1115,
}

/// ADS1x15 register pointers.
pub const ADS_CONVERSION: u8 = 0x00;
pub const ADS_CONFIG: u8 = 0x01;

impl Ads1x15 {
    /// The config word for continuous conversion of single-ended input `channel` (AINx against
    /// GND) at the fastest data rate, full scale ±4.096 V, comparator off (data sheet §8.6.3).
    pub fn continuous_config(self, channel: u8) -> Option<u16> {
        if channel > 3 {
            return None;
        }
        let mux = 0b100 | u16::from(channel); // AINx vs GND
        let pga = 0b001; // ±4.096 V
        let mode = 0; // continuous
        let rate = 0b111; // 3300 SPS (ADS1015), 860 SPS (ADS1115)
        let comparator_off = 0b00011;
        Some((mux << 12) | (pga << 9) | (mode << 8) | (rate << 5) | comparator_off)
    }

    /// Conversions per second at the rate `continuous_config` sets.
    pub fn samples_per_s(self) -> f64 {
        match self {
            Self::Ads1015 => 3300.0,
            Self::Ads1115 => 860.0,
        }
    }

    /// Volts of the conversion register's value (as the big-endian 16 bits of the register).
    pub fn volts(self, register: u16) -> f64 {
        let full_scale = 4.096;
        match self {
            Self::Ads1115 => f64::from(register as i16) * full_scale / 32768.0,
            // 12 bits, left-justified.
            Self::Ads1015 => f64::from((register as i16) >> 4) * full_scale / 2048.0,
        }
    }
}

/// SMBus word transfers are little-endian; the ADS1x15's registers are big-endian.
pub fn swap_word(word: u16) -> u16 {
    word.swap_bytes()
}

/// The shortest time one sweep over `channels` channels takes, s: the pacing `min_sweep_s`, or an
/// ADS1x15's own conversions (its multiplexer costs one per channel), with 10 % to spare.
pub fn shortest_sweep_s(min_sweep_s: f64, ads: Option<Ads1x15>, channels: usize) -> f64 {
    match ads {
        Some(ads) => min_sweep_s.max(1.1 * channels as f64 / ads.samples_per_s()),
        None => min_sweep_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcp3208_frames_follow_the_data_sheet() {
        // Channel 0: start + single-ended, D2..D0 = 000.
        assert_eq!(Mcp320x::Mcp3208.request(0), Some([0x06, 0x00, 0x00]));
        // Channel 5 (101): D2 in the first byte, D1 D0 = 01 at the top of the second.
        assert_eq!(Mcp320x::Mcp3208.request(5), Some([0x07, 0x40, 0x00]));
        assert_eq!(Mcp320x::Mcp3208.request(7), Some([0x07, 0xc0, 0x00]));
        assert_eq!(Mcp320x::Mcp3204.request(3), Some([0x06, 0xc0, 0x00]));
        assert_eq!(Mcp320x::Mcp3204.request(4), None);
        assert_eq!(Mcp320x::Mcp3208.request(8), None);
        // The null bit and B11..B8 in the second byte's low nibble, B7..B0 in the third.
        assert_eq!(Mcp320x::code([0xff, 0xeb, 0xcd]), 0xbcd);
        assert_eq!(Mcp320x::code([0x00, 0x0f, 0xff]), Mcp320x::FULL_SCALE);
    }

    #[test]
    fn ads1115_config_and_conversion() {
        // AIN1 vs GND, ±4.096 V, continuous, 860 SPS, comparator off:
        // 0 101 001 0 111 00011 = 0x52E3.
        assert_eq!(Ads1x15::Ads1115.continuous_config(1), Some(0x52e3));
        assert_eq!(Ads1x15::Ads1115.continuous_config(0), Some(0x42e3));
        assert_eq!(Ads1x15::Ads1115.continuous_config(4), None);
        assert!((Ads1x15::Ads1115.volts(0x7fff) - 4.096 * 32767.0 / 32768.0).abs() < 1e-12);
        assert!((Ads1x15::Ads1115.volts(0x4000) - 2.048).abs() < 1e-12);
        assert!(Ads1x15::Ads1115.volts(0x8000) < 0.0);
        // ADS1015: 12 bits left-justified, 2 mV per code at ±4.096 V.
        assert!((Ads1x15::Ads1015.volts(0x7ff0) - 2047.0 * 0.002).abs() < 1e-12);
        assert!((Ads1x15::Ads1015.volts(0x0010) - 0.002).abs() < 1e-12);
        assert_eq!(swap_word(0x1234), 0x3412);
    }
}
