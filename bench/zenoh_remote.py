"""A remote Zenoh session against `softfinger-zenoh`, for the bench: subscribes to every key of the
instance and counts the messages and the gaps in each key's `seq` (a gap is a message lost); with
FINGER, also sends a new angle to that finger every 20 ms and times, on the daemon's own
telemetry (the softfinger package, same machine, same clock), how long each takes from the put to
the first loop cycle that acts on it.
Usage: python bench/zenoh_remote.py ENDPOINT INSTANCE USER PASSWORD DURATION_S [FINGER OUT_CSV]"""

from __future__ import annotations

import json
import sys
import threading
import time

import zenoh


class Counter:
    """Messages per key and the gaps in their `seq`."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.last: dict[str, int] = {}
        self.messages = 0
        self.lost = 0

    def add(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if "/setpoint/" in key:
            return  # this session's own setpoints
        seq = int(json.loads(sample.payload.to_string())["seq"])
        with self.lock:
            self.messages += 1
            if key in self.last and seq != self.last[key] + 1:
                self.lost += max(0, seq - self.last[key] - 1)
            self.last[key] = seq


def latency(session: zenoh.Session, instance: str, finger: str, duration_s: float, out: str) -> None:
    import softfinger
    from python_latency import setpoint_latency

    publisher = session.declare_publisher(f"softfinger/{instance}/setpoint/{finger}", express=True)

    def send(angle: float) -> None:
        publisher.put(json.dumps({"client": "bench", "angle_deg": angle, "lease_ms": 500}))

    setpoint_latency(softfinger.connect(instance), finger, send, duration_s, out, "zenoh")


def main() -> None:
    endpoint, instance, user, password, duration_s = sys.argv[1:6]
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
    counter = Counter()
    with zenoh.open(config) as session:
        session.declare_subscriber(f"softfinger/{instance}/**", counter.add)
        if len(sys.argv) > 7:
            latency(session, instance, sys.argv[6], float(duration_s), sys.argv[7])
        else:
            time.sleep(float(duration_s))
    print(f"zenoh subscriber: {counter.messages} messages on {len(counter.last)} keys, {counter.lost} lost")


if __name__ == "__main__":
    main()
