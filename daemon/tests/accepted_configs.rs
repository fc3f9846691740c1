//! Any configuration that `check-config` accepts runs: configurations sampled across every declared
//! range (each key's range as the code declares it, read from the tables' `KEYS`) either are refused
//! with a reason that names a key, or simulate and cycle the hand loop without a panic, with valve
//! commands that never open K1 and K2 together and finite estimates.

use proptest::prelude::*;
use softfinger::config::schema::{Key, Range};
use softfinger::config::{
    CalibrationConfig, Config, ControllerConfig, ControllerKind, LimitsConfig, ModelConfig, PlantConfig, SupplyConfig,
};
use softfinger::rt::hand_loop::{FingerCommand, HandLoop, LoopFinger, Target};
use softfinger::sim::runner::{Setup, run};
use softfinger::sim::scenario::{Scenario, SetpointEvent};
use softfinger_shared::LoopTiming;

/// The tables sampled, their TOML headings and their defaults (which say each key's type).
fn tables() -> Vec<(&'static str, &'static [Key], toml::Table)> {
    fn table<T: serde::Serialize + Default>(
        heading: &'static str,
        keys: &'static [Key],
    ) -> (&'static str, &'static [Key], toml::Table) {
        (heading, keys, toml::Table::try_from(T::default()).unwrap())
    }
    vec![
        table::<SupplyConfig>("supply", SupplyConfig::KEYS),
        table::<PlantConfig>("plant", PlantConfig::KEYS),
        table::<CalibrationConfig>("finger.calibration", CalibrationConfig::KEYS),
        table::<LimitsConfig>("finger.limits", LimitsConfig::KEYS),
        table::<ModelConfig>("finger.model", ModelConfig::KEYS),
        table::<ControllerConfig>("finger.controller", ControllerConfig::KEYS),
    ]
}

/// A value within `range` from a uniform draw `u` in [0, 1): log-uniform over wide positive ranges
/// (conductances span decades), uniform otherwise; the range's ends are drawn too.
fn within(range: Range, u: f64) -> Option<f64> {
    let (low, high) = match range {
        Range::Any => return None,
        Range::Within(low, high) => (low, high),
        Range::AboveZero(high) => (high * 1e-6, high),
    };
    Some(if u < 0.05 {
        low
    } else if u > 0.95 {
        high
    } else if low > 0.0 && high / low > 100.0 {
        (low.ln() + (u - 0.05) / 0.9 * (high.ln() - low.ln())).exp()
    } else {
        low + (u - 0.05) / 0.9 * (high - low)
    })
}

/// A configuration of one finger whose sampled keys (a tenth of them, so that most samples
/// stay close enough to a working finger to run) take values across their ranges.
fn sampled_config(draws: &[(f64, f64)]) -> String {
    let mut text = String::from("[loop]\nrate_hz = 2000.0\n");
    let mut draw = draws.iter().cycle();
    let mut sections: Vec<(String, String)> = Vec::new();
    for (heading, keys, defaults) in tables() {
        let mut body = String::new();
        for key in keys {
            let &(pick, u) = draw.next().unwrap();
            if pick > 0.1 {
                continue;
            }
            let Some(value) = within(key.range, u) else { continue };
            let shown = match defaults.get(key.name) {
                Some(toml::Value::Integer(_)) => format!("{}", value.round() as i64),
                _ => format!("{value:?}"),
            };
            body.push_str(&format!("{} = {shown}\n", key.name));
        }
        sections.push((heading.to_owned(), body));
    }
    for (heading, body) in &sections {
        if !heading.starts_with("finger.") {
            text.push_str(&format!("[{heading}]\n{body}"));
        }
    }
    text.push_str("[[finger]]\nname = \"f\"\n");
    for (heading, body) in &sections {
        if heading.starts_with("finger.") {
            text.push_str(&format!("[{heading}]\n{body}"));
        }
    }
    text
}

fn runs_or_is_refused(text: &str) -> Result<(), TestCaseError> {
    let config = match Config::parse(text, "sampled.toml") {
        Ok(config) => config,
        Err(e) => {
            prop_assert!(!e.key.is_empty() && !e.message.is_empty(), "a refusal names its key: {e}");
            return Ok(());
        }
    };
    let finger = &config.fingers[0];
    let limits = &finger.limits;
    let angles = [limits.max_angle_deg, limits.min_angle_deg + 0.3 * (limits.max_angle_deg - limits.min_angle_deg)];
    // `fingerd simulate`: both laws, a step up and one down.
    let scenario = Scenario {
        name: Some("sampled".into()),
        duration_s: 0.4,
        supply_kpa: None,
        setpoints: vec![
            SetpointEvent { at_s: 0.0, angle_deg: angles[0] },
            SetpointEvent { at_s: 0.2, angle_deg: angles[1] },
        ],
        sines: vec![],
        leaks: vec![],
        faults: vec![],
    };
    for law in [ControllerKind::AsmcEso, ControllerKind::Hysteresis] {
        let setup = Setup { config: &config, finger, law, supply_kpa: config.supply.pressure_kpa, seed: 1 };
        let mut bad = None;
        run(&setup, &scenario, |row| {
            if bad.is_none() && ((row.k1 == 1 && row.k2 == 1) || !row.theta_est_deg.is_finite() && row.safety == 0) {
                bad = Some(*row);
            }
        });
        prop_assert!(bad.is_none(), "{law:?}: {bad:?}\n{text}");
    }
    // `fingerd run`'s loop on the simulated backend, with a setpoint that it must accept or refuse.
    let period_s = config.period_s();
    let period_ns = (period_s * 1e9) as u64;
    let fingers = vec![LoopFinger {
        controller: finger.controller(period_s, finger.controller.law, config.supply.pressure_kpa),
        safe_action: finger.safe_action,
        latch_diagnosis: finger.diagnosis.latch,
    }];
    let (mut hand, mut ports) = HandLoop::new(fingers, config.sim_hand(1), 1, 64);
    ports.commands[0].write(FingerCommand {
        target: Target::Angle(angles[0].to_radians()),
        lease_until_ns: 0,
        clear_faults: 0,
        stamp_ns: 0,
    });
    for k in 0..400u64 {
        hand.cycle(k * period_ns, period_s, LoopTiming::default());
        while ports.telemetry.pop().is_some() {}
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn every_accepted_configuration_runs(draws in prop::collection::vec((0.0..1.0f64, 0.0..1.0f64), 80)) {
        runs_or_is_refused(&sampled_config(&draws))?;
    }
}

/// The inputs that once passed `check-config` and then panicked the loop or gave a finger that
/// could not work: each is refused now, naming its key.
#[test]
fn the_configurations_that_broke_the_daemon_are_refused() {
    for (key, line) in [
        ("finger[0].calibration.dead_zone_mpa", "[finger.calibration]\ndead_zone_mpa = 1e308"),
        ("finger[0].calibration.mu1", "[finger.calibration]\nmu1 = 1e308"),
        ("finger[0].model.valve_conductance", "[finger.model]\nvalve_conductance = 1e308"),
        ("finger[0].calibration.dead_zone_mpa", "[finger.calibration]\ndead_zone_mpa = 0.4"),
        // An observer that diverges at the loop's rate (found by the property test above).
        ("finger[0].controller.beta2", "[finger.controller]\nbeta1 = 1e-4\nbeta2 = 100.0"),
    ] {
        let text = format!("[[finger]]\nname = \"f\"\n{line}\n");
        let e = Config::parse(&text, "t.toml").unwrap_err();
        assert_eq!(e.key, key, "{e}");
    }
    let e = Config::parse("[supply]\npressure_kpa = 1e308\n[[finger]]\nname = \"f\"\n", "t.toml").unwrap_err();
    assert_eq!(e.key, "supply.pressure_kpa", "{e}");
    for text in [
        "[[finger]]\nname = \"f\"\n[finger.calibration]\nmu1 = 1e308\n",
        "[[finger]]\nname = \"f\"\n[finger.calibration]\nmu1 = 100000\n",
    ] {
        runs_or_is_refused(text).unwrap();
    }
}
