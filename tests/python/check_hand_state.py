#!/usr/bin/env python3
"""Scores a graspdb derived posture file of an open/closed model against the emulated
cameras' own truth, with the off-the-shelf Python readers only (`mcap`, `mcap-ros2-support`).

    python3 tests/python/check_hand_state.py DERIVED.mcap --session SESSION.mcap --min 0.95

Every `graspdb_msgs/msg/PostureResult` is matched to the `graspdb_msgs/msg/HandTruth` of its
camera with the same header stamp. Among results whose truth has the hand in view, the share
whose class is the truth's (`open` / `closed`; a result without a class counts as wrong) must
be at least --min, overall and for top and side reaches each. Nothing of graspdb reads here.
"""
import argparse
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def stamp_of(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def truths_of(path):
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _, t in reader.iter_decoded_messages():
            if schema.name == "graspdb_msgs/msg/HandTruth":
                device = channel.topic.rsplit("/", 1)[0]
                out[(device, stamp_of(t.header))] = t
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--session", required=True, help="the session's own MCAP file")
    ap.add_argument("--min", type=float, default=0.95, help="least share of in-view frames right")
    ap.add_argument("--min-frames", type=int, default=50)
    args = ap.parse_args()
    truths = truths_of(args.session)
    if not truths:
        print("FAIL: no graspdb_msgs/msg/HandTruth in the session")
        return 1
    right, total, unmatched, out_of_view, no_class = Counter(), Counter(), 0, 0, 0
    with open(args.file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, _, _, r in reader.iter_decoded_messages():
            if schema.name != "graspdb_msgs/msg/PostureResult":
                continue
            device = r.source_topic.rsplit("/", 1)[0]
            t = truths.get((device, stamp_of(r.header)))
            if t is None:
                unmatched += 1
                continue
            if not t.in_view:
                out_of_view += 1
                continue
            want = "open" if t.open else "closed"
            for key in ("all", t.approach, device):
                total[key] += 1
                right[key] += int(r.ok and r.class_name == want)
            no_class += int(not r.ok)
    failures = []
    if unmatched:
        failures.append(f"{unmatched} results have no truth of their camera at their stamp")
    if total["all"] < args.min_frames:
        failures.append(f"only {total['all']} results with the hand in view (at least {args.min_frames})")
    shares = {k: right[k] / total[k] for k in total}
    for key in ("all", "top", "side"):
        if total[key] == 0:
            failures.append(f"no {key} frames")
        elif shares[key] < args.min:
            failures.append(f"{key}: {shares[key]:.4f} of {total[key]} frames right, below {args.min}")
    print(
        f"open/closed against the cameras' truth: {100 * shares.get('all', 0):.2f} % of {total['all']} "
        f"in-view frames ({no_class} without a class, {out_of_view} out of view); "
        + ", ".join(f"{k} {100 * shares[k]:.2f} % of {total[k]}" for k in sorted(total) if k != "all")
    )
    for msg in failures:
        print("FAIL:", msg)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
