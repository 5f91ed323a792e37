#!/usr/bin/env python3
"""A pylsl peer for graspdb's LSL tests: an outlet with known values and times, or an inlet
that records what a stream sends. liblsl (in pylsl's wheel) is the reference implementation.

  lsl_peer.py outlet --name N --type T --channels C --rate R --seconds S --out sent.json
                     [--format float32|double64|string] [--pause-at K --pause-secs P]
  lsl_peer.py inlet --name N --seconds S --out got.json

The outlet's sample k has values [k + 0.25 * c for each channel c] (strings: "marker-k") and
timestamp local_clock() at the push minus --age seconds (a known acquisition time before the
push). With --pause-at the outlet is destroyed after K samples and a new one (new uid, same
name and source id) is created after P seconds: a stream that vanishes and returns.
The inlet writes each sample's timestamp, values and the time correction liblsl measured.
Use LSLAPICFG (see write_config) so discovery works without multicast.
"""
import argparse
import json
import math
import os
import sys
import time

CONFIG = """[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
[lab]
KnownPeers = {127.0.0.1}
"""


def write_config(path):
    with open(path, "w") as f:
        f.write(CONFIG)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["outlet", "inlet", "config"])
    ap.add_argument("--name", default="pyeeg")
    ap.add_argument("--type", default="EEG")
    ap.add_argument("--source-id", default="pyeeg-1")
    ap.add_argument("--channels", type=int, default=4)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--format", default="float32")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--age", type=float, default=0.010)
    ap.add_argument("--pause-at", type=int, default=-1)
    ap.add_argument("--pause-secs", type=float, default=1.5)
    ap.add_argument("--min", type=int, default=1)
    ap.add_argument("--wait-consumer", type=float, default=0.0)
    ap.add_argument("--out")
    args = ap.parse_args()
    if args.mode == "config":
        write_config(args.out)
        return 0
    if "LSLAPICFG" not in os.environ:
        print("set LSLAPICFG (lsl_peer.py config --out FILE writes one)", file=sys.stderr)
    import pylsl

    if args.mode == "outlet":
        fmt = {"float32": pylsl.cf_float32, "double64": pylsl.cf_double64, "string": pylsl.cf_string}[args.format]

        def make():
            info = pylsl.StreamInfo(args.name, args.type, args.channels, args.rate, fmt, args.source_id)
            return pylsl.StreamOutlet(info)

        outlet = make()
        if args.wait_consumer > 0:
            outlet.wait_for_consumers(args.wait_consumer)
        sent = []
        period = 1.0 / args.rate if args.rate > 0 else 0.1
        n = int(args.seconds / period)
        start = time.monotonic()
        for k in range(n):
            if k == args.pause_at:
                del outlet
                time.sleep(args.pause_secs)
                outlet = make()
                start += args.pause_secs
            target = start + k * period
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if args.format == "string":
                values = ["marker-%d" % k] * args.channels
            else:
                values = [k + 0.25 * c for c in range(args.channels)]
            ts = pylsl.local_clock() - args.age
            outlet.push_sample(values, ts)
            sent.append({"k": k, "timestamp": ts, "values": values})
        time.sleep(0.5)
        print(json.dumps({"sent": len(sent)}), flush=True)
        if args.out:
            with open(args.out, "w") as f:
                json.dump({"samples": sent}, f)
        return 0

    streams = pylsl.resolve_byprop("name", args.name, 1, 10.0)
    if not streams:
        print("no stream named %r" % args.name, file=sys.stderr)
        return 2
    inlet = pylsl.StreamInlet(streams[0])
    info = inlet.info(5.0)
    got = []
    deadline = time.monotonic() + args.seconds
    correction = None
    try:
        correction = inlet.time_correction(5.0)
    except Exception as e:
        print("time correction: %s" % e, file=sys.stderr)
    while time.monotonic() < deadline:
        sample, ts = inlet.pull_sample(0.2)
        if ts is not None:
            # A missing value (the gaze outlet sends NaN without a fix) is null: strict JSON.
            values = [None if isinstance(x, float) and math.isnan(x) else x for x in sample]
            got.append({"timestamp": ts, "values": values, "received": pylsl.local_clock()})
    try:
        correction = inlet.time_correction(5.0)
    except Exception as e:  # the outlet may be gone by now (the session ended)
        print("time correction: %s" % e, file=sys.stderr)
    result = {
        "name": info.name(),
        "type": info.type(),
        "channel_count": info.channel_count(),
        "source_id": info.source_id(),
        "nominal_srate": info.nominal_srate(),
        "time_correction": correction,
        "desc": info.as_xml(),
        "samples": got,
    }
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, allow_nan=False)
    print(json.dumps({"received": len(got), "time_correction": correction}), flush=True)
    return 0 if len(got) >= args.min else 1


if __name__ == "__main__":
    sys.exit(main())
