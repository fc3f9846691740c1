//! The daemon's core, without its wire: the arbiter's verdict on each command, handed to the loop;
//! the leases that end; what the loop's state says of each finger (faults newly latched or cleared,
//! modes, setpoints: every cycle's, whatever the telemetry's decimation); the owners; the status;
//! the telemetry to publish. Every call is given its time. The comms thread drives it on iceoryx2 in wall
//! time; tests drive it in-process, beside the hand loop, on a virtual clock.

use std::sync::Arc;

use softfinger_shared::{
    FingerStatus, MAX_FINGERS, PROTOCOL_VERSION, REASON_LEN, Setpoint, SetpointReply, Status, Telemetry, event, fault,
    mode, refusal, text_field,
};

use crate::daemon::arbiter::{Arbiter, ClientPort, Verdict};
use crate::daemon::housekeeping::Report;
use crate::rt::hand_loop::{HandState, LoopPorts};
use crate::rt::stall_watch::Heartbeat;
use crate::rt::thread::LoopStats;

/// Where the core's output goes: the telemetry and events to publish, the lines for the log.
pub trait Outbox {
    /// A telemetry sample of the loop, to publish.
    fn telemetry(&mut self, sample: &Telemetry);
    /// An event to raise (one of `event`).
    fn event(&mut self, id: usize);
    /// Something worth a line in the log.
    fn report(&mut self, report: Report);
}

/// What the status reports that does not change while the daemon runs.
pub struct StatusTemplate {
    /// The configuration in effect, as TOML (`Config::effective_toml`), served on `config`.
    pub config_toml: String,
    pub rate_hz: f64,
    pub real_time: bool,
    pub fingers: Vec<FingerStatus>,
}

/// What the core remembers between ticks: the loop's state of each finger as it last read it, the
/// stall trips and the owners it last reported.
struct Seen {
    trips: u64,
    owners: [u64; MAX_FINGERS],
    fingers: HandState,
}

/// The daemon's core for one hand.
pub struct Core {
    arbiter: Arbiter,
    loop_ports: LoopPorts,
    template: StatusTemplate,
    /// The loop's heartbeat: its supervisor's stall trips show here before the loop runs again.
    heartbeat: Arc<Heartbeat>,
    seen: Seen,
}

impl Core {
    pub fn new(arbiter: Arbiter, loop_ports: LoopPorts, template: StatusTemplate, heartbeat: Arc<Heartbeat>) -> Self {
        let seen = Seen { trips: 0, owners: [0; MAX_FINGERS], fingers: *loop_ports.state.output_buffer() };
        Self { arbiter, loop_ports, template, heartbeat, seen }
    }

    /// This run of the daemon's epoch.
    pub fn epoch(&self) -> u32 {
        self.arbiter.epoch()
    }

    pub fn template(&self) -> &StatusTemplate {
        &self.template
    }

    /// The verdict on one command taken at `now_ns`, as its reply; an accepted command reaches the
    /// loop at once, a refusal is reported.
    pub fn command(
        &mut self,
        setpoint: &Setpoint,
        port: ClientPort,
        now_ns: u64,
        out: &mut impl Outbox,
    ) -> SetpointReply {
        let (verdict, commands) = self.arbiter.submit(setpoint, port, now_ns);
        for (index, command) in commands {
            self.loop_ports.commands[index].write(command);
        }
        let (accepted, code, reason) = match verdict {
            Verdict::Accepted => (1, refusal::NONE, String::new()),
            Verdict::Refused { code, reason } => {
                out.report(Report::Refused {
                    finger: setpoint.finger.as_str().to_owned(),
                    client_id: setpoint.client_id,
                    reason: reason.clone(),
                });
                (0, code, reason)
            }
        };
        reply(setpoint.client_id, setpoint.sequence, setpoint.finger, (accepted, code, &reason), self.epoch())
    }

    /// Forgets what it keeps of the client ports that are no longer connected.
    pub fn forget_ports(&mut self, connected: impl Fn(ClientPort) -> bool) {
        self.arbiter.forget_ports(connected);
    }

    /// The work of one tick at `now_ns`: the leases that ended go to the loop, the loop's state is
    /// read (a fault event and a report for every fault newly latched), its telemetry published, a
    /// change of owner reported.
    pub fn tick(&mut self, now_ns: u64, out: &mut impl Outbox) {
        for (index, command) in self.arbiter.expire(now_ns) {
            self.loop_ports.commands[index].write(command);
        }
        self.observe_loop(out);
        while let Some(sample) = self.loop_ports.telemetry.pop() {
            out.telemetry(&sample);
        }
        self.report_owners(out);
    }

    /// Reads the loop's state: a fault event for every finger that latched a fault since the last
    /// look, a report of each latch and clear. A stall trip counts at once, before the stalled loop
    /// runs again (and says so).
    fn observe_loop(&mut self, out: &mut impl Outbox) {
        let fingers = self.template.fingers.len().min(MAX_FINGERS);
        let seen = &mut self.seen;
        let mut fault_rose = false;
        let trips = self.heartbeat.trips();
        if trips != seen.trips {
            // The loop stalled: every finger is faulted, though the loop has not said so yet.
            seen.trips = trips;
            fault_rose = true;
            for finger in seen.fingers.iter_mut().take(fingers) {
                finger.faults |= fault::LOOP_STALLED;
                finger.mode = mode::FAULTED;
            }
        }
        if !self.loop_ports.state.updated() {
            if fault_rose {
                out.event(event::FAULT);
            }
            return;
        }
        let state = self.loop_ports.state.read();
        for (i, (now, before)) in state.iter().zip(seen.fingers.iter()).take(fingers).enumerate() {
            let finger = || self.template.fingers[i].name.as_str().to_owned();
            if now.latches != before.latches {
                fault_rose = true;
                out.report(Report::Faults { finger: finger(), flags: now.faults | now.latched });
            } else if now.latched == 0 && before.latched != 0 {
                out.report(Report::Faults { finger: finger(), flags: 0 });
            }
        }
        seen.fingers = *state;
        if fault_rose {
            out.event(event::FAULT);
        }
    }

    /// Reports and announces (a status event) every change of a finger's owner.
    fn report_owners(&mut self, out: &mut impl Outbox) {
        for (i, base) in self.template.fingers.iter().enumerate() {
            let owner = self.arbiter.report(i).owner.map_or(0, |o| o.client_id);
            if owner != self.seen.owners[i] {
                self.seen.owners[i] = owner;
                out.report(Report::Owner { finger: base.name.as_str().to_owned(), client_id: owner });
                out.event(event::STATUS);
            }
        }
    }

    /// The status at `now_ns`, with the loop's statistics.
    pub fn status(&self, now_ns: u64, loop_stats: &LoopStats) -> Status {
        let template = &self.template;
        let mut status = Status {
            version: PROTOCOL_VERSION,
            finger_count: template.fingers.len() as u8,
            real_time: template.real_time.into(),
            epoch: self.epoch(),
            rate_hz: template.rate_hz,
            cycles: loop_stats.cycles,
            overruns: loop_stats.overruns,
            max_wake_latency_ns: loop_stats.max_wake_latency_ns,
            max_execution_ns: loop_stats.max_execution_ns,
            telemetry_dropped: loop_stats.telemetry_dropped,
            finger: [template.fingers[0]; MAX_FINGERS],
        };
        for (i, base) in template.fingers.iter().enumerate() {
            let report = self.arbiter.report(i);
            status.finger[i] = FingerStatus {
                setpoint_deg: self.seen.fingers[i].setpoint_deg,
                owner_client_id: report.owner.map_or(0, |o| o.client_id),
                owner_priority: report.owner.map_or(0, |o| o.priority),
                lease_left_ms: report.owner.map_or(0, |o| o.lease_until_ns.saturating_sub(now_ns) / 1_000_000),
                setpoints_accepted: report.accepted,
                setpoints_refused: report.refused,
                faults: self.seen.fingers[i].faults,
                mode: self.seen.fingers[i].mode,
                ..*base
            };
        }
        status
    }
}

/// A reply to the command (`client_id`, `sequence`) for `finger`: (accepted, reason code, reason).
pub fn reply(
    client_id: u64,
    sequence: u64,
    finger: softfinger_shared::FingerName,
    (accepted, reason_code, reason): (u8, u8, &str),
    epoch: u32,
) -> SetpointReply {
    SetpointReply {
        version: PROTOCOL_VERSION,
        accepted,
        reason_code,
        epoch,
        client_id,
        sequence,
        finger,
        reason: text_field::<REASON_LEN>(reason),
    }
}
