//! `fingerd run`: the backend the configuration names, the loop thread, the comms thread (this
//! one) and the shutdown. SIGTERM and SIGINT raise a flag (signal-hook); the comms thread sees it within a
//! millisecond, the loop vents every finger (on hardware: for `hardware.shutdown_vent_ms`, then the
//! lines go to their shutdown values), and the daemon exits 0.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use softfinger_shared::{FingerName, FingerStatus, mode};

use crate::config::{BackendKind, Config};
use crate::daemon::arbiter::{Arbiter, FingerLimits};
use crate::daemon::comms;
use crate::daemon::core::{Core, StatusTemplate};
use crate::daemon::files;
use crate::daemon::gate::Opened;
use crate::daemon::housekeeping;
use crate::daemon::supervisor::{self, Supervisor};
use crate::hw::hardware_hand::HardwareHand;
use crate::interface::Backend;
use crate::rt::clock::{Clock, MonotonicClock};
use crate::rt::hand_loop::{HandLoop, LoopFinger, LoopPorts};
use crate::rt::stall_watch::Heartbeat;
use crate::rt::thread::{RealTimeSettings, loop_channels, make_real_time, run_loop};
use crate::rt::truth::Truth;
use crate::sim::plant::PlantEvent;

/// Why `fingerd run` could not run, or stopped badly.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("installing the handler of signal {signal}: {source}")]
    Signal { signal: i32, source: std::io::Error },
    #[error("the hardware configuration: {0}")]
    Wiring(#[from] crate::assemble::WiringError),
    #[error("the hardware backend: {0}")]
    Hardware(#[from] crate::hw::error::HwError),
    #[error(transparent)]
    Comms(#[from] comms::CommsError),
    #[error("starting the {what} thread: {source}")]
    Thread { what: &'static str, source: std::io::Error },
    #[error("the loop thread died at start")]
    LoopDiedAtStart,
    #[error("loop.require_real_time is set and real time was refused (see the warnings above)")]
    RealTimeRefused,
    #[error("the loop thread panicked")]
    LoopPanicked,
    #[error("a scenario's plant events play on the simulated plant only (hardware.backend = \"sim\")")]
    ScenarioOnHardware,
}

/// A fresh run's epoch: random (std's per-process hash keys, drawn from the OS), never 0.
fn fresh_epoch() -> u32 {
    use std::hash::{BuildHasher, RandomState};
    let drawn = RandomState::new().hash_one(std::process::id()) as u32;
    drawn.max(1)
}

fn thread(what: &'static str) -> impl FnOnce(std::io::Error) -> RunError {
    move |source| RunError::Thread { what, source }
}

/// SIGTERM and SIGINT raise a flag (signal-hook) while `run` runs; dropping this unregisters them.
struct StopSignals {
    raised: Arc<AtomicBool>,
    registered: Vec<signal_hook::SigId>,
}

impl StopSignals {
    fn register() -> Result<Self, RunError> {
        let raised = Arc::new(AtomicBool::new(false));
        let registered = [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT]
            .into_iter()
            .map(|signal| {
                signal_hook::flag::register(signal, Arc::clone(&raised))
                    .map_err(|source| RunError::Signal { signal, source })
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { raised, registered })
    }
}

impl Drop for StopSignals {
    fn drop(&mut self) {
        for id in self.registered.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

/// Runs the hand of `config` on its backend under `instance` until SIGTERM or SIGINT; on the
/// simulated plant, `plant_events` (at_s, finger, event) happen at their times since the start.
pub fn run(config: &Config, instance: &str, plant_events: &[(f64, usize, PlantEvent)]) -> Result<(), RunError> {
    let signals = StopSignals::register()?;
    let stop = &signals.raised;
    match config.hardware.backend {
        BackendKind::Sim => {
            let mut hand = config.sim_hand(1);
            for &(at_s, finger, event) in plant_events {
                hand.schedule(at_s, finger, event);
            }
            let backend = "the simulated plant";
            serve(config, instance, hand, backend, std::time::Duration::ZERO, MonotonicClock, stop)
        }
        BackendKind::Hardware if !plant_events.is_empty() => Err(RunError::ScenarioOnHardware),
        BackendKind::Hardware => {
            let backend = HardwareHand::open(&config.hand_spec()?)?;
            let vent = std::time::Duration::from_secs_f64(config.hardware.shutdown_vent_ms * 1e-3);
            serve(config, instance, backend, "the hardware backend", vent, MonotonicClock, stop)
        }
    }
}

/// The hand loop of `config` on `backend`, every finger's controller built from its configuration,
/// and the comms thread's ends of its exchange.
pub fn hand_loop<B: Backend + Truth>(config: &Config, backend: B) -> (HandLoop<B>, LoopPorts) {
    let period_s = config.period_s();
    let supply = config.supply.pressure_kpa;
    let fingers = config
        .fingers
        .iter()
        .map(|f| LoopFinger {
            controller: f.controller(period_s, f.controller.law, supply),
            safe_action: f.safe_action,
            latch_diagnosis: f.diagnosis.latch,
        })
        .collect();
    HandLoop::new(fingers, backend, u64::from(config.control_loop.telemetry_decimation), TELEMETRY_QUEUE_LEN)
}

/// Telemetry samples the loop may hold for the comms thread: 1.6 s at 5 kHz.
const TELEMETRY_QUEUE_LEN: usize = 8192;

/// The daemon's core of `config` for the loop of `loop_ports` and `heartbeat`, under `epoch`.
pub fn core(config: &Config, loop_ports: LoopPorts, heartbeat: Arc<Heartbeat>, epoch: u32, real_time: bool) -> Core {
    let supply = config.supply.pressure_kpa;
    let limits = config
        .fingers
        .iter()
        .map(|f| FingerLimits {
            name: f.name.clone(),
            min_angle_deg: f.limits.min_angle_deg,
            max_angle_deg: f.limits.max_angle_deg,
            max_pressure_kpa: f.limits.max_pressure_kpa.min(supply),
        })
        .collect();
    let template = StatusTemplate {
        config_toml: config.effective_toml(),
        rate_hz: config.control_loop.rate_hz,
        real_time,
        fingers: config
            .fingers
            .iter()
            .map(|f| FingerStatus {
                name: FingerName::new(&f.name).expect("finger names are validated with the configuration"),
                min_angle_deg: f.limits.min_angle_deg,
                max_angle_deg: f.limits.max_angle_deg,
                max_pressure_kpa: f.limits.max_pressure_kpa,
                setpoint_deg: 0.0,
                owner_client_id: 0,
                lease_left_ms: 0,
                setpoints_accepted: 0,
                setpoints_refused: 0,
                faults: 0,
                mode: mode::VENTED,
                owner_priority: 0,
                _reserved: [0; 2],
            })
            .collect(),
    };
    Core::new(Arbiter::new(limits, epoch), loop_ports, template, heartbeat)
}

/// Serves the hand on `backend` until a signal, the loop and the comms thread on `clock`; at stop,
/// vents for `shutdown_vent` before the backend is dropped.
fn serve<B: Backend + Truth + Send + 'static, C: Clock + Clone + Send + 'static>(
    config: &Config,
    instance: &str,
    backend: B,
    backend_name: &str,
    shutdown_vent: std::time::Duration,
    clock: C,
    signalled: &AtomicBool,
) -> Result<(), RunError> {
    let (hand, loop_ports) = hand_loop(config, backend);
    let (heartbeat, emergency) = (hand.heartbeat(), hand.emergency_stop());
    let ports = comms::create(instance)?;
    let (mut gate, opened) = comms::open_gate(instance)?;

    let (stop, mut stats_in, mut stats_out) = loop_channels();
    let settings =
        RealTimeSettings { priority: config.control_loop.priority, cpu: config.control_loop.cpu, lock_memory: true };
    let (report_tx, report_rx) = std::sync::mpsc::channel();
    let period_ns = (config.period_s() * 1e9).round() as u64;
    let loop_stop = Arc::clone(&stop);
    let loop_clock = clock.clone();
    let loop_thread = std::thread::Builder::new()
        .name("fingerd-loop".into())
        .spawn(move || {
            let _ = report_tx.send(make_real_time(&settings));
            let hand = run_loop(hand, &loop_clock, period_ns, &loop_stop, &mut stats_in);
            hand.into_backend().deactivate(shutdown_vent);
        })
        .map_err(thread("loop"))?;
    let report = report_rx.recv().map_err(|_| RunError::LoopDiedAtStart)?;
    for refused in [&report.fifo_refused, &report.mlock_refused, &report.affinity_refused].into_iter().flatten() {
        tracing::warn!("real time refused: {refused}");
    }
    if config.control_loop.require_real_time && !report.real_time() {
        stop.store(true, Ordering::Relaxed);
        let _ = loop_thread.join();
        return Err(RunError::RealTimeRefused);
    }

    let epoch = fresh_epoch();
    let mut core = core(config, loop_ports, Arc::clone(&heartbeat), epoch, report.real_time());
    let names: Vec<&str> = config.fingers.iter().map(|f| f.name.as_str()).collect();
    tracing::info!(
        "instance {instance:?}, epoch {epoch:#x}: {} finger(s) {names:?} at {} Hz on {backend_name}{}",
        names.len(),
        config.control_loop.rate_hz,
        if report.real_time() { ", SCHED_FIFO, memory locked" } else { "" }
    );
    log_gate(&opened);
    let (log, housekeeper) = housekeeping::spawn().map_err(thread("housekeeping"))?;
    let supervisor = Supervisor {
        heartbeat: Arc::clone(&heartbeat),
        emergency,
        stall: std::time::Duration::from_secs_f64(config.control_loop.stall_ms * 1e-3),
        stop: Arc::clone(&stop),
    }
    .spawn()
    .map_err(thread("supervisor"))?;
    if config.control_loop.comms_priority > 0 {
        // This thread serves the clients from here on; the threads it started keep the normal
        // scheduler.
        let comms = RealTimeSettings { priority: config.control_loop.comms_priority, cpu: None, lock_memory: false };
        if let Some(refused) = make_real_time(&comms).fifo_refused {
            tracing::warn!("comms thread: real time refused: {refused}");
        }
    }
    let started = clock.now_ns();
    let served = comms::serve(&ports, &mut gate, &mut core, &mut stats_out, &log, &clock, signalled);
    let gate_dropped = gate.telemetry_dropped;
    drop(gate);
    let config_of_instance = ports.config().clone();
    drop(ports);
    files::remove_node_counter(&config_of_instance);
    supervisor::notify_stopping();
    drop(log);
    let _ = housekeeper.join();
    stop.store(true, Ordering::Relaxed);
    let _ = supervisor.join();
    loop_thread.join().map_err(|_| RunError::LoopPanicked)?;
    let counters = served?;
    let stats = *stats_out.read();
    tracing::info!(
        "stopped after {:.1} s: every finger vented; {} cycles, {} overruns, max wake-up latency {} µs, {} telemetry samples dropped ({} more not sent to gate clients that read too slowly), {} hardware errors, {} send and {} receive errors",
        (clock.now_ns() - started) as f64 * 1e-9,
        stats.cycles,
        stats.overruns,
        stats.max_wake_latency_ns / 1000,
        stats.telemetry_dropped,
        gate_dropped,
        stats.hardware_errors,
        counters.send_errors,
        counters.receive_errors,
    );
    Ok(())
}

/// Says who besides this user can reach the daemon.
fn log_gate(opened: &Opened) {
    match opened {
        Opened::Off { dir, why } if dir.exists() => {
            tracing::warn!("gate off ({}: {why}): only this user's processes reach the daemon", dir.display())
        }
        Opened::Off { dir, why } => {
            tracing::info!("gate off ({}: {why}): only this user's processes reach the daemon", dir.display())
        }
        Opened::On { sockets } => {
            for (path, group) in sockets {
                match group {
                    Ok(group) => tracing::info!("gate: {} for group {group}", path.display()),
                    Err(why) => tracing::warn!("gate: {} for this user and root only: {why}", path.display()),
                }
            }
        }
    }
}
