//! Simulation scenarios: the built-in `step`, `sine` and `leak` of the paper, and scenario files
//! (TOML, see `config/README.md`), validated against the finger they will run on.

use serde::{Deserialize, Serialize};

use crate::config::FingerConfig;
use crate::model::leak::Leaks;
use crate::sim::plant::{PlantEvent, PlantFault};
use crate::toml_input::{InputError, Source, read_file};
use crate::units::kpa_to_pa;

/// An angle step.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SetpointEvent {
    pub at_s: f64,
    pub angle_deg: f64,
}

/// A sine setpoint that overrides the steps in [from_s, to_s).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SineWindow {
    pub from_s: f64,
    pub to_s: f64,
    pub bias_deg: f64,
    pub amp_deg: f64,
    pub freq_hz: f64,
}

/// A leak that opens at `at_s`: an orifice sized as a fraction of the supply valve's conductance, or
/// a constant mass flow.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LeakEvent {
    pub at_s: f64,
    pub conductance_ratio: Option<f64>,
    pub mass_flow_kg_s: Option<f64>,
}

/// What a fault entry does to the plant (`kind` in a scenario file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    K1StuckClosed,
    K1StuckOpen,
    K2StuckClosed,
    K2StuckOpen,
    /// The supply falls to `to_kpa` (default 0: gone).
    SupplyLoss,
    /// The sensor keeps its last reading.
    SensorStuck,
    /// The sensor reads `offset_kpa` high (negative: low).
    SensorOffsetKpa,
}

/// A fault that the plant suffers from `at_s` to the end of the run.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FaultEvent {
    pub at_s: f64,
    pub kind: FaultKind,
    /// `supply_loss` only: the supply's gauge pressure afterwards, kPa.
    pub to_kpa: Option<f64>,
    /// `sensor_offset_kpa` only.
    pub offset_kpa: Option<f64>,
}

impl FaultEvent {
    fn fault(&self) -> PlantFault {
        match self.kind {
            FaultKind::K1StuckClosed => PlantFault::K1Stuck(false),
            FaultKind::K1StuckOpen => PlantFault::K1Stuck(true),
            FaultKind::K2StuckClosed => PlantFault::K2Stuck(false),
            FaultKind::K2StuckOpen => PlantFault::K2Stuck(true),
            FaultKind::SupplyLoss => PlantFault::SupplyLoss { to_pa: kpa_to_pa(self.to_kpa.unwrap_or(0.0)) },
            FaultKind::SensorStuck => PlantFault::SensorStuck,
            FaultKind::SensorOffsetKpa => {
                PlantFault::SensorOffset { offset_pa: kpa_to_pa(self.offset_kpa.unwrap_or(0.0)) }
            }
        }
    }
}

/// A scenario as read from a file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: Option<String>,
    pub duration_s: f64,
    pub supply_kpa: Option<f64>,
    #[serde(default, rename = "setpoint")]
    pub setpoints: Vec<SetpointEvent>,
    #[serde(default, rename = "sine")]
    pub sines: Vec<SineWindow>,
    #[serde(default, rename = "leak")]
    pub leaks: Vec<LeakEvent>,
    #[serde(default, rename = "fault")]
    pub faults: Vec<FaultEvent>,
}

/// The names of the built-in scenarios.
pub const BUILT_IN: [&str; 3] = ["step", "sine", "leak"];

impl Scenario {
    /// A built-in scenario by name.
    pub fn built_in(name: &str) -> Option<Self> {
        let steps =
            |list: &[(f64, f64)]| list.iter().map(|&(at_s, angle_deg)| SetpointEvent { at_s, angle_deg }).collect();
        let scenario = match name {
            "step" => Scenario {
                name: Some("step".into()),
                duration_s: 6.0,
                supply_kpa: None,
                setpoints: steps(&[(0.0, 10.0), (2.0, 50.0), (4.0, 20.0)]),
                sines: vec![],
                leaks: vec![],
                faults: vec![],
            },
            "sine" => Scenario {
                name: Some("sine".into()),
                duration_s: 4.0,
                supply_kpa: None,
                setpoints: vec![],
                sines: vec![SineWindow { from_s: 0.0, to_s: 4.0, bias_deg: 30.0, amp_deg: 20.0, freq_hz: 0.625 }],
                leaks: vec![],
                faults: vec![],
            },
            "leak" => Scenario {
                name: Some("leak".into()),
                duration_s: 2.0,
                supply_kpa: None,
                setpoints: steps(&[(0.0, 30.0)]),
                sines: vec![],
                leaks: vec![LeakEvent { at_s: 0.5, conductance_ratio: Some(0.02), mass_flow_kg_s: None }],
                faults: vec![],
            },
            _ => return None,
        };
        Some(scenario)
    }

    /// A built-in name, or a path to a scenario file; validated against `finger`. The scenario's
    /// name defaults to the file's stem.
    pub fn resolve(name_or_file: &str, finger: &FingerConfig) -> Result<Self, InputError> {
        if let Some(scenario) = Self::built_in(name_or_file) {
            return Ok(scenario);
        }
        let path = std::path::Path::new(name_or_file);
        if !path.exists() {
            return Err(InputError {
                source_name: name_or_file.to_owned(),
                key: "--scenario".into(),
                line: None,
                message: format!("neither a built-in scenario ({}) nor an existing file", BUILT_IN.join(", ")),
            });
        }
        let text = read_file(path)?;
        let source = Source::new(&text, name_or_file);
        let mut scenario: Scenario = source.parse()?;
        scenario.validate(finger).map_err(|(key, message)| source.error_at(key, message))?;
        if scenario.name.is_none() {
            scenario.name = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        }
        Ok(scenario)
    }

    /// The name outputs are written under.
    pub fn output_name(&self) -> &str {
        self.name.as_deref().unwrap_or("scenario")
    }

    fn validate(&self, finger: &FingerConfig) -> Result<(), (String, String)> {
        let d = self.duration_s;
        if !(d.is_finite() && d > 0.0) {
            return Err(("duration_s".into(), format!("must be a finite number > 0, got {d:?}")));
        }
        if d > 3600.0 {
            return Err(("duration_s".into(), format!("must be at most 3600 s, got {d:?}")));
        }
        if let Some(name) = &self.name
            && (name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c)))
        {
            return Err(("name".into(), format!("must be non-empty letters, digits, '_', '-' or '.', got {name:?}")));
        }
        if let Some(supply) = self.supply_kpa
            && !(supply.is_finite() && supply > 0.0 && supply <= 1000.0)
        {
            return Err(("supply_kpa".into(), format!("must lie in (0, 1000] kPa, got {supply:?}")));
        }
        let time = |key: String, t: f64| -> Result<(), (String, String)> {
            if t.is_finite() && (0.0..d).contains(&t) {
                Ok(())
            } else {
                Err((key, format!("must lie in [0, duration_s = {d}), got {t:?}")))
            }
        };
        let limits = &finger.limits;
        let angle = |key: String, a: f64| -> Result<(), (String, String)> {
            if a.is_finite() && a >= limits.min_angle_deg && a <= limits.max_angle_deg {
                Ok(())
            } else {
                Err((
                    key,
                    format!(
                        "{a} deg is outside finger {:?}'s limits [{}, {}] deg",
                        finger.name, limits.min_angle_deg, limits.max_angle_deg
                    ),
                ))
            }
        };
        for (i, s) in self.setpoints.iter().enumerate() {
            time(format!("setpoint[{i}].at_s"), s.at_s)?;
            angle(format!("setpoint[{i}].angle_deg"), s.angle_deg)?;
            if i > 0 && s.at_s < self.setpoints[i - 1].at_s {
                return Err((format!("setpoint[{i}].at_s"), "setpoints must be in time order".into()));
            }
        }
        for (i, s) in self.sines.iter().enumerate() {
            time(format!("sine[{i}].from_s"), s.from_s)?;
            if !(s.to_s.is_finite() && s.to_s > s.from_s && s.to_s <= d) {
                return Err((
                    format!("sine[{i}].to_s"),
                    format!("must lie in (from_s, duration_s = {d}], got {:?}", s.to_s),
                ));
            }
            if !(s.amp_deg.is_finite() && s.amp_deg >= 0.0) {
                return Err((
                    format!("sine[{i}].amp_deg"),
                    format!("must be a finite number ≥ 0, got {:?}", s.amp_deg),
                ));
            }
            if !(s.freq_hz.is_finite() && s.freq_hz >= 0.0 && s.freq_hz <= 20.0) {
                return Err((format!("sine[{i}].freq_hz"), format!("must lie in [0, 20] Hz, got {:?}", s.freq_hz)));
            }
            angle(format!("sine[{i}].bias_deg"), s.bias_deg)?;
            angle(format!("sine[{i}].amp_deg"), s.bias_deg + s.amp_deg)
                .and(angle(format!("sine[{i}].amp_deg"), s.bias_deg - s.amp_deg))?;
        }
        for (i, l) in self.leaks.iter().enumerate() {
            time(format!("leak[{i}].at_s"), l.at_s)?;
            match (l.conductance_ratio, l.mass_flow_kg_s) {
                (Some(r), None) if r.is_finite() && (0.0..=1.0).contains(&r) => {}
                (Some(r), None) => {
                    return Err((format!("leak[{i}].conductance_ratio"), format!("must lie in [0, 1], got {r:?}")));
                }
                (None, Some(m)) if m.is_finite() && (0.0..=1e-3).contains(&m) => {}
                (None, Some(m)) => {
                    return Err((
                        format!("leak[{i}].mass_flow_kg_s"),
                        format!("must lie in [0, 1e-3] kg/s, got {m:?}"),
                    ));
                }
                _ => {
                    return Err((
                        format!("leak[{i}]"),
                        "give exactly one of conductance_ratio and mass_flow_kg_s".into(),
                    ));
                }
            }
        }
        let supply_kpa = self.supply_kpa;
        for (i, f) in self.faults.iter().enumerate() {
            time(format!("fault[{i}].at_s"), f.at_s)?;
            let key = |name: &str| format!("fault[{i}].{name}");
            if f.to_kpa.is_some() && f.kind != FaultKind::SupplyLoss {
                return Err((key("to_kpa"), format!("only a supply_loss fault takes to_kpa, not {:?}", f.kind)));
            }
            if f.offset_kpa.is_some() && f.kind != FaultKind::SensorOffsetKpa {
                return Err((
                    key("offset_kpa"),
                    format!("only a sensor_offset_kpa fault takes offset_kpa, not {:?}", f.kind),
                ));
            }
            if let Some(to) = f.to_kpa {
                let supply = supply_kpa.unwrap_or(1000.0);
                if !(to.is_finite() && (0.0..supply).contains(&to)) {
                    return Err((
                        key("to_kpa"),
                        format!("must lie in [0, {supply}) kPa (below the supply), got {to:?}"),
                    ));
                }
            }
            if f.kind == FaultKind::SensorOffsetKpa {
                match f.offset_kpa {
                    None => return Err((key("offset_kpa"), "a sensor_offset_kpa fault needs offset_kpa".into())),
                    Some(offset) if !(offset.is_finite() && offset.abs() <= 1000.0) => {
                        return Err((key("offset_kpa"), format!("must lie in [-1000, 1000] kPa, got {offset:?}")));
                    }
                    Some(_) => {}
                }
            }
        }
        Ok(())
    }

    /// Checks what depends on the supply the scenario runs at (its own, or the configuration's):
    /// a supply loss must lower it.
    pub fn check_supply(&self, supply_kpa: f64) -> Result<(), (String, String)> {
        for (i, f) in self.faults.iter().enumerate() {
            if let Some(to) = f.to_kpa
                && to >= supply_kpa
            {
                return Err((
                    format!("fault[{i}].to_kpa"),
                    format!(
                        "must lie below the supply it runs at ({supply_kpa:?} kPa): a supply loss lowers it, got {to:?}"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The plant events of the scenario (its leaks and faults) with their times; leaks sized as a
    /// fraction of `inlet_conductance`, the supply valve's.
    pub fn plant_events(&self, inlet_conductance: f64) -> impl Iterator<Item = (f64, PlantEvent)> + '_ {
        let leaks = self.leaks.iter().map(move |l| {
            let leak = Leaks {
                orifice_conductance: l.conductance_ratio.unwrap_or(0.0) * inlet_conductance,
                mass_flow: l.mass_flow_kg_s.unwrap_or(0.0),
            };
            (l.at_s, PlantEvent::Leak(leak))
        });
        leaks.chain(self.faults.iter().map(|f| (f.at_s, PlantEvent::Fault(f.fault()))))
    }

    /// The angle setpoint (deg) at time `t_s`: a sine window if one covers `t_s`, else the latest
    /// step (0 before the first).
    pub fn angle_deg_at(&self, t_s: f64) -> f64 {
        if let Some(s) = self.sines.iter().rev().find(|s| t_s >= s.from_s && t_s < s.to_s) {
            return s.bias_deg + s.amp_deg * (2.0 * std::f64::consts::PI * s.freq_hz * (t_s - s.from_s)).sin();
        }
        self.setpoints.iter().rev().find(|s| s.at_s <= t_s).map_or(0.0, |s| s.angle_deg)
    }

    /// Whether a sine window covers `t_s`.
    pub fn in_sine(&self, t_s: f64) -> bool {
        self.sines.iter().any(|s| t_s >= s.from_s && t_s < s.to_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn finger() -> FingerConfig {
        crate::config::Config::parse("[[finger]]\nname = \"index\"\n", "test.toml").unwrap().fingers.remove(0)
    }

    fn parse(text: &str) -> Result<Scenario, InputError> {
        let source = Source::new(text, "s.toml");
        let scenario: Scenario = source.parse()?;
        scenario.validate(&finger()).map_err(|(k, m)| source.error_at(k, m))?;
        Ok(scenario)
    }

    #[test]
    fn built_ins_follow_the_paper() {
        let step = Scenario::built_in("step").unwrap();
        assert_eq!(step.angle_deg_at(1.0), 10.0);
        assert_eq!(step.angle_deg_at(2.0), 50.0);
        assert_eq!(step.angle_deg_at(5.9), 20.0);
        let sine = Scenario::built_in("sine").unwrap();
        assert!((sine.angle_deg_at(0.4) - 50.0).abs() < 1e-9);
        for name in BUILT_IN {
            assert!(Scenario::built_in(name).unwrap().validate(&finger()).is_ok());
        }
    }

    #[test]
    fn fault_entries_are_read_and_bad_ones_named() {
        let faults = "duration_s = 2.0\nsupply_kpa = 400.0\n[[fault]]\nat_s = 0.5\nkind = \"k1_stuck_open\"\n\
                      [[fault]]\nat_s = 1.0\nkind = \"supply_loss\"\nto_kpa = 50.0\n\
                      [[fault]]\nat_s = 1.5\nkind = \"sensor_offset_kpa\"\noffset_kpa = -20.0\n";
        let scenario = parse(faults).unwrap();
        let events: Vec<_> = scenario.plant_events(1.0).map(|(_, e)| e).collect();
        assert_eq!(
            events,
            [
                PlantEvent::Fault(PlantFault::K1Stuck(true)),
                PlantEvent::Fault(PlantFault::SupplyLoss { to_pa: 50e3 }),
                PlantEvent::Fault(PlantFault::SensorOffset { offset_pa: -20e3 }),
            ]
        );
        for (entry, key, line) in [
            ("at_s = 0.5\nkind = \"k3_stuck\"", "fault[0].kind", 5),
            ("at_s = 5.0\nkind = \"sensor_stuck\"", "fault[0].at_s", 4),
            ("at_s = 0.5\nkind = \"supply_loss\"\nto_kpa = 400.0", "fault[0].to_kpa", 6),
            ("at_s = 0.5\nkind = \"k2_stuck_open\"\nto_kpa = 10.0", "fault[0].to_kpa", 6),
            ("at_s = 0.5\nkind = \"sensor_offset_kpa\"", "fault[0].offset_kpa", 3),
            ("at_s = 0.5\nkind = \"sensor_stuck\"\noffset_kpa = 1.0", "fault[0].offset_kpa", 6),
        ] {
            let e = parse(&format!("duration_s = 2.0\nsupply_kpa = 400.0\n[[fault]]\n{entry}\n")).unwrap_err();
            assert_eq!(e.key, key, "{entry}: {e}");
            if key != "fault[0].offset_kpa" || entry.contains("offset_kpa =") {
                assert_eq!(e.line, Some(line), "{entry}: {e}");
            }
        }
    }

    #[test]
    fn errors_name_the_key_and_line() {
        let e = parse("duration_s = 2.0\n[[setpoint]]\nat_s = 0.0\nangle_deg = 120.0\n").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("setpoint[0].angle_deg", Some(4)));
        let e = parse("duration_s = 2.0\n[[setpoint]]\nat_s = 3.0\nangle_deg = 10.0\n").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("setpoint[0].at_s", Some(3)));
        let e = parse("duration_s = -1.0\n").unwrap_err();
        assert_eq!(e.key, "duration_s");
        let e = parse("duration_s = 2.0\n[[setpoint]]\nat_s = 0.0\nangle_deg = nan\n").unwrap_err();
        assert_eq!(e.key, "setpoint[0].angle_deg");
        let e = parse("duration_s = 2.0\nspeed = 3\n").unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("speed", Some(2)));
        assert!(e.message.contains("unknown field"), "{}", e.message);
        let e = parse("duration_s = 2.0\n[[leak]]\nat_s = 0.5\n").unwrap_err();
        assert_eq!(e.key, "leak[0]");
    }
}
