//! The trajectory optimization of Sec. III.A: reference in, nominal trajectory and
//! feedforward out.
//!
//! Equation numbers follow the paper's: eq. 1 the problem, eq. 2 the model, eq. 3 its LTV
//! form, eq. 4 the QP (Definition 2), eq. 5 the stacked prediction `tau = A_bar x + B_bar U`,
//! eq. 6 the input differences, eq. 7 their costs, eq. 8 the cost `J`, eqs. 9-11 the
//! feedback-feedforward scheme and the TVLQR.
//!
//! At instant `t` the reference window `tau_hat = [x_hat(t)', ..., x_hat(t+N)']'` is read from
//! the planner's trajectory on the optimizer grid, the LTV stages `A(t+k), B` of eq. 3 (or
//! the Jacobian stages) are evaluated at `x_hat(t+k)`, and the strictly convex QP
//!
//! ```text
//! U_ff* = argmin ||tau - tau_hat||^2_Q + ||U||^2_R0 + sum_{i=1..M} ||Delta^i U||^2_Ri
//!         s.t.  tau = A_bar x(t) + B_bar U,   u(t+k) in U,   x(t+k) in X  (k = 1..N)
//! ```
//!
//! is condensed ([`crate::qp::condense`]) and solved by a [`QpSolver`]. Its unique solution
//! (Proposition 1) gives the feedforward `U_ff*` and the nominal trajectory
//! `tau = A_bar x(t) + B_bar U_ff*`.
//!
//! With `solver = "riccati"` the condensing skips the Hessian `P = 2H`: the stages are
//! factorised instead ([`crate::qp::riccati`]) and the same active-set method runs on that
//! factorisation. `P` is then formed only on demand ([`TrajectoryOptimizer::form_hessian`],
//! which [`TrajectoryOptimizer::check_strict_convexity`] calls; read
//! [`TrajectoryOptimizer::qp`]`().p` only after it).
//!
//! # Memory
//! [`TrajectoryOptimizer::new`] allocates; [`TrajectoryOptimizer::solve`] allocates nothing
//! with our solvers (Clarabel allocates inside its own solve).

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::error::{ConvexityError, Error, SettingsError};
use crate::linearize::{
    Frame, FrenetModel, Linearization, jacobian_stage, paper_stage, path_paper_stage,
};
use crate::model::{
    Input, InputMatrix, KinematicModel, KinematicParams, NU, NX, State, StateMatrix, idx,
};
use crate::path::Path;
use crate::qp::condense::{CondenseSpec, Condenser, MixedRow, StateRow};
use crate::qp::gi::{GiSettings, GoldfarbIdnani};
use crate::qp::hessian::check_positive_definite;
use crate::qp::riccati::RiccatiHessian;
use crate::qp::{ActiveSet, DenseQp, QpSolver, SolveInfo, SolveStatus, SolverKind};
use crate::reference::Reference;

/// Largest optimizer horizon `N` \[steps\] (20 s at the paper's 0.1 s; the paper uses 50).
/// The QP has `n = 2N` variables, and a dual active-set solve whose optimum saturates most
/// inputs takes about one step per active bound at `O(n q)` each, `O(n^3)` in all,
/// whatever the factorisation: measured on a saturated case (fuzz finding 14), 461 steps
/// and 0.1 s per solve at 200, 973 steps and 1.2 s at 400 (the cap was 400).
pub const MAX_HORIZON: usize = 200;

/// Largest Euler step of an actuator lag, `lambda optimizer.dt` (eq. 3 discretises
/// `d/dt delta = lambda_1 (delta_in - delta)` as `delta + dt lambda_1 (delta_in - delta)`,
/// whose factor `1 - lambda dt` leaves the unit circle beyond 2: the predicted actuator
/// then diverges and the condensed QP overflows; fuzz finding 13 had `accel_lag = 6.3e6`).
pub const MAX_LAG_STEP: f64 = 2.0;

/// Largest `|delta_in|` bound \[rad\] (a road wheel turns less than 90 degrees).
pub const MAX_STEER_LIMIT: f64 = std::f64::consts::FRAC_PI_2;
/// Largest `|alpha_in|` bound [m/s^2] (10 g).
pub const MAX_ACCEL_LIMIT: f64 = 100.0;
/// Largest input-rate bound (rad/s or m/s^3).
pub const MAX_RATE_LIMIT: f64 = 1000.0;

/// Coefficients of a state row below this fraction of the rows' largest one count as zero:
/// a few ulps of the condensing's sums.
const ZERO_ROW_TOL: f64 = 1e-14;

/// Shortest and longest optimizer step `dt` \[s\].
pub const MIN_DT: f64 = 1e-3;
/// See [`MIN_DT`].
pub const MAX_DT: f64 = 10.0;

/// A polyhedral state constraint `g . x(t+k) <= h` for `k = 1..N`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateConstraint {
    /// `g` over `[s, y, theta, delta, v, alpha]` (units: 1/unit of each state).
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub g: [f64; NX],
    /// `h` (units of `g . x`).
    pub h: f64,
    /// Soft: `g . x(t+k) <= h + s_k` with slacks `s_k >= 0` costing `weight s_k +
    /// soft_quadratic s_k^2` (an exact L1 penalty: the soft solution is the hard one whenever
    /// the hard problem is feasible and `weight` exceeds the row's largest multiplier), so the
    /// optimization is never infeasible through this row. Default false (or
    /// `optimizer.soft_constraints`).
    #[serde(default)]
    pub soft: bool,
    /// The L1 weight of this row's slacks (units of J per unit of `g . x`). Default
    /// `optimizer.soft_weight`.
    #[serde(default)]
    pub weight: Option<f64>,
}

/// Settings of the trajectory optimization (`[optimizer]` in a scenario file). Defaults
/// are the paper's (Sec. IV.A) but for the lateral state weight and the acceleration's
/// difference weight (see each field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerSettings {
    /// Sampling interval `dt` of the reference and of eq. 3 \[s\]. Default 0.1.
    pub dt: f64,
    /// Horizon `N` in steps. Default 50 (5 s).
    pub horizon: usize,
    /// Blend coefficient `beta` of eq. 3, in [0, 1]. Default 0.5.
    pub beta: f64,
    /// `"paper"` (eq. 3) or `"jacobian"`. Default `"paper"`.
    pub linearization: Linearization,
    /// Coordinates of the prediction model: `"path"` (along the reference's own path, where
    /// eq. 3 holds at any heading; [`crate::path`]) or `"world"` (the paper's inertial frame,
    /// valid for small headings only). Default `"path"`: measured across the shipped and
    /// standard manoeuvres it tracks 2-100 times closer (docs/scenario.md); the paper's
    /// setting is `"world"`.
    pub frame: Frame,
    /// `diag Q` over `s, y, theta, delta, v, alpha`. Default `[10, 50, 10, 0, 10, 0]`: the
    /// paper's `[10, 10, 10, 0, 10, 0]` but for the lateral weight, which keeps the nominal
    /// on the reference in lane changes and curves (measured: 2-3 mm closer on the shipped
    /// manoeuvres, docs/robustness.md, section 7).
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub state_weight: [f64; NX],
    /// `diag R0` over `delta_in, alpha_in`. Default `[0.1, 0.1]`.
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub input_weight: [f64; NU],
    /// `diag R_1 .. diag R_M`; `M` is the number of rows (may be empty). Default `[[1, 10]]`:
    /// the paper's `[[1, 1]]` but for the acceleration, whose steps the acceleration lag
    /// turns into jerk (measured: the slow-lead lane change's peak jerk falls from 12.3 to
    /// 5.4 m/s^3, docs/robustness.md, section 7).
    #[serde(default, deserialize_with = "crate::serde_len::rows")]
    pub difference_weights: Vec<[f64; NU]>,
    /// Bounds on `delta_in` \[rad\]. Default `[-0.1, 0.1]`.
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub steer_input_limits: [f64; 2],
    /// Bounds on `alpha_in` [m/s^2]. Default `[-4.0, 2.5]`.
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub accel_input_limits: [f64; 2],
    /// Optional bounds on the rate of `delta_in`, `(u(t+k) - u(t+k-1)) / dt` [rad/s].
    #[serde(default, deserialize_with = "crate::serde_len::option_array")]
    pub steer_rate_limits: Option<[f64; 2]>,
    /// Optional bounds on the rate of `alpha_in` [m/s^3].
    #[serde(default, deserialize_with = "crate::serde_len::option_array")]
    pub accel_rate_limits: Option<[f64; 2]>,
    /// Polyhedral state constraints. Default none.
    pub state_constraints: Vec<StateConstraint>,
    /// Make every state constraint soft (see [`StateConstraint::soft`]). Default false.
    pub soft_constraints: bool,
    /// Default L1 weight of a soft row's slacks. Default 1e4 (far above the multipliers of
    /// the paper's weights, which are of order 10-100).
    pub soft_weight: f64,
    /// Quadratic weight of the slacks, keeping the QP strictly convex. Default 1.0.
    pub soft_quadratic: f64,
    /// QP backend, `"own"`, `"clarabel"` or `"riccati"` (our active-set method on the
    /// Riccati factorisation of the stages, `P` not formed). Default `"riccati"`.
    pub solver: SolverKind,
}

impl Default for OptimizerSettings {
    fn default() -> Self {
        Self {
            dt: 0.1,
            horizon: 50,
            beta: 0.5,
            linearization: Linearization::Paper,
            frame: Frame::Path,
            state_weight: [10.0, 50.0, 10.0, 0.0, 10.0, 0.0],
            input_weight: [0.1, 0.1],
            difference_weights: vec![[1.0, 10.0]],
            steer_input_limits: [-0.1, 0.1],
            accel_input_limits: [-4.0, 2.5],
            steer_rate_limits: None,
            accel_rate_limits: None,
            state_constraints: Vec::new(),
            soft_constraints: false,
            soft_weight: 1e4,
            soft_quadratic: 1.0,
            solver: SolverKind::Riccati,
        }
    }
}

fn interval(field: &str, v: [f64; 2], must_contain_zero: bool) -> Result<(), SettingsError> {
    if !(v[0].is_finite() && v[1].is_finite() && v[0] < v[1]) {
        return Err(SettingsError::new(
            field,
            format!("must be [lower, upper] with finite lower < upper, got {v:?}"),
        ));
    }
    if must_contain_zero && !(v[0] <= 0.0 && v[1] >= 0.0) {
        return Err(SettingsError::new(
            field,
            format!("must contain 0 (holding the input must be allowed), got {v:?}"),
        ));
    }
    Ok(())
}

impl OptimizerSettings {
    /// Checks every field; the error names it as `optimizer.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::error::positive("optimizer.dt", self.dt)?;
        if !self.solver.available() {
            return Err(SettingsError::new(
                "optimizer.solver",
                format!(
                    "\"{}\" is not in this build (enable the cargo feature `clarabel` of mptrack)",
                    self.solver.as_str()
                ),
            ));
        }
        crate::error::in_range("optimizer.dt", self.dt, MIN_DT, MAX_DT)?;
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return Err(SettingsError::new(
                "optimizer.horizon",
                format!("must be in 1..={MAX_HORIZON}, got {}", self.horizon),
            ));
        }
        if !(0.0..=1.0).contains(&self.beta) {
            return Err(SettingsError::new(
                "optimizer.beta",
                format!("must be in [0, 1], got {}", self.beta),
            ));
        }
        for (i, w) in self.state_weight.iter().enumerate() {
            crate::error::non_negative(format!("optimizer.state_weight[{i}]"), *w)?;
        }
        for (i, w) in self.input_weight.iter().enumerate() {
            crate::error::non_negative(format!("optimizer.input_weight[{i}]"), *w)?;
        }
        for (r, row) in self.difference_weights.iter().enumerate() {
            for (i, w) in row.iter().enumerate() {
                crate::error::non_negative(format!("optimizer.difference_weights[{r}][{i}]"), *w)?;
            }
        }
        interval(
            "optimizer.steer_input_limits",
            self.steer_input_limits,
            false,
        )?;
        interval(
            "optimizer.accel_input_limits",
            self.accel_input_limits,
            false,
        )?;
        if let Some(r) = self.steer_rate_limits {
            interval("optimizer.steer_rate_limits", r, true)?;
        }
        if let Some(r) = self.accel_rate_limits {
            interval("optimizer.accel_rate_limits", r, true)?;
        }
        // Physical magnitudes: beyond these the limits are not limits, and their spans
        // overflow the plots' axes.
        for (field, v, cap) in [
            (
                "optimizer.steer_input_limits",
                self.steer_input_limits,
                MAX_STEER_LIMIT,
            ),
            (
                "optimizer.accel_input_limits",
                self.accel_input_limits,
                MAX_ACCEL_LIMIT,
            ),
            (
                "optimizer.steer_rate_limits",
                self.steer_rate_limits.unwrap_or([0.0; 2]),
                MAX_RATE_LIMIT,
            ),
            (
                "optimizer.accel_rate_limits",
                self.accel_rate_limits.unwrap_or([0.0; 2]),
                MAX_RATE_LIMIT,
            ),
        ] {
            for (j, x) in v.iter().enumerate() {
                crate::error::in_range(format!("{field}[{j}]"), *x, -cap, cap)?;
            }
        }
        for (i, c) in self.state_constraints.iter().enumerate() {
            if let Some(j) = c.g.iter().position(|v| !v.is_finite()) {
                return Err(SettingsError::new(
                    format!("optimizer.state_constraints[{i}].g[{j}]"),
                    format!("must be finite, got {}", c.g[j]),
                ));
            }
            if !c.h.is_finite() {
                return Err(SettingsError::new(
                    format!("optimizer.state_constraints[{i}].h"),
                    format!("must be finite, got {}", c.h),
                ));
            }
            if c.g.iter().all(|v| *v == 0.0) {
                return Err(SettingsError::new(
                    format!("optimizer.state_constraints[{i}].g"),
                    "must not be all zeros",
                ));
            }
            if let Some(w) = c.weight {
                crate::error::positive(format!("optimizer.state_constraints[{i}].weight"), w)?;
            }
        }
        crate::error::positive("optimizer.soft_weight", self.soft_weight)?;
        crate::error::positive("optimizer.soft_quadratic", self.soft_quadratic)?;
        Ok(())
    }

    /// The soft rows: `(index into state_constraints, L1 weight)`.
    pub(crate) fn soft_rows(&self) -> Vec<(usize, f64)> {
        self.state_constraints
            .iter()
            .enumerate()
            .filter(|(_, c)| c.soft || self.soft_constraints)
            .map(|(i, c)| (i, c.weight.unwrap_or(self.soft_weight)))
            .collect()
    }

    /// Horizon length in time, `N dt` \[s\].
    pub fn horizon_time(&self) -> f64 {
        self.horizon as f64 * self.dt
    }

    /// The difference order `M`.
    pub fn order(&self) -> usize {
        self.difference_weights.len()
    }
}

/// One reference seen in the optimizer's working frame (`optimizer.frame`), for callers that
/// pose an optimization in world coordinates: the reference converted into the frame, and
/// states converted both ways. In the world frame every conversion is the identity; in the
/// path frame it is the Frenet map of the reference's own path ([`crate::path`]).
///
/// # Memory
/// [`WorkingFrame::new`] allocates (the path and the converted reference); the state
/// conversions do not.
#[derive(Debug, Clone)]
pub struct WorkingFrame {
    path: Option<Path>,
    reference: Reference,
}

impl WorkingFrame {
    /// The world reference `world` in `frame`. Errors if it defines no path (path frame).
    pub fn new(frame: Frame, world: &Reference) -> Result<Self, Error> {
        match frame {
            Frame::World => Ok(Self {
                path: None,
                reference: world.clone(),
            }),
            Frame::Path => {
                let path = Path::from_reference(world)?;
                let reference = path.frenet_reference(world)?;
                Ok(Self {
                    path: Some(path),
                    reference,
                })
            }
        }
    }

    /// The reference in the working frame (what [`TrajectoryOptimizer::solve`] takes).
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// A world state in the working frame, projected onto the nearest point of the path.
    pub fn to_local(&self, x: &State) -> State {
        match &self.path {
            None => *x,
            Some(p) => {
                let mut hint = p.project_nearest([x[idx::S], x[idx::Y]]).segment;
                p.to_frenet(x, &mut hint)
            }
        }
    }

    /// A working-frame state in world coordinates.
    pub fn to_world(&self, x: &State) -> State {
        match &self.path {
            None => *x,
            Some(p) => p.to_world(x),
        }
    }

    /// The reference in the working frame and, in the path frame, its path.
    pub fn into_parts(self) -> (Reference, Option<Path>) {
        (self.reference, self.path)
    }
}

/// The steering-rate rows of the plan: `|lambda_1 (delta_in(t+k) - delta(t+k))| <= r`,
/// `k = 0..N-1`, with `r = vehicle.max_steer_rate` (none when it is `inf`).
///
/// Under a zero-order hold of `delta_in` the lag `delta' = lambda_1 (delta_in - delta)` moves
/// fastest at the start of each step and then slows, so the row bounds the rate over the whole
/// step; in eq. 3's Euler step it is exactly `(delta(t+k+1) - delta(t+k)) / dt`.
fn steer_rate_rows(params: &KinematicParams) -> Vec<MixedRow<NX, NU>> {
    let r = params.max_steer_rate;
    if !r.is_finite() {
        return Vec::new();
    }
    let lambda = params.steer_lag;
    let mut g = SVector::<f64, NX>::zeros();
    g[idx::DELTA] = -lambda;
    let mut e = SVector::<f64, NU>::zeros();
    e[idx::DELTA_IN] = lambda;
    vec![MixedRow {
        g,
        e,
        lo: -r,
        hi: r,
    }]
}

/// The QP with slacks on the soft state rows (see [`StateConstraint::soft`]):
/// `[U; S]`, `S = [s_r(1..N)]` per soft row `r`, `min 1/2 [U;S]' diag(P, 2 rho I) [U;S] +
/// q'U + w'S` subject to the hard QP's rows with `- s` added to the soft ones, `S >= 0`.
/// A QP backend: any [`QpSolver`] on the dense QP, or ours on the Riccati factorisation
/// of the stages (which the optimizer factorises before each solve).
enum Backend {
    Dense(Box<dyn QpSolver>),
    Riccati(Box<GoldfarbIdnani<RiccatiHessian<NX, NU>>>),
}

impl Backend {
    /// `kind` for `n` variables (`NU N` and `tail` slacks of Hessian `tail_diag`) and `m`
    /// rows.
    fn new(
        kind: SolverKind,
        spec: &CondenseSpec<NX, NU>,
        tail: usize,
        tail_diag: f64,
        m: usize,
    ) -> Self {
        match kind {
            SolverKind::Riccati => {
                let h = RiccatiHessian::with_tail(spec, tail, tail_diag);
                Backend::Riccati(Box::new(GoldfarbIdnani::with_hessian(
                    h,
                    m,
                    GiSettings::default(),
                )))
            }
            _ => Backend::Dense(kind.build(spec.n() + tail, m)),
        }
    }

    fn get(&self) -> &dyn QpSolver {
        match self {
            Backend::Dense(s) => s.as_ref(),
            Backend::Riccati(s) => s.as_ref(),
        }
    }

    fn get_mut(&mut self) -> &mut dyn QpSolver {
        match self {
            Backend::Dense(s) => s.as_mut(),
            Backend::Riccati(s) => s.as_mut(),
        }
    }

    fn riccati_mut(&mut self) -> Option<&mut RiccatiHessian<NX, NU>> {
        match self {
            Backend::Dense(_) => None,
            Backend::Riccati(s) => Some(s.hessian_mut()),
        }
    }
}

struct SoftLayer {
    /// The augmented problem, `n + S` variables.
    qp: DenseQp,
    solver: Backend,
    /// `(row of the hard QP, its slack's index in [U; S])`.
    rows: Vec<(usize, usize)>,
}

/// The trajectory optimizer and its workspace.
pub struct TrajectoryOptimizer {
    settings: OptimizerSettings,
    model: KinematicModel,
    condenser: Condenser<NX, NU>,
    qp: DenseQp,
    solver: Backend,
    /// Whether `qp.p` holds the Hessian of the last build (always, except with `riccati`
    /// before [`TrajectoryOptimizer::form_hessian`]).
    hessian_formed: bool,
    /// `1/2 U'P U + q'U` of the last solve with `riccati` (from the structured product),
    /// and the scratch `P [U; S]` for it, n + S.
    riccati_objective: f64,
    px: Vec<f64>,
    /// The slack layer when some state rows are soft.
    soft: Option<SoftLayer>,
    /// Stage matrices `A(t+k)`, `B(t+k)`, affine terms `c(t+k)`, `k = 0..N-1`.
    a: Vec<StateMatrix>,
    b: Vec<InputMatrix>,
    c: Vec<State>,
    /// `tau_hat`, reference window, N+1.
    tau_hat: Vec<State>,
    /// Nominal trajectory `tau`, N+1.
    nominal: Vec<State>,
    /// Feedforward `U_ff*`, N.
    feedforward: Vec<Input>,
    /// Warm start: the last active set, and the time of the solve it came from.
    warm: ActiveSet,
    warm_shifted: ActiveSet,
    last_t: Option<f64>,
    last_info: SolveInfo,
}

impl std::fmt::Debug for TrajectoryOptimizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrajectoryOptimizer")
            .field("settings", &self.settings)
            .field("solver", &self.solver.get().name())
            .finish_non_exhaustive()
    }
}

/// `Ok` if the Euler step of each first-order lag of eq. 3 over `optimizer.dt` is stable:
/// `lambda * dt <= MAX_LAG_STEP`; else an error naming the lag.
pub(crate) fn check_lag_steps(
    settings: &OptimizerSettings,
    params: &KinematicParams,
) -> Result<(), SettingsError> {
    for (field, lambda) in [
        ("vehicle.steer_lag", params.steer_lag),
        ("vehicle.accel_lag", params.accel_lag),
    ] {
        if lambda * settings.dt > MAX_LAG_STEP {
            return Err(SettingsError::new(
                field,
                format!(
                    "times optimizer.dt = {} s must be at most {MAX_LAG_STEP} (the Euler \
                     step of the lag in eq. 3 diverges beyond it), got {lambda}",
                    settings.dt
                ),
            ));
        }
    }
    Ok(())
}

impl TrajectoryOptimizer {
    /// Validates the settings and allocates the workspace.
    pub fn new(settings: OptimizerSettings, params: KinematicParams) -> Result<Self, Error> {
        settings.validate()?;
        params.validate()?;
        check_lag_steps(&settings, &params)?;
        let nn = settings.horizon;
        let dt = settings.dt;
        let du = if settings.steer_rate_limits.is_some() || settings.accel_rate_limits.is_some() {
            let big = f64::INFINITY;
            let s = settings.steer_rate_limits.unwrap_or([-big, big]);
            let a = settings.accel_rate_limits.unwrap_or([-big, big]);
            Some((
                SVector::from([s[0] * dt, a[0] * dt]),
                SVector::from([s[1] * dt, a[1] * dt]),
            ))
        } else {
            None
        };
        let spec = CondenseSpec {
            horizon: nn,
            q: SVector::from(settings.state_weight),
            r0: SVector::from(settings.input_weight),
            r_diff: settings
                .difference_weights
                .iter()
                .map(|r| SVector::from(*r))
                .collect(),
            u_min: SVector::from([
                settings.steer_input_limits[0],
                settings.accel_input_limits[0],
            ]),
            u_max: SVector::from([
                settings.steer_input_limits[1],
                settings.accel_input_limits[1],
            ]),
            du,
            state_rows: settings
                .state_constraints
                .iter()
                .map(|c| StateRow {
                    g: SVector::from(c.g),
                    h: c.h,
                })
                .collect(),
            mixed_rows: steer_rate_rows(&params),
        };
        let riccati = settings.solver == SolverKind::Riccati;
        let mut condenser = Condenser::new(spec);
        condenser.set_form_hessian(!riccati);
        let qp = condenser.new_qp();
        let soft_count = settings.soft_rows().len() * nn;
        // With soft rows only the slack layer is solved: the hard backend stays unfactored.
        let solver = Backend::new(settings.solver, condenser.spec(), 0, 1.0, qp.m());
        let soft = {
            let soft_rows = settings.soft_rows();
            if soft_rows.is_empty() {
                None
            } else {
                // State rows come after the rate rows (one per variable, when present),
                // `nn` per constraint.
                let rate = if condenser.spec().du.is_some() {
                    qp.n()
                } else {
                    0
                };
                let n = qp.n();
                let total = n + soft_rows.len() * nn;
                let mut aug = DenseQp::zeros(total, qp.m());
                let mut rows = Vec::with_capacity(soft_rows.len() * nn);
                for (j, (ci, w)) in soft_rows.iter().enumerate() {
                    for k in 0..nn {
                        let slack = n + j * nn + k;
                        rows.push((rate + ci * nn + k, slack));
                        aug.p[(slack, slack)] = 2.0 * settings.soft_quadratic;
                        aug.q[slack] = *w;
                        aug.lb[slack] = 0.0;
                    }
                }
                let solver = Backend::new(
                    settings.solver,
                    condenser.spec(),
                    soft_count,
                    2.0 * settings.soft_quadratic,
                    qp.m(),
                );
                Some(SoftLayer {
                    qp: aug,
                    solver,
                    rows,
                })
            }
        };
        Ok(Self {
            model: KinematicModel::new(params),
            a: vec![StateMatrix::zeros(); nn],
            b: vec![InputMatrix::zeros(); nn],
            c: vec![State::zeros(); nn],
            tau_hat: vec![State::zeros(); nn + 1],
            nominal: vec![State::zeros(); nn + 1],
            feedforward: vec![Input::zeros(); nn],
            // Full size from the start, so that the first solve does not grow it.
            warm: ActiveSet {
                bounds: vec![0; qp.n()],
                rows: vec![0; qp.m()],
            },
            warm_shifted: ActiveSet {
                bounds: vec![0; qp.n()],
                rows: vec![0; qp.m()],
            },
            last_t: None,
            last_info: SolveInfo::default(),
            hessian_formed: !riccati,
            riccati_objective: 0.0,
            px: vec![0.0; qp.n() + soft_count],
            settings,
            condenser,
            qp,
            solver,
            soft,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &OptimizerSettings {
        &self.settings
    }

    /// The prediction model's parameters.
    pub fn params(&self) -> &KinematicParams {
        &self.model.params
    }

    /// Name of the QP backend.
    pub fn solver_name(&self) -> &'static str {
        self.solver.get().name()
    }

    /// Forgets the warm start.
    pub fn reset_warm_start(&mut self) {
        self.last_t = None;
    }

    /// Builds the QP at time `t` from `reference`, initial state `x0 = x(t)` and previous
    /// inputs `u_prev = [u(t-1), u(t-2), ...]` (missing ones count as zero), without
    /// solving it.
    pub fn build(
        &mut self,
        reference: &Reference,
        t: f64,
        x0: &State,
        u_prev: &[Input],
    ) -> Result<(), Error> {
        if !x0.iter().all(|v| v.is_finite()) {
            return Err(Error::reference(format!(
                "initial state is not finite: {x0:?}"
            )));
        }
        let dt = self.settings.dt;
        let frame = self.settings.frame;
        if reference.is_path_frame() != (frame == Frame::Path) {
            return Err(Error::reference(format!(
                "optimizer.frame = \"{}\" but the reference is in {} coordinates \
                 (path::Path::frenet_reference converts a world reference)",
                frame.as_str(),
                if reference.is_path_frame() {
                    "path"
                } else {
                    "world"
                }
            )));
        }
        reference.window_into(t, dt, &mut self.tau_hat)?;
        let p = self.model.params;
        for k in 0..self.settings.horizon {
            let xr = &self.tau_hat[k];
            let (kappa, dkappa) = reference.curvature(t + dt * k as f64).unwrap_or((0.0, 0.0));
            let ur = Input::new(xr[idx::DELTA], xr[idx::ALPHA]);
            let st = match (frame, self.settings.linearization) {
                (Frame::World, Linearization::Paper) => paper_stage(&p, self.settings.beta, dt, xr),
                (Frame::World, Linearization::Jacobian) => jacobian_stage(&self.model, dt, xr, &ur),
                (Frame::Path, Linearization::Paper) => {
                    path_paper_stage(&p, self.settings.beta, dt, xr, kappa)
                }
                (Frame::Path, Linearization::Jacobian) => {
                    let m = FrenetModel {
                        params: p,
                        kappa,
                        dkappa,
                        sigma_0: xr[idx::S],
                    };
                    jacobian_stage(&m, dt, xr, &ur)
                }
            };
            self.a[k] = st.a;
            self.b[k] = st.b;
            self.c[k] = st.c;
        }
        self.condenser.condense(
            &self.a,
            &self.b,
            &self.c,
            x0,
            &self.tau_hat,
            u_prev,
            &mut self.qp,
        );
        self.hessian_formed = self.condenser.forms_hessian();
        // `riccati`: factorise the stages for the backend that will solve (a failure is
        // reported by its solve as `NumericalError`, like a failed dense Cholesky).
        let backend = match self.soft.as_mut() {
            Some(soft) => &mut soft.solver,
            None => &mut self.solver,
        };
        if let Some(h) = backend.riccati_mut() {
            let _ = h.factor(&self.a, &self.b);
        }
        self.nominal[0] = *x0;
        Ok(())
    }

    /// Builds and solves the QP at time `t` (see [`TrajectoryOptimizer::build`]). A solve
    /// that is not `Solved` is reported in the status; the nominal and feedforward are then
    /// those of the returned (non-optimal) point and should not be used.
    ///
    /// `Err` only for bad input: a reference that does not cover `[t, t + N dt]` or a
    /// non-finite state.
    pub fn solve(
        &mut self,
        reference: &Reference,
        t: f64,
        x0: &State,
        u_prev: &[Input],
    ) -> Result<SolveInfo, Error> {
        self.build(reference, t, x0, u_prev)?;
        // Warm start from the previous active set, shifted by the elapsed stages.
        let warm = match self.last_t {
            Some(t_last) if self.last_info.status == SolveStatus::Solved => {
                let shift = ((t - t_last) / self.settings.dt).round();
                if shift >= 0.0 && (t - t_last - shift * self.settings.dt).abs() < 1e-6 {
                    self.shift_warm(shift as usize);
                    Some(&self.warm_shifted)
                } else {
                    None
                }
            }
            _ => None,
        };
        if let Some(soft) = self.soft.as_mut() {
            // The hard QP, plus the slacks (cold: the slack layer has no warm start).
            let n = self.qp.n();
            if self.hessian_formed {
                soft.qp.p.view_mut((0, 0), (n, n)).copy_from(&self.qp.p);
            }
            soft.qp.q.rows_mut(0, n).copy_from(&self.qp.q);
            soft.qp.lb.rows_mut(0, n).copy_from(&self.qp.lb);
            soft.qp.ub.rows_mut(0, n).copy_from(&self.qp.ub);
            soft.qp
                .a
                .view_mut((0, 0), (self.qp.m(), n))
                .copy_from(&self.qp.a);
            soft.qp.l.copy_from(&self.qp.l);
            soft.qp.u.copy_from(&self.qp.u);
            for &(row, slack) in &soft.rows {
                soft.qp.a[(row, slack)] = -1.0;
            }
            let info = soft.solver.get_mut().solve(&soft.qp, None);
            self.last_info = info;
            if let Backend::Riccati(s) = &mut soft.solver {
                self.riccati_objective = riccati_objective(s, &self.qp, &mut self.px);
            }
            let x = &soft.solver.get().x()[..n];
            for k in 0..self.settings.horizon {
                self.feedforward[k] = Input::new(x[NU * k], x[NU * k + 1]);
            }
            Condenser::<NX, NU>::simulate(&self.a, &self.b, &self.c, x0, x, &mut self.nominal);
            self.last_t = None;
            return Ok(info);
        }
        // A state row on which no input acts (the stage right after x(t), before the lags
        // let any input reach the pose) is a constant: if that constant breaks the row, the
        // QP is infeasible whatever the solver's tolerances make of a zero row.
        if self.inconsistent_constant_row().is_some() {
            let info = SolveInfo {
                status: SolveStatus::Infeasible,
                ..Default::default()
            };
            self.last_info = info;
            self.last_t = None;
            return Ok(info);
        }
        let info = self.solver.get_mut().solve(&self.qp, warm);
        self.last_info = info;
        if let Backend::Riccati(s) = &mut self.solver {
            self.riccati_objective = riccati_objective(s, &self.qp, &mut self.px);
        }
        let x = self.solver.get().x();
        for k in 0..self.settings.horizon {
            self.feedforward[k] = Input::new(x[NU * k], x[NU * k + 1]);
        }
        Condenser::<NX, NU>::simulate(&self.a, &self.b, &self.c, x0, x, &mut self.nominal);
        if info.status == SolveStatus::Solved {
            self.solver.get().active_set(&mut self.warm);
            self.last_t = Some(t);
        } else {
            self.last_t = None;
        }
        Ok(info)
    }

    /// The first state row of the built QP whose coefficients all vanish (relative to the
    /// largest coefficient of the state rows) and whose sides exclude 0: a constant
    /// constraint that no input can satisfy. Allocates nothing.
    fn inconsistent_constant_row(&self) -> Option<usize> {
        let rows = self.condenser.spec().state_rows.len() * self.settings.horizon;
        if rows == 0 {
            return None;
        }
        let (m, n) = (self.qp.m(), self.qp.n());
        let first = m - rows;
        let scale = (first..m)
            .flat_map(|r| (0..n).map(move |j| (r, j)))
            .map(|(r, j)| self.qp.a[(r, j)].abs())
            .fold(0.0f64, f64::max)
            .max(1.0);
        (first..m).find(|&r| {
            let zero = (0..n).all(|j| self.qp.a[(r, j)].abs() <= ZERO_ROW_TOL * scale);
            let tol = ZERO_ROW_TOL * scale;
            zero && (self.qp.l[r] > tol || self.qp.u[r] < -tol)
        })
    }

    /// The largest slack of the last solve, i.e. the largest violation of a soft state
    /// row (units of `g . x`); 0 without soft rows.
    pub fn soft_violation(&self) -> f64 {
        match &self.soft {
            None => 0.0,
            Some(s) => {
                let x = s.solver.get().x();
                s.rows.iter().map(|&(_, j)| x[j]).fold(0.0, f64::max)
            }
        }
    }

    fn shift_warm(&mut self, stages: usize) {
        let n = self.qp.n();
        let s = NU * stages;
        let nn = self.settings.horizon;
        for i in 0..n {
            self.warm_shifted.bounds[i] = if i + s < n {
                self.warm.bounds[i + s]
            } else {
                0
            };
        }
        // Rate rows shift like the bounds; state rows shift by `stages` within each block.
        let mut off = 0;
        if self.condenser.spec().du.is_some() {
            for i in 0..n {
                self.warm_shifted.rows[i] = if i + s < n { self.warm.rows[i + s] } else { 0 };
            }
            off = n;
        }
        let spec = self.condenser.spec();
        for blk in 0..spec.state_rows.len() + spec.mixed_rows.len() {
            let base = off + blk * nn;
            for k in 0..nn {
                self.warm_shifted.rows[base + k] = if k + stages < nn {
                    self.warm.rows[base + k + stages]
                } else {
                    0
                };
            }
        }
    }

    /// Forms the dense Hessian `P` of the last build in [`TrajectoryOptimizer::qp`] if the
    /// backend did not (`riccati`: `O(N^2)`, allocates nothing); a no-op otherwise.
    pub fn form_hessian(&mut self) {
        if !self.hessian_formed {
            self.condenser
                .hessian_into(&self.a, &self.b, &mut self.qp.p);
            self.hessian_formed = true;
        }
    }

    /// Whether [`TrajectoryOptimizer::qp`]`().p` is the Hessian of the last build (see
    /// [`TrajectoryOptimizer::form_hessian`]).
    pub fn hessian_formed(&self) -> bool {
        self.hessian_formed
    }

    /// Checks that the Hessian of the last built QP is positive definite (strict
    /// convexity, Proposition 1), on the dense `P` (formed first with `riccati`). The
    /// error names the weights to change.
    pub fn check_strict_convexity(&mut self) -> Result<(), Error> {
        self.form_hessian();
        check_positive_definite(&self.qp.p).map_err(|e| {
            let nu = e.pivot % NU;
            let k = e.pivot / NU;
            let message = format!(
                "the Hessian H = R0 + sum E^i'R_iE^i + B'QB is not positive definite: pivot of \
                 {} at stage {} is {:.3e}. The weights optimizer.input_weight = {:?}, \
                 optimizer.difference_weights = {:?} and optimizer.state_weight = {:?} leave \
                 that input unpenalised; make optimizer.input_weight[{}] positive or add \
                 difference_weights",
                crate::model::idx::INPUT_NAMES[nu],
                k,
                e.value,
                self.settings.input_weight,
                self.settings.difference_weights,
                self.settings.state_weight,
                nu
            );
            Error::NotStrictlyConvex(ConvexityError {
                field: format!("optimizer.input_weight[{nu}]"),
                input: crate::model::idx::INPUT_NAMES[nu],
                stage: k,
                pivot: e.value,
                message,
            })
        })
    }

    /// The QP of the last build (`P = 2H`, `q = 2F`). With `solver = "riccati"`, `p` is the
    /// Hessian only after [`TrajectoryOptimizer::form_hessian`] (see
    /// [`TrajectoryOptimizer::hessian_formed`]); the other fields always are the QP's.
    pub fn qp(&self) -> &DenseQp {
        &self.qp
    }

    /// The primal solution `U` of the last solve, stage-major.
    pub fn solution(&self) -> &[f64] {
        match &self.soft {
            Some(s) => &s.solver.get().x()[..self.qp.n()],
            None => self.solver.get().x(),
        }
    }

    /// The cost `J` of eq. 8 at the last solution (`U'HU + 2F'U + Y`).
    pub fn objective(&self) -> f64 {
        let qp_objective = if self.hessian_formed {
            self.qp.objective(self.solution())
        } else {
            self.riccati_objective
        };
        qp_objective + self.condenser.constant()
    }

    /// The reference window `tau_hat` of the last build, N+1 states.
    pub fn reference_window(&self) -> &[State] {
        &self.tau_hat
    }

    /// The nominal trajectory `tau` of the last solve, N+1 states.
    pub fn nominal(&self) -> &[State] {
        &self.nominal
    }

    /// The feedforward `U_ff*` of the last solve, N inputs.
    pub fn feedforward(&self) -> &[Input] {
        &self.feedforward
    }

    /// The report of the last solve.
    pub fn last_info(&self) -> &SolveInfo {
        &self.last_info
    }

    /// Multipliers of the last solve (bounds, rows).
    pub fn multipliers(&self) -> (&[f64], &[f64]) {
        match &self.soft {
            // The bounds of `[U; S]` (slack bounds last) and the rows.
            Some(s) => (s.solver.get().y_bounds(), s.solver.get().y_rows()),
            None => (self.solver.get().y_bounds(), self.solver.get().y_rows()),
        }
    }

    /// LTV stages of the last build.
    pub fn stages(&self) -> (&[StateMatrix], &[InputMatrix], &[State]) {
        (&self.a, &self.b, &self.c)
    }
}

/// `1/2 U'P U + q'U` of the hard QP `qp` at the solution `U` (the first n entries) of the
/// Riccati backend `s`, with its structured product into `px` (n + S). Allocates nothing.
fn riccati_objective(
    s: &mut GoldfarbIdnani<RiccatiHessian<NX, NU>>,
    qp: &DenseQp,
    px: &mut [f64],
) -> f64 {
    let (x, h) = s.solution_and_hessian_mut();
    h.mul(x, px);
    (0..qp.n()).map(|i| x[i] * (0.5 * px[i] + qp.q[i])).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::Segment;

    /// Steps in the steering of the planner's reference: a plan that follows them needs a
    /// steering rate far above `RATE`.
    fn steps() -> Reference {
        let segments: Vec<Segment> = [(20.0, 0.0), (20.0, 0.06), (20.0, -0.06), (20.0, 0.0)]
            .iter()
            .map(|&(speed, steer)| Segment {
                duration: 2.0,
                speed,
                steer,
            })
            .collect();
        Reference::from_segments([0.0, 0.0, 0.0], &segments, 0.1, 2.8).unwrap()
    }

    /// The told rate \[rad/s\].
    const RATE: f64 = 0.1;

    /// The plan's steering rate over each step, `(delta(k+1) - delta(k)) / dt`: eq. 3's
    /// Euler step of the lag is `lambda_1 (delta_in(k) - delta(k))`, the row's quantity.
    fn max_plan_rate(params: KinematicParams) -> f64 {
        let settings = OptimizerSettings {
            frame: Frame::World,
            ..OptimizerSettings::default()
        };
        let dt = settings.dt;
        let mut opt = TrajectoryOptimizer::new(settings, params).unwrap();
        let r = steps();
        let info = opt.solve(&r, 0.5, &r.sample(0.5), &[]).unwrap();
        assert_eq!(info.status, SolveStatus::Solved);
        let nom = opt.nominal();
        let u = opt.feedforward();
        for k in 0..u.len() {
            // The row's quantity equals the nominal's difference quotient (eq. 3's lag row).
            let row = params.steer_lag * (u[k][idx::DELTA_IN] - nom[k][idx::DELTA]);
            let diff = (nom[k + 1][idx::DELTA] - nom[k][idx::DELTA]) / dt;
            assert!((row - diff).abs() < 1e-12, "k = {k}: {row} vs {diff}");
        }
        nom.windows(2)
            .map(|w| ((w[1][idx::DELTA] - w[0][idx::DELTA]) / dt).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_plan_keeps_the_told_steering_rate() {
        let free = max_plan_rate(KinematicParams::default());
        assert!(
            free > 2.0 * RATE,
            "the reference must need the rate: {free}"
        );
        let told = max_plan_rate(KinematicParams {
            max_steer_rate: RATE,
            ..KinematicParams::default()
        });
        // The active-set solution meets its rows to the solver's feasibility tolerance.
        assert!(told <= RATE * (1.0 + 1e-9), "planned rate {told}");
        assert!(told >= RATE * (1.0 - 1e-6), "the rows bind: {told}");
    }

    #[test]
    fn a_bad_steering_rate_names_the_field() {
        for r in [0.0, -1.0, f64::NAN, 11.0, f64::NEG_INFINITY] {
            let p = KinematicParams {
                max_steer_rate: r,
                ..KinematicParams::default()
            };
            let e = TrajectoryOptimizer::new(OptimizerSettings::default(), p).unwrap_err();
            assert!(e.to_string().contains("vehicle.max_steer_rate"), "{r}: {e}");
        }
    }
}
