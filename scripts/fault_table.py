#!/usr/bin/env python3
"""Writes the fault table of docs/reliability.md: the evasive lane change (the built-in
default, `mptrack run`) with each fault of `[faults]` injected, against the run without.

Run after `cargo build --release`; Python >= 3.11 (tomllib is not needed: the faults are
appended to the scenario file as TOML text). The table replaces the lines between the
markers `<!-- fault-table -->` and `<!-- /fault-table -->` in docs/reliability.md.
"""
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "mptrack"
SCENARIO = ROOT / "scenarios" / "evasive_lane_change.toml"

FAULTS = [
    ("none", "", ""),
    ("every 3rd solve fails", "[faults]\nsolver_failure_every = 3\n", ""),
    ("each solve fails with p = 0.3", "[faults]\nsolver_failure_probability = 0.3\n", ""),
    ("every solve misses a 50 us deadline (100 us on an injected clock)",
     "[faults]\nsolve_time_us = 100.0\n", "solve_deadline_us = 50.0\n"),
    ("sensor dropout, NaN, 0.5 s at t = 8 s",
     "[faults.dropout]\nstart = 8.0\nduration = 0.5\nmode = \"nan\"\n", ""),
    ("sensor dropout, stale, 0.5 s at t = 8 s",
     "[faults.dropout]\nstart = 8.0\nduration = 0.5\nmode = \"stale\"\n", ""),
    ("actuators stuck 0.5 s at t = 8 s", "[faults.stuck]\nstart = 8.0\nduration = 0.5\n", ""),
    ("measurement spike at t = 8 s: y + 1 m, delta + 0.05 rad, alpha + 2 m/s^2",
     "[faults.spike]\ntime = 8.0\noffset = [0.0, 1.0, 0.0, 0.05, 0.0, 2.0]\n", ""),
]


def with_faults(text, faults, controller):
    if controller:
        if "[controller]" in text:
            text = text.replace("[controller]", "[controller]\n" + controller, 1)
        else:
            text += "\n[controller]\n" + controller
    return text + "\n" + faults


def main():
    if not BIN.exists():
        sys.exit(f"{BIN} not found: run `cargo build --release` first")
    base = SCENARIO.read_text()
    rows = []
    for name, faults, controller in FAULTS:
        with tempfile.TemporaryDirectory() as d:
            scn = pathlib.Path(d) / "s.toml"
            scn.write_text(with_faults(base, faults, controller))
            done = subprocess.run([str(BIN), "run", str(scn), "--out", d],
                                  capture_output=True, text=True)
            # 3: every solve failed (the missed deadlines): a finished run, as documented.
            if done.returncode not in (0, 3):
                sys.exit(f"mptrack run ({name}): exit {done.returncode}\n{done.stderr}")
            m = json.loads((pathlib.Path(d) / "metrics.json").read_text())
        f = m["faults"]
        counted = ", ".join(f"{k} {v}" for k, v in f.items() if v) or "-"
        rows.append((name, m["rms"]["lat"], m["max"]["lat"], m["rms"]["speed"],
                     min(m["safety"]["min_distance"].values()), counted))
    ref = rows[0][1]
    lines = ["| fault | lateral RMS [m] | loss vs none [m] | lateral max [m] | speed RMS [m/s] | "
             "min distance [m] | counted in `metrics.json` `faults` |",
             "|---|---|---|---|---|---|---|"]
    for name, rms, mx, spd, dist, counted in rows:
        lines.append(f"| {name} | {rms:.4f} | {rms - ref:+.4f} | {mx:.4f} | {spd:.3f} | "
                     f"{dist:.2f} | {counted} |")
    doc = ROOT / "docs" / "reliability.md"
    text = doc.read_text()
    a, b = "<!-- fault-table -->", "<!-- /fault-table -->"
    start, end = text.index(a) + len(a), text.index(b)
    doc.write_text(text[:start] + "\n" + "\n".join(lines) + "\n" + text[end:])


if __name__ == "__main__":
    main()
