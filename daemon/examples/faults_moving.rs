//! Prints how the diagnosis finds faults while the finger moves: each fault of the simulated plant
//! (a valve stuck open or closed, the supply lost, a leak of 0.12 or 0.25 of K1's C) starting while
//! the default controller holds 40°, rises from 10 to 60°, falls from 60 to 10° or follows the
//! paper's sine, two noise seeds each. A valve fault is timed from when it could first show: its
//! start, or the first command after it that opens (stuck closed) or closes (stuck open) that
//! valve. Each row: when the right finding came, and the findings before it. Simulated time.
//!
//! `cargo run --release -p softfinger-daemon --example faults_moving`

use softfinger::config::{Config, ControllerKind, SIM_CONFIG};
use softfinger::sim::runner::{self, Row, Setup};
use softfinger::sim::scenario::{FaultEvent, FaultKind, LeakEvent, Scenario, SetpointEvent, SineWindow};
use softfinger_shared::fault;

/// Where the finger is when the fault starts, and when that is, s.
const MOTIONS: [(&str, f64); 4] = [("holding", 1.0), ("rising", 1.05), ("falling", 1.05), ("sine", 1.3)];

fn scenario(motion: &str) -> Scenario {
    let steps = |list: &[(f64, f64)]| list.iter().map(|&(at_s, angle_deg)| SetpointEvent { at_s, angle_deg }).collect();
    let (setpoints, sines) = match motion {
        "holding" => (steps(&[(0.0, 40.0)]), vec![]),
        "rising" => (steps(&[(0.0, 10.0), (1.0, 60.0)]), vec![]),
        "falling" => (steps(&[(0.0, 60.0), (1.0, 10.0)]), vec![]),
        _ => (vec![], vec![SineWindow { from_s: 0.0, to_s: 3.0, bias_deg: 30.0, amp_deg: 20.0, freq_hz: 0.625 }]),
    };
    Scenario {
        name: Some(motion.into()),
        duration_s: 3.0,
        supply_kpa: None,
        setpoints,
        sines,
        leaks: vec![],
        faults: vec![],
    }
}

/// The fault, the bits that name it, and the valve whose commands show it (K1 0, K2 1) with
/// whether it shows on an opening (stuck closed) or a closing (stuck open).
struct Case {
    name: &'static str,
    kind: Option<FaultKind>,
    leak: Option<f64>,
    right: u32,
    shown_by: Option<(usize, bool)>,
}

const CASES: [Case; 7] = [
    Case {
        name: "K1 stuck closed",
        kind: Some(FaultKind::K1StuckClosed),
        leak: None,
        right: fault::K1_NO_FLOW | fault::FILL_UNSEEN,
        shown_by: Some((0, true)),
    },
    Case {
        name: "K1 stuck open",
        kind: Some(FaultKind::K1StuckOpen),
        leak: None,
        right: fault::K1_STUCK_OPEN,
        shown_by: Some((0, false)),
    },
    Case {
        name: "K2 stuck closed",
        kind: Some(FaultKind::K2StuckClosed),
        leak: None,
        right: fault::K2_NO_FLOW,
        shown_by: Some((1, true)),
    },
    Case {
        name: "K2 stuck open",
        kind: Some(FaultKind::K2StuckOpen),
        leak: None,
        right: fault::K2_STUCK_OPEN,
        shown_by: Some((1, false)),
    },
    Case {
        name: "supply lost",
        kind: Some(FaultKind::SupplyLoss),
        leak: None,
        right: fault::SUPPLY_LOST | fault::K1_NO_FLOW,
        shown_by: Some((0, true)),
    },
    Case { name: "leak 0.12", kind: None, leak: Some(0.12), right: fault::LEAK_WARNING | fault::LEAK, shown_by: None },
    Case { name: "leak 0.25", kind: None, leak: Some(0.25), right: fault::LEAK_WARNING | fault::LEAK, shown_by: None },
];

fn main() {
    let config = Config::parse(SIM_CONFIG, "config/sim.toml").expect("the shipped configuration is valid");
    let finger = &config.fingers[0];
    println!("| fault | where | seed | found after, ms | found first | leak estimate 1 s on |");
    println!("|---|---|---|---|---|---|");
    for case in &CASES {
        for (motion, at_s) in MOTIONS {
            for seed in [1, 2] {
                let mut s = scenario(motion);
                if let Some(kind) = case.kind {
                    s.faults.push(FaultEvent { at_s, kind, to_kpa: None, offset_kpa: None });
                }
                if let Some(ratio) = case.leak {
                    s.leaks.push(LeakEvent { at_s, conductance_ratio: Some(ratio), mass_flow_kg_s: None });
                }
                let setup = Setup {
                    config: &config,
                    finger,
                    law: ControllerKind::AsmcEso,
                    supply_kpa: config.supply.pressure_kpa,
                    seed,
                };
                let (rows, _) = runner::run_collect(&setup, &s);
                let after: Vec<&Row> = rows.iter().filter(|r| r.t_s >= at_s).collect();
                let valve = |r: &Row, k: usize| if k == 0 { r.k1 } else { r.k2 };
                let shows_s = match case.shown_by {
                    None => Some(at_s),
                    Some((k, on_opening)) => {
                        after.iter().find(|r| (valve(r, k) == 1) == on_opening).map(|r| r.t_s.max(at_s))
                    }
                };
                let found = after.iter().find(|r| r.faults & case.right != 0);
                let first =
                    after.iter().find(|r| r.faults != 0).map_or("nothing".to_owned(), |r| fault::describe(r.faults));
                let found_ms = match (found, shows_s) {
                    (Some(r), Some(shows)) => format!("{:.1}", (r.t_s - shows) * 1e3),
                    (Some(r), None) => {
                        format!("{:.1} (from the fault; the valve never commanded)", (r.t_s - at_s) * 1e3)
                    }
                    (None, Some(shows)) => format!("not found (shown from {:.0} ms on)", (shows - at_s) * 1e3),
                    (None, None) => "not found (the valve never commanded)".to_owned(),
                };
                let estimate = case.leak.map_or(String::new(), |truth| {
                    let later = rows.iter().find(|r| r.t_s >= at_s + 1.0).map_or(f64::NAN, |r| r.leak_ratio);
                    format!("{later:.3} ({:+.0} %)", 100.0 * (later / truth - 1.0))
                });
                println!("| {} | {motion} | {seed} | {found_ms} | {first} | {estimate} |", case.name);
            }
        }
    }
}
