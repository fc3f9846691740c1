//! What only a simulated plant knows and the telemetry reports beside the estimates: the finger's
//! true angle. Not part of the hardware interface: a hardware backend knows none of it (NaN).

/// The truth behind a backend's readings.
pub trait Truth {
    /// A finger's true bending angle, rad (NaN: not known, as on hardware).
    fn true_angle_rad(&self, _finger: usize) -> f64 {
        f64::NAN
    }
}
