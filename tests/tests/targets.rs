//! The control-core targets, as integration tests on the default plant with the default controller:
//! the paper's three scenarios, the baseline comparison, and other setpoint sequences, dwell times,
//! leak sizes and supply pressures than the built-in ones. Every figure is the mean over the 6 seeds of `batch::SEEDS`.

use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::sim::batch::{self, openings_per_s};
use softfinger::sim::metrics::Metrics;
use softfinger::sim::scenario::{LeakEvent, Scenario, SetpointEvent};

fn config() -> Config {
    Config::parse(SIM_CONFIG, "config/sim.toml").expect("the shipped configuration is valid")
}

fn runs(scenario: &Scenario, law: ControllerKind, supply_kpa: Option<f64>) -> Vec<Metrics> {
    batch::run_seeds(&config(), scenario, law, supply_kpa)
}

fn mean(runs: &[Metrics], figure: impl Fn(&Metrics) -> Option<f64>) -> f64 {
    batch::mean(runs, figure).expect("every run of the scenario has this figure")
}

fn built_in(name: &str) -> Scenario {
    Scenario::built_in(name).unwrap()
}

/// The plant is healthy: the diagnosis finds nothing in any run.
fn assert_no_finding(runs: &[Metrics], name: &str) {
    for m in runs {
        let faults = softfinger_shared::fault::describe(m.diagnosis_faults);
        assert_eq!(m.diagnosis_faults, 0, "{name}: the diagnosis found {faults} on a healthy plant");
    }
}

#[test]
fn step_meets_the_must_targets() {
    let r = runs(&built_in("step"), ControllerKind::AsmcEso, None);
    let steady = mean(&r, |m| m.steady_error_deg);
    let overshoot = mean(&r, |m| m.overshoot_deg);
    let settling = mean(&r, |m| m.settling_time_s);
    let openings = mean(&r, openings_per_s);
    eprintln!("step: steady {steady:.4}° overshoot {overshoot:.4}° settling {settling:.4} s openings {openings:.1}/s");
    assert!(steady <= 0.05, "steady error {steady}°");
    assert!(overshoot <= 0.25, "overshoot {overshoot}°");
    assert!(settling <= 0.20, "2 % settling {settling} s");
    assert!(openings <= 80.0, "{openings} openings per second");
    assert_no_finding(&r, "step");
}

#[test]
fn sine_meets_the_must_target() {
    let r = runs(&built_in("sine"), ControllerKind::AsmcEso, None);
    assert_no_finding(&r, "sine");
    let rms = mean(&r, |m| m.sine_rms_error_deg);
    eprintln!("sine: RMS {rms:.4}°");
    assert!(rms <= 0.10, "RMS error {rms}°");
}

#[test]
fn leak_meets_the_must_target_at_both_supplies() {
    for supply in [380.0, 420.0] {
        let r = runs(&built_in("leak"), ControllerKind::AsmcEso, Some(supply));
        assert_no_finding(&r, "leak");
        let error = mean(&r, |m| m.steady_error_deg);
        eprintln!("leak at {supply} kPa: {error:.4}°");
        assert!(error <= 0.08, "leak error {error}° at {supply} kPa");
    }
}

/// A figure of a run.
type Figure = fn(&Metrics) -> Option<f64>;

#[test]
fn asmc_eso_beats_the_hysteresis_baseline_by_20_percent() {
    let cases: [(&str, Option<f64>, Figure); 3] = [
        ("sine", None, |m| m.sine_rms_error_deg),
        ("leak", Some(380.0), |m| m.steady_error_deg),
        ("leak", Some(420.0), |m| m.steady_error_deg),
    ];
    for (name, supply, figure) in cases {
        let ours = mean(&runs(&built_in(name), ControllerKind::AsmcEso, supply), figure);
        let baseline = mean(&runs(&built_in(name), ControllerKind::Hysteresis, supply), figure);
        eprintln!(
            "{name} {supply:?}: asmc-eso {ours:.4}° hysteresis {baseline:.4}° ({:.0} % lower)",
            100.0 * (1.0 - ours / baseline)
        );
        assert!(ours <= 0.8 * baseline, "{name}: {ours}° is not 20 % below the baseline's {baseline}°");
    }
}

fn steps(list: &[(f64, f64)]) -> Vec<SetpointEvent> {
    list.iter().map(|&(at_s, angle_deg)| SetpointEvent { at_s, angle_deg }).collect()
}

/// The settling bound of the other sequences' steps of 10° or more, s.
const OTHER_SEQUENCES_SETTLING_S: f64 = 0.24;

/// Setpoint sequences, dwell times, leaks and supplies the controller was not tuned on. Dwells are
/// at least 0.7 s, so that the last 0.5 s of a step, where its steady error is taken, come after the
/// 0.24 s it may take to settle.
fn other_scenarios() -> Vec<Scenario> {
    let scenario =
        |name: &str, duration_s: f64, supply: f64, setpoints: &[(f64, f64)], leak: Option<LeakEvent>| Scenario {
            name: Some(name.into()),
            duration_s,
            supply_kpa: Some(supply),
            setpoints: steps(setpoints),
            sines: vec![],
            leaks: leak.into_iter().collect(),
            faults: vec![],
        };
    let orifice = |at_s, ratio| Some(LeakEvent { at_s, conductance_ratio: Some(ratio), mass_flow_kg_s: None });
    vec![
        scenario("climb", 4.2, 380.0, &[(0.0, 15.0), (0.7, 35.0), (1.5, 60.0), (2.4, 25.0), (3.4, 5.0)], None),
        scenario("short-dwell", 4.0, 400.0, &[(0.0, 40.0), (0.8, 20.0), (1.6, 45.0), (2.4, 12.0), (3.2, 30.0)], None),
        scenario("low-supply", 4.0, 340.0, &[(0.0, 30.0), (2.0, 55.0)], None),
        scenario("high-supply", 4.0, 460.0, &[(0.0, 20.0), (1.5, 65.0), (3.0, 35.0)], None),
        scenario("small-leak", 3.0, 380.0, &[(0.0, 45.0)], orifice(0.8, 0.005)),
        scenario("big-leak", 3.0, 360.0, &[(0.0, 25.0), (1.5, 50.0)], orifice(0.6, 0.04)),
        scenario(
            "mass-leak",
            3.0,
            420.0,
            &[(0.0, 55.0), (1.5, 35.0)],
            Some(LeakEvent { at_s: 0.5, conductance_ratio: None, mass_flow_kg_s: Some(8e-7) }),
        ),
    ]
}

#[test]
fn other_sequences_meet_the_must_targets() {
    for scenario in other_scenarios() {
        let name = scenario.output_name().to_owned();
        let leaking = !scenario.leaks.is_empty();
        let r = runs(&scenario, ControllerKind::AsmcEso, None);
        let steady = mean(&r, |m| m.steady_error_deg);
        let overshoot = mean(&r, |m| m.overshoot_deg);
        // 2 % of a step of a few degrees is below the sensor's resolution: settling is judged on
        // steps of 10° or more.
        let settling = r
            .iter()
            .flat_map(|m| m.steps.iter().filter(|s| (s.to_deg - s.from_deg).abs() >= 10.0).map(|s| s.settling_time_s))
            .fold(0.0, f64::max);
        let openings = mean(&r, openings_per_s);
        assert_no_finding(&r, &name);
        eprintln!(
            "{name}: steady {steady:.4}° overshoot {overshoot:.4}° worst settling {settling:.4} s openings {openings:.1}/s"
        );
        assert!(steady <= if leaking { 0.08 } else { 0.05 }, "{name}: steady error {steady}°");
        assert!(overshoot <= 0.25, "{name}: overshoot {overshoot}°");
        // The ZVD shaper that makes the default robust to a finger's unknown ωn and ζ lasts half a
        // damped period longer than ZV: a 45° step from rest settles in up to 0.24 s (ZV: 0.18 s,
        // but 1.4° of overshoot when ωn is 20 % lower than the model).
        assert!(settling <= OTHER_SEQUENCES_SETTLING_S, "{name}: 2 % settling {settling} s");
        if !leaking {
            assert!(openings <= 80.0, "{name}: {openings} openings per second");
        }
    }
}
