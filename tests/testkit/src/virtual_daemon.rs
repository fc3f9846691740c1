//! `fingerd run`'s core in-process on a virtual clock: the hand loop on the simulated plant, the
//! daemon's core (arbiter, leases, telemetry, status) ticked every millisecond of virtual time as
//! the comms thread ticks it, and clients that stamp their commands with that clock. It runs as fast
//! as the CPU allows and gives the same figures bit for bit on every run and architecture: the
//! place for every assertion of precision (angles, pressures, settling, leases, diagnosis timing).

use softfinger::config::Config;
use softfinger::daemon::arbiter::ClientPort;
use softfinger::daemon::core::{Core, Outbox};
use softfinger::daemon::housekeeping::Report;
use softfinger::daemon::run;
use softfinger::rt::hand_loop::HandLoop;
use softfinger::rt::thread::LoopStats;
use softfinger::sim::plant::{PlantEvent, PlantTime, SimHand};
use softfinger_shared::{
    FingerName, LoopTiming, PROTOCOL_VERSION, Setpoint, SetpointReply, Status, Telemetry, setpoint_kind,
};

/// The comms thread's tick, ns (`comms::TICK`).
const TICK_NS: u64 = softfinger::daemon::comms::TICK.as_nanos() as u64;

/// What the core published: the telemetry of the last cycle's ticks, the latest sample, every
/// event and every report.
#[derive(Default)]
struct Collected {
    fresh: Vec<Telemetry>,
    latest: Option<Telemetry>,
    events: Vec<usize>,
    reports: Vec<Report>,
}

impl Outbox for Collected {
    fn telemetry(&mut self, sample: &Telemetry) {
        self.latest = Some(*sample);
        self.fresh.push(*sample);
    }

    fn event(&mut self, id: usize) {
        self.events.push(id);
    }

    fn report(&mut self, report: Report) {
        self.reports.push(report);
    }
}

/// A daemon on a virtual clock.
pub struct VirtualDaemon {
    hand: HandLoop<SimHand>,
    core: Core,
    names: Vec<String>,
    period_ns: u64,
    now_ns: u64,
    next_tick_ns: u64,
    stats: LoopStats,
    out: Collected,
}

/// The epoch of every virtual daemon.
pub const VIRTUAL_EPOCH: u32 = 0x5f_0001;

impl VirtualDaemon {
    /// The daemon of `config` on its simulated plant (its time as `hardware.sim_time` says), with
    /// `events` (at_s, finger, event) scheduled on the plant; its clock starts at 1 s.
    pub fn new(config: &Config, events: &[(f64, usize, PlantEvent)]) -> Self {
        Self::with_plant(config, config.sim_hand(1), events)
    }

    /// The same, the plant's time passing as `time` says.
    pub fn with_plant_time(config: &Config, time: PlantTime, events: &[(f64, usize, PlantEvent)]) -> Self {
        Self::with_plant(config, config.sim_hand_in(1, time), events)
    }

    fn with_plant(config: &Config, mut plant: SimHand, events: &[(f64, usize, PlantEvent)]) -> Self {
        for &(at_s, finger, event) in events {
            plant.schedule(at_s, finger, event);
        }
        let (hand, ports) = run::hand_loop(config, plant);
        let core = run::core(config, ports, hand.heartbeat(), VIRTUAL_EPOCH, false);
        let start_ns = 1_000_000_000;
        Self {
            hand,
            core,
            names: config.fingers.iter().map(|f| f.name.clone()).collect(),
            period_ns: (config.period_s() * 1e9).round() as u64,
            now_ns: start_ns,
            next_tick_ns: start_ns,
            stats: LoopStats::default(),
            out: Collected::default(),
        }
    }

    /// The virtual clock, ns.
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The index of the finger `name`.
    pub fn finger(&self, name: &str) -> usize {
        self.names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no finger {name:?} in {:?}", self.names))
    }

    /// The command `setpoint` taken now, as the comms thread takes it: its reply.
    pub fn submit(&mut self, setpoint: &Setpoint) -> SetpointReply {
        // Each client id speaks through a port of its own, as each process does.
        self.core.command(setpoint, ClientPort::Ipc(u128::from(setpoint.client_id)), self.now_ns, &mut self.out)
    }

    /// One loop cycle `periods_late` periods after it was due (0: on time), then the comms ticks
    /// that fell due meanwhile.
    pub fn cycle_late(&mut self, periods_late: u64) {
        let elapsed_ns = (1 + periods_late) * self.period_ns;
        self.now_ns += elapsed_ns;
        let timing = self.stats.last;
        self.hand.cycle(self.now_ns, elapsed_ns as f64 * 1e-9, timing);
        self.stats.cycles += 1;
        self.stats.overruns += periods_late;
        self.stats.last = LoopTiming {
            period_ns: elapsed_ns,
            wake_latency_ns: periods_late * self.period_ns,
            execution_ns: 0,
            overruns: self.stats.overruns,
        };
        self.stats.telemetry_dropped = self.hand.dropped();
        self.out.fresh.clear();
        while self.next_tick_ns <= self.now_ns {
            self.core.tick(self.next_tick_ns, &mut self.out);
            self.next_tick_ns += TICK_NS;
        }
    }

    /// Runs for `seconds` of virtual time, handing every telemetry sample the core publishes to
    /// `each`, as a subscriber that keeps up sees them.
    pub fn run_for(&mut self, seconds: f64, mut each: impl FnMut(&Telemetry)) {
        let end_ns = self.now_ns + (seconds * 1e9).round() as u64;
        while self.now_ns < end_ns {
            self.cycle_late(0);
            self.out.fresh.iter().for_each(&mut each);
        }
    }

    /// Runs for `seconds` of virtual time.
    pub fn run(&mut self, seconds: f64) {
        self.run_for(seconds, |_| {});
    }

    /// Runs until `done` holds for a published sample, at most `max_s` of virtual time; returns
    /// the virtual time it took, s, or None.
    pub fn run_until(&mut self, max_s: f64, mut done: impl FnMut(&Telemetry) -> bool) -> Option<f64> {
        let start_ns = self.now_ns;
        let end_ns = start_ns + (max_s * 1e9).round() as u64;
        while self.now_ns < end_ns {
            self.cycle_late(0);
            if self.out.fresh.iter().any(&mut done) {
                return Some((self.now_ns - start_ns) as f64 * 1e-9);
            }
        }
        None
    }

    /// The latest telemetry sample published.
    pub fn latest(&self) -> Telemetry {
        self.out.latest.expect("the daemon has published telemetry")
    }

    /// A finger's true angle now, deg.
    pub fn true_angle_deg(&self, finger: usize) -> f64 {
        self.hand.backend().finger(finger).angle().to_degrees()
    }

    /// A finger's true chamber pressure now, kPa.
    pub fn true_pressure_kpa(&self, finger: usize) -> f64 {
        self.hand.backend().finger(finger).pressure_pa() * 1e-3
    }

    /// The status the comms thread would publish now.
    pub fn status(&self) -> Status {
        self.core.status(self.now_ns, &self.stats)
    }

    /// Every event raised so far, in order.
    pub fn events(&self) -> &[usize] {
        &self.out.events
    }

    /// What the daemon would have logged so far.
    pub fn reports(&self) -> &[Report] {
        &self.out.reports
    }

    /// Every finger's mode, faults and angles, for a failure's message.
    pub fn describe(&self) -> String {
        let Some(sample) = self.out.latest else { return "no telemetry yet".into() };
        crate::describe_fingers(&sample, &self.names)
    }
}

/// A client of a virtual daemon: its id and sequence; its commands are stamped with the daemon's
/// clock and made for its epoch.
pub struct VirtualClient {
    client_id: u64,
    sequence: u64,
}

impl VirtualClient {
    pub fn new(client_id: u64) -> Self {
        Self { client_id, sequence: 0 }
    }

    /// A command of `kind` (`setpoint_kind`) for `finger`: `value` is the angle, deg, or the
    /// pressure, kPa.
    pub fn setpoint(
        &mut self,
        daemon: &VirtualDaemon,
        finger: &str,
        kind: u8,
        value: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Setpoint {
        self.sequence += 1;
        let (angle_deg, pressure_kpa) = if kind == setpoint_kind::PRESSURE { (0.0, value) } else { (value, 0.0) };
        Setpoint {
            version: PROTOCOL_VERSION,
            kind,
            priority,
            lease_ms,
            finger: FingerName::new(finger).expect("a finger name of at most 16 bytes"),
            client_id: self.client_id,
            sequence: self.sequence,
            timestamp_ns: daemon.now_ns(),
            angle_deg,
            pressure_kpa,
            epoch: VIRTUAL_EPOCH,
            _reserved: 0,
        }
    }

    /// Sends a command to `daemon` now: Ok, or the refusal's (code, reason).
    pub fn command(
        &mut self,
        daemon: &mut VirtualDaemon,
        finger: &str,
        kind: u8,
        value: f64,
        priority: u8,
        lease_ms: u32,
    ) -> Result<(), (u8, String)> {
        let setpoint = self.setpoint(daemon, finger, kind, value, priority, lease_ms);
        let reply = daemon.submit(&setpoint);
        assert_eq!((reply.client_id, reply.sequence, reply.epoch), (self.client_id, self.sequence, VIRTUAL_EPOCH));
        if reply.accepted == 1 { Ok(()) } else { Err((reply.reason_code, reply.reason_text().to_owned())) }
    }

    /// An angle setpoint, which must be accepted.
    pub fn set_angle(&mut self, daemon: &mut VirtualDaemon, finger: &str, angle_deg: f64, priority: u8, lease_ms: u32) {
        if let Err((code, reason)) = self.command(daemon, finger, setpoint_kind::ANGLE, angle_deg, priority, lease_ms) {
            panic!("{finger} to {angle_deg}° refused ({code}): {reason}");
        }
    }
}
