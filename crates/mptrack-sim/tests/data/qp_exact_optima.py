#!/usr/bin/env python3
"""Exact outcomes of the QPs in qp_regressions.toml, written to qp_regression_optima.toml.

Usage (from this directory, Python >= 3.11, standard library only):

    python3 qp_exact_optima.py > qp_regression_optima.toml

An independent computation: nothing of mptrack is used, and no floating point. Every
f64 of the problem is turned into the rational number it stands for (`Fraction(float)`
is exact), and the problem

    minimize 1/2 x'Px + q'x  subject to  lb <= x <= ub,  l <= A x <= u

(P symmetric positive definite) is solved by enumerating active sets in exact rational
arithmetic. Write every finite side as g'x >= c (a lower side: g = a, c = l; an upper
side: g = -a, c = -u). x* is the optimum if and only if it is feasible and there are
multipliers nu >= 0 on the sides active at x* with P x* + q = sum nu_k g_k (KKT; with
P > 0 these conditions are sufficient and the optimum is unique). By Caratheodory's
theorem the multipliers can be chosen on a linearly independent subset S of the active
sides, and for such an S the KKT system

    [ P   -G_S' ] [ x  ]   [ -q  ]
    [ G_S   0   ] [ nu ] = [ c_S ]

is nonsingular. So: for every subset S of at most n sides with linearly independent
rows, solve that system exactly; S gives the optimum when nu >= 0 and x satisfies every
side. A feasible problem has exactly one such x; when no subset gives one, the feasible
set is empty: the problem is infeasible (an exact certificate, not a tolerance).

The output gives, per problem, `status` ("solved" or "infeasible") and, when solved, the
optimum `x` and the objective, each the f64 nearest to the exact rational value, and
the sides of the subset S that certifies it (for example "lb1", "ub4", "l0", "u2").
"""

import itertools
import math
import pathlib
import sys
import tomllib
from fractions import Fraction


def solve_exact(m, rhs):
    """Solves m y = rhs exactly (Gauss-Jordan over the rationals); None if singular."""
    k = len(m)
    aug = [list(row) + [b] for row, b in zip(m, rhs)]
    for col in range(k):
        piv = next((r for r in range(col, k) if aug[r][col] != 0), None)
        if piv is None:
            return None
        aug[col], aug[piv] = aug[piv], aug[col]
        pv = aug[col][col]
        aug[col] = [v / pv for v in aug[col]]
        for r in range(k):
            if r != col and aug[r][col] != 0:
                f = aug[r][col]
                aug[r] = [a - f * b for a, b in zip(aug[r], aug[col])]
    return [aug[r][k] for r in range(k)]


def rank(rows):
    """Rank of a list of rational row vectors."""
    rows = [list(r) for r in rows]
    rk, ncol = 0, len(rows[0]) if rows else 0
    for col in range(ncol):
        piv = next((r for r in range(rk, len(rows)) if rows[r][col] != 0), None)
        if piv is None:
            continue
        rows[rk], rows[piv] = rows[piv], rows[rk]
        for r in range(len(rows)):
            if r != rk and rows[r][col] != 0:
                f = rows[r][col] / rows[rk][col]
                rows[r] = [a - f * b for a, b in zip(rows[r], rows[rk])]
        rk += 1
    return rk


def sides(case):
    """Every finite side as (name, g, c) with g'x >= c, in rationals."""
    n = len(case["q"])
    out = []
    for j in range(n):
        e = [Fraction(int(i == j)) for i in range(n)]
        if math.isfinite(case["lb"][j]):
            out.append((f"lb{j}", e, Fraction(case["lb"][j])))
        if math.isfinite(case["ub"][j]):
            out.append((f"ub{j}", [-v for v in e], -Fraction(case["ub"][j])))
    for r, row in enumerate(case["a"]):
        a = [Fraction(v) for v in row]
        if math.isfinite(case["l"][r]):
            out.append((f"l{r}", a, Fraction(case["l"][r])))
        if math.isfinite(case["u"][r]):
            out.append((f"u{r}", [-v for v in a], -Fraction(case["u"][r])))
    return out


def optimum(case):
    """(x, active subset) of the exact optimum, or None when the problem is infeasible."""
    p = [[Fraction(v) for v in row] for row in case["p"]]
    q = [Fraction(v) for v in case["q"]]
    n = len(q)
    all_sides = sides(case)
    found = None
    for size in range(min(n, len(all_sides)) + 1):
        for s in itertools.combinations(all_sides, size):
            g = [side[1] for side in s]
            if size and rank(g) < size:
                continue
            kkt = [p[i] + [-g[k][i] for k in range(size)] for i in range(n)]
            kkt += [g[k] + [Fraction(0)] * size for k in range(size)]
            sol = solve_exact(kkt, [-v for v in q] + [side[2] for side in s])
            x, nu = sol[:n], sol[n:]
            if any(v < 0 for v in nu):
                continue
            if any(sum(gi * xi for gi, xi in zip(gs, x)) < c for _, gs, c in all_sides):
                continue
            if found is not None and found[0] != x:
                sys.exit("two different KKT points: P is not positive definite")
            found = (x, [side[0] for side in s])
    return found


def objective(case, x):
    p = [[Fraction(v) for v in row] for row in case["p"]]
    q = [Fraction(v) for v in case["q"]]
    n = len(q)
    px = [sum(p[i][j] * x[j] for j in range(n)) for i in range(n)]
    return sum(x[i] * (px[i] / 2 + q[i]) for i in range(n))


def main():
    here = pathlib.Path(__file__).resolve().parent
    cases = tomllib.loads((here / "qp_regressions.toml").read_text())
    print("# Exact outcomes of the QPs of qp_regressions.toml, read by tests/properties.rs.")
    print("# Written by qp_exact_optima.py (Python standard library, exact rational")
    print("# arithmetic; see its docstring): do not edit by hand, rerun the script:")
    print("#   python3 qp_exact_optima.py > qp_regression_optima.toml")
    print("# status: \"solved\" or \"infeasible\" (no point satisfies every side, certified by")
    print("# exhausting the active sets); x: the optimum and objective: 1/2 x'Px + q'x at it,")
    print("# each the f64 nearest to the exact value; active: the sides of the certifying")
    print("# active set (lbJ / ubJ: bound of x_J; lR / uR: side of row R).")
    for name, case in cases.items():
        print(f"\n[{name}]")
        res = optimum(case)
        if res is None:
            print('status = "infeasible"')
            continue
        x, active = res
        print('status = "solved"')
        print("x = [" + ", ".join(repr(float(v)) for v in x) + "]")
        print(f"objective = {float(objective(case, x))!r}")
        print("active = [" + ", ".join(f'"{a}"' for a in active) + "]")


if __name__ == "__main__":
    main()
