//! Chamber pressure from the energy equation (paper Eq. 18) with the chamber's elongation (Eq. 5, 7,
//! 19) and the dead volume of tubing and fittings.
//!
//! ṗ = (k·R·T/V)·ṁ − (k·p/V)·V̇ with p absolute and V̇ = (dV/dp)·ṗ, hence
//! ṗ = (k·R·T/V)·ṁ / (1 + (k·p/V)·dV/dp).

/// Geometry and material of the chamber.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChamberGeometry {
    /// Tubing, fittings and sensor port, m³.
    pub dead_volume: f64,
    /// Cross-section of the air chamber, m².
    pub chamber_area: f64,
    /// Length of the air chamber at rest, m.
    pub chamber_length: f64,
    /// Load-bearing cross-section of the body (A_t), m².
    pub body_area: f64,
    /// Young's modulus of the silicone, Pa.
    pub young_modulus: f64,
}

impl ChamberGeometry {
    /// dV/dp, m³/Pa (Eq. 5 and 19: Δl = p·a·l/(A_t·E)).
    pub fn compliance(&self) -> f64 {
        self.chamber_area * self.chamber_area * self.chamber_length / (self.body_area * self.young_modulus)
    }

    /// Volume (m³) at a gauge pressure (Pa); the chamber does not shrink below its rest length.
    pub fn volume(&self, gauge_pa: f64) -> f64 {
        self.dead_volume + self.chamber_area * self.chamber_length + self.compliance() * gauge_pa.max(0.0)
    }
}

/// Thermodynamic constants of the gas in the chamber.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gas {
    /// Polytropic exponent k (1.4 adiabatic, 1.0 isothermal).
    pub polytropic_k: f64,
    /// Specific gas constant, J/(kg·K).
    pub gas_constant: f64,
    pub temperature_k: f64,
}

impl Gas {
    /// k·R·T, J/kg.
    pub fn k_r_t(&self) -> f64 {
        self.polytropic_k * self.gas_constant * self.temperature_k
    }
}

/// One pneumatic chamber.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chamber {
    pub geometry: ChamberGeometry,
    pub gas: Gas,
}

impl Chamber {
    /// ṗ (Pa/s) for a net mass flow into the chamber `mass_flow` (kg/s) at a gauge pressure.
    pub fn pressure_rate(&self, gauge_pa: f64, absolute_pa: f64, mass_flow: f64) -> f64 {
        let volume = self.geometry.volume(gauge_pa);
        let compliance = if gauge_pa > 0.0 { self.geometry.compliance() } else { 0.0 };
        let stiffness = 1.0 + self.gas.polytropic_k * absolute_pa / volume * compliance;
        self.gas.k_r_t() / volume * mass_flow / stiffness
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chamber() -> Chamber {
        Chamber {
            geometry: ChamberGeometry {
                dead_volume: 2e-6,
                chamber_area: std::f64::consts::PI * 9e-6,
                chamber_length: 0.07,
                body_area: 7.76e-4,
                young_modulus: 0.6e6,
            },
            gas: Gas { polytropic_k: 1.4, gas_constant: 287.0, temperature_k: 297.0 },
        }
    }

    #[test]
    fn rest_volume_is_dead_volume_plus_chamber() {
        // π·3² mm² · 70 mm = 1979.2 mm³
        let v = chamber().geometry.volume(0.0);
        assert!((v - (2e-6 + 1.9792e-6)).abs() < 1e-10, "{v}");
    }

    #[test]
    fn elongation_follows_eq_5() {
        let g = chamber().geometry;
        // Δl = p a l /(A_t E) at 0.2 MPa; ΔV = a Δl
        let p = 0.2e6;
        let dl = p * g.chamber_area * 0.07 / (7.76e-4 * 0.6e6);
        assert!((g.volume(p) - g.volume(0.0) - g.chamber_area * dl).abs() < 1e-15);
    }

    #[test]
    fn pressure_rate_has_the_sign_and_size_of_the_energy_equation() {
        let c = chamber();
        // At rest (no compliance term): ṗ = kRT/V · ṁ. kRT = 1.4·287·297 = 119333.4 J/kg.
        let rate = c.pressure_rate(0.0, 101_325.0, 1e-5);
        let hand = 119_333.4 / 3.9792e-6 * 1e-5;
        assert!((rate - hand).abs() < 1e-3 * hand, "{rate} vs {hand}");
        assert!(c.pressure_rate(0.0, 101_325.0, -1e-5) < 0.0);
        assert_eq!(c.pressure_rate(1e5, 2e5, 0.0), 0.0);
        // Elongation slows the rise: the same flow raises pressure less when the chamber stretches.
        let stretched = c.pressure_rate(2e5, 3.01e5, 1e-5);
        let mut rigid = c;
        rigid.geometry.young_modulus = f64::INFINITY;
        assert!(stretched < rigid.pressure_rate(2e5, 3.01e5, 1e-5));
    }
}
