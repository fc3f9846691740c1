"""A remote client of the hand over Zenoh, on PyPI's `eclipse-zenoh` alone (no iceoryx2, no
softfinger package): it connects to a `softfinger-zenoh` bridge, streams an angle to one finger
under a lease, and prints that finger's telemetry as it arrives.

    pip install eclipse-zenoh==1.10.2
    python zenoh_remote.py --connect tcp/PI:7447 --user planner --password SECRET \\
        --finger index --angle-deg 30 --duration-s 5

Without --angle-deg it only watches. Each setpoint carries a lease: if this process dies or its
network goes, the finger falls to its safe action (it vents) within the lease.
"""

from __future__ import annotations

import argparse
import json
import queue
import time

import zenoh


def session(connect: str, user: str | None, password: str | None) -> zenoh.Session:
    """A peer session that connects to the bridge's endpoint (and finds nothing by multicast)."""
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps([connect]))
    config.insert_json5("scouting/multicast/enabled", "false")
    if user is not None:
        config.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password or ""}))
    return zenoh.open(config)


def number(value: object, width: int = 7) -> str:
    """A telemetry number (null where the daemon has none, as NaN)."""
    return f"{value:{width}.2f}" if isinstance(value, (int, float)) else "—".rjust(width)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the bridge's endpoint")
    parser.add_argument("--instance", default="softfinger", help="the daemon's instance")
    parser.add_argument("--user", help="Zenoh user (user-password authentication)")
    parser.add_argument("--password")
    parser.add_argument("--client", default="remote-py", help="this client's name, for the arbitration")
    parser.add_argument("--finger", default="index")
    parser.add_argument("--angle-deg", type=float, help="stream this angle (else only watch)")
    parser.add_argument("--lease-ms", type=int, default=300)
    parser.add_argument("--rate-hz", type=float, default=50.0, help="setpoints per second")
    parser.add_argument("--duration-s", type=float, default=5.0)
    args = parser.parse_args()

    root = f"softfinger/{args.instance}"
    telemetry: queue.Queue[dict[str, object]] = queue.Queue()
    with session(args.connect, args.user, args.password) as s:
        s.declare_subscriber(
            f"{root}/telemetry/{args.finger}", lambda sample: telemetry.put(json.loads(sample.payload.to_string()))
        )
        s.declare_subscriber(
            f"{root}/refused/{args.client}", lambda sample: print("refused:", sample.payload.to_string(), flush=True)
        )
        setpoints = s.declare_publisher(f"{root}/setpoint/{args.finger}")
        command = {"client": args.client, "angle_deg": args.angle_deg, "lease_ms": args.lease_ms}
        period_s = 1.0 / args.rate_hz
        end = time.monotonic() + args.duration_s
        next_send = time.monotonic()
        while time.monotonic() < end:
            if args.angle_deg is not None and time.monotonic() >= next_send:
                setpoints.put(json.dumps(command))
                next_send += period_s
            try:
                message = telemetry.get(timeout=max(0.0, min(period_s, end - time.monotonic())))
            except queue.Empty:
                continue
            print(
                f"{number(message['t_s'], 9)} s  setpoint {number(message['setpoint_deg'])}°"
                f"  angle {number(message['theta_est_deg'])}°  pressure {number(message['p_meas_kpa'])} kPa"
                f"  {message['mode_name']}",
                flush=True,
            )


if __name__ == "__main__":
    main()
