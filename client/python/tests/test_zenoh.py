"""`softfinger-zenoh` between a real fingerd and remote clients, each a Zenoh session of its own on
loopback (PyPI's `eclipse-zenoh`, not the project's code), under user-password authentication: a
remote setpoint reaches its angle; a remote subscriber receives every telemetry message; a remote
client killed mid-stream leaves its finger vented within its lease; a user off the allow list,
and everyone on a read-only bridge, is refused by Zenoh's access control; a setpoint without a
lease is refused with the reason; over mutual TLS, only an allowed certificate commands."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Iterator

import pytest
import zenoh

import softfinger
from softfinger import Mode
from test_client import LIVE_TOLERANCE_DEG, REPO, Daemon, daemon, wait_for  # noqa: F401  (the fixture)

BRIDGE = Path(os.environ.get("SOFTFINGER_ZENOH", REPO / "target" / "debug" / "softfinger-zenoh"))
EXAMPLE = REPO / "client" / "python" / "examples" / "zenoh_remote.py"
USERS = {"planner": "planner-secret", "viewer": "viewer-secret"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class Bridge:
    """`softfinger-zenoh` for `instance` on a free loopback port, as a process of its own."""

    def __init__(self, instance: str, tmp: Path, allow: list[str], rate_hz: float = 100.0, extra: str = "") -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        (tmp / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
        (tmp / "zenoh.json5").write_text(
            json.dumps({"transport": {"auth": {"usrpwd": {"dictionary_file": str(tmp / "users.txt")}}}})
        )
        (tmp / "bridge.toml").write_text(
            f'instance = "{instance}"\n{extra}[zenoh]\nlisten = ["{self.endpoint}"]\nconfig_file = "{tmp / "zenoh.json5"}"\n'
            f"[telemetry]\nrate_hz = {rate_hz}\n[commands]\nallow_usernames = {json.dumps(allow)}\nmax_lease_ms = 500\n"
        )
        self.process = subprocess.Popen(
            [str(BRIDGE), "--config", str(tmp / "bridge.toml")], stderr=subprocess.PIPE, text=True
        )
        assert self.process.stderr is not None
        line = self.process.stderr.readline()
        assert "softfinger-zenoh: instance" in line, line

    def stop(self) -> None:
        self.process.terminate()
        assert self.process.wait(timeout=10) == 0, "the bridge stops cleanly on SIGTERM"


@pytest.fixture
def bridges(daemon: Daemon) -> Iterator[list[Bridge]]:  # noqa: F811
    assert BRIDGE.exists(), f"build softfinger-zenoh first ({BRIDGE})"
    started: list[Bridge] = []
    yield started
    for bridge in started:
        bridge.stop()


def remote(bridge: Bridge, user: str | None) -> zenoh.Session:
    """A second Zenoh session, as a remote machine's, connected to the bridge."""
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps([bridge.endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    if user is not None:
        config.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": USERS[user]}))
    return zenoh.open(config)


class Collector:
    """Every JSON message on a key expression, in order."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.messages: list[dict[str, Any]] = []
        self.lock = threading.Lock()
        self.subscriber = session.declare_subscriber(key, self.add)

    def add(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.messages.append(json.loads(sample.payload.to_string()))

    def snapshot(self) -> list[dict[str, Any]]:
        with self.lock:
            return list(self.messages)


def stream(session: zenoh.Session, instance: str, command: dict[str, Any], seconds: float) -> None:
    """Puts `command` on the index finger's setpoint key at 50 Hz for `seconds`."""
    publisher = session.declare_publisher(f"softfinger/{instance}/setpoint/index")
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        publisher.put(json.dumps(command))
        time.sleep(0.02)


def test_a_remote_setpoint_reaches_its_angle(daemon: Daemon, bridges: list[Bridge], tmp_path: Path) -> None:  # noqa: F811
    hand = daemon.connect()
    bridges.append(Bridge(daemon.instance, tmp_path, allow=["planner"]))
    with remote(bridges[0], "planner") as s:
        telemetry = Collector(s, f"softfinger/{daemon.instance}/telemetry/index")
        stream(s, daemon.instance, {"client": "planner-1", "angle_deg": 30.0, "lease_ms": 300}, 3.0)
        last = telemetry.snapshot()[-1]
    assert abs(last["theta_est_deg"] - 30.0) < LIVE_TOLERANCE_DEG, last
    assert abs(last["setpoint_deg"] - 30.0) < 1e-9 and last["mode_name"] == "tracking", last
    index = hand.index("index")
    assert hand.status().fingers[index].owner_client_id != 0, "a client of the daemon holds it"


def test_a_remote_subscriber_receives_every_telemetry_message(
    daemon: Daemon,  # noqa: F811
    bridges: list[Bridge],
    tmp_path: Path,
) -> None:
    daemon.connect()
    bridges.append(Bridge(daemon.instance, tmp_path, allow=[], rate_hz=100.0))
    root = f"softfinger/{daemon.instance}"
    with remote(bridges[0], "viewer") as s:
        fingers = {name: Collector(s, f"{root}/telemetry/{name}") for name in ["thumb", "index", "little"]}
        status = Collector(s, f"{root}/status")
        loop = Collector(s, f"{root}/loop")
        time.sleep(3.0)
    for name, collector in fingers.items():
        messages = collector.snapshot()
        seqs = [m["seq"] for m in messages]
        assert 250 <= len(seqs) <= 350, f"{name}: {len(seqs)} messages in 3 s at 100 Hz"
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), f"{name}: a message was lost"
        assert {"theta_est_deg", "setpoint_deg", "p_meas_kpa", "k1", "k2", "mode_name", "wall_ns"} <= set(messages[0])
    assert 250 <= len(loop.snapshot()) <= 350
    statuses = status.snapshot()
    assert len(statuses) >= 20 and statuses[-1]["rate_hz"] > 0, f"{len(statuses)} statuses in 3 s (10 Hz)"


def test_a_killed_remote_client_leaves_its_finger_vented_within_its_lease(
    daemon: Daemon,  # noqa: F811
    bridges: list[Bridge],
    tmp_path: Path,
) -> None:
    hand = daemon.connect()
    index = hand.index("index")
    bridges.append(Bridge(daemon.instance, tmp_path, allow=["planner"]))
    lease_ms = 250
    client = subprocess.Popen(
        [sys.executable, str(EXAMPLE), "--connect", bridges[0].endpoint, "--instance", daemon.instance,
         "--user", "planner", "--password", USERS["planner"], "--angle-deg", "30", "--lease-ms", str(lease_ms),
         "--duration-s", "60"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert client.stdout is not None and "setpoint" in client.stdout.readline()
        wait_for(hand, "index tracking the remote stream", lambda st: st.finger[index].mode == Mode.TRACKING, timeout_s=5.0)
        killed = time.monotonic()
        client.kill()
        client.wait()
        vented = wait_for(hand, "index vented", lambda st: st.finger[index].mode == Mode.VENTED)
        after_s = time.monotonic() - killed
    finally:
        client.kill()
    assert vented.finger[index].faults & softfinger.LEASE_EXPIRED, "it was the lease that ended"
    assert after_s < lease_ms / 1e3 + 0.5, f"vented {after_s:.3f} s after SIGKILL (lease {lease_ms} ms)"


def accepted(hand: softfinger.Hand) -> int:
    return int(hand.status().fingers[hand.index("index")].setpoints_accepted)


def test_a_user_off_the_allow_list_is_refused(daemon: Daemon, bridges: list[Bridge], tmp_path: Path) -> None:  # noqa: F811
    hand = daemon.connect()
    bridges.append(Bridge(daemon.instance, tmp_path, allow=["planner"]))
    before = accepted(hand)
    with remote(bridges[0], "viewer") as s:
        telemetry = Collector(s, f"softfinger/{daemon.instance}/telemetry/index")
        stream(s, daemon.instance, {"client": "viewer", "angle_deg": 30.0, "lease_ms": 300}, 1.0)
        assert len(telemetry.snapshot()) > 50, "the viewer still reads"
    time.sleep(0.3)
    assert accepted(hand) == before, "no setpoint of the viewer reached the daemon"
    assert hand.status().fingers[hand.index("index")].mode == Mode.VENTED
    with remote(bridges[0], None) as s:
        anonymous = Collector(s, f"softfinger/{daemon.instance}/telemetry/index")
        time.sleep(0.5)
        assert anonymous.snapshot() == [], "a session without credentials is not let in at all"


def test_a_read_only_bridge_takes_no_setpoints(daemon: Daemon, bridges: list[Bridge], tmp_path: Path) -> None:  # noqa: F811
    hand = daemon.connect()
    bridges.append(Bridge(daemon.instance, tmp_path, allow=[]))
    before = accepted(hand)
    with remote(bridges[0], "planner") as s:
        stream(s, daemon.instance, {"client": "planner", "angle_deg": 30.0, "lease_ms": 300}, 1.0)
    time.sleep(0.3)
    assert accepted(hand) == before


def test_a_setpoint_without_a_lease_is_refused_with_the_reason(
    daemon: Daemon,  # noqa: F811
    bridges: list[Bridge],
    tmp_path: Path,
) -> None:
    hand = daemon.connect()
    bridges.append(Bridge(daemon.instance, tmp_path, allow=["planner"]))
    before = accepted(hand)
    with remote(bridges[0], "planner") as s:
        refused = Collector(s, f"softfinger/{daemon.instance}/refused/planner")
        stream(s, daemon.instance, {"client": "planner", "angle_deg": 30.0}, 0.5)
        stream(s, daemon.instance, {"client": "planner", "angle_deg": 1e6, "lease_ms": 300}, 0.3)
        time.sleep(0.2)
        reasons = {m["reason"] for m in refused.snapshot()}
    assert "a remote setpoint needs a lease_ms of 1 to 500 (it had 0)" in reasons, reasons
    assert any("refused by fingerd (code 3)" in r for r in reasons), reasons
    assert accepted(hand) == before


def certificates(tmp: Path, names: list[str]) -> None:
    """A test CA and, signed by it, a certificate and key per name (for localhost and 127.0.0.1)."""

    def openssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=tmp, check=True, capture_output=True)

    key = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    openssl("req", "-x509", *key, "-keyout", "ca.key", "-out", "ca.pem", "-days", "2", "-subj", "/CN=test-ca")
    (tmp / "san.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    for name in names:
        openssl("req", *key, "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}")
        openssl("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
                "-out", f"{name}.pem", "-days", "2", "-extfile", "san.cnf")


def test_over_mutual_tls_only_an_allowed_certificate_commands(daemon: Daemon, tmp_path: Path) -> None:  # noqa: F811
    """The TLS setup of docs/zenoh.md: the bridge listens on tls/ with its certificate and asks for
    the client's (mTLS); the allow list names certificates' common names."""
    daemon.connect()
    certificates(tmp_path, ["localhost", "planner", "stranger"])
    endpoint = f"tls/localhost:{free_port()}"
    tls = {"root_ca_certificate": str(tmp_path / "ca.pem"), "enable_mtls": True}
    (tmp_path / "zenoh.json5").write_text(json.dumps({"transport": {"link": {"tls": {
        **tls, "listen_private_key": str(tmp_path / "localhost.key"),
        "listen_certificate": str(tmp_path / "localhost.pem"),
    }}}}))
    (tmp_path / "bridge.toml").write_text(
        f'instance = "{daemon.instance}"\n[zenoh]\nlisten = ["{endpoint}"]\nconfig_file = "{tmp_path / "zenoh.json5"}"\n'
        '[commands]\nallow_cert_common_names = ["planner"]\n'
    )
    bridge = subprocess.Popen([str(BRIDGE), "--config", str(tmp_path / "bridge.toml")], stderr=subprocess.PIPE, text=True)
    try:
        assert bridge.stderr is not None and "on Zenoh" in bridge.stderr.readline()
        outcome = {}
        for name in ["stranger", "planner"]:
            config = zenoh.Config()
            config.insert_json5("connect/endpoints", json.dumps([endpoint]))
            config.insert_json5("scouting/multicast/enabled", "false")
            config.insert_json5("transport/link/tls", json.dumps({
                **tls, "connect_private_key": str(tmp_path / f"{name}.key"),
                "connect_certificate": str(tmp_path / f"{name}.pem"),
            }))
            with zenoh.open(config) as s:
                telemetry = Collector(s, f"softfinger/{daemon.instance}/telemetry/index")
                stream(s, daemon.instance, {"client": name, "angle_deg": 25.0, "lease_ms": 300}, 2.0)
                outcome[name] = telemetry.snapshot()
        assert len(outcome["stranger"]) > 50, "the stranger reads over TLS"
        assert outcome["stranger"][-1]["setpoint_deg"] is None or outcome["stranger"][-1]["setpoint_deg"] != 25.0
        assert abs(outcome["planner"][-1]["theta_est_deg"] - 25.0) < LIVE_TOLERANCE_DEG, outcome["planner"][-1]
    finally:
        bridge.terminate()
        bridge.wait(timeout=10)


def test_as_ros2_strings_a_ros2_reader_decodes_the_messages(
    daemon: Daemon,  # noqa: F811
    bridges: list[Bridge],
    tmp_path: Path,
) -> None:
    """With `message_format = "ros2-string"` every message is a CDR std_msgs/msg/String, as read and
    written by PyPI's `rosbags` (not the project's code), and a setpoint in that form is obeyed."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    daemon.connect()
    bridges.append(Bridge(daemon.instance, tmp_path, allow=["planner"], extra='message_format = "ros2-string"\n'))
    root = f"softfinger/{daemon.instance}"
    received: list[bytes] = []
    with remote(bridges[0], "planner") as s:
        s.declare_subscriber(f"{root}/status", lambda sample: received.append(sample.payload.to_bytes()))
        telemetry: list[dict[str, Any]] = []
        s.declare_subscriber(
            f"{root}/telemetry/index",
            lambda sample: telemetry.append(
                json.loads(store.deserialize_cdr(sample.payload.to_bytes(), "std_msgs/msg/String").data)
            ),
        )
        String = store.types["std_msgs/msg/String"]
        command = json.dumps({"client": "ros", "angle_deg": 20.0, "lease_ms": 300})
        publisher = s.declare_publisher(f"{root}/setpoint/index")
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            publisher.put(bytes(store.serialize_cdr(String(data=command), "std_msgs/msg/String")))
            time.sleep(0.02)
    status = json.loads(store.deserialize_cdr(received[-1], "std_msgs/msg/String").data)
    assert status["rate_hz"] > 0 and len(received) >= 15
    assert abs(telemetry[-1]["theta_est_deg"] - 20.0) < LIVE_TOLERANCE_DEG, telemetry[-1]
