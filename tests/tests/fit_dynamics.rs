//! `fingerd fit-dynamics` on the simulated plant: fingers whose bending differs from the model by
//! the robustness ranges' ends (and the plausible rig), steps recorded as `fingerd simulate` records
//! them, the true angle seen by a "camera" at 60 Hz with 0.3° of noise on a clock of its own. The
//! fit finds ωn within 5 % and ζ within 0.03, and the sine with the fitted values comes within
//! 0.06° of the nominal plant's.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::fit_dynamics::{self, Series};
use softfinger::sim::metrics;
use softfinger::sim::runner::{self, Setup};
use softfinger::sim::scenario::{Scenario, SetpointEvent};

/// The camera's clock: its time is the recording's less this, s.
const CAMERA_BEHIND_S: f64 = 0.4375;
const CAMERA_HZ: f64 = 60.0;
const CAMERA_NOISE_DEG: f64 = 0.3;

fn config() -> Config {
    Config::parse(SIM_CONFIG, "config/sim.toml").expect("the shipped configuration is valid")
}

/// The steps of the procedure in docs/bring-up.md: up and down across the range, a second each.
fn steps() -> Scenario {
    let setpoints = [(0.0, 0.0), (0.5, 40.0), (1.5, 10.0), (2.5, 70.0), (3.5, 25.0), (4.5, 55.0), (5.5, 0.0)]
        .map(|(at_s, angle_deg)| SetpointEvent { at_s, angle_deg })
        .to_vec();
    Scenario { name: Some("steps".into()), duration_s: 6.5, setpoints, ..Scenario::built_in("step").unwrap() }
}

/// The recording's pressure and the camera's angle of a run of the steps on `plant`.
fn record(plant: &Config, seed: u64) -> (Series, Series) {
    let finger = &plant.fingers[0];
    let setup =
        Setup { config: plant, finger, law: ControllerKind::AsmcEso, supply_kpa: plant.supply.pressure_kpa, seed };
    let (rows, _) = runner::run_collect(&setup, &steps());
    let mut pressure = Series::default();
    let mut angle = Series::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, CAMERA_NOISE_DEG).unwrap();
    let mut next_frame_s = 0.1;
    for pair in rows.windows(2) {
        let (row, next) = (&pair[0], &pair[1]);
        pressure.push(row.t_s, row.p_meas_kpa * 1e3).unwrap();
        // A frame between two periods sees the true angle between them.
        while next_frame_s < next.t_s {
            let w = (next_frame_s - row.t_s) / (next.t_s - row.t_s);
            let truth = row.theta_deg + w * (next.theta_deg - row.theta_deg);
            let seen = truth + noise.sample(&mut rng);
            angle.push(next_frame_s - CAMERA_BEHIND_S, seen.to_radians()).unwrap();
            next_frame_s += 1.0 / CAMERA_HZ;
        }
    }
    (pressure, angle)
}

/// The sine's RMS error on `plant` with `model` as the controller's `[finger.model]`, over seeds 1–3.
fn sine_rms_deg(plant: &Config, model: &softfinger::config::ModelConfig) -> f64 {
    let mut config = plant.clone();
    config.fingers[0].model = model.clone();
    let finger = &config.fingers[0];
    let sine = Scenario::built_in("sine").unwrap();
    let seeds = [1, 2, 3];
    let rms: f64 = seeds
        .iter()
        .map(|&seed| {
            let setup = Setup {
                config: &config,
                finger,
                law: ControllerKind::AsmcEso,
                supply_kpa: config.supply.pressure_kpa,
                seed,
            };
            let (rows, _) = runner::run_collect(&setup, &sine);
            metrics::compute(&rows, &sine).sine_rms_error_deg.unwrap()
        })
        .sum();
    rms / seeds.len() as f64
}

#[test]
fn the_fit_finds_the_fingers_bending_and_the_sine_comes_back_to_the_nominal() {
    let nominal = config();
    let nominal_sine = sine_rms_deg(&nominal, &nominal.fingers[0].model);
    let model = nominal.fingers[0].model.clone();
    let plants = [
        ("natural low", 0.8, 1.0),
        ("natural high", 1.2, 1.0),
        ("damping low", 1.0, 0.7),
        ("damping high", 1.0, 1.3),
        ("plausible rig", 10.5 / 12.0, 0.33 / 0.4),
    ];
    let mut misses = Vec::new();
    for ((name, natural, damping), seed) in plants.into_iter().flat_map(|plant| [(plant, 1), (plant, 2)]) {
        let mut plant = nominal.clone();
        plant.plant.finger_natural_hz *= natural;
        plant.plant.finger_damping *= damping;
        let (true_hz, true_damping) = (plant.plant.finger_natural_hz, plant.plant.finger_damping);
        let before = sine_rms_deg(&plant, &model);
        let (pressure, angle) = record(&plant, seed);
        let fitted =
            fit_dynamics::fit(&nominal.fingers[0].angle_map(), &pressure, &angle, nominal.fingers[0].dynamics())
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        let hz = fitted.dynamics.natural_frequency / std::f64::consts::TAU;
        let mut fitted_model = model.clone();
        fitted_model.natural_hz = (hz * 1e3).round() / 1e3;
        fitted_model.damping = (fitted.dynamics.damping * 1e3).round() / 1e3;
        let after = sine_rms_deg(&plant, &fitted_model);
        eprintln!(
            "{name}, seed {seed}: true {true_hz:.3} Hz ζ {true_damping:.3}; fitted {hz:.3} Hz ζ {:.3}, clock {:+.4} s, RMS {:.3}° over {}; \
             sine {before:.4}° → {after:.4}° (nominal plant {nominal_sine:.4}°)",
            fitted.dynamics.damping, fitted.clock_offset_s, fitted.rmse_deg, fitted.samples
        );
        if (hz / true_hz - 1.0).abs() > 0.05 {
            misses.push(format!("{name}: ωn {hz:.3} Hz against {true_hz:.3}"));
        }
        if (fitted.dynamics.damping - true_damping).abs() > 0.03 {
            misses.push(format!("{name}: ζ {:.3} against {true_damping:.3}", fitted.dynamics.damping));
        }
        if (fitted.clock_offset_s - CAMERA_BEHIND_S).abs() > 2e-3 {
            misses.push(format!("{name}: clock offset {:.4} s against {CAMERA_BEHIND_S}", fitted.clock_offset_s));
        }
        if after > nominal_sine + 0.06 {
            misses.push(format!("{name}: sine {after:.4}° with the fit, the nominal plant's {nominal_sine:.4}°"));
        }
    }
    assert!(misses.is_empty(), "{misses:#?}");
}
