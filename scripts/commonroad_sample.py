#!/usr/bin/env python3
"""`mptrack run` on every CommonRoad scenario of a folder, one table of what came of each.

    python3 scripts/commonroad_sample.py [--bin target/debug/mptrack]
        [--dir tests/commonroad/sample] [--out target/commonroad-sample] [--timeout 300]
        [--check] [--min-solved N]

For each `*.xml` of `--dir` (default: the 32 real scenarios of tests/commonroad/sample,
copied unchanged from CommonRoad's public repositories, MANIFEST.tsv there), the script runs
`mptrack run FILE --out OUT/NAME/ks --commonroad-model ks` with a timeout; a scenario that
is solved (exit 0, a solution.xml) is run again with `--commonroad-model st`. It writes
`OUT/sample.md` (markdown) and `OUT/sample.csv` with one row per scenario:

- `file`, `category` (MANIFEST.tsv's, or empty);
- `status`: the exit status of the KS run (`timeout`, or `signal N` for a run killed by a
  signal);
- `result`: `solved`, `refused` (exit 1, an error), `goal_missed` (the run's own status for
  a missed goal, docs/commonroad.md), `not_tracked` (exit 3 or 4, the outcomes of
  README's exit-status list), `crash` (a panic: exit 101, or a signal), `timeout`;
- `reason`: for every result other than `solved`, the first line of the error on stderr;
- `lat_rms_m`: `rms.lat` of metrics.json (m), where the run wrote one;
- `goal`: `goal.reached` of metrics.json (`reached`, `missed`) or `-` when it has none;
- `ks`, `st`: the drivability checker's verdict on the KS and the ST solution (with
  `--check`): `valid`, or the checks it failed (`problems`, `start`, `feasibility`,
  `collision`, `road`, `goal`, `reader`: tests/commonroad/commonroad_checks.py); `-` without a solution;
- `time_s`: the wall time of the KS and ST runs together (s).

and a summary line: solved, refused by reason, valid by the checker, faults, total time.

`--check` needs CommonRoad's tools (commonroad-io, commonroad-drivability-checker: the venv
of scripts/test.sh, scripts/commonroad-requirements.txt); without it the script needs only
Python. The exit status is 1 when an invariant fails: a crash or a timeout, a run that exits
0 but whose metrics.json says the goal was missed (a silent miss), a refusal without an error
line, a solution the checker rejects (with `--check`), or fewer solved scenarios than
`--min-solved`.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "tests" / "commonroad" / "sample"
KNOWN_INVALID = ROOT / "tests" / "commonroad" / "known_invalid.tsv"

# Exit statuses of `mptrack run` (README, docs/commonroad.md).
EXIT_ERROR = 1
EXIT_OPTIMIZER_NEVER_SUCCEEDED = 3
EXIT_DIVERGED = 4
EXIT_GOAL_MISSED = 5
# Rust's exit status after a panic in the main thread.
EXIT_PANIC = 101

COLUMNS = ["file", "category", "status", "result", "reason", "lat_rms_m", "goal", "ks", "st",
           "time_s"]


@dataclass
class Run:
    """One `mptrack run` of one scenario with one vehicle model."""
    status: str
    result: str
    reason: str
    seconds: float
    out: Path
    metrics: dict | None = None
    solution: Path | None = None


@dataclass
class Row:
    file: str
    category: str
    ks: Run
    st: Run | None = None
    verdicts: dict[str, str] = field(default_factory=dict)

    def goal(self) -> str:
        g = (self.ks.metrics or {}).get("goal")
        if not isinstance(g, dict) or "reached" not in g:
            return "-"
        return "reached" if g["reached"] else "missed"

    def lat_rms(self) -> str:
        m = self.ks.metrics or {}
        v = m.get("rms", {}).get("lat")
        return f"{v:.3f}" if isinstance(v, (int, float)) else ""

    def seconds(self) -> float:
        return self.ks.seconds + (self.st.seconds if self.st else 0.0)

    def cells(self) -> list[str]:
        return [self.file, self.category, self.ks.status, self.ks.result, self.ks.reason,
                self.lat_rms(), self.goal(), self.verdicts.get("ks", "-"),
                self.verdicts.get("st", "-"), f"{self.seconds():.1f}"]


def first_error_line(stderr: str) -> str:
    """The first line of the error mptrack printed (`error: ...`), else the last line."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    for ln in lines:
        if ln.startswith("error:"):
            return ln[len("error:"):].strip()
    for ln in lines:
        if "panicked" in ln:
            return ln
    return lines[-1] if lines else ""


def run_one(binary: str, xml: Path, out: Path, model: str, timeout: float) -> Run:
    out.mkdir(parents=True, exist_ok=True)
    cmd = [binary, "run", str(xml), "--out", str(out), "--commonroad-model", model]
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return Run("timeout", "timeout", f"no result within {timeout:.0f} s",
                   time.monotonic() - t0, out)
    seconds = time.monotonic() - t0
    (out / "stderr.txt").write_text(proc.stderr)
    rc = proc.returncode
    reason = first_error_line(proc.stderr)
    metrics = None
    if (out / "metrics.json").is_file():
        try:
            metrics = json.loads((out / "metrics.json").read_text())
        except json.JSONDecodeError as e:
            return Run(str(rc), "crash", f"metrics.json is not JSON: {e}", seconds, out)
    if rc < 0:
        try:
            name = signal.Signals(-rc).name
        except ValueError:
            name = str(-rc)
        return Run(f"signal {-rc}", "crash", f"killed by {name}: {reason}", seconds, out,
                   metrics)
    if rc == 0:
        sol = out / "solution.xml"
        if not sol.is_file():
            return Run("0", "crash", "exit 0 without a solution.xml", seconds, out, metrics)
        return Run("0", "solved", "", seconds, out, metrics, sol)
    result = {
        EXIT_ERROR: "refused",
        EXIT_OPTIMIZER_NEVER_SUCCEEDED: "not_tracked",
        EXIT_DIVERGED: "not_tracked",
        EXIT_GOAL_MISSED: "goal_missed",
        EXIT_PANIC: "crash",
    }.get(rc, "crash")
    return Run(str(rc), result, reason, seconds, out, metrics)


CHECKER = ROOT / "tests" / "commonroad" / "commonroad_checks.py"


def checker_verdict(xml: Path, solution: Path, timeout: float) -> str:
    """The drivability checker's verdict on one solution: `valid`, or the failed checks
    (tests/commonroad/commonroad_checks.py, in a process of its own: a fault of the checker's
    C++ bindings is a verdict, not the end of the table). The details go to
    `checker.json` beside the solution."""
    try:
        proc = subprocess.run([sys.executable, str(CHECKER), str(xml), str(solution)],
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "checker timeout"
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or [""])[-1]
        return f"checker failed (exit {proc.returncode}): {last}"
    (solution.parent / "checker.json").write_text(proc.stdout)
    return json.loads(proc.stdout)["verdict"]


def reason_key(row: "Row") -> str:
    """A short reason to count alike refusals by: the message without the file, the
    element's line, ids, names and numbers, up to its first `:` or `;`; for a missed goal,
    the parts missed."""
    reason = row.ks.reason
    if row.ks.result == "goal_missed":
        missed = reason.split("): at time step", 1)[-1]
        parts = re.findall(r"(time step|velocity|orientation) [-\d.]+( m/s| rad)? not in|"
                           r"(position) \(", missed)
        names = [a or c for a, _, c in parts]
        return "goal missed: " + ", ".join(dict.fromkeys(names))
    m = re.search(r"CommonRoad: (line \d+, <[^>]*>: )?", reason)
    text = reason[m.end():] if m else reason.split(": ", 1)[-1]
    text = re.split(r"[:;]", text, maxsplit=1)[0]
    text = re.sub(r"\(`[^`]*`\)|\(ids [^)]*\)", "", text)
    text = re.sub(r"-?\d+(\.\d+)?", "N", text)
    return re.sub(r"\s+", " ", text).strip()


def markdown(rows: list[Row]) -> str:
    def esc(c: str) -> str:
        return c.replace("|", "\\|")

    out = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    out += ["| " + " | ".join(esc(c) for c in r.cells()) + " |" for r in rows]
    return "\n".join(out) + "\n"


def summary(rows: list[Row], checked: bool,
            known_invalid: dict[str, str]) -> tuple[str, list[str]]:
    """The summary line, and the failed invariants."""
    n = len(rows)
    solved = [r for r in rows if r.ks.result == "solved"]
    by_result: dict[str, int] = {}
    for r in rows:
        by_result[r.ks.result] = by_result.get(r.ks.result, 0) + 1
    reasons: dict[str, int] = {}
    for r in rows:
        if r.ks.result in ("refused", "not_tracked", "goal_missed"):
            k = reason_key(r)
            reasons[k] = reasons.get(k, 0) + 1
    problems = []
    for r in rows:
        if r.ks.result in ("crash", "timeout"):
            problems.append(f"{r.file}: {r.ks.result}: {r.ks.reason}")
        if r.st and r.st.result != "solved":
            problems.append(f"{r.file}: the ST run: {r.st.result}: {r.st.reason}")
        if r.ks.result == "solved" and r.goal() == "missed":
            problems.append(f"{r.file}: exit 0 but metrics.json says the goal was missed")
        if r.ks.result in ("refused", "not_tracked", "goal_missed") and not r.ks.reason:
            problems.append(f"{r.file}: {r.ks.result} without an error line")
        if checked and r.ks.result == "solved":
            for m in ("ks", "st"):
                verdict = r.verdicts.get(m, "not checked")
                expected = known_invalid.get(r.file)
                if expected is not None:
                    # A known failure: it must fail exactly as written down, so that the
                    # list cannot hide a new failure nor outlive its fix.
                    if verdict != expected:
                        problems.append(f"{r.file}: the {m.upper()} solution: {verdict}, "
                                        f"but {KNOWN_INVALID.name} expects {expected!r}: "
                                        "update the list")
                elif verdict != "valid":
                    problems.append(f"{r.file}: the {m.upper()} solution: {verdict}")
    for f in sorted(set(known_invalid) - {r.file for r in rows if r.ks.result == "solved"}):
        if any(r.file == f for r in rows):
            problems.append(f"{f}: listed in {KNOWN_INVALID.name} but not solved: update the list")
    parts = [f"{len(solved)}/{n} solved"]
    if checked:
        valid = sum(1 for r in solved if r.verdicts.get("ks") == r.verdicts.get("st") == "valid")
        parts.append(f"{valid}/{len(solved)} valid by the drivability checker (KS and ST)")
    parts += [f"{k}: {v}" for k, v in sorted(by_result.items()) if k != "solved"]
    total = sum(r.seconds() for r in rows)
    parts.append(f"{total:.0f} s in all, {total / max(n, 1):.1f} s per scenario")
    line = "; ".join(parts)
    if reasons:
        line += "\nrefused by reason: " + "; ".join(
            f"{v} x {k}" for k, v in sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0])))
    return line, problems


def known(path: Path) -> dict[str, str]:
    """The known-invalid list: file -> the checker's verdict it must give."""
    if not path.is_file():
        return {}
    with path.open() as f:
        return {r["file"]: r["verdict"] for r in csv.DictReader(
            (line for line in f if not line.startswith("#")), delimiter="\t")}


def manifest(folder: Path) -> dict[str, str]:
    path = folder / "MANIFEST.tsv"
    if not path.is_file():
        return {}
    with path.open() as f:
        return {r["file"]: r.get("category", "") for r in csv.DictReader(f, delimiter="\t")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default=os.environ.get("MPTRACK_BIN",
                                                    str(ROOT / "target" / "debug" / "mptrack")))
    ap.add_argument("--dir", type=Path, default=SAMPLE, help="folder of CommonRoad XML files")
    ap.add_argument("--out", type=Path, default=ROOT / "target" / "commonroad-sample")
    ap.add_argument("--timeout", type=float, default=300.0,
                    help="per scenario and vehicle model (s)")
    ap.add_argument("--check", action="store_true",
                    help="check every solution with CommonRoad's drivability checker")
    ap.add_argument("--min-solved", type=int, default=0,
                    help="fail when fewer scenarios are solved")
    ap.add_argument("--only", nargs="*", default=None, help="file names (or stems) to run")
    ap.add_argument("--known-invalid", type=Path, default=KNOWN_INVALID,
                    help="TSV (file, verdict, why) of solved scenarios whose solutions the "
                         "checker is known to reject, with the verdict it must give")
    args = ap.parse_args()

    files = sorted(args.dir.glob("*.xml"))
    if args.only:
        wanted = set(args.only)
        files = [f for f in files if f.name in wanted or f.stem in wanted]
    if not files:
        print(f"no CommonRoad files (*.xml) in {args.dir}", file=sys.stderr)
        return 1
    categories = manifest(args.dir)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for xml in files:
        base = args.out / xml.stem
        ks = run_one(args.bin, xml, base / "ks", "ks", args.timeout)
        row = Row(xml.name, categories.get(xml.name, ""), ks)
        if ks.result == "solved":
            row.st = run_one(args.bin, xml, base / "st", "st", args.timeout)
            if args.check:
                row.verdicts["ks"] = checker_verdict(xml, ks.solution, args.timeout)
                if row.st.solution is not None:
                    row.verdicts["st"] = checker_verdict(xml, row.st.solution, args.timeout)
        rows.append(row)
        print(" | ".join(row.cells()), flush=True)

    table = markdown(rows)
    with (args.out / "sample.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(r.cells() for r in rows)
    line, problems = summary(rows, args.check, known(args.known_invalid))
    solved = sum(1 for r in rows if r.ks.result == "solved")
    if solved < args.min_solved:
        problems.append(f"{solved} solved, fewer than --min-solved {args.min_solved}")
    (args.out / "sample.md").write_text(table + "\n" + line + "\n")
    print()
    print(table)
    print(line)
    print(f"wrote {args.out / 'sample.md'} and {args.out / 'sample.csv'}")
    for p in problems:
        print(f"FAIL: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
