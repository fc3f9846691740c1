//! The baseline that open-source pneumatic boards use: open K1 below p_ref − band, K2 above
//! p_ref + band, hold in between.

use crate::interface::ValveCommand;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hysteresis {
    /// Half-width of the hold band, Pa.
    pub band_pa: f64,
}

impl Hysteresis {
    /// The desired command for a measured and a reference pressure (Pa).
    pub fn step(&self, measured_pa: f64, reference_pa: f64) -> ValveCommand {
        if measured_pa < reference_pa - self.band_pa {
            ValveCommand::Fill
        } else if measured_pa > reference_pa + self.band_pa {
            ValveCommand::Vent
        } else {
            ValveCommand::Hold
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_bands() {
        let h = Hysteresis { band_pa: 1e3 };
        assert_eq!(h.step(98e3, 100e3), ValveCommand::Fill);
        assert_eq!(h.step(100.5e3, 100e3), ValveCommand::Hold);
        assert_eq!(h.step(101.5e3, 100e3), ValveCommand::Vent);
        assert_eq!(h.step(f64::NAN, 100e3), ValveCommand::Hold);
    }
}
