//! The types that cross the IPC boundary between `fingerd` and its clients, over iceoryx2 shared
//! memory. Every payload is `#[repr(C)]`, fixed-size, free of pointers, and carries
//! `PROTOCOL_VERSION`; `docs/ipc.md` writes down their layout for clients in other languages.

pub mod gate;
#[cfg(feature = "logging")]
pub mod logging;

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

/// Version of the payloads below; a receiver drops a payload of another version, and the daemon
/// refuses a command of another version (`refusal::WRONG_VERSION`). Protocol 2: commands are
/// requests on the request-response service `command`, stamped with the daemon's epoch.
pub const PROTOCOL_VERSION: u16 = 3;
/// Most fingers one hand (one daemon) drives.
pub const MAX_FINGERS: usize = 8;
/// Bytes of a finger name (ASCII, NUL-padded).
pub const NAME_LEN: usize = 16;
/// Bytes of a refusal reason (UTF-8, NUL-padded).
pub const REASON_LEN: usize = 96;
/// Most bytes of the configuration text the daemon serves.
pub const CONFIG_TEXT_LEN: usize = 65536;

/// What a finger name may be, in words.
pub const NAME_RULE: &str = "1 to 16 ASCII letters, digits, '_' or '-', the first a letter or a digit";

/// A finger's name (`NAME_RULE`), NUL-padded to `NAME_LEN` bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct FingerName {
    pub bytes: [u8; NAME_LEN],
}

/// Why a string is not a finger name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NameError(pub String);

impl std::fmt::Display for NameError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?} is not a finger name ({NAME_RULE})", self.0)
    }
}

impl std::error::Error for NameError {}

impl FingerName {
    /// Every finger of the hand, for a vent (`fingerctl vent --all`): no finger can be named so.
    pub const ALL: Self = {
        let mut bytes = [0u8; NAME_LEN];
        bytes[0] = b'*';
        Self { bytes }
    };

    pub fn new(name: &str) -> Result<Self, NameError> {
        // A first letter or digit: a name that starts with '-' reads as a flag (`vent --all`).
        let valid = name.len() <= NAME_LEN
            && name.bytes().next().is_some_and(|b| b.is_ascii_alphanumeric())
            && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if !valid {
            return Err(NameError(name.to_owned()));
        }
        let mut bytes = [0u8; NAME_LEN];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Ok(Self { bytes })
    }

    /// The name, or `"?"` if the bytes are not one (a malformed payload).
    pub fn as_str(&self) -> &str {
        let end = self.bytes.iter().position(|&b| b == 0).unwrap_or(NAME_LEN);
        std::str::from_utf8(&self.bytes[..end]).unwrap_or("?")
    }
}

/// What a setpoint asks of a finger.
pub mod setpoint_kind {
    /// Go to `angle_deg`.
    pub const ANGLE: u8 = 0;
    /// Vent the finger and hold it vented.
    pub const VENT: u8 = 1;
    /// Give the finger up: the next lower-priority setpoint, or the safe action, takes over.
    pub const RELEASE: u8 = 2;
    /// Clear the finger's latched faults.
    pub const CLEAR_FAULT: u8 = 3;
    /// Hold the chamber at `pressure_kpa` (gauge), whatever the angle map says.
    pub const PRESSURE: u8 = 4;
}

/// A client's command for one finger: the request of the service `command` (many clients, one
/// server: the daemon), answered by one `SetpointReply`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("softfinger::Command")]
pub struct Setpoint {
    pub version: u16,
    /// One of `setpoint_kind`.
    pub kind: u8,
    /// Higher wins; equal priorities: the latest setpoint wins.
    pub priority: u8,
    /// The finger is the client's until this long after this setpoint, ms; 0 holds until replaced.
    pub lease_ms: u32,
    pub finger: FingerName,
    /// Chosen by the client, unique per process (for example pid << 32 | random).
    pub client_id: u64,
    /// Strictly increasing per client; a setpoint not newer than the client's last is refused.
    pub sequence: u64,
    /// The client's CLOCK_MONOTONIC when it sent the setpoint, ns.
    pub timestamp_ns: u64,
    pub angle_deg: f64,
    /// For kind `PRESSURE`: the chamber pressure to hold, kPa gauge.
    pub pressure_kpa: f64,
    /// The epoch of the daemon the command was made for (`Status::epoch`); a command for another
    /// epoch is refused (`refusal::DAEMON_RESTARTED`), and one of `UNBOUND_EPOCH` is for whichever
    /// run answers it and may carry no lease (`refusal::UNBOUND_LEASE`).
    pub epoch: u32,
    pub _reserved: u32,
}

/// A protocol-1 setpoint, published on the retired service `setpoint`: the daemon answers each
/// one on `setpoint_reply` with `refusal::WRONG_VERSION`, so that an old client is told why
/// instead of being ignored. Only its first 48 bytes are read.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("softfinger::Setpoint")]
pub struct LegacySetpoint {
    pub version: u16,
    pub kind: u8,
    pub priority: u8,
    pub lease_ms: u32,
    pub finger: FingerName,
    pub client_id: u64,
    pub sequence: u64,
    pub timestamp_ns: u64,
    pub angle_deg: f64,
    pub pressure_kpa: f64,
}

/// Why a setpoint was refused.
pub mod refusal {
    pub const NONE: u8 = 0;
    pub const UNKNOWN_FINGER: u8 = 1;
    pub const NOT_A_NUMBER: u8 = 2;
    pub const OUT_OF_LIMITS: u8 = 3;
    pub const STALE_SEQUENCE: u8 = 4;
    pub const STALE_TIMESTAMP: u8 = 5;
    pub const LOWER_PRIORITY: u8 = 6;
    pub const WRONG_VERSION: u8 = 7;
    pub const UNKNOWN_KIND: u8 = 8;
    /// Reserved: this daemon accepts setpoints for a faulted finger (it stays at its safe action,
    /// mode faulted, until a clear-fault) and never sends this code.
    pub const FAULTED: u8 = 9;
    /// The command was made for another epoch: the daemon restarted since the client connected.
    pub const DAEMON_RESTARTED: u8 = 10;
    /// A command of `UNBOUND_EPOCH` carried a lease: only a client that watches the status (and
    /// so knows its daemon's epoch) may hold a finger under a lease.
    pub const UNBOUND_LEASE: u8 = 11;
    /// The command came through the gate's watch socket (`gate::Access::Watch`), which only
    /// watches, from a process that is not root.
    pub const WATCH_ONLY: u8 = 12;
}

/// The epoch of a command made for whichever run of the daemon answers it: a one-shot command of a
/// client that watches nothing (`fingerctl set`, `vent`); it may not carry a lease.
pub const UNBOUND_EPOCH: u32 = 0;

/// The daemon's verdict on one command: the response of the service `command`, which reaches only
/// the client that sent the request.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("softfinger::SetpointReply")]
pub struct SetpointReply {
    pub version: u16,
    /// 1 accepted, 0 refused.
    pub accepted: u8,
    /// One of `refusal`.
    pub reason_code: u8,
    /// The daemon's epoch (`Status::epoch`): after a `DAEMON_RESTARTED` refusal, the new one.
    pub epoch: u32,
    pub client_id: u64,
    pub sequence: u64,
    pub finger: FingerName,
    /// Human-readable reason, UTF-8, NUL-padded.
    pub reason: [u8; REASON_LEN],
}

impl SetpointReply {
    /// The reason as text.
    pub fn reason_text(&self) -> &str {
        let end = self.reason.iter().position(|&b| b == 0).unwrap_or(REASON_LEN);
        std::str::from_utf8(&self.reason[..end]).unwrap_or("(malformed reason)")
    }
}

/// Fills a NUL-padded text field, cutting at a character boundary.
pub fn text_field<const N: usize>(text: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = text.len().min(N);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&text.as_bytes()[..end]);
    out
}

/// Asks the daemon for its configuration: the request of the service `config`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("softfinger::ConfigRequest")]
pub struct ConfigRequest {
    pub version: u16,
    pub _reserved: [u8; 6],
}

/// The configuration the daemon runs with, every default written out, as TOML: the response of
/// the service `config`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("softfinger::ConfigText")]
pub struct ConfigText {
    pub version: u16,
    /// 1 if the text did not fit and was cut at `CONFIG_TEXT_LEN` bytes.
    pub truncated: u8,
    pub _reserved: u8,
    /// Bytes of `text` in use.
    pub len: u32,
    /// UTF-8 TOML.
    pub text: [u8; CONFIG_TEXT_LEN],
}

impl ConfigText {
    /// The text (what of it is valid UTF-8).
    pub fn as_str(&self) -> &str {
        let bytes = &self.text[..(self.len as usize).min(CONFIG_TEXT_LEN)];
        match std::str::from_utf8(bytes) {
            Ok(text) => text,
            Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
        }
    }
}

/// A finger's operating mode, as reported in telemetry and status.
pub mod mode {
    /// Vented and idle (the start, and the safe action).
    pub const VENTED: u8 = 0;
    /// Following an angle setpoint.
    pub const TRACKING: u8 = 1;
    /// A latched fault holds the finger at its safe action (vented, or both valves closed) until cleared.
    pub const FAULTED: u8 = 2;
    /// Nobody holds the finger and its safe action is to hold: both valves closed.
    pub const HOLDING: u8 = 3;
    /// Following a pressure setpoint.
    pub const TRACKING_PRESSURE: u8 = 4;
}

bitflags::bitflags! {
    /// A finger's fault bits as a typed set; on the wire (`faults` of telemetry and status) they
    /// are the u32 of `bits()`, the constants of `fault`.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    pub struct Faults: u32 {
        const SENSOR_INVALID = 1 << 0;
        const OVER_PRESSURE = 1 << 1;
        const LEASE_EXPIRED = 1 << 2;
        /// Why the sensor was invalid (set with `SENSOR_INVALID`): the ADC could not be read,
        const SENSOR_READ_ERROR = 1 << 3;
        /// its voltage was outside the sensor's output band (an open or shorted wire),
        const SENSOR_OUT_OF_RANGE = 1 << 4;
        /// its reading stayed exactly the same for too long (a stuck converter),
        const SENSOR_STUCK = 1 << 5;
        /// no new conversion came for too long (a hung bus),
        const SENSOR_STALE = 1 << 6;
        /// or the zero taken at start, vented, was too far from 0.
        const SENSOR_BAD_ZERO = 1 << 7;
        /// The loop stopped cycling for `loop.stall_ms`: the supervisor set the valves to their
        /// shutdown values from its own thread. Latched on every finger until cleared.
        const LOOP_STALLED = 1 << 8;
        /// The backend refused a valve write (the GPIO ioctl failed): the bank tried to leave its
        /// lines at their shutdown values. Latched on every finger until cleared.
        const VALVE_WRITE_FAILED = 1 << 9;
        /// An opening of K1 moved no air: K1 stuck closed, or no supply (where the pressure could
        /// not tell them apart).
        const K1_NO_FLOW = 1 << 10;
        /// The pressure fell while K1 was open: the supply line is below the chamber.
        const SUPPLY_LOST = 1 << 11;
        /// An opening of K2 moved no air: K2 stuck closed (or K1 stuck open and filling as fast as
        /// K2 vents).
        const K2_NO_FLOW = 1 << 12;
        /// Air came in with K1 closed: K1 stuck open.
        const K1_STUCK_OPEN = 1 << 13;
        /// Air left with both valves closed faster than twice the largest leak allowed: K2 stuck
        /// open, or a tube off.
        const K2_STUCK_OPEN = 1 << 14;
        /// The estimated leak is above the finger's `diagnosis.leak_warn` (a warning: it does not
        /// latch).
        const LEAK_WARNING = 1 << 15;
        /// The estimated leak is above the finger's `diagnosis.leak_fault`.
        const LEAK = 1 << 16;
        /// K1 stayed open as long as the model allows for the chamber to reach the pressure limit,
        /// and the reading did not rise with it: the sensor reads low (stuck, or off), K1 is stuck
        /// closed, or the supply is gone. K1 stays shut until cleared.
        const FILL_UNSEEN = 1 << 17;
        /// Why the sensor was invalid (set with `SENSOR_INVALID`): its reading jumped further than
        /// the valves can move the pressure, and stayed there (an offset, a broken wire read as 0).
        const SENSOR_JUMP = 1 << 18;
    }
}

/// The fault bits as the wire carries them (u32), each the bits of its `Faults` flag.
pub mod fault {
    use super::Faults;

    pub const SENSOR_INVALID: u32 = Faults::SENSOR_INVALID.bits();
    pub const OVER_PRESSURE: u32 = Faults::OVER_PRESSURE.bits();
    pub const LEASE_EXPIRED: u32 = Faults::LEASE_EXPIRED.bits();
    pub const SENSOR_READ_ERROR: u32 = Faults::SENSOR_READ_ERROR.bits();
    pub const SENSOR_OUT_OF_RANGE: u32 = Faults::SENSOR_OUT_OF_RANGE.bits();
    pub const SENSOR_STUCK: u32 = Faults::SENSOR_STUCK.bits();
    pub const SENSOR_STALE: u32 = Faults::SENSOR_STALE.bits();
    pub const SENSOR_BAD_ZERO: u32 = Faults::SENSOR_BAD_ZERO.bits();
    pub const LOOP_STALLED: u32 = Faults::LOOP_STALLED.bits();
    pub const VALVE_WRITE_FAILED: u32 = Faults::VALVE_WRITE_FAILED.bits();
    pub const K1_NO_FLOW: u32 = Faults::K1_NO_FLOW.bits();
    pub const SUPPLY_LOST: u32 = Faults::SUPPLY_LOST.bits();
    pub const K2_NO_FLOW: u32 = Faults::K2_NO_FLOW.bits();
    pub const K1_STUCK_OPEN: u32 = Faults::K1_STUCK_OPEN.bits();
    pub const K2_STUCK_OPEN: u32 = Faults::K2_STUCK_OPEN.bits();
    pub const LEAK_WARNING: u32 = Faults::LEAK_WARNING.bits();
    pub const LEAK: u32 = Faults::LEAK.bits();
    pub const FILL_UNSEEN: u32 = Faults::FILL_UNSEEN.bits();
    pub const SENSOR_JUMP: u32 = Faults::SENSOR_JUMP.bits();

    /// The faults that hold a finger at its safe action until cleared (the others report a
    /// moment: a pressure above the limit, a lease that ended, a leak worth a warning).
    pub const LATCHING: u32 = Faults::all().bits() & !(OVER_PRESSURE | LEASE_EXPIRED | LEAK_WARNING);

    /// The latched faults that a finger's safe state cannot show (a valve has to be opened, the
    /// chamber pressurised): `clear-fault` clears them and the diagnosis tests again, latching
    /// them anew within its detection time if their cause remains. The others stay latched while
    /// their cause shows.
    pub const RETESTED: u32 =
        LOOP_STALLED | VALVE_WRITE_FAILED | K1_NO_FLOW | SUPPLY_LOST | K2_STUCK_OPEN | LEAK | FILL_UNSEEN | SENSOR_JUMP;

    /// Each bit and its name, for logs and tools.
    pub const NAMES: [(u32, &str); 19] = [
        (SENSOR_INVALID, "sensor invalid"),
        (OVER_PRESSURE, "over pressure"),
        (LEASE_EXPIRED, "lease expired"),
        (SENSOR_READ_ERROR, "ADC read error"),
        (SENSOR_OUT_OF_RANGE, "sensor voltage out of range"),
        (SENSOR_STUCK, "sensor stuck"),
        (SENSOR_STALE, "no new conversion"),
        (SENSOR_BAD_ZERO, "bad zero at start"),
        (LOOP_STALLED, "loop stalled"),
        (VALVE_WRITE_FAILED, "valve write failed"),
        (K1_NO_FLOW, "K1 moves no air (stuck closed, or no supply)"),
        (SUPPLY_LOST, "supply lost"),
        (K2_NO_FLOW, "K2 moves no air (stuck closed)"),
        (K1_STUCK_OPEN, "K1 stuck open"),
        (K2_STUCK_OPEN, "K2 stuck open (or a tube off)"),
        (LEAK_WARNING, "leak above leak_warn"),
        (LEAK, "leak above leak_fault"),
        (FILL_UNSEEN, "fill unseen (sensor reading low or stuck, K1 stuck closed, or no supply)"),
        (SENSOR_JUMP, "sensor reading jumped"),
    ];

    /// The names of the bits set in `flags`, joined by ", ".
    pub fn describe(flags: u32) -> String {
        let names: Vec<&str> = NAMES.iter().filter(|(bit, _)| flags & bit != 0).map(|(_, name)| *name).collect();
        names.join(", ")
    }
}

/// One finger in one telemetry sample.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct FingerTelemetry {
    pub setpoint_deg: f64,
    /// The shaped plan the reference follows.
    pub plan_deg: f64,
    /// θ(p̂), the angle the controller believes.
    pub theta_est_deg: f64,
    pub p_ref_kpa: f64,
    pub p_meas_kpa: f64,
    /// ESO states and the adaptive gain.
    pub z1_kpa: f64,
    pub z2_kpa_per_s: f64,
    pub e_hat_kpa_per_s: f64,
    pub openings_k1: u64,
    pub openings_k2: u64,
    /// `fault` bits.
    pub faults: u32,
    /// One of `mode`.
    pub mode: u8,
    pub k1: u8,
    pub k2: u8,
    pub _reserved: u8,
    /// The simulated plant's true bending angle (NaN on hardware, where only the estimate exists).
    pub theta_true_deg: f64,
    /// The estimated leak: its orifice conductance over K1's (NaN until the chamber has been
    /// pressurised long enough to tell).
    pub leak_ratio: f64,
}

/// Timing of the loop, per telemetry sample.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct LoopTiming {
    /// Time since the previous cycle began, ns.
    pub period_ns: u64,
    /// How late this cycle woke after its deadline, ns.
    pub wake_latency_ns: u64,
    /// How long the cycle's work took, ns.
    pub execution_ns: u64,
    /// Periods skipped because a cycle overran, since start.
    pub overruns: u64,
}

/// One sample of the whole hand (service `telemetry`, one publisher).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("softfinger::Telemetry")]
pub struct Telemetry {
    pub version: u16,
    /// How many entries of `finger` are in use.
    pub finger_count: u8,
    pub _reserved: [u8; 5],
    /// Loop cycle of this sample since start.
    pub cycle: u64,
    /// The daemon's CLOCK_MONOTONIC at the start of the cycle, ns.
    pub t_ns: u64,
    pub timing: LoopTiming,
    pub finger: [FingerTelemetry; MAX_FINGERS],
}

/// A finger's configuration and state, in the status.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct FingerStatus {
    pub name: FingerName,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub max_pressure_kpa: f64,
    pub setpoint_deg: f64,
    /// The client whose setpoint holds the finger (0: none).
    pub owner_client_id: u64,
    /// Lease left, ms (0: none, or no lease).
    pub lease_left_ms: u64,
    pub setpoints_accepted: u64,
    pub setpoints_refused: u64,
    pub faults: u32,
    pub mode: u8,
    pub owner_priority: u8,
    pub _reserved: [u8; 2],
}

/// The hand's configuration, state and loop statistics (service `status`, one publisher, the
/// latest kept for late subscribers).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("softfinger::Status")]
pub struct Status {
    pub version: u16,
    pub finger_count: u8,
    /// 1 if the loop runs under SCHED_FIFO with memory locked.
    pub real_time: u8,
    /// This run of the daemon: drawn at random (never 0) at every start. Commands carry it.
    pub epoch: u32,
    pub rate_hz: f64,
    pub cycles: u64,
    pub overruns: u64,
    pub max_wake_latency_ns: u64,
    pub max_execution_ns: u64,
    /// Telemetry samples the loop had to drop because the comms thread fell behind.
    pub telemetry_dropped: u64,
    pub finger: [FingerStatus; MAX_FINGERS],
}

/// Event ids on the service `events`.
pub mod event {
    /// A finger latched a fault; read the status for which.
    pub const FAULT: usize = 1;
    /// The status changed (an owner, a lease, a mode).
    pub const STATUS: usize = 2;
    /// The daemon is shutting down.
    pub const SHUTDOWN: usize = 3;
    /// A daemon started on the instance (with a new epoch): a client of the previous one must
    /// connect again.
    pub const STARTED: usize = 4;
    /// The daemon answered commands: a client waiting for a verdict looks at its pending ones.
    pub const REPLIED: usize = 5;
    /// The daemon published a status (every 100 ms): a client waiting for one reads it.
    pub const STATUS_PUBLISHED: usize = 6;
}

/// Service names (each instance has its own iceoryx2 prefix, see `iceoryx_config`).
pub mod service {
    /// Request-response: `Setpoint` → `SetpointReply`.
    pub const COMMAND: &str = "command";
    /// Event: a client notifies it after sending a command, to wake the daemon.
    pub const COMMAND_READY: &str = "command_ready";
    /// Request-response: `ConfigRequest` → `ConfigText`, the configuration in effect.
    pub const CONFIG: &str = "config";
    /// Protocol 1's setpoint service (pub-sub `LegacySetpoint`), kept to refuse old clients.
    pub const SETPOINT: &str = "setpoint";
    /// Protocol 1's verdicts (pub-sub `SetpointReply`), kept to refuse old clients.
    pub const SETPOINT_REPLY: &str = "setpoint_reply";
    pub const TELEMETRY: &str = "telemetry";
    pub const STATUS: &str = "status";
    pub const EVENTS: &str = "events";

    /// The instance a daemon or client uses when none is named.
    pub const DEFAULT_INSTANCE: &str = "softfinger";
    /// The name of the daemon's iceoryx2 node: clients tell a live daemon from a dead one's
    /// leftovers by it.
    pub const DAEMON_NODE: &str = "fingerd";
}

/// The topics under which the bridges and `fingerctl record`'s MCAP carry the hand as JSON: one
/// telemetry channel per finger, then the hand's.
pub mod topic {
    pub const LOOP_TOPIC: &str = "/softfinger/loop";
    pub const STATUS_TOPIC: &str = "/softfinger/status";
    pub const EVENTS_TOPIC: &str = "/softfinger/events";

    pub fn finger_topic(finger: &str) -> String {
        format!("/softfinger/{finger}/telemetry")
    }
}

/// The limits of the daemon's services (their QoS, `docs/ipc.md`): the daemon creates its services
/// with them, and a client that meets one names it.
pub mod limits {
    /// Most clients that may send commands at once (each a request-response client port and a
    /// notifier of `command_ready`).
    pub const MAX_CLIENTS: usize = 32;
    /// Most telemetry subscribers, and most status subscribers.
    pub const MAX_SUBSCRIBERS: usize = 16;
    /// Most clients that may ask for the configuration at once (recorders); each slot holds a
    /// 64 KiB response in shared memory.
    pub const MAX_CONFIG_CLIENTS: usize = 4;
    /// Most processes (iceoryx2 nodes) that may open one service at once, and most listeners of
    /// `events`.
    pub const MAX_NODES: usize = 64;
    /// Most commands of one client the daemon buffers before it answers them; a client that sends
    /// more without the daemon answering loses its oldest (safe overflow).
    pub const MAX_PENDING_COMMANDS: usize = 16;
}

/// The room iceoryx2 needs in `/dev/shm`: its segments are files there, and a page written
/// where tmpfs has no room left kills the process with SIGBUS. So a process looks first, and
/// refuses to start with the free space named (the look is not a reservation: it names the
/// common case, a full /dev/shm, instead of a SIGBUS).
pub mod shared_memory {
    /// Where iceoryx2 puts its segments.
    pub const PATH: &str = "/dev/shm";
    /// What a client needs there, bytes (a recorder added 45 KB, measured 2026-12-24).
    pub const CLIENT_NEEDS: u64 = 1 << 20;
    /// What the daemon's services need there, bytes (18.8 MB for the telemetry of 16
    /// subscribers, the status, the commands and the configuration, measured 2026-12-24).
    pub const DAEMON_NEEDS: u64 = 32 << 20;

    /// The room too small for what a process needs there, if it is (`None` where statvfs fails:
    /// then iceoryx2 says what is wrong).
    pub fn lacking(needs: u64) -> Option<Lacking> {
        let stat = nix::sys::statvfs::statvfs(PATH).ok()?;
        let free = stat.blocks_available() as u64 * stat.fragment_size() as u64;
        (free < needs).then_some(Lacking { free, needs })
    }

    /// Too little room in /dev/shm.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
    #[error("only {free} bytes are free in /dev/shm, where this needs {needs}: free some (`df -h /dev/shm`)")]
    pub struct Lacking {
        pub free: u64,
        pub needs: u64,
    }
}

/// How many processes of an instance hold a live iceoryx2 node named `service::DAEMON_NODE`,
/// besides the calling process.
pub fn live_daemons(config: &iceoryx2::config::Config) -> usize {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::{CallbackProgression, Node, NodeState, ipc};
    let mut live = 0;
    let me = std::process::id() as i64;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Alive(view) = state
            && let Some(details) = view.details()
            && details.name().as_str() == service::DAEMON_NODE
            && i64::from(details.process_id().value()) != me
        {
            live += 1;
        }
        CallbackProgression::Continue
    });
    live
}

/// Removes what dead processes of an instance (a SIGKILLed daemon or client) left behind: their
/// nodes and the ports and services only they held. Every process that creates a node lists every
/// node of every instance first, so leftovers slow all of them.
pub fn remove_dead_nodes(config: &iceoryx2::config::Config) {
    use iceoryx2::prelude::{CallbackProgression, Node, NodeState, ipc};
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
}

/// The iceoryx2 configuration of an instance: every service of one daemon, and of the clients that
/// speak to it, lives under a prefix of its own in /dev/shm, so that several daemons and test runs
/// share a machine without seeing each other; the rest of iceoryx2's files, in a folder of the
/// user's own (`root_path`).
pub fn iceoryx_config(instance: &str) -> Result<iceoryx2::config::Config, InstanceNameError> {
    let valid = !instance.is_empty()
        && instance.len() <= 32
        && instance.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    let refused = || InstanceNameError(instance.to_owned());
    if !valid {
        return Err(refused());
    }
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = <iceoryx2::prelude::FileName as iceoryx2::prelude::SemanticString<_>>::new(
        format!("sf_{instance}_").as_bytes(),
    )
    .map_err(|_| refused())?;
    let root = root_path(nix::unistd::geteuid().as_raw());
    config.global.set_root_path(
        &<iceoryx2::prelude::Path as iceoryx2::prelude::SemanticString<_>>::new(root.as_bytes())
            .map_err(|_| refused())?,
    );
    Ok(config)
}

/// The folder of iceoryx2's files (other than its shared memory) for processes of user `uid`:
/// one of each user's own, so that no other user's iceoryx2 program can take it first (the
/// default, `/tmp/iceoryx2/`, is made by whoever comes first, for that user alone).
pub fn root_path(uid: u32) -> String {
    format!("/tmp/softfinger-{uid}/")
}

/// An instance name that cannot name a daemon's services.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("instance {0:?} must be 1 to 32 ASCII letters, digits, '_' or '-'")]
pub struct InstanceNameError(pub String);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn too_little_room_in_dev_shm_is_named_with_what_is_free() {
        assert_eq!(shared_memory::lacking(0), None, "nothing needed, nothing lacking");
        let lacking = shared_memory::lacking(u64::MAX).expect("no /dev/shm has 16 EiB free");
        assert!(lacking.free < u64::MAX);
        assert!(lacking.to_string().starts_with(&format!("only {} bytes are free in /dev/shm", lacking.free)));
    }

    #[test]
    fn fault_bits_are_named() {
        assert_eq!(fault::describe(0), "");
        assert_eq!(fault::describe(fault::SENSOR_INVALID | fault::SENSOR_STUCK), "sensor invalid, sensor stuck");
        let all = fault::NAMES.iter().fold(0, |bits, (bit, _)| bits | bit);
        assert_eq!(all.count_ones() as usize, fault::NAMES.len(), "one bit per name");
        assert_eq!(all, Faults::all().bits(), "every flag has a name");
    }

    #[test]
    fn names_round_trip_and_refuse_bad_text() {
        assert_eq!(FingerName::new("index").unwrap().as_str(), "index");
        assert_eq!(FingerName::new("a_very_long_name").unwrap().as_str(), "a_very_long_name");
        assert!(FingerName::new("").is_err());
        assert!(FingerName::new("seventeen_chars__").is_err());
        assert!(FingerName::new("in dex").is_err());
        assert!(FingerName::new("ïndex").is_err());
    }

    #[test]
    fn text_fields_cut_at_character_boundaries() {
        let field: [u8; 4] = text_field("aéé");
        assert_eq!(&field, b"a\xc3\xa9\0");
    }

    #[test]
    fn instances_are_checked() {
        assert!(iceoryx_config("test_1-a").is_ok());
        assert!(iceoryx_config("").is_err());
        assert!(iceoryx_config("a/b").is_err());
    }

    #[test]
    fn layouts_are_what_docs_ipc_md_says() {
        assert_eq!(std::mem::size_of::<FingerName>(), 16);
        assert_eq!(std::mem::size_of::<Setpoint>(), 72);
        assert_eq!(std::mem::size_of::<LegacySetpoint>(), 64);
        assert_eq!(std::mem::size_of::<ConfigRequest>(), 8);
        assert_eq!(std::mem::size_of::<ConfigText>(), 8 + CONFIG_TEXT_LEN);
        assert_eq!(std::mem::size_of::<SetpointReply>(), 8 + 8 + 8 + 16 + REASON_LEN);
        assert_eq!(std::mem::size_of::<FingerTelemetry>(), 8 * 10 + 8 + 8 + 8);
        assert_eq!(std::mem::size_of::<LoopTiming>(), 32);
        assert_eq!(std::mem::size_of::<Telemetry>(), 8 + 8 + 8 + 32 + MAX_FINGERS * 104);
        assert_eq!(std::mem::size_of::<FingerStatus>(), 16 + 8 * 8 + 8);
        assert_eq!(std::mem::size_of::<Status>(), 8 + 8 * 6 + MAX_FINGERS * 88);
    }
}
