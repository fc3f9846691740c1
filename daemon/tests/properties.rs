//! Property tests of the safety invariants: the K1/K2 interlock holds at the valves themselves, the
//! chamber never exceeds the supply, and a measurement that is not a number never opens K1.

use proptest::prelude::*;
use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::interface::ValveCommand;
use softfinger::interface::{CycleTime, PressureInputs, ValveBank};
use softfinger::model::angle_map::AngleMap;
use softfinger::model::leak::Leaks;
use softfinger::sim::plant::{FingerPlant, PlantEvent, PlantTime, SimHand};

fn config() -> Config {
    Config::parse(SIM_CONFIG, "sim.toml").expect("the built-in configuration is valid")
}

/// A measurement: usually the plant's own reading, sometimes a fault.
#[derive(Debug, Clone, Copy)]
enum Reading {
    Plant,
    Value(f64),
}

fn reading() -> impl Strategy<Value = Reading> {
    prop_oneof![
        6 => Just(Reading::Plant),
        1 => Just(Reading::Value(f64::NAN)),
        1 => Just(Reading::Value(f64::INFINITY)),
        1 => Just(Reading::Value(f64::NEG_INFINITY)),
        1 => (-1e6..2e6f64).prop_map(Reading::Value),
    ]
}

fn law() -> impl Strategy<Value = ControllerKind> {
    prop_oneof![Just(ControllerKind::AsmcEso), Just(ControllerKind::Hysteresis)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Whatever the setpoints and the readings, K1 and K2 are never open together at the plant, and
    /// a reading that is not a finite number never opens K1.
    #[test]
    fn interlock_holds_and_bad_readings_never_fill(
        law in law(),
        setpoints in prop::collection::vec((0.0..90.0f64, 1usize..400), 1..8),
        readings in prop::collection::vec(reading(), 50..400),
        seed in 0u64..1000,
    ) {
        let config = config();
        let finger = &config.fingers[0];
        let period = config.period_s();
        let mut controller = finger.controller(period, law, config.supply.pressure_kpa);
        let plant = FingerPlant::new(config.plant_params(finger, config.supply.pressure_kpa), seed);
        let mut hand = SimHand::new(vec![plant], PlantTime::Lockstep { period_s: period });
        let mut measured = [0.0];
        let mut k = 0;
        for &(angle_deg, periods) in &setpoints {
            controller.set_setpoint(angle_deg.to_radians(), hand.now_s());
            for _ in 0..periods {
                hand.read(&CycleTime { now_ns: 0, elapsed_s: period }, &mut measured).unwrap();
                let (k1, k2) = hand.finger(0).valves_open();
                prop_assert!(!(k1 && k2), "K1 and K2 open together at t = {}", hand.now_s());
                let reading = match readings[k % readings.len()] {
                    Reading::Plant => measured[0],
                    Reading::Value(v) => v,
                };
                k += 1;
                let out = controller.step(reading);
                if !reading.is_finite() {
                    prop_assert_ne!(out.command, ValveCommand::Fill, "reading {} opened K1", reading);
                }
                hand.write(&[out.command]).unwrap();
            }
        }
    }

    /// Whatever the valves do, and whatever leaks, the chamber stays between atmosphere and supply.
    #[test]
    fn chamber_pressure_stays_within_supply(
        supply_kpa in 20.0..900.0f64,
        commands in prop::collection::vec((0u8..3, 1usize..200), 1..40),
        orifice_ratio in 0.0..0.5f64,
        leak_flow in 0.0..1e-5f64,
        seed in 0u64..1000,
    ) {
        let config = config();
        let finger = &config.fingers[0];
        let mut plant = FingerPlant::new(config.plant_params(finger, supply_kpa), seed);
        plant.suffer(PlantEvent::Leak(Leaks { orifice_conductance: orifice_ratio * 1e-10, mass_flow: leak_flow }));
        let mut hand = SimHand::new(vec![plant], PlantTime::Lockstep { period_s: 2e-4 });
        for &(command, periods) in &commands {
            let command = [ValveCommand::Hold, ValveCommand::Fill, ValveCommand::Vent][command as usize];
            hand.write(&[command]).unwrap();
            for _ in 0..periods {
                hand.advance(2e-4);
                let p = hand.finger(0).pressure_pa();
                prop_assert!(p <= supply_kpa * 1e3 + 1e-6, "{} Pa above the supply {} kPa", p, supply_kpa);
                prop_assert!(p >= 0.0, "{} Pa below atmosphere", p);
            }
        }
    }

    /// The map's inverse undoes it for any valid calibration.
    #[test]
    fn angle_map_inverse_round_trips(
        mu1 in 0.0..5000.0f64,
        mu2 in -50.0..200.0f64,
        dead_zone in 0.0..0.2f64,
        pressure_kpa in 0.0..1000.0f64,
    ) {
        if let Ok(map) = AngleMap::from_calibration(mu1, mu2, dead_zone) {
            let p = pressure_kpa * 1e3;
            let back = map.pressure(map.angle(p));
            prop_assert!((back - p).abs() <= 1e-6 * p.max(1.0), "{} -> {}", p, back);
        }
    }
}
