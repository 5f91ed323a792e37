#!/usr/bin/env python3
"""Writes a graspdb config with emulator settings changed, for tests and CI.

    python3 tests/python/emulator_config.py src/default_config.toml --set truth=true \
        [--device camera_left --set extra_delay_ms=12] > timing.toml

Every `--set KEY=VALUE` goes into the `[devices.emulator]` table of the devices named by
the `--device` options before it (all devices when none was given yet); the value is
written as TOML as given (`true`, `12`, `12.5`). The result is parsed with `tomllib` before
it is printed, so a broken file is never written.

Other checks build their configs' emulated devices with `emulated()` (the Rust tests have
the same helpers in `tests/common/emulated.rs`).
"""
import argparse
import re
import sys
import tomllib


def emulated(name, kind, fields=""):
    """A `[[devices]]` block for an emulated device `name` of `kind`, then `fields` (TOML lines)."""
    return f'[[devices]]\nname = "{name}"\nkind = "{kind}"\nemulated = true\n{fields}\n'


def emulated_tracker(name, stations, fields=""):
    """An emulated Liberty at 921600 baud whose `stations` are (number, role) pairs."""
    listed = ", ".join(f'{{ number = {n}, role = "{role}" }}' for n, role in stations)
    return emulated(name, "liberty", f"baud = 921600\nstations = [{listed}]\n{fields}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("config")
    ap.add_argument("--device", action="append", dest="ops", type=lambda v: ("device", v))
    ap.add_argument("--set", action="append", dest="ops", type=lambda v: ("set", v))
    args = ap.parse_args()

    lines = open(args.config, encoding="utf-8").read().splitlines()
    # Blocks: [start, end) line ranges of each [[devices]] entry.
    starts = [i for i, l in enumerate(lines) if l.strip() == "[[devices]]"]
    ends = starts[1:] + [len(lines)]
    names = []
    for s, e in zip(starts, ends):
        name = next((m.group(1) for l in lines[s:e] if (m := re.match(r'\s*name\s*=\s*"([^"]+)"', l))), None)
        names.append(name)

    settings = {}  # device name -> {key: value}
    targets = None
    for op, value in args.ops or []:
        if op == "device":
            if value not in names:
                sys.exit(f"no device {value!r} in {args.config} (devices: {', '.join(map(str, names))})")
            targets = [value] if targets is None or targets == names else targets + [value]
        else:
            key, sep, val = value.partition("=")
            if not sep:
                sys.exit(f"--set {value!r}: expected KEY=VALUE")
            for n in targets or names:
                settings.setdefault(n, {})[key.strip()] = val.strip()
            targets = None

    out = list(lines)
    # From the last block backwards, so earlier line numbers stay valid.
    for s, e, name in reversed(list(zip(starts, ends, names))):
        keys = settings.get(name)
        if not keys:
            continue
        header = next((i for i in range(s, e) if lines[i].strip() == "[devices.emulator]"), None)
        if header is None:
            # The block's end, before trailing blank lines.
            end = e
            while end > s and not out[end - 1].strip():
                end -= 1
            out[end:end] = ["", "[devices.emulator]"] + [f"{k} = {v}" for k, v in keys.items()]
        else:
            table_end = next((i for i in range(header + 1, e) if out[i].lstrip().startswith("[")), e)
            for k, v in keys.items():
                existing = next((i for i in range(header + 1, table_end)
                                 if re.match(rf"\s*{re.escape(k)}\s*=", out[i])), None)
                if existing is None:
                    out.insert(header + 1, f"{k} = {v}")
                else:
                    out[existing] = f"{k} = {v}"
    text = "\n".join(out) + "\n"
    tomllib.loads(text)
    sys.stdout.write(text)


if __name__ == "__main__":
    main()
