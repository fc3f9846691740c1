//! Physical constants and the unit conversions used at the edges.
//!
//! Everything inside the crate is SI (Pa, m, m³, kg/s, rad, s). Configuration files, CSV columns and
//! command-line flags speak kPa, MPa, mL, mm and degrees; these helpers are the only place that
//! converts.

/// Standard atmospheric pressure, Pa (absolute).
pub const ATMOSPHERE_PA: f64 = 101_325.0;
/// Specific gas constant of air, J/(kg·K).
pub const AIR_GAS_CONSTANT: f64 = 287.0;
/// ISO 6358 reference density, kg/m³.
pub const ISO6358_DENSITY: f64 = 1.185;
/// ISO 6358 reference temperature, K.
pub const ISO6358_TEMPERATURE_K: f64 = 293.15;

pub fn kpa_to_pa(kpa: f64) -> f64 {
    kpa * 1e3
}

pub fn pa_to_kpa(pa: f64) -> f64 {
    pa * 1e-3
}

pub fn mpa_to_pa(mpa: f64) -> f64 {
    mpa * 1e6
}

pub fn deg_to_rad(deg: f64) -> f64 {
    deg.to_radians()
}

pub fn rad_to_deg(rad: f64) -> f64 {
    rad.to_degrees()
}

pub fn ml_to_m3(ml: f64) -> f64 {
    ml * 1e-6
}

pub fn mm_to_m(mm: f64) -> f64 {
    mm * 1e-3
}

pub fn mm2_to_m2(mm2: f64) -> f64 {
    mm2 * 1e-6
}
