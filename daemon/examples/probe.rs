use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::sim::{metrics, outputs, robustness, runner, scenario::Scenario};
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("valid");
    let plant_name = args[0].clone();
    for a in &args[1..] {
        let (k, v) = a.split_once('=').unwrap();
        let v: f64 = v.parse().unwrap();
        let f = &mut config.fingers[0];
        match k {
            "band" => f.controller.hold_band_pulses = v,
            "rest" => f.controller.reverse_rest_ms = v,
            "k" => f.controller.sliding_gain_per_s = v,
            "w0" => f.controller.observer_bandwidth_rad_s = v,
            "gap" => f.controller.pulse_gap_ms = v,
            "learn" => f.controller.learn_valves = v != 0.0,
            "exact" => {
                let _ = v;
            }
            "margin" => f.controller.flow_margin = v,
            "ratio" => f.controller.shaper_frequency_ratio = v,
            _ => panic!("{k}"),
        }
    }
    let plants = robustness::plants(16, 24, 7);
    let plant = plants.iter().find(|p| p.name == plant_name).expect("plant");
    let mut c = plant.apply(&config);
    if args.iter().any(|a| a == "exact=1") {
        let p = c.plant.clone();
        let m = &mut c.fingers[0].model;
        m.valve_conductance = p.valve_conductance;
        m.valve_critical_ratio = p.valve_critical_ratio;
        m.valve_delay_ms = p.valve_delay_ms;
        m.valve_min_on_ms = p.valve_min_on_ms;
        m.volume_ml = p.dead_volume_ml + 1.979;
    }
    for name in ["step", "sine", "leak"] {
        let mut scenario = Scenario::built_in(name).unwrap();
        if name == "leak" {
            scenario.leaks[0].conductance_ratio = Some(plant.leak_ratio());
        }
        let setup = runner::Setup {
            config: &c,
            finger: &c.fingers[0],
            law: ControllerKind::AsmcEso,
            supply_kpa: plant.supply_kpa(),
            seed: 1,
        };
        let (rows, summary) = runner::run_collect(&setup, &scenario);
        let m = metrics::compute(&rows, &scenario);
        outputs::write_csv(std::path::Path::new(&format!("/tmp/o/{name}.csv")), &rows).unwrap();
        println!(
            "{name}: steady {:?} over {:?} sine {:?} op {:.0}/{:.0} known {:?}",
            m.steady_error_deg,
            m.overshoot_deg,
            m.sine_rms_error_deg,
            m.openings_per_s_k1,
            m.openings_per_s_k2,
            summary.valves_known
        );
    }
}
