#!/usr/bin/env python3
"""Writes docs/comparison.md: `mptrack compare` on every shipped closed-loop scenario, on the
single-track and on the kinematic plant (seed 1, default noise).

Run from anywhere after `cargo build --release`; needs Python >= 3.11 (tomllib). Each
scenario is copied next to the original (so that its reference CSV resolves) with
`[plant] model` set, and `[feedback] decouple_progress` set for that kind of car (false on
the single-track plant, true on the kinematic one: docs/robustness.md, section 7), compared,
and the copy removed.
"""
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
# The release binary: $MPTRACK_BIN, else target/release/mptrack.
BIN = pathlib.Path(os.environ.get("MPTRACK_BIN", ROOT / "target" / "release" / "mptrack"))
SCENARIOS = ["curve_r100", "iso3888_1_60kmh", "evasive_lane_change", "lane_change",
             "double_lane_change", "slow_lead_lane_change", "curve_lane_change_r300"]


def value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(value(x) for x in v) + "]"
    return repr(v)


def dump(d, prefix=""):
    """A minimal TOML writer for scenario files (tables, arrays of tables, scalars, lists)."""
    lines = [f"{k} = {value(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))]
    text = "\n".join(lines) + "\n"
    for k, v in d.items():
        if isinstance(v, dict):
            text += f"\n[{prefix}{k}]\n" + dump(v, f"{prefix}{k}.")
    for k, v in d.items():
        if isinstance(v, list) and v and isinstance(v[0], dict):
            for e in v:
                text += f"\n[[{prefix}{k}]]\n" + dump(e, f"{prefix}{k}.")
    return text


def main():
    if not BIN.exists():
        sys.exit(f"{BIN} not found: run `cargo build --release` first")
    out = ["# Comparison of the schemes", "",
           "Every scheme on the same plant, reference, noise and seed (1), by `mptrack compare`; "
           "written by `python3 scripts/compare_tables.py`. Solve times are build + solve of one QP "
           "on a shared 2-core machine and vary with its load.", ""]
    for name in SCENARIOS:
        for plant in ["single_track", "kinematic"]:
            d = tomllib.loads((ROOT / "scenarios" / f"{name}.toml").read_text())
            d.setdefault("plant", {})["model"] = plant
            # The controller is set for the kind of car (docs/robustness.md, section 7):
            # the exact Jacobian on tyres, the decoupled design (the default) otherwise.
            d.setdefault("feedback", {})["decouple_progress"] = plant == "kinematic"
            tmp = ROOT / "scenarios" / f".compare_{name}.toml"
            tmp.write_text(dump(d))
            with tempfile.TemporaryDirectory() as od:
                try:
                    subprocess.run([str(BIN), "compare", str(tmp), "--out", od], check=True,
                                   capture_output=True, text=True)
                finally:
                    tmp.unlink()
                md = (pathlib.Path(od) / "compare.md").read_text().strip().splitlines()
            table = [l for l in md if l.startswith("|")]
            out += [f"## `{name}.toml`, {plant.replace('_', '-')} plant", ""] + table + [""]
    (ROOT / "docs" / "comparison.md").write_text("\n".join(out))


if __name__ == "__main__":
    main()
