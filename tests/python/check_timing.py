#!/usr/bin/env python3
"""Checks a graspdb session's time stamps with readers no one here wrote.

Reads the file with the `mcap` and `mcap-ros2-support` packages from PyPI (every message
decoded through its ros2msg schema), NumPy and Pillow, and nothing of graspdb's:

  * causality: no message's `header.stamp` (every transform's, for TFMessage) lies after
    its MCAP `log_time` -- a sample cannot have been acquired after it arrived;
  * truth: where the emulators wrote `/<device>/truth` (`AcquisitionTruth`, emulator
    setting `truth = true`), stamp minus true acquisition per device (median, p99, max),
    and each device's lag against the tracker: the difference of their median errors;
  * stereo: left and right images of the rig carry equal stamps and the same MCAP
    `sequence` (the exposure's frame number), pair by pair;
  * image lag (`--image-lag`): the bright marker found in each camera frame (pixels
    brighter than a threshold in all three channels, their centroid) against the tracker's
    marker station projected through the recorded calibration (`/tf_static`: the rig's
    left camera in the tracker frame; each camera's `CameraInfo` P) at the frame's stamp plus a trial lag; the lag
    that minimises the RMS pixel error (after removing a constant pixel offset, a small
    calibration bias) over the frames where the marker moves, refined by a parabola.

    python3 tests/python/check_timing.py FILE.mcap [--image-lag] [--station object]
        [--camera-tolerance-ms 1] [--glove-tolerance-ms 2] [--expect-camera-lag-ms X]
        [--json]

Exits non-zero with a message for each failed check; prints the figures (JSON with --json).
"""
import argparse
import io
import json
import sys
from collections import defaultdict

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def quat_to_matrix(x, y, z, w):
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def marker_centroid(jpeg, threshold):
    from PIL import Image
    img = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"), dtype=np.int16)
    bright = (img >= threshold).all(axis=2)
    ys, xs = np.nonzero(bright)
    if len(xs) < 4:
        return None
    # The largest bright blob is the marker; a few stray bright pixels (JPEG ringing)
    # must not pull the centroid: keep the pixels near the median.
    mx, my = np.median(xs), np.median(ys)
    near = (np.abs(xs - mx) < 40) & (np.abs(ys - my) < 40)
    if near.sum() < 4:
        return None
    return float(xs[near].mean()), float(ys[near].mean())


def image_lag(frames, track, camera_from_tracker, p, trial_ms):
    """Lag (ms) of a camera against the tracker: camera stamps minus the scene time they show."""
    track_t = np.array([t for t, _ in track], dtype=np.float64)
    track_p = np.array([pos for _, pos in track], dtype=np.float64)
    rot, trans = camera_from_tracker
    stamps = np.array([s for s, _ in frames], dtype=np.float64)
    seen = np.array([c for _, c in frames], dtype=np.float64)

    def project(times):
        pos = np.stack([np.interp(times, track_t, track_p[:, k]) for k in range(3)], axis=1)
        cam = pos @ rot.T + trans
        hom = np.concatenate([cam, np.ones((len(cam), 1))], axis=1) @ p.T
        return hom[:, :2] / hom[:, 2:3]

    inside = (stamps - 0.2e9 > track_t[0]) & (stamps + 0.2e9 < track_t[-1])
    # Frames where the marker moves: the projection changes by > 0.5 px per frame.
    speed = np.linalg.norm(project(stamps + 16.7e6) - project(stamps - 16.7e6), axis=1)
    use = inside & (speed > 0.5)
    if use.sum() < 20:
        return None, int(use.sum())
    errors = []
    for lag in trial_ms:
        # A frame stamped s shows the scene at s - lag.
        r = seen[use] - project(stamps[use] - lag * 1e6)
        r -= np.median(r, axis=0)
        errors.append(np.sqrt(np.mean(np.sum(r * r, axis=1))))
    errors = np.array(errors)
    k = int(np.argmin(errors))
    best = trial_ms[k]
    if 0 < k < len(trial_ms) - 1:
        a, b, c = errors[k - 1], errors[k], errors[k + 1]
        den = a - 2 * b + c
        if den > 0:
            best += 0.5 * (a - c) / den * (trial_ms[1] - trial_ms[0])
    return float(best), int(use.sum())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--image-lag", action="store_true", help="estimate each camera's lag from the marker")
    ap.add_argument("--station", default="object", help="tracker station of the marker")
    ap.add_argument("--threshold", type=int, default=235, help="marker brightness, all channels")
    ap.add_argument("--camera-tolerance-ms", type=float, default=1.0)
    ap.add_argument("--glove-tolerance-ms", type=float, default=2.0)
    ap.add_argument("--expect-camera-lag-ms", type=float, default=0.0,
                    help="the camera delay injected in the emulator (image lag is checked against it)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    failures = []
    after_log = defaultdict(int)
    stamped = defaultdict(int)
    worst_after = defaultdict(int)
    truth_err = defaultdict(list)
    images = defaultdict(list)
    infos = {}
    track = []
    rig_from_tracker = None
    with open(args.file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            topic = channel.topic
            if schema.name == "tf2_msgs/msg/TFMessage":
                stamps = [ns(t.header.stamp) for t in decoded.transforms]
                if topic == "/tf_static":
                    # tf2's tree: tracker -> left camera (the rig's frame) -> right camera; the
                    # rig is the child whose parent is no child itself, its pose in the tracker
                    # frame inverted to map tracker points into it
                    children = {t.child_frame_id for t in decoded.transforms}
                    for t in decoded.transforms:
                        if t.header.frame_id in children:
                            continue
                        q, v = t.transform.rotation, t.transform.translation
                        tracker_from_rig = quat_to_matrix(q.x, q.y, q.z, q.w)
                        rotation = tracker_from_rig.T
                        rig_from_tracker = (rotation, -rotation @ np.array([v.x, v.y, v.z]))
                    continue
                for t in decoded.transforms:
                    if t.child_frame_id == args.station:
                        v = t.transform.translation
                        track.append((ns(t.header.stamp), (v.x, v.y, v.z)))
            elif hasattr(decoded, "header"):
                stamps = [ns(decoded.header.stamp)]
            else:
                continue
            for s in stamps:
                stamped[topic] += 1
                if s > message.log_time:
                    after_log[topic] += 1
                    worst_after[topic] = max(worst_after[topic], s - message.log_time)
            if schema.name == "graspdb_msgs/msg/AcquisitionTruth":
                device = topic.strip("/").split("/")[0]
                truth_err[device].append(stamps[0] - decoded.acquired_ns)
            elif schema.name == "sensor_msgs/msg/CompressedImage":
                camera = topic.strip("/").split("/")[0]
                entry = [stamps[0], None, message.sequence]
                if args.image_lag:
                    entry[1] = marker_centroid(bytes(decoded.data), args.threshold)
                images[camera].append(entry)
            elif schema.name == "sensor_msgs/msg/CameraInfo":
                infos[topic.strip("/").split("/")[0]] = np.array(decoded.p, dtype=np.float64).reshape(3, 4)

    report = {"file": args.file, "causality": {}, "truth": {}, "stereo": {}, "image_lag": {}}
    for topic in sorted(stamped):
        report["causality"][topic] = {"stamps": stamped[topic], "after_log_time": after_log[topic],
                                      "worst_ms": round(worst_after[topic] / 1e6, 4)}
        if after_log[topic]:
            failures.append(f"{topic}: {after_log[topic]} of {stamped[topic]} stamps after their log_time "
                            f"(worst by {worst_after[topic] / 1e6:.3f} ms)")

    medians = {}
    for device, errs in sorted(truth_err.items()):
        e = np.array(errs, dtype=np.float64) / 1e6
        medians[device] = float(np.median(e))
        report["truth"][device] = {"samples": len(e), "median_ms": round(float(np.median(e)), 4),
                                   "p99_abs_ms": round(float(np.percentile(np.abs(e), 99)), 4),
                                   "max_abs_ms": round(float(np.max(np.abs(e))), 4)}
    if "tracker" in medians:
        for device, m in medians.items():
            if device == "tracker":
                continue
            lag = m - medians["tracker"]
            report["truth"][device]["lag_vs_tracker_ms"] = round(lag, 4)
            if device.startswith("camera"):
                want, tol = args.expect_camera_lag_ms, args.camera_tolerance_ms
            elif device == "glove":
                want, tol = 0.0, args.glove_tolerance_ms
            else:
                continue
            if abs(lag - want) > tol:
                failures.append(f"{device}: lag vs tracker {lag:+.3f} ms from the truth, want {want:+.1f} ± {tol} ms")

    if "camera_left" in images and "camera_right" in images:
        left = sorted(s for s, _, _ in images["camera_left"])
        right_seq = {s: q for s, _, q in images["camera_right"]}
        right = set(right_seq)
        paired = sum(1 for s in left if s in right)
        other_sequence = sum(1 for s, _, q in images["camera_left"] if s in right and right_seq[s] != q)
        right_sorted = np.array(sorted(right), dtype=np.int64)
        near_miss = 0
        for s in left:
            if s in right:
                continue
            k = np.searchsorted(right_sorted, s)
            close = [abs(int(right_sorted[j]) - s) for j in (k - 1, k) if 0 <= j < len(right_sorted)]
            if close and min(close) < 16_000_000:
                near_miss += 1
        report["stereo"] = {"left": len(left), "right": len(right), "equal_stamp_pairs": paired,
                            "unequal_pairs": near_miss, "pairs_with_two_sequences": other_sequence}
        if other_sequence:
            failures.append(f"stereo: {other_sequence} pairs at one stamp carry two different sequence numbers")
        if near_miss:
            failures.append(f"stereo: {near_miss} left frames have a right frame within 16 ms but not at an equal stamp")

    if args.image_lag:
        if rig_from_tracker is None:
            failures.append("image lag: no /tf_static (record after a tracker-camera calibration)")
        elif len(track) < 100:
            failures.append(f"image lag: only {len(track)} samples of station {args.station}")
        else:
            track.sort()
            trial = np.arange(-40.0, 40.01, 0.5)
            for camera, frames in sorted(images.items()):
                if camera not in infos:
                    continue
                found = [(s, c) for s, c, _ in frames if c is not None]
                lag, used = image_lag(found, track, rig_from_tracker, infos[camera], trial)
                report["image_lag"][camera] = {"frames": len(frames), "marker_found": len(found),
                                               "moving_frames": used,
                                               "lag_ms": None if lag is None else round(lag, 3)}
                if lag is None:
                    failures.append(f"{camera}: too little marker motion to estimate a lag ({used} frames)")
                elif abs(lag - args.expect_camera_lag_ms) > args.camera_tolerance_ms:
                    failures.append(f"{camera}: image lag {lag:+.3f} ms vs tracker, want "
                                    f"{args.expect_camera_lag_ms:+.1f} ± {args.camera_tolerance_ms} ms")

    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for device, t in report["truth"].items():
            lag = t.get("lag_vs_tracker_ms")
            print(f"  truth {device:<13} n={t['samples']:>6}  median {t['median_ms']:+.3f} ms  "
                  f"p99 |err| {t['p99_abs_ms']:.3f} ms  max {t['max_abs_ms']:.3f} ms"
                  + ("" if lag is None else f"  lag vs tracker {lag:+.3f} ms"))
        if report["stereo"]:
            s = report["stereo"]
            print(f"  stereo: {s['equal_stamp_pairs']} equal-stamp pairs of {s['left']} left / {s['right']} right "
                  f"frames, {s['unequal_pairs']} unequal, {s['pairs_with_two_sequences']} with two sequence numbers")
        for camera, r in report["image_lag"].items():
            print(f"  image lag {camera}: {r['lag_ms']} ms over {r['moving_frames']} moving frames "
                  f"(marker in {r['marker_found']} of {r['frames']})")
        late = sum(after_log.values())
        print(f"  stamps after log_time: {late} of {sum(stamped.values())}")
    for f in failures:
        print("FAIL:", f, file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
