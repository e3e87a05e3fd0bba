#!/usr/bin/env python3
"""Times peer QP solvers on the paper test's QP, in one run, beside our own solver.

The QP is the one `mptrack optimize --dump-qp` writes (`qp.json`: P, q, A, l, u and our
solution x; min 1/2 x'Px + q'x s.t. l <= A x <= u, the first n rows of A being the simple
bounds). Peers: DAQP (dual active set), quadprog (Goldfarb-Idnani) and HPIPM if its Python
wheel `hpipm_python` is importable (it is not on the registry this was written for; the
script says so). Each peer's time is the median and 99th percentile over `--repeats` calls
of its solve function from Python, so it includes a few microseconds of call overhead; the
distance of its solution to ours is printed as a check.

The peers are installed pinned (scripts/requirements-peers.txt) into target/peers-venv by
this script on its first run; nothing is installed by hand.

    python3 scripts/bench_peers.py [qp.json] [--repeats 2000]

Without a file, the QP is produced with `target/release/mptrack optimize --dump-qp` (built
with cargo if missing), and our own times come from `mptrack bench --json` in the same run.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV = os.path.join(ROOT, "target", "peers-venv")
REQ = os.path.join(ROOT, "scripts", "requirements-peers.txt")
MPTRACK = os.path.join(ROOT, "target", "release", "mptrack")


def ensure_venv():
    """Re-executes this script inside target/peers-venv, creating it first if needed."""
    py = os.path.join(VENV, "bin", "python")
    if os.path.realpath(sys.prefix) == os.path.realpath(VENV):
        return
    if not os.path.exists(py):
        subprocess.run([sys.executable, "-m", "venv", VENV], check=True)
        subprocess.run([py, "-m", "pip", "install", "-q", "-r", REQ], check=True)
    os.execv(py, [py] + sys.argv)


def ensure_mptrack():
    if not os.path.exists(MPTRACK):
        subprocess.run(["cargo", "build", "--release", "-p", "mptrack-cli"], cwd=ROOT, check=True)


def stats_us(samples_ns):
    s = sorted(samples_ns)
    p99 = s[min(len(s) - 1, int(round(0.99 * (len(s) - 1))))]
    return statistics.median(s) / 1e3, p99 / 1e3


def time_calls(f, repeats):
    f()  # warm-up
    samples = []
    for _ in range(repeats):
        t = time.perf_counter_ns()
        f()
        samples.append(time.perf_counter_ns() - t)
    return stats_us(samples)


def main():
    ensure_venv()
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("qp", nargs="?", help="qp.json from `mptrack optimize --dump-qp`")
    ap.add_argument("--repeats", type=int, default=2000)
    args = ap.parse_args()

    own = None
    path = args.qp
    if path is None:
        ensure_mptrack()
        out = os.path.join(ROOT, "target", "peers")
        subprocess.run([MPTRACK, "optimize", "--dump-qp", "--out", out], check=True,
                       stdout=subprocess.DEVNULL)
        path = os.path.join(out, "qp.json")
        bench = subprocess.run([MPTRACK, "bench", "--json", "--solves", str(args.repeats)],
                               check=True, capture_output=True, text=True)
        own = json.loads(bench.stdout)
    with open(path) as fh:
        d = json.load(fh)
    P = np.array(d["P"], dtype=float)
    q = np.array(d["q"], dtype=float)
    A = np.array(d["A"], dtype=float)
    lo = np.array(d["l"], dtype=float)
    hi = np.array(d["u"], dtype=float)
    x_ref = np.array(d["x"], dtype=float)
    n = len(q)
    big = 1e20  # |side| >= 1e30 in the file means "none"
    rows = []

    # DAQP: the first n sides are simple bounds on x, the rest rows of A[n:].
    try:
        import daqp
        from ctypes import c_int

        a_gen = np.ascontiguousarray(A[n:])
        sense = np.zeros(len(lo), dtype=c_int)
        bu = np.where(hi >= big, 1e30, hi)
        bl = np.where(lo <= -big, -1e30, lo)

        def run_daqp():
            return daqp.solve(P, q, a_gen, bu, bl, sense)

        x, _, flag, _ = run_daqp()
        med, p99 = time_calls(run_daqp, args.repeats)
        rows.append(("DAQP " + getattr(daqp, "__version__", ""), med, p99,
                     float(np.max(np.abs(np.asarray(x) - x_ref))), f"exitflag {flag}"))
    except Exception as e:  # noqa: BLE001 - report any failure of a peer and go on
        rows.append(("DAQP", None, None, None, f"failed: {e}"))

    # quadprog: min 1/2 x'Gx - a'x s.t. C'x >= b (finite sides only).
    try:
        import quadprog

        cs, bs = [], []
        for i in range(len(lo)):
            if lo[i] > -big:
                cs.append(A[i]); bs.append(lo[i])
            if hi[i] < big:
                cs.append(-A[i]); bs.append(-hi[i])
        C = np.ascontiguousarray(np.array(cs).T)
        b = np.array(bs)
        G = np.ascontiguousarray(P)
        a = -q

        def run_qp():
            return quadprog.solve_qp(G, a, C, b, 0)

        x = run_qp()[0]
        med, p99 = time_calls(run_qp, args.repeats)
        rows.append(("quadprog", med, p99, float(np.max(np.abs(x - x_ref))), ""))
    except Exception as e:  # noqa: BLE001
        rows.append(("quadprog", None, None, None, f"failed: {e}"))

    try:
        import hpipm_python  # noqa: F401

        rows.append(("HPIPM", None, None, None, "installed, but no dense-QP timing written"))
    except ImportError:
        rows.append(("HPIPM", None, None, None, "no wheel `hpipm_python` on the registry"))

    print(f"QP: {path} (n = {n}, {int(np.sum(lo > -big) + np.sum(hi < big))} sides), "
          f"{args.repeats} calls each")
    if own is not None:
        rows = [(f"mptrack {c['backend']} {c['start']} (build+solve)", c["median_us"],
                 c["p99_us"], None, "`mptrack bench --json`, same run") for c in own["cases"]] + rows
    print(f"{'solver':<40} {'median [us]':>12} {'p99 [us]':>10} {'|x - x_own|':>12}  note")
    def cell(v, fmt, width):
        return format(v, fmt) if v is not None else "-".rjust(width)

    for name, med, p99, dx, note in rows:
        print(f"{name:<40} {cell(med, '12.1f', 12)} {cell(p99, '10.1f', 10)} "
              f"{cell(dx, '12.1e', 12)}  {note}")


if __name__ == "__main__":
    main()
