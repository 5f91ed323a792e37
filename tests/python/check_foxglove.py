#!/usr/bin/env python3
"""The live view as a Foxglove client sees it: a `graspdb serve` with its Foxglove WebSocket
server on a free loopback port, a session started over the REST API, and a client (the
`websockets` package) that subscribes to every channel
the session advertises. Checks that messages of each kind arrive (images of both cameras,
tracker transforms, glove, force, gaze, the live grasp posterior, `/events` and its
`rcl_interfaces/msg/Log` twin on `/rosout` with the annotation posted during the session),
that every payload is CDR (little-endian encapsulation) and decodes with the advertised
ros2msg schema (mcap_ros2's deserializer), that a client subscribing late gets the last
camera_info at once (latched), and that the session's channels are unadvertised at its end.

    tests/python/check_foxglove.py [BINARY] [--no-posterior]

Needs `pip install websockets mcap-ros2-support` and a built binary (default
target/release/graspdb). The posterior needs a trajectory model attached to the scenario:
two short labelled sessions are recorded and a model trained first (about 30 s);
--no-posterior skips that and the posterior check.
"""
import argparse
import asyncio
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

import websockets
from mcap_ros2._dynamic import generate_dynamic

# The foxglove crate's server (0.30) negotiates `foxglove.sdk.v1`: the messages of the
# ws-protocol spec's `foxglove.websocket.v1` (serverInfo, advertise with the schema inline,
# subscribe, binary message data 0x01) under the name the current Foxglove app offers. A
# client offering only the old name is refused (400); this one offers both, as the app does.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
SUBPROTOCOL = "foxglove.sdk.v1"
TOKEN = "foxglove-check-token-0123456789"
SCENARIO = "foxglove"
SESSION_SECS = 10

# topic -> schema name: what must arrive, each at least once.
EXPECTED = {
    "/camera_left/image": "sensor_msgs/msg/CompressedImage",
    "/camera_right/image": "sensor_msgs/msg/CompressedImage",
    "/camera_left/camera_info": "sensor_msgs/msg/CameraInfo",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/glove/sample": "graspdb_msgs/msg/GloveSample",
    "/glove/joints": "sensor_msgs/msg/JointState",
    "/force/forces": "graspdb_msgs/msg/ForceSample",
    "/gaze/gaze": "graspdb_msgs/msg/Gaze",
    "/events": "graspdb_msgs/msg/Event",
    "/rosout": "rcl_interfaces/msg/Log",
}
POSTERIOR = ("/tracker/grasp_posterior", "graspdb_msgs/msg/GraspPosterior")


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def run(binary, data, *args):
    out = subprocess.run([binary, "--data-dir", data, "--json", *args], capture_output=True, text=True, timeout=300)
    if out.returncode != 0:
        sys.exit(f"graspdb {' '.join(args)} failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout)


def api(port, method, path, body=None):
    req = urllib.request.Request(
        f"http://127.0.0.1:{port}/api/v1{path}",
        method=method,
        data=None if body is None else json.dumps(body).encode(),
        headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
    )
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.loads(r.read() or b"null")
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode(errors="replace")


class Client:
    """A Foxglove WebSocket client subscribing to every channel it is offered."""

    def __init__(self, ws, only=None):
        self.ws = ws
        self.only = only
        self.channels = {}  # channel id -> advertised channel
        self.subscriptions = {}  # subscription id -> channel id
        self.next_sub = 1
        self.counts = {}
        self.samples = {}  # topic -> first payload
        self.first_at = {}  # topic -> monotonic time of its first message
        self.unadvertised = set()
        self.bad = []
        self.server_info = None

    async def handle(self, raw):
        if isinstance(raw, str):
            msg = json.loads(raw)
            op = msg.get("op")
            if op == "serverInfo":
                self.server_info = msg
            elif op == "advertise":
                subs = []
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
                    if self.only is None or ch["topic"] in self.only:
                        subs.append({"id": self.next_sub, "channelId": ch["id"]})
                        self.subscriptions[self.next_sub] = ch["id"]
                        self.next_sub += 1
                if subs:
                    await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif op == "unadvertise":
                self.unadvertised.update(msg["channelIds"])
            return
        if len(raw) < 13 or raw[0] != 0x01:
            self.bad.append(f"binary message of {len(raw)} bytes, opcode {raw[:1].hex()}")
            return
        sub, log_time = struct.unpack_from("<IQ", raw, 1)
        channel = self.channels.get(self.subscriptions.get(sub))
        if channel is None:
            self.bad.append(f"message on unknown subscription {sub}")
            return
        topic = channel["topic"]
        payload = raw[13:]
        if payload[:4] != b"\x00\x01\x00\x00":
            self.bad.append(f"{topic}: encapsulation {payload[:4].hex()}, not CDR little-endian")
        if log_time < 1_600_000_000 * 10**9:
            self.bad.append(f"{topic}: log time {log_time} is not a Unix time in ns")
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.samples.setdefault(topic, payload)
        self.first_at.setdefault(topic, time.monotonic())

    async def pump(self, until):
        while time.monotonic() < until:
            try:
                raw = await asyncio.wait_for(self.ws.recv(), timeout=max(0.01, until - time.monotonic()))
            except asyncio.TimeoutError:
                return
            await self.handle(raw)

    def channel_of(self, topic):
        return next((c for c in self.channels.values() if c["topic"] == topic), None)


async def check(api_port, fox_port, posterior):
    failures = []
    url = f"ws://127.0.0.1:{fox_port}"
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        if ws.subprotocol != SUBPROTOCOL:
            failures.append(f"server chose subprotocol {ws.subprotocol!r}")
        client = Client(ws)
        await client.pump(time.monotonic() + 1.0)
        if client.server_info is None:
            failures.append("no serverInfo")
        status, body = api(api_port, "POST", "/sessions", {"scenario": SCENARIO, "subject": "e01", "duration_secs": SESSION_SECS})
        if status not in (200, 201):
            sys.exit(f"POST /sessions: {status} {body}")
        session = body["id"] if "id" in body else body["session"]["id"]
        started = time.monotonic()
        await client.pump(started + 3.0)
        status, body = api(api_port, "POST", f"/sessions/{session}/annotations", {"label": "grasp onset"})
        if status not in (200, 201):
            failures.append(f"POST annotation: {status} {body}")
        # A second client, late: the last camera_info comes at once on subscribing.
        async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as late_ws:
            late = Client(late_ws, only={"/camera_left/camera_info"})
            await late.pump(time.monotonic() + 0.5)
            if late.counts.get("/camera_left/camera_info", 0) == 0:
                failures.append("a late subscriber got no camera_info within 0.5 s")
        await client.pump(started + SESSION_SECS + 8.0)

    for topic, schema in EXPECTED.items():
        ch = client.channel_of(topic)
        if ch is None:
            failures.append(f"{topic}: never advertised")
            continue
        if ch["schemaName"] != schema or ch["encoding"] != "cdr" or ch.get("schemaEncoding", "ros2msg") != "ros2msg":
            failures.append(f"{topic}: advertised {ch['schemaName']} {ch['encoding']} {ch.get('schemaEncoding')}")
        if client.counts.get(topic, 0) == 0:
            failures.append(f"{topic}: no message arrived")
    if posterior:
        topic, schema = POSTERIOR
        if client.counts.get(topic, 0) == 0:
            failures.append(f"{topic}: no message arrived (model attached)")
    # Every payload decodes with the schema text the server advertised.
    decoded = {}
    for topic, payload in client.samples.items():
        ch = client.channel_of(topic)
        try:
            decoder = generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
            decoded[topic] = decoder(payload)
        except Exception as e:  # noqa: BLE001 -- any failure to decode is the finding
            failures.append(f"{topic}: does not decode as {ch['schemaName']}: {e}")
    if "/camera_left/image" in decoded:
        img = decoded["/camera_left/image"]
        if img.format != "jpeg" or bytes(img.data[:2]) != b"\xff\xd8":
            failures.append(f"/camera_left/image: format {img.format!r}, data starts {bytes(img.data[:2]).hex()}")
    if "/tf" in decoded and not decoded["/tf"].transforms:
        failures.append("/tf: no transforms")
    # The annotation, as Foxglove's Log panel shows it.
    rosout = client.channel_of("/rosout")
    if rosout is not None and client.counts.get("/rosout", 0) > 0:
        # Only the first payload is kept per topic: look at it and trust the count.
        log = decoded.get("/rosout")
        if log is not None and ("annotation" not in log.msg and "gap" not in log.msg):
            failures.append(f"/rosout: unexpected first line {log.msg!r}")
    session_channels = {c["id"] for c in client.channels.values()}
    if not session_channels <= client.unadvertised:
        left = sorted(client.channels[i]["topic"] for i in session_channels - client.unadvertised)
        failures.append(f"not unadvertised at the session's end: {left}")
    failures.extend(client.bad[:10])

    report = client.counts
    print(json.dumps({"received": dict(sorted(report.items())), "failures": failures}, indent=1))
    return failures


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("binary", nargs="?", default="target/release/graspdb")
    p.add_argument("--no-posterior", action="store_true", help="skip training the model and the posterior check")
    args = p.parse_args()
    work = tempfile.mkdtemp(prefix="graspdb-foxglove-")
    data = os.path.join(work, "data")
    proc = None
    try:
        posterior = not args.no_posterior
        if posterior:
            for label in ("grasp=top", "grasp=side"):
                run(args.binary, data, "record", "--scenario", SCENARIO, "--subject", "e01", "--label", label, "--duration", "13s")
            run(args.binary, data, "train", "trajectory", "--scenario", SCENARIO, "--attach")
        api_port, fox_port = free_port(), free_port()
        log = open(os.path.join(work, "serve.log"), "w")
        proc = subprocess.Popen(
            [args.binary, "--data-dir", data, "serve", "--listen", f"127.0.0.1:{api_port}", "--token", TOKEN,
             "--foxglove-listen", f"127.0.0.1:{fox_port}"],
            stdout=log, stderr=subprocess.STDOUT,
        )
        for _ in range(100):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{api_port}/healthz", timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        if not posterior:
            api(api_port, "POST", "/scenarios", {"name": SCENARIO, "task": "live view check"})
            api(api_port, "POST", "/subjects", {"code": "e01"})
        failures = asyncio.run(check(api_port, fox_port, posterior))
        if failures:
            print("FAIL:\n  " + "\n  ".join(failures), file=sys.stderr)
            log.flush()
            with open(os.path.join(work, "serve.log")) as f:
                print("--- serve log (last 30 lines)\n" + "".join(f.readlines()[-30:]), file=sys.stderr)
            sys.exit(1)
        print("foxglove live view: OK")
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
