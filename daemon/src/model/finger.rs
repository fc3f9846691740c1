//! The finger's bending as a second-order system that follows the static angle of the pressure map:
//! θ̈ = ωn²·(θ_s(p) − θ) − 2·ζ·ωn·θ̇.

/// Natural frequency and damping of a finger's bending.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FingerDynamics {
    /// ωn, rad/s.
    pub natural_frequency: f64,
    /// ζ, dimensionless.
    pub damping: f64,
}

/// The bending state of a finger.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FingerState {
    /// θ, rad.
    pub angle: f64,
    /// θ̇, rad/s.
    pub rate: f64,
}

impl FingerDynamics {
    /// Advances the state by `dt` towards the static angle (semi-implicit Euler).
    pub fn step(&self, state: &mut FingerState, static_angle: f64, dt: f64) {
        let wn = self.natural_frequency;
        let accel = wn * wn * (static_angle - state.angle) - 2.0 * self.damping * wn * state.rate;
        state.rate += accel * dt;
        state.angle += state.rate * dt;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_response_overshoots_as_a_second_order_system() {
        let f = FingerDynamics { natural_frequency: 2.0 * std::f64::consts::PI * 12.0, damping: 0.4 };
        let mut s = FingerState::default();
        let mut peak: f64 = 0.0;
        for _ in 0..50_000 {
            f.step(&mut s, 1.0, 20e-6);
            peak = peak.max(s.angle);
        }
        // Overshoot of a second-order system: exp(-ζπ/√(1-ζ²)) = 25.4 % for ζ = 0.4.
        let expected = (-0.4 * std::f64::consts::PI / (1.0f64 - 0.16).sqrt()).exp();
        assert!((peak - 1.0 - expected).abs() < 2e-3, "{peak}");
        assert!((s.angle - 1.0).abs() < 1e-6);
    }
}
