"""A Foxglove WebSocket client that subscribes to every channel of `fingerctl foxglove` and counts
what it receives for DURATION_S. Usage: python bench/foxglove_subscriber.py URL DURATION_S"""

from __future__ import annotations

import asyncio
import json
import sys

import websockets


async def main(url: str, duration_s: float) -> None:
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:
        await ws.recv()
        channels = json.loads(await ws.recv())["channels"]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": c["id"], "channelId": c["id"]} for c in channels
        ]}))
        count = 0
        end = asyncio.get_running_loop().time() + duration_s
        while (left := end - asyncio.get_running_loop().time()) > 0:
            try:
                message = await asyncio.wait_for(ws.recv(), left)
            except asyncio.TimeoutError:
                break
            count += isinstance(message, bytes)
        print(f"foxglove subscriber: {count} messages from {len(channels)} channels in {duration_s:.0f} s")


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1], float(sys.argv[2])))
