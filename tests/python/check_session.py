#!/usr/bin/env python3
"""Reads a graspdb session with the off-the-shelf Python readers and checks it.

Uses only `mcap` and `mcap-ros2-support` from PyPI: every message on every channel is
decoded through its ros2msg schema, in indexed mode (make_reader + iter_decoded_messages,
which needs the summary and message indexes of a finalised file).

    python3 tests/python/check_session.py FILE.mcap [--seconds S] [--min-rate-fraction 0.98]
        [--stamp-tolerance-ms 0.5] [--max-off-period-fraction 0.01] [--stamp-step-ms 3]
        [--expect-interrupted] [--json]

Exits non-zero with a message when a check fails; prints a JSON report with --json.
"""
import argparse
import json
import sys
from collections import defaultdict

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

RATE_HZ = 240.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--seconds", type=float, help="nominal recording length; enables the rate check")
    ap.add_argument("--min-rate-fraction", type=float, default=0.98)
    ap.add_argument("--stamp-tolerance-ms", type=float, default=0.5)
    ap.add_argument("--max-off-period-fraction", type=float, default=0.01,
                    help="share of stamp steps allowed beyond --stamp-tolerance-ms")
    ap.add_argument("--stamp-step-ms", type=float, default=3.0,
                    help="no stamp step may deviate from the period by more")
    ap.add_argument("--expect-interrupted", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--nominal", action="append", default=[], metavar="TOPIC=HZ",
                    help="check the topic's rate is within --rate-tolerance of HZ")
    ap.add_argument("--rate-tolerance", type=float, default=0.01)
    ap.add_argument("--jpeg", action="store_true", help="decode every CompressedImage with Pillow")
    args = ap.parse_args()

    failures = []
    with open(args.file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            print("FAIL: no summary section (file not finalised)")
            return 1
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        counts = defaultdict(int)
        last_log = {}
        log_decreases = defaultdict(int)
        station_counts = defaultdict(int)
        station_stamps = defaultdict(list)
        station_logs = defaultdict(list)
        first_log = None
        final_log = None
        topic_first = {}
        jpegs = 0
        if args.jpeg:
            import io
            from PIL import Image
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            topic = channel.topic
            counts[topic] += 1
            if topic in last_log and message.log_time < last_log[topic]:
                log_decreases[topic] += 1
            last_log[topic] = message.log_time
            topic_first.setdefault(topic, message.log_time)
            if args.jpeg and schema.name == "sensor_msgs/msg/CompressedImage":
                img = Image.open(io.BytesIO(bytes(decoded.data)))
                img.load()
                if img.format != "JPEG" or img.size[0] == 0:
                    failures.append(f"{topic}: image is {img.format} {img.size}")
                jpegs += 1
            first_log = message.log_time if first_log is None else min(first_log, message.log_time)
            final_log = message.log_time if final_log is None else max(final_log, message.log_time)
            if schema.name == "tf2_msgs/msg/TFMessage":
                for t in decoded.transforms:
                    # tf2 frame names carry no leading slash
                    for frame in (t.header.frame_id, t.child_frame_id):
                        if not frame or frame.startswith("/"):
                            failures.append(f"{topic}: frame id {frame!r} is not a valid tf2 frame")
                if topic == "/tf_static":
                    continue
                for t in decoded.transforms:
                    role = t.child_frame_id
                    station_counts[role] += 1
                    stamp = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
                    station_stamps[role].append(stamp)
                    station_logs[role].append(message.log_time)
                    # positions must be metres (a reach is well within 2 m)
                    p = t.transform.translation
                    if max(abs(p.x), abs(p.y), abs(p.z)) > 2.0:
                        failures.append(f"{role}: translation {p.x:.3f},{p.y:.3f},{p.z:.3f} not in metres?")
                        break

    total = sum(counts.values())
    if total != summary.statistics.message_count:
        failures.append(f"decoded {total} messages, summary says {summary.statistics.message_count}")
    for topic, n in log_decreases.items():
        failures.append(f"{topic}: log_time decreased {n} times")
    if "session" not in metadata:
        failures.append("no session metadata record")
    if not any(k.startswith("device.") for k in metadata):
        failures.append("no device metadata record")
    if args.expect_interrupted and "recovery" not in metadata:
        failures.append("expected a recovered file (metadata 'recovery')")

    rates = {}
    for spec in args.nominal:
        topic, hz = spec.split("=")
        hz = float(hz)
        n = counts.get(topic, 0)
        span = (last_log.get(topic, 0) - topic_first.get(topic, 0)) / 1e9
        rate = (n - 1) / span if n > 1 and span > 0 else 0.0
        rates[topic] = round(rate, 3)
        if abs(rate - hz) > args.rate_tolerance * hz:
            failures.append(f"{topic}: {rate:.3f} Hz, nominal {hz} Hz (tolerance {args.rate_tolerance:.0%})")

    stations = {}
    for role, stamps in station_stamps.items():
        periods = [(b - a) / 1e6 for a, b in zip(stamps, stamps[1:])]
        logs = station_logs[role]
        log_periods = [(b - a) / 1e6 for a, b in zip(logs, logs[1:])]
        nominal = 1000.0 / RATE_HZ
        # a lost sample shows as a double period: compare each step to its nearest multiple
        deviations = [abs(p - nominal * max(1, round(p / nominal))) for p in periods]
        worst = max(deviations, default=0.0)
        # Stamps are the fitted map, except where a receipt proves the map too late: then the
        # stamp is held at receipt minus the latency model and the map moves down to it, a
        # step (graspdb ARCHITECTURE.md, "Time"). Nearly every step is on the period; a few
        # may be off by up to --stamp-step-ms.
        off = sum(1 for d in deviations if d > args.stamp_tolerance_ms)
        log_jitter = max((abs(p - nominal) for p in log_periods), default=0.0)
        stations[role] = {
            "frames": station_counts[role],
            "stamp_worst_deviation_ms": round(worst, 4),
            "stamps_off_period": off,
            "log_time_worst_deviation_ms": round(log_jitter, 4),
        }
        if off > args.max_off_period_fraction * max(1, len(periods)):
            failures.append(f"{role}: {off} of {len(periods)} stamp steps deviate from 1/240 s by more than "
                            f"{args.stamp_tolerance_ms} ms")
        if worst > args.stamp_step_ms:
            failures.append(f"{role}: header stamps deviate from 1/240 s by {worst:.3f} ms")
        if args.seconds:
            need = args.min_rate_fraction * RATE_HZ * args.seconds
            if station_counts[role] < need:
                failures.append(f"{role}: {station_counts[role]} frames < {need:.0f} ({args.min_rate_fraction:.0%} of 240 Hz x {args.seconds} s)")

    report = {
        "file": args.file,
        "messages": total,
        "topics": dict(counts),
        "span_s": (final_log - first_log) / 1e9 if total else 0.0,
        "first_log_ns": first_log,
        "last_log_ns": final_log,
        "stations": stations,
        "rates_hz": rates,
        "jpegs_decoded": jpegs if args.jpeg else None,
        "metadata": sorted(metadata),
        "failures": failures,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{args.file}: {total} messages on {len(counts)} channels, span {report['span_s']:.2f} s")
        for topic, rate in sorted(rates.items()):
            print(f"  {topic:<24} {rate:.3f} Hz")
        if args.jpeg:
            print(f"  {jpegs} JPEG images decoded")
        for role, s in sorted(stations.items()):
            print(f"  {role:<8} frames {s['frames']:>6}  stamp dev {s['stamp_worst_deviation_ms']:.4f} ms ({s['stamps_off_period']} steps off > {args.stamp_tolerance_ms} ms)  log dev {s['log_time_worst_deviation_ms']:.3f} ms")
    for f_ in failures:
        print("FAIL:", f_, file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
