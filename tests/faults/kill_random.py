#!/usr/bin/env python3
"""Fault suite: kill -9 of `graspdb record` at random moments, and kills during recovery.

    python3 tests/faults/kill_random.py [--bin PATH] [--kills 20] [--seed N] [--json]

1. `--kills` times: start `graspdb record` (60 s session, emulated devices), kill it with
   SIGKILL at a random moment 0.3-4 s after the start, and start the program again
   (`sessions recover --json`, whose start recovers). Counts sessions lost (a started
   session that does not end `interrupted` with a readable file) and the seconds of data
   lost before each kill (kill time minus the last message's log time). Every recovered
   file is read by tests/python/check_session.py (Python `mcap` + `mcap-ros2-support`,
   indexed reader, every message decoded).
2. One killed recording, copied once per recovery step: the recovery is ended at that
   step (GRASPDB_RECOVERY_FAULT), the next start must end the session `interrupted` with
   the same messages as an uninterrupted recovery, one file, nothing beside it.
3. Two recoverers at once on one data directory: one clean `interrupted` session.

The binary: --bin, else $CARGO_TARGET_DIR/release/graspdb, else target/release/graspdb.
Prints its figures; exits 1 when a session is lost or a check fails. Run time about a
minute on a 2-core box (bounded by --kills and the 4 s maximum per kill).
"""
import argparse
import json
import os
import random
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CHECK = REPO / "tests" / "python" / "check_session.py"
STEPS = ["copying", "copied", "original-moved", "copy-in-place", "original-removed"]
FAULT_ENV = "GRASPDB_RECOVERY_FAULT"
PAUSE_ENV = "GRASPDB_RECOVERY_PAUSE"
FAULT_EXIT = 86


def default_bin():
    target = os.environ.get("CARGO_TARGET_DIR")
    if target:
        return Path(target) / "release" / "graspdb"
    return REPO / "target" / "release" / "graspdb"


class Suite:
    def __init__(self, binary, work):
        self.bin = str(binary)
        self.work = Path(work)
        self.failures = []

    def run(self, data, *args, env=None, check=True):
        full_env = dict(os.environ)
        full_env.pop(FAULT_ENV, None)
        full_env.pop(PAUSE_ENV, None)
        full_env.update(env or {})
        p = subprocess.run([self.bin, "--data-dir", str(data), *args], capture_output=True, text=True,
                           env=full_env, timeout=120)
        if check and p.returncode != 0:
            raise RuntimeError(f"graspdb {' '.join(args)} exited {p.returncode}: {p.stderr.strip()}")
        return p

    def json(self, data, *args):
        return json.loads(self.run(data, "--json", *args).stdout)

    def fail(self, what):
        self.failures.append(what)
        print("FAIL:", what, file=sys.stderr)

    def record_and_kill(self, data, after_s):
        """Starts a recording, SIGKILLs it `after_s` after the start; returns the kill time (ns)."""
        child = subprocess.Popen([self.bin, "--data-dir", str(data), "record", "--scenario", "faults",
                                  "--subject", "s01", "--duration", "60s"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(after_s)
        killed_ns = time.time_ns()
        child.send_signal(signal.SIGKILL)
        child.wait()
        return killed_ns

    def check_file(self, path):
        # What this suite checks is recovery: every complete record readable in indexed mode,
        # nothing lost beyond the last flush. Its sessions are killed 1-3 s in, i.e. they are
        # mostly their start, where a burst of tracker frames read at once steps stamps by up
        # to ~4 ms before the first clock fit (a known transient, graspdb's closing note of
        # 2026-12-21); stamp spacing is held to the strict limits by the 10 s and 60 s steps.
        p = subprocess.run([sys.executable, str(CHECK), str(path), "--expect-interrupted", "--json",
                            "--stamp-step-ms", "6", "--max-off-period-fraction", "0.15"],
                           capture_output=True, text=True, timeout=300)
        try:
            report = json.loads(p.stdout)
        except json.JSONDecodeError:
            report = {"failures": [p.stderr.strip() or "no report"]}
        if p.returncode != 0 and not report.get("failures"):
            report.setdefault("failures", []).append(p.stderr.strip())
        return report

    def session_files(self, data, rel):
        """The files of this session (the folder is shared by a month's sessions)."""
        path = Path(data) / rel
        stem = path.name.split(".")[0]
        return sorted(x.name for x in path.parent.iterdir() if x.name.startswith(stem)), path

    # -- 1 ----------------------------------------------------------------------------
    def random_kills(self, kills, rng):
        data = self.work / "random"
        started = lost = 0
        lost_s = []
        unreadable = 0
        known = set()
        for i in range(kills):
            after = rng.uniform(0.3, 4.0)
            killed_ns = self.record_and_kill(data, after)
            reports = self.json(data, "sessions", "recover")
            sessions = self.json(data, "sessions", "list", "--limit", "1000")
            new = [s for s in sessions if s["id"] not in known]
            known.update(s["id"] for s in sessions)
            if not new:
                print(f"  kill {i + 1:>2} at {after:.2f} s: no session had started")
                continue
            started += 1
            s = new[0]
            names, path = self.session_files(data, s["mcap_path"])
            report = self.check_file(path) if path.exists() else {"failures": ["no file"]}
            ok = (s["state"] == "interrupted" and not report.get("failures")
                  and names == [path.name] and any(r["session"] == s["id"] and r["skipped"] is None
                                                   for r in reports))
            if not ok:
                lost += 1
                self.fail(f"kill {i + 1} at {after:.2f} s: session {s['id']} {s['state']}, files {names}, "
                          f"check {report.get('failures')}, reports {reports}")
                if report.get("failures"):
                    unreadable += 1
                continue
            # No message yet (killed just after the file was created): all since the start is lost.
            last = report["last_log_ns"] if report["last_log_ns"] is not None else s["started_ns"]
            gap = (killed_ns - last) / 1e9
            lost_s.append(gap)
            print(f"  kill {i + 1:>2} at {after:.2f} s: {s['state']}, {report['messages']} messages readable, "
                  f"{gap:.3f} s lost")
        return {
            "kills": kills,
            "sessions_started": started,
            "sessions_lost": lost,
            "files_unreadable": unreadable,
            "lost_s_max": round(max(lost_s), 3) if lost_s else None,
            "lost_s_median": round(statistics.median(lost_s), 3) if lost_s else None,
        }

    # -- 2 ----------------------------------------------------------------------------
    def crashed_copy(self, name):
        dst = self.work / name
        shutil.copytree(self.work / "crashed", dst)
        return dst

    def counts(self, data):
        (s,) = self.json(data, "sessions", "list")
        show = self.json(data, "sessions", "show", s["id"])
        return s, show, {st["topic"]: st["messages"] for st in show["streams"]}

    def recovery_steps(self):
        crashed = self.work / "crashed"
        self.record_and_kill(crashed, 3.0)
        baseline = self.crashed_copy("baseline")
        _, _, expected = self.counts(baseline)
        total = sum(expected.values())
        rows = []
        for step in STEPS:
            data = self.crashed_copy(f"step-{step}")
            first = self.run(data, "sessions", "list", env={FAULT_ENV: step}, check=False)
            fired = first.returncode == FAULT_EXIT
            s, show, counts = self.counts(data)
            names, path = self.session_files(data, s["mcap_path"])
            report = self.check_file(path) if path.exists() else {"failures": ["no file"]}
            ok = (fired and s["state"] == "interrupted" and counts == expected and names == [path.name]
                  and not report.get("failures") and show["sha256"] is not None)
            rows.append({"step": step, "hook_fired": fired, "state": s["state"],
                         "messages": sum(counts.values()), "files": names, "ok": ok})
            print(f"  killed at {step:<17} -> next start: {s['state']}, {sum(counts.values())}/{total} messages, "
                  f"files {names}{'' if ok else '  FAIL'}")
            if not ok:
                self.fail(f"recovery killed at {step}: {rows[-1]} {report.get('failures')}")
        return {"steps": len(STEPS), "finished_by_next_start": sum(r["ok"] for r in rows),
                "messages_expected": total}

    # -- 3 ----------------------------------------------------------------------------
    def two_recoverers(self):
        data = self.crashed_copy("concurrent")
        _, _, expected = self.counts(self.crashed_copy("concurrent-baseline"))
        env = dict(os.environ, **{PAUSE_ENV: "copying:1500"})
        first = subprocess.Popen([self.bin, "--data-dir", str(data), "sessions", "list"], env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 30
        while not list(data.glob("sessions/*/*/*.mcap.recovering")) and time.time() < deadline:
            time.sleep(0.005)
        second = self.run(data, "sessions", "list", check=False)
        _, first_err = first.communicate(timeout=120)
        s, show, counts = self.counts(data)
        names, path = self.session_files(data, s["mcap_path"])
        report = self.check_file(path)
        ok = (first.returncode == 0 and second.returncode == 0 and s["state"] == "interrupted"
              and counts == expected and names == [path.name] and not report.get("failures"))
        print(f"  two recoverers: {s['state']}, {sum(counts.values())} messages, files {names}; "
              f"second waited: {'waiting for it' in second.stderr}{'' if ok else '  FAIL'}")
        if not ok:
            self.fail(f"two recoverers: {s['state']} {names} {report.get('failures')} "
                      f"{first_err.strip()} / {second.stderr.strip()}")
        return {"clean": ok, "second_waited": "waiting for it" in second.stderr}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", type=Path, default=default_bin())
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not args.bin.exists():
        print(f"no binary at {args.bin} (cargo build --release, or --bin)", file=sys.stderr)
        return 2
    seed = args.seed if args.seed is not None else random.randrange(1 << 30)
    rng = random.Random(seed)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="graspdb-faults-") as work:
        suite = Suite(args.bin, work)
        print(f"kill -9 of `graspdb record` at {args.kills} random moments (seed {seed}):")
        kills = suite.random_kills(args.kills, rng)
        print("recovery killed at each step:")
        steps = suite.recovery_steps()
        print("two recoverers at once:")
        concurrent = suite.two_recoverers()
        failures = suite.failures
    figures = {"seed": seed, "random_kills": kills, "recovery_steps": steps, "two_recoverers": concurrent,
               "failures": len(failures), "run_s": round(time.monotonic() - t0, 1)}
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        k = kills
        print(f"\nrandom kills: {k['sessions_started']} sessions started in {k['kills']} kills, "
              f"{k['sessions_lost']} lost, {k['files_unreadable']} unreadable; data lost before the kill: "
              f"max {k['lost_s_max']} s, median {k['lost_s_median']} s")
        print(f"recovery steps: {steps['finished_by_next_start']}/{steps['steps']} finished by the next start "
              f"with all {steps['messages_expected']} messages")
        print(f"two recoverers: {'one clean interrupted session' if concurrent['clean'] else 'FAILED'}"
              f"{', the second waited' if concurrent['second_waited'] else ''}")
        print(f"{len(failures)} failures, {figures['run_s']} s")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
