//! What commissioning found, as the `[finger.model]` keys of a copy of the configuration
//! (`config::edit`: comments, layout and other fingers kept).

use crate::commission::Identified;
pub use crate::config::edit::EditError;
use crate::config::edit::set_model_keys;

/// `source` with finger `finger`'s model set to `found`.
pub fn with_model(source: &str, source_name: &str, finger: &str, found: &Identified) -> Result<String, EditError> {
    // Conductances in scientific notation (as the configuration writes them), the rest to 3 decimals.
    let settings = [
        ("valve_conductance", format!("{:.4e}", found.valve_conductance)),
        ("valve_critical_ratio", format!("{:.3}", found.valve_critical_ratio)),
        ("vent_valve_conductance", format!("{:.4e}", found.vent_valve_conductance)),
        ("vent_valve_critical_ratio", format!("{:.3}", found.vent_valve_critical_ratio)),
        ("valve_delay_ms", format!("{:.3}", found.valve_delay_ms)),
        ("valve_min_on_ms", format!("{:.3}", found.valve_min_on_ms)),
    ];
    set_model_keys(source, source_name, finger, &settings)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn found() -> Identified {
        Identified {
            valve_conductance: 0.8123e-10,
            valve_critical_ratio: 0.2712,
            vent_valve_conductance: 0.79e-10,
            vent_valve_critical_ratio: 0.33,
            valve_delay_ms: 1.4,
            valve_opening_delay_ms: 1.4,
            valve_min_on_ms: 1.2,
            volume_ml: 3.98,
            leak_conductance: 0.0,
            leak_ratio: 0.0,
            noise_kpa: 0.3,
            duration_s: 10.0,
        }
    }

    #[test]
    fn sets_the_model_of_that_finger_and_keeps_the_rest() {
        let source = "# my hand\n[loop]\nrate_hz = 5000.0 # fast\n\n[[finger]]\nname = \"thumb\"\n[finger.model]\n# from the data sheet\nvalve_conductance = 1e-10\nvolume_ml = 3.98\n\n[[finger]]\nname = \"index\"\n";
        let out = with_model(source, "hand.toml", "thumb", &found()).unwrap();
        assert!(out.starts_with("# my hand\n[loop]\nrate_hz = 5000.0 # fast\n"), "{out}");
        assert!(out.contains("# from the data sheet\nvalve_conductance = 8.1230e-11\nvolume_ml = 3.98\n"), "{out}");
        assert!(out.contains("valve_delay_ms = 1.400"), "{out}");
        let parsed = crate::config::Config::parse(&out, "out.toml").unwrap();
        assert_eq!(parsed.fingers[0].model.valve_min_on_ms, 1.2);
        assert_eq!(parsed.fingers[0].model.vent_valve_critical_ratio, Some(0.33));
        assert_eq!(parsed.fingers[1].model, crate::config::ModelConfig::default(), "the other finger is untouched");
        let with_table = with_model("[[finger]]\nname = \"index\"\n", "h.toml", "index", &found()).unwrap();
        assert!(with_table.contains("[finger.model]"), "{with_table}");
        assert!(matches!(with_model(source, "h.toml", "ring", &found()), Err(EditError::NoFinger { .. })));
    }
}
