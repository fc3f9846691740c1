//! The hand loop allocates nothing once it runs: a counting global allocator watches this thread
//! while the loop cycles with setpoints changing, late wake-ups and telemetry being drained.

use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::rt::hand_loop::{FingerCommand, HandLoop, LoopFinger, SafeAction, Target};
use softfinger_shared::LoopTiming;

#[path = "support/counting_allocator.rs"]
mod counting_allocator;

use counting_allocator::allocations;

#[test]
fn the_hand_loop_does_not_allocate_after_start() {
    let config = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
    let period_ns = (config.period_s() * 1e9) as u64;
    let controllers: Vec<_> = config
        .fingers
        .iter()
        .map(|f| LoopFinger {
            controller: f.controller(config.period_s(), ControllerKind::AsmcEso, 380.0),
            safe_action: SafeAction::Vent,
            latch_diagnosis: true,
        })
        .collect();
    let (mut hand, mut ports) = HandLoop::new(controllers, config.sim_hand(0), 1, 64);
    for k in 0..100 {
        hand.cycle(k * period_ns, config.period_s(), LoopTiming::default());
    }

    let before = allocations();
    let mut drained = 0u64;
    let mut now_ns = 99 * period_ns;
    for k in 100..20_100u64 {
        // Every 97th cycle wakes 30 periods late.
        let periods = if k % 97 == 0 { 31 } else { 1 };
        now_ns += periods * period_ns;
        if k % 1000 == 0 {
            let angle = (10.0 + (k / 1000 % 5) as f64 * 10.0).to_radians();
            for (i, input) in ports.commands.iter_mut().enumerate() {
                let lease = if i == 0 { now_ns + 500 * period_ns } else { 0 };
                input.write(FingerCommand {
                    target: Target::Angle(angle),
                    lease_until_ns: lease,
                    clear_faults: 0,
                    stamp_ns: now_ns,
                });
            }
        }
        hand.cycle(now_ns, periods as f64 * config.period_s(), LoopTiming::default());
        if k % 7 == 0 {
            while ports.telemetry.pop().is_some() {
                drained += 1;
            }
        }
    }
    let during = allocations() - before;
    assert!(drained > 10_000, "telemetry flowed ({drained} samples)");
    assert!(hand.dropped() > 0 || drained >= 19_000, "the queue either drained or dropped");
    assert_eq!(during, 0, "the loop allocated {during} times in 20 000 cycles");
}
