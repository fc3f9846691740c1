use softfinger::config::{Config, SIM_CONFIG};
use softfinger::sim::robustness::{self};
fn main() {
    let shaper = std::env::args().nth(1).unwrap_or("zv".into());
    let mut config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("valid");
    for f in &mut config.fingers {
        f.controller.shaper = if shaper == "zvd" {
            softfinger::control::input_shaper::ShaperKind::Zvd
        } else {
            softfinger::control::input_shaper::ShaperKind::Zv
        };
    }
    let plants = robustness::plants(0, 0, 7);
    let seeds: Vec<u64> = (1..=3).collect();
    for plant in &plants {
        let mut c = plant.apply(&config);
        let p = c.plant.clone();
        let m = &mut c.fingers[0].model;
        m.valve_conductance = p.valve_conductance;
        m.valve_critical_ratio = p.valve_critical_ratio;
        m.valve_delay_ms = p.valve_delay_ms;
        m.valve_min_on_ms = p.valve_min_on_ms;
        m.volume_ml = p.dead_volume_ml + 1.979;
        let o = robustness::figures(&c, plant, softfinger::config::ControllerKind::AsmcEso, &seeds);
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
