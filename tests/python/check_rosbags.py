#!/usr/bin/env python3
"""Reads a graspdb session as ROS 2 tools do, with `rosbags` (PyPI) and no graspdb code.

    python3 tests/python/check_rosbags.py FILE.mcap [--schema schema/graspdb_msgs/msg]
        [--folder ROSBAG2_DIR] [--work DIR] [--calibrated] [--json]

* types: the standard messages from rosbags' Jazzy typestore, graspdb's own registered from
  the shipped `.msg` files (`get_types_from_msg`), never from the file's embedded schemas;
* every message of every channel deserialised with them, and serialised again to the same
  bytes;
* QoS: every channel's `offered_qos_profiles` parsed; `/tf_static` transient local, reliable,
  keep last; every other channel reliable and volatile;
* the `rosbag2` metadata record: its topics and counts are the file's;
* tf2: the trackers on `/tf` (no `/<device>/tf`), frame ids without a leading slash, every
  child frame with one parent, and every camera's image frame in `/tf_static` when the file
  has one (`--calibrated`: it must);
* `rosbags-convert` the file to a rosbag2 folder (sqlite3) and that back to MCAP: both equal
  to the file message for message (topic, log time, bytes), QoS kept;
* `--folder`: a rosbag2 folder (metadata.yaml + the MCAP, `graspdb sessions export-rosbag2`)
  read with rosbags' folder reader, equal to the file likewise.

Exits non-zero with the failures listed.
"""
import argparse
import json
import subprocess
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

TF = "tf2_msgs/msg/TFMessage"


def typestore_with_schema(schema_dir):
    """Jazzy's standard types plus graspdb_msgs from the shipped .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(Path(schema_dir).glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"graspdb_msgs/msg/{path.stem}"))
    if not types:
        raise SystemExit(f"no .msg files in {schema_dir}")
    store.register(types)
    return store, sorted(types)


def messages(path):
    """(topic, log time, bytes) of every message, sorted, and the connections."""
    out = []
    with Reader(path) as reader:
        conns = list(reader.connections)
        for conn, timestamp, data in reader.messages():
            out.append((conn.topic, timestamp, bytes(data)))
        meta = {"message_count": reader.message_count, "ros_distro": reader.ros_distro}
    out.sort()
    return out, conns, meta


def qos_of(conn):
    return list(getattr(conn.ext, "offered_qos_profiles", []) or [])


def check_qos(conns, failures, where):
    checked = 0
    for conn in conns:
        profiles = qos_of(conn)
        if not profiles:
            failures.append(f"{where}: {conn.topic} has no offered_qos_profiles")
            continue
        for q in profiles:
            if q.reliability != QosReliability.RELIABLE or q.history != QosHistory.KEEP_LAST:
                failures.append(f"{where}: {conn.topic} offers {q.reliability.name}/{q.history.name}")
            want = QosDurability.TRANSIENT_LOCAL if conn.topic == "/tf_static" else QosDurability.VOLATILE
            if q.durability != want:
                failures.append(f"{where}: {conn.topic} is {q.durability.name}, expected {want.name}")
            if conn.topic == "/tf_static" and q.depth < 1:
                failures.append(f"{where}: /tf_static keeps {q.depth}")
        checked += 1
    return checked


def compare(name, expected, got, failures):
    if expected == got:
        return
    a, b = Counter(expected), Counter(got)
    missing, extra = a - b, b - a
    failures.append(f"{name}: {sum(missing.values())} messages missing, {sum(extra.values())} extra"
                    f" (e.g. {next(iter(missing or extra))[:2]})")


def rosbag2_record(path):
    """The file's `rosbag2` metadata record, read with the `mcap` package."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        for m in make_reader(f).iter_metadata():
            if m.name == "rosbag2":
                return dict(m.metadata)
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--schema", default=str(Path(__file__).resolve().parents[2] / "schema/graspdb_msgs/msg"))
    ap.add_argument("--folder", help="a rosbag2 folder of the same session (metadata.yaml + MCAP)")
    ap.add_argument("--work", help="where the converted bags go (a temporary folder otherwise)")
    ap.add_argument("--calibrated", action="store_true",
                    help="a tracker-camera calibration was in force: /tf_static must hold every camera")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    failures = []
    store, own_types = typestore_with_schema(args.schema)
    original, conns, meta = messages(Path(args.file))
    topics = {c.topic: c.msgtype for c in conns}

    # Every message through the shipped definitions, and back to the same bytes.
    per_topic = Counter()
    reserialised_differ = Counter()
    frames = defaultdict(set)  # child -> parents
    static_children = set()
    image_frames = set()
    for topic, _, data in original:
        msgtype = topics[topic]
        try:
            msg = store.deserialize_cdr(data, msgtype)
        except Exception as e:  # noqa: BLE001 - report, go on
            failures.append(f"{topic}: {msgtype} does not deserialise: {e}")
            continue
        per_topic[topic] += 1
        if store.serialize_cdr(msg, msgtype) != data:
            reserialised_differ[topic] += 1
        if msgtype == TF:
            for t in msg.transforms:
                frames[t.child_frame_id].add(t.header.frame_id)
                if topic == "/tf_static":
                    static_children.add(t.child_frame_id)
        elif msgtype == "sensor_msgs/msg/CompressedImage":
            image_frames.add(msg.header.frame_id)
    for topic, n in reserialised_differ.items():
        failures.append(f"{topic}: {n} messages serialise to other bytes")
    for topic, msgtype in topics.items():
        if msgtype.startswith("graspdb_msgs/") and msgtype not in own_types:
            failures.append(f"{topic}: {msgtype} is not among the shipped .msg files")

    # tf2's conventions.
    old = [t for t in topics if t.endswith("/tf") and t != "/tf"]
    if old:
        failures.append(f"tracker transforms on {old}, not /tf")
    if topics.get("/tf") != TF:
        failures.append(f"no /tf channel of {TF}: {sorted(topics)}")
    for child, parents in frames.items():
        for f in [child, *parents]:
            if not f or f.startswith("/"):
                failures.append(f"frame id {f!r} is no tf2 frame name")
        if len(parents) != 1:
            failures.append(f"frame {child} has parents {sorted(parents)}")
    if args.calibrated and "/tf_static" not in topics:
        failures.append("no /tf_static although calibrated")
    if "/tf_static" in topics:
        missing = sorted(image_frames - static_children)
        if missing:
            failures.append(f"cameras not in the /tf_static tree: {missing}")

    qos_checked = check_qos(conns, failures, "file")

    record = rosbag2_record(args.file)
    if record is None:
        failures.append("no rosbag2 metadata record")
    else:
        bag = YAML(typ="safe").load(record["serialized_metadata"])
        listed = {t["topic_metadata"]["name"]: t["message_count"] for t in bag["topics_with_message_count"]}
        counts = Counter(t for t, _, _ in original)
        if {t: n for t, n in listed.items() if n} != dict(counts) or set(listed) != set(topics):
            failures.append(f"rosbag2 record's topics {listed} are not the file's {dict(counts)}")
        if bag["message_count"] != len(original):
            failures.append(f"rosbag2 record counts {bag['message_count']}, the file has {len(original)}")
        if not bag.get("ros_distro"):
            failures.append("rosbag2 record names no ros_distro")

    # rosbags-convert there (sqlite3) and back (mcap).
    with tempfile.TemporaryDirectory(dir=args.work) as work:
        sqlite_dir, back_dir = Path(work) / "as_sqlite3", Path(work) / "back_mcap"
        for src, dst, storage in [(args.file, sqlite_dir, "sqlite3"), (sqlite_dir, back_dir, "mcap")]:
            out = subprocess.run(["rosbags-convert", "--src", str(src), "--dst", str(dst), "--dst-storage", storage],
                                 capture_output=True, text=True)
            if out.returncode != 0:
                failures.append(f"rosbags-convert to {storage} failed: {out.stderr.strip()[-500:]}")
                break
        else:
            for name, path in [("sqlite3 bag", sqlite_dir), ("mcap bag back", back_dir)]:
                got, got_conns, _ = messages(path)
                compare(name, original, got, failures)
                check_qos(got_conns, failures, name)
            with open(back_dir / "metadata.yaml") as f:
                yaml_topics = YAML(typ="safe").load(f)["rosbag2_bagfile_information"]["topics_with_message_count"]
            if sorted(t["topic_metadata"]["name"] for t in yaml_topics) != sorted(topics):
                failures.append("the converted bag's metadata.yaml lists other topics")

    if args.folder:
        got, got_conns, folder_meta = messages(Path(args.folder))
        compare("rosbag2 folder", original, got, failures)
        check_qos(got_conns, failures, "rosbag2 folder")
        if folder_meta["message_count"] != len(original):
            failures.append(f"folder metadata.yaml counts {folder_meta['message_count']}, file {len(original)}")

    report = {
        "messages": len(original),
        "channels": len(topics),
        "deserialised": sum(per_topic.values()),
        "own_types": len(own_types),
        "qos_checked": qos_checked,
        "tf_static": sorted(static_children),
        "ros_distro": meta["ros_distro"],
        "failures": failures,
    }
    if args.json:
        print(json.dumps(report, indent=1))
    elif failures:
        print(f"rosbags: {len(failures)} checks failed on {len(original)} messages, {len(topics)} channels")
    else:
        print(f"rosbags: {report['deserialised']} of {len(original)} messages on {len(topics)} channels "
              f"deserialised with the shipped .msg files ({len(own_types)} own types) and re-serialised "
              f"byte for byte; QoS parsed on {qos_checked} channels; /tf_static tree {report['tf_static']}; "
              f"rosbags-convert to sqlite3 and back to mcap: equal"
              + ("; rosbag2 folder: equal" if args.folder else ""))
    for f in failures:
        print(f"FAIL: {f}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
