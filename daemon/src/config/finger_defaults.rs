//! `[finger_defaults]`: the tables every `[[finger]]` shares, merged under each finger key by key
//! (the finger's own keys win), so that a hand of alike fingers lists only names and differences.

use serde::Deserialize;

use super::{CalibrationConfig, Config, ControllerConfig, DiagnosisConfig, LimitsConfig, ModelConfig, PlantOverrides};
use crate::rt::hand_loop::SafeAction;
use crate::toml_input::{InputError, Source};

/// What every `[[finger]]` takes where it says nothing: the tables alike fingers share. A hand then lists
/// only their names and what differs. A finger's own keys win, key by key; what neither sets takes
/// the code's default. Valve lines and sensors are each finger's own.
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FingerDefaults {
    pub safe_action: Option<SafeAction>,
    pub calibration: Option<CalibrationConfig>,
    pub limits: Option<LimitsConfig>,
    pub model: Option<ModelConfig>,
    pub controller: Option<ControllerConfig>,
    pub diagnosis: Option<DiagnosisConfig>,
    pub plant: Option<PlantOverrides>,
}

/// The configuration with `[finger_defaults]` merged under every `[[finger]]`, table by table.
pub(super) fn merged(source: &Source<'_>) -> Result<Config, InputError> {
    let unreadable = |e: toml::de::Error| source.error_at("finger_defaults".into(), e.message().to_owned());
    let mut raw: toml::Table = toml::from_str(source.text).map_err(unreadable)?;
    let defaults = raw.get("finger_defaults").and_then(toml::Value::as_table).cloned().unwrap_or_default();
    if let Some(toml::Value::Array(fingers)) = raw.get_mut("finger") {
        for finger in fingers.iter_mut().filter_map(toml::Value::as_table_mut) {
            merge_under(&defaults, finger);
        }
    }
    Config::deserialize(toml::Value::Table(raw)).map_err(unreadable)
}

/// Adds to `table` what `defaults` has and it has not, descending into tables both have.
fn merge_under(defaults: &toml::Table, table: &mut toml::Table) {
    for (key, default) in defaults {
        match (table.get_mut(key), default) {
            (None, _) => {
                table.insert(key.clone(), default.clone());
            }
            (Some(toml::Value::Table(own)), toml::Value::Table(shared)) => merge_under(shared, own),
            (Some(_), _) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::config::Config;
    use crate::rt::hand_loop::SafeAction;

    fn parse(text: &str) -> Result<Config, crate::toml_input::InputError> {
        Config::parse(text, "t.toml")
    }

    #[test]
    fn every_finger_takes_the_defaults_where_it_says_nothing() {
        let config = parse(
            "[finger_defaults]\nsafe_action = \"hold\"\n[finger_defaults.model]\nvalve_delay_ms = 2.0\n\
             volume_ml = 5.0\n[finger_defaults.controller]\nshaper = \"zv\"\n\
             [[finger]]\nname = \"a\"\n[[finger]]\nname = \"b\"\n[finger.model]\nvolume_ml = 6.0\n",
        )
        .unwrap();
        let [a, b] = [&config.fingers[0], &config.fingers[1]];
        assert_eq!((a.model.valve_delay_ms, a.model.volume_ml), (2.0, 5.0));
        assert_eq!((b.model.valve_delay_ms, b.model.volume_ml), (2.0, 6.0), "key by key: the finger's own wins");
        assert_eq!((a.safe_action, b.safe_action), (SafeAction::Hold, SafeAction::Hold));
        assert_eq!(b.controller.shaper, crate::control::input_shaper::ShaperKind::Zv);
        assert_eq!(a.model.valve_conductance, 1e-10, "what neither sets takes the code's default");
    }

    #[test]
    fn errors_in_the_defaults_name_their_line() {
        let e = parse("[finger_defaults.model]\nspeed = 1.0\n[[finger]]\nname = \"a\"\n").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("finger_defaults.model.speed", Some(2)));
        let e = parse("[finger_defaults]\n[finger_defaults.valves]\nchip = \"gpiochip0\"\n[[finger]]\nname = \"a\"\n")
            .unwrap_err();
        assert_eq!(e.key, "finger_defaults.valves", "valve lines are each finger's own");
        let e = parse(
            "[finger_defaults.model]\nvalve_delay_ms = 1e308\n[[finger]]\nname = \"a\"\n[[finger]]\nname = \"b\"\n",
        )
        .unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("finger_defaults.model.valve_delay_ms", Some(2)));
        assert!(e.message.ends_with("(for finger[0])"), "{}", e.message);
    }
}
