"""A client of fingerd over iceoryx2's Python bindings, written from docs/ipc.md (protocol 2):
connect to an instance, command fingers (angle, pressure, vent, release, clear-fault), hold one
under a lease that a thread renews, read the status, the telemetry and the daemon's events. A
process of another user than the daemon's reaches it through the gate (docs/access.md)."""

from __future__ import annotations

import ctypes
import enum
import os
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Optional, TypeVar

import iceoryx2 as iox2

from softfinger import _gate as gate
from softfinger import _wire as wire

DEFAULT_INSTANCE = "softfinger"


class Kind(enum.IntEnum):
    """What a command asks of a finger."""

    ANGLE = 0
    VENT = 1
    RELEASE = 2
    CLEAR_FAULT = 3
    PRESSURE = 4


class Reason(enum.IntEnum):
    """Why the daemon refused a command."""

    NONE = 0
    UNKNOWN_FINGER = 1
    NOT_A_NUMBER = 2
    OUT_OF_LIMITS = 3
    STALE_SEQUENCE = 4
    STALE_TIMESTAMP = 5
    LOWER_PRIORITY = 6
    WRONG_VERSION = 7
    UNKNOWN_KIND = 8
    FAULTED = 9
    DAEMON_RESTARTED = 10
    UNBOUND_LEASE = 11
    WATCH_ONLY = 12


class Mode(enum.IntEnum):
    """A finger's operating mode."""

    VENTED = 0
    TRACKING = 1
    FAULTED = 2
    HOLDING = 3
    TRACKING_PRESSURE = 4


class Event(enum.IntEnum):
    """Event ids on the daemon's `events` service."""

    FAULT = 1
    STATUS = 2
    SHUTDOWN = 3
    STARTED = 4
    REPLIED = 5
    STATUS_PUBLISHED = 6


FAULT_NAMES = {
    1 << 0: "sensor invalid",
    1 << 1: "over pressure",
    1 << 2: "lease expired",
    1 << 3: "ADC read error",
    1 << 4: "sensor voltage out of range",
    1 << 5: "sensor stuck",
    1 << 6: "no new conversion",
    1 << 7: "bad zero at start",
    1 << 8: "loop stalled",
    1 << 9: "valve write failed",
    1 << 10: "K1 moves no air (stuck closed, or no supply)",
    1 << 11: "supply lost",
    1 << 12: "K2 moves no air (stuck closed)",
    1 << 13: "K1 stuck open",
    1 << 14: "K2 stuck open (or a tube off)",
    1 << 15: "leak above leak_warn",
    1 << 16: "leak above leak_fault",
    1 << 17: "fill unseen (sensor reading low or stuck, K1 stuck closed, or no supply)",
    1 << 18: "sensor reading jumped",
}
LEASE_EXPIRED = 1 << 2


def describe_faults(bits: int) -> str:
    """The names of the fault bits set, joined by ', '."""
    return ", ".join(name for bit, name in FAULT_NAMES.items() if bits & bit)


class SoftfingerError(Exception):
    """Any failure of the client."""


class NoDaemon(SoftfingerError):
    """No fingerd serves the instance."""


class NotResponding(SoftfingerError):
    """A fingerd process is alive on the instance but publishes nothing (stopped or hung)."""


class DaemonRestarted(SoftfingerError):
    """The daemon this client connected to is gone and another runs: connect again."""


class NoSharedMemory(SoftfingerError):
    """/dev/shm has too little room for a client's segments (a page written there would be SIGBUS)."""


class DaemonGone(SoftfingerError):
    """The daemon this client was using has gone (its process ended) and none took its place."""


class Timeout(SoftfingerError):
    """No answer in time."""


class NotAMember(SoftfingerError):
    """The gate's sockets refuse this user: the message names the group to join."""


class GateClosed(SoftfingerError):
    """The daemon closed a gate connection: too many connections, or a protocol error."""


def _gate_error(e: gate.Ended) -> SoftfingerError:
    if e.why == "gone":
        return DaemonGone(str(e))
    if e.why == "restarted":
        return DaemonRestarted(str(e))
    return GateClosed(str(e))


def _gate_link(instance: str) -> Optional[gate.GateLink]:
    """The gate connection this process must take to `instance`, if it must (another user's daemon)."""
    try:
        return gate.GateLink.for_instance(instance)
    except gate.NotAMember as e:
        raise NotAMember(str(e)) from None
    except gate.Ended as e:
        raise NoDaemon(str(e)) from None


class Refused(SoftfingerError):
    """The daemon refused a command; `code` is a `Reason`."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(f"refused by fingerd (code {code}): {reason}")
        self.code = code
        self.reason = reason


@dataclass(frozen=True)
class Finger:
    """A finger of the hand and its limits."""

    name: str
    min_angle_deg: float
    max_angle_deg: float
    max_pressure_kpa: float


@dataclass(frozen=True)
class FingerState:
    """A finger in the status."""

    name: str
    mode: Mode
    faults: int
    setpoint_deg: float
    owner_client_id: int
    owner_priority: int
    lease_left_ms: int
    setpoints_accepted: int
    setpoints_refused: int


@dataclass(frozen=True)
class HandStatus:
    """The daemon's status: its run, the loop's statistics, every finger."""

    epoch: int
    rate_hz: float
    real_time: bool
    cycles: int
    overruns: int
    max_wake_latency_us: float
    max_execution_us: float
    telemetry_dropped: int
    fingers: tuple[FingerState, ...]


def _config(instance: str) -> "iox2.config.Config":
    valid = 0 < len(instance) <= 32 and all(c.isascii() and (c.isalnum() or c in "_-") for c in instance)
    if not valid:
        raise ValueError(f"instance {instance!r} must be 1 to 32 ASCII letters, digits, '_' or '-'")
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(f"sf_{instance}_")
    # A folder of the user's own for iceoryx2's other files (`softfinger_shared::root_path`).
    config.global_cfg.root_path = iox2.Path.new(f"/tmp/softfinger-{os.geteuid()}/")
    return config


def _monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


Payload = TypeVar("Payload", bound=ctypes.Structure)


def _copy(payload: Any, kind: type[Payload]) -> Payload:
    """A copy of the payload a sample points to, so that the sample can be given back at once."""
    value = kind()
    ctypes.memmove(ctypes.byref(value), payload, ctypes.sizeof(kind))
    return value


def _service(node: "iox2.Node", name: str) -> "iox2.ServiceBuilder":
    return node.service_builder(iox2.ServiceName.new(name))


# The longest a wait sleeps on the daemon's events before it looks again (one status period).
MISSED_WAKE_UP_BOUND_S = 0.1
# How long the daemon may publish no status before a client looks whether its process lives, how
# often it looks then, and how long a live but silent daemon is waited for (`Hand.check_daemon`).
SILENCE_BEFORE_LOOKING_S = 0.25
LOOK_INTERVAL_S = 0.05
SILENCE_BEFORE_GIVING_UP_S = 2.0


# What a client needs free in /dev/shm, bytes (`softfinger_shared::shared_memory::CLIENT_NEEDS`).
SHARED_MEMORY_NEEDS = 1 << 20


def _node(config: "iox2.config.Config") -> "iox2.Node":
    try:
        stat = os.statvfs("/dev/shm")
    except OSError:
        stat = None
    if stat is not None and stat.f_bavail * stat.f_frsize < SHARED_MEMORY_NEEDS:
        free = stat.f_bavail * stat.f_frsize
        raise NoSharedMemory(
            f"only {free} bytes are free in /dev/shm, where this needs {SHARED_MEMORY_NEEDS}: free some (`df -h /dev/shm`)"
        )
    return (
        iox2.NodeBuilder.new()
        .config(config)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def _live_daemon(config: "iox2.config.Config") -> bool:
    """Whether a live iceoryx2 node named `fingerd` of another process exists on the instance."""
    for state in iox2.Node.list(iox2.ServiceType.Ipc, config):
        if isinstance(state, iox2.NodeState.Alive):
            details = state._0.details
            if details is not None and details.name.as_str() == "fingerd" and details.process_id != os.getpid():
                return True
    return False


def _finger_name(finger: str) -> "wire.FingerName":
    if not (
        0 < len(finger) <= wire.NAME_LEN
        and finger[0].isascii()
        and finger[0].isalnum()
        and all(c.isascii() and (c.isalnum() or c in "_-") for c in finger)
    ):
        raise ValueError(
            f"{finger!r} is not a finger name (1 to 16 ASCII letters, digits, '_' or '-', the first a letter or a digit)"
        )
    return wire.FingerName.of(finger)


# Every finger, for a vent (`Commander.vent()`): no finger can be named so.
ALL_FINGERS = "*"
# The epoch of a command for whichever run of the daemon answers it; it may carry no lease.
UNBOUND_EPOCH = 0


def _setpoint(
    finger: "wire.FingerName", kind: Kind, value: float, priority: int, lease_ms: int, ids: tuple[int, int], epoch: int
) -> wire.Setpoint:
    """A command of client `ids[0]` with sequence `ids[1]`, stamped now."""
    return wire.Setpoint(
        version=wire.PROTOCOL_VERSION,
        kind=int(kind),
        priority=priority,
        lease_ms=lease_ms,
        finger=finger,
        client_id=ids[0],
        sequence=ids[1],
        timestamp_ns=_monotonic_ns(),
        angle_deg=value if kind == Kind.ANGLE else 0.0,
        pressure_kpa=value if kind == Kind.PRESSURE else 0.0,
        epoch=epoch,
    )


def _gate_verdict(link: gate.GateLink, sequence: int, deadline: float) -> Optional[wire.SetpointReply]:
    """The verdict on `sequence` through the gate, waiting until `deadline` (None past it)."""
    try:
        while True:
            for reply in list(link.replies):
                if reply.sequence == sequence:
                    link.replies.remove(reply)
                    return reply
            if time.monotonic() >= deadline:
                return None
            link.sleep(deadline)
    except gate.Ended as e:
        raise _gate_error(e) from None


class _Commands:
    """The command ports of a connection (a `command` client, a `command_ready` notifier) and the
    verdicts that came back."""

    def __init__(self, node: "iox2.Node", instance: str) -> None:
        try:
            command = _service(node, "command").request_response(wire.Setpoint, wire.SetpointReply).open()
            ready = _service(node, "command_ready").event().open()
        except (iox2.RequestResponseOpenError, iox2.EventOpenError) as e:
            raise NoDaemon(f"no fingerd is running on instance {instance!r} ({e})") from e
        self._client = command.client_builder().create()
        self._ready = ready.notifier_builder().create()
        self._pending: deque[tuple[int, Any]] = deque()
        self.answered: deque[wire.SetpointReply] = deque(maxlen=64)

    def send(self, setpoint: wire.Setpoint) -> None:
        """Sends a command (`_setpoint`) and wakes the daemon."""
        if len(self._pending) == 8:
            # The oldest verdict is forgotten; the daemon still judges that command.
            self._pending.popleft()[1].delete()
        self._pending.append((setpoint.sequence, self._client.send_copy(setpoint)))
        self._ready.notify()

    def collect(self) -> None:
        """Moves the verdicts that have arrived to `answered`."""
        still: deque[tuple[int, Any]] = deque()
        for sequence, pending in self._pending:
            response = pending.receive()
            if response is None:
                still.append((sequence, pending))
                continue
            self.answered.append(_copy(response.payload(), wire.SetpointReply))
            response.delete()
            pending.delete()
        self._pending = still

    def take(self, sequence: int) -> Optional[wire.SetpointReply]:
        """The verdict on `sequence`, if it has arrived."""
        self.collect()
        for reply in list(self.answered):
            if reply.sequence == sequence:
                self.answered.remove(reply)
                return reply
        return None


def _outcome(reply: wire.SetpointReply, instance: str) -> None:
    if reply.accepted == 1:
        return
    if reply.reason_code == Reason.DAEMON_RESTARTED:
        raise DaemonRestarted(f"fingerd on {instance!r} restarted since this client connected")
    raise Refused(reply.reason_code, reply.reason_text())


class Commander:
    """A connection that only commands: it takes no status, telemetry or event slot, so that a hand
    watched by as many observers as the daemon allows can still be commanded, vented above all.
    Its commands are for whichever run of the daemon answers them (epoch 0) and carry no lease: a
    client that streams or holds a finger under a lease watches the status, and is a `Hand`."""

    def __init__(self, instance: Optional[str] = None) -> None:
        self.instance = instance or os.environ.get("SOFTFINGER_INSTANCE", DEFAULT_INSTANCE)
        self._config = _config(self.instance)
        self._link = _gate_link(self.instance)
        if self._link is None:
            self._node = _node(self._config)
            self._commands = _Commands(self._node, self.instance)
            if not _live_daemon(self._config):
                raise NoDaemon(f"no fingerd is running on instance {self.instance!r} (its services are a dead one's)")
        self.client_id = (os.getpid() << 32) | (_monotonic_ns() & 0xFFFF_FFFF)
        self._sequence = 0

    def command(self, finger: str, kind: Kind, value: float = 0.0, priority: int = 1) -> None:
        """Sends a command and waits up to a second for its verdict (polling: no listener)."""
        self._command(_finger_name(finger), kind, value, priority)

    def _command(self, finger: "wire.FingerName", kind: Kind, value: float, priority: int) -> None:
        self._sequence += 1
        setpoint = _setpoint(finger, kind, value, priority, 0, (self.client_id, self._sequence), UNBOUND_EPOCH)
        deadline = time.monotonic() + 1.0
        if self._link is not None:
            try:
                self._link.send(gate.SETPOINT, bytes(setpoint))
            except gate.Ended as e:
                raise _gate_error(e) from None
            answer = _gate_verdict(self._link, self._sequence, deadline)
            if answer is None:
                raise NotResponding(f"fingerd on {self.instance!r} is not responding (no verdict in 1 s)")
            return _outcome(answer, self.instance)
        self._commands.send(setpoint)
        while (reply := self._commands.take(self._sequence)) is None:
            if time.monotonic() >= deadline:
                if _live_daemon(self._config):
                    raise NotResponding(f"fingerd on {self.instance!r} is not responding (no verdict in 1 s)")
                raise DaemonGone(f"fingerd on {self.instance!r} has gone (no verdict, no daemon)")
            time.sleep(0.001)
        _outcome(reply, self.instance)

    def set(self, finger: str, angle_deg: float, priority: int = 1) -> None:
        """Takes `finger` to `angle_deg`; it stays there until replaced."""
        self.command(finger, Kind.ANGLE, angle_deg, priority)

    def set_pressure(self, finger: str, pressure_kpa: float, priority: int = 1) -> None:
        """Holds `finger`'s chamber at `pressure_kpa` gauge."""
        self.command(finger, Kind.PRESSURE, pressure_kpa, priority)

    def vent(self, finger: Optional[str] = None) -> None:
        """Vents `finger`, or every finger (one command)."""
        name = wire.FingerName.of(ALL_FINGERS) if finger is None else _finger_name(finger)
        self._command(name, Kind.VENT, 0.0, 255)

    def clear_fault(self, finger: str) -> None:
        """Clears `finger`'s latched faults."""
        self.command(finger, Kind.CLEAR_FAULT, priority=255)


def connect(instance: Optional[str] = None, timeout_s: float = 1.0) -> "Hand":
    """Connects to the daemon of `instance` (default: $SOFTFINGER_INSTANCE, else "softfinger")."""
    return Hand(instance or os.environ.get("SOFTFINGER_INSTANCE", DEFAULT_INSTANCE), timeout_s)


class Hand:
    """A connection to one hand: over iceoryx2 for a process of the daemon's user (its ports
    belong to the thread that made it), through the gate for one of another user."""

    def __init__(self, instance: str, timeout_s: float = 1.0, epoch: Optional[int] = None) -> None:
        self.instance = instance
        self._config = _config(instance)
        self._link = _gate_link(instance)
        if self._link is None:
            self._node = _node(self._config)
            try:
                self._status = _service(self._node, "status").publish_subscribe(wire.Status).open()
            except iox2.PublishSubscribeOpenError as e:
                raise NoDaemon(f"no fingerd is running on instance {instance!r} ({e})") from e
            self._status_subscriber = self._status.subscriber_builder().create()
            try:
                events = _service(self._node, "events").event().open()
            except iox2.EventOpenError as e:
                raise NoDaemon(f"no fingerd is running on instance {instance!r} ({e})") from e
            # Every wait of this connection sleeps on the daemon's events (a status, a verdict)
            # and looks again at what it waits for.
            self._wake = events.listener_builder().create()
        self.client_id = (os.getpid() << 32) | (_monotonic_ns() & 0xFFFF_FFFF)
        self._sequence = 0
        self._command_ports: Optional[_Commands] = None
        # What the statuses say of the daemon's life (`check_daemon`): when one last came with new
        # cycles, its cycles and epoch, the latest not yet returned by `status`.
        self._heard_at = self._looked_at = time.monotonic()
        self._heard_cycles = self._heard_epoch = 0
        self._unread: Optional[wire.Status] = None
        first = self._wait_alive(timeout_s)
        self.epoch = first.epoch
        if epoch is not None and epoch != self.epoch:
            raise DaemonRestarted(f"fingerd on {instance!r} restarted since the connection this one belongs to")
        self.fingers = tuple(
            Finger(f.name.text(), f.min_angle_deg, f.max_angle_deg, f.max_pressure_kpa)
            for f in first.finger[: first.finger_count]
        )

    # --- status -----------------------------------------------------------------------------

    def _arrived(self) -> Iterator[wire.Status]:
        """The statuses that have arrived, oldest first."""
        if self._link is not None:
            try:
                self._link.poll()
            except gate.Ended as e:
                raise _gate_error(e) from None
            while self._link.statuses:
                yield self._link.statuses.popleft()
            return
        while True:
            sample = self._status_subscriber.receive()
            if sample is None:
                return
            status = _copy(sample.payload(), wire.Status)
            sample.delete()
            yield status

    def _read_statuses(self) -> None:
        """Takes the statuses that have arrived in: the watch of the daemon's life, and `_unread`."""
        for status in self._arrived():
            if status.cycles != self._heard_cycles or status.epoch != self._heard_epoch:
                self._heard_at = time.monotonic()
            self._heard_cycles, self._heard_epoch = status.cycles, status.epoch
            self._unread = status

    def _take_status(self) -> Optional[wire.Status]:
        self._read_statuses()
        status, self._unread = self._unread, None
        return status

    def _wait_alive(self, timeout_s: float) -> wire.Status:
        """A status newer than the kept one: only a live daemon publishes (every 100 ms). Through
        the gate, the first status is a live daemon's."""
        deadline = time.monotonic() + timeout_s
        if self._link is not None:
            while (status := self._take_status()) is None:
                if time.monotonic() >= deadline:
                    raise NotResponding(f"fingerd on {self.instance!r} is not responding (no status through the gate)")
                self._sleep_until_woken(deadline)
            return status
        first_cycles = None
        while True:
            status = self._take_status()
            if status is not None:
                if first_cycles is None:
                    first_cycles = status.cycles
                elif status.cycles > first_cycles:
                    self._unread = status
                    return status
                continue
            # Looked once more after the last sleep: a status that came during it counts.
            if time.monotonic() >= deadline:
                break
            self._sleep_until_woken(deadline)
        if _live_daemon(self._config):
            raise NotResponding(f"fingerd on {self.instance!r} is not responding (alive, but publishes no status)")
        raise NoDaemon(f"no fingerd is running on instance {self.instance!r}")

    def check_daemon(self) -> None:
        """Raises `DaemonRestarted` once a status of another run came, `DaemonGone` once the daemon
        has published nothing for 250 ms and its process has ended, `NotResponding` once its
        process lives but has published nothing for 2 s (the rules of the Rust client's
        `Hand::check_daemon`, docs/fingerctl.md). Cheap: streaming and reading loops call it often."""
        self._read_statuses()
        if self._heard_epoch != self.epoch:
            raise DaemonRestarted(f"fingerd on {self.instance!r} restarted since this client connected")
        now = time.monotonic()
        silent_s = now - self._heard_at
        if silent_s < SILENCE_BEFORE_LOOKING_S or now - self._looked_at < LOOK_INTERVAL_S:
            return
        self._looked_at = now
        if self._link is None and not _live_daemon(self._config):
            raise DaemonGone(f"fingerd on {self.instance!r} has gone (its process ended) while this client used it")
        if silent_s >= SILENCE_BEFORE_GIVING_UP_S:
            raise NotResponding(f"fingerd on {self.instance!r} is not responding (alive, but publishes no status)")

    def status(self, timeout_s: float = 1.0) -> HandStatus:
        """The latest status not returned before, waiting up to `timeout_s` for one."""
        deadline = time.monotonic() + timeout_s
        while True:
            status = self._take_status()
            if status is not None:
                return HandStatus(
                    epoch=status.epoch,
                    rate_hz=status.rate_hz,
                    real_time=status.real_time == 1,
                    cycles=status.cycles,
                    overruns=status.overruns,
                    max_wake_latency_us=status.max_wake_latency_ns / 1e3,
                    max_execution_us=status.max_execution_ns / 1e3,
                    telemetry_dropped=status.telemetry_dropped,
                    fingers=tuple(
                        FingerState(
                            name=f.name.text(),
                            mode=Mode(f.mode),
                            faults=f.faults,
                            setpoint_deg=f.setpoint_deg,
                            owner_client_id=f.owner_client_id,
                            owner_priority=f.owner_priority,
                            lease_left_ms=f.lease_left_ms,
                            setpoints_accepted=f.setpoints_accepted,
                            setpoints_refused=f.setpoints_refused,
                        )
                        for f in status.finger[: status.finger_count]
                    ),
                )
            if time.monotonic() >= deadline:
                raise Timeout(f"no status from instance {self.instance!r}")
            self._sleep_until_woken(deadline)

    def _sleep_until_woken(self, deadline: float) -> None:
        """Sleeps until the daemon raises an event or `deadline` (time.monotonic) passes, or for
        one status period at most: an event can be missed, and the caller looks again then."""
        left = min(deadline - time.monotonic(), MISSED_WAKE_UP_BOUND_S)
        if left > 0 and self._link is not None:
            try:
                self._link.sleep(time.monotonic() + left)
            except gate.Ended as e:
                raise _gate_error(e) from None
        elif left > 0:
            # Never a zero timeout: iceoryx2 would wait for ever on it.
            self._wake.timed_wait(iox2.Duration.from_secs_f64(max(left, 1e-4)))

    def daemon_restarted(self) -> bool:
        """True if the daemon now running is another run than this connection's."""
        self._read_statuses()
        return bool(self._heard_epoch != self.epoch)

    def config_toml(self, timeout_s: float = 2.0) -> str:
        """The configuration the daemon runs with, every default written out, as TOML."""
        if self._link is not None:
            try:
                self._link.send(gate.CONFIG_REQUEST)
                deadline = time.monotonic() + timeout_s
                while self._link.config is None:
                    if time.monotonic() >= deadline:
                        raise Timeout(f"no configuration from instance {self.instance!r}")
                    self._link.sleep(deadline)
            except gate.Ended as e:
                raise _gate_error(e) from None
            toml, self._link.config = self._link.config, None
            return toml
        service = _service(self._node, "config").request_response(wire.ConfigRequest, wire.ConfigText).open()
        client = service.client_builder().create()
        pending = client.send_copy(wire.ConfigRequest(version=wire.PROTOCOL_VERSION))
        deadline = time.monotonic() + timeout_s
        while True:
            response = pending.receive()
            if response is not None:
                text = _copy(response.payload(), wire.ConfigText)
                response.delete()
                return bytes(text.text[: text.len]).decode("utf-8", "replace")
            if time.monotonic() >= deadline:
                raise Timeout(f"no configuration from instance {self.instance!r}")
            self._sleep_until_woken(deadline)

    def index(self, finger: str) -> int:
        """The position of `finger` in telemetry and status."""
        for i, f in enumerate(self.fingers):
            if f.name == finger:
                return i
        raise ValueError(f"no finger {finger!r}; the hand has {[f.name for f in self.fingers]}")

    # --- commands ---------------------------------------------------------------------------

    def _ports(self) -> _Commands:
        if self._command_ports is None:
            self._command_ports = _Commands(self._node, self.instance)
        return self._command_ports

    def send(self, finger: str, kind: Kind, value: float = 0.0, priority: int = 1, lease_ms: int = 0) -> int:
        """Sends a command without waiting for its verdict; returns its sequence number."""
        name = _finger_name(finger)
        ports = self._ports() if self._link is None else None
        if ports is not None:
            ports.collect()
        self._sequence += 1
        setpoint = _setpoint(name, kind, value, priority, lease_ms, (self.client_id, self._sequence), self.epoch)
        if ports is not None:
            ports.send(setpoint)
        elif self._link is not None:
            try:
                self._link.send(gate.SETPOINT, bytes(setpoint))
            except gate.Ended as e:
                raise _gate_error(e) from None
        return self._sequence

    def verdict(self, sequence: int, timeout_s: float = 1.0) -> None:
        """Waits for the verdict on command `sequence` (on the daemon's `replied` event); raises
        `Refused` or `DaemonRestarted` if it is not an acceptance."""
        deadline = time.monotonic() + timeout_s
        if self._link is not None:
            answer = _gate_verdict(self._link, sequence, deadline)
            if answer is None:
                raise Timeout(f"no verdict from fingerd on command {sequence}")
            return _outcome(answer, self.instance)
        ports = self._ports()
        while (reply := ports.take(sequence)) is None:
            if time.monotonic() >= deadline:
                raise Timeout(f"no verdict from fingerd on command {sequence}")
            self._sleep_until_woken(deadline)
        _outcome(reply, self.instance)

    def refusals(self) -> None:
        """Raises the first refusal among the verdicts that have arrived, if any (a restart first)."""
        if self._link is not None:
            try:
                self._link.poll()
            except gate.Ended as e:
                raise _gate_error(e) from None
            replies = list(self._link.replies)
            self._link.replies.clear()
        else:
            ports = self._ports()
            ports.collect()
            replies = list(ports.answered)
            ports.answered.clear()
        for reply in replies:
            if reply.reason_code == Reason.DAEMON_RESTARTED:
                _outcome(reply, self.instance)
        for reply in replies:
            _outcome(reply, self.instance)

    def command(self, finger: str, kind: Kind, value: float = 0.0, priority: int = 1, lease_ms: int = 0) -> None:
        """Sends a command and waits for its verdict."""
        self.verdict(self.send(finger, kind, value, priority, lease_ms))

    def set(self, finger: str, angle_deg: float, priority: int = 1, lease_ms: int = 0) -> None:
        """Takes `finger` to `angle_deg` (it stays there until replaced, or for `lease_ms`)."""
        self.command(finger, Kind.ANGLE, angle_deg, priority, lease_ms)

    def set_pressure(self, finger: str, pressure_kpa: float, priority: int = 1, lease_ms: int = 0) -> None:
        """Holds `finger`'s chamber at `pressure_kpa` gauge, whatever its angle map says."""
        self.command(finger, Kind.PRESSURE, pressure_kpa, priority, lease_ms)

    def vent(self, finger: Optional[str] = None) -> None:
        """Vents `finger`, or every finger."""
        for name in [finger] if finger is not None else [f.name for f in self.fingers]:
            self.command(name, Kind.VENT, priority=255)

    def release(self, finger: str, priority: int = 1) -> None:
        """Gives `finger` up: it goes to its safe action."""
        self.command(finger, Kind.RELEASE, priority=priority)

    def clear_fault(self, finger: str) -> None:
        """Clears `finger`'s latched faults (they latch again if their cause remains)."""
        self.command(finger, Kind.CLEAR_FAULT, priority=255)

    def stream(
        self, finger: str, value: float, priority: int = 1, lease_ms: int = 250, kind: Kind = Kind.ANGLE
    ) -> "LeasedStream":
        """Holds `finger` at `value` (degrees, or kPa for `Kind.PRESSURE`) under a lease that a
        thread renews; use it as a context manager, change the target with `set`."""
        return LeasedStream(self, finger, value, priority, lease_ms, kind)

    # --- telemetry and events ---------------------------------------------------------------

    def telemetry(self, timeout_s: Optional[float] = None) -> Iterator[wire.Telemetry]:
        """Every telemetry sample from now on (copies; see docs/ipc.md), until `timeout_s` passes
        without one (None: forever). Raises as `check_daemon` does when the daemon restarts or goes,
        and `DaemonRestarted` at a sample of another run (its cycle not after the last)."""
        receive = self._telemetry_source()
        last = time.monotonic()
        last_cycle = -1
        while True:
            value = receive()
            if value is None:
                self.check_daemon()
                if timeout_s is not None and time.monotonic() - last > timeout_s:
                    return
                time.sleep(0.0005)
                continue
            last = time.monotonic()
            if value.cycle <= last_cycle:
                raise DaemonRestarted(f"fingerd on {self.instance!r} restarted: its telemetry counts cycles anew")
            last_cycle = value.cycle
            yield value

    def _telemetry_source(self) -> Callable[[], Optional[wire.Telemetry]]:
        """A function that returns the next telemetry sample (a copy), or None if none has come."""
        if self._link is not None:
            link = self._link.again()
            link.send(gate.WATCH_TELEMETRY)

            def through_gate() -> Optional[wire.Telemetry]:
                if not link.telemetry:
                    try:
                        link.poll()
                    except gate.Ended as e:
                        raise _gate_error(e) from None
                return link.telemetry.popleft() if link.telemetry else None

            return through_gate
        subscriber = (
            _service(self._node, "telemetry").publish_subscribe(wire.Telemetry).open().subscriber_builder().create()
        )

        def over_ipc() -> Optional[wire.Telemetry]:
            sample = subscriber.receive()
            if sample is None:
                return None
            value = _copy(sample.payload(), wire.Telemetry)
            sample.delete()
            return value

        return over_ipc

    def events(self, timeout_s: float) -> list[int]:
        """The daemon's events (`Event` ids) that arrive within `timeout_s`."""
        if self._link is not None:
            if not hasattr(self, "_events_link"):
                self._events_link = self._link.again()
            deadline = time.monotonic() + max(timeout_s, 0.0)
            try:
                self._events_link.poll()
                while not self._events_link.events and time.monotonic() < deadline:
                    self._events_link.sleep(deadline)
            except gate.Ended as e:
                raise _gate_error(e) from None
            ids = list(self._events_link.events)
            self._events_link.events.clear()
            return ids
        if not hasattr(self, "_listener"):
            self._listener = _service(self._node, "events").event().open().listener_builder().create()
        if timeout_s <= 0:
            # A zero timeout would block: iceoryx2 waits for ever on it.
            return [e.id.as_value for e in self._listener.try_wait()]
        return [e.id.as_value for e in self._listener.timed_wait(iox2.Duration.from_secs_f64(timeout_s))]


def to_arrays(samples: list[wire.Telemetry]) -> dict[str, Any]:
    """Telemetry samples as numpy arrays: `cycle` and `t_s` (N), and per-finger fields (N × fingers)."""
    import numpy as np

    count = samples[0].finger_count if samples else 0
    out = {
        "cycle": np.array([s.cycle for s in samples], dtype=np.uint64),
        "t_s": np.array([s.t_ns * 1e-9 for s in samples]),
        "wake_latency_us": np.array([s.timing.wake_latency_ns / 1e3 for s in samples]),
    }
    for field in (
        "setpoint_deg",
        "plan_deg",
        "theta_est_deg",
        "theta_true_deg",
        "p_ref_kpa",
        "p_meas_kpa",
        "leak_ratio",
    ):
        out[field] = np.array([[getattr(s.finger[i], field) for i in range(count)] for s in samples]).reshape(-1, count)
    for field in ("k1", "k2", "mode", "faults"):
        out[field] = np.array([[getattr(s.finger[i], field) for i in range(count)] for s in samples]).reshape(-1, count)
    return out


class LeasedStream:
    """A finger held under a lease that a thread of its own renews (with its own connection,
    since iceoryx2 ports stay on their thread). Leaving the `with` block releases the finger."""

    def __init__(self, hand: Hand, finger: str, value: float, priority: int, lease_ms: int, kind: Kind) -> None:
        if lease_ms <= 0:
            raise ValueError("a stream needs a lease (lease_ms > 0)")
        self.finger = finger
        self._target = value
        self._stop = threading.Event()
        self._started = threading.Event()
        self.failure: Optional[SoftfingerError] = None
        args = (hand.instance, hand.epoch, finger, priority, lease_ms, kind)
        self._thread = threading.Thread(target=self._run, args=args, name=f"lease-{finger}", daemon=True)
        self._thread.start()
        self._started.wait()
        if self.failure is not None:
            raise self.failure

    def _run(self, instance: str, epoch: int, finger: str, priority: int, lease_ms: int, kind: Kind) -> None:
        try:
            hand = Hand(instance, epoch=epoch)
            sent = self._target
            hand.command(finger, kind, sent, priority, lease_ms)
        except SoftfingerError as e:
            self.failure = e
            self._started.set()
            return
        self._started.set()
        renew_s = lease_ms / 4e3
        last = time.monotonic()
        try:
            while not self._stop.wait(0.002):
                target = self._target
                hand.check_daemon()
                if target != sent or time.monotonic() - last >= renew_s:
                    hand.refusals()
                    hand.send(finger, kind, target, priority, lease_ms)
                    sent, last = target, time.monotonic()
            hand.command(finger, Kind.RELEASE, priority=priority)
        except SoftfingerError as e:
            self.failure = e

    def set(self, value: float) -> None:
        """A new target: degrees, or kPa for a pressure stream."""
        if self.failure is not None:
            raise self.failure
        self._target = value

    def close(self) -> None:
        """Stops renewing and releases the finger (it goes to its safe action)."""
        self._stop.set()
        self._thread.join()
        if self.failure is not None:
            raise self.failure

    def __enter__(self) -> "LeasedStream":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
