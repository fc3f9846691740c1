"""`fingerctl foxglove` against a WebSocket client that speaks Foxglove's protocol (written here on
PyPI's `websockets`, not the project's code): the channels it advertises, JSON messages at the
requested rate on a subscription, commands refused unless `--allow-commands`, and with it a
published setpoint that reaches its angle through the daemon's arbitration, a priority above 100
refused, and the finger free once the bridge is gone."""

from __future__ import annotations

import asyncio
import json
import struct
import subprocess
import time
from typing import Any, Iterator

import pytest
import websockets

from test_client import LIVE_TOLERANCE_DEG, REPO, Daemon, daemon, eventually  # noqa: F401  (the fixture)
from test_mcap import FINGERCTL


class Bridge:
    """`fingerctl foxglove` on a free port, as a process of its own."""

    def __init__(self, instance: str, *args: str) -> None:
        self.process = subprocess.Popen(
            [str(FINGERCTL), "--instance", instance, "foxglove", "--port", "0", *args],
            stderr=subprocess.PIPE,
            text=True,
        )
        assert self.process.stderr is not None
        line = self.process.stderr.readline()
        assert "ws://127.0.0.1:" in line, line
        self.url = line[line.index("ws://") :].split()[0]

    def stop(self) -> None:
        self.process.kill()
        self.process.wait()


@pytest.fixture
def bridges(daemon: Daemon) -> Iterator[list[Bridge]]:  # noqa: F811
    started: list[Bridge] = []
    yield started
    for bridge in started:
        bridge.stop()


async def session(url: str, topics: list[str], command: dict[str, Any] | None, seconds: float) -> dict[str, Any]:
    """Connects, subscribes to `topics`, publishes `command` on /softfinger/command if given, and
    collects messages for `seconds`."""
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:
        info = json.loads(await asyncio.wait_for(ws.recv(), 5))
        advertise = json.loads(await asyncio.wait_for(ws.recv(), 5))
        assert (info["op"], advertise["op"]) == ("serverInfo", "advertise")
        channels = {c["topic"]: c for c in advertise["channels"]}
        subscriptions = {i: topic for i, topic in enumerate(topics, start=1)}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": channels[topic]["id"]} for i, topic in subscriptions.items()
        ]}))
        if command is not None:
            await ws.send(json.dumps({"op": "advertise", "channels": [
                {"id": 1, "topic": "/softfinger/command", "encoding": "json", "schemaName": "softfinger.Command"}
            ]}))
            await ws.send(b"\x01" + struct.pack("<I", 1) + json.dumps(command).encode())
        received: dict[str, list[Any]] = {topic: [] for topic in topics}
        texts: list[dict[str, Any]] = []
        end = asyncio.get_running_loop().time() + seconds
        while (left := end - asyncio.get_running_loop().time()) > 0:
            try:
                message = await asyncio.wait_for(ws.recv(), left)
            except asyncio.TimeoutError:
                break
            if isinstance(message, bytes):
                opcode, subscription, _log_time = struct.unpack("<BIQ", message[:13])
                assert opcode == 1
                received[subscriptions[subscription]].append(json.loads(message[13:]))
            else:
                texts.append(json.loads(message))
        return {"info": info, "channels": channels, "received": received, "texts": texts}


def test_foxglove_sees_every_finger_at_its_rate_and_commands_only_when_allowed(
    daemon: Daemon, bridges: list[Bridge]  # noqa: F811
) -> None:
    hand = daemon.connect()
    names = [f.name for f in hand.fingers]
    bridges.append(Bridge(daemon.instance, "--rate-hz", "100"))
    watched = asyncio.run(session(bridges[0].url, ["/softfinger/index/telemetry", "/softfinger/status"], None, 2.0))
    for name in names:
        channel = watched["channels"][f"/softfinger/{name}/telemetry"]
        assert (channel["encoding"], channel["schemaEncoding"]) == ("json", "jsonschema")
        assert json.loads(channel["schema"])["title"] == "softfinger.FingerTelemetry"
    for topic in ["/softfinger/loop", "/softfinger/events", "/softfinger/command_reply"]:
        assert topic in watched["channels"]
    index = watched["received"]["/softfinger/index/telemetry"]
    assert 150 <= len(index) <= 250, f"{len(index)} messages in 2 s at 100 Hz"
    assert {"setpoint_deg", "theta_est_deg", "theta_true_deg", "p_meas_kpa", "k1", "k2", "mode_name"} <= set(index[-1])
    assert len(watched["received"]["/softfinger/status"]) >= 10, "status at 10 Hz"
    # Every plot of the repository's layout names a topic the bridge advertises and a field it sends.
    layout = json.loads((REPO / "docs" / "foxglove-layout.json").read_text())
    for panel in layout["configById"].values():
        for path in panel["paths"]:
            topic, field = path["value"].rsplit(".", 1)
            assert topic in watched["channels"], path
            assert topic != "/softfinger/index/telemetry" or field in index[-1], path
    assert "clientPublish" not in watched["info"]["capabilities"]

    # Read-only by default: a published command moves nothing.
    refused = asyncio.run(session(bridges[0].url, ["/softfinger/command_reply"], {"finger": "index", "angle_deg": 30.0}, 1.0))
    assert refused["received"]["/softfinger/command_reply"] == [], "no command was taken"
    assert hand.status().fingers[hand.index("index")].owner_client_id == 0, "a read-only bridge commanded nothing"

    bridges.append(Bridge(daemon.instance, "--allow-commands"))
    commanded = asyncio.run(session(
        bridges[1].url, ["/softfinger/command_reply"], {"finger": "index", "angle_deg": 30.0, "priority": 2}, 1.5
    ))
    replies = commanded["received"]["/softfinger/command_reply"]
    assert replies and replies[0]["accepted"], replies
    i = hand.index("index")
    assert eventually(lambda: hand.status().fingers[i].owner_priority == 2, 3.0), "through the arbitration"
    deadline = time.monotonic() + 10
    for sample in hand.telemetry(timeout_s=1.0):
        if abs(sample.finger[i].theta_true_deg - 30.0) < LIVE_TOLERANCE_DEG or time.monotonic() > deadline:
            break
    assert abs(sample.finger[i].theta_true_deg - 30.0) < LIVE_TOLERANCE_DEG, "the published setpoint reached its angle"

    # No higher than priority 100 from Foxglove; and the finger is the bridge's only while it runs.
    outranking = asyncio.run(session(
        bridges[1].url, ["/softfinger/command_reply"], {"finger": "index", "angle_deg": 20.0, "priority": 255}, 1.0
    ))
    replies = outranking["received"]["/softfinger/command_reply"]
    assert replies and not replies[0]["accepted"] and "above 100" in replies[0]["reason"], replies
    refused = asyncio.run(session(
        bridges[1].url, ["/softfinger/command_reply"], {"finger": "index", "angle_deg": 500.0, "priority": 2}, 1.0
    ))
    replies = refused["received"]["/softfinger/command_reply"]
    assert replies and not replies[0]["accepted"], replies
    time.sleep(0.5)
    assert hand.status().fingers[i].owner_priority == 2, "the held setpoint stands, two leases after a refusal"
    bridges[1].stop()
    stopped = time.monotonic()
    assert eventually(lambda: hand.status().fingers[i].owner_client_id == 0, 3.0), "the hold ends with the bridge"
    print(f"index released {time.monotonic() - stopped:.3f} s after the bridge was killed (lease 0.25 s)")
