#!/usr/bin/env python3
"""Reads a graspdb derived posture file with the off-the-shelf Python readers and checks it.

Uses only `mcap` and `mcap-ros2-support` from PyPI (indexed mode: summary and message
indexes needed). Every message must decode through its ros2msg schema as
`graspdb_msgs/msg/PostureResult`, lie on `/posture/<camera topic>`, and be consistent
(a class with its probability among the model's classes, or an error).

    python3 tests/python/check_derived.py DERIVED.mcap --session SESSION.mcap [--expect N]

With --session, every result must point at a frame of that session: same topic, same
sequence number, same log time and a stamp equal to the frame's header stamp.
"""
import argparse
import math
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def frames_of(path):
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if schema.name == "sensor_msgs/msg/CompressedImage":
                stamp = decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec
                out[(channel.topic, message.sequence)] = (message.log_time, stamp)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--session", help="the session's own MCAP file, to match results to frames")
    ap.add_argument("--expect", type=int, help="number of results expected")
    args = ap.parse_args()
    failures = []
    frames = frames_of(args.session) if args.session else None
    per_topic = Counter()
    classes = Counter()
    n = 0
    with open(args.file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            print("FAIL: no summary section")
            return 1
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        if meta.get("derived", {}).get("kind") != "posture":
            failures.append(f"metadata 'derived' missing or not posture: {meta}")
        for schema, channel, message, r in reader.iter_decoded_messages():
            n += 1
            if schema.name != "graspdb_msgs/msg/PostureResult":
                failures.append(f"{channel.topic}: schema {schema.name}")
                continue
            if channel.topic != "/posture/" + r.source_topic.lstrip("/"):
                failures.append(f"{channel.topic} carries results of {r.source_topic}")
            per_topic[channel.topic] += 1
            if r.ok:
                classes[r.class_name] += 1
                if r.class_name not in r.classes or len(r.probabilities) != len(r.classes):
                    failures.append(f"seq {message.sequence}: class {r.class_name!r} / {r.classes} / {r.probabilities}")
                elif abs(r.probabilities[r.classes.index(r.class_name)] - r.probability) > 1e-12:
                    failures.append(f"seq {message.sequence}: probability {r.probability} vs {r.probabilities}")
                if abs(sum(r.probabilities) - 1.0) > 1e-6 or not 0.0 <= r.orientation_deg <= 180.0:
                    failures.append(f"seq {message.sequence}: {list(r.probabilities)}, {r.orientation_deg} deg")
            elif not r.error or r.class_name or not math.isnan(r.orientation_deg):
                failures.append(f"seq {message.sequence}: not ok but class {r.class_name!r}, error {r.error!r}")
            if frames is not None:
                key = (r.source_topic, r.source_sequence)
                stamp = r.header.stamp.sec * 1_000_000_000 + r.header.stamp.nanosec
                if key not in frames:
                    failures.append(f"no frame {key} in the session")
                else:
                    log, fstamp = frames[key]
                    if message.log_time != log or (r.ok and stamp != fstamp):
                        failures.append(f"{key}: log {message.log_time} vs {log}, stamp {stamp} vs {fstamp}")
    if n == 0:
        failures.append("no messages")
    if args.expect is not None and n != args.expect:
        failures.append(f"{n} results, expected {args.expect}")
    print(f"{n} posture results on {dict(per_topic)}; classes {dict(classes)}")
    for msg in failures[:20]:
        print("FAIL:", msg)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
