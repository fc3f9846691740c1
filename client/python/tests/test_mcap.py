"""`fingerctl record --out FILE.mcap`, read back with a reader this project did not write (PyPI's
`mcap`): a channel with a JSON schema per finger's telemetry, the loop's timing, status and events;
as many messages on every finger's channel as samples recorded, none lost; the configuration in
effect as an attachment, and the hand in the metadata."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader

from test_client import REPO, Daemon, daemon  # noqa: F401  (the fixture)

FINGERCTL = Path(os.environ.get("SOFTFINGER_FINGERCTL", REPO / "target" / "debug" / "fingerctl"))


def test_an_mcap_recording_reads_back_with_its_schemas_and_counts(daemon: Daemon, tmp_path: Path) -> None:  # noqa: F811
    hand = daemon.connect()
    hand.set("index", 30.0)
    out = tmp_path / "hand.mcap"
    recorded = subprocess.run(
        [str(FINGERCTL), "--instance", daemon.instance, "record", "--duration-s", "1", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert recorded.returncode == 0, recorded.stderr
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {c.topic: c for c in summary.channels.values()}
        fingers = [f.name for f in hand.fingers]
        expected = [f"/softfinger/{name}/telemetry" for name in fingers]
        expected += ["/softfinger/loop", "/softfinger/status", "/softfinger/events"]
        assert sorted(topics) == sorted(expected)
        for channel in topics.values():
            schema = summary.schemas[channel.schema_id]
            assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
            assert json.loads(schema.data)["type"] == "object"
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        samples = int(metadata["softfinger.recording"]["samples"])
        assert metadata["softfinger.recording"]["lost"] == "0"
        assert metadata["softfinger"]["fingers"] == ",".join(fingers)
        assert samples > 3000, f"{samples} samples in 1 s at 5 kHz"
        counts = summary.statistics.channel_message_counts
        for topic in expected[:-2]:
            assert counts[topics[topic].id] == samples, topic
        assert counts.get(topics["/softfinger/status"].id, 0) >= 5, "status at 10 Hz"
        cycles = [json.loads(m.data)["cycle"] for _, _, m in reader.iter_messages(topics=["/softfinger/loop"])]
        assert all(b - a == 1 for a, b in zip(cycles, cycles[1:])), "every cycle, in order"
        index = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/softfinger/index/telemetry"])]
        assert abs(index[-1]["setpoint_deg"] - 30.0) < 1e-9 and index[-1]["mode_name"] == "tracking"
        attachments = {a.name: a for a in reader.iter_attachments()}
        config = attachments["config.toml"]
        assert config.media_type == "application/toml"
        parsed = pytest.importorskip("tomllib").loads(config.data.decode())
        assert [f["name"] for f in parsed["finger"]] == fingers
