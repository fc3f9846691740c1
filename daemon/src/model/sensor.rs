//! The pressure sensor and its ADC: Gaussian noise, then quantisation to the ADC's resolution over
//! its range, clamped to the range.

/// A gauge pressure sensor read through an ADC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorModel {
    /// ADC resolution, bits.
    pub bits: u32,
    /// Full scale, gauge Pa (the range is 0 to full scale).
    pub full_scale_pa: f64,
    /// Standard deviation of the noise, Pa.
    pub noise_std_pa: f64,
}

impl SensorModel {
    /// Pressure of one ADC step, Pa.
    pub fn resolution_pa(&self) -> f64 {
        self.full_scale_pa / ((1u64 << self.bits) - 1) as f64
    }

    /// The reading (Pa) for a true gauge pressure and a standard-normal noise sample.
    pub fn read(&self, gauge_pa: f64, standard_normal: f64) -> f64 {
        let lsb = self.resolution_pa();
        let code = ((gauge_pa + self.noise_std_pa * standard_normal) / lsb).round();
        code.clamp(0.0, ((1u64 << self.bits) - 1) as f64) * lsb
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantises_and_clamps() {
        let s = SensorModel { bits: 12, full_scale_pa: 1e6, noise_std_pa: 300.0 };
        let lsb = 1e6 / 4095.0;
        assert!((s.resolution_pa() - lsb).abs() < 1e-9);
        assert!((s.read(100e3, 0.0) - (100e3 / lsb).round() * lsb).abs() < 1e-6);
        assert!((s.read(100e3, 1.0) - ((100e3 + 300.0) / lsb).round() * lsb).abs() < 1e-6);
        assert_eq!(s.read(-5e3, 0.0), 0.0);
        assert!((s.read(2e6, 0.0) - 1e6).abs() < 1e-6);
    }
}
