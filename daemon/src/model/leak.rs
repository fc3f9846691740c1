//! Leaks out of the chamber: an orifice (an ISO 6358 conductance to atmosphere) or a constant mass flow.

use crate::model::valve_flow::IsoValve;
use crate::units::ATMOSPHERE_PA;

/// The sum of all leaks of one chamber (orifices in parallel add their conductances).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Leaks {
    /// Total orifice conductance to atmosphere, m³/(s·Pa).
    pub orifice_conductance: f64,
    /// Constant outflow, kg/s, while the chamber is above atmosphere.
    pub mass_flow: f64,
}

impl Leaks {
    /// Mass flow out of the chamber (kg/s, ≥ 0) at a gauge pressure.
    pub fn outflow(&self, gauge_pa: f64, critical_ratio: f64, temperature_k: f64) -> f64 {
        if gauge_pa <= 0.0 {
            return 0.0;
        }
        let orifice = IsoValve { conductance: self.orifice_conductance, critical_ratio };
        orifice.mass_flow(gauge_pa + ATMOSPHERE_PA, ATMOSPHERE_PA, temperature_k) + self.mass_flow
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaks_add_and_stop_at_atmosphere() {
        let orifice = Leaks { orifice_conductance: 2e-12, mass_flow: 0.0 };
        let both = Leaks { orifice_conductance: 2e-12, mass_flow: 1e-6 };
        let q = orifice.outflow(200e3, 0.3, 297.0);
        assert!(q > 0.0);
        assert!((both.outflow(200e3, 0.3, 297.0) - q - 1e-6).abs() < 1e-18);
        assert_eq!(both.outflow(0.0, 0.3, 297.0), 0.0);
    }
}
