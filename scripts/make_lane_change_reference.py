#!/usr/bin/env python3
"""Writes scenarios/lane_change_25mps.csv: a single left lane change at 25 m/s.

Straight for 3 s, then a minimum-jerk (quintic) lateral move of 3.5 m over 4 s, then
straight, 25 s in all (15 s of closed loop plus the 5 s horizon and margin), sampled
every 0.1 s. The pose follows the kinematic model: theta = atan2(y', s'), with
|(s', y')| = v, so s is integrated with v cos(theta) (trapezoidal on a 1 ms grid).
Columns: t [s], s [m], y [m], theta [rad], v [m/s].
"""
import math
import pathlib

V = 25.0
T0, TC, DY = 3.0, 4.0, 3.5
DT_OUT, DT_INT, T_END = 0.1, 0.001, 25.0


def lateral_rate(t):
    """dy/dt of the quintic y = DY (10 r^3 - 15 r^4 + 6 r^5), r = (t - T0) / TC."""
    r = (t - T0) / TC
    if r <= 0.0 or r >= 1.0:
        return 0.0
    return DY * (30 * r**2 - 60 * r**3 + 30 * r**4) / TC


def lateral(t):
    r = min(max((t - T0) / TC, 0.0), 1.0)
    return DY * (10 * r**3 - 15 * r**4 + 6 * r**5)


def main():
    out = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "lane_change_25mps.csv"
    steps = round(T_END / DT_INT)
    every = round(DT_OUT / DT_INT)
    s = 0.0
    rows = []
    for k in range(steps + 1):
        t = k * DT_INT
        vy = lateral_rate(t)
        vs = math.sqrt(max(V * V - vy * vy, 0.0))
        if k % every == 0:
            rows.append((t, s, lateral(t), math.atan2(vy, vs), V))
        t1 = t + DT_INT
        vy1 = lateral_rate(t1)
        vs1 = math.sqrt(max(V * V - vy1 * vy1, 0.0))
        s += 0.5 * (vs + vs1) * DT_INT
    with out.open("w") as f:
        f.write("# single lane change at 25 m/s; written by scripts/make_lane_change_reference.py\n")
        f.write("t,s,y,theta,v\n")
        for r in rows:
            f.write(",".join(f"{x:.9g}" for x in r) + "\n")
    print(f"wrote {out} ({len(rows)} rows)")


if __name__ == "__main__":
    main()
