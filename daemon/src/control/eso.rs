//! The linear extended state observer of paper Eq. 44-45 for ẏ = b̂·u + f, discretised with forward
//! Euler (stable for ω0·h < 2 with β1 = 2, β2 = 1; the project keeps ω0·h ≪ 1).

/// Observer of the chamber pressure (z1, Pa) and of the lumped disturbance f (z2, Pa/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eso {
    /// d1 = β1·ω0, 1/s.
    gain1: f64,
    /// d2 = β2·ω0², 1/s².
    gain2: f64,
    /// b̂ = k·R·T/V0, Pa/kg.
    b_hat: f64,
    pub z1: f64,
    pub z2: f64,
}

impl Eso {
    pub fn new(bandwidth: f64, beta1: f64, beta2: f64, b_hat: f64) -> Self {
        Self { gain1: beta1 * bandwidth, gain2: beta2 * bandwidth * bandwidth, b_hat, z1: 0.0, z2: 0.0 }
    }

    /// Starts the observer at a measured pressure with no disturbance.
    pub fn reset(&mut self, measured_pa: f64) {
        self.z1 = measured_pa;
        self.z2 = 0.0;
    }

    /// One step of `dt` with measurement `measured_pa` and the mass flow `delivered_flow` (kg/s) that
    /// reached the chamber during the step.
    pub fn step(&mut self, measured_pa: f64, delivered_flow: f64, dt: f64) {
        let error = measured_pa - self.z1;
        let z1_rate = self.z2 + self.b_hat * delivered_flow + self.gain1 * error;
        self.z2 += dt * self.gain2 * error;
        self.z1 += dt * z1_rate;
    }

    /// b̂, Pa/kg.
    pub fn b_hat(&self) -> f64 {
        self.b_hat
    }
}

/// The spectral radius of the observer's error dynamics with forward Euler at step `dt`: below 1
/// the estimate converges, at 1 or above it diverges. The error follows
/// [[1 − h·d1, h], [−h·d2, 1]], whose characteristic polynomial is λ² − (2 − h·d1)·λ + c with
/// c = 1 − h·d1 + h²·d2.
pub fn error_spectral_radius(bandwidth: f64, beta1: f64, beta2: f64, dt: f64) -> f64 {
    let (hd1, h2d2) = (dt * beta1 * bandwidth, dt * dt * beta2 * bandwidth * bandwidth);
    let (trace, c) = (2.0 - hd1, 1.0 - hd1 + h2d2);
    let discriminant = trace * trace - 4.0 * c;
    if discriminant < 0.0 {
        c.sqrt()
    } else {
        let root = discriminant.sqrt();
        ((trace + root) / 2.0).abs().max(((trace - root) / 2.0).abs())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_a_constant_disturbance() {
        // y' = b u + f with f = -50 kPa/s (a leak), u = 0: the observer must find f.
        let (b, f, dt) = (3e10, -50e3, 2e-4);
        let mut eso = Eso::new(300.0, 2.0, 1.0, b);
        let mut y = 100e3;
        eso.reset(y);
        for _ in 0..10_000 {
            eso.step(y, 0.0, dt);
            y += f * dt;
        }
        assert!((eso.z2 - f).abs() < 1e-3 * f.abs(), "{}", eso.z2);
        // Steady lag of a type-2 observer on a ramp is zero.
        assert!((eso.z1 - y).abs() < 20.0, "{} vs {y}", eso.z1);
    }

    #[test]
    fn its_error_converges_exactly_when_the_spectral_radius_is_below_one() {
        for (beta1, beta2, bandwidth) in
            [(2.0, 1.0, 300.0), (1e-4, 100.0, 339.0), (2.0, 1.0, 9000.0), (0.5, 0.05, 2000.0)]
        {
            let radius = error_spectral_radius(bandwidth, beta1, beta2, 5e-4);
            let mut eso = Eso::new(bandwidth, beta1, beta2, 1.0);
            eso.reset(1000.0);
            for _ in 0..20_000 {
                eso.step(0.0, 0.0, 5e-4);
            }
            let converged = eso.z1.abs() < 1e-3 && eso.z2.abs() < 1.0;
            assert_eq!(converged, radius < 1.0, "β1 {beta1} β2 {beta2} ω0 {bandwidth}: radius {radius}, z1 {}", eso.z1);
        }
    }

    #[test]
    fn knows_the_input_it_is_given() {
        let (b, dt) = (3e10, 2e-4);
        let mut eso = Eso::new(300.0, 2.0, 1.0, b);
        let mut y = 0.0;
        eso.reset(y);
        for _ in 0..1000 {
            eso.step(y, 5e-5, dt);
            y += b * 5e-5 * dt;
        }
        assert!(eso.z2.abs() < 1.0, "{}", eso.z2);
    }
}
