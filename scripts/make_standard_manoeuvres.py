#!/usr/bin/env python3
"""Writes the standard manoeuvres' reference CSVs into scenarios/.

Usage: make_standard_manoeuvres.py          write the files
       make_standard_manoeuvres.py --check  regenerate in memory and compare with the
                                            committed files (exit status 1 on a mismatch)

Every reference has the columns t [s], s [m], y [m], theta [rad], v [m/s], delta [rad],
sampled every 0.1 s. (s, y) is the rear-axle position in world coordinates, theta the
heading of the path, v the constant speed, and delta = atan(L kappa) the steering angle
that makes the kinematic model (eq. 2) follow the path's curvature kappa exactly, with the
wheelbase L = 2.8 m of the prediction model.

1. curve_r100_20mps.csv: a left curve of constant radius R = 100 m at 20 m/s
   (v^2 / R = 4 m/s^2). Curvature as a function of arc length sigma:
     straight lead-in    60 m (3 s)                      kappa = 0
     entry clothoid      25 m, kappa linear 0 -> 1/R     heading gain 25 / (2 R) = 0.125 rad
     arc                100 m, kappa = 1/R               heading gain 100 / R    = 1.0 rad
     exit clothoid       25 m, kappa linear 1/R -> 0     heading gain            = 0.125 rad
     straight lead-out   up to t = 30 s (390 m)
   The arc length 1.0 R makes the total heading change exactly 1.25 rad. The curve lasts
   7.5 s (t = 3 .. 10.5 s); 30 s of reference cover a 20 s closed loop plus the 5 s optimizer
   horizon and 5 s of margin. The heading is the exact integral of kappa (piecewise
   quadratic in sigma); the position is the integral of (cos theta, sin theta) d sigma (the
   Fresnel integrals on the clothoids) by Simpson's rule on a 1 mm grid of arc length.
   At constant speed t = sigma / v, so every 0.1 s is every 2 m of arc.

2. iso3888_1_60kmh.csv and iso3888_1_gates.csv: the ISO 3888-1:1999 double lane change
   (severe lane change), here to the left, at 60 km/h = 16.667 m/s, constant speed.
   The track of the standard for a vehicle width w = 1.8 m (a mid-size saloon; the [host]
   default of 1.9 m would widen the gates by 0.11 .. 0.13 m):
     section 1  entry lane  15 m long, width 1.1 w + 0.25 = 2.23 m
     section 2  gap         30 m
     section 3  side lane   25 m long, width 1.2 w + 0.25 = 2.41 m, lane offset 3.5 m
     section 4  gap         25 m
     section 5  exit lane   15 m long, width 1.3 w + 0.25 = 2.59 m
     section 6  exit lane   15 m long, width 1.3 w + 0.25 = 2.59 m
   125 m of track in all. The lane offset of 3.5 m is read as the standard's figure draws it:
   between the right-hand cone lines of sections 1 and 3; the right-hand cone lines of
   sections 1, 5 and 6 are in line. (Simulation tools differ here: some put the side lane's
   centre-line 3.5 m off, 0.09 m less than ours.) With the entry lane centred on y = 0 the
   gate centre-lines are therefore
     section 1      y = 0
     section 3      y = 3.5 + (1.2 w - 1.1 w) / 2 = 3.59 m
     sections 5, 6  y = (1.3 w - 1.1 w) / 2     = 0.18 m
   The track starts after a 50 m (3 s) straight lead-in: section 1 spans s = 50 .. 65 m,
   section 3 s = 95 .. 120 m, sections 5 and 6 s = 145 .. 175 m.
   The reference centre-line y(s) is the gate centre-line inside every gate and two
   minimum-jerk (quintic) transitions that fill the gaps exactly:
     s = 65 .. 95 m    y: 0    -> 3.59 m
     s = 120 .. 145 m  y: 3.59 -> 0.18 m
   y = y0 + D (10 r^3 - 15 r^4 + 6 r^5), r = (s - s0) / l: zero slope and zero curvature at
   both ends (so delta is continuous; the unique quintic with these end conditions), with
   y'' peaking at 5.77 D / l^2. The path's peak curvature is 0.0227 1/m (6.3 m/s^2, delta
   0.063 rad, heading up to 0.22 rad) in section 2 and 0.0309 1/m (8.6 m/s^2, delta 0.086
   rad, heading up to 0.25 rad) in section 4. Filling the whole gap keeps the peak lateral
   acceleration lowest. The rear axle is straight and on the gate centre-line inside the
   gates, where the lateral room per side is 0.5 (gate width - w): 0.215 m, 0.305 m and
   0.395 m; the front axle enters sections 3 and 5 while the rear one still turns, and
   is off the centre-line by less than 0.07 m there (tests/manoeuvres.rs checks both
   axles' wheels against the cone lines). The pose is the path's: theta = atan(dy/ds),
   kappa = y'' / (1 + y'^2)^(3/2), and s(t) is integrated so that |(ds/dt, dy/dt)| = v
   (RK4 on ds/dt = v / sqrt(1 + y'(s)^2), 1 ms steps). 25 s of reference cover a 15 s closed
   loop plus the horizon and margin; the track is passed at t = 3 .. 10.5 s.
   iso3888_1_gates.csv has one row per gated section: s_start, s_end [m] of the section
   and y_left, y_right [m], the left and right cone lines (track limits).
"""
import argparse
import math
import pathlib
import sys

WHEELBASE = 2.8  # L [m], the prediction model's default
DT_OUT = 0.1  # [s] row spacing

# The curve.
CURVE_V = 20.0  # [m/s]
CURVE_R = 100.0  # [m]
CURVE_CLOTHOID = 25.0  # [m] each
CURVE_HEADING = 1.25  # [rad] total heading change
CURVE_LEAD_IN = 60.0  # [m]
CURVE_T_END = 30.0  # [s]
CURVE_DSIGMA = 0.001  # [m] integration grid

# ISO 3888-1.
ISO_V = 60.0 / 3.6  # [m/s]
ISO_WIDTH = 1.8  # vehicle width w [m]
ISO_OFFSET = 3.5  # lane offset of section 3 [m], between the right-hand cone lines
ISO_LEAD_IN = 50.0  # [m] before section 1
ISO_T_END = 25.0  # [s]
ISO_DT_INT = 0.001  # [s] integration step


def curve_arc_length():
    """Arc length of the constant-radius part so that the total heading is CURVE_HEADING."""
    return CURVE_R * (CURVE_HEADING - CURVE_CLOTHOID / CURVE_R)


def curve_heading_and_curvature(sigma):
    """theta(sigma) [rad] and kappa(sigma) [1/m] along the curve's arc length sigma [m]."""
    r, lc, arc = CURVE_R, CURVE_CLOTHOID, curve_arc_length()
    s1 = CURVE_LEAD_IN
    s2 = s1 + lc
    s3 = s2 + arc
    s4 = s3 + lc
    if sigma <= s1:
        return 0.0, 0.0
    if sigma <= s2:
        u = sigma - s1
        return u * u / (2.0 * r * lc), u / (r * lc)
    th2 = lc / (2.0 * r)
    if sigma <= s3:
        return th2 + (sigma - s2) / r, 1.0 / r
    th3 = th2 + arc / r
    if sigma <= s4:
        u = sigma - s3
        return th3 + u / r - u * u / (2.0 * r * lc), (lc - u) / (r * lc)
    return th3 + lc / (2.0 * r), 0.0


def curve_rows():
    steps_per_row = round(CURVE_V * DT_OUT / CURVE_DSIGMA)
    rows_n = round(CURVE_T_END / DT_OUT)
    x = y = 0.0
    rows = []
    for k in range(rows_n + 1):
        sigma0 = k * CURVE_V * DT_OUT
        th, kap = curve_heading_and_curvature(sigma0)
        rows.append((k * DT_OUT, x, y, th, CURVE_V, math.atan(WHEELBASE * kap)))
        if k == rows_n:
            break
        # Simpson's rule on each 1 mm step (the integrand is smooth within a step).
        for j in range(steps_per_row):
            a = sigma0 + j * CURVE_DSIGMA
            ta = curve_heading_and_curvature(a)[0]
            tm = curve_heading_and_curvature(a + 0.5 * CURVE_DSIGMA)[0]
            tb = curve_heading_and_curvature(a + CURVE_DSIGMA)[0]
            x += CURVE_DSIGMA / 6.0 * (math.cos(ta) + 4.0 * math.cos(tm) + math.cos(tb))
            y += CURVE_DSIGMA / 6.0 * (math.sin(ta) + 4.0 * math.sin(tm) + math.sin(tb))
    return rows


def iso_gates():
    """(s_start, s_end, y_left, y_right) of sections 1, 3, 5, 6 [m]."""
    w = ISO_WIDTH
    widths = [1.1 * w + 0.25, 1.2 * w + 0.25, 1.3 * w + 0.25, 1.3 * w + 0.25]
    right0 = -0.5 * widths[0]
    rights = [right0, right0 + ISO_OFFSET, right0, right0]
    s1 = ISO_LEAD_IN
    starts = [s1, s1 + 15.0 + 30.0, s1 + 15.0 + 30.0 + 25.0 + 25.0, s1 + 110.0]
    lengths = [15.0, 25.0, 15.0, 15.0]
    return [
        (s0, s0 + ln, yr + wd, yr)
        for s0, ln, wd, yr in zip(starts, lengths, widths, rights)
    ]


def iso_transitions():
    """(s0, length, y0, D) of the two quintic transitions, filling the gaps."""
    g = iso_gates()
    centre = [0.5 * (gl + gr) for _, _, gl, gr in g]
    return [
        (g[0][1], g[1][0] - g[0][1], centre[0], centre[1] - centre[0]),
        (g[1][1], g[2][0] - g[1][1], centre[1], centre[2] - centre[1]),
    ]


ISO_TRANSITIONS = iso_transitions()


def iso_path(s):
    """y(s) [m], y'(s), y''(s) [1/m] of the centre-line."""
    y = ISO_TRANSITIONS[0][2]
    for s0, ln, _, d in ISO_TRANSITIONS:
        r = (s - s0) / ln
        if r >= 1.0:
            y += d
        elif r > 0.0:
            y += d * (10 * r**3 - 15 * r**4 + 6 * r**5)
            dy = d * (30 * r**2 - 60 * r**3 + 30 * r**4) / ln
            ddy = d * (60 * r - 180 * r**2 + 120 * r**3) / (ln * ln)
            return y, dy, ddy
    return y, 0.0, 0.0


def iso_rows():
    steps = round(ISO_T_END / ISO_DT_INT)
    every = round(DT_OUT / ISO_DT_INT)

    def f(s):
        dy = iso_path(s)[1]
        return ISO_V / math.sqrt(1.0 + dy * dy)

    s = 0.0
    rows = []
    h = ISO_DT_INT
    for k in range(steps + 1):
        if k % every == 0:
            y, dy, ddy = iso_path(s)
            kappa = ddy / (1.0 + dy * dy) ** 1.5
            rows.append((k * h, s, y, math.atan2(dy, 1.0), ISO_V, math.atan(WHEELBASE * kappa)))
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return rows


def csv_text(comment, header, rows):
    lines = [f"# {comment}; written by scripts/make_standard_manoeuvres.py", header]
    lines += [",".join(f"{x:.9g}" for x in r) for r in rows]
    return "\n".join(lines) + "\n"


def outputs():
    """{file name: text} of every file this script writes."""
    cols = "t,s,y,theta,v,delta"
    return {
        "curve_r100_20mps.csv": csv_text(
            "left curve R = 100 m at 20 m/s, 25 m clothoids, 1.25 rad", cols, curve_rows()
        ),
        "iso3888_1_60kmh.csv": csv_text(
            "ISO 3888-1 double lane change at 60 km/h, vehicle width 1.8 m", cols, iso_rows()
        ),
        "iso3888_1_gates.csv": csv_text(
            "ISO 3888-1 gates (sections 1, 3, 5, 6) for a vehicle width of 1.8 m",
            "s_start,s_end,y_left,y_right",
            iso_gates(),
        ),
    }


# Comparison tolerance of --check: 9 significant digits are printed, so two renderings of
# the same value differ by at most one unit in the 9th digit; values that are rounding noise
# around zero (|x| < ABS_TOL) compare equal.
REL_TOL = 1e-8
ABS_TOL = 1e-9


def compare(name, want, have):
    """None if `have` matches `want` to the printed precision, else a message."""
    wl, hl = want.splitlines(), have.splitlines()
    if len(wl) != len(hl):
        return f"{name}: {len(hl)} lines, expected {len(wl)}"
    for i, (a, b) in enumerate(zip(wl, hl), start=1):
        if a == b:
            continue
        if a.startswith("#") or i == 2:
            return f"{name}:{i}: `{b}`, expected `{a}`"
        fa, fb = a.split(","), b.split(",")
        if len(fa) != len(fb):
            return f"{name}:{i}: {len(fb)} fields, expected {len(fa)}"
        for x, z in zip(fa, fb):
            x, z = float(x), float(z)
            if abs(x - z) > max(ABS_TOL, REL_TOL * max(abs(x), abs(z))):
                return f"{name}:{i}: `{b}`, expected `{a}`"
    return None


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="compare with the committed files")
    args = p.parse_args()
    out_dir = pathlib.Path(__file__).resolve().parent.parent / "scenarios"
    failures = 0
    for name, text in outputs().items():
        path = out_dir / name
        if args.check:
            have = path.read_text() if path.exists() else ""
            msg = compare(name, text, have) if have else f"{name}: missing"
            if msg:
                print(f"MISMATCH {msg}", file=sys.stderr)
                failures += 1
            else:
                print(f"ok {path}")
        else:
            path.write_text(text)
            print(f"wrote {path} ({len(text.splitlines()) - 2} rows)")
    if failures:
        print(f"{failures} file(s) differ; rerun scripts/make_standard_manoeuvres.py", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
