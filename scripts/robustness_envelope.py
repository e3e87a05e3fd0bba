#!/usr/bin/env python3
"""The robustness envelope of docs/robustness.md: `mptrack sweep` over plant mismatches.

Every grid point is one `mptrack sweep` call (seed 1, every scheme given) on a shipped
scenario and plant, with the scenario keys of the point fixed by `--vary KEY=VALUE`:

  lag     steering lag factor f: the plant's time constant f times the model's,
          plant.steer_lag = vehicle.steer_lag / f                         [-]
  rate    the plant's steering rate limit, plant.max_steer_rate           [rad/s]
  untold  dead time on both plant channels the controller is not told of  [s]
  told    the same dead time, also given as vehicle.steer_delay/accel_delay [s]

Writes OUT/envelope.csv (one row per scenario, plant, axis, value, scheme: rms_lat [m],
max_lat [m], resets, qp_failures, max_jerk [m/s^3]), OUT/envelope.md (lateral RMS per
point, full scheme against pure pursuit) and, when matplotlib is importable, OUT/envelope.svg.
Exits 1 if a run errors. `--quick` runs a small grid (the test command runs it).

    cargo build --release -p mptrack-cli
    python3 scripts/robustness_envelope.py --bin target/release/mptrack --out out/envelope
"""

import argparse
import csv
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL_STEER_LAG = 4.0  # vehicle.steer_lag of every shipped scenario [1/s]

SCENARIOS = [
    "evasive_lane_change",
    "lane_change",
    "double_lane_change",
    "slow_lead_lane_change",
    "curve_r100",
    "curve_lane_change_r300",
    "iso3888_1_60kmh",
]
PLANTS = ["kinematic", "single_track"]
SCHEMES = ["full", "pure_pursuit", "stanley", "lateral_mpc"]
AXES = {
    "lag": [0.5, 0.7, 1.0, 1.3, 1.5],
    "rate": [0.3, 0.4, 0.6, 1.0],
    "untold": [0.0, 0.05, 0.1, 0.15],
    "told": [0.0, 0.05, 0.1, 0.15, 0.2],
}


def varies(axis, value):
    """The `--vary` flags of one grid point."""
    if axis == "lag":
        return [f"plant.steer_lag={MODEL_STEER_LAG / value!r}"]
    if axis == "rate":
        return [f"plant.max_steer_rate={value!r}"]
    flags = [f"plant.steer_delay={value!r}", f"plant.accel_delay={value!r}"]
    if axis == "told":
        flags += [f"vehicle.steer_delay={value!r}", f"vehicle.accel_delay={value!r}"]
    return flags


def run_point(binary, scenario, plant, axis, value, schemes, extra):
    with tempfile.TemporaryDirectory() as out:
        cmd = [binary, "sweep", os.path.join(ROOT, "scenarios", scenario + ".toml"),
               "--seeds", "1", "--jobs", "1", "--out", out, "--vary", f"plant.model={plant}",
               # the controller set for the kind of car (docs/robustness.md, section 7)
               "--vary", f"feedback.decouple_progress={str(plant == 'kinematic').lower()}"]
        for v in varies(axis, value) + extra:
            cmd += ["--vary", v]
        for s in schemes:
            cmd += ["--scheme", s]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            sys.exit(f"{' '.join(cmd)}\n{done.stderr.strip()}")
        with open(os.path.join(out, "runs.csv"), newline="") as f:
            return list(csv.DictReader(f))


# The range: lag factor 0.7-1.3, rate limit >= 0.4 rad/s, untold dead time <= 50 ms,
# told dead time <= 150 ms (docs/robustness.md, "The envelope").
IN_RANGE = {
    "lag": lambda v: 0.7 <= v <= 1.3,
    "rate": lambda v: v >= 0.4,
    "untold": lambda v: v <= 0.05,
    "told": lambda v: v <= 0.15,
}


def summary(by):
    """The full scheme's points in the issue's range, against the three criteria."""
    nominal = {(k[0], k[1]): v["full"]["rms_lat"] for k, v in by.items()
               if k[2] == "lag" and k[3] == 1.0 and "full" in v}
    pts = [(k, v) for k, v in by.items() if "full" in v and IN_RANGE[k[2]](k[3])]
    if not pts or not all((k[0], k[1]) in nominal for k, _ in pts):
        return []
    no_reset = sum(v["full"]["resets"] == 0 for _, v in pts)
    within = sum(v["full"]["rms_lat"] <= 2 * nominal[(k[0], k[1])] for k, v in pts)
    lines = [f"In the issue's range ({len(pts)} points of the full scheme):", "",
             "| criterion | points that hold |", "|---|---:|",
             f"| no reset | {no_reset} of {len(pts)} |",
             f"| lateral RMS within 2x the nominal plant's | {within} of {len(pts)} |"]
    with_pp = [(k, v) for k, v in pts if "pure_pursuit" in v]
    if with_pp:
        le = sum(v["full"]["rms_lat"] <= v["pure_pursuit"]["rms_lat"] for _, v in with_pp)
        lines.append(f"| lateral RMS <= pure pursuit's at the same point | {le} of {len(with_pp)} |")
    return lines + [""]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "mptrack"))
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "envelope"))
    ap.add_argument("--quick", action="store_true", help="a small grid (the test command)")
    ap.add_argument("--vary", action="append", default=[],
                    help="KEY=VALUE set at every point (e.g. feedback.steer_rate_weight=0.5)")
    ap.add_argument("--from-csv", help="redo the table and plot from an envelope.csv, no runs")
    a = ap.parse_args()
    scenarios, plants, schemes, axes = SCENARIOS, PLANTS, SCHEMES, AXES
    if a.quick:
        scenarios, plants, schemes = ["lane_change"], ["kinematic"], ["full", "pure_pursuit"]
        axes = {"lag": [0.7, 1.3], "untold": [0.0, 0.05]}
    os.makedirs(a.out, exist_ok=True)
    rows = []
    total = len(scenarios) * len(plants) * sum(len(v) for v in axes.values())
    done = 0
    if a.from_csv:
        with open(a.from_csv, newline="") as f:
            for r in csv.DictReader(f):
                r["value"] = float(r["value"])
                for k in ("rms_lat", "max_lat", "max_jerk"):
                    r[k] = float(r[k])
                for k in ("resets", "qp_failures"):
                    r[k] = int(r[k])
                rows.append(r)
        scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
        plants = list(dict.fromkeys(r["plant"] for r in rows))
        axes = {ax: None for ax in dict.fromkeys(r["axis"] for r in rows)}
    for sc in ([] if a.from_csv else scenarios):
        for plant in plants:
            for axis, values in axes.items():
                for value in values:
                    for r in run_point(a.bin, sc, plant, axis, value, schemes, a.vary):
                        if r["status"] != "ok":
                            sys.exit(f"{sc} {plant} {axis}={value} {r['scheme']}: {r['status']}")
                        rows.append({
                            "scenario": sc, "plant": plant, "axis": axis, "value": value,
                            "scheme": r["scheme"], "rms_lat": float(r["rms_lat"]),
                            "max_lat": float(r["max_lat"]), "resets": int(r["resets"]),
                            "qp_failures": int(r["qp_failures"] or 0),
                            "max_jerk": float(r["max_jerk"]),
                        })
                    done += 1
                    if done % 20 == 0 or done == total:
                        print(f"{done}/{total} points", file=sys.stderr, flush=True)
    if a.quick:
        # The lane change's bound of the closed-loop tests (LAT_RMS_TARGET, 0.05 m) at a
        # mismatch well inside the range: measured 0.013 m at every quick point.
        for r in rows:
            if r["scheme"] == "full" and not (r["resets"] == 0 and r["rms_lat"] <= 0.05):
                sys.exit(f"quick envelope: {r}")
    with open(os.path.join(a.out, "envelope.csv") if not a.from_csv else os.devnull, "w",
              newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| scenario | plant | axis | value | full lat RMS [m] | resets | pure pursuit [m] | full <= pp |",
             "|---|---|---|---:|---:|---:|---:|---|"]
    key = lambda r: (r["scenario"], r["plant"], r["axis"], r["value"])
    by = {}
    for r in rows:
        by.setdefault(key(r), {})[r["scheme"]] = r
    for k, v in by.items():
        full, pp = v.get("full"), v.get("pure_pursuit")
        if full and pp:
            ok = "yes" if full["rms_lat"] <= pp["rms_lat"] else "**no**"
            lines.append(f"| {k[0]} | {k[1]} | {k[2]} | {k[3]} | {full['rms_lat']:.4f} | "
                         f"{full['resets']} | {pp['rms_lat']:.4f} | {ok} |")
    with open(os.path.join(a.out, "envelope.md"), "w") as f:
        f.write("\n".join(summary(by) + lines) + "\n")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not importable: no envelope.svg", file=sys.stderr)
        return
    fig, axs = plt.subplots(len(plants), len(axes), figsize=(4 * len(axes), 3.2 * len(plants)),
                            squeeze=False)
    for i, plant in enumerate(plants):
        for j, axis in enumerate(axes):
            ax = axs[i][j]
            for si, sc in enumerate(scenarios):
                for scheme, style in [("full", "-"), ("pure_pursuit", ":")]:
                    pts = sorted((r["value"], r["rms_lat"]) for r in rows
                                 if r["scenario"] == sc and r["plant"] == plant
                                 and r["axis"] == axis and r["scheme"] == scheme)
                    if pts:
                        ax.plot([p[0] for p in pts], [p[1] for p in pts], style, marker="o",
                                ms=3, color=f"C{si}",
                                label=f"{sc} ({scheme})" if i == 0 and j == 0 else None)
            ax.set_yscale("log")
            ax.set_title(f"{plant}: {axis}", fontsize=9)
            ax.set_xlabel({"lag": "lag factor [-]", "rate": "rate limit [rad/s]",
                           "untold": "untold dead time [s]", "told": "told dead time [s]"}[axis])
            ax.set_ylabel("lateral RMS [m]")
    fig.legend(loc="lower center", ncol=4, fontsize=7)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(os.path.join(a.out, "envelope.svg"))
    fig.savefig(os.path.join(a.out, "envelope.png"), dpi=80)
    print(f"wrote {a.out}/envelope.csv, envelope.md, envelope.svg", file=sys.stderr)


if __name__ == "__main__":
    main()
