//! Property tests for the identities the mathematics promises (the second of the three test
//! layers: unit tests beside the code, these, and the scenario tests with physical
//! assertions).
//!
//! - Random well-posed dense QPs: our Goldfarb-Idnani solver meets the KKT conditions to
//!   [`KKT_TOL`] and agrees with the independent Clarabel backend to [`AGREE_TOL`].
//! - Infeasible problems are reported `Infeasible` by both backends.
//! - A warm start from any active-set guess reaches the cold optimum.
//! - The condensed cost and state rows (eqs. 5-8) equal step-by-step simulation of eq. 3.
//! - The analytic Jacobians of eq. 2 equal central finite differences.
//! - At `theta = delta = 0` the paper's stage (eq. 3) equals the Euler-Taylor stage except
//!   for the `beta` blend of the y-row.
//! - The paper test (Sec. IV.A) and variants: both backends agree, the optimum does not
//!   depend on the warm start (Proposition 1: the optimum is unique).
//! - Regression QPs (`tests/data/qp_regressions.toml`): each backend meets the exact
//!   outcome computed in rational arithmetic by `tests/data/qp_exact_optima.py`.
//!
//! Reference values never come from the code under test: the QP optimum is checked against
//! Clarabel (an interior-point method, nothing shared with the active-set solver), the
//! condensed cost against a direct simulation and explicit differencing, the Jacobians
//! against finite differences of the model's derivative, the regression QPs against their
//! exact optima.

use std::collections::BTreeMap;

use mptrack::linearize::{Linearization, jacobian_stage, paper_stage};
use mptrack::model::{
    Input, InputMatrix, KinematicModel, KinematicParams, NU, NX, State, StateMatrix, VehicleModel,
    idx,
};
use mptrack::optimizer::{OptimizerSettings, StateConstraint, TrajectoryOptimizer};
use mptrack::qp::clarabel::ClarabelSolver;
use mptrack::qp::condense::{CondenseSpec, Condenser, StateRow};
use mptrack::qp::gi::GoldfarbIdnani;
use mptrack::qp::{ActiveSet, DenseQp, QpSolver, SolveStatus, SolverKind};
use mptrack::reference::Reference;
use mptrack_sim::scenario::Scenario;
use nalgebra::{DMatrix, SVector};
use proptest::collection::vec;
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::{RngSeed, TestRunner};
use serde::Deserialize;

// ---------------------------------------------------------------------------------------
// Tolerances
// ---------------------------------------------------------------------------------------

/// Relative KKT residual our solver must reach on a `Solved` problem: the issue's
/// requirement. A dual active-set method is exact up to rounding (the final point is the
/// closed-form optimum on the final active set): observed ~1e-14 on well-conditioned
/// problems and at most ~1e-10 at `cond(P) = MAX_COND`, so the bound has margin.
const KKT_TOL: f64 = 1e-9;

/// Agreement between the two backends, `|x_own - x_cl|_inf / (1 + |x_cl|_inf)`, and the
/// same measure for the objectives: the requirement. Clarabel stops when its gap
/// and feasibility residuals reach `clarabel::GAP_TOL = FEAS_TOL = 1e-10` (in its
/// equilibrated space). That implies 1e-6 in x only when every active side carries a
/// multiplier well above the gap tolerance: an interior-point iterate leaves an active
/// side with slack ~ mu / y, so a weakly active side (y ~ 1e-4) is missed by ~1e-6
/// (see `regression_clarabel_inaccurate_with_weakly_active_bound`).
const AGREE_TOL: f64 = 1e-6;

/// Largest condition number of the random Hessians (exact by construction). From 1 to
/// 1e6 spans well-conditioned problems to ones where Clarabel's residual tolerance times
/// `cond(P)` approaches the agreement bound. The paper's condensed Hessians are worse
/// (cond ~1e7 to 5e7, printed by `backend_disagreement_report`): they are covered by the
/// paper tests, where few sides are active and those carry large multipliers.
const MAX_COND: f64 = 1e6;

/// Two solves of the same QP by our solver from different starting active sets end with
/// the closed-form optimum on the same final active set; only the order of the active
/// sides (and so the rounding in the Schur factor) differs. With `cond(P) <= MAX_COND` and
/// `n <= 30` that rounding is below `cond * n * eps ~ 1e-8` in the worst case and ~1e-13
/// in practice; 1e-9 relative keeps the check far below the backend tolerance.
const WARM_TOL: f64 = 1e-9;

/// The uniqueness claim on the paper problem (n = 100): different warm starts
/// give the same U* to 1e-12 (about 1e4 ulps of |U| ~ 1). Every start ends with the
/// closed-form solve on the same final active set (3 to 31 sides), which differs only in
/// the order of the active sides.
const UNIQUE_TOL: f64 = 1e-12;

/// The condensed cost `U'HU + 2F'U + Y` and the direct simulation sum the same O(N^2)
/// products in different orders: relative error ~ N^2 eps ~ 1e-13 for N <= 20, measured
/// against the magnitude of the summed parts. 1e-11 leaves two orders of margin.
const CONDENSE_TOL: f64 = 1e-11;

/// Step of the central differences (relative to `1 + |x_j|`).
const FD_STEP: f64 = 1e-5;

/// Central differences with step `h = 1e-5 (1 + |x_j|)`: truncation `h^2 |f'''| / 6`; the
/// largest third derivative in the sampled domain (L >= 1 m, v <= 40 m/s, |delta| <= 0.6
/// rad, |theta| <= 3.2 rad) is `v / L tan'''(delta) <= 40 * 7` with `h^2 ~ 2.6e-10`, giving
/// ~1.2e-8 (the `theta` direction: `v <= 40`, `h^2 ~ 1.8e-9`, ~1.2e-8 too); rounding
/// `eps |f| / h` with `|f| <= 40` gives ~1e-9. 1e-7 (scaled by `1 + |J_ij|`) is four
/// times their sum and far below what a wrong term, factor or sign would leave.
const FD_TOL: f64 = 1e-7;

/// Both linearizations compute the same few-term products in a different order
/// (`v dt / L` against `v / (L cos^2 0) dt`): agreement to a few ulps, relative.
const ARITH_TOL: f64 = 1e-14;

/// The state constraint of the paper variant must hold on our nominal to this (absolute,
/// metres): the rows are solved exactly up to rounding of ~|s| eps ~ 1e-14.
const STATE_ROW_TOL: f64 = 1e-9;

/// Cases per property: enough to hit bound/row patterns, cheap enough that the file runs
/// in a few seconds in the dev profile. `PROPTEST_CASES=<n>` overrides it.
const CASES: u32 = 64;

/// Seed of the property tests when `PROPTEST_RNG_SEED` is not set, so that a run in the
/// shared checkout is reproducible. Set `PROPTEST_RNG_SEED=<u64>` to explore other cases.
/// (Fixed before any result was seen; it is not a seed picked to pass.)
const DEFAULT_SEED: u64 = 0x6d70_7472_6163_6b00;

fn config() -> ProptestConfig {
    let mut c = ProptestConfig {
        // Never write `proptest-regressions/` into the shared checkout; failures print a
        // copy-pasteable problem instead (see `dump`).
        failure_persistence: None,
        ..ProptestConfig::default()
    };
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = RngSeed::Fixed(DEFAULT_SEED);
    }
    if std::env::var_os("PROPTEST_CASES").is_none() {
        c.cases = CASES;
    }
    c
}

/// A compact, copy-pasteable dump of a QP (row-major matrices, shortest round-trip floats),
/// for failure messages: a failing case can be rebuilt exactly from it.
fn dump(qp: &DenseQp) -> String {
    let mat = |m: &DMatrix<f64>| -> String {
        let rows: Vec<String> = (0..m.nrows())
            .map(|i| format!("{:?}", m.row(i).iter().collect::<Vec<_>>()))
            .collect();
        format!("[{}]", rows.join(",\n  "))
    };
    let v = |x: &nalgebra::DVector<f64>| format!("{:?}", x.as_slice());
    format!(
        "n = {}, m = {}\np = {}\nq = {}\nlb = {}\nub = {}\na = {}\nl = {}\nu = {}",
        qp.n(),
        qp.m(),
        mat(&qp.p),
        v(&qp.q),
        v(&qp.lb),
        v(&qp.ub),
        mat(&qp.a),
        v(&qp.l),
        v(&qp.u)
    )
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

/// `|a - b|_inf / (1 + |b|_inf)`.
fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let d = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    d / (1.0 + inf_norm(b))
}

// ---------------------------------------------------------------------------------------
// Random well-posed QPs
// ---------------------------------------------------------------------------------------

/// A random strictly convex QP with a known strictly feasible point.
#[derive(Debug, Clone)]
struct QpCase {
    qp: DenseQp,
    /// A point strictly inside every finite side.
    x_feas: Vec<f64>,
    /// `cond(P)`, exact by construction.
    cond: f64,
}

/// Side pattern: bit 0 = lower side finite, bit 1 = upper side finite; then the margins
/// of the lower and upper sides around the feasible point.
type SidePattern = (u8, f64, f64);

/// `P = V diag(lambda) V'` from the random matrix `g` (n×n, column-major), `q = -P x_target`
/// (so the unconstrained minimum is `x_target`), and sides placed around `x_feas` with the
/// given patterns and margins (`a` is m×n, row-major).
#[allow(clippy::too_many_arguments)]
fn build_qp(
    n: usize,
    m: usize,
    g: Vec<f64>,
    log_cond: f64,
    log_scale: f64,
    x_feas: Vec<f64>,
    x_target: Vec<f64>,
    bounds: Vec<SidePattern>,
    a: Vec<f64>,
    rows: Vec<SidePattern>,
) -> QpCase {
    // P = V diag(lambda) V' with V orthogonal (QR of a random matrix) and lambda
    // log-spaced over [scale, scale * cond].
    let g = DMatrix::from_column_slice(n, n, &g) + DMatrix::identity(n, n) * 1e-3;
    let mut v = g.qr().q();
    let orth = (v.transpose() * &v - DMatrix::identity(n, n)).amax();
    if orth.is_nan() || orth >= 1e-12 {
        v = DMatrix::identity(n, n);
    }
    let cond = 10f64.powf(log_cond);
    let scale = 10f64.powf(log_scale);
    let lambda: Vec<f64> = (0..n)
        .map(|i| scale * cond.powf(i as f64 / (n - 1) as f64))
        .collect();
    let mut vl = v.clone();
    for (mut col, l) in vl.column_iter_mut().zip(&lambda) {
        col.scale_mut(*l);
    }
    let p = &vl * v.transpose();
    let p = (&p + p.transpose()) * 0.5;
    let mut qp = DenseQp::zeros(n, m);
    let xt = nalgebra::DVector::from_vec(x_target);
    qp.q = -(&p * xt);
    qp.p = p;
    for (i, &(pat, lo, hi)) in bounds.iter().enumerate() {
        if pat & 1 != 0 {
            qp.lb[i] = x_feas[i] - lo;
        }
        if pat & 2 != 0 {
            qp.ub[i] = x_feas[i] + hi;
        }
    }
    qp.a = DMatrix::from_row_slice(m, n, &a);
    for (r, &(pat, lo, hi)) in rows.iter().enumerate() {
        let ax: f64 = (0..n).map(|j| qp.a[(r, j)] * x_feas[j]).sum();
        if pat & 1 != 0 {
            qp.l[r] = ax - lo;
        }
        if pat & 2 != 0 {
            qp.u[r] = ax + hi;
        }
    }
    QpCase { qp, x_feas, cond }
}

fn side_pattern() -> impl Strategy<Value = SidePattern> {
    (0u8..4, 0.05..1.0f64, 0.05..1.0f64)
}

fn qp_case() -> impl Strategy<Value = QpCase> {
    (2usize..=30, 0usize..=20)
        .prop_flat_map(|(n, m)| {
            (
                Just(n),
                Just(m),
                vec(-1.0..1.0f64, n * n),
                0.0..=MAX_COND.log10(),
                -2.0..=2.0f64,
                vec(-1.0..1.0f64, n),
                vec(-3.0..3.0f64, n),
                vec(side_pattern(), n),
                vec(-1.0..1.0f64, m * n),
                vec(side_pattern(), m),
            )
        })
        .prop_map(|(n, m, g, lc, ls, xf, xt, b, a, r)| build_qp(n, m, g, lc, ls, xf, xt, b, a, r))
}

/// Solutions of both backends on one problem.
struct Pair {
    own: Vec<f64>,
    cl: Vec<f64>,
    own_status: SolveStatus,
    cl_status: SolveStatus,
    own_kkt: f64,
    own_kkt_independent: f64,
    own_obj: f64,
    cl_obj: f64,
}

impl Pair {
    fn x_disagreement(&self) -> f64 {
        rel_diff(&self.own, &self.cl)
    }
    fn obj_disagreement(&self) -> f64 {
        (self.own_obj - self.cl_obj).abs() / (1.0 + self.cl_obj.abs())
    }
}

fn solve_both(qp: &DenseQp) -> Pair {
    let mut own = GoldfarbIdnani::new(qp.n(), qp.m());
    let mut cl = ClarabelSolver::new(qp.n(), qp.m());
    let io = own.solve(qp, None);
    let ic = cl.solve(qp, None);
    Pair {
        own: own.x().to_vec(),
        cl: cl.x().to_vec(),
        own_status: io.status,
        cl_status: ic.status,
        own_kkt: io.kkt.max(),
        own_kkt_independent: qp.kkt_residual(own.x(), own.y_bounds(), own.y_rows()).max(),
        own_obj: io.objective,
        cl_obj: ic.objective,
    }
}

fn check_pair(pair: &Pair) -> Result<(), TestCaseError> {
    prop_assert_eq!(pair.own_status, SolveStatus::Solved);
    prop_assert_eq!(pair.cl_status, SolveStatus::Solved);
    prop_assert!(pair.own_kkt <= KKT_TOL, "own KKT {:e}", pair.own_kkt);
    prop_assert!(
        pair.own_kkt_independent <= KKT_TOL,
        "own KKT (DenseQp::kkt_residual) {:e}",
        pair.own_kkt_independent
    );
    prop_assert!(
        pair.x_disagreement() <= AGREE_TOL,
        "x disagreement {:e}",
        pair.x_disagreement()
    );
    prop_assert!(
        pair.obj_disagreement() <= AGREE_TOL,
        "objective disagreement {:e}: own {} clarabel {}",
        pair.obj_disagreement(),
        pair.own_obj,
        pair.cl_obj
    );
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Infeasible QPs
// ---------------------------------------------------------------------------------------

fn infeasible_case() -> impl Strategy<Value = DenseQp> {
    (2usize..=30, any::<bool>()).prop_flat_map(|(n, boxed)| infeasible_case_dims(n, boxed))
}

fn infeasible_case_dims(n: usize, boxed: bool) -> impl Strategy<Value = DenseQp> {
    (Just(n), 0usize..=8, Just(boxed))
        .prop_flat_map(|(n, extra, boxed)| {
            (
                qp_case_with_dims(n, extra),
                vec((0.1..1.0f64, any::<bool>()), n),
                Just(boxed),
            )
        })
        .prop_map(|(case, a, boxed)| {
            let mut qp = case.qp;
            let (n, m0) = (qp.n(), qp.m());
            let a: Vec<f64> = a.iter().map(|&(v, s)| if s { v } else { -v }).collect();
            // Two or one extra rows, appended after the (feasible) random rows.
            let extra = if boxed { 1 } else { 2 };
            let mut out = DenseQp::zeros(n, m0 + extra);
            out.p.copy_from(&qp.p);
            out.q.copy_from(&qp.q);
            out.lb.copy_from(&qp.lb);
            out.ub.copy_from(&qp.ub);
            out.a.view_mut((0, 0), (m0, n)).copy_from(&qp.a);
            out.l.rows_mut(0, m0).copy_from(&qp.l);
            out.u.rows_mut(0, m0).copy_from(&qp.u);
            for e in 0..extra {
                for (j, aj) in a.iter().enumerate() {
                    out.a[(m0 + e, j)] = *aj;
                }
            }
            if boxed {
                // |x_i| <= 1 and a'x >= |a|_1 + 1: the box caps a'x at |a|_1.
                for i in 0..n {
                    out.lb[i] = -1.0;
                    out.ub[i] = 1.0;
                }
                out.l[m0] = a.iter().map(|v| v.abs()).sum::<f64>() + 1.0;
            } else {
                // a'x >= 1 and a'x <= -1.
                out.l[m0] = 1.0;
                out.u[m0 + 1] = -1.0;
            }
            qp = out;
            qp
        })
}

/// Two near-parallel rows that no point of the box `|x_i| <= 1` satisfies together:
/// `a'x >= 1` and `(a + eps d)'x <= 1 - gap` with `gap = 1 + 2 eps |d|_1`. On the box
/// `(a + eps d)'x >= a'x - eps |d|_1`, so the second row needs `a'x <= 1 - 1 - eps |d|_1`:
/// inconsistent with the first by at least 1, however small `eps` (1e-12 to 1e-3) makes the
/// rows' angle (the near-dependence the issue asks to be labelled `infeasible`).
fn near_dependent_infeasible_case() -> impl Strategy<Value = DenseQp> {
    (2usize..=20, 0usize..=6)
        .prop_flat_map(|(n, extra)| {
            (
                qp_case_with_dims(n, extra),
                vec((0.1..1.0f64, any::<bool>()), n),
                vec(-1.0..1.0f64, n),
                -12.0..-3.0f64,
            )
        })
        .prop_map(|(case, a, d, log_eps)| {
            let qp = case.qp;
            let (n, m0) = (qp.n(), qp.m());
            let eps = 10f64.powf(log_eps);
            let a: Vec<f64> = a.iter().map(|&(v, s)| if s { v } else { -v }).collect();
            let mut out = DenseQp::zeros(n, m0 + 2);
            out.p.copy_from(&qp.p);
            out.q.copy_from(&qp.q);
            out.a.view_mut((0, 0), (m0, n)).copy_from(&qp.a);
            out.l.rows_mut(0, m0).copy_from(&qp.l);
            out.u.rows_mut(0, m0).copy_from(&qp.u);
            for i in 0..n {
                out.lb[i] = -1.0;
                out.ub[i] = 1.0;
                out.a[(m0, i)] = a[i];
                out.a[(m0 + 1, i)] = a[i] + eps * d[i];
            }
            let d1: f64 = d.iter().map(|v| v.abs()).sum();
            out.l[m0] = 1.0;
            out.u[m0 + 1] = 1.0 - (1.0 + 2.0 * eps * d1);
            out
        })
}

fn qp_case_with_dims(n: usize, m: usize) -> impl Strategy<Value = QpCase> {
    (
        vec(-1.0..1.0f64, n * n),
        0.0..=3.0f64,
        -1.0..=1.0f64,
        vec(-1.0..1.0f64, n),
        vec(-3.0..3.0f64, n),
        vec(side_pattern(), n),
        vec(-1.0..1.0f64, m * n),
        vec(side_pattern(), m),
    )
        .prop_map(move |(g, lc, ls, xf, xt, b, a, r)| build_qp(n, m, g, lc, ls, xf, xt, b, a, r))
}

// ---------------------------------------------------------------------------------------
// Condensing
// ---------------------------------------------------------------------------------------

#[derive(Debug, Clone)]
struct CondenseCase {
    linearization: Linearization,
    params: KinematicParams,
    beta: f64,
    dt: f64,
    spec: CondenseSpec<NX, NU>,
    window: Vec<State>,
    x0: State,
    /// `[u(t-1), u(t-2), ...]`, `max(M, 1)` entries.
    u_prev: Vec<Input>,
    /// `U`, stage-major, within the input bounds.
    u: Vec<f64>,
}

fn state_strategy() -> impl Strategy<Value = State> {
    (
        -50.0..50.0f64,
        -5.0..5.0f64,
        -0.6..0.6f64,
        -0.3..0.3f64,
        0.0..35.0f64,
        -3.0..3.0f64,
    )
        .prop_map(|(s, y, th, d, v, a)| State::new(s, y, th, d, v, a))
}

fn vec2(lo: f64, hi: f64) -> impl Strategy<Value = SVector<f64, NU>> {
    (lo..hi, lo..hi).prop_map(|(a, b)| SVector::from([a, b]))
}

fn condense_case() -> impl Strategy<Value = CondenseCase> {
    (1usize..=20, 0usize..=3, any::<bool>(), 0usize..=2).prop_flat_map(
        |(nn, order, with_du, n_rows)| {
            (
                (any::<bool>(), 1.0..4.0f64, 0.5..8.0f64, 0.5..5.0f64),
                (0.0..=1.0f64, 0.01..0.3f64),
                (
                    vec(0.0..10.0f64, NX),
                    vec2(0.01, 1.0),
                    vec(vec2(0.0, 2.0), order),
                    vec2(-1.0, -0.01),
                    vec2(0.01, 1.0),
                ),
                (vec2(-0.5, -0.01), vec2(0.01, 0.5)),
                vec((vec(-1.0..1.0f64, NX), -5.0..5.0f64), n_rows),
                vec(state_strategy(), nn + 1),
                state_strategy(),
                vec(vec2(-1.0, 1.0), order.max(1)),
                vec(0.0..=1.0f64, NU * nn),
            )
                .prop_map(
                    move |(
                        (jac, wheelbase, steer_lag, accel_lag),
                        (beta, dt),
                        (q, r0, r_diff, u_min, u_max),
                        du,
                        rows,
                        window,
                        x0,
                        u_prev,
                        frac,
                    )| {
                        let u = frac
                            .iter()
                            .enumerate()
                            .map(|(i, f)| {
                                let c = i % NU;
                                u_min[c] + f * (u_max[c] - u_min[c])
                            })
                            .collect();
                        CondenseCase {
                            linearization: if jac {
                                Linearization::Jacobian
                            } else {
                                Linearization::Paper
                            },
                            params: KinematicParams {
                                wheelbase,
                                steer_lag,
                                accel_lag,
                                ..Default::default()
                            },
                            beta,
                            dt,
                            spec: CondenseSpec {
                                horizon: nn,
                                q: SVector::from_iterator(q),
                                r0,
                                r_diff,
                                u_min,
                                u_max,
                                du: with_du.then_some(du),
                                state_rows: rows
                                    .into_iter()
                                    .map(|(g, h)| StateRow {
                                        g: SVector::from_iterator(g),
                                        h,
                                    })
                                    .collect(),
                                mixed_rows: Vec::new(),
                            },
                            window,
                            x0,
                            u_prev,
                            u,
                        }
                    },
                )
        },
    )
}

/// `(A_k, B_k, c_k)` along the reference window, as the optimizer builds them.
fn stages_of(
    lin: Linearization,
    p: &KinematicParams,
    beta: f64,
    dt: f64,
    window: &[State],
) -> (Vec<StateMatrix>, Vec<InputMatrix>, Vec<State>) {
    let model = KinematicModel::new(*p);
    let mut a = Vec::new();
    let mut b = Vec::new();
    let mut c = Vec::new();
    for xr in &window[..window.len() - 1] {
        let st = match lin {
            Linearization::Paper => paper_stage(p, beta, dt, xr),
            Linearization::Jacobian => {
                jacobian_stage(&model, dt, xr, &Input::new(xr[idx::DELTA], xr[idx::ALPHA]))
            }
        };
        a.push(st.a);
        b.push(st.b);
        c.push(st.c);
    }
    (a, b, c)
}

/// J of eq. 8 computed directly: tracking cost along `traj`, `||U||_R0^2`, and the
/// difference costs from explicit repeated differencing of `u(t-M), ..., u(t-1), U`
/// (`u_prev = [u(t-1), u(t-2), ...]`, missing entries zero).
fn direct_cost(
    q: &SVector<f64, NX>,
    r0: &SVector<f64, NU>,
    r_diff: &[SVector<f64, NU>],
    traj: &[State],
    tau_hat: &[State],
    u_prev: &[Input],
    u: &[f64],
) -> f64 {
    let nn = u.len() / NU;
    let mut j = 0.0;
    for (x, r) in traj.iter().zip(tau_hat) {
        let e = x - r;
        j += e.dot(&q.component_mul(&e));
    }
    let order = r_diff.len();
    // ext = [u(t-M), ..., u(t-1), u(t), ..., u(t+N-1)]; missing past inputs are zero.
    let mut ext: Vec<Input> = (0..order)
        .rev()
        .map(|l| u_prev.get(l).copied().unwrap_or_else(Input::zeros))
        .collect();
    ext.extend((0..nn).map(|k| Input::new(u[NU * k], u[NU * k + 1])));
    for k in 0..nn {
        let uk = ext[order + k];
        j += uk.dot(&r0.component_mul(&uk));
    }
    let mut seq = ext;
    for (i, r) in r_diff.iter().enumerate() {
        seq = (1..seq.len()).map(|k| seq[k] - seq[k - 1]).collect();
        // After i+1 differences, seq[l] is the difference ending at ext[l + i + 1], and
        // u(t+k) sits at ext[order + k].
        for k in 0..nn {
            let d = seq[order + k - (i + 1)];
            j += d.dot(&r.component_mul(&d));
        }
    }
    j
}

// ---------------------------------------------------------------------------------------
// The paper test and its variants
// ---------------------------------------------------------------------------------------

/// What a paper variant changes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Variant {
    Paper,
    Jacobian,
    Order2,
    Order3,
    LateralLimit,
}

const VARIANTS: [Variant; 5] = [
    Variant::Paper,
    Variant::Jacobian,
    Variant::Order2,
    Variant::Order3,
    Variant::LateralLimit,
];

/// The lateral limit of [`Variant::LateralLimit`]: `y <= 3.0` m. The paper reference
/// reaches y ~ 3.5 m after the double lane change, so the row is active.
const Y_MAX: f64 = 3.0;

fn settings_of(v: Variant) -> OptimizerSettings {
    let mut s = Scenario::paper_trajectory_optimization().optimizer;
    match v {
        Variant::Paper => {}
        Variant::Jacobian => s.linearization = Linearization::Jacobian,
        Variant::Order2 => s.difference_weights = vec![[1.0, 1.0]; 2],
        Variant::Order3 => s.difference_weights = vec![[1.0, 1.0]; 3],
        Variant::LateralLimit => {
            let mut g = [0.0; NX];
            g[idx::Y] = 1.0;
            s.state_constraints = vec![StateConstraint {
                g,
                h: Y_MAX,
                soft: false,
                weight: None,
            }];
        }
    }
    s
}

struct PaperSetup {
    scenario: Scenario,
    reference: Reference,
    x0: State,
    u_prev: Vec<Input>,
}

fn paper_setup(v: Variant) -> PaperSetup {
    let mut scenario = Scenario::paper_trajectory_optimization();
    scenario.optimizer = settings_of(v);
    let reference = scenario.segment_reference().expect("segments").unwrap();
    let x0 = scenario.initial_state(&reference, 0.0);
    let u_prev = scenario.previous_inputs();
    PaperSetup {
        scenario,
        reference,
        x0,
        u_prev,
    }
}

fn optimizer(ps: &PaperSetup, kind: SolverKind) -> TrajectoryOptimizer {
    let mut s = ps.scenario.optimizer.clone();
    s.solver = kind;
    TrajectoryOptimizer::new(s, ps.scenario.vehicle).unwrap()
}

/// What a paper variant reports besides its assertions.
struct PaperReport {
    /// Backend disagreement in U*, `|U_own - U_cl|_inf / (1 + |U_cl|_inf)`.
    dx: f64,
    /// Backend disagreement in J, relative.
    dj: f64,
    /// `cond(P)` of the condensed Hessian.
    cond: f64,
    /// Active sides at the optimum (our solver).
    active: usize,
}

/// Solves a paper variant with both backends and checks it.
fn check_paper_variant(v: Variant) -> PaperReport {
    let ps = paper_setup(v);
    let mut own = optimizer(&ps, SolverKind::Own);
    let mut cl = optimizer(&ps, SolverKind::Clarabel);
    let io = own.solve(&ps.reference, 0.0, &ps.x0, &ps.u_prev).unwrap();
    let ic = cl.solve(&ps.reference, 0.0, &ps.x0, &ps.u_prev).unwrap();
    let qp = own.qp().clone();
    assert_eq!(qp.n(), 100, "{v:?}: 2 inputs x 50 stages");
    let rows = if v == Variant::LateralLimit { 50 } else { 0 };
    assert_eq!(qp.m(), rows, "{v:?}");
    assert_eq!(
        qp.inequalities(),
        200 + rows,
        "{v:?}: both sides of both inputs"
    );
    assert_eq!(io.status, SolveStatus::Solved, "{v:?}");
    assert_eq!(ic.status, SolveStatus::Solved, "{v:?}");
    assert!(io.kkt.max() <= KKT_TOL, "{v:?}: {:?}", io.kkt);
    let u_own = own.solution().to_vec();
    let u_cl = cl.solution().to_vec();
    let dx = rel_diff(&u_own, &u_cl);
    let dj = (own.objective() - cl.objective()).abs() / (1.0 + cl.objective().abs());
    assert!(dx <= AGREE_TOL, "{v:?}: U* disagreement {dx:e}");
    assert!(dj <= AGREE_TOL, "{v:?}: J disagreement {dj:e}");
    // The Riccati backend (same active-set method, structured Hessian), cold and warm.
    let mut ric = optimizer(&ps, SolverKind::Riccati);
    for start in ["cold", "warm"] {
        let ir = ric.solve(&ps.reference, 0.0, &ps.x0, &ps.u_prev).unwrap();
        assert_eq!(ir.status, SolveStatus::Solved, "{v:?} riccati {start}");
        assert!(
            ir.kkt.max() <= KKT_TOL,
            "{v:?} riccati {start}: {:?}",
            ir.kkt
        );
        let dr = rel_diff(ric.solution(), &u_own);
        let dc = rel_diff(ric.solution(), &u_cl);
        assert!(
            dr <= AGREE_TOL && dc <= AGREE_TOL,
            "{v:?} riccati {start}: {dr:e} {dc:e}"
        );
        let dj = (ric.objective() - own.objective()).abs() / (1.0 + own.objective().abs());
        assert!(
            dj <= AGREE_TOL,
            "{v:?} riccati {start}: J disagreement {dj:e}"
        );
    }

    // J reported by the optimizer equals eq. 8 evaluated on its own nominal.
    let s = own.settings().clone();
    let q = SVector::from(s.state_weight);
    let r0 = SVector::from(s.input_weight);
    let rd: Vec<SVector<f64, NU>> = s
        .difference_weights
        .iter()
        .map(|r| SVector::from(*r))
        .collect();
    let j_direct = direct_cost(
        &q,
        &r0,
        &rd,
        own.nominal(),
        own.reference_window(),
        &ps.u_prev,
        &u_own,
    );
    assert!(
        (own.objective() - j_direct).abs() <= CONDENSE_TOL * (1.0 + j_direct.abs()),
        "{v:?}: J {} vs direct {}",
        own.objective(),
        j_direct
    );

    // Uniqueness: every warm start ends at the same U*.
    let n = qp.n();
    let m = qp.m();
    let mut gi = GoldfarbIdnani::new(n, m);
    let mut exact = ActiveSet::default();
    let cold = gi.solve(&qp, None);
    assert_eq!(cold.status, SolveStatus::Solved);
    let u_cold = gi.x().to_vec();
    assert!(
        rel_diff(&u_cold, &u_own) <= UNIQUE_TOL,
        "{v:?}: fresh solver"
    );
    gi.active_set(&mut exact);
    let mut clarabel_set = ActiveSet::default();
    let mut cl_solver = ClarabelSolver::new(n, m);
    cl_solver.solve(&qp, None);
    cl_solver.active_set(&mut clarabel_set);
    let pattern = |f: &dyn Fn(usize) -> i8, rows: i8| ActiveSet {
        bounds: (0..n).map(f).collect(),
        rows: vec![rows; m],
    };
    let starts = [
        ("exact", exact.clone()),
        ("clarabel", clarabel_set),
        ("empty", pattern(&|_| 0, 0)),
        ("all lower", pattern(&|_| -1, 0)),
        ("all upper", pattern(&|_| 1, 1)),
        (
            "alternating",
            pattern(&|i| if i % 2 == 0 { -1 } else { 1 }, 1),
        ),
        (
            "steer only",
            pattern(&|i| if i % NU == 0 { 1 } else { 0 }, 0),
        ),
    ];
    for (name, ws) in &starts {
        let info = gi.solve(&qp, Some(ws));
        assert_eq!(info.status, SolveStatus::Solved, "{v:?} warm {name}");
        let d = rel_diff(gi.x(), &u_cold);
        assert!(d <= UNIQUE_TOL, "{v:?} warm {name}: {d:e}");
    }
    // The optimizer's own warm path (same t: shift 0) and a cold re-solve.
    let warm = own.solve(&ps.reference, 0.0, &ps.x0, &ps.u_prev).unwrap();
    assert_eq!(warm.status, SolveStatus::Solved);
    assert!(
        rel_diff(own.solution(), &u_cold) <= UNIQUE_TOL,
        "{v:?} optimizer warm"
    );
    own.reset_warm_start();
    own.solve(&ps.reference, 0.0, &ps.x0, &ps.u_prev).unwrap();
    assert!(
        rel_diff(own.solution(), &u_cold) <= UNIQUE_TOL,
        "{v:?} optimizer cold"
    );

    if v == Variant::LateralLimit {
        // The row holds on the nominal and binds somewhere (positive multiplier on an
        // upper side at y = Y_MAX).
        let nominal = own.nominal();
        let (_, y_rows) = own.multipliers();
        let mut active = 0;
        for k in 1..nominal.len() {
            let y = nominal[k][idx::Y];
            assert!(y <= Y_MAX + STATE_ROW_TOL, "{v:?}: y({k}) = {y}");
            if y_rows[k - 1] > 0.0 {
                assert!((y - Y_MAX).abs() <= STATE_ROW_TOL, "{v:?}: y({k}) = {y}");
                active += 1;
            }
        }
        assert!(active > 0, "{v:?}: y <= {Y_MAX} never binds");
        let peak = own
            .reference_window()
            .iter()
            .fold(f64::NEG_INFINITY, |a, x| a.max(x[idx::Y]));
        assert!(
            peak > Y_MAX,
            "the reference must exceed the limit, peak {peak}"
        );
    }
    let ev = qp.p.clone().symmetric_eigenvalues();
    PaperReport {
        dx,
        dj,
        cond: ev.max() / ev.min(),
        active: exact
            .bounds
            .iter()
            .chain(&exact.rows)
            .filter(|s| **s != 0)
            .count(),
    }
}

// ---------------------------------------------------------------------------------------
// Properties
// ---------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config())]

    /// Our solver meets the KKT conditions and agrees with Clarabel.
    #[test]
    fn random_qps_solve_and_backends_agree(case in qp_case()) {
        prop_assert!(case.qp.max_violation(&case.x_feas) == 0.0);
        let pair = solve_both(&case.qp);
        check_pair(&pair).map_err(|e| {
            TestCaseError::fail(format!("{e} (n = {}, m = {}, cond = {:.1e})\n{}",
                case.qp.n(), case.qp.m(), case.cond, dump(&case.qp)))
        })?;
    }

    /// Contradictory constraints are reported infeasible by both backends.
    #[test]
    fn infeasible_qps_are_reported_by_both(qp in infeasible_case()) {
        let mut own = GoldfarbIdnani::new(qp.n(), qp.m());
        let mut cl = ClarabelSolver::new(qp.n(), qp.m());
        let so = own.solve(&qp, None);
        let sc = cl.solve(&qp, None);
        prop_assert_eq!(so.status, SolveStatus::Infeasible, "own {:?}\n{}", so, dump(&qp));
        prop_assert_eq!(sc.status, SolveStatus::Infeasible, "clarabel {:?}\n{}", sc, dump(&qp));
    }

    /// Inconsistent near-parallel rows are `Infeasible` for our solver, never
    /// `NumericalError` (issue 9); Clarabel agrees.
    #[test]
    fn near_dependent_inconsistent_rows_are_infeasible(qp in near_dependent_infeasible_case()) {
        let so = GoldfarbIdnani::new(qp.n(), qp.m()).solve(&qp, None);
        prop_assert_eq!(so.status, SolveStatus::Infeasible, "own {:?}\n{}", so, dump(&qp));
        let sc = ClarabelSolver::new(qp.n(), qp.m()).solve(&qp, None);
        prop_assert_eq!(sc.status, SolveStatus::Infeasible, "clarabel {:?}\n{}", sc, dump(&qp));
    }

    /// A warm start from a perturbed active set (or the exact one) gives the cold optimum.
    #[test]
    fn warm_start_from_perturbed_active_set_equals_cold(
        case in qp_case(),
        flips in vec(proptest::option::weighted(0.3, -1i8..=1), 50),
    ) {
        let qp = &case.qp;
        let (n, m) = (qp.n(), qp.m());
        let mut s = GoldfarbIdnani::new(n, m);
        let cold = s.solve(qp, None);
        prop_assert_eq!(cold.status, SolveStatus::Solved);
        let x_cold = s.x().to_vec();
        let mut ws = ActiveSet::default();
        s.active_set(&mut ws);
        let exact = s.solve(qp, Some(&ws));
        prop_assert_eq!(exact.status, SolveStatus::Solved);
        prop_assert!(rel_diff(s.x(), &x_cold) <= WARM_TOL, "exact guess");
        for (i, f) in flips.iter().take(n + m).enumerate() {
            if let Some(side) = f {
                if i < n { ws.bounds[i] = *side } else { ws.rows[i - n] = *side }
            }
        }
        let warm = s.solve(qp, Some(&ws));
        prop_assert_eq!(warm.status, SolveStatus::Solved);
        prop_assert!(warm.kkt.max() <= KKT_TOL, "{:?}", warm.kkt);
        let d = rel_diff(s.x(), &x_cold);
        prop_assert!(d <= WARM_TOL, "perturbed guess {:?}: {:e}", ws, d);
    }

    /// The condensed cost and rows equal step-by-step simulation of the LTV model.
    #[test]
    fn condensed_prediction_equals_simulation(case in condense_case()) {
        let (a, b, c) = stages_of(case.linearization, &case.params, case.beta, case.dt,
            &case.window);
        let spec = case.spec.clone();
        let nn = spec.horizon;
        let mut cd = Condenser::new(spec.clone());
        let mut qp = cd.new_qp();
        cd.condense(&a, &b, &c, &case.x0, &case.window, &case.u_prev, &mut qp);
        let mut traj = vec![State::zeros(); nn + 1];
        Condenser::<NX, NU>::simulate(&a, &b, &c, &case.x0, &case.u, &mut traj);
        // Eq. 3 step by step, written out here rather than through `simulate`.
        let mut x = case.x0;
        for k in 0..nn {
            let uk = Input::new(case.u[NU * k], case.u[NU * k + 1]);
            x = a[k] * x + b[k] * uk + c[k];
            prop_assert!((x - traj[k + 1]).amax() <= CONDENSE_TOL * (1.0 + x.amax()));
        }
        let j = direct_cost(&spec.q, &spec.r0, &spec.r_diff, &traj, &case.window,
            &case.u_prev, &case.u);
        let obj = qp.objective(&case.u);
        let jq = obj + cd.constant();
        let scale = 1.0 + j.abs() + obj.abs() + cd.constant().abs();
        prop_assert!((jq - j).abs() <= CONDENSE_TOL * scale, "condensed {} direct {}", jq, j);
        // Rows: rate rows first (A U - l = (u_k - u_{k-1}) - du_lo), then state rows
        // (A U - u = g'x(k) - h).
        let au = |r: usize| -> f64 { (0..qp.n()).map(|jj| qp.a[(r, jj)] * case.u[jj]).sum() };
        let mut row = 0;
        if let Some((lo, hi)) = spec.du {
            for k in 0..nn {
                for cc in 0..NU {
                    let prev = if k == 0 { case.u_prev[0][cc] } else { case.u[NU * (k - 1) + cc] };
                    let du = case.u[NU * k + cc] - prev;
                    prop_assert!(((au(row) - qp.l[row]) - (du - lo[cc])).abs() <= CONDENSE_TOL);
                    prop_assert!(((qp.u[row] - au(row)) - (hi[cc] - du)).abs() <= CONDENSE_TOL);
                    row += 1;
                }
            }
        }
        for sr in &spec.state_rows {
            for xk in traj.iter().skip(1) {
                let want = sr.g.dot(xk) - sr.h;
                let got = au(row) - qp.u[row];
                let scale = 1.0 + sr.g.abs().dot(&xk.abs()) + sr.h.abs();
                prop_assert!((want - got).abs() <= CONDENSE_TOL * scale,
                    "row {}: {} vs {}", row, got, want);
                prop_assert!(qp.l[row] == f64::NEG_INFINITY);
                row += 1;
            }
        }
        prop_assert_eq!(row, qp.m());
    }

    /// Analytic Jacobians of eq. 2 equal central finite differences.
    #[test]
    fn kinematic_jacobians_equal_finite_differences(
        x in (-100.0..100.0f64, -10.0..10.0f64, -3.2..3.2f64, -0.6..0.6f64,
              -5.0..40.0f64, -4.0..4.0f64)
            .prop_map(|(s, y, th, d, v, a)| State::new(s, y, th, d, v, a)),
        u in vec2(-0.6, 0.6).prop_map(|u| Input::new(u[0], 6.0 * u[1])),
        (wheelbase, steer_lag, accel_lag) in (1.0..4.0f64, 0.5..8.0f64, 0.5..5.0f64),
    ) {
        let m = KinematicModel::new(KinematicParams { wheelbase, steer_lag, accel_lag, ..Default::default() });
        let ja = m.jacobian_x(&x, &u);
        let jb = m.jacobian_u(&x, &u);
        for j in 0..NX {
            let h = FD_STEP * (1.0 + x[j].abs());
            let mut e = State::zeros();
            e[j] = h;
            let fd = (m.derivative(&(x + e), &u) - m.derivative(&(x - e), &u)) / (2.0 * h);
            for i in 0..NX {
                prop_assert!((fd[i] - ja[(i, j)]).abs() <= FD_TOL * (1.0 + ja[(i, j)].abs()),
                    "df/dx[{},{}]: analytic {} fd {}", i, j, ja[(i, j)], fd[i]);
            }
        }
        for j in 0..NU {
            let h = FD_STEP * (1.0 + u[j].abs());
            let mut e = Input::zeros();
            e[j] = h;
            let fd = (m.derivative(&x, &(u + e)) - m.derivative(&x, &(u - e))) / (2.0 * h);
            for i in 0..NX {
                prop_assert!((fd[i] - jb[(i, j)]).abs() <= FD_TOL * (1.0 + jb[(i, j)].abs()),
                    "df/du[{},{}]: analytic {} fd {}", i, j, jb[(i, j)], fd[i]);
            }
        }
    }

    /// At theta = delta = 0 (and the optimizer's u_r = (delta_hat, alpha_hat)) eq. 3 and
    /// the Euler-Taylor stage coincide except for the y-row's beta blend:
    /// A[y, theta] = beta v dt (paper) against v dt (Jacobian). Both have
    /// A[y, v] = (1 - beta) sin(0) dt = sin(0) dt = 0, the same B, and c = 0.
    #[test]
    fn paper_stage_equals_jacobian_stage_on_the_straight(
        (s, y, v, alpha) in (-100.0..100.0f64, -10.0..10.0f64, -5.0..40.0f64, -4.0..4.0f64),
        beta in 0.0..=1.0f64,
        dt in 0.01..0.3f64,
        (wheelbase, steer_lag, accel_lag) in (1.0..4.0f64, 0.5..8.0f64, 0.5..5.0f64),
    ) {
        let p = KinematicParams { wheelbase, steer_lag, accel_lag, ..Default::default() };
        let xr = State::new(s, y, 0.0, 0.0, v, alpha);
        let paper = paper_stage(&p, beta, dt, &xr);
        let jac = jacobian_stage(&KinematicModel::new(p), dt, &xr, &Input::new(0.0, alpha));
        for i in 0..NX {
            for j in 0..NX {
                let (pa, ja) = (paper.a[(i, j)], jac.a[(i, j)]);
                if (i, j) == (idx::Y, idx::THETA) {
                    // Differs by design: the beta blend of the two small-angle readings.
                    prop_assert!((pa - beta * ja).abs() <= ARITH_TOL * (1.0 + ja.abs()));
                    prop_assert!((ja - v * dt).abs() <= ARITH_TOL * (1.0 + ja.abs()));
                } else {
                    prop_assert!((pa - ja).abs() <= ARITH_TOL * (1.0 + ja.abs()),
                        "A[{},{}]: paper {} jacobian {}", i, j, pa, ja);
                }
            }
        }
        prop_assert_eq!(paper.b, jac.b);
        prop_assert!(jac.c.amax() <= ARITH_TOL * (1.0 + v.abs() + alpha.abs()), "c = {}", jac.c);
        prop_assert!(paper.c == State::zeros());
        // The difference is only in the theta column, so successors of states with
        // theta = 0 agree.
        let u = Input::new(0.05, 1.0);
        let x = State::new(s + 1.0, y - 1.0, 0.0, 0.01, v + 1.0, alpha);
        prop_assert!((paper.step(&x, &u) - jac.step(&x, &u)).amax()
            <= ARITH_TOL * (1.0 + x.amax()));
    }
}

/// A trajectory optimization around the paper test: another initial state, weights,
/// difference order, horizon, rate limits and a lateral row (hard or soft).
#[derive(Debug, Clone)]
struct TrajectoryCase {
    dy: f64,
    dtheta: f64,
    dv: f64,
    q_scale: f64,
    r0: [f64; NU],
    order: usize,
    horizon: usize,
    rate: bool,
    lateral: Option<(f64, bool)>,
}

fn trajectory_case() -> impl Strategy<Value = TrajectoryCase> {
    (
        (-1.0..1.0f64, -0.05..0.05f64, -2.0..2.0f64),
        (0.1..10.0f64, 0.01..1.0f64, 0.01..1.0f64),
        (0usize..=3, 2usize..=50, any::<bool>()),
        proptest::option::of((2.0..4.0f64, any::<bool>())),
    )
        .prop_map(
            |((dy, dtheta, dv), (q_scale, r0a, r0b), (order, horizon, rate), lateral)| {
                TrajectoryCase {
                    dy,
                    dtheta,
                    dv,
                    q_scale,
                    r0: [r0a, r0b],
                    order,
                    horizon,
                    rate,
                    lateral,
                }
            },
        )
}

/// [`config`] with a quarter of the cases: each case is three optimizations of up to 100
/// variables (one of them Clarabel's).
fn trajectory_config() -> ProptestConfig {
    let mut c = config();
    if std::env::var_os("PROPTEST_CASES").is_none() {
        c.cases = CASES / 4;
    }
    c
}

fn trajectory_setup(c: &TrajectoryCase) -> PaperSetup {
    let mut ps = paper_setup(Variant::Paper);
    let o = &mut ps.scenario.optimizer;
    o.state_weight = o.state_weight.map(|w| w * c.q_scale);
    o.input_weight = c.r0;
    o.difference_weights = vec![[1.0, 1.0]; c.order];
    o.horizon = c.horizon;
    if c.rate {
        o.steer_rate_limits = Some([-0.2, 0.2]);
        o.accel_rate_limits = Some([-20.0, 20.0]);
    }
    if let Some((h, soft)) = c.lateral {
        let mut g = [0.0; NX];
        g[idx::Y] = 1.0;
        o.state_constraints = vec![StateConstraint {
            g,
            h,
            soft,
            weight: None,
        }];
    }
    ps.x0[idx::Y] += c.dy;
    ps.x0[idx::THETA] += c.dtheta;
    ps.x0[idx::V] += c.dv;
    ps
}

proptest! {
    #![proptest_config(trajectory_config())]

    /// The Riccati backend (the active-set method on the structured Hessian) meets the KKT
    /// conditions and agrees with our dense solver and with Clarabel on trajectory
    /// optimizations, cold and warm, with hard and soft rows.
    #[test]
    fn riccati_backend_agrees_with_own_and_clarabel(c in trajectory_case()) {
        let ps = trajectory_setup(&c);
        let mut own = optimizer(&ps, SolverKind::Own);
        let mut cl = optimizer(&ps, SolverKind::Clarabel);
        let mut ric = optimizer(&ps, SolverKind::Riccati);
        let io = own.solve(&ps.reference, 0.0, &ps.x0, &ps.u_prev).unwrap();
        let ic = cl.solve(&ps.reference, 0.0, &ps.x0, &ps.u_prev).unwrap();
        for start in ["cold", "warm"] {
            let ir = ric.solve(&ps.reference, 0.0, &ps.x0, &ps.u_prev).unwrap();
            prop_assert_eq!(ir.status, io.status, "{} {:?}", start, c);
            if io.status != SolveStatus::Solved {
                continue;
            }
            prop_assert!(ir.kkt.max() <= KKT_TOL, "{} {:?}: {:?}", start, c, ir.kkt);
            let dr = rel_diff(ric.solution(), own.solution());
            prop_assert!(dr <= AGREE_TOL, "{} {:?}: vs own {:e}", start, c, dr);
            let dj = (ric.objective() - own.objective()).abs() / (1.0 + own.objective().abs());
            prop_assert!(dj <= AGREE_TOL, "{} {:?}: J vs own {:e}", start, c, dj);
            // Clarabel misses weakly active sides by up to ~1e-5 (see AGREE_TOL and
            // `regression_clarabel_inaccurate_with_weakly_active_bound`), for both of our
            // backends alike: the Riccati one must be as close to it as the dense one.
            if ic.status == SolveStatus::Solved {
                let dc = rel_diff(ric.solution(), cl.solution());
                let d_own = rel_diff(own.solution(), cl.solution());
                prop_assert!(
                    dc <= AGREE_TOL.max(d_own + AGREE_TOL),
                    "{} {:?}: vs clarabel {:e} (own vs clarabel {:e})", start, c, dc, d_own
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// The paper test
// ---------------------------------------------------------------------------------------

#[test]
fn paper_problem_both_backends_unique_optimum() {
    check_paper_variant(Variant::Paper);
}

#[test]
fn paper_problem_jacobian_linearization() {
    check_paper_variant(Variant::Jacobian);
}

#[test]
fn paper_problem_difference_order_2() {
    check_paper_variant(Variant::Order2);
}

#[test]
fn paper_problem_difference_order_3() {
    check_paper_variant(Variant::Order3);
}

#[test]
fn paper_problem_with_active_lateral_limit() {
    check_paper_variant(Variant::LateralLimit);
}

/// Runs ~200 random problems and the paper variants, prints the largest backend
/// disagreement (for the team to quote) and asserts the [`AGREE_TOL`] bound. Every problem
/// is run before asserting, so the printed maximum covers them all.
#[test]
fn backend_disagreement_report() {
    const PROBLEMS: usize = 200;
    let mut runner = TestRunner::new_with_rng(
        ProptestConfig::default(),
        proptest::test_runner::TestRng::from_seed(
            proptest::test_runner::RngAlgorithm::ChaCha,
            &[7; 32],
        ),
    );
    let strategy = qp_case();
    let mut worst_x = (0.0f64, String::new());
    let mut worst_j = 0.0f64;
    let mut worst_kkt = 0.0f64;
    let mut failures = Vec::new();
    for k in 0..PROBLEMS {
        let case = strategy.new_tree(&mut runner).unwrap().current();
        let pair = solve_both(&case.qp);
        let tag = format!(
            "random #{k}: n = {}, m = {}, cond = {:.1e}",
            case.qp.n(),
            case.qp.m(),
            case.cond
        );
        if let Err(e) = check_pair(&pair) {
            eprintln!("{tag}: {e}");
            failures.push(tag.clone());
        }
        if pair.own_status == SolveStatus::Solved && pair.cl_status == SolveStatus::Solved {
            if pair.x_disagreement() > worst_x.0 {
                worst_x = (pair.x_disagreement(), tag);
            }
            worst_j = worst_j.max(pair.obj_disagreement());
        }
        worst_kkt = worst_kkt.max(pair.own_kkt).max(pair.own_kkt_independent);
    }
    let mut paper_worst = 0.0f64;
    for v in VARIANTS {
        let r = check_paper_variant(v);
        eprintln!(
            "paper {v:?}: U* disagreement {:.2e}, J disagreement {:.2e}, cond(P) {:.2e}, \
             {} active sides",
            r.dx, r.dj, r.cond, r.active
        );
        paper_worst = paper_worst.max(r.dx);
        if r.dx > worst_x.0 {
            worst_x = (r.dx, format!("paper {v:?}"));
        }
        worst_j = worst_j.max(r.dj);
    }
    eprintln!(
        "backend disagreement over {PROBLEMS} random QPs + {} paper variants: \
         max |x_own - x_cl|_inf / (1 + |x_cl|_inf) = {:.2e} ({}); paper variants alone \
         {:.2e}; max objective {:.2e}; max own KKT residual {:.2e}; {} random problems \
         failed a check",
        VARIANTS.len(),
        worst_x.0,
        worst_x.1,
        paper_worst,
        worst_j,
        worst_kkt,
        failures.len()
    );
    assert!(failures.is_empty(), "failed: {failures:?}");
    assert!(worst_x.0 <= AGREE_TOL && worst_j <= AGREE_TOL);
}

// ---------------------------------------------------------------------------------------
// Minimal reproducers of failures found by the properties above, or by searches with
// their generators (smallest failing case kept). Each states what was expected and what
// happened; all pass since the fixes (our solver's vertex rule and dual cap, the Clarabel
// backend's polish and its retry without equilibration) and are kept as regression tests.
// The problems are data, `tests/data/qp_regressions.toml`; their exact outcomes come from
// an independent computation in exact rational arithmetic, `tests/data/qp_exact_optima.py`
// (Python standard library), written to `tests/data/qp_regression_optima.toml`.
// ---------------------------------------------------------------------------------------

/// The regression problems, by name (see the file's header).
const QP_REGRESSIONS: &str = include_str!("data/qp_regressions.toml");
/// Their exact outcomes, written by `tests/data/qp_exact_optima.py`.
const QP_REGRESSION_OPTIMA: &str = include_str!("data/qp_regression_optima.toml");

/// Growth factor of the forward-error bound [`exact_tol`]: the final point of our solver
/// is the closed-form solve on its final active set by Cholesky and Schur-complement
/// updates, backward stable with a backward error of a few `n eps` (Higham, *Accuracy and
/// Stability of Numerical Algorithms*, Thm. 10.4: `3 n eps` for Cholesky); 10 covers the
/// updates on top.
const EXACT_GROWTH: f64 = 10.0;

/// Bound on `|x - x*|_inf / (1 + |x*|_inf)` of our `Solved` point against the exact
/// optimum `x*`: backward error times the condition number of the reduced Hessian, which is
/// at most `cond(P)` (Cauchy interlacing).
fn exact_tol(qp: &DenseQp) -> f64 {
    let ev = qp.p.clone().symmetric_eigenvalues();
    let cond = ev.max() / ev.min();
    EXACT_GROWTH * qp.n() as f64 * cond * f64::EPSILON
}

/// One problem of `qp_regressions.toml`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct QpData {
    /// How it was found.
    found_by: String,
    /// Hessian, `n` rows of `n`.
    p: Vec<Vec<f64>>,
    q: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    /// Rows, `m` rows of `n`.
    a: Vec<Vec<f64>>,
    l: Vec<f64>,
    u: Vec<f64>,
}

/// The exact outcome of one problem (`qp_regression_optima.toml`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ExactOutcome {
    /// `"solved"` or `"infeasible"`.
    status: String,
    /// The optimum (nearest f64 of each exact entry); empty when infeasible.
    #[serde(default)]
    x: Vec<f64>,
    /// `1/2 x'Px + q'x` at the optimum.
    objective: Option<f64>,
    /// The certifying active set (for failure messages).
    #[serde(default)]
    active: Vec<String>,
}

/// The regression problem `name` as a `DenseQp`, with how it was found and its exact
/// outcome.
fn regression_case(name: &str) -> (DenseQp, String, ExactOutcome) {
    let mut problems: BTreeMap<String, QpData> =
        toml::from_str(QP_REGRESSIONS).expect("tests/data/qp_regressions.toml");
    let mut optima: BTreeMap<String, ExactOutcome> =
        toml::from_str(QP_REGRESSION_OPTIMA).expect("tests/data/qp_regression_optima.toml");
    let d = problems
        .remove(name)
        .unwrap_or_else(|| panic!("no [{name}] in qp_regressions.toml"));
    let exact = optima
        .remove(name)
        .unwrap_or_else(|| panic!("no [{name}] in qp_regression_optima.toml: rerun the script"));
    let (n, m) = (d.q.len(), d.l.len());
    assert!(
        d.p.len() == n && d.p.iter().all(|r| r.len() == n),
        "{name}: p is not {n}x{n}"
    );
    assert!(
        d.a.len() == m && d.a.iter().all(|r| r.len() == n),
        "{name}: a is not {m}x{n}"
    );
    assert!(
        d.lb.len() == n && d.ub.len() == n && d.u.len() == m,
        "{name}: side lengths"
    );
    let mut qp = DenseQp::zeros(n, m);
    qp.p = DMatrix::from_fn(n, n, |i, j| d.p[i][j]);
    qp.q.copy_from_slice(&d.q);
    qp.lb.copy_from_slice(&d.lb);
    qp.ub.copy_from_slice(&d.ub);
    qp.a = DMatrix::from_fn(m, n, |r, j| d.a[r][j]);
    qp.l.copy_from_slice(&d.l);
    qp.u.copy_from_slice(&d.u);
    (qp, d.found_by, exact)
}

/// An infeasible regression problem: the exact computation finds no feasible point,
/// Clarabel says `Infeasible`, and so must our solver.
fn check_infeasible(name: &str) {
    let (qp, found_by, exact) = regression_case(name);
    assert_eq!(exact.status, "infeasible", "{name}: exact reference");
    let cl = ClarabelSolver::new(qp.n(), qp.m()).solve(&qp, None);
    assert_eq!(cl.status, SolveStatus::Infeasible, "{name}: Clarabel");
    let own = GoldfarbIdnani::new(qp.n(), qp.m()).solve(&qp, None);
    assert_eq!(
        own.status,
        SolveStatus::Infeasible,
        "{name} (found by {found_by}): {own:?}"
    );
}

/// A solvable regression problem: both backends `Solved`; ours meets the KKT tolerance and
/// the exact optimum to [`exact_tol`], Clarabel the exact optimum to [`AGREE_TOL`].
fn check_solved(name: &str) {
    let (qp, found_by, exact) = regression_case(name);
    assert_eq!(exact.status, "solved", "{name}: exact reference");
    let tol = exact_tol(&qp);
    let pair = solve_both(&qp);
    assert_eq!(pair.own_status, SolveStatus::Solved, "{name} ({found_by})");
    assert!(pair.own_kkt <= KKT_TOL && pair.own_kkt_independent <= KKT_TOL);
    let own_err = rel_diff(&pair.own, &exact.x);
    assert!(
        own_err <= tol,
        "{name}: ours {own_err:e} from the exact optimum (active {:?}), bound {tol:e}",
        exact.active
    );
    let obj = exact.objective.expect("a solved case has an objective");
    let obj_err = (pair.own_obj - obj).abs() / (1.0 + obj.abs());
    assert!(
        obj_err <= tol,
        "{name}: objective {obj_err:e} off, bound {tol:e}"
    );
    assert_eq!(
        pair.cl_status,
        SolveStatus::Solved,
        "{name}: Clarabel: {:?}",
        pair.cl_status
    );
    let cl_err = rel_diff(&pair.cl, &exact.x);
    assert!(
        cl_err <= AGREE_TOL,
        "{name}: Clarabel {cl_err:e} from the exact optimum"
    );
}

/// Our solver must report `Infeasible`, not `NumericalError`, when the impossible side
/// arrives at a vertex (found by `infeasible_qps_are_reported_by_both`). Fixed by the
/// dual cap of commit 7bcddce; kept as a regression test.
///
/// `x0 >= -1`, `x2 <= 1`, `a1'x >= -0.61`, `a2'x >= 2.52` admit no point (Clarabel:
/// `Infeasible`). The solver adds a2, x0 >= -1, a1 (three sides: a vertex, q = n), then
/// tries x2 <= 1. With q = n every side is linearly dependent on the active set, so in
/// exact arithmetic `z = 0`; all `r_j < 0` here (the multipliers grow along the step), so
/// the method should stop with `Infeasible`. Before the fix the computed `z'n_p` passed
/// the dependence test (rounding), the full step was taken with a huge
/// `t2 = -s_p / z'n_p` (multipliers from ~1e4 to ~1e16) and `add_constraint` refused the
/// side because `q >= n`: `NumericalError` after 4 iterations.
#[test]
fn regression_own_solver_infeasible_at_a_vertex() {
    check_infeasible("own_solver_infeasible_at_a_vertex");
}

/// The same mechanism as `regression_own_solver_infeasible_at_a_vertex`, still failing
/// after commit 7bcddce: `NumericalError` after 8 iterations instead of `Infeasible`.
/// Found by `infeasible_qps_are_reported_by_both` (boxed form) and a search of 44000
/// boxed cases with n <= 13 (smallest failing case, sides greedily removed while it still
/// fails); after the fix the rate is ~0.1% of boxed cases at n <= 13 and ~0.5% at n = 30.
///
/// The active set reaches a vertex (q = n = 7: x0, x1, x6 >= -1, x3, x4 <= 1 and both
/// rows); the next side is dependent in exact arithmetic, but the step is taken anyway.
/// It inflates the *active* multipliers to ~1e15-1e16 (`u -= t r` with a huge `r`), while
/// the dual cap `1e10 (1 + |q|_inf + max P_ii) ~ 5e12` is tested only on the new side's
/// `u_plus = t`, which stays below it; then `add_constraint` refuses the side because
/// `q >= n`. A side added at `q == n` is always dependent, so treating that case as
/// dependent (`t2 = inf`), or capping every multiplier, would give `Infeasible`.
#[test]
fn regression_own_solver_infeasible_at_a_vertex_below_the_dual_cap() {
    check_infeasible("own_solver_infeasible_at_a_vertex_below_the_dual_cap");
}

/// Clarabel 0.11.1 cycles and ends at `MaxIterations` on a 4-variable problem with
/// `cond(P) ~ 9` whose unconstrained minimum is strictly feasible (found by a search over
/// 20000 small problems from the generator, n <= 8, m <= 4; none of 5000 full-size ones
/// stalled). With `equilibrate_enable = false` it solves in 7
/// iterations; the upstream report is oxfordcontrol/Clarabel.rs#217 (small QPs fail with
/// equilibration on). Our solver returns `x = -P^{-1} q` after 0 iterations.
#[test]
fn regression_clarabel_stalls_on_a_small_qp() {
    check_solved("clarabel_stalls_on_a_small_qp");
}

/// Clarabel reports `Solved` (its KKT residual ~1e-11) but its `x1` is 4.3e-6 away from
/// the optimum (2.2e-6 in the relative measure). Found by a search with the generator of
/// `random_qps_solve_and_backends_agree` restricted to n <= 10, m <= 6, cond(P) < 10; over
/// the full generator ~0.6% of problems (32 of 5000) exceed 1e-6, at every condition
/// number. The bound `x1 >= -0.9147` is active with a tiny multiplier (8.7e-5 against a
/// dual scale of ~23): an interior-point iterate stops with that slack at ~mu / y, so the
/// 1e-10 gap tolerance does not give 1e-6 in x. Our point has KKT residual 2e-16 (it is
/// the optimum); the problem is well-posed (cond(P) = 4.5, no rows).
#[test]
fn regression_clarabel_inaccurate_with_weakly_active_bound() {
    check_solved("clarabel_inaccurate_with_weakly_active_bound");
}

/// Clarabel reports `Solved` but its x is 4.1e-6 (relative) away from the optimum of a
/// 2-variable problem with `cond(P) = 9.8e5` (found by `random_qps_solve_and_backends_agree`
/// with `PROPTEST_CASES=3000 PROPTEST_RNG_SEED=11`, shrunk by proptest). Its residual
/// tolerance (1e-10, in the equilibrated space) times `cond(P)` is ~1e-4, so 1e-6 in x is
/// not implied. The bound is inactive: the optimum is `-P^{-1} q`, which exact rational
/// arithmetic (`tests/data/qp_exact_optima.py`) puts at `(-0.5797731925351687, 1.31e-11)`;
/// ours is within 9e-12 of it in the relative measure (below `cond * eps ~ 2e-10`);
/// Clarabel's point was `(-0.5797712854, 6.46e-6)` before its polish.
#[test]
fn regression_clarabel_inaccurate_when_ill_conditioned() {
    check_solved("clarabel_inaccurate_when_ill_conditioned");
}
