//! The standard manoeuvres of `scenarios/` (issue 7, item 6): the R = 100 m clothoid curve
//! at 20 m/s and the ISO 3888-1 double lane change at 60 km/h. The reference geometry is
//! checked against values computed here from the manoeuvres' definitions (not from the
//! generator), the scenario files parse, and the committed CSVs are what
//! `scripts/make_standard_manoeuvres.py` writes.

use std::path::{Path, PathBuf};

use mptrack::model::{State, idx};
use mptrack::reference::Reference;
use mptrack_sim::scenario::Scenario;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read(rel: &str) -> String {
    let path = repo_root().join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn reference(csv: &str) -> Reference {
    mptrack_sim::reference_csv::from_csv_str(&read(&format!("scenarios/{csv}")))
        .unwrap_or_else(|e| panic!("{csv}: {e}"))
}

fn scenario(toml: &str) -> Scenario {
    Scenario::from_toml_str(&read(&format!("scenarios/{toml}")))
        .unwrap_or_else(|e| panic!("{toml}: {e}"))
}

/// Wheelbase of the prediction model [m]: `delta = atan(L kappa)`.
const WHEELBASE: f64 = 2.8;
/// Row spacing of both references [s].
const DT: f64 = 0.1;
/// The CSVs print 9 significant digits: values agree with an exact computation to a few
/// units in the 9th digit of their magnitude (speeds ~ 20 m/s, positions up to ~ 500 m).
const PRINT_REL: f64 = 1e-8;
/// Positions are below 1000 m, so each printed coordinate is within 5e-6 m (9 digits) and a
/// difference of two within 1e-5 m.
const POSITION_PRINT_TOL: f64 = 1e-5;

// --- The curve -----------------------------------------------------------------------

const CURVE_R: f64 = 100.0;
const CURVE_V: f64 = 20.0;
const CURVE_CLOTHOID: f64 = 25.0;
const CURVE_HEADING: f64 = 1.25;
/// Straight lead-in before the entry clothoid [m] (3 s).
const CURVE_LEAD_IN: f64 = 60.0;

/// Tolerance of the curvature from finite differences of the heading [1/m]: a row is
/// `v dt` = 2 m of arc; the mean curvature over a row and the mean of its two rows'
/// curvatures both lie in the curvature's range over the row, which is at most
/// `(1/R) (v dt) / l_clothoid` = 8e-4 1/m wide (on a clothoid; 0 on the arc and straights).
const CURVE_FD_KAPPA_TOL: f64 = CURVE_V * DT / (CURVE_R * CURVE_CLOTHOID);

#[test]
fn curve_has_the_radius_heading_change_and_speed_of_its_definition() {
    let r = reference("curve_r100_20mps.csv");
    let x = r.states();
    assert!(r.t_end() >= 20.0 + 5.0, "covers only {} s", r.t_end());
    for s in x {
        assert!(
            (s[idx::V] - CURVE_V).abs() <= PRINT_REL * CURVE_V,
            "v = {}",
            s[idx::V]
        );
    }
    // Largest steering = atan(L / R), to the printed precision, and never exceeded.
    let delta_max = x.iter().map(|s| s[idx::DELTA]).fold(f64::MIN, f64::max);
    let want = (WHEELBASE / CURVE_R).atan();
    assert!(
        (delta_max - want).abs() <= PRINT_REL,
        "max delta {delta_max}, want {want}"
    );
    assert!(
        x.iter().all(|s| s[idx::DELTA] >= -PRINT_REL),
        "a left curve only"
    );
    // Total heading change, and the heading consistent with the curvature columns:
    // d theta / d sigma from finite differences against kappa = tan(delta) / L.
    let last = x.last().unwrap();
    assert!(
        (last[idx::THETA] - CURVE_HEADING).abs() <= PRINT_REL,
        "{}",
        last[idx::THETA]
    );
    let ds = CURVE_V * DT;
    for w in x.windows(2) {
        let fd = (w[1][idx::THETA] - w[0][idx::THETA]) / ds;
        let k_mid = 0.5 * (w[0][idx::DELTA].tan() + w[1][idx::DELTA].tan()) / WHEELBASE;
        assert!(
            (fd - k_mid).abs() <= CURVE_FD_KAPPA_TOL,
            "kappa {fd} vs {k_mid}"
        );
    }
    // Rows are `v dt` apart along the path (a chord of a path with curvature <= 1/R is
    // shorter than the arc by at most (v dt)^3 / (24 R^2)).
    let chord_slack = ds.powi(3) / (24.0 * CURVE_R * CURVE_R) + POSITION_PRINT_TOL;
    for w in x.windows(2) {
        let chord = (w[1][idx::S] - w[0][idx::S]).hypot(w[1][idx::Y] - w[0][idx::Y]);
        assert!(
            chord <= ds + POSITION_PRINT_TOL && chord >= ds - chord_slack,
            "chord {chord}"
        );
    }
    // Independent geometry: the arc's points lie on a circle of radius R. Its centre is
    // found from the first arc row (pose plus R along the left normal). Row k is at arc
    // length k v dt.
    let arc_start = CURVE_LEAD_IN + CURVE_CLOTHOID;
    let arc_len = CURVE_R * (CURVE_HEADING - CURVE_CLOTHOID / CURVE_R);
    let first = (arc_start / ds).ceil() as usize;
    let last = (((arc_start + arc_len) / ds).floor() as usize).min(x.len() - 1);
    assert!(last > first + 10, "the arc is sampled");
    let p0 = &x[first];
    let (st, ct) = p0[idx::THETA].sin_cos();
    let (cx, cy) = (p0[idx::S] - CURVE_R * st, p0[idx::Y] + CURVE_R * ct);
    // The heading on the arc: the entry clothoid's l / (2R), plus the arc length into the
    // arc over R.
    for (k, p) in x.iter().enumerate().take(last + 1).skip(first) {
        let into = k as f64 * ds - arc_start;
        let theta = CURVE_CLOTHOID / (2.0 * CURVE_R) + into / CURVE_R;
        assert!((p[idx::THETA] - theta).abs() <= PRINT_REL, "row {k}: theta");
        let rad = (p[idx::S] - cx).hypot(p[idx::Y] - cy);
        assert!((rad - CURVE_R).abs() <= POSITION_PRINT_TOL, "radius {rad}");
    }
}

// --- ISO 3888-1 ----------------------------------------------------------------------

/// 60 km/h [m/s].
const ISO_V: f64 = 60.0 / 3.6;
/// Vehicle width the gates are sized for [m].
const ISO_WIDTH: f64 = 1.8;

/// One gated section: `s_start, s_end, y_left, y_right` [m].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gate {
    s0: f64,
    s1: f64,
    left: f64,
    right: f64,
}

fn gates_csv() -> Vec<Gate> {
    let text = read("scenarios/iso3888_1_gates.csv");
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .unwrap_or_else(|| panic!("{n}"))
    };
    let (a, b, l, r) = (col("s_start"), col("s_end"), col("y_left"), col("y_right"));
    lines
        .map(|line| {
            let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            Gate {
                s0: f[a],
                s1: f[b],
                left: f[l],
                right: f[r],
            }
        })
        .collect()
}

/// The gates from ISO 3888-1:1999's table, computed here: sections 1, 3, 5, 6 of 15, 25,
/// 15, 15 m after gaps of 30 m (2) and 25 m (4); widths 1.1, 1.2, 1.3, 1.3 w + 0.25 m;
/// section 3's right cone line 3.5 m left of section 1's; sections 5 and 6 in line with 1 on
/// the right; section 1 starts at s = 50 m and is centred on y = 0.
fn iso_gates_from_the_standard() -> Vec<Gate> {
    let w = ISO_WIDTH;
    let right1 = -(1.1 * w + 0.25) / 2.0;
    let gate = |s0: f64, len: f64, factor: f64, right: f64| Gate {
        s0,
        s1: s0 + len,
        left: right + factor * w + 0.25,
        right,
    };
    vec![
        gate(50.0, 15.0, 1.1, right1),
        gate(50.0 + 15.0 + 30.0, 25.0, 1.2, right1 + 3.5),
        gate(50.0 + 15.0 + 30.0 + 25.0 + 25.0, 15.0, 1.3, right1),
        gate(50.0 + 15.0 + 30.0 + 25.0 + 25.0 + 15.0, 15.0, 1.3, right1),
    ]
}

/// Gate coordinates are printed to 9 digits of numbers below 10 m.
const GATE_TOL: f64 = 1e-8;

#[test]
fn iso_gates_csv_matches_the_standard() {
    let got = gates_csv();
    let want = iso_gates_from_the_standard();
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        for (a, b) in [
            (g.s0, w.s0),
            (g.s1, w.s1),
            (g.left, w.left),
            (g.right, w.right),
        ] {
            assert!((a - b).abs() <= GATE_TOL, "{g:?} vs {w:?}");
        }
    }
}

/// Points of the car that must stay between the cones: the four wheels (front and rear
/// axle, +-w/2 along the body's lateral axis), as the cone-strike check of a test driver.
fn wheels(x: &State) -> [(f64, f64); 4] {
    let (st, ct) = x[idx::THETA].sin_cos();
    let h = 0.5 * ISO_WIDTH;
    let (rx, ry) = (x[idx::S], x[idx::Y]);
    let (fx, fy) = (rx + WHEELBASE * ct, ry + WHEELBASE * st);
    [
        (rx - h * st, ry + h * ct),
        (rx + h * st, ry - h * ct),
        (fx - h * st, fy + h * ct),
        (fx + h * st, fy - h * ct),
    ]
}

#[test]
fn iso_double_lane_change_stays_inside_every_gate_at_60_kmh() {
    let r = reference("iso3888_1_60kmh.csv");
    assert!(r.t_end() >= 15.0 + 5.0, "covers only {} s", r.t_end());
    let gates = iso_gates_from_the_standard();
    // The car passes the whole track within the reference.
    let end = r.states().last().unwrap()[idx::S];
    assert!(
        end > gates.last().unwrap().s1 + WHEELBASE,
        "ends at s = {end}"
    );
    for x in r.states() {
        assert!(
            (x[idx::V] - ISO_V).abs() <= PRINT_REL * ISO_V,
            "v = {}",
            x[idx::V]
        );
    }
    // Between rows, check the interpolated states every 1 cm of travel (the reference is
    // sampled linearly between rows, as the controller reads it).
    let step = 0.01 / ISO_V;
    let n = (r.t_end() / step) as usize;
    let mut checked = [0usize; 4];
    let mut min_room = f64::INFINITY;
    for k in 0..=n {
        let x = r.sample(k as f64 * step);
        for (px, py) in wheels(&x) {
            for (g, gate) in gates.iter().enumerate() {
                if px >= gate.s0 && px <= gate.s1 {
                    checked[g] += 1;
                    let room = (gate.left - py).min(py - gate.right);
                    min_room = min_room.min(room);
                    assert!(
                        room >= 0.0,
                        "wheel at ({px:.3}, {py:.3}) outside gate {gate:?}"
                    );
                }
            }
        }
    }
    assert!(
        checked.iter().all(|&c| c > 0),
        "every gate visited: {checked:?}"
    );
    assert!(min_room > 0.0, "{min_room}");
}

/// Peak curvature [1/m] and curvature rate [1/m^2] of a minimum-jerk lateral move of `d` over
/// `l` metres, `y = d (10 r^3 - 15 r^4 + 6 r^5)`: `|y''| <= 10 sqrt(3) / 3 d / l^2`,
/// `|y'''| <= 60 d / l^3`, `|y'| <= 15 / 8 d / l`; `kappa = y'' / (1 + y'^2)^(3/2)` has
/// `|kappa'| <= |y'''| + 3 |y'| y''^2`.
fn quintic_bounds(d: f64, l: f64) -> (f64, f64) {
    let y1 = 15.0 / 8.0 * d / l;
    let y2 = 10.0 * 3f64.sqrt() / 3.0 * d / (l * l);
    let y3 = 60.0 * d / l.powi(3);
    (y2, y3 + 3.0 * y1 * y2 * y2)
}

/// Speed along the path from the rows, and the steering column against the heading column.
#[test]
fn iso_reference_moves_at_constant_speed_with_consistent_steering() {
    let r = reference("iso3888_1_60kmh.csv");
    let x = r.states();
    let g = iso_gates_from_the_standard();
    let centre = |k: usize| 0.5 * (g[k].left + g[k].right);
    // The two transitions of the reference fill the gaps between sections 1, 3 and 5.
    let moves = [
        (centre(1) - centre(0), g[1].s0 - g[0].s1),
        (centre(2) - centre(1), g[2].s0 - g[1].s1),
    ];
    let (kappa_max, kappa_rate) = moves
        .iter()
        .map(|&(d, l)| quintic_bounds(d.abs(), l))
        .fold((0.0f64, 0.0f64), |a, b| (a.0.max(b.0), a.1.max(b.1)));
    let ds = ISO_V * DT;
    // A chord over 0.1 s is shorter than the arc by at most (v dt)^3 kappa^2 / 24.
    let slack = ds.powi(3) * kappa_max.powi(2) / 24.0 + POSITION_PRINT_TOL;
    for w in x.windows(2) {
        let chord = (w[1][idx::S] - w[0][idx::S]).hypot(w[1][idx::Y] - w[0][idx::Y]);
        assert!(
            chord <= ds + POSITION_PRINT_TOL && chord >= ds - slack,
            "chord {chord}"
        );
        // The mean curvature over a row (heading change over arc length) and the mean of
        // the two rows' curvatures both lie in the curvature's range over the row, which is
        // at most kappa_rate * ds wide.
        let fd = (w[1][idx::THETA] - w[0][idx::THETA]) / ds;
        let k_mid = 0.5 * (w[0][idx::DELTA].tan() + w[1][idx::DELTA].tan()) / WHEELBASE;
        assert!(
            (fd - k_mid).abs() <= kappa_rate * ds,
            "kappa {fd} vs {k_mid}"
        );
        assert!(k_mid.abs() <= kappa_max, "kappa {k_mid} above {kappa_max}");
    }
    assert!(x.last().unwrap()[idx::THETA].abs() <= PRINT_REL);
}

#[test]
fn standard_manoeuvre_scenarios_parse_and_cover_their_runs() {
    for (toml, csv) in [
        ("curve_r100.toml", "curve_r100_20mps.csv"),
        ("iso3888_1_60kmh.toml", "iso3888_1_60kmh.csv"),
    ] {
        let sc = scenario(toml);
        let given = sc.reference.as_ref().and_then(|r| r.csv.as_deref());
        assert_eq!(given, Some(csv), "{toml}");
        let r = reference(csv);
        let horizon = sc.optimizer.dt * sc.optimizer.horizon as f64;
        assert!(
            r.covers(0.0, sc.simulation.duration + horizon),
            "{toml}: reference too short"
        );
    }
}

#[test]
fn committed_csvs_are_what_the_generator_writes() {
    let out = std::process::Command::new("python3")
        .arg("scripts/make_standard_manoeuvres.py")
        .arg("--check")
        .current_dir(repo_root())
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
