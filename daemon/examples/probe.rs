use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::sim::robustness;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("valid");
    for a in &args {
        let (k, v) = a.split_once('=').unwrap();
        let v: f64 = v.parse().unwrap();
        let f = &mut config.fingers[0];
        match k {
            "band" => f.controller.hold_band_pulses = v,
            "rest" => f.controller.reverse_rest_ms = v,
            "minon" => f.model.valve_min_on_ms = v,
            "close" => f.controller.close_periods = v,
            "k" => f.controller.sliding_gain_per_s = v,
            "w0" => f.controller.observer_bandwidth_rad_s = v,
            _ => panic!("{k}"),
        }
    }
    let plants = robustness::plants(0, 0, 7);
    let seeds: Vec<u64> = (1..=3).collect();
    for plant in plants.iter().filter(|p| {
        ["nominal", "sensor_noise_kpa high (1)", "valve_delay_ms high (3)", "valve_min_on_ms low (0.5)"]
            .contains(&p.name.as_str())
    }) {
        let c = plant.apply(&config);
        let o = robustness::figures(&c, plant, ControllerKind::AsmcEso, &seeds);
        println!(
            "{:32} steady {:.4} over {:.3} settle {:.3} stepop {:.0} sine {:.4} sineop {:.0} leak {:.4}",
            plant.name,
            o.steady_error_deg,
            o.overshoot_deg,
            o.settling_time_s,
            o.step_openings_per_s,
            o.sine_rms_error_deg,
            o.sine_openings_per_s,
            o.leak_error_deg
        );
    }
}
