//! An analog pressure sensor behind an ADC: the transfer function (for example ratiometric
//! 0.5–4.5 V over the range, seen through a divider), the zero taken at start with the finger
//! vented, and the faults that make a reading NaN — a failed read, a voltage outside the sensor's
//! output band (an open or shorted wire), and a reading that stays exactly the same for too long (a
//! stuck converter; real sensor noise always moves the last bits). A fault lasts as long as its
//! cause (a bad zero: for good); the hand loop latches it until a client clears it. Pure: the
//! sampler feeds it volts.

/// The transfer function of one sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transfer {
    /// Output at zero gauge pressure, V (at the sensor).
    pub volts_at_zero: f64,
    /// Output at full range, V.
    pub volts_at_full: f64,
    /// Full range, gauge Pa.
    pub range_pa: f64,
    /// ADC volts per sensor volt (a divider from a 5 V sensor to a 3.3 V ADC: 0.66).
    pub divider: f64,
    /// How far outside [zero, full] the output may go before it is a wiring fault, V.
    pub tolerance_v: f64,
}

impl Transfer {
    /// Gauge pressure (Pa) for volts at the ADC, or None outside the output band.
    pub fn pressure_pa(&self, adc_volts: f64) -> Option<f64> {
        let v = adc_volts / self.divider;
        let (low, high) = (self.volts_at_zero - self.tolerance_v, self.volts_at_full + self.tolerance_v);
        (v.is_finite() && v >= low && v <= high)
            .then(|| (v - self.volts_at_zero) / (self.volts_at_full - self.volts_at_zero) * self.range_pa)
    }
}

/// Why a channel reads NaN.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorFault {
    ReadError,
    OutOfRange,
    Stuck,
    /// The zero taken at start was further from 0 than allowed.
    BadZero,
}

impl SensorFault {
    /// The telemetry fault bit that says why.
    pub fn flag(self) -> u32 {
        use softfinger_shared::fault;
        match self {
            Self::ReadError => fault::SENSOR_READ_ERROR,
            Self::OutOfRange => fault::SENSOR_OUT_OF_RANGE,
            Self::Stuck => fault::SENSOR_STUCK,
            Self::BadZero => fault::SENSOR_BAD_ZERO,
        }
    }
}

/// One channel: transfer, zero and fault detection.
#[derive(Debug, Clone)]
pub struct SensorChannel {
    transfer: Transfer,
    zero_pa: f64,
    zero_samples: u32,
    zero_wanted: u32,
    max_zero_pa: f64,
    last_volts: f64,
    repeats: u32,
    stuck_after: u32,
    fault: Option<SensorFault>,
}

impl SensorChannel {
    /// `zero_samples` readings are averaged into the zero (the finger vented); a zero beyond
    /// `max_zero_pa` is a fault; `stuck_after` identical fresh readings in a row are a fault.
    pub fn new(transfer: Transfer, zero_samples: u32, max_zero_pa: f64, stuck_after: u32) -> Self {
        Self {
            transfer,
            zero_pa: 0.0,
            zero_samples: 0,
            zero_wanted: zero_samples,
            max_zero_pa,
            last_volts: f64::NAN,
            repeats: 0,
            stuck_after: stuck_after.max(2),
            fault: None,
        }
    }

    /// Whether the zero has been taken.
    pub fn zeroed(&self) -> bool {
        self.zero_samples >= self.zero_wanted
    }

    /// The fault of the last sample, if any.
    pub fn fault(&self) -> Option<SensorFault> {
        self.fault
    }

    /// A fresh conversion (`Err` for a failed read): the gauge pressure, or NaN while zeroing and
    /// while faulty.
    pub fn sample(&mut self, adc_volts: Result<f64, ()>) -> f64 {
        if self.fault != Some(SensorFault::BadZero) {
            self.fault = None;
        }
        let Ok(volts) = adc_volts else {
            self.fault.get_or_insert(SensorFault::ReadError);
            return f64::NAN;
        };
        if volts == self.last_volts {
            self.repeats = self.repeats.saturating_add(1);
        } else {
            self.repeats = 0;
        }
        self.last_volts = volts;
        if self.repeats + 1 >= self.stuck_after {
            self.fault.get_or_insert(SensorFault::Stuck);
        }
        let Some(raw_pa) = self.transfer.pressure_pa(volts) else {
            self.fault.get_or_insert(SensorFault::OutOfRange);
            return f64::NAN;
        };
        if !self.zeroed() {
            self.zero_samples += 1;
            self.zero_pa += (raw_pa - self.zero_pa) / f64::from(self.zero_samples);
            if self.zeroed() && self.zero_pa.abs() > self.max_zero_pa {
                self.fault = Some(SensorFault::BadZero);
            }
            return f64::NAN;
        }
        if self.fault.is_some() { f64::NAN } else { raw_pa - self.zero_pa }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 0.5–4.5 V sensor over 1 MPa read through a 2:3 divider.
    const TRANSFER: Transfer =
        Transfer { volts_at_zero: 0.5, volts_at_full: 4.5, range_pa: 1e6, divider: 2.0 / 3.0, tolerance_v: 0.2 };

    fn adc(sensor_volts: f64) -> Result<f64, ()> {
        Ok(sensor_volts * 2.0 / 3.0)
    }

    #[test]
    fn the_transfer_function_is_linear_between_its_end_points() {
        assert_eq!(TRANSFER.pressure_pa(0.5 * 2.0 / 3.0), Some(0.0));
        assert!((TRANSFER.pressure_pa(2.5 * 2.0 / 3.0).unwrap() - 0.5e6).abs() < 1e-6);
        assert!((TRANSFER.pressure_pa(4.5 * 2.0 / 3.0).unwrap() - 1e6).abs() < 1e-6);
        assert_eq!(TRANSFER.pressure_pa(0.0), None, "an open wire");
        assert_eq!(TRANSFER.pressure_pa(5.0 * 2.0 / 3.0), None, "a short to the supply");
    }

    #[test]
    fn the_zero_is_taken_at_start_and_subtracted() {
        let mut ch = SensorChannel::new(TRANSFER, 4, 20e3, 50);
        // 0.52 V at rest: an offset of 5 kPa.
        for i in 0..4 {
            assert!(ch.sample(adc(0.52 + 1e-6 * f64::from(i))).is_nan(), "no reading while zeroing");
        }
        assert!(ch.zeroed());
        let p = ch.sample(adc(0.52 + 0.4));
        assert!((p - 100e3).abs() < 10.0, "{p}");
        assert_eq!(ch.fault(), None);
    }

    #[test]
    fn faults_read_nan_while_their_cause_lasts() {
        let mut ch = SensorChannel::new(TRANSFER, 1, 20e3, 5);
        ch.sample(adc(0.5));
        assert!(ch.sample(adc(1.0)).is_finite());
        assert!(ch.sample(Err(())).is_nan());
        assert_eq!(ch.fault(), Some(SensorFault::ReadError));
        assert!(ch.sample(adc(1.2)).is_finite(), "the next good conversion reads again");
        assert!(ch.sample(adc(0.1)).is_nan());
        assert_eq!(ch.fault(), Some(SensorFault::OutOfRange));
        for _ in 0..4 {
            assert!(ch.sample(adc(1.3)).is_finite());
        }
        assert!(ch.sample(adc(1.3)).is_nan());
        assert_eq!(ch.fault(), Some(SensorFault::Stuck), "five identical readings");
        assert!(ch.sample(adc(1.3)).is_nan(), "still stuck");
        assert!(ch.sample(adc(1.31)).is_finite(), "moving again");
        assert_eq!(ch.fault(), None);
    }

    #[test]
    fn a_zero_far_from_zero_is_a_fault() {
        let mut ch = SensorChannel::new(TRANSFER, 2, 20e3, 50);
        ch.sample(adc(0.9));
        ch.sample(adc(0.91));
        assert_eq!(
            ch.fault(),
            Some(SensorFault::BadZero),
            "100 kPa at rest: the finger is not vented, or the sensor is off"
        );
    }
}
