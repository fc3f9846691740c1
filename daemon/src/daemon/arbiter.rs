//! Setpoint arbitration, per finger: validation, replay protection, priority and leases. It runs on
//! the comms thread (it may allocate); what it decides reaches the loop as a `FingerCommand`.
//!
//! A command's client is the port it came through (`ClientPort`), not the `client_id` it carries:
//! ownership, releases and sequence numbers belong to the port, which no other process can speak
//! through; the `client_id` is the client's own label, echoed in its replies and published as the
//! owner in the status.
//!
//! Rules: a setpoint for an unknown finger, of another protocol version or kind, not a finite
//! number, outside the finger's limits, not newer than its client's last (sequence), or stamped more
//! than `MAX_AGE_NS` away from now, is refused with a reason. A setpoint of lower priority than the
//! finger's current owner is refused while that owner's lease runs (or forever, without a lease);
//! equal or higher priority takes the finger over. A lease that runs out, or a release by the owner,
//! frees the finger to its safe action (vent by default). A pressure setpoint is judged like an
//! angle, against the finger's pressure limit. A command made for another epoch of the daemon (a
//! client of a daemon that restarted) is refused whatever its kind; one of `UNBOUND_EPOCH` is for
//! this run, unless it carries a lease. Vent and clear-fault pass the version, epoch, finger,
//! sequence and timestamp checks, and no others; a vent of `FingerName::ALL` vents every finger.

use std::collections::HashMap;

use softfinger_shared::{FingerName, PROTOCOL_VERSION, Setpoint, UNBOUND_EPOCH, refusal, setpoint_kind};

use crate::rt::hand_loop::{FingerCommand, Target};

/// How far a setpoint's timestamp may be from the daemon's clock, ns.
pub const MAX_AGE_NS: u64 = 1_000_000_000;

/// A finger as the arbiter knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerLimits {
    pub name: String,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub max_pressure_kpa: f64,
}

/// The client port a command came through: iceoryx2 binds it to the connection the request
/// arrived on, and the kernel a gate connection to its socket, so a process can speak only as
/// itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ClientPort {
    /// An iceoryx2 request-response client port, by its id.
    Ipc(u128),
    /// A connection to the gate (`softfinger_shared::gate`), by the gate's count.
    Gate(u64),
}

/// The client holding a finger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Owner {
    /// The port its command came through: the owner's identity.
    pub port: ClientPort,
    /// The client's label (`Setpoint::client_id`), for the status and the log.
    pub client_id: u64,
    /// The client's timestamp of its setpoint, ns.
    pub stamp_ns: u64,
    pub priority: u8,
    /// 0: no lease.
    pub lease_until_ns: u64,
    /// What the owner asked for: an angle or a pressure.
    pub target: Target,
}

/// The outcome of one setpoint.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Accepted,
    Refused { code: u8, reason: String },
}

#[derive(Debug, Clone)]
struct FingerState {
    limits: FingerLimits,
    owner: Option<Owner>,
    /// The lease that ended and vented the finger (0: none), kept in the vent command so that the
    /// loop keeps reporting why the finger is vented until a client commands it again.
    lapsed_lease_ns: u64,
    /// Vented on request (or never commanded): vent, rather than the finger's safe action.
    vented: bool,
    clear_faults: u64,
    accepted: u64,
    refused: u64,
}

impl FingerState {
    fn command(&self) -> FingerCommand {
        match self.owner {
            Some(o) => FingerCommand {
                target: o.target,
                lease_until_ns: o.lease_until_ns,
                clear_faults: self.clear_faults,
                stamp_ns: o.stamp_ns,
            },
            None => FingerCommand {
                target: if self.vented { Target::Vent } else { Target::SafeAction },
                lease_until_ns: self.lapsed_lease_ns,
                clear_faults: self.clear_faults,
                stamp_ns: 0,
            },
        }
    }
}

/// The arbitration of a hand.
#[derive(Debug, Clone)]
pub struct Arbiter {
    fingers: Vec<FingerState>,
    /// The last accepted sequence of each client port still connected (`forget_ports`).
    last_sequence: HashMap<ClientPort, u64>,
    epoch: u32,
}

/// A finger's counters and owner, for the status.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerReport {
    pub owner: Option<Owner>,
    pub accepted: u64,
    pub refused: u64,
}

impl Arbiter {
    /// The arbitration of `fingers` for the daemon's run `epoch`.
    pub fn new(fingers: Vec<FingerLimits>, epoch: u32) -> Self {
        let fingers = fingers
            .into_iter()
            .map(|limits| FingerState {
                limits,
                owner: None,
                lapsed_lease_ns: 0,
                vented: true,
                clear_faults: 0,
                accepted: 0,
                refused: 0,
            })
            .collect();
        Self { fingers, last_sequence: HashMap::new(), epoch }
    }

    /// The daemon's run this arbiter judges for.
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// Judges a setpoint received at `now_ns`; on acceptance also returns the index and the new
    /// command of each finger it changed (one, or every finger for a vent of them all).
    pub fn submit(
        &mut self,
        setpoint: &Setpoint,
        port: ClientPort,
        now_ns: u64,
    ) -> (Verdict, Vec<(usize, FingerCommand)>) {
        if setpoint.finger == FingerName::ALL {
            return self.vent_all(setpoint, port, now_ns);
        }
        let index = self.fingers.iter().position(|f| f.limits.name == setpoint.finger.as_str());
        let verdict = self.judge(setpoint, port, index, now_ns);
        let Some(index) = index else { return (verdict, Vec::new()) };
        let finger = &mut self.fingers[index];
        match verdict {
            Verdict::Refused { .. } => {
                finger.refused += 1;
                (verdict, Vec::new())
            }
            Verdict::Accepted => {
                finger.accepted += 1;
                self.last_sequence.insert(port, setpoint.sequence);
                if setpoint.kind != setpoint_kind::CLEAR_FAULT {
                    finger.lapsed_lease_ns = 0;
                }
                let lease_until_ns =
                    if setpoint.lease_ms == 0 { 0 } else { now_ns + u64::from(setpoint.lease_ms) * 1_000_000 };
                let owner = |target| Owner {
                    port,
                    client_id: setpoint.client_id,
                    stamp_ns: setpoint.timestamp_ns,
                    priority: setpoint.priority,
                    lease_until_ns,
                    target,
                };
                match setpoint.kind {
                    setpoint_kind::ANGLE => finger.owner = Some(owner(Target::Angle(setpoint.angle_deg.to_radians()))),
                    setpoint_kind::PRESSURE => {
                        finger.owner = Some(owner(Target::Pressure(crate::units::kpa_to_pa(setpoint.pressure_kpa))));
                    }
                    setpoint_kind::VENT => {
                        finger.owner = None;
                        finger.vented = true;
                    }
                    setpoint_kind::RELEASE => {
                        if finger.owner.is_some_and(|o| o.port == port) {
                            finger.owner = None;
                            finger.vented = false;
                        }
                    }
                    _ => finger.clear_faults += 1,
                }
                (verdict, vec![(index, finger.command())])
            }
        }
    }

    /// A command for every finger: a vent, judged as a vent of the first finger (a vent's checks
    /// name no finger), and counted as accepted by each.
    fn vent_all(
        &mut self,
        setpoint: &Setpoint,
        port: ClientPort,
        now_ns: u64,
    ) -> (Verdict, Vec<(usize, FingerCommand)>) {
        if setpoint.kind != setpoint_kind::VENT {
            let reason = "\"*\" (every finger) names the fingers of a vent only".to_owned();
            return (Verdict::Refused { code: refusal::UNKNOWN_FINGER, reason }, Vec::new());
        }
        let verdict = self.judge(setpoint, port, Some(0), now_ns);
        if verdict != Verdict::Accepted {
            return (verdict, Vec::new());
        }
        self.last_sequence.insert(port, setpoint.sequence);
        let commands = self
            .fingers
            .iter_mut()
            .enumerate()
            .map(|(index, finger)| {
                finger.accepted += 1;
                finger.lapsed_lease_ns = 0;
                finger.owner = None;
                finger.vented = true;
                (index, finger.command())
            })
            .collect();
        (verdict, commands)
    }

    fn judge(&self, s: &Setpoint, port: ClientPort, index: Option<usize>, now_ns: u64) -> Verdict {
        let refuse = |code, reason: String| Verdict::Refused { code, reason };
        if s.version != PROTOCOL_VERSION {
            return refuse(
                refusal::WRONG_VERSION,
                format!("protocol version {} (the daemon speaks {PROTOCOL_VERSION})", s.version),
            );
        }
        if s.epoch == UNBOUND_EPOCH && s.lease_ms != 0 {
            return refuse(
                refusal::UNBOUND_LEASE,
                "epoch 0 (any run) may not carry a lease: send the epoch of the status you watch".to_owned(),
            );
        }
        if s.epoch != self.epoch && s.epoch != UNBOUND_EPOCH {
            return refuse(
                refusal::DAEMON_RESTARTED,
                format!(
                    "daemon restarted: made for epoch {:#x}, this run is {:#x}; connect again",
                    s.epoch, self.epoch
                ),
            );
        }
        let Some(index) = index else {
            let names: Vec<&str> = self.fingers.iter().map(|f| f.limits.name.as_str()).collect();
            return refuse(
                refusal::UNKNOWN_FINGER,
                format!("no finger {:?}; the hand has {names:?}", s.finger.as_str()),
            );
        };
        let finger = &self.fingers[index];
        if !matches!(
            s.kind,
            setpoint_kind::ANGLE
                | setpoint_kind::PRESSURE
                | setpoint_kind::VENT
                | setpoint_kind::RELEASE
                | setpoint_kind::CLEAR_FAULT
        ) {
            return refuse(refusal::UNKNOWN_KIND, format!("unknown setpoint kind {}", s.kind));
        }
        if let Some(&last) = self.last_sequence.get(&port)
            && s.sequence <= last
        {
            return refuse(
                refusal::STALE_SEQUENCE,
                format!("sequence {} is not after this client's last, {last}", s.sequence),
            );
        }
        if now_ns.abs_diff(s.timestamp_ns) > MAX_AGE_NS {
            return refuse(
                refusal::STALE_TIMESTAMP,
                format!("timestamp {} ns is over 1 s from the daemon's clock", s.timestamp_ns),
            );
        }
        let l = &finger.limits;
        let (value, unit, low, high) = match s.kind {
            setpoint_kind::ANGLE => (s.angle_deg, "deg", l.min_angle_deg, l.max_angle_deg),
            setpoint_kind::PRESSURE => (s.pressure_kpa, "kPa", 0.0, l.max_pressure_kpa),
            _ => return Verdict::Accepted,
        };
        if !value.is_finite() {
            let what = if s.kind == setpoint_kind::ANGLE { "angle" } else { "pressure" };
            return refuse(refusal::NOT_A_NUMBER, format!("{what} {value} is not a finite number"));
        }
        if value < low || value > high {
            return refuse(
                refusal::OUT_OF_LIMITS,
                format!("{value} {unit} is outside {}'s limits [{low}, {high}] {unit}", l.name),
            );
        }
        if let Some(owner) = finger.owner
            && owner.port != port
            && s.priority < owner.priority
            && (owner.lease_until_ns == 0 || now_ns < owner.lease_until_ns)
        {
            return refuse(
                refusal::LOWER_PRIORITY,
                format!(
                    "{} is held by client {:#x} at priority {} (this setpoint: {})",
                    l.name, owner.client_id, owner.priority, s.priority
                ),
            );
        }
        Verdict::Accepted
    }

    /// Frees the fingers whose owner's lease ended by `now_ns`; returns the commands that changed.
    pub fn expire(&mut self, now_ns: u64) -> impl Iterator<Item = (usize, FingerCommand)> + '_ {
        self.fingers.iter_mut().enumerate().filter_map(move |(i, f)| {
            let lapsed = f.owner.filter(|o| o.lease_until_ns != 0 && now_ns >= o.lease_until_ns)?;
            f.owner = None;
            f.vented = false;
            f.lapsed_lease_ns = lapsed.lease_until_ns;
            Some((i, f.command()))
        })
    }

    /// Forgets the sequence numbers of the client ports that are no longer connected: the state
    /// kept stays as large as the clients there are.
    pub fn forget_ports(&mut self, connected: impl Fn(ClientPort) -> bool) {
        self.last_sequence.retain(|port, _| connected(*port));
    }

    /// How many client ports' sequence numbers are kept.
    #[cfg(test)]
    fn ports_remembered(&self) -> usize {
        self.last_sequence.len()
    }

    /// A finger's owner and counters.
    pub fn report(&self, index: usize) -> FingerReport {
        let f = &self.fingers[index];
        FingerReport { owner: f.owner, accepted: f.accepted, refused: f.refused }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use softfinger_shared::FingerName;

    const NOW: u64 = 10_000_000_000;
    const EPOCH: u32 = 0x5eed_0001;

    fn arbiter() -> Arbiter {
        let limits = |name: &str| FingerLimits {
            name: name.into(),
            min_angle_deg: 0.0,
            max_angle_deg: 90.0,
            max_pressure_kpa: 300.0,
        };
        Arbiter::new(vec![limits("index"), limits("thumb")], EPOCH)
    }

    fn setpoint(client_id: u64, sequence: u64, angle_deg: f64) -> Setpoint {
        Setpoint {
            version: PROTOCOL_VERSION,
            kind: setpoint_kind::ANGLE,
            priority: 1,
            lease_ms: 0,
            finger: FingerName::new("index").unwrap(),
            client_id,
            sequence,
            timestamp_ns: NOW,
            angle_deg,
            pressure_kpa: 0.0,
            epoch: EPOCH,
            _reserved: 0,
        }
    }

    /// A setpoint judged as if each client id spoke through a port of its own.
    fn judged(a: &mut Arbiter, s: &Setpoint, now_ns: u64) -> (Verdict, Vec<(usize, FingerCommand)>) {
        a.submit(s, ClientPort::Ipc(u128::from(s.client_id)), now_ns)
    }

    fn code(verdict: &Verdict) -> u8 {
        match verdict {
            Verdict::Accepted => refusal::NONE,
            Verdict::Refused { code, .. } => *code,
        }
    }

    #[test]
    fn accepts_a_valid_setpoint_and_commands_the_finger() {
        let mut a = arbiter();
        let (verdict, commands) = judged(&mut a, &setpoint(7, 1, 30.0), NOW);
        assert_eq!(verdict, Verdict::Accepted);
        let [(index, command)] = commands[..] else { panic!("one finger commanded: {commands:?}") };
        assert_eq!(index, 0);
        assert_eq!(command.target, Target::Angle(30f64.to_radians()));
        assert_eq!(a.report(0).accepted, 1);
    }

    #[test]
    fn refuses_every_kind_of_bad_setpoint_with_its_reason() {
        let mut a = arbiter();
        let cases = [
            (Setpoint { finger: FingerName::new("pinky").unwrap(), ..setpoint(1, 1, 10.0) }, refusal::UNKNOWN_FINGER),
            (setpoint(1, 2, f64::NAN), refusal::NOT_A_NUMBER),
            (setpoint(1, 3, f64::INFINITY), refusal::NOT_A_NUMBER),
            (setpoint(1, 4, -1.0), refusal::OUT_OF_LIMITS),
            (setpoint(1, 5, 90.5), refusal::OUT_OF_LIMITS),
            (Setpoint { version: 9, ..setpoint(1, 6, 10.0) }, refusal::WRONG_VERSION),
            (Setpoint { epoch: EPOCH + 1, ..setpoint(1, 6, 10.0) }, refusal::DAEMON_RESTARTED),
            (Setpoint { epoch: UNBOUND_EPOCH, lease_ms: 100, ..setpoint(1, 6, 10.0) }, refusal::UNBOUND_LEASE),
            (Setpoint { finger: FingerName::ALL, ..setpoint(1, 6, 10.0) }, refusal::UNKNOWN_FINGER),
            (Setpoint { kind: 42, ..setpoint(1, 7, 10.0) }, refusal::UNKNOWN_KIND),
            (Setpoint { timestamp_ns: NOW - 2 * MAX_AGE_NS, ..setpoint(1, 8, 10.0) }, refusal::STALE_TIMESTAMP),
        ];
        for (s, expected) in cases {
            let (verdict, commands) = judged(&mut a, &s, NOW);
            assert_eq!(code(&verdict), expected, "{s:?}: {verdict:?}");
            assert!(commands.is_empty());
        }
        assert_eq!(judged(&mut a, &setpoint(1, 10, 10.0), NOW).0, Verdict::Accepted);
        assert_eq!(code(&judged(&mut a, &setpoint(1, 10, 20.0), NOW).0), refusal::STALE_SEQUENCE, "a replay");
        assert_eq!(code(&judged(&mut a, &setpoint(1, 9, 20.0), NOW).0), refusal::STALE_SEQUENCE, "an older one");
        assert_eq!(a.report(0).refused, 11);
    }

    #[test]
    fn a_pressure_setpoint_is_judged_against_the_pressure_limit() {
        let mut a = arbiter();
        let pressure =
            |sequence, kpa| Setpoint { kind: setpoint_kind::PRESSURE, pressure_kpa: kpa, ..setpoint(1, sequence, 0.0) };
        let (verdict, command) = judged(&mut a, &pressure(1, 120.0), NOW);
        assert_eq!(verdict, Verdict::Accepted);
        assert_eq!(command[0].1.target, Target::Pressure(120e3));
        assert_eq!(code(&judged(&mut a, &pressure(2, 300.5), NOW).0), refusal::OUT_OF_LIMITS);
        assert_eq!(code(&judged(&mut a, &pressure(3, -1.0), NOW).0), refusal::OUT_OF_LIMITS);
        assert_eq!(code(&judged(&mut a, &pressure(4, f64::NAN), NOW).0), refusal::NOT_A_NUMBER);
        assert_eq!(a.report(0).owner.unwrap().target, Target::Pressure(120e3), "refusals change nothing");
    }

    #[test]
    fn a_higher_priority_wins_and_a_lower_one_waits_for_the_lease() {
        let mut a = arbiter();
        let high = Setpoint { priority: 5, lease_ms: 250, ..setpoint(1, 1, 40.0) };
        assert_eq!(judged(&mut a, &high, NOW).0, Verdict::Accepted);
        let low = Setpoint { priority: 2, ..setpoint(2, 1, 10.0) };
        assert_eq!(code(&judged(&mut a, &low, NOW + 1_000).0), refusal::LOWER_PRIORITY);
        let lapsed: Vec<_> = a.expire(NOW + 250_000_000).collect();
        let safe =
            FingerCommand { target: Target::SafeAction, lease_until_ns: NOW + 250_000_000, ..FingerCommand::VENT };
        assert_eq!(lapsed, [(0, safe)], "the lease ran out: the finger is freed to its safe action, saying why");
        assert!(a.expire(NOW + 300_000_000).next().is_none(), "once");
        assert_eq!(judged(&mut a, &Setpoint { sequence: 2, ..low }, NOW + 250_000_001).0, Verdict::Accepted);
        let higher = Setpoint { priority: 9, ..setpoint(3, 1, 60.0) };
        assert_eq!(judged(&mut a, &higher, NOW + 300_000_000).0, Verdict::Accepted, "a higher priority takes over");
        assert_eq!(a.report(0).owner.unwrap().client_id, 3);
    }

    #[test]
    fn vent_release_and_clear_fault() {
        let mut a = arbiter();
        judged(&mut a, &setpoint(1, 1, 40.0), NOW);
        let release_by_other = Setpoint { kind: setpoint_kind::RELEASE, ..setpoint(2, 1, 0.0) };
        judged(&mut a, &release_by_other, NOW);
        assert!(a.report(0).owner.is_some(), "only the owner releases");
        let (_, command) = judged(&mut a, &Setpoint { kind: setpoint_kind::CLEAR_FAULT, ..setpoint(2, 2, 0.0) }, NOW);
        assert_eq!(command[0].1.clear_faults, 1);
        let (_, command) =
            judged(&mut a, &Setpoint { kind: setpoint_kind::VENT, priority: 0, ..setpoint(2, 3, 0.0) }, NOW);
        assert_eq!(command[0].1.target, Target::Vent, "anyone may vent");
        assert!(a.report(0).owner.is_none());
    }

    #[test]
    fn a_command_of_no_epoch_is_for_this_run_and_a_vent_of_all_vents_every_finger() {
        let mut a = arbiter();
        let unbound = Setpoint { epoch: UNBOUND_EPOCH, ..setpoint(1, 1, 40.0) };
        assert_eq!(judged(&mut a, &unbound, NOW).0, Verdict::Accepted, "a one-shot command of no epoch");
        let held = Setpoint { finger: FingerName::new("thumb").unwrap(), lease_ms: 200, ..setpoint(2, 1, 20.0) };
        assert_eq!(judged(&mut a, &held, NOW).0, Verdict::Accepted);
        let all = Setpoint {
            kind: setpoint_kind::VENT,
            finger: FingerName::ALL,
            epoch: UNBOUND_EPOCH,
            ..setpoint(3, 1, 0.0)
        };
        let (verdict, commands) = judged(&mut a, &all, NOW);
        assert_eq!(verdict, Verdict::Accepted);
        assert_eq!(
            commands.iter().map(|c| (c.0, c.1.target)).collect::<Vec<_>>(),
            [(0, Target::Vent), (1, Target::Vent)]
        );
        assert!(a.report(0).owner.is_none() && a.report(1).owner.is_none(), "every owner gone, leased or not");
        assert_eq!(code(&judged(&mut a, &all, NOW).0), refusal::STALE_SEQUENCE, "judged once, as any command");
    }

    #[test]
    fn a_command_speaks_for_its_port_whatever_client_id_it_claims() {
        let mut a = arbiter();
        let (owner, forger) = (ClientPort::Ipc(0xa), ClientPort::Ipc(0xb));
        let held = Setpoint { priority: 200, ..setpoint(7, 1, 40.0) };
        assert_eq!(a.submit(&held, owner, NOW).0, Verdict::Accepted);
        // Another process claims the owner's client id, with the last sequences there are.
        let release = Setpoint { kind: setpoint_kind::RELEASE, priority: 200, ..setpoint(7, u64::MAX - 1, 0.0) };
        assert_eq!(a.submit(&release, forger, NOW).0, Verdict::Accepted, "a release from anyone is accepted");
        assert!(a.report(0).owner.is_some_and(|o| o.port == owner), "and frees only the sender's own finger");
        let take = Setpoint { priority: 100, ..setpoint(7, u64::MAX, 10.0) };
        assert_eq!(code(&a.submit(&take, forger, NOW).0), refusal::LOWER_PRIORITY, "the claimed id is no owner");
        assert_eq!(a.submit(&setpoint(7, 2, 45.0), owner, NOW).0, Verdict::Accepted, "the owner is not locked out");
        assert_eq!(a.ports_remembered(), 2);
        a.forget_ports(|port| port == owner);
        assert_eq!(a.ports_remembered(), 1, "the forger's port closed: its sequence is forgotten");
    }
}
