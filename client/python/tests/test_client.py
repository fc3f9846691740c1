"""The Python client against a real fingerd (the simulated hand), each test under an instance of
its own: a setpoint reaches its angle and holds, bad commands are refused with their codes, a
killed streaming process's finger vents within its lease, a restarted daemon refuses the old
connection, and a stream and a telemetry reader stop when their daemon is killed. The same cases as the Rust client's tests (daemon/tests/daemon.rs)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import iceoryx2 as iox2
import pytest

import softfinger
from softfinger import Event, Mode, Reason

REPO = Path(__file__).resolve().parents[3]
FINGERD = Path(os.environ.get("SOFTFINGER_FINGERD", REPO / "target" / "debug" / "fingerd"))
# How close a live daemon's finger must come to its setpoint, deg: a loose bound of liveness that a
# wrong wiring or law misses whatever the host's load (precision is asserted in virtual time, by the
# Rust tests; these print theirs).
LIVE_TOLERANCE_DEG = 2.0


class Daemon:
    """`fingerd run` on the built-in simulated hand, as a process of its own."""

    def __init__(self, instance: str) -> None:
        self.instance = instance
        self.process = subprocess.Popen(
            [str(FINGERD), "run", "--instance", instance], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )

    def connect(self) -> softfinger.Hand:
        deadline = time.monotonic() + 10
        while True:
            try:
                return softfinger.connect(self.instance)
            except softfinger.SoftfingerError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def kill(self) -> None:
        self.process.kill()
        self.process.wait()

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()
                raise


@pytest.fixture
def daemon(request: pytest.FixtureRequest) -> Iterator[Daemon]:
    assert FINGERD.exists(), f"build fingerd first ({FINGERD})"
    d = Daemon(f"py{os.getpid()}_{request.node.name[5:20]}")
    yield d
    d.stop()


def wait_for(
    hand: softfinger.Hand,
    what: str,
    done: Callable[[softfinger.Telemetry], bool],
    consecutive: int = 1,
    timeout_s: float = 10,
) -> softfinger.Telemetry:
    """The sample that completes `consecutive` samples in a row for which `done` holds."""
    deadline = time.monotonic() + timeout_s
    run = 0
    for sample in hand.telemetry(timeout_s=1.0):
        run = run + 1 if done(sample) else 0
        if run >= consecutive:
            return sample
        if time.monotonic() > deadline:
            break
    raise AssertionError(f"never: {what}")


def test_a_setpoint_reaches_its_angle_and_holds(daemon: Daemon) -> None:
    hand = daemon.connect()
    assert [f.name for f in hand.fingers] == ["thumb", "index", "middle", "ring", "little"]
    index = hand.index("index")
    started = time.monotonic()
    hand.set("index", 30.0)
    wait_for(
        hand, "index at 30°", lambda s: abs(s.finger[index].theta_true_deg - 30.0) < LIVE_TOLERANCE_DEG, consecutive=500
    )
    reached_s = time.monotonic() - started
    samples = []
    for sample in hand.telemetry(timeout_s=1.0):
        samples.append(sample)
        if len(samples) == 2500:
            break
    arrays = softfinger.to_arrays(samples)
    held = arrays["theta_true_deg"][:, index]
    print(f"FIGURE live daemon from Python: index held 30° within {abs(held - 30.0).max():.4f}° over 0.5 s")
    assert abs(held - 30.0).max() < LIVE_TOLERANCE_DEG, f"held within the live tolerance for 0.5 s (settled in {reached_s:.2f} s)"
    cycles = arrays["cycle"]
    assert (cycles[1:] - cycles[:-1] == 1).all(), "no cycle skipped by a reader that keeps up"
    mine = lambda: hand.status().fingers[index].owner_client_id == hand.client_id  # noqa: E731
    assert eventually(mine) and hand.status().fingers[index].mode == Mode.TRACKING


def test_bad_commands_are_refused_with_their_codes(daemon: Daemon) -> None:
    hand = daemon.connect()
    cases = [
        (lambda: hand.set("index", 95.0), Reason.OUT_OF_LIMITS),
        (lambda: hand.set("index", math.nan), Reason.NOT_A_NUMBER),
        (lambda: hand.set("pinky", 10.0), Reason.UNKNOWN_FINGER),
        (lambda: hand.set_pressure("index", 900.0), Reason.OUT_OF_LIMITS),
        (lambda: hand.command("index", 42), Reason.UNKNOWN_KIND),
    ]
    for command, code in cases:
        with pytest.raises(softfinger.Refused) as refused:
            command()
        assert refused.value.code == code, refused.value.reason
    hand.set("ring", 40.0, priority=5)
    other = daemon.connect()
    with pytest.raises(softfinger.Refused) as refused:
        other.set("ring", 10.0, priority=2)
    assert refused.value.code == Reason.LOWER_PRIORITY
    other.vent("ring")
    ring = hand.index("ring")
    assert eventually(lambda: hand.status().fingers[ring].owner_client_id == 0), "anyone may vent"


def eventually(condition: Callable[[], bool], timeout_s: float = 2.0) -> bool:
    """Whether `condition` holds within `timeout_s` (the status is published every 100 ms)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


STREAMER = """
import sys, time, softfinger
hand = softfinger.connect(sys.argv[1])
with hand.stream("index", 30.0, lease_ms=250) as stream:
    print("streaming", flush=True)
    while True:
        time.sleep(0.01)
"""


def test_a_killed_streaming_process_lets_its_finger_vent_within_its_lease(daemon: Daemon) -> None:
    hand = daemon.connect()
    index = hand.index("index")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    streamer = subprocess.Popen(
        [sys.executable, "-c", STREAMER, daemon.instance], stdout=subprocess.PIPE, env=env, text=True
    )
    assert streamer.stdout is not None and streamer.stdout.readline().strip() == "streaming"
    wait_for(hand, "index tracking the stream", lambda s: s.finger[index].mode == Mode.TRACKING)
    killed = time.monotonic()
    streamer.kill()
    streamer.wait()
    vented = wait_for(hand, "index vented", lambda s: s.finger[index].mode == Mode.VENTED)
    after_s = time.monotonic() - killed
    assert vented.finger[index].faults & softfinger.LEASE_EXPIRED, "it was the lease that ended"
    assert after_s < 0.25 + 0.5, f"vented {after_s:.3f} s after SIGKILL (lease 0.25 s)"


def test_a_restarted_daemon_refuses_the_old_connection(daemon: Daemon) -> None:
    hand = daemon.connect()
    first_epoch = hand.epoch
    hand.set("thumb", 20.0)
    hand.events(0.0)
    daemon.kill()
    second = Daemon(daemon.instance)
    try:
        fresh = second.connect()
        assert fresh.epoch != first_epoch
        seen: list[int] = []
        deadline = time.monotonic() + 5
        while Event.STARTED not in seen and time.monotonic() < deadline:
            seen += hand.events(0.2)
        assert Event.STARTED in seen, f"the old connection heard the new daemon start: {seen}"
        assert eventually(hand.daemon_restarted)
        with pytest.raises(softfinger.DaemonRestarted):
            hand.set("thumb", 25.0)
        thumb = fresh.status().fingers[fresh.index("thumb")]
        assert thumb.mode == Mode.VENTED and thumb.setpoints_accepted == 0, "nobody commanded the new daemon"
        fresh.set("thumb", 25.0)
        wait_for(fresh, "thumb at 25° on the new daemon", lambda s: abs(s.finger[0].theta_est_deg - 25.0) < LIVE_TOLERANCE_DEG, 500)
    finally:
        second.stop()


def test_a_stream_and_a_telemetry_reader_stop_when_their_daemon_is_killed(daemon: Daemon) -> None:
    hand = daemon.connect()
    stream = hand.stream("thumb", 20.0)
    wait_for(hand, "the stream holds thumb", lambda s: abs(s.finger[0].theta_est_deg - 20.0) < LIVE_TOLERANCE_DEG)
    samples = hand.telemetry(timeout_s=5.0)
    next(samples)
    daemon.kill()
    killed = time.monotonic()
    with pytest.raises(softfinger.DaemonGone):
        for _ in samples:
            pass
    noticed_s = time.monotonic() - killed
    deadline = time.monotonic() + 5
    while stream.failure is None and time.monotonic() < deadline:
        time.sleep(0.01)
    stream_s = time.monotonic() - killed
    print(f"noticed the killed daemon: telemetry {noticed_s:.3f} s, stream {stream_s:.3f} s after SIGKILL")
    # Liveness on a loaded host: a client notices within the 250 ms of silence it allows and a look.
    assert noticed_s < 3.0 and stream_s < 3.0
    with pytest.raises(softfinger.DaemonGone):
        stream.close()


def test_a_commander_vents_with_every_status_and_telemetry_slot_taken(daemon: Daemon) -> None:
    first = daemon.connect()
    watchers = [first] + [daemon.connect() for _ in range(15)]
    streams = [hand.telemetry(timeout_s=5.0) for hand in watchers]
    for samples in streams:
        next(samples)
    with pytest.raises(iox2.SubscriberCreateError):
        softfinger.connect(daemon.instance)
    commander = softfinger.Commander(daemon.instance)
    commander.set("index", 30.0, priority=3)
    index = first.index("index")
    assert eventually(lambda: first.status().fingers[index].owner_priority == 3, 3.0), "set through the crowd"
    commander.vent()
    assert eventually(
        lambda: all(f.mode == Mode.VENTED and f.owner_client_id == 0 for f in first.status().fingers), 3.0
    ), "one vent of every finger"
    with pytest.raises(softfinger.Refused) as refused:
        commander.set("index", 500.0)
    assert refused.value.code == Reason.OUT_OF_LIMITS


def test_the_daemon_serves_its_configuration(daemon: Daemon) -> None:
    tomllib = pytest.importorskip("tomllib")
    hand = daemon.connect()
    config = tomllib.loads(hand.config_toml())
    assert [f["name"] for f in config["finger"]] == [f.name for f in hand.fingers]
    assert config["loop"]["rate_hz"] == hand.status().rate_hz


def test_no_daemon_is_named(daemon: Daemon) -> None:
    with pytest.raises(softfinger.NoDaemon):
        softfinger.connect(f"{daemon.instance}x")
    with pytest.raises(ValueError):
        softfinger.connect("a/b")
