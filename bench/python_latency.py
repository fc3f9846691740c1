"""Setpoint → loop latency from the Python client: every 20 ms a new angle for one finger, and the
time from just before sending it to the first telemetry sample (the loop cycle) acting on it.
Usage: python bench/python_latency.py INSTANCE FINGER DURATION_S OUT_CSV"""

from __future__ import annotations

import sys
import time
from typing import Callable

import softfinger


def setpoint_latency(
    hand: softfinger.Hand,
    finger: str,
    send: Callable[[float], None],
    duration_s: float,
    out: str,
    label: str,
    after_each: Callable[[], object] = lambda: None,
) -> None:
    """Sends an angle through `send` every 20 ms for `duration_s`, times each to the first loop
    cycle acting on it on `hand`'s telemetry (then calls `after_each`), writes the times (µs) to
    `out` and prints p50/p99."""
    index = hand.index(finger)
    subscriber = hand.telemetry(timeout_s=2.0)
    latencies_us: list[float] = []
    toggle = False
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        toggle = not toggle
        angle = 30.5 if toggle else 30.0
        sent_ns = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
        send(angle)
        for sample in subscriber:
            if sample.t_ns >= sent_ns and abs(sample.finger[index].setpoint_deg - angle) < 1e-9:
                latencies_us.append((sample.t_ns - sent_ns) / 1e3)
                break
        after_each()
        next_at = time.monotonic() + 0.02
        for sample in subscriber:
            if time.monotonic() >= next_at:
                break
    with open(out, "w") as f:
        f.writelines(f"{us:.1f}\n" for us in latencies_us)
    latencies_us.sort()
    n = len(latencies_us)
    pick = lambda q: latencies_us[min(n - 1, int(q * n))]  # noqa: E731
    print(f"{label} setpoint → loop µs ({n} setpoints): p50 {pick(0.5):.0f} p99 {pick(0.99):.0f} max {latencies_us[-1]:.0f}")


def main() -> None:
    instance, finger, duration_s, out = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
    hand = softfinger.connect(instance)
    hand.set(finger, 30.0)

    def send(angle: float) -> None:
        hand.send(finger, softfinger.Kind.ANGLE, angle)

    setpoint_latency(hand, finger, send, duration_s, out, "python", after_each=hand.refusals)


if __name__ == "__main__":
    main()
