"""The Zenoh hop alone: two Python `eclipse-zenoh` sessions on loopback, one echoing what the other
puts (express), 500 round trips 5 ms apart. Usage: python bench/zenoh_ping.py [PORT]"""

from __future__ import annotations

import json
import sys
import threading
import time

import zenoh


def config(listen: str | None = None, connect: str | None = None) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        c.insert_json5("listen/endpoints", json.dumps([listen]))
    if connect:
        c.insert_json5("connect/endpoints", json.dumps([connect]))
    return c


def main() -> None:
    endpoint = f"tcp/127.0.0.1:{sys.argv[1] if len(sys.argv) > 1 else 17460}"
    with zenoh.open(config(listen=endpoint)) as a, zenoh.open(config(connect=endpoint)) as b:
        pong = a.declare_publisher("pong", express=True)
        a.declare_subscriber("ping", lambda s: pong.put(s.payload))
        back = threading.Event()
        b.declare_subscriber("pong", lambda s: back.set())
        ping = b.declare_publisher("ping", express=True)
        time.sleep(1)
        rtts_us = []
        for _ in range(500):
            back.clear()
            t = time.perf_counter_ns()
            ping.put(b"x")
            if back.wait(1):
                rtts_us.append((time.perf_counter_ns() - t) / 1e3)
            time.sleep(0.005)
        rtts_us.sort()
        n = len(rtts_us)
        print(f"zenoh round trip µs ({n} of 500): p50 {rtts_us[n // 2]:.0f} p99 {rtts_us[int(0.99 * n)]:.0f}")


if __name__ == "__main__":
    main()
