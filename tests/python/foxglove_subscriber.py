#!/usr/bin/env python3
"""A Foxglove WebSocket client that subscribes to every channel it is offered, for a while,
and prints how many messages and bytes it received (JSON). Used by benches/foxglove_live.sh.

    tests/python/foxglove_subscriber.py HOST:PORT SECONDS
"""
import asyncio
import json
import sys
import time

import websockets


async def main(addr, secs):
    received = {"messages": 0, "bytes": 0, "topics": {}}
    channels, subs, next_sub = {}, {}, 1
    async with websockets.connect(f"ws://{addr}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None) as ws:
        end = time.monotonic() + secs
        while time.monotonic() < end:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - time.monotonic()))
            except asyncio.TimeoutError:
                break
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch["topic"]
                        new.append({"id": next_sub, "channelId": ch["id"]})
                        subs[next_sub] = ch["id"]
                        next_sub += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if raw[:1] == b"\x01" and len(raw) >= 13:
                sub = int.from_bytes(raw[1:5], "little")
                topic = channels.get(subs.get(sub), "?")
                received["messages"] += 1
                received["bytes"] += len(raw) - 13
                received["topics"][topic] = received["topics"].get(topic, 0) + 1
    print(json.dumps(received))


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1], float(sys.argv[2])))
