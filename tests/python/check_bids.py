#!/usr/bin/env python3
"""BIDS-Motion export checked by the official validator and by what it cannot see.

Starts `graspdb serve` on a free loopback port with a temporary data directory and a
config whose `[dataset]` names authors and a licence, records two short sessions of one
subject and task with annotations, downloads `GET /api/v1/datasets?format=bids-motion`,
and then:

- runs `bids-validator-deno` (PyPI) on it: 0 errors required; its warnings are printed
  (README.md lists the ones expected and why);
- checks meaning the validator does not: glove flexure is MISC without unit (not JNTANG in
  rad), orientations name a reference frame described in `*_channels.json`, every motion
  file is in its session's `*_scans.tsv` with the run's one `acq_time`, every system's
  LATENCY counts from that origin (so the tracker and glove of one run align: their first
  samples are apart by what the session file says), events count from it too, the two
  sessions are `run-1` and `run-2` of one readable `ses-` label, README and licence exist.

    python3 tests/python/check_bids.py [BINARY]
"""
import csv
import io
import json
import os
import shutil
import socket
import subprocess
import sys
import tarfile
import tempfile
import time
import urllib.request

from mcap.reader import make_reader

TOKEN = "bids-check-token-0123456789"


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def call(base, method, path, body=None):
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(base + path, data=data, method=method, headers={
        "Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as r:
        return r.read()


def tsv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f, delimiter="\t"))


def first_stamps(mcap_path):
    """First header stamp (publish_time) of the tracker and the glove, from the session file."""
    first = {}
    with open(mcap_path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic in ("/tracker/tf", "/tf", "/glove/joints") and channel.topic not in first:
                first[channel.topic] = message.publish_time
    return first


def main():
    binary = sys.argv[1] if len(sys.argv) > 1 else "target/debug/graspdb"
    work = tempfile.mkdtemp(prefix="graspdb-bids-")
    failures = []
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    config = os.path.join(work, "graspdb.toml")
    with open("src/default_config.toml") as f:
        text = f.read()
    text += ('\n[dataset]\nname = "graspdb CI reach-to-grasp"\nauthors = ["CI Author", "Second Author"]\n'
             'license = "CC-BY-4.0"\ndescription = "Two short emulated sessions for the validator."\n')
    with open(config, "w") as f:
        f.write(text)
    log = open(os.path.join(work, "serve.log"), "w")
    server = subprocess.Popen([binary, "--config", config, "--data-dir", os.path.join(work, "data"), "serve",
                               "--listen", f"127.0.0.1:{port}", "--token", TOKEN], stdout=log, stderr=log)
    try:
        for _ in range(100):
            try:
                urllib.request.urlopen(base + "/healthz", timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        call(base, "POST", "/api/v1/scenarios", {"name": "reach", "task": "reach for the mug and lift it", "object": "mug"})
        call(base, "POST", "/api/v1/subjects", {"code": "s01"})
        ids = []
        for _ in range(2):
            started = json.loads(call(base, "POST", "/api/v1/sessions", {"scenario": "reach", "subject": "s01"}))
            sid = started["id"]
            time.sleep(1.0)
            call(base, "POST", f"/api/v1/sessions/{sid}/annotations", {"label": "grasp onset"})
            time.sleep(1.5)
            call(base, "POST", f"/api/v1/sessions/{sid}/stop")
            ids.append(sid)
        blob = call(base, "GET", "/api/v1/datasets?subject=s01&format=bids-motion")
    finally:
        server.terminate()
        server.wait(timeout=30)
        log.close()
    root = os.path.join(work, "bids")
    with tarfile.open(fileobj=io.BytesIO(blob)) as t:
        t.extractall(root, filter="data")

    out = subprocess.run(["bids-validator-deno", "--format", "json", root], capture_output=True, text=True)
    try:
        report = json.loads(out.stdout)
    except json.JSONDecodeError:
        print(out.stdout[-3000:], out.stderr[-3000:])
        return 1
    issues = report.get("issues", {}).get("issues", [])
    errors = [i for i in issues if i.get("severity") == "error"]
    warnings = [i for i in issues if i.get("severity") == "warning"]
    by_code = {}
    for i in warnings:
        by_code.setdefault(i.get("code"), set()).add(i.get("location", ""))
    print(f"bids-validator-deno: {len(errors)} errors, {len(warnings)} warnings")
    for code, where in sorted(by_code.items()):
        keys = sorted({i.get("subCode") or "" for i in warnings if i.get("code") == code} - {""})
        print(f"  warning {code}: {len(where)} file(s), e.g. {sorted(where)[0]}" + (f"; keys {keys}" if keys else ""))
    for e in errors:
        failures.append(f"validator error {e.get('code')}: {e.get('location')} {e.get('issueMessage', '')}".strip())

    # Meaning the validator does not check.
    with open(os.path.join(root, "dataset_description.json")) as f:
        desc = json.load(f)
    if desc.get("Authors") != ["CI Author", "Second Author"] or desc.get("License") != "CC-BY-4.0":
        failures.append(f"dataset_description.json lacks the config's authors/licence: {desc}")
    if not os.path.exists(os.path.join(root, "README.md")):
        failures.append("no README.md")
    sub = os.path.join(root, "sub-s01")
    sessions = [d for d in os.listdir(sub) if d.startswith("ses-")]
    if len(sessions) != 1 or not sessions[0][4:].isdigit() or len(sessions[0]) != 12:
        failures.append(f"expected one readable ses-YYYYMMDD, got {sessions}")
    ses = os.path.join(sub, sessions[0])
    motion = os.path.join(ses, "motion")
    names = sorted(os.listdir(motion))
    scans = tsv(os.path.join(ses, f"sub-s01_{sessions[0]}_scans.tsv"))
    scanned = {r["filename"]: r for r in scans}
    data_dir = os.path.join(work, "data")
    for run, sid in enumerate(ids, start=1):
        files = [n for n in names if f"_run-{run}_" in n]
        tracker = [n for n in files if "tracksys-tracker" in n and n.endswith("_motion.tsv")]
        glove = [n for n in files if "tracksys-glove" in n and n.endswith("_motion.tsv")]
        if not tracker or not glove:
            failures.append(f"run-{run}: tracker or glove motion file missing: {files}")
            continue
        rows = {n: scanned.get(f"motion/{n}") for n in tracker + glove}
        if any(r is None for r in rows.values()):
            failures.append(f"run-{run}: motion files missing from scans.tsv: {rows}")
            continue
        acq = {r["acq_time"] for r in rows.values()}
        if len(acq) != 1:
            failures.append(f"run-{run}: acq_time differs between systems: {acq}")
        if {r["graspdb_session"] for r in rows.values()} != {sid}:
            failures.append(f"run-{run}: scans.tsv names the wrong graspdb session")
        gch = tsv(os.path.join(motion, glove[0].replace("_motion.tsv", "_channels.tsv")))
        flex = [c for c in gch if c["type"] != "LATENCY"]
        if not flex or any(c["type"] != "MISC" or c["units"] != "n/a" for c in flex):
            failures.append(f"glove channels are not MISC without unit: {[(c['type'], c['units']) for c in flex]}")
        tch = tsv(os.path.join(motion, tracker[0].replace("_motion.tsv", "_channels.tsv")))
        with open(os.path.join(motion, tracker[0].replace("_motion.tsv", "_channels.json"))) as f:
            levels = json.load(f)["reference_frame"]["Levels"]
        for c in tch:
            if c["type"] in ("POS", "ORNT") and c["reference_frame"] not in levels:
                failures.append(f"{c['name']}: reference frame {c['reference_frame']} not described")
                break
        with open(os.path.join(motion, tracker[0].replace("_motion.tsv", "_motion.json"))) as f:
            sidecar = json.load(f)
        if "RotationOrder" in sidecar or "RotationRule" in sidecar:
            failures.append("RotationOrder/RotationRule belong to channels.json, not motion.json")
        # One origin: each system's first LATENCY is its first stamp minus the run's earliest.
        lat = {}
        for n, topic in ((tracker[0], "tracker"), (glove[0], "glove")):
            with open(os.path.join(motion, n)) as f:
                lat[topic] = float(f.readline().split("\t")[0])
        session = json.loads(subprocess.run([binary, "--data-dir", data_dir, "--json", "sessions", "show", sid],
                                            capture_output=True, text=True, check=True).stdout)
        stamps = first_stamps(os.path.join(data_dir, session["mcap_path"]))
        t_tracker = stamps.get("/tf", stamps.get("/tracker/tf"))
        t_glove = stamps.get("/glove/joints")
        want = (t_glove - t_tracker) / 1e9
        got = lat["glove"] - lat["tracker"]
        if min(lat.values()) != 0.0 or abs(got - want) > 2e-6:
            failures.append(f"run-{run}: glove vs tracker onset {got:.6f} s in the export, {want:.6f} s in the file")
        print(f"run-{run}: first samples tracker {lat['tracker']:.6f} s, glove {lat['glove']:.6f} s from the run's "
              f"origin (file: {want * 1000:+.3f} ms); acq_time {acq.pop()}")
        events = [n for n in files if n.endswith("_events.tsv")]
        if len(events) != 1:
            failures.append(f"run-{run}: expected one events file, got {events}")
        else:
            onsets = [float(r["onset"]) for r in tsv(os.path.join(motion, events[0]))]
            if not onsets or not 0.5 < onsets[0] < 2.5:
                failures.append(f"run-{run}: annotation onset {onsets} not about 1 s into the run")
    shutil.rmtree(work, ignore_errors=True)
    for f in failures:
        print("FAIL:", f)
    print("BIDS export: ok" if not failures else f"BIDS export: {len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
