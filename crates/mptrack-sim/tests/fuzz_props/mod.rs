//! The properties of the four fuzz targets (issue 9), shared by the libFuzzer targets
//! under `fuzz/` (which include this file by path) and by their stable, bounded-time
//! proptest versions in `tests/fuzz_properties.rs`. Each `check_*` function takes one
//! input and panics when a property fails; an input the code rejects with an error is
//! not a failure (errors are the documented answer to bad input).
//!
//! 1. [`check_scenario_text`]: TOML text -> `Scenario::from_toml_str` -> the closed loop
//!    -> a run of at most [`SCENARIO_RUN`]: every logged value finite, every command
//!    within the input limits.
//! 2. [`check_reference_csv`]: CSV text -> `reference_csv::from_csv_str` -> if `Ok`, the
//!    reference is finite with strictly increasing times, and the sampling and coverage
//!    queries (at any time, NaN and infinities included) return finite states without
//!    panicking.
//! 3. [`check_qp`]: a [`QpSpec`] (random dense QP with degenerate, near-dependent,
//!    infeasible and badly scaled parts) solved by our Goldfarb-Idnani solver and by
//!    Clarabel: no panic; a `Solved` GI answer meets its documented KKT residual; on a
//!    well-posed problem ([`QpSpec::well_posed`]) neither solver contradicts the
//!    feasibility known by construction, and two `Solved` objectives agree to
//!    [`OBJ_TOL`].
//! 4. [`check_controller`]: `FeedbackFeedforward::step` fed a [`ControllerCase`]
//!    (measurements with NaN, inf, jumps, huge values; times that repeat, go backwards or
//!    are not finite): no panic, every command finite and within the input limits, and
//!    the status the documented one (`TimeWentBackwards`, `MeasurementRejected` with the
//!    previous command held, or a computed step).
#![allow(dead_code)] // each includer uses a part
#![allow(clippy::needless_range_loop)] // index loops over matching arrays, as in the library

use mptrack::control::{Controller, ControllerConfig, FeedbackFeedforward, Scheme, StepStatus};
use mptrack::model::{Input, NU, NX, State};
use mptrack::qp::clarabel::{ClarabelSolver, GAP_TOL};
use mptrack::qp::gi::{GiSettings, GoldfarbIdnani};
use mptrack::qp::{DenseQp, QpSolver, SolveStatus};
use mptrack::reference::{Reference, Segment};
use mptrack_sim::reference_csv::from_csv_str;
use mptrack_sim::scenario::{ReferenceSource, Scenario};
use mptrack_sim::sim::ClosedLoop;
use nalgebra::DMatrix;

// ---------------------------------------------------------------------------------------
// 1. Scenario TOML
// ---------------------------------------------------------------------------------------

/// Longest closed-loop run of one scenario input \[s\]: one optimizer step of the default
/// grid (0.1 s) and a little more, so that the loop's set-up, a solve, the TVLQR pass and
/// a few feedback steps all run while one execution stays at a few milliseconds.
pub const SCENARIO_RUN: f64 = 0.12;

/// Longest optimizer horizon in the scenario property \[steps\] (valid scenarios above it
/// are run at it). A solve whose optimum saturates most inputs costs `O(N^3)` in the
/// active-set method: at the cap `optimizer::MAX_HORIZON = 200` about 0.25 s in a release
/// build, and ten times that in the fuzz build (cargo-fuzz keeps debug assertions on), so
/// two such solves under load passed libFuzzer's 10 s limit (finding 16). The work of
/// horizons up to the cap is bounded by the cap itself (docs/reliability.md, "caps").
pub const SCENARIO_HORIZON: usize = 100;

/// Samples per planner grid in the scenario property (the first ones are kept): one lane
/// change candidate besides keeping the lane (two with `return_to_lane`), ~1 ms of planning
/// per candidate on a 21 s plan.
pub const PLANNER_GRID_SAMPLES: usize = 1;

/// A reference CSV standing in for any `reference.csv` a fuzzed scenario names (the
/// property is about the scenario, and the target reads no files).
pub const STAND_IN_CSV: &str = include_str!("../../../../scenarios/lane_change_25mps.csv");

/// The shipped scenarios: the seed corpus of the scenario target.
pub const SEED_SCENARIOS: [&str; 7] = [
    include_str!("../../../../scenarios/curve_r100.toml"),
    include_str!("../../../../scenarios/double_lane_change.toml"),
    include_str!("../../../../scenarios/evasive_lane_change.toml"),
    include_str!("../../../../scenarios/iso3888_1_60kmh.toml"),
    include_str!("../../../../scenarios/lane_change.toml"),
    include_str!("../../../../scenarios/paper_trajectory_optimization.toml"),
    include_str!("../../../../scenarios/slow_lead_lane_change.toml"),
];

/// Property 1 (module doc).
pub fn check_scenario_text(text: &str) {
    let Ok(mut sc) = Scenario::from_toml_str(text) else {
        return;
    };
    sc.simulation.duration = sc.simulation.duration.min(SCENARIO_RUN);
    sc.optimizer.horizon = sc.optimizer.horizon.min(SCENARIO_HORIZON);
    let reference = match sc.reference_source() {
        Some(ReferenceSource::Csv(_)) => from_csv_str(STAND_IN_CSV).expect("stand-in CSV"),
        Some(ReferenceSource::Segments(..)) => match sc.segment_reference() {
            Some(Ok(r)) => r,
            _ => return,
        },
        None => {
            // The planner's work is checked on the grids as parsed (the cap is a named
            // error); the plan itself then runs on grids cut to their first
            // PLANNER_GRID_SAMPLES samples, so that one execution stays at milliseconds
            // (a shipped planned scenario takes 0.3-2.3 s on its full grids).
            if sc.planner.validate().is_err() || sc.planner.check_work(sc.actors.len()).is_err() {
                return;
            }
            for g in [
                &mut sc.planner.change_start,
                &mut sc.planner.change_duration,
                &mut sc.planner.return_hold,
            ] {
                if g.count() > PLANNER_GRID_SAMPLES {
                    g.max = g.min + (PLANNER_GRID_SAMPLES - 1) as f64 * g.step;
                }
            }
            match sc.plan() {
                Some(Ok(plan)) => plan.reference,
                _ => return,
            }
        }
    };
    let settings = sc.closed_loop_settings();
    let Ok(mut cl) = ClosedLoop::new(&settings, &reference) else {
        return;
    };
    let res = cl.run(&mut |_| {});
    let lim = [
        settings.optimizer.steer_input_limits,
        settings.optimizer.accel_input_limits,
    ];
    for row in &res.log {
        for (i, v) in row.values().iter().enumerate() {
            assert!(
                v.is_finite(),
                "log column {} at t = {} is {v}",
                mptrack_sim::sim::LOG_COLUMNS[i],
                row.t
            );
        }
        for i in 0..NU {
            let u = row.u_cmd[i];
            assert!(
                lim[i][0] <= u && u <= lim[i][1],
                "command {i} = {u} outside {:?} at t = {}",
                lim[i],
                row.t
            );
        }
    }
}

/// What an [`Edit`] writes.
#[derive(Debug, Clone, PartialEq)]
pub enum NewValue {
    /// This value.
    Value(toml::Value),
    /// The old number times this factor (a float for any other old value).
    ScaleOld(f64),
    /// The old array without its last entry.
    ArrayPop,
    /// The old array with this number appended (one entry too many).
    ArrayPush(f64),
    /// The key's value in a full scenario (a valid value).
    Default,
}

/// One structure-aware edit of a scenario table.
#[derive(Debug, Clone, PartialEq)]
pub enum Edit {
    /// Replace the value of the `k`-th key present (modulo their count).
    Replace(usize, NewValue),
    /// Remove the `k`-th key present.
    Remove(usize),
    /// Insert the `k`-th key of a full scenario (every section and key
    /// `toml::to_string(Scenario::evasive_lane_change())` writes).
    Insert(usize, NewValue),
}

/// `(section path, key)` of every leaf of `t` (nested tables followed).
fn leaves(t: &toml::Table) -> Vec<(Vec<String>, String)> {
    fn walk(t: &toml::Table, path: &mut Vec<String>, out: &mut Vec<(Vec<String>, String)>) {
        for (k, v) in t {
            match v {
                toml::Value::Table(s) if path.len() < 3 => {
                    path.push(k.clone());
                    walk(s, path, out);
                    path.pop();
                }
                _ => out.push((path.clone(), k.clone())),
            }
        }
    }
    let mut out = Vec::new();
    walk(t, &mut Vec::new(), &mut out);
    out
}

fn table_at<'a>(t: &'a mut toml::Table, path: &[String]) -> Option<&'a mut toml::Table> {
    let mut cur = t;
    for p in path {
        cur = cur
            .entry(p.clone())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()?;
    }
    Some(cur)
}

fn new_value(
    v: &NewValue,
    old: Option<&toml::Value>,
    default: Option<&toml::Value>,
) -> toml::Value {
    use toml::Value as V;
    match (v, old) {
        (NewValue::Value(v), _) => v.clone(),
        (NewValue::ScaleOld(f), Some(V::Float(x))) => V::Float(x * f),
        (NewValue::ScaleOld(f), Some(V::Integer(i))) => {
            V::Integer(i.saturating_mul(f.clamp(-1e6, 1e6) as i64))
        }
        (NewValue::ScaleOld(f), _) => V::Float(*f),
        (NewValue::ArrayPop, Some(V::Array(a))) => {
            V::Array(a[..a.len().saturating_sub(1)].to_vec())
        }
        (NewValue::ArrayPush(x), Some(V::Array(a))) => {
            let mut a = a.clone();
            a.push(V::Float(*x));
            V::Array(a)
        }
        (NewValue::ArrayPush(x), _) => V::Float(*x),
        (NewValue::ArrayPop | NewValue::Default, _) => default.cloned().unwrap_or(V::Float(0.0)),
    }
}

/// The TOML text of shipped scenario `seed` (modulo [`SEED_SCENARIOS`]`.len() + 1`; the
/// last is the full evasive lane change with every key written) after `edits`.
pub fn edited_scenario(seed: usize, edits: &[Edit]) -> String {
    let full: toml::Table = toml::to_string(&Scenario::evasive_lane_change())
        .expect("serialisable")
        .parse()
        .expect("own output");
    let k = seed % (SEED_SCENARIOS.len() + 1);
    let mut t: toml::Table = match SEED_SCENARIOS.get(k) {
        Some(text) => text.parse().expect("shipped scenario"),
        None => full.clone(),
    };
    let all_keys = leaves(&full);
    let default_of = |path: &[String], key: &str| {
        let mut f = full.clone();
        table_at(&mut f, path).and_then(|s| s.get(key).cloned())
    };
    for e in edits {
        let here = leaves(&t);
        match e {
            Edit::Replace(i, v) | Edit::Insert(i, v) => {
                let keys = if matches!(e, Edit::Replace(..)) && !here.is_empty() {
                    &here
                } else {
                    &all_keys
                };
                let (path, key) = keys[i % keys.len()].clone();
                let default = default_of(&path, &key);
                if let Some(s) = table_at(&mut t, &path) {
                    let old = s.get(&key).cloned();
                    s.insert(key, new_value(v, old.as_ref(), default.as_ref()));
                }
            }
            Edit::Remove(i) => {
                if !here.is_empty() {
                    let (path, key) = here[i % here.len()].clone();
                    if let Some(s) = table_at(&mut t, &path) {
                        s.remove(&key);
                    }
                }
            }
        }
    }
    toml::to_string(&t).unwrap_or_default()
}

/// Floats on the edges of the checks (edit values of both fuzzers).
pub const EDGE_FLOATS: [f64; 18] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e-300,
    1e-9,
    1e-4,
    1e6,
    1e9,
    1e18,
    1e308,
    -1e308,
    f64::MAX,
    f64::MIN_POSITIVE,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
];

/// Integers on the edges of the checks (horizon caps, sizes).
pub const EDGE_INTS: [i64; 12] = [0, 1, -1, 2, 3, 50, 200, 201, 400, 2000, 1 << 40, i64::MAX];

/// Names of the scenario's enum values (and one that is none).
pub const NAMES: [&str; 17] = [
    "full",
    "feedforward",
    "feedback",
    "pure_pursuit",
    "stanley",
    "lateral_mpc",
    "nominal",
    "measured",
    "kalman",
    "none",
    "path",
    "world",
    "own",
    "clarabel",
    "riccati",
    "single_track",
    "?",
];

// ---------------------------------------------------------------------------------------
// 2. Reference CSV
// ---------------------------------------------------------------------------------------

/// Property 2 (module doc). `probes` are extra query times (any value).
pub fn check_reference_csv(text: &str, probes: &[f64]) {
    let Ok(r) = from_csv_str(text) else {
        return;
    };
    let t = r.times();
    assert!(t.len() >= 2, "{} rows", t.len());
    assert_eq!(t.len(), r.states().len());
    assert!(t.iter().all(|v| v.is_finite()), "non-finite time");
    assert!(t.windows(2).all(|w| w[0] < w[1]), "times not increasing");
    assert!(
        r.states().iter().all(|x| x.iter().all(|v| v.is_finite())),
        "non-finite state"
    );
    let (t0, t1) = (r.t_start(), r.t_end());
    assert!(r.covers(t0, t1), "does not cover its own span");
    let fixed = [
        t0,
        t1,
        0.5 * (t0 + t1),
        t0 - 1.0,
        t1 + 1.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::MAX,
        -f64::MAX,
    ];
    for &tq in fixed.iter().chain(probes) {
        let x = r.sample(tq);
        assert!(x.iter().all(|v| v.is_finite()), "sample({tq}) = {x:?}");
        let x = r.rest_state(tq);
        assert!(x.iter().all(|v| v.is_finite()), "rest_state({tq}) = {x:?}");
        let _ = r.covers(tq, t1);
        let mut window = [State::zeros(); 4];
        let dt = (t1 - t0) / 3.0;
        if r.window_into(tq, dt, &mut window).is_ok() {
            assert!(
                window.iter().all(|x| x.iter().all(|v| v.is_finite())),
                "window_into({tq}) not finite"
            );
        }
        let _ = r.path_errors(tq, &r.states()[0]);
    }
}

// ---------------------------------------------------------------------------------------
// 3. QPs
// ---------------------------------------------------------------------------------------

/// Largest number of variables of a fuzzed QP.
pub const QP_MAX_N: usize = 20;
/// Largest number of general rows of a fuzzed QP.
pub const QP_MAX_M: usize = 30;

/// How one side pair (a bound or a row) is placed around the feasible point `x_f`;
/// margins and gaps are in units of the side's own scale (the row norm, or `1 / D_i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Side {
    /// No side.
    Free,
    /// `lo = v - margin` (margin >= 0).
    Lower(f64),
    /// `hi = v + margin`.
    Upper(f64),
    /// Both, with the two margins.
    Both(f64, f64),
    /// `lo = hi = v`.
    Equality,
    /// `lo = v + gap > hi = v - gap`: infeasible by construction (gap > 0).
    Crossed(f64),
}

/// How a general row's normal is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RowKind {
    /// Its own random entries.
    Fresh,
    /// `factor` (> 0) times an earlier row, with the sides placed as usual around `x_f`
    /// (consistent, linearly dependent).
    Duplicate { of: usize, factor: f64 },
    /// `factor` times an earlier row with an interval beyond that row's own by `gap`
    /// (> 0): inconsistent, infeasible by construction when the earlier row has the side
    /// it is placed beyond (else consistent: the row then becomes a plain duplicate).
    Inconsistent { of: usize, factor: f64, gap: f64 },
    /// An earlier row plus `10^eps_exp` times its own entries: near-dependent.
    NearDependent { of: usize, eps_exp: i8 },
    /// All zeros.
    Zero,
}

/// One general row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowSpec {
    /// How the normal is made.
    pub kind: RowKind,
    /// The row is multiplied by `10^scale_exp` (bad scaling).
    pub scale_exp: i8,
    /// Its sides.
    pub side: Side,
}

/// A random dense QP, `P = D (G G' / n + 10^mu_exp I) D` with `D = diag(10^d_exp_i)`,
/// `q = 10^q_exp q_raw`, sides placed around the feasible point `x_f` (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct QpSpec {
    /// Variables, 1..=[`QP_MAX_N`].
    pub n: usize,
    /// `G`, n×n column-major, entries in [-1, 1].
    pub g: Vec<f64>,
    /// Exponent of the diagonal shift (sets the conditioning), in [-8, 2].
    pub mu_exp: i8,
    /// Exponents of the variable scaling `D`, each in [-8, 8].
    pub d_exp: Vec<i8>,
    /// `q` before scaling, entries in [-1, 1].
    pub q_raw: Vec<f64>,
    /// Exponent of `q`'s scale, in [-8, 8].
    pub q_exp: i8,
    /// The feasible point in `D`-scaled units (`x_f,i = xs_i / D_i`), entries in [-1, 1].
    pub xs: Vec<f64>,
    /// Sides of the simple bounds, n.
    pub bounds: Vec<Side>,
    /// Entries of fresh rows, m×n row-major in [-1, 1] (scaled by `1 / D_j` per column).
    pub a: Vec<f64>,
    /// The rows, m <= [`QP_MAX_M`].
    pub rows: Vec<RowSpec>,
}

/// A built QP with what the construction knows about it.
pub struct BuiltQp {
    /// The problem.
    pub qp: DenseQp,
    /// Infeasible by construction (a crossed side or an inconsistent duplicate).
    pub infeasible: bool,
}

/// Smallest margin or gap that counts as "known by construction" on a well-posed problem,
/// relative to the side's scale: six orders above Clarabel's feasibility tolerance
/// `FEAS_TOL = 1e-10` times the entry spread of a well-posed problem (1e2), so neither
/// solver may blur it.
pub const GAP_MIN: f64 = 1e-3;

/// Largest `cond(P)` of a well-posed problem: the existing backend-agreement property's
/// bound (`tests/properties.rs`, `MAX_COND`), where Clarabel's residual tolerance times
/// `cond(P)` stays below the agreement bound.
pub const MAX_COND: f64 = 1e6;

/// Largest `|exponent|` of any scale factor of a well-posed problem: entries then spread
/// over at most `10^(2 * 2)`, which Clarabel's Ruiz equilibration absorbs.
pub const WELL_SCALED_EXP: i8 = 2;

/// Agreement of two `Solved` objectives on a well-posed problem,
/// `|f_own - f_cl| / (1 + |f_cl|)`. Our solver is exact up to rounding (KKT <= 1e-9);
/// Clarabel stops on a relative duality gap `GAP_TOL = 1e-10` in its equilibrated space,
/// and on a well-posed problem equilibration rescales the objective's terms by at most the
/// entry spread `10^(2 WELL_SCALED_EXP) = 1e4`: `1e-10 * 1e4 = 1e-6`.
pub const OBJ_TOL: f64 = GAP_TOL * 1e4;

/// Our solver's documented residual for `Solved` (`GiSettings::kkt_tol`).
pub fn gi_kkt_tol() -> f64 {
    GiSettings::default().kkt_tol
}

impl QpSpec {
    /// Number of general rows.
    pub fn m(&self) -> usize {
        self.rows.len()
    }

    /// Whether every scale factor is moderate, every margin is 0 or at least [`GAP_MIN`],
    /// and no row is nearly dependent on another beyond `1e-3` (the part of the space where
    /// both solvers promise their tolerances).
    /// The Hessian's conditioning is checked on the built problem ([`check_qp`]).
    pub fn well_scaled(&self) -> bool {
        let ok = |e: i8| e.abs() <= WELL_SCALED_EXP;
        // A side exactly through x_f (margin 0) or clearly away from it; a side a hair
        // away (1e-12..1e-3) is nearly active, and with a near-parallel neighbour its
        // multiplier can pass our solver's `dual_limit`, which then reports the
        // constraints as numerically inconsistent, as documented (`GiSettings`).
        let clear = |a: f64| a == 0.0 || a >= GAP_MIN;
        let margins_ok = |s: &Side| match *s {
            Side::Crossed(g) => g >= GAP_MIN,
            Side::Lower(a) | Side::Upper(a) => clear(a),
            Side::Both(a, b) => clear(a) && clear(b),
            Side::Free | Side::Equality => true,
        };
        self.d_exp.iter().all(|&e| ok(e))
            && ok(self.q_exp)
            && self.mu_exp >= -3
            && self.bounds.iter().all(margins_ok)
            && self.rows.iter().all(|r| {
                ok(r.scale_exp)
                    && margins_ok(&r.side)
                    && match r.kind {
                        RowKind::NearDependent { eps_exp, .. } => eps_exp >= -3,
                        RowKind::Inconsistent { gap, factor, .. } => {
                            gap >= GAP_MIN && (1e-2..=1e2).contains(&factor)
                        }
                        RowKind::Duplicate { factor, .. } => (1e-2..=1e2).contains(&factor),
                        _ => true,
                    }
            })
    }

    /// Sides that pass through the feasible point `x_f` (margin 0 or an equality), zero
    /// rows not counted. More than `n` of them over-determine `x_f`: the problem is then
    /// feasible only up to the rounding of the computed vertex (~ cond(active normals)
    /// eps), and a solver with a tighter feasibility tolerance may call it infeasible. That
    /// includes a vertex with a tight exact duplicate: our solver treats every side beyond
    /// `n` active ones as dependent and, when rounding leaves it violated by more than
    /// `feas_tol` and no dual step exists, reports `Infeasible` (found by this property,
    /// not fixed: docs/reliability.md). Such problems are not compared.
    pub fn tight_sides(&self) -> usize {
        let tight = |s: &Side| match *s {
            Side::Lower(a) | Side::Upper(a) => usize::from(a == 0.0),
            Side::Both(a, b) => usize::from(a == 0.0) + usize::from(b == 0.0),
            Side::Equality => 1,
            Side::Free | Side::Crossed(_) => 0,
        };
        let bounds: usize = self.bounds.iter().map(tight).sum();
        let rows: usize = self
            .rows
            .iter()
            .enumerate()
            .filter(|(r, row)| match row.kind {
                RowKind::Fresh => true,
                RowKind::NearDependent { .. } | RowKind::Duplicate { .. } => *r > 0,
                _ => false,
            })
            .map(|(_, row)| tight(&row.side))
            .sum();
        bounds + rows
    }

    /// The problem.
    pub fn build(&self) -> BuiltQp {
        let n = self.n;
        let m = self.m();
        let p10 = |e: i8| 10f64.powi(e as i32);
        let d: Vec<f64> = self.d_exp.iter().map(|&e| p10(e)).collect();
        let g = DMatrix::from_column_slice(n, n, &self.g);
        let mut p = &g * g.transpose() / n as f64 + DMatrix::identity(n, n) * p10(self.mu_exp);
        for i in 0..n {
            for j in 0..n {
                p[(i, j)] *= d[i] * d[j];
            }
        }
        let p = (&p + p.transpose()) * 0.5;
        let mut qp = DenseQp::zeros(n, m);
        qp.p = p;
        for i in 0..n {
            qp.q[i] = self.q_raw[i] * p10(self.q_exp) * d[i];
        }
        let xf: Vec<f64> = (0..n).map(|i| self.xs[i] / d[i]).collect();
        let mut infeasible = false;
        // Bounds: scale 1 / D_i.
        for i in 0..n {
            let (lo, hi, inf) = place(self.bounds[i], xf[i], 1.0 / d[i]);
            qp.lb[i] = lo;
            qp.ub[i] = hi;
            infeasible |= inf;
        }
        for r in 0..m {
            let spec = self.rows[r];
            let scale = p10(spec.scale_exp);
            let earlier = |of: usize| if r == 0 { None } else { Some(of % r) };
            let mut row = vec![0.0; n];
            let mut beyond: Option<(usize, f64, f64)> = None;
            match spec.kind {
                RowKind::Fresh => {
                    for j in 0..n {
                        row[j] = self.a[r * n + j] / d[j];
                    }
                }
                RowKind::Duplicate { of, factor } | RowKind::Inconsistent { of, factor, .. } => {
                    if let Some(k) = earlier(of) {
                        for j in 0..n {
                            row[j] = factor * qp.a[(k, j)];
                        }
                        if let RowKind::Inconsistent { gap, .. } = spec.kind {
                            beyond = Some((k, factor, gap));
                        }
                    }
                }
                RowKind::NearDependent { of, eps_exp } => {
                    if let Some(k) = earlier(of) {
                        let eps = p10(eps_exp);
                        for j in 0..n {
                            row[j] = qp.a[(k, j)] + eps * self.a[r * n + j] / d[j];
                        }
                    }
                }
                RowKind::Zero => {}
            }
            if !matches!(
                spec.kind,
                RowKind::Duplicate { .. } | RowKind::Inconsistent { .. }
            ) {
                for v in row.iter_mut() {
                    *v *= scale;
                }
            }
            for j in 0..n {
                qp.a[(r, j)] = row[j];
            }
            let ax: f64 = (0..n).map(|j| row[j] * xf[j]).sum();
            // A zero row's sides are placed on the scale 1 (its value is 0 at any x).
            let norm = match row.iter().map(|v| v * v).sum::<f64>().sqrt() {
                0.0 => 1.0,
                nrm => nrm,
            };
            let (mut lo, mut hi, mut inf) = place(spec.side, ax, norm);
            if let Some((k, c, gap)) = beyond {
                // The interval of c a_k' x beyond c times row k's own.
                let w = gap * norm;
                if qp.u[k].is_finite() {
                    lo = c * qp.u[k] + w;
                    hi = lo + w;
                    inf = true;
                } else if qp.l[k].is_finite() {
                    hi = c * qp.l[k] - w;
                    lo = hi - w;
                    inf = true;
                }
            }
            qp.l[r] = lo;
            qp.u[r] = hi;
            infeasible |= inf;
        }
        BuiltQp { qp, infeasible }
    }
}

/// `(lo, hi, infeasible)` of `side` around the value `v` with scale `s`.
fn place(side: Side, v: f64, s: f64) -> (f64, f64, bool) {
    let (ninf, inf) = (f64::NEG_INFINITY, f64::INFINITY);
    match side {
        Side::Free => (ninf, inf, false),
        Side::Lower(a) => (v - a * s, inf, false),
        Side::Upper(b) => (ninf, v + b * s, false),
        Side::Both(a, b) => (v - a * s, v + b * s, false),
        Side::Equality => (v, v, false),
        Side::Crossed(g) => (v + g * s, v - g * s, true),
    }
}

/// `cond(P)` from its eigenvalues (infinite when not positive definite).
pub fn condition_number(p: &DMatrix<f64>) -> f64 {
    if !p.iter().all(|v| v.is_finite()) {
        return f64::INFINITY;
    }
    let ev = p.clone().symmetric_eigenvalues();
    let (lo, hi) = ev.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
        (lo.min(e), hi.max(e.abs()))
    });
    if lo <= 0.0 { f64::INFINITY } else { hi / lo }
}

/// Smallest relative Schur complement `1 / ((M^-1)_jj M_jj)` of an active side in
/// `M = N' P^-1 N` for which our solver's feasibility verdict is checked. Our solver calls a
/// side dependent when its Schur complement is within `dep_tol (q + 1) eps` times the
/// magnitudes it is computed from (`GiSettings::dep_tol = 100`), about `3 dep_tol (q + 1)
/// eps <= 1.5e-12` of `n_p' P^-1 n_p` here (q <= n <= 20 active sides): the margin is two
/// orders above that, and the ratio is computed with a relative error of about
/// `cond(M) eps`, below the margin at the ratios that pass. (Before fuzz finding 7 was
/// fixed the solver's threshold was a flat 1e-10 of `n_p' P^-1 n_p`, and this margin 1e-6.)
pub const DEP_MARGIN: f64 = 1e-10;

/// Sides within this relative slack of Clarabel's optimum count as active for
/// [`gi_regular`] (generous: an interior point leaves weakly active sides ~1e-6 away).
pub const ACTIVE_SLACK: f64 = 1e-5;

/// Whether the sides active at `x` have linearly independent normals in the `P^-1`
/// metric with margin [`DEP_MARGIN`] (our solver's dependence test; module doc).
pub fn gi_regular(qp: &DenseQp, x: &[f64]) -> bool {
    let n = qp.n();
    let mut normals: Vec<Vec<f64>> = Vec::new();
    let near = |v: f64, b: f64| b.is_finite() && (v - b).abs() <= ACTIVE_SLACK * (1.0 + b.abs());
    for i in 0..n {
        if near(x[i], qp.lb[i]) || near(x[i], qp.ub[i]) {
            let mut e = vec![0.0; n];
            e[i] = 1.0;
            normals.push(e);
        }
    }
    for r in 0..qp.m() {
        let row: Vec<f64> = (0..n).map(|j| qp.a[(r, j)]).collect();
        let ax: f64 = row.iter().zip(x).map(|(a, b)| a * b).sum();
        if row.iter().any(|&v| v != 0.0) && (near(ax, qp.l[r]) || near(ax, qp.u[r])) {
            normals.push(row);
        }
    }
    let k = normals.len();
    if k == 0 {
        return true;
    }
    if k > n {
        return false;
    }
    let Some(chol) = qp.p.clone().cholesky() else {
        return false;
    };
    let nm = DMatrix::from_fn(n, k, |i, j| normals[j][i]);
    let pin = chol.solve(&nm);
    let m = nm.transpose() * pin;
    let Some(minv) = m.clone().try_inverse() else {
        return false;
    };
    (0..k).all(|j| {
        let r = 1.0 / (minv[(j, j)] * m[(j, j)]);
        r.is_finite() && r >= DEP_MARGIN
    })
}

/// What [`check_qp`] saw (for reports).
#[derive(Debug, Clone, Copy)]
pub struct QpOutcome {
    /// Our status.
    pub own: SolveStatus,
    /// Clarabel's status.
    pub clarabel: SolveStatus,
    /// Whether the comparisons applied.
    pub compared: bool,
}

/// Property 3 (module doc).
pub fn check_qp(spec: &QpSpec) -> QpOutcome {
    let built = spec.build();
    let qp = &built.qp;
    let (n, m) = (qp.n(), qp.m());
    let mut own = GoldfarbIdnani::new(n, m);
    let mut cl = ClarabelSolver::new(n, m);
    let io = own.solve(qp, None);
    let ic = cl.solve(qp, None);
    if io.status == SolveStatus::Solved {
        let kkt = qp.kkt_residual(own.x(), own.y_bounds(), own.y_rows());
        assert!(
            kkt.max() <= gi_kkt_tol(),
            "own Solved with KKT residual {kkt:?} > {:e}",
            gi_kkt_tol()
        );
        assert!(
            own.x().iter().all(|v| v.is_finite()),
            "own Solved with non-finite x"
        );
        assert!(
            (io.objective - qp.objective(own.x())).abs() <= 1e-9 * (1.0 + io.objective.abs()),
            "own objective {} but 1/2 x'Px + q'x = {}",
            io.objective,
            qp.objective(own.x())
        );
    }
    if ic.status == SolveStatus::Solved {
        assert!(
            cl.x().iter().all(|v| v.is_finite()),
            "clarabel Solved with non-finite x"
        );
    }
    let compared =
        spec.well_scaled() && spec.tight_sides() <= n && condition_number(&qp.p) <= MAX_COND;
    if compared {
        // Our solver's dependence test works in the P^{-1} metric; it is checked against
        // the known feasibility only where the active set at Clarabel's optimum is
        // independent in that metric with margin (`gi_regular`).
        let own_checked =
            built.infeasible || (ic.status == SolveStatus::Solved && gi_regular(qp, cl.x()));
        for (name, st) in [("own", io.status), ("clarabel", ic.status)] {
            if name == "own" && !own_checked {
                continue;
            }
            if built.infeasible {
                assert_ne!(
                    st,
                    SolveStatus::Solved,
                    "{name}: Solved on an infeasible problem"
                );
            } else {
                assert_ne!(
                    st,
                    SolveStatus::Infeasible,
                    "{name}: Infeasible on a feasible problem"
                );
            }
        }
        if io.status == SolveStatus::Solved && ic.status == SolveStatus::Solved {
            let d = (io.objective - ic.objective).abs() / (1.0 + ic.objective.abs());
            assert!(
                d <= OBJ_TOL,
                "objectives differ by {d:e}: own {} clarabel {}",
                io.objective,
                ic.objective
            );
        }
    }
    QpOutcome {
        own: io.status,
        clarabel: ic.status,
        compared,
    }
}

// ---------------------------------------------------------------------------------------
// 4. Controller steps
// ---------------------------------------------------------------------------------------

/// How the time of a step is made from the previous one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeStep {
    /// `t + k dt_fb`, k in 0..=3 (0 repeats the time).
    Forward(u8),
    /// `t - k dt_fb` (backwards).
    Back(u8),
    /// `t + jump` \[s\], any finite jump.
    Jump(f64),
    /// A value as it is (NaN, inf, huge).
    Raw(f64),
}

/// How a measurement is made from the reference at the step's time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measure {
    /// The reference state.
    Exact,
    /// The reference state plus this offset per component.
    Offset([f64; NX]),
    /// These values as they are (NaN, inf, 1e300, ...).
    Raw([f64; NX]),
}

/// One controller run: the settings that change the code path, and the steps.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerCase {
    /// `optimizer.horizon`, 1..=12 (small, so that one execution stays cheap).
    pub horizon: usize,
    /// `controller.scheme`: 0 full, 1 feedforward, 2 feedback.
    pub scheme: u8,
    /// `optimizer.frame`: path frame when true.
    pub path_frame: bool,
    /// `vehicle.steer_delay`, `accel_delay` \[s\], in [0, 0.2].
    pub delay: [f64; NU],
    /// `u(t-1)` given to the controller (any finite value).
    pub previous_input: [f64; NU],
    /// Start time \[s\].
    pub t_start: f64,
    /// The steps.
    pub steps: Vec<(TimeStep, Measure)>,
}

/// The controller's input box of [`check_controller`] (`optimizer.*_input_limits`
/// defaults).
pub fn controller_limits() -> (Input, Input) {
    let o = mptrack::optimizer::OptimizerSettings::default();
    (
        Input::new(o.steer_input_limits[0], o.accel_input_limits[0]),
        Input::new(o.steer_input_limits[1], o.accel_input_limits[1]),
    )
}

/// A lane change of 6 s at 20 m/s, extended to 30 s.
fn controller_reference() -> Reference {
    let seg = |duration, steer| Segment {
        duration,
        speed: 20.0,
        steer,
    };
    Reference::from_segments(
        [0.0, 0.0, 0.0],
        &[
            seg(2.0, 0.0),
            seg(1.0, 0.01),
            seg(1.0, -0.01),
            seg(2.0, 0.0),
        ],
        0.1,
        2.7,
    )
    .and_then(|r| r.extended_to(30.0, 0.1))
    .expect("fixed reference")
}

/// Property 4 (module doc).
pub fn check_controller(case: &ControllerCase) {
    let mut config = ControllerConfig::default();
    config.optimizer.horizon = case.horizon.clamp(1, 12);
    config.optimizer.frame = if case.path_frame {
        mptrack::linearize::Frame::Path
    } else {
        mptrack::linearize::Frame::World
    };
    config.controller.scheme = match case.scheme % 3 {
        0 => Scheme::Full,
        1 => Scheme::Feedforward,
        _ => Scheme::Feedback,
    };
    config.vehicle.steer_delay = case.delay[0].clamp(0.0, 0.2);
    config.vehicle.accel_delay = case.delay[1].clamp(0.0, 0.2);
    let reference = controller_reference();
    let u_prev = [Input::new(case.previous_input[0], case.previous_input[1])];
    let mut c = match FeedbackFeedforward::new(&config, reference.clone(), &u_prev) {
        Ok(c) => c,
        Err(e) => panic!("the controller's set-up failed: {e}"),
    };
    let dt = c.dt();
    let (u_min, u_max) = controller_limits();
    let mut t = case.t_start;
    let mut last_t: Option<f64> = None;
    let mut last_cmd: Option<Input> = None;
    for (k, &(ts, meas)) in case.steps.iter().enumerate() {
        t = match ts {
            TimeStep::Forward(j) => t + (j % 4) as f64 * dt,
            TimeStep::Back(j) => t - (1 + j % 4) as f64 * dt,
            TimeStep::Jump(j) => t + j,
            TimeStep::Raw(v) => v,
        };
        let x_ref = if t.is_finite() {
            reference.sample(t)
        } else {
            State::zeros()
        };
        let y = match meas {
            Measure::Exact => x_ref,
            Measure::Offset(o) => x_ref + State::from(o),
            Measure::Raw(v) => State::from(v),
        };
        let out = c.step(t, &y);
        for i in 0..NU {
            let u = out.u_cmd[i];
            assert!(
                u.is_finite() && u_min[i] <= u && u <= u_max[i],
                "step {k} (t = {t}): command {i} = {u} not finite or outside [{}, {}]",
                u_min[i],
                u_max[i]
            );
        }
        let backwards = !t.is_finite() || last_t.is_some_and(|p| t < p);
        if backwards {
            match out.status {
                StepStatus::TimeWentBackwards { previous } => {
                    let want = last_t.unwrap_or(f64::NAN);
                    assert!(
                        previous == want || (previous.is_nan() && want.is_nan()),
                        "step {k}: previous = {previous}, want {want}"
                    );
                }
                s => panic!("step {k}: t = {t} after {last_t:?} gave {s:?}"),
            }
        } else if !y.iter().all(|v| v.is_finite()) {
            assert_eq!(out.status, StepStatus::MeasurementRejected, "step {k}");
        } else {
            assert!(
                !matches!(
                    out.status,
                    StepStatus::TimeWentBackwards { .. } | StepStatus::MeasurementRejected
                ),
                "step {k}: a valid step was rejected: {:?}",
                out.status
            );
            last_t = Some(t);
            last_cmd = Some(out.u_cmd);
            continue;
        }
        // A rejected step holds the previous command.
        if let Some(u) = last_cmd {
            assert_eq!(
                out.u_cmd, u,
                "step {k}: a rejected step changed the command"
            );
        }
    }
}
