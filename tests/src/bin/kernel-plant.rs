//! A helper of the kernel-device tests: the plant of the closed-loop test
//! (`closed_loop_setpoints_reach_their_angles_through_the_kernel`). It reads the valve lines the
//! daemon drives from gpio-sim, integrates the simulated fingers of kernel-hand.toml in wall time,
//! and writes their sensors' voltages into the emulated ADCs (the MCP3208's through spi-adc-sim, the
//! ADS1115's into i2c-stub). Prints the fingers' true angles (deg) every 20 ms as
//! `angles t_s a0 a1 a2 step_ms`, with its longest integration step since the last line, until
//! killed.

use std::io::Write;
use std::time::{Duration, Instant};

use softfinger::config::Config;
use softfinger::interface::{CycleTime, PressureInputs, ValveBank, ValveCommand};
use softfinger::sim::plant::PlantTime;
use softfinger_tests::kernel::devices::{I2cStub, SimLine, SpiAdcSim, ads1115_register, mcp_code, sim_lines};
use softfinger_tests::kernel::{KERNEL_HAND, adc_volts};

/// (K1, K2) as driven: the two lines are two sysfs reads, and the daemon may switch both with one
/// ioctl in between (or, preempted by its real-time loop, twice). A pair equal to `previous` is taken
/// as read (at worst a switch is seen one read later); a new pair is taken when K1 reads the same
/// before and after K2. Both open in every read for over a millisecond is an interlock failure.
fn valve_pair(k1: &SimLine, k2: &SimLine, previous: (u8, u8)) -> (u8, u8) {
    if (k1.value(), k2.value()) == previous {
        return previous;
    }
    for _ in 0..20 {
        let (before, k2_value, after) = (k1.value(), k2.value(), k1.value());
        if before == after && (before, k2_value) != (1, 1) {
            return (before, k2_value);
        }
        std::thread::sleep(Duration::from_micros(50));
    }
    (1, 1)
}

fn main() {
    // Physics must not wait for the daemon: above its loop's priority, the plant sees every
    // valve pulse; it has CPU 1 of the guest's two, the daemon's loop CPU 0 (kernel-hand.toml).
    let settings = softfinger::rt::thread::RealTimeSettings { priority: 85, cpu: Some(1), lock_memory: true };
    assert!(softfinger::rt::thread::make_real_time(&settings).real_time(), "the plant needs SCHED_FIFO");
    let config = Config::parse(KERNEL_HAND, "kernel-hand.toml").unwrap();
    // In wall time: the plant runs beside the daemon, as a finger does.
    let mut hand = config.sim_hand_in(7, PlantTime::Wall);
    let lines = sim_lines(6);
    let mut mcp = SpiAdcSim::open();
    let mut ads = I2cStub::open();
    let mut sensed = [0.0; 3];
    let started = Instant::now();
    let mut last = started;
    let mut printed = started;
    let mut out = std::io::stdout().lock();
    let mut pairs = [(0u8, 1u8); 3];
    let mut longest_step = Duration::ZERO;
    loop {
        let mut commands = [ValveCommand::Vent; 3];
        for (f, command) in commands.iter_mut().enumerate() {
            pairs[f] = valve_pair(&lines[2 * f], &lines[2 * f + 1], pairs[f]);
            *command = match pairs[f] {
                (1, 0) => ValveCommand::Fill,
                (0, 1) => ValveCommand::Vent,
                (0, 0) => ValveCommand::Hold,
                both => panic!("finger {f}: K1 and K2 both open {both:?}"),
            };
        }
        hand.write(&commands).unwrap();
        let now = Instant::now();
        hand.read(&CycleTime { now_ns: 0, elapsed_s: (now - last).as_secs_f64() }, &mut sensed).unwrap();
        longest_step = longest_step.max(now - last);
        last = now;
        mcp.set_codes(&[mcp_code(adc_volts(sensed[0])), mcp_code(adc_volts(sensed[1]))]);
        ads.set_register(0, ads1115_register(adc_volts(sensed[2])));
        if now - printed >= Duration::from_millis(20) {
            printed = now;
            let a: Vec<f64> = (0..3).map(|f| hand.finger(f).angle().to_degrees()).collect();
            let t_s = (now - started).as_secs_f64();
            let step_ms = longest_step.as_secs_f64() * 1e3;
            writeln!(out, "angles {t_s:.4} {:.5} {:.5} {:.5} {step_ms:.3}", a[0], a[1], a[2]).unwrap();
            out.flush().unwrap();
            longest_step = Duration::ZERO;
        }
        std::thread::sleep(Duration::from_micros(100));
    }
}
