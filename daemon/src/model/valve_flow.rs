//! ISO 6358 mass flow through a valve (paper Eq. 20) and the flow a K1/K2 pair delivers to a
//! chamber for each valve command (Eq. 21).

use crate::interface::ValveCommand;
use crate::units::{ATMOSPHERE_PA, ISO6358_DENSITY, ISO6358_TEMPERATURE_K};

/// A valve's ISO 6358 flow characteristic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IsoValve {
    /// Sonic conductance C, m³/(s·Pa).
    pub conductance: f64,
    /// Critical pressure ratio b, 0 ≤ b < 1.
    pub critical_ratio: f64,
}

impl IsoValve {
    /// Mass flow (kg/s, ≥ 0) from `upstream_pa` to `downstream_pa` (absolute), gas at `temperature_k`.
    /// Zero when the downstream pressure is not lower.
    pub fn mass_flow(&self, upstream_pa: f64, downstream_pa: f64, temperature_k: f64) -> f64 {
        // Written so that a NaN pressure also gives no flow.
        if upstream_pa.partial_cmp(&downstream_pa) != Some(std::cmp::Ordering::Greater) || upstream_pa <= 0.0 {
            return 0.0;
        }
        let choked = self.conductance * upstream_pa * ISO6358_DENSITY * (ISO6358_TEMPERATURE_K / temperature_k).sqrt();
        let ratio = downstream_pa / upstream_pa;
        if ratio <= self.critical_ratio {
            choked
        } else {
            let x = (ratio - self.critical_ratio) / (1.0 - self.critical_ratio);
            choked * (1.0 - x * x).max(0.0).sqrt()
        }
    }

    /// Signed mass flow (kg/s) from side `a` to side `b`: negative when b is the higher pressure.
    pub fn signed_flow(&self, a_pa: f64, b_pa: f64, temperature_k: f64) -> f64 {
        if a_pa >= b_pa {
            self.mass_flow(a_pa, b_pa, temperature_k)
        } else {
            -self.mass_flow(b_pa, a_pa, temperature_k)
        }
    }
}

/// The two valves of one finger between supply, chamber and atmosphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValvePair {
    /// K1, supply → chamber.
    pub inlet: IsoValve,
    /// K2, chamber → atmosphere.
    pub outlet: IsoValve,
    /// Supply pressure, gauge Pa.
    pub supply_pa: f64,
    pub temperature_k: f64,
}

impl ValvePair {
    /// Mass flow into the chamber (kg/s, signed) through K1 when open, at a chamber gauge pressure.
    pub fn inlet_flow(&self, chamber_pa: f64) -> f64 {
        self.inlet.signed_flow(self.supply_pa + ATMOSPHERE_PA, chamber_pa + ATMOSPHERE_PA, self.temperature_k)
    }

    /// Mass flow into the chamber (kg/s, signed, ≤ 0 above atmosphere) through K2 when open.
    pub fn outlet_flow(&self, chamber_pa: f64) -> f64 {
        self.outlet.signed_flow(ATMOSPHERE_PA, chamber_pa + ATMOSPHERE_PA, self.temperature_k)
    }

    /// Mass flow into the chamber that a command delivers at a chamber gauge pressure.
    pub fn flow(&self, command: ValveCommand, chamber_pa: f64) -> f64 {
        match command {
            ValveCommand::Hold => 0.0,
            ValveCommand::Fill => self.inlet_flow(chamber_pa),
            ValveCommand::Vent => self.outlet_flow(chamber_pa),
        }
    }
}

/// The valves of the unit tests: K1 and K2 alike (C = 1e-10 m³/(s·Pa), b = 0.3), a 380 kPa supply
/// at 297 K.
#[cfg(test)]
pub fn test_valves() -> ValvePair {
    let valve = IsoValve { conductance: 1e-10, critical_ratio: 0.3 };
    ValvePair { inlet: valve, outlet: valve, supply_pa: 380e3, temperature_k: 297.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VALVE: IsoValve = IsoValve { conductance: 1e-10, critical_ratio: 0.3 };

    #[test]
    fn choked_flow_matches_hand_computation() {
        // 1e-10 · 481325 · 1.185 · sqrt(293.15/297) = 5.6667e-5 kg/s
        let q = VALVE.mass_flow(481_325.0, 101_325.0, 297.0);
        let hand = 1e-10 * 481_325.0 * 1.185 * (293.15f64 / 297.0).sqrt();
        assert!((q - hand).abs() < 1e-15);
        assert!((q - 5.6667e-5).abs() < 1e-8, "{q}");
    }

    #[test]
    fn subsonic_flow_matches_hand_computation() {
        // ratio 0.65: x = (0.65 - 0.3)/0.7 = 0.5, factor sqrt(0.75)
        let up = 400_000.0;
        let q = VALVE.mass_flow(up, 0.65 * up, 297.0);
        let choked = VALVE.mass_flow(up, 0.1 * up, 297.0);
        assert!((q / choked - 0.75f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn flow_is_continuous_at_the_critical_ratio_and_vanishes_at_equal_pressure() {
        let up = 300_000.0;
        let at = VALVE.mass_flow(up, 0.3 * up, 297.0);
        let above = VALVE.mass_flow(up, (0.3 + 1e-9) * up, 297.0);
        assert!((at - above).abs() < 1e-9 * at);
        assert_eq!(VALVE.mass_flow(up, up, 297.0), 0.0);
        assert!(VALVE.mass_flow(up, 0.999_999 * up, 297.0) < 0.01 * at);
        assert_eq!(VALVE.mass_flow(up, 1.1 * up, 297.0), 0.0);
    }

    #[test]
    fn signed_flow_reverses() {
        assert!(VALVE.signed_flow(1e5, 2e5, 297.0) < 0.0);
        assert_eq!(VALVE.signed_flow(2e5, 1e5, 297.0), -VALVE.signed_flow(1e5, 2e5, 297.0));
    }

    #[test]
    fn pair_fills_vents_and_holds() {
        let pair = ValvePair { inlet: VALVE, outlet: VALVE, supply_pa: 380e3, temperature_k: 297.0 };
        assert!(pair.flow(ValveCommand::Fill, 100e3) > 0.0);
        assert!(pair.flow(ValveCommand::Vent, 100e3) < 0.0);
        assert_eq!(pair.flow(ValveCommand::Hold, 100e3), 0.0);
        assert_eq!(pair.flow(ValveCommand::Fill, 380e3), 0.0);
        assert_eq!(pair.flow(ValveCommand::Vent, 0.0), 0.0);
    }
}
