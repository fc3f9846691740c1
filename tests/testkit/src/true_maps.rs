//! Fingers whose simulated plants bend along other angle maps than their calibration: thumb and
//! index of the shipped configuration, each given a `[finger.plant]` with its true map (μ1 ±15 %,
//! μ2 ±3, dead zones of 0.08 and 0.03 MPa). The recalibration test and the late wake-ups figures
//! recalibrate these.

use softfinger::config::SIM_CONFIG;

/// The pressures a recalibration of these fingers holds, kPa, and how long each is held before it
/// may count as settled, s.
pub const CALIBRATION_PRESSURES_KPA: [f64; 6] = [60.0, 100.0, 140.0, 180.0, 220.0, 260.0];
pub const CALIBRATION_SETTLE_S: f64 = 0.6;

/// The true maps: finger, μ1, μ2, dead zone (MPa).
pub const TRUE_ANGLE_MAPS: [(&str, f64, f64, f64); 2] =
    [("thumb", 1.15 * 1176.96, 1.61 + 3.0, 0.08), ("index", 0.85 * 1176.96, 1.61 - 3.0, 0.03)];

/// The shipped configuration's text with the true maps as those fingers' own plants.
pub fn config_with_true_angle_maps() -> String {
    let mut text = SIM_CONFIG.to_owned();
    for (name, mu1, mu2, dead_zone) in TRUE_ANGLE_MAPS {
        let section = format!("name = \"{name}\"\n");
        let plant = format!(
            "{section}\n[finger.plant]\nangle_mu1 = {mu1}\nangle_mu2 = {mu2}\nangle_dead_zone_mpa = {dead_zone}\n"
        );
        text = text.replacen(&section, &plant, 1);
    }
    text
}
