//! Time-varying LQR with integral action: the feedback of the feedback-feedforward scheme
//! (Sec. III.B).
//!
//! The nominal trajectory `x_hat(k)` and the feedforward `u_ff(k)` of the trajectory
//! optimization are given on the feedback grid `t_0 + k dt`, `k = 0..N`. With the tracking
//! error `x~ = x - x_hat` and the integrator state `v~`, the error model is (eqs. 8-9)
//!
//! ```text
//! z(k+1) = Az(k) z(k) + Bz u_fb(k),          z = [x~; v~]   (12 states)
//!
//!         | A_fb(k)  0 |         | B |
//! Az(k) = |            |    Bz = |   |
//!         | C        I |         | 0 |
//!
//! A_fb(k) = I + dt df/dx (x_hat(k), u_ff(k))     Jacobian of the Euler-discretized eq. 2
//! B       = [0 0 0 l1 dt 0 0; 0 0 0 0 0 l2 dt]'   eq. 3 at the feedback dt
//! C       = diag(c_1, ..., c_6),  c_i in {0, 1}   (LqrSettings::integrate)
//! ```
//!
//! so the integrator is `v~(k+1) = v~(k) + C x~(k)`: a sum over feedback steps, in units of
//! the state (not of state × seconds). The TVLQR problem (eq. 10) is
//!
//! ```text
//! min_{U_fb} sum_{k=0}^{N-1} ( ||z(k)||^2_Qbar + ||u_fb(k)||^2_Rbar ) + ||z(N)||^2_Pbar
//! ```
//!
//! with `Qbar` in S+ (12), `Rbar` in S++ (2), `Pbar` in S+ (12). Its solution is the
//! backward Riccati recursion
//!
//! ```text
//! P_N     = Pbar
//! K_k     = (Rbar + Bz' P_{k+1} Bz)^{-1} Bz' P_{k+1} Az(k)
//! P_k     = Qbar + Az(k)' P_{k+1} (Az(k) - Bz K_k)
//! u_fb(k) = -K_k z(k)
//! ```
//!
//! `P_k` is symmetrized after every step.
//!
//! # Structure
//!
//! A dense step costs about 5000 multiply-adds. We work on the 6×6 blocks
//! `P = [P11 P12; P12' P22]` and use that `C` is diagonal, that `A_fb` has about 13
//! nonzeros of 36 and `B` two of 12. With `T = P11 A`, `V = P12' A` (`A = A_fb(k)`):
//!
//! ```text
//! Az' P Az = | A'T + V'C + C V + C P22 C    V' + C P22 |
//!            | (sym.)                        P22        |
//! G  = Bz' P Az = [G1 G2] = [B'(T + P12 C), B' P12]     (2×12)
//! S  = Rbar + Bz' P Bz = Rbar + B' P11 B                (2×2)
//! K  = S^{-1} G,    P_k = Qbar + Az' P Az - G' K
//! ```
//!
//! (`Az' P Bz K = G' S^{-1} G`, so the last line is the recursion above). `T`, `A'T` and
//! `V` run over the nonzeros of `A` only; all other terms are masked copies and the rank-2
//! correction `G' K`.
//!
//! # Signs and grid
//!
//! * `x~ = x_est - x_hat` (estimate minus nominal), `u = u_ff + u_fb`, `u_fb = -K z`.
//! * Gain `K_k` belongs to time `t_0 + k dt`, where `t_0` is the time of `x_nom[0]` passed
//!   to [`Tvlqr::update`]. `A_fb(k)` is evaluated at `(x_nom[k], u_ff[k])`; `x_nom[N]`, if
//!   given, is not used (the terminal cost is `Pbar`).
//! * `v~(k)` enters `u_fb(k)`; afterwards `v~(k+1) = v~(k) + C x~(k)`
//!   ([`Tvlqr::next_integral`]).
//!
//! # Memory
//!
//! [`Tvlqr::new`] allocates everything (two buffers of `N` gains: the current one and the
//! one being computed, so that a failed update keeps the previous gains);
//! [`Tvlqr::update`] and [`Tvlqr::feedback`] allocate nothing.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::error::SettingsError;
use crate::linearize::{jacobian_stage, paper_b};
use crate::model::{
    Input, InputMatrix, KinematicModel, KinematicParams, NU, NX, State, StateMatrix, positive,
};

/// Number of augmented states, `dim(z) = 2 dim(x)`.
pub const NZ: usize = 2 * NX;

/// Largest accepted horizon \[steps\] (2000 s at the paper's 0.02 s); bounds the memory of
/// [`Tvlqr::new`].
pub const MAX_HORIZON: usize = 100_000;

/// Augmented error state `z = [x~; v~]`, 12.
pub type AugState = SVector<f64, NZ>;
/// Augmented state matrix `Az`, 12×12.
pub type AugMatrix = SMatrix<f64, NZ, NZ>;
/// Augmented input matrix `Bz`, 12×2.
pub type AugInputMatrix = SMatrix<f64, NZ, NU>;
/// Feedback gain `K_k`, 2×12 (`u_fb = -K_k z`).
pub type Gain = SMatrix<f64, NU, NZ>;

/// 2×6 blocks of `G` and `K`.
type Half = SMatrix<f64, NU, NX>;

/// Settings of the TVLQR feedback (`[feedback]` in a scenario file). Defaults are the
/// paper's (Sec. IV.B).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LqrSettings {
    /// Feedback sampling interval `dt` \[s\]; also the `dt` of `A_fb` and `B`. Default 0.02.
    pub dt: f64,
    /// Horizon `N` \[steps\]. Default `None`: the optimizer's horizon in time (the paper's
    /// 5 s, i.e. 250 steps); see [`LqrSettings::horizon_steps`].
    pub horizon: Option<usize>,
    /// `diag Qbar` over the tracking error `x~ = [s, y, theta, delta, v, alpha]`
    /// (units 1/m², 1/m², 1/rad², 1/rad², s²/m², s⁴/m²). Default `[10, 5, 10, 1, 10, 1e-4]`.
    pub error_weight: [f64; NX],
    /// `diag Qbar` over the integrator state `v~` (units: 1/(unit of the state)², per
    /// feedback step). Default `[1e-4, 0, 0, 0, 0, 0]`.
    ///
    /// The paper prints eleven diagonal entries, `diag(10, 5, 10, 1, 10, 1e-4, 1e-4, 0, 0,
    /// 0, 0)`, for the twelve states of `z`; we read the missing one as a trailing zero, so
    /// only the integral of the longitudinal error `s` is weighted.
    pub integral_weight: [f64; NX],
    /// `diag Rbar` over `u_fb = [delta_in, alpha_in]` (units 1/rad², s⁴/m²); must be
    /// strictly positive. Default `[1, 5]`.
    pub input_weight: [f64; NU],
    /// `diag Pbar`, the terminal weight over `z`. Default `None`: `Pbar = Qbar`. Positive
    /// semidefinite suffices for a well-posed recursion because `Rbar` is positive
    /// definite; the paper asks `Pbar` in S++, which this field offers: when given, every
    /// entry must be finite and strictly positive.
    pub terminal_weight: Option<[f64; NZ]>,
    /// Which error components are integrated, `C = diag(integrate)`. Default all `true`
    /// (`C = I`, as in the paper). An integrator that is off stays at zero.
    pub integrate: [bool; NX],
}

impl Default for LqrSettings {
    fn default() -> Self {
        Self {
            dt: 0.02,
            horizon: None,
            error_weight: [10.0, 5.0, 10.0, 1.0, 10.0, 1e-4],
            integral_weight: [1e-4, 0.0, 0.0, 0.0, 0.0, 0.0],
            input_weight: [1.0, 5.0],
            terminal_weight: None,
            integrate: [true; NX],
        }
    }
}

fn nonneg(field: String, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(SettingsError::new(
            field,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}

fn strictly_positive(field: String, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SettingsError::new(
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

fn horizon_in_range(steps: usize) -> Result<(), SettingsError> {
    if (1..=MAX_HORIZON).contains(&steps) {
        Ok(())
    } else {
        Err(SettingsError::new(
            "feedback.horizon",
            format!("must be in 1..={MAX_HORIZON} steps, got {steps}"),
        ))
    }
}

impl LqrSettings {
    /// Checks every field; the error names it as `feedback.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("feedback.dt", self.dt)?;
        if let Some(n) = self.horizon {
            horizon_in_range(n)?;
        }
        for (i, w) in self.error_weight.iter().enumerate() {
            nonneg(format!("feedback.error_weight[{i}]"), *w)?;
        }
        for (i, w) in self.integral_weight.iter().enumerate() {
            nonneg(format!("feedback.integral_weight[{i}]"), *w)?;
        }
        for (i, w) in self.input_weight.iter().enumerate() {
            strictly_positive(format!("feedback.input_weight[{i}]"), *w)?;
        }
        if let Some(p) = &self.terminal_weight {
            for (i, w) in p.iter().enumerate() {
                strictly_positive(format!("feedback.terminal_weight[{i}]"), *w)?;
            }
        }
        Ok(())
    }

    /// The horizon `N` \[steps\]: `horizon` if set, otherwise the optimizer's horizon
    /// `optimizer_horizon_time` \[s\] on the feedback grid, `round(T / dt)`, clamped to
    /// `1..=MAX_HORIZON` (5 s at 0.02 s gives 250).
    pub fn horizon_steps(&self, optimizer_horizon_time: f64) -> usize {
        match self.horizon {
            Some(n) => n,
            // `as` saturates (NaN gives 0), the clamp does the rest.
            None => ((optimizer_horizon_time / self.dt).round() as usize).clamp(1, MAX_HORIZON),
        }
    }

    /// `diag Qbar` as a 12-vector `[error_weight, integral_weight]`.
    pub fn q_bar_diagonal(&self) -> AugState {
        let mut q = AugState::zeros();
        for i in 0..NX {
            q[i] = self.error_weight[i];
            q[NX + i] = self.integral_weight[i];
        }
        q
    }

    /// `diag Pbar`: `terminal_weight`, or `diag Qbar` when it is `None`.
    pub fn p_bar_diagonal(&self) -> AugState {
        match &self.terminal_weight {
            Some(p) => AugState::from_column_slice(p),
            None => self.q_bar_diagonal(),
        }
    }
}

/// The augmented pair `(Az, Bz)` of eq. 9 for one stage: `Az = [a_fb 0; C I]`,
/// `Bz = [b; 0]`, `C = diag(c_mask)`.
pub fn augmented(
    a_fb: &StateMatrix,
    b: &InputMatrix,
    c_mask: &[bool; NX],
) -> (AugMatrix, AugInputMatrix) {
    let mut az = AugMatrix::zeros();
    az.fixed_view_mut::<NX, NX>(0, 0).copy_from(a_fb);
    for (i, on) in c_mask.iter().enumerate() {
        if *on {
            az[(NX + i, i)] = 1.0;
        }
        az[(NX + i, NX + i)] = 1.0;
    }
    let mut bz = AugInputMatrix::zeros();
    bz.fixed_view_mut::<NX, NU>(0, 0).copy_from(b);
    (az, bz)
}

/// Outcome of [`Tvlqr::update`]. Every outcome but `Updated` keeps the previous gains.
#[must_use]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LqrStatus {
    /// All `N` gains were recomputed.
    Updated,
    /// `x_nom` or `u_ff` holds fewer than `needed = N` samples.
    ShortInput {
        /// The horizon `N`.
        needed: usize,
        /// `x_nom.len()`.
        x_nom: usize,
        /// `u_ff.len()`.
        u_ff: usize,
    },
    /// A non-finite number appeared at stage `stage`: in `x_nom[stage]` or `u_ff[stage]`,
    /// or in the recursion (overflow; `stage = 0` also flags a non-finite `P_0`).
    NonFinite {
        /// The stage `k`.
        stage: usize,
    },
}

impl LqrStatus {
    /// `true` for [`LqrStatus::Updated`].
    pub fn is_updated(&self) -> bool {
        matches!(self, LqrStatus::Updated)
    }
}

/// The nonzeros of a 6×6 stage matrix in column-major order.
#[derive(Debug, Clone, Copy)]
struct Nonzeros {
    /// Number of entries in use.
    len: usize,
    /// Row indices.
    row: [usize; NX * NX],
    /// Column indices.
    col: [usize; NX * NX],
    /// Values.
    val: [f64; NX * NX],
}

impl Nonzeros {
    fn empty() -> Self {
        Self {
            len: 0,
            row: [0; NX * NX],
            col: [0; NX * NX],
            val: [0.0; NX * NX],
        }
    }

    /// Overwrites the list with the nonzeros of `m` (6×C, C <= 6; exact zeros skipped).
    fn set_from<const C: usize>(&mut self, m: &SMatrix<f64, NX, C>) {
        self.len = 0;
        for c in 0..C {
            for r in 0..NX {
                let v = m[(r, c)];
                if v != 0.0 {
                    self.row[self.len] = r;
                    self.col[self.len] = c;
                    self.val[self.len] = v;
                    self.len += 1;
                }
            }
        }
    }
}

/// `out = m A` over the nonzeros of `A`.
fn mul_sparse_into(out: &mut StateMatrix, m: &StateMatrix, a: &Nonzeros) {
    out.fill(0.0);
    for l in 0..a.len {
        let (r, c, v) = (a.row[l], a.col[l], a.val[l]);
        for i in 0..NX {
            out[(i, c)] += m[(i, r)] * v;
        }
    }
}

/// `out = m' A` over the nonzeros of `A`.
fn tr_mul_sparse_into(out: &mut StateMatrix, m: &StateMatrix, a: &Nonzeros) {
    out.fill(0.0);
    for l in 0..a.len {
        let (r, c, v) = (a.row[l], a.col[l], a.val[l]);
        for i in 0..NX {
            out[(i, c)] += m[(r, i)] * v;
        }
    }
}

/// `out = B' m` (2×6) over the nonzeros of `B`.
fn bt_mul_into(out: &mut Half, b: &Nonzeros, m: &StateMatrix) {
    out.fill(0.0);
    for l in 0..b.len {
        let (r, u, v) = (b.row[l], b.col[l], b.val[l]);
        for j in 0..NX {
            out[(u, j)] += v * m[(r, j)];
        }
    }
}

/// `m <- (m + m') / 2`.
fn symmetrize(m: &mut StateMatrix) {
    for j in 0..NX {
        for i in 0..j {
            let s = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = s;
            m[(j, i)] = s;
        }
    }
}

/// Work storage of the backward pass (all fixed-size, on the struct).
#[derive(Debug, Clone)]
struct Workspace {
    /// `P11`, `P12`, `P22`: blocks of the cost-to-go Hessian `P_{k+1}` (then `P_k`), 6×6.
    p11: StateMatrix,
    p12: StateMatrix,
    p22: StateMatrix,
    /// `T = P11 A`, then `W1 = T + P12 C` (the top-left block of `P Az`), 6×6.
    t: StateMatrix,
    /// `A' P11 A`, then the top-left block of `Az' P Az`, 6×6.
    x11: StateMatrix,
    /// `V = P12' A`, 6×6.
    v: StateMatrix,
    /// The top-right block of `Az' P Az`, `V' + C P22`, 6×6.
    x12: StateMatrix,
    /// `G1 = B' W1`, `G2 = B' P12`, 2×6 each.
    g1: Half,
    g2: Half,
    /// Nonzeros of `A_fb(k)`.
    a_nz: Nonzeros,
}

impl Workspace {
    fn new() -> Self {
        Self {
            p11: StateMatrix::zeros(),
            p12: StateMatrix::zeros(),
            p22: StateMatrix::zeros(),
            t: StateMatrix::zeros(),
            x11: StateMatrix::zeros(),
            v: StateMatrix::zeros(),
            x12: StateMatrix::zeros(),
            g1: Half::zeros(),
            g2: Half::zeros(),
            a_nz: Nonzeros::empty(),
        }
    }
}

/// The TVLQR with integral action and its workspace (module doc).
#[derive(Clone)]
pub struct Tvlqr {
    settings: LqrSettings,
    model: KinematicModel,
    /// `B` of eq. 3 at the feedback `dt`, 6×2.
    b: InputMatrix,
    /// Nonzeros of `B`.
    b_nz: Nonzeros,
    /// `diag C` as 0/1.
    c: State,
    /// `diag Qbar` over `x~` and over `v~`.
    q_x: State,
    q_v: State,
    /// `diag Rbar`.
    r: Input,
    /// `diag Pbar`.
    p_bar: AugState,
    /// `K_k`, `k = 0..N-1`, of the last successful update (zeros before it).
    gains: Vec<Gain>,
    /// The gains being computed by an update.
    gains_work: Vec<Gain>,
    /// `P_0` of the last successful update, 12×12.
    p0: AugMatrix,
    has_gains: bool,
    ws: Workspace,
}

impl std::fmt::Debug for Tvlqr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tvlqr")
            .field("settings", &self.settings)
            .field("horizon", &self.gains.len())
            .field("has_gains", &self.has_gains)
            .finish_non_exhaustive()
    }
}

impl Tvlqr {
    /// Validates the settings and the vehicle parameters and allocates the gains for a
    /// horizon of `horizon_steps = N` feedback steps (normally
    /// `settings.horizon_steps(optimizer_horizon_time)`). Errors name the field
    /// (`feedback.<field>`, `vehicle.<field>`; a bad `horizon_steps` is `feedback.horizon`).
    pub fn new(
        settings: &LqrSettings,
        params: KinematicParams,
        horizon_steps: usize,
    ) -> Result<Self, SettingsError> {
        settings.validate()?;
        params.validate()?;
        horizon_in_range(horizon_steps)?;
        let b = paper_b(&params, settings.dt);
        let mut b_nz = Nonzeros::empty();
        b_nz.set_from(&b);
        let q = settings.q_bar_diagonal();
        Ok(Self {
            settings: settings.clone(),
            model: KinematicModel::new(params),
            b,
            b_nz,
            c: State::from_fn(|i, _| if settings.integrate[i] { 1.0 } else { 0.0 }),
            q_x: q.fixed_rows::<NX>(0).into_owned(),
            q_v: q.fixed_rows::<NX>(NX).into_owned(),
            r: Input::from_column_slice(&settings.input_weight),
            p_bar: settings.p_bar_diagonal(),
            gains: vec![Gain::zeros(); horizon_steps],
            gains_work: vec![Gain::zeros(); horizon_steps],
            p0: AugMatrix::zeros(),
            has_gains: false,
            ws: Workspace::new(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &LqrSettings {
        &self.settings
    }

    /// The horizon `N` \[steps\].
    pub fn horizon(&self) -> usize {
        self.gains.len()
    }

    /// The feedback step `dt` \[s\].
    pub fn dt(&self) -> f64 {
        self.settings.dt
    }

    /// `B` of eq. 3 at the feedback `dt`, 6×2.
    pub fn b(&self) -> &InputMatrix {
        &self.b
    }

    /// `true` once an update has succeeded (before that all gains are zero).
    pub fn has_gains(&self) -> bool {
        self.has_gains
    }

    /// Recomputes all gains from the nominal `x_nom[k]` and feedforward `u_ff[k]`,
    /// `k = 0..N-1`, on the feedback grid (`x_nom[0]` at the time the gains start; longer
    /// slices are allowed, extra samples are ignored).
    ///
    /// Never panics. On [`LqrStatus::ShortInput`] or [`LqrStatus::NonFinite`] the previous
    /// gains (and `P_0`) are kept.
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn update(&mut self, x_nom: &[State], u_ff: &[Input]) -> LqrStatus {
        let n = self.gains.len();
        if x_nom.len() < n || u_ff.len() < n {
            return LqrStatus::ShortInput {
                needed: n,
                x_nom: x_nom.len(),
                u_ff: u_ff.len(),
            };
        }
        for k in 0..n {
            let finite =
                x_nom[k].iter().all(|v| v.is_finite()) && u_ff[k].iter().all(|v| v.is_finite());
            if !finite {
                return LqrStatus::NonFinite { stage: k };
            }
        }
        let ws = &mut self.ws;
        ws.p11 = StateMatrix::from_diagonal(&self.p_bar.fixed_rows::<NX>(0));
        ws.p12.fill(0.0);
        ws.p22 = StateMatrix::from_diagonal(&self.p_bar.fixed_rows::<NX>(NX));
        for k in (0..n).rev() {
            let stage = jacobian_stage(&self.model, self.settings.dt, &x_nom[k], &u_ff[k]);
            ws.a_nz.set_from(&stage.a);
            let gain = &mut self.gains_work[k];
            if !riccati_step(ws, &self.b_nz, &self.c, &self.q_x, &self.q_v, &self.r, gain) {
                return LqrStatus::NonFinite { stage: k };
            }
        }
        let ws = &self.ws;
        let mut p_entries = ws.p11.iter().chain(ws.p12.iter()).chain(ws.p22.iter());
        if !p_entries.all(|v| v.is_finite()) {
            return LqrStatus::NonFinite { stage: 0 };
        }
        self.p0.fixed_view_mut::<NX, NX>(0, 0).copy_from(&ws.p11);
        self.p0.fixed_view_mut::<NX, NX>(0, NX).copy_from(&ws.p12);
        self.p0
            .fixed_view_mut::<NX, NX>(NX, 0)
            .copy_from(&ws.p12.transpose());
        self.p0.fixed_view_mut::<NX, NX>(NX, NX).copy_from(&ws.p22);
        std::mem::swap(&mut self.gains, &mut self.gains_work);
        self.has_gains = true;
        LqrStatus::Updated
    }

    /// `K_k`, 2×12; `k` is clamped to the last gain `N - 1`.
    pub fn gain(&self, k: usize) -> &Gain {
        // `new` guarantees N >= 1.
        &self.gains[k.min(self.gains.len() - 1)]
    }

    /// All gains `K_0 .. K_{N-1}`.
    pub fn gains(&self) -> &[Gain] {
        &self.gains
    }

    /// `P_0`, the cost-to-go Hessian at the first stage of the last successful update,
    /// 12×12 (zeros before it).
    pub fn cost_to_go(&self) -> &AugMatrix {
        &self.p0
    }

    /// `u_fb(k) = -K_k [x~; v~]` with `x~ = x_est - x_hat(k)` and the integrator state
    /// `v~(k)`; `k` is clamped as in [`Tvlqr::gain`]. Allocates nothing.
    pub fn feedback(&self, k: usize, x_err: &State, v_int: &State) -> Input {
        let g = self.gain(k);
        -(g.fixed_view::<NU, NX>(0, 0) * x_err + g.fixed_view::<NU, NX>(0, NX) * v_int)
    }

    /// The integrator update `v~(k+1) = v~(k) + C x~(k)`.
    pub fn next_integral(&self, v_int: &State, x_err: &State) -> State {
        v_int + self.c.component_mul(x_err)
    }
}

/// One step of the structured recursion (module doc): reads `P_{k+1}` from `ws`, writes
/// `K_k` into `gain` and `P_k` into `ws`. Returns `false` (with `ws` and `gain`
/// unspecified) if `S` is not positive definite or `K_k` is not finite.
fn riccati_step(
    ws: &mut Workspace,
    b_nz: &Nonzeros,
    c: &State,
    q_x: &State,
    q_v: &State,
    r: &Input,
    gain: &mut Gain,
) -> bool {
    let a = &ws.a_nz;
    // T = P11 A; A' P11 A = T' A; V = P12' A.
    mul_sparse_into(&mut ws.t, &ws.p11, a);
    tr_mul_sparse_into(&mut ws.x11, &ws.t, a);
    tr_mul_sparse_into(&mut ws.v, &ws.p12, a);
    for j in 0..NX {
        for i in 0..NX {
            let (ci, cj) = (c[i], c[j]);
            ws.x11[(i, j)] += ws.v[(j, i)] * cj + ci * ws.v[(i, j)] + ci * cj * ws.p22[(i, j)];
            ws.x12[(i, j)] = ws.v[(j, i)] + ci * ws.p22[(i, j)];
            // W1 = T + P12 C, in place of T.
            ws.t[(i, j)] += ws.p12[(i, j)] * cj;
        }
    }
    bt_mul_into(&mut ws.g1, b_nz, &ws.t);
    bt_mul_into(&mut ws.g2, b_nz, &ws.p12);
    // S = Rbar + B' P11 B.
    let mut s = SMatrix::<f64, NU, NU>::from_diagonal(r);
    for l in 0..b_nz.len {
        for m in 0..b_nz.len {
            s[(b_nz.col[l], b_nz.col[m])] +=
                b_nz.val[l] * b_nz.val[m] * ws.p11[(b_nz.row[l], b_nz.row[m])];
        }
    }
    let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
    if !(det.is_finite() && det > 0.0 && s[(0, 0)] > 0.0) {
        return false;
    }
    let s_inv = SMatrix::<f64, NU, NU>::new(s[(1, 1)], -s[(0, 1)], -s[(1, 0)], s[(0, 0)]) / det;
    let k1: Half = s_inv * ws.g1;
    let k2: Half = s_inv * ws.g2;
    if !(k1.iter().all(|v| v.is_finite()) && k2.iter().all(|v| v.is_finite())) {
        return false;
    }
    gain.fixed_view_mut::<NU, NX>(0, 0).copy_from(&k1);
    gain.fixed_view_mut::<NU, NX>(0, NX).copy_from(&k2);
    // P_k = Qbar + Az' P Az - G' K, block by block, overwriting P_{k+1}.
    for j in 0..NX {
        for i in 0..NX {
            let (g1i, g2i) = (ws.g1.column(i), ws.g2.column(i));
            let (k1j, k2j) = (k1.column(j), k2.column(j));
            let d = if i == j { 1.0 } else { 0.0 };
            ws.p11[(i, j)] = d * q_x[i] + ws.x11[(i, j)] - g1i.dot(&k1j);
            ws.p12[(i, j)] = ws.x12[(i, j)] - g1i.dot(&k2j);
            ws.p22[(i, j)] += d * q_v[i] - g2i.dot(&k2j);
        }
    }
    symmetrize(&mut ws.p11);
    symmetrize(&mut ws.p22);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::idx;
    use nalgebra::DMatrix;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Speed of the straight-road nominal [m/s].
    const V0: f64 = 20.0;

    fn straight(n: usize, dt: f64) -> (Vec<State>, Vec<Input>) {
        let x = (0..=n)
            .map(|k| State::new(V0 * dt * k as f64, 0.0, 0.0, 0.0, V0, 0.0))
            .collect();
        (x, vec![Input::zeros(); n])
    }

    /// `A_fb` on a straight road (theta = delta = alpha = 0) at speed `v`, written out by
    /// hand from eq. 2: only d(s')/dv, d(y')/dtheta, d(theta')/ddelta and the lags remain.
    fn straight_a(p: &KinematicParams, dt: f64, v: f64) -> DMatrix<f64> {
        let mut a = DMatrix::identity(NX, NX);
        a[(idx::S, idx::V)] = dt;
        a[(idx::Y, idx::THETA)] = v * dt;
        a[(idx::THETA, idx::DELTA)] = v * dt / p.wheelbase;
        a[(idx::DELTA, idx::DELTA)] = 1.0 - p.steer_lag * dt;
        a[(idx::V, idx::ALPHA)] = dt;
        a[(idx::ALPHA, idx::ALPHA)] = 1.0 - p.accel_lag * dt;
        a
    }

    fn dense_b(p: &KinematicParams, dt: f64) -> DMatrix<f64> {
        let mut b = DMatrix::zeros(NX, NU);
        b[(idx::DELTA, idx::DELTA_IN)] = p.steer_lag * dt;
        b[(idx::ALPHA, idx::ALPHA_IN)] = p.accel_lag * dt;
        b
    }

    /// The augmented system restricted to `x~` and the integrators that are on (the others
    /// have identity dynamics, are never fed and stay at zero): `(Az, Bz, Qbar, active)`
    /// where `active` lists the indices of the kept states in `z`.
    fn reduced_system(
        s: &LqrSettings,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
    ) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, Vec<usize>) {
        let mut active: Vec<usize> = (0..NX).collect();
        active.extend((0..NX).filter(|i| s.integrate[*i]).map(|i| NX + i));
        let n = active.len();
        let mut az = DMatrix::zeros(n, n);
        az.view_mut((0, 0), (NX, NX)).copy_from(a);
        for (row, zi) in active.iter().enumerate().skip(NX) {
            az[(row, zi - NX)] = 1.0;
            az[(row, row)] = 1.0;
        }
        let mut bz = DMatrix::zeros(n, NU);
        bz.view_mut((0, 0), (NX, NU)).copy_from(b);
        let q_all: Vec<f64> = s
            .error_weight
            .iter()
            .chain(&s.integral_weight)
            .copied()
            .collect();
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            n,
            active.iter().map(|i| q_all[*i]),
        ));
        (az, bz, q, active)
    }

    /// The structured doubling algorithm (SDA) for the DARE
    /// `X = A'XA - A'XB (R + B'XB)^{-1} B'XA + Q`, in plain dense arithmetic:
    /// `A+ = A W^{-1} A`, `G+ = G + A W^{-1} G A'`, `H+ = H + A' H W^{-1} A`,
    /// `W = I + G H`, from `A, G = B R^{-1} B', H = Q`; `H -> X`. Returns `X` and the
    /// number of doublings.
    fn sda_dare(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        q: &DMatrix<f64>,
        r: &DMatrix<f64>,
    ) -> (DMatrix<f64>, usize) {
        let n = a.nrows();
        let id = DMatrix::<f64>::identity(n, n);
        let mut ak = a.clone();
        let mut gk = b * r.clone().try_inverse().unwrap() * b.transpose();
        let mut hk = q.clone();
        for it in 1..=SDA_MAX_DOUBLINGS {
            let w = (&id + &gk * &hk).lu();
            let w_a = w.solve(&ak).unwrap();
            let w_g = w.solve(&gk).unwrap();
            let h_next = &hk + ak.transpose() * &hk * &w_a;
            let g_next = &gk + &ak * &w_g * ak.transpose();
            let a_next = &ak * &w_a;
            let change = (&h_next - &hk).amax() / h_next.amax();
            (ak, gk, hk) = (a_next, g_next, h_next);
            if change < SDA_STOP {
                return (hk, it);
            }
        }
        panic!("SDA did not converge in {SDA_MAX_DOUBLINGS} doublings");
    }

    fn dare_gain(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        r: &DMatrix<f64>,
        x: &DMatrix<f64>,
    ) -> DMatrix<f64> {
        (r + b.transpose() * x * b)
            .lu()
            .solve(&(b.transpose() * x * a))
            .unwrap()
    }

    fn spectral_radius(m: &DMatrix<f64>) -> f64 {
        m.complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max)
    }

    /// Columns `active` of a 2×12 gain, as a dense 2×n matrix.
    fn select(k: &Gain, active: &[usize]) -> DMatrix<f64> {
        DMatrix::from_fn(NU, active.len(), |i, j| k[(i, active[j])])
    }

    /// The DARE test on the straight road for `settings`: returns the relative gain error
    /// of `K_0` after `n` steps, the largest gain entry on the inactive states, the
    /// closed-loop spectral radius `rho` of the DARE gain and the number of doublings.
    fn dare_comparison(settings: &LqrSettings, n: usize) -> (f64, f64, f64, usize) {
        let p = KinematicParams::default();
        let dt = settings.dt;
        let (a, b) = (straight_a(&p, dt, V0), dense_b(&p, dt));
        let (az, bz, q, active) = reduced_system(settings, &a, &b);
        let r = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(
            &settings.input_weight,
        ));
        let (x, doublings) = sda_dare(&az, &bz, &q, &r);
        let residual = &q + az.transpose() * &x * (&az - &bz * dare_gain(&az, &bz, &r, &x)) - &x;
        assert!(
            residual.amax() < DARE_RESIDUAL_TOL * x.amax(),
            "SDA residual {}",
            residual.amax()
        );
        let k_dare = dare_gain(&az, &bz, &r, &x);
        let rho = spectral_radius(&(&az - &bz * &k_dare));

        let mut lqr = Tvlqr::new(settings, p, n).unwrap();
        let (x_nom, u_ff) = straight(n, dt);
        assert!(lqr.update(&x_nom, &u_ff).is_updated());
        let k0 = lqr.gain(0);
        let err = (select(k0, &active) - &k_dare).amax() / k_dare.amax();
        let inactive: Vec<usize> = (0..NZ).filter(|i| !active.contains(i)).collect();
        let off = select(k0, &inactive).amax();
        (err, off, rho, doublings)
    }

    /// SDA stops when a doubling changes `H` by less than this, relative (near eps: the
    /// iteration converges quadratically once `rho^(2^k)` is small).
    const SDA_STOP: f64 = 1e-14;
    /// 2^60 Riccati steps' worth; far more than any convergent case needs.
    const SDA_MAX_DOUBLINGS: usize = 60;
    /// Relative residual of the SDA solution: rounding of 7×7 products of entries ~1e4.
    const DARE_RESIDUAL_TOL: f64 = 1e-10;

    #[test]
    fn print_dare() {
        let mut s = LqrSettings::default();
        s.integrate = [true, false, false, false, false, false];
        for n in [250, 1000, 3000, 6000, 10000] {
            let r = dare_comparison(&s, n);
            println!("n={n} {:?}", r);
            let r = dare_comparison(&LqrSettings::default(), n);
            println!("default n={n} {:?}", r);
        }
    }
}
