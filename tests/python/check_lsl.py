#!/usr/bin/env python3
"""graspdb and liblsl (pylsl from PyPI) both ways, end to end with the binary:

- a pylsl outlet (4 float32 channels at 100 Hz, known values and timestamps) and a pylsl
  marker outlet run while `graspdb record` records a config with two `lsl` devices and
  `[lsl] outlets = true`;
- meanwhile a pylsl inlet reads the box's tracker outlet;
- the session's /eeg/samples must hold the sent values with their own LSL timestamps, and
  stamps = timestamp + measured offset on the session clock (one machine: offset < 1 ms);
  /stim/markers the markers; /eeg/clock the time-correction rounds;
- the inlet must have received the tracker's stations (7 values each), time correction < 1 ms.

    python3 tests/python/check_lsl.py --bin target/debug/graspdb

Uses pylsl, mcap and mcap-ros2-support. Discovery is by unicast on this machine
(LSLAPICFG: ResolveScope = machine, KnownPeers = {127.0.0.1}), so no multicast is needed.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from emulator_config import emulated, emulated_tracker

HERE = os.path.dirname(os.path.abspath(__file__))
PEER = os.path.join(HERE, "lsl_peer.py")

CONFIG = emulated_tracker("tracker", [(1, "thumb"), (2, "index"), (6, "object")], "rate_hz = 240.0") + emulated(
    "glove", "glove5dt", "rate_hz = 75.0"
) + """
[[devices]]
name = "eeg"
kind = "lsl"
stream_name = "ci-eeg"
channel_count = 4
channel_format = "float32"
time_correction_interval_ms = 2000

[[devices]]
name = "stim"
kind = "lsl"
stream_type = "Markers"
source_id = "ci-stim"

[lsl]
outlets = true
"""


def fail(msg):
    print("check_lsl: FAIL: " + msg)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/debug/graspdb")
    ap.add_argument("--seconds", type=float, default=8.0)
    args = ap.parse_args()
    work = tempfile.mkdtemp(prefix="check_lsl")
    env = dict(os.environ, LSLAPICFG=os.path.join(work, "lsl_api.cfg"))
    subprocess.run([sys.executable, PEER, "config", "--out", env["LSLAPICFG"]], check=True)
    cfg = os.path.join(work, "graspdb.toml")
    with open(cfg, "w") as f:
        f.write(CONFIG)
    sent_path = os.path.join(work, "sent.json")
    marks_path = os.path.join(work, "marks.json")
    got_path = os.path.join(work, "got.json")
    secs = args.seconds
    eeg = subprocess.Popen([sys.executable, PEER, "outlet", "--name", "ci-eeg", "--channels", "4", "--rate", "100",
                            "--seconds", str(secs + 3), "--out", sent_path], env=env)
    stim = subprocess.Popen([sys.executable, PEER, "outlet", "--name", "ci-stim", "--type", "Markers", "--source-id",
                             "ci-stim", "--format", "string", "--channels", "1", "--rate", "4", "--seconds",
                             str(secs + 3), "--out", marks_path], env=env)
    time.sleep(1.0)
    rec = subprocess.Popen([args.bin, "--data-dir", os.path.join(work, "data"), "--config", cfg, "--json", "record",
                            "--scenario", "lsl", "--subject", "ci", "--duration", "%ds" % secs],
                           stdout=subprocess.PIPE, env=env)
    time.sleep(2.0)
    inlet = subprocess.run([sys.executable, PEER, "inlet", "--name", "tracker", "--seconds", "3", "--min", "200",
                            "--out", got_path], env=env)
    out, _ = rec.communicate(timeout=secs + 60)
    if rec.returncode != 0:
        fail("graspdb record exited %s" % rec.returncode)
    eeg.wait(timeout=60)
    stim.wait(timeout=60)
    if inlet.returncode != 0:
        fail("the pylsl inlet did not receive the box's tracker outlet")
    got = json.load(open(got_path))
    if got["channel_count"] != 21:
        fail("tracker outlet has %s channels, want 3 stations x 7" % got["channel_count"])
    if abs(got["time_correction"]) > 0.001:
        fail("time correction to the box %.6f s on one machine" % got["time_correction"])
    n_in = len(got["samples"])

    result = json.loads(out)
    path = result["file"]
    sent = {s["timestamp"]: s["values"] for s in json.load(open(sent_path))["samples"]}
    marks = {s["timestamp"]: s["values"][0] for s in json.load(open(marks_path))["samples"]}
    samples, clocks, markers = [], 0, []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            if channel.topic == "/eeg/samples":
                samples.append(msg)
            elif channel.topic == "/eeg/clock":
                clocks += 1
            elif channel.topic == "/stim/markers":
                markers.append(msg)
    if len(samples) < 0.8 * secs * 100:
        fail("%d EEG samples recorded in %.0f s at 100 Hz" % (len(samples), secs))
    utc_minus_lsl = time.time() - time.clock_gettime(time.CLOCK_MONOTONIC)
    worst = 0.0
    for m in samples:
        values = sent.get(m.lsl_timestamp)
        if values is None:
            fail("a recorded sample with a timestamp the outlet never sent: %r" % m.lsl_timestamp)
        if list(m.values) != values:
            fail("values %r, sent %r" % (list(m.values), values))
        if abs(m.time_correction) > 0.001:
            fail("offset %.6f s on one machine" % m.time_correction)
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        worst = max(worst, abs(stamp - utc_minus_lsl - m.lsl_timestamp))
    if worst > 0.002:
        fail("stamps differ from the LSL times by up to %.3f ms" % (worst * 1e3))
    if clocks < 2:
        fail("%d time-correction rounds on /eeg/clock" % clocks)
    if len(markers) < secs * 4 * 0.6:
        fail("%d markers recorded" % len(markers))
    for e in markers:
        if e.kind != "lsl_marker" or not e.detail.startswith("marker-"):
            fail("marker event %r" % e)
    print("check_lsl: ok: %d EEG samples (values and timestamps as sent, stamps within %.1f us), %d markers, "
          "%d clock rounds; pylsl inlet got %d tracker samples, time correction %.1f us"
          % (len(samples), worst * 1e6, len(markers), clocks, n_in, got["time_correction"] * 1e6))


if __name__ == "__main__":
    main()
