//! Benchmarks of the control core: one controller step (target: under 1 µs) and the simulator's speed
//! against real time for one finger at a 5 kHz loop with 20 µs plant steps (target: 200× or more).
//!
//! Run with `cargo bench -p softfinger-daemon --bench control`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::sim::runner::{self, Setup};
use softfinger::sim::scenario::Scenario;

fn config() -> Config {
    Config::parse(SIM_CONFIG, "config/sim.toml").expect("the built-in configuration is valid")
}

fn controller_step(c: &mut Criterion) {
    let config = config();
    let finger = &config.fingers[0];
    let mut group = c.benchmark_group("controller_step");
    for law in [ControllerKind::AsmcEso, ControllerKind::Hysteresis] {
        let mut controller = finger.controller(config.period_s(), law, config.supply.pressure_kpa);
        controller.set_setpoint(30f64.to_radians(), 0.0);
        // Warm up onto the hold at 30° (about 159 kPa) with a measurement that wanders around it.
        let mut k = 0u64;
        let mut measurement = move || {
            k += 1;
            159e3 + 300.0 * ((k % 7) as f64 - 3.0)
        };
        for _ in 0..10_000 {
            controller.step(measurement());
        }
        group.bench_function(law.name(), |b| b.iter(|| black_box(controller.step(black_box(measurement())))));
    }
    group.finish();
}

fn simulator_speed(c: &mut Criterion) {
    let config = config();
    let finger = &config.fingers[0];
    let mut scenario = Scenario::built_in("step").expect("built in");
    scenario.duration_s = 1.0;
    let setup = Setup { config: &config, finger, law: ControllerKind::AsmcEso, supply_kpa: 380.0, seed: 1 };
    let mut group = c.benchmark_group("simulator");
    group.sample_size(20);
    group.bench_function("one_finger_1s_5kHz_20us", |b| {
        b.iter(|| {
            runner::run(&setup, &scenario, |row| {
                black_box(row);
            })
        });
    });
    group.finish();
}

criterion_group!(benches, controller_step, simulator_speed);
criterion_main!(benches);
