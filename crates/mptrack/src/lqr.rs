//! Time-varying LQR with integral action: the feedback of the feedback-feedforward scheme
//! (Sec. III.B).
//!
//! The nominal trajectory `x_hat(k)` and the feedforward `u_ff(k)` of the trajectory
//! optimization are given on the feedback grid `t_0 + k dt`, `k = 0..N`. With the tracking
//! error `x~ = x - x_hat` and the integrator state `v~`, the error model is (eqs. 9-10)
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
//! the state (not of state × seconds). The TVLQR problem (eq. 11) is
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
//! `P = [P11 P12; P21 P22]` (`P12 = P21'`, copied) and use the known zeros: `C` is a 0/1
//! diagonal, `Bz = [B; 0]` with `B = [b_1 e_delta, b_2 e_alpha]` (eq. 3), and `A_fb(k)`
//! has 16 nonzeros, its rows `delta, v, alpha` the lags (the same at every stage), its
//! rows `s, y, theta` zero in the columns `alpha` (all three) and `delta` (`s`, `y`), and
//! `A[y, s] = 0`, `A[y, y] = 1`. With `W = P Az`:
//!
//! ```text
//! W11 = P11 A + P12 C,   X21 = P21 A + P22 C
//! X11 = A' W11 + C X21                                  Az' P Az = [X11 X21'; X21 P22]
//! G1' = A' (P11 B) + C (P21 B),   G2' = P21 B          G = Bz' P Az = [G1 G2] (2×12)
//! S   = Rbar + B' (P11 B)                               (2×2, three entries of P11)
//! K'  = G' S^{-1},   P_k = Qbar + Az' P Az - G' K
//! ```
//!
//! (`Az' P Bz K = G' S^{-1} G`, so the last line is the recursion above). Every product is
//! a 6×6 block times a 6×6 or 6×2 block by columns over the nonzeros of `A`, each column
//! padded to eight lanes, `S^{-1}` an explicit 2×2 inverse and `G' K` a rank-2 update:
//! about 1280 flops per step (docs/performance.md counts them). The rows `s, y, theta` of
//! every `A_fb(k)` are formed first ([`Tvlqr::update_on_path`]: the sines and cosines of
//! all stages in one vectorised pass), then the sweep, software-pipelined so that the next
//! stage's `S`, `G`, `K` (the recursion's dependency chain) overlap this stage's update.
//! Both are [`crate::kernels`]' (`riccati_sweep`, `sin_cos`): one kernel over four-lane
//! vectors, in AVX2 registers with fused multiply-add (also the AVX-512 level's) or in
//! arrays (portable: fused where the target has FMA), by [`crate::kernels::level`]. They
//! differ in rounding only; tests check each level the CPU has against a plain dense
//! recursion.
//!
//! The paper writes `A_fb(t) = df/dx` of the continuous model; the discrete error model
//! needs the Euler step `I + dt df/dx`, which is what [`crate::linearize::jacobian_stage`] returns.
//!
//! # Steering rate
//!
//! `feedback.steer_rate_weight = w` adds the rate of the error model's steering lag,
//! `lambda_1 (u_fb,1 - x~_delta)`, to the stage cost: `w lambda_1^2 (u_1 - x~_delta)^2`,
//! i.e. `rho = w lambda_1^2` on `R_11` and on `Q_delta`, and the cross term
//! `2 z'N u` with `N = -rho e_delta e_1'`. The change of variables `u_1 = v_1 + c x~_delta`,
//! `c = rho / (R_11 + rho)`, removes the cross term: the recursion above runs unchanged on
//! `R_11 + rho`, `Q_delta + rho (1 - c)` and `A_fb(k)[delta, delta] + lambda_1 dt c`, and the
//! gain is `K_k - c e_1 e_delta'`. (The tests solve the cross-term problem directly.) A steady
//! steering correction (`u_1 = x~_delta`) costs nothing extra; a fast one does.
//!
//! # Progress and offset
//!
//! In the path frame the Jacobian has `d sigma' / d d = v kappa cos(theta_e) / (1 - kappa
//! d)^2`: in a curve a lateral offset to the inside gains progress along the path. The
//! exact design uses it, so a car behind its nominal (drag, a speed-loop lag) is steered
//! inside to catch up. `feedback.decouple_progress = true` designs without that entry
//! (docs/robustness.md has the measurements).
//!
//! # Signs and grid
//!
//! * `x~ = x_est - x_hat` (estimate minus nominal), `u = u_ff + u_fb`, `u_fb = -K z`.
//! * Gain `K_k` belongs to time `t_0 + k dt`, where `t_0` is the time of `x_nom[0]` passed
//!   to [`Tvlqr::update`]. `A_fb(k)` is evaluated at `(x_nom[k], u_ff[k])`; `x_nom[N]`, if
//!   given, is not used (the terminal cost is `Pbar`).
//! * `v~(k)` enters `u_fb(k)`; afterwards `v~(k+1) = v~(k) + C x~(k)`
//!   ([`Tvlqr::next_integral`]). The heading error should be wrapped to `(-pi, pi]` by
//!   the caller.
//! * An integrator that is off, or on with zero weight (the default for all but `s`), gets
//!   exactly zero gain when `Pbar = Qbar`: it never acts on `x~` or on the cost.
//!
//! # Memory
//!
//! [`Tvlqr::new`] allocates everything (two buffers of `N` gains: the current one and the
//! one being computed, so that a failed update keeps the previous gains; the `N` stages'
//! rows of `A_fb` and their `2N` angles, sines and cosines);
//! [`Tvlqr::update`] and [`Tvlqr::feedback`] allocate nothing.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::error::{SettingsError, non_negative, positive};
use crate::linearize::paper_b;
use crate::model::{
    Input, InputMatrix, KinematicModel, KinematicParams, NU, NX, State, StateMatrix,
};

/// Number of augmented states, `dim(z) = 2 dim(x)`.
pub const NZ: usize = 2 * NX;

/// Largest accepted horizon \[steps\] (400 s at the paper's 0.02 s); bounds the memory of
/// [`Tvlqr::new`] (per step two buffers of 2×12 gains, three padded rows of `A_fb` and
/// two angles with their sines and cosines: 12.5 MB) and the work of one pass.
pub const MAX_HORIZON: usize = 20_000;

/// Shortest feedback step `dt` \[s\].
pub const MIN_DT: f64 = 1e-4;

/// Augmented error state `z = [x~; v~]`, 12.
pub type AugState = SVector<f64, NZ>;
/// Augmented state matrix `Az`, 12×12.
pub type AugMatrix = SMatrix<f64, NZ, NZ>;
/// Augmented input matrix `Bz`, 12×2.
pub type AugInputMatrix = SMatrix<f64, NZ, NU>;
/// Feedback gain `K_k`, 2×12 (`u_fb = -K_k z`).
pub type Gain = SMatrix<f64, NU, NZ>;

/// Settings of the TVLQR feedback (`[feedback]` in a scenario file). Defaults are the
/// paper's (Sec. IV.B) but for `design_lag_factor` and `steer_rate_weight`, which are
/// chosen for cars that are not the model (docs/robustness.md).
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
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub error_weight: [f64; NX],
    /// `diag Qbar` over the integrator state `v~` (units: 1/(unit of the state)², per
    /// feedback step). Default `[1e-4, 0, 0, 0, 0, 0]`.
    ///
    /// The paper prints eleven diagonal entries, `diag(10, 5, 10, 1, 10, 1e-4, 1e-4, 0, 0,
    /// 0, 0)`, for the twelve states of `z`; we read the missing one as a trailing zero, so
    /// only the integral of the longitudinal error `s` is weighted.
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub integral_weight: [f64; NX],
    /// `diag Rbar` over `u_fb = [delta_in, alpha_in]` (units 1/rad², s⁴/m²); must be
    /// strictly positive. Default `[1, 5]`.
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub input_weight: [f64; NU],
    /// `diag Pbar`, the terminal weight over `z`. Default `None`: `Pbar = Qbar`. Positive
    /// semidefinite suffices for a well-posed recursion because `Rbar` is positive
    /// definite; the paper asks `Pbar` in S++, which this field offers: when given, every
    /// entry must be finite and strictly positive.
    #[serde(default, deserialize_with = "crate::serde_len::option_array")]
    pub terminal_weight: Option<[f64; NZ]>,
    /// Which error components are integrated, `C = diag(integrate)`. Default all `true`
    /// (`C = I`, as in the paper). An integrator that is off stays at zero.
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub integrate: [bool; NX],
    /// `[f_1, f_2]`, in (0, 1]: the error model `A_fb`, `B` uses the actuator lags
    /// `f_1 lambda_1`, `f_2 lambda_2` of `[vehicle]` (the optimizer keeps the vehicle's).
    /// A TVLQR designed for a slower actuator than the nominal one stays stable when the
    /// real one is slower (measured: a steering 30 % slower than the model's makes the
    /// paper's design oscillate at the steering limit on the single-track plant), and loses
    /// little when it is faster. Default `[0.4, 1.0]`, chosen with `steer_rate_weight` over
    /// the robustness envelope (docs/robustness.md, "The defaults"); `[1, 1]` is the paper.
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub design_lag_factor: [f64; NU],
    /// `w`, weight of the steering rate of the error model's lag, `lambda_1 (u_fb,1 -
    /// x~_delta)`, in the stage cost: `+ w (lambda_1 (u_fb,1 - x~_delta))^2` \[s²/rad²\]
    /// (module doc, "Steering rate"). A TVLQR that pays for the rate asks less of a
    /// rate-limited steering and does not overshoot when the rate saturates; a steady
    /// steering correction costs nothing extra. `w = 1` raises the steering loop's delay
    /// margin on the prediction model from 36-51 ms (the paper's 0) to 61-88 ms at
    /// 25-16.7 m/s (`cargo run --release -p mptrack --example margins`) and holds 50 ms of
    /// untold dead time on six of the seven shipped manoeuvres on the single-track plant,
    /// but loses ISO 3888-1 with a slower steering lag (docs/robustness.md). Default 0.3,
    /// with `design_lag_factor = [0.4, 1]`: over the envelope of docs/robustness.md
    /// (section 7) nothing diverges where the paper's 0 loses six points. 0 is the paper.
    pub steer_rate_weight: f64,
    /// Path frame only: design the TVLQR without the progress gain of a lateral offset,
    /// `d sigma' / d d = v kappa cos(theta_e) / (1 - kappa d)^2` (module doc, "Progress and
    /// offset"). With it, a car behind its nominal in a curve is steered to the inside to
    /// catch up along the path: a steady lateral offset bought with longitudinal progress
    /// (measured on the kinematic plant: 10 cm on the R = 100 m curve, docs/robustness.md).
    /// The coupled design holds a car on tyres better (the steering it buys from the
    /// along-track lag carries the compensation of the tyres' slip and yaw lag: on the
    /// single-track plant the decoupled design loses the ISO 3888-1 lane change), so a car
    /// on tyres sets it false. Default true (since 0.2; the paper's exact Jacobian was the
    /// default before): the paper's kinematic car, the model of the default scenario
    /// (docs/robustness.md, section 7).
    pub decouple_progress: bool,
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
            design_lag_factor: [0.4, 1.0],
            steer_rate_weight: 0.3,
            decouple_progress: true,
        }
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
        crate::error::in_range("feedback.dt", self.dt, MIN_DT, 10.0)?;
        if let Some(n) = self.horizon {
            horizon_in_range(n)?;
        }
        for (i, w) in self.error_weight.iter().enumerate() {
            non_negative(format!("feedback.error_weight[{i}]"), *w)?;
        }
        for (i, w) in self.integral_weight.iter().enumerate() {
            non_negative(format!("feedback.integral_weight[{i}]"), *w)?;
        }
        for (i, w) in self.input_weight.iter().enumerate() {
            positive(format!("feedback.input_weight[{i}]"), *w)?;
        }
        if let Some(p) = &self.terminal_weight {
            for (i, w) in p.iter().enumerate() {
                positive(format!("feedback.terminal_weight[{i}]"), *w)?;
            }
        }
        non_negative("feedback.steer_rate_weight", self.steer_rate_weight)?;
        crate::error::in_range(
            "feedback.steer_rate_weight",
            self.steer_rate_weight,
            0.0,
            1e6,
        )?;
        for (i, f) in self.design_lag_factor.iter().enumerate() {
            positive(format!("feedback.design_lag_factor[{i}]"), *f)?;
            if *f > 1.0 {
                return Err(SettingsError::new(
                    format!("feedback.design_lag_factor[{i}]"),
                    format!("must be in (0, 1], got {f}"),
                ));
            }
        }
        Ok(())
    }

    /// The vehicle parameters the error model is designed with: the lags scaled by
    /// `design_lag_factor`.
    pub fn design_params(&self, vehicle: &KinematicParams) -> KinematicParams {
        KinematicParams {
            steer_lag: vehicle.steer_lag * self.design_lag_factor[0],
            accel_lag: vehicle.accel_lag * self.design_lag_factor[1],
            ..*vehicle
        }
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

/// The augmented pair `(Az, Bz)` of eq. 10 for one stage: `Az = [a_fb 0; C I]`,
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
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LqrStatus {
    /// All `N` gains were recomputed.
    Updated,
    /// `x_nom`, `u_ff` or the curvature holds fewer than `needed = N` samples.
    ShortInput {
        /// The horizon `N`.
        needed: usize,
        /// `x_nom.len()`.
        x_nom: usize,
        /// `u_ff.len()`.
        u_ff: usize,
        /// The curvature slice's length, in the path frame.
        curvature: Option<usize>,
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

use crate::kernels::{Col, RiccatiFixed, RiccatiWork, StageRows, ZERO_COL, diagonal};

// The Riccati kernels work on this module's block sizes.
const _: () = assert!(NX == crate::kernels::NX && NU == crate::kernels::NU);

/// A padded copy of a 6-vector.
fn padded(v: &State) -> Col {
    let mut c = ZERO_COL;
    c[..NX].copy_from_slice(v.as_slice());
    c
}

/// The stage-independent data of the recursion: the kernels' part, padded, and the
/// steering-rate change of variables.
#[derive(Debug, Clone)]
struct Fixed {
    /// `B`, `diag C`, `diag Qbar` and `diag Rbar` (with the steering-rate weight folded
    /// in, `R_1 + rho`) and the lag rows of `A_fb` (with the change of variables' `lambda_1
    /// dt c` on `a33`), as the kernels take them.
    k: RiccatiFixed,
    /// `c = rho / (R_1 + rho)`, `rho = w lambda_1^2`: the steering-rate cost's change of
    /// variables `u_fb,1 = v_1 + c x~_delta` (module doc); 0 without it.
    rate_c: f64,
}

/// Whether `A = A_fb(k)` (before the steering-rate term) has the structure the kernels
/// assume (`crate::kernels`' Riccati step): rows `delta, v, alpha` the lags of `params` at
/// `dt`, the same at every stage, column `alpha` zero in rows `s, y, theta`, `A[y, s] =
/// A[s, delta] = A[y, delta] = 0` and `A[y, y] = 1`.
#[cfg(test)]
fn has_kernel_structure(a: &StateMatrix, params: &KinematicParams, dt: f64) -> bool {
    use crate::model::idx::{ALPHA, DELTA, V};
    let mut lag_rows = StateMatrix::zeros();
    lag_rows[(DELTA, DELTA)] = 1.0 + dt * -params.steer_lag;
    lag_rows[(V, V)] = 1.0;
    lag_rows[(V, ALPHA)] = dt;
    lag_rows[(ALPHA, ALPHA)] = 1.0 + dt * -params.accel_lag;
    let rows_ok = (DELTA..NX).all(|r| (0..NX).all(|j| a[(r, j)] == lag_rows[(r, j)]));
    // The kinematic rows' zeros and unit entry.
    let (s, y) = (crate::model::idx::S, crate::model::idx::Y);
    let kinematic = a[(y, s)] == 0.0 && a[(s, DELTA)] == 0.0 && a[(y, DELTA)] == 0.0;
    rows_ok && kinematic && a[(y, y)] == 1.0 && (0..DELTA).all(|r| a[(r, ALPHA)] == 0.0)
}

/// The TVLQR with integral action and its workspace (module doc).
#[derive(Clone)]
pub struct Tvlqr {
    settings: LqrSettings,
    model: KinematicModel,
    /// `B` of eq. 3 at the feedback `dt`, 6×2.
    b: InputMatrix,
    fixed: Fixed,
    /// `diag Pbar`.
    p_bar: AugState,
    /// `K_k`, `k = 0..N-1`, of the last successful update (zeros before it).
    gains: Vec<Gain>,
    /// The gains being computed by an update.
    gains_work: Vec<Gain>,
    /// `P_0` of the last successful update, 12×12.
    p0: AugMatrix,
    /// `A_fb(0)` of the last successful update (the design model), and of the pass under way.
    a_first: StateMatrix,
    a_first_work: StateMatrix,
    has_gains: bool,
    ws: RiccatiWork,
    /// The rows `s, y, theta` of `A_fb(k)`, `k = 0..N-1`, padded (the kernels' input; the
    /// lag rows are in `fixed`).
    stages: Vec<StageRows>,
    trig: Trig,
}

/// The angles of the stages and their sines and cosines, `2N` each: `theta_k` at `k`,
/// `delta_k` at `N + k` (one vectorised pass, [`Tvlqr::form_stages`]).
#[derive(Clone)]
struct Trig {
    angle: Vec<f64>,
    sin: Vec<f64>,
    cos: Vec<f64>,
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
        let mut q = settings.q_bar_diagonal();
        let c = State::from_fn(|i, _| if settings.integrate[i] { 1.0 } else { 0.0 });
        // The steering-rate cost w (lambda_1 (u_1 - x~_delta))^2 is the cross term
        // N = -rho e_delta e_1' with rho = w lambda_1^2; u_1 = v_1 + c x~_delta removes it.
        let lambda = params.steer_lag;
        let rho = settings.steer_rate_weight * lambda * lambda;
        let mut r = Input::from_column_slice(&settings.input_weight);
        let rate_c = rho / (r[0] + rho);
        q[crate::model::idx::DELTA] += rho * (1.0 - rate_c);
        r[0] += rho;
        // The lag rows of A_fb(k) = I + dt df/dx, formed as `a_of` forms every entry
        // (`1 + dt (-lambda)`), the rate term added to a33 as in the recursion.
        let (da, delta) = (settings.dt, crate::model::idx::DELTA);
        let rate_a = lambda * da * rate_c;
        let fixed = Fixed {
            k: RiccatiFixed {
                b: [b[(delta, 0)], b[(crate::model::idx::ALPHA, 1)]],
                c: padded(&c),
                q_x: diagonal(&q.as_slice()[..NX]),
                q_v: diagonal(&q.as_slice()[NX..]),
                r: [r[0], r[1]],
                lags: [
                    (1.0 + da * -params.steer_lag) + rate_a,
                    da,
                    1.0 + da * -params.accel_lag,
                ],
            },
            rate_c,
        };
        Ok(Self {
            settings: settings.clone(),
            model: KinematicModel::new(params),
            b,
            fixed,
            p_bar: settings.p_bar_diagonal(),
            gains: vec![Gain::zeros(); horizon_steps],
            gains_work: vec![Gain::zeros(); horizon_steps],
            p0: AugMatrix::zeros(),
            a_first: StateMatrix::identity(),
            a_first_work: StateMatrix::identity(),
            has_gains: false,
            ws: RiccatiWork::new(),
            stages: vec![[ZERO_COL; 3]; horizon_steps],
            trig: Trig {
                angle: vec![0.0; 2 * horizon_steps],
                sin: vec![0.0; 2 * horizon_steps],
                cos: vec![0.0; 2 * horizon_steps],
            },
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
        self.update_on_path(x_nom, u_ff, None)
    }

    /// [`Tvlqr::update`] in the path frame ([`crate::path`]): `x_nom` and `u_ff` are in path
    /// coordinates and `curvature[k] = (kappa, d kappa / d sigma)` of the path at
    /// `x_nom[k]`; `A_fb(k)` is then the Jacobian of [`FrenetModel`](crate::linearize::FrenetModel). `None` is the world
    /// frame ([`Tvlqr::update`]). A curvature slice shorter than `N` is
    /// [`LqrStatus::ShortInput`].
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn update_on_path(
        &mut self,
        x_nom: &[State],
        u_ff: &[Input],
        curvature: Option<&[(f64, f64)]>,
    ) -> LqrStatus {
        let n = self.gains.len();
        let curvature_len = curvature.map(<[_]>::len);
        if x_nom.len() < n || u_ff.len() < n || curvature_len.is_some_and(|c| c < n) {
            return LqrStatus::ShortInput {
                needed: n,
                x_nom: x_nom.len(),
                u_ff: u_ff.len(),
                curvature: curvature_len,
            };
        }
        for k in 0..n {
            let finite =
                x_nom[k].iter().all(|v| v.is_finite()) && u_ff[k].iter().all(|v| v.is_finite());
            if !finite {
                return LqrStatus::NonFinite { stage: k };
            }
        }
        if let Err(stage) = self.backward_pass(x_nom, curvature) {
            return LqrStatus::NonFinite { stage };
        }
        let ws = &self.ws;
        let blocks = [&ws.p11, &ws.p12, &ws.p21, &ws.p22];
        if !blocks
            .iter()
            .all(|m| m.iter().flatten().all(|v| v.is_finite()))
        {
            return LqrStatus::NonFinite { stage: 0 };
        }
        for j in 0..NX {
            for i in 0..NX {
                self.p0[(i, j)] = ws.p11[j][i];
                self.p0[(i, NX + j)] = ws.p12[j][i];
                self.p0[(NX + i, j)] = ws.p21[j][i];
                self.p0[(NX + i, NX + j)] = ws.p22[j][i];
            }
        }
        std::mem::swap(&mut self.gains, &mut self.gains_work);
        self.a_first = self.a_first_work;
        self.has_gains = true;
        LqrStatus::Updated
    }

    /// The backward recursion `P_N = Pbar`, then `K_k`, `P_k` for `k = N-1..0` into
    /// `gains_work` and the workspace at the current [`crate::kernels::level`]; `Err(k)`
    /// if stage `k` fails.
    fn backward_pass(
        &mut self,
        x_nom: &[State],
        curvature: Option<&[(f64, f64)]>,
    ) -> Result<(), usize> {
        self.backward_pass_at(crate::kernels::level(), x_nom, curvature)
    }

    /// [`Tvlqr::backward_pass`] with the kernels of `level` (the tests run every level).
    fn backward_pass_at(
        &mut self,
        level: crate::kernels::SimdLevel,
        x_nom: &[State],
        curvature: Option<&[(f64, f64)]>,
    ) -> Result<(), usize> {
        let ws = &mut self.ws;
        ws.p11 = diagonal(&self.p_bar.as_slice()[..NX]);
        ws.p12 = [ZERO_COL; NX];
        ws.p21 = [ZERO_COL; NX];
        ws.p22 = diagonal(&self.p_bar.as_slice()[NX..]);
        self.form_stages(level, x_nom, curvature);
        crate::kernels::riccati_sweep(
            level,
            &mut self.ws,
            &self.fixed.k,
            &self.stages,
            &mut self.gains_work,
        )?;
        // Back from v_1 to u_1 = v_1 + c x~_delta.
        for gain in &mut self.gains_work {
            gain[(0, crate::model::idx::DELTA)] -= self.fixed.rate_c;
        }
        Ok(())
    }

    /// The rows `s, y, theta` of `A_fb(k) = I + dt df/dx`, `k = 0..N-1`, into `stages`
    /// (the Jacobian of [`KinematicModel`] or, with `curvature`, of [`FrenetModel`](crate::linearize::FrenetModel), written
    /// out over its nonzeros; the lag rows are the kernels' fixed data), and `A_fb(0)` into
    /// `a_first_work`. The sines and cosines of all headings and steering angles come
    /// first, in one vectorised pass (`crate::kernels::sin_cos`, within a few ulp of the
    /// library's; `tan(delta) = sin / cos`). Allocates nothing.
    fn form_stages(
        &mut self,
        level: crate::kernels::SimdLevel,
        x_nom: &[State],
        curvature: Option<&[(f64, f64)]>,
    ) {
        use crate::model::idx::{ALPHA, DELTA, THETA, V, Y};
        let n = self.stages.len();
        let trig = &mut self.trig;
        for (k, x) in x_nom[..n].iter().enumerate() {
            trig.angle[k] = x[THETA];
            trig.angle[n + k] = x[DELTA];
        }
        crate::kernels::sin_cos(level, &trig.angle, &mut trig.sin, &mut trig.cos);
        let (l, dt) = (self.model.params.wheelbase, self.settings.dt);
        let decouple = self.settings.decouple_progress;
        for (k, (st, x)) in self.stages.iter_mut().zip(x_nom).enumerate() {
            let (sth, cth) = (trig.sin[k], trig.cos[k]);
            let (sd, cd) = (trig.sin[n + k], trig.cos[n + k]);
            let v = x[V];
            // Rows s, y, theta of df/dx over the columns s..v (the column alpha is zero).
            let mut j = [[0.0; 5]; 3];
            j[1][2] = v * cth;
            j[1][4] = sth;
            j[2][3] = v / (l * cd * cd);
            match curvature {
                None => {
                    j[0][2] = -v * sth;
                    j[0][4] = cth;
                    j[2][4] = sd / cd / l;
                }
                Some(c) => {
                    // FrenetModel::jacobian_x about sigma_0 = x[S], where its curvature
                    // kappa + dkappa (sigma - sigma_0) is kappa.
                    let (kk, dkappa) = c[k];
                    let d = x[Y];
                    let g = 1.0 / (1.0 - kk * d);
                    let sigma_dot = v * cth * g;
                    let ds_dsigma = sigma_dot * g * d * dkappa;
                    let ds_dd = sigma_dot * g * kk;
                    let ds_dth = -v * sth * g;
                    let ds_dv = cth * g;
                    j[0] = [ds_dsigma, ds_dd, ds_dth, 0.0, ds_dv];
                    j[2][0] = -dkappa * sigma_dot - kk * ds_dsigma;
                    j[2][1] = -kk * ds_dd;
                    j[2][2] = -kk * ds_dth;
                    j[2][4] = sd / cd / l - kk * ds_dv;
                }
            }
            for (r, row) in st.iter_mut().enumerate() {
                for (c, a) in row[..5].iter_mut().enumerate() {
                    *a = f64::from(u8::from(r == c)) + j[r][c] * dt;
                }
            }
            if curvature.is_some() && decouple {
                st[0][Y] = 0.0;
            }
        }
        let a = &mut self.a_first_work;
        *a = StateMatrix::zeros();
        for r in 0..3 {
            for c in 0..5 {
                a[(r, c)] = self.stages[0][r][c];
            }
        }
        let p = &self.model.params;
        a[(DELTA, DELTA)] = 1.0 + dt * -p.steer_lag;
        a[(V, V)] = 1.0;
        a[(V, ALPHA)] = dt;
        a[(ALPHA, ALPHA)] = 1.0 + dt * -p.accel_lag;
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

    /// `A_fb(0)`, the design model's state matrix at the first stage of the last successful
    /// update (identity before it): with [`Tvlqr::b`] and [`Tvlqr::gain`]`(0)` the loop
    /// that [`crate::margins`] analyses.
    pub fn first_stage_a(&self) -> &StateMatrix {
        &self.a_first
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
        State::from_fn(|i, _| v_int[i] + self.fixed.k.c[i] * x_err[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{VehicleModel, idx};
    use nalgebra::DMatrix;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Speed of the straight-road nominal \[m/s\].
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

    /// The augmented system restricted to `x~` and the integrators that are on and weighted:
    /// `(Az, Bz, Qbar, active)`, `active` the indices of the kept states in `z`. With
    /// `Pbar = Qbar` the dropped integrators are inert: one that is off has identity
    /// dynamics and is never fed; one that is on but unweighted is fed by `x~` but feeds
    /// neither `x~` nor the cost, so its rows and columns of `P_k` stay zero and its gain
    /// column is zero. Keeping them would make the DARE ill-posed (uncontrollable unit
    /// modes: six integrators cannot be steered independently by two inputs).
    fn reduced_system(
        s: &LqrSettings,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
    ) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, Vec<usize>) {
        let mut active: Vec<usize> = (0..NX).collect();
        active.extend(
            (0..NX)
                .filter(|i| s.integrate[*i] && s.integral_weight[*i] > 0.0)
                .map(|i| NX + i),
        );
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

    /// Spectral radius from a real Schur form (iteration-capped: nalgebra's uncapped
    /// `complex_eigenvalues` may not return on repeated unit eigenvalues).
    fn spectral_radius(m: &DMatrix<f64>) -> f64 {
        nalgebra::Schur::try_new(m.clone(), f64::EPSILON, SCHUR_MAX_ITER)
            .expect("Schur form")
            .complex_eigenvalues()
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

    /// Iteration cap of the Schur decomposition (typically a few dozen sweeps for 12×12).
    const SCHUR_MAX_ITER: usize = 100_000;

    /// Horizon of the DARE comparison \[steps\] (60 s at 0.02 s).
    const DARE_HORIZON: usize = 3000;
    /// The gain error of a finite horizon decays like `rho^(2N)`; on the straight road the
    /// slowest closed-loop mode (the integral of `s`) has `rho ≈ 0.9968`, so
    /// `rho^(2·3000) ≈ 5e-9` (prefactor observed ≈ 0.2) on top of ~1e-15 rounding.
    const DARE_GAIN_TOL: f64 = 1e-8;

    /// The paper's cost (no steering-rate term): the DARE below has no cross term.
    fn paper_cost() -> LqrSettings {
        LqrSettings {
            steer_rate_weight: 0.0,
            ..Default::default()
        }
    }

    fn only_s_integrator() -> LqrSettings {
        LqrSettings {
            integrate: [true, false, false, false, false, false],
            ..paper_cost()
        }
    }

    #[test]
    fn long_horizon_gain_equals_sda_dare_gain_with_the_weighted_integrator_only() {
        let (err, off, rho, doublings) = dare_comparison(&only_s_integrator(), DARE_HORIZON);
        assert!(
            rho.powi(2 * DARE_HORIZON as i32) < DARE_GAIN_TOL,
            "rho = {rho}: the horizon no longer justifies the tolerance"
        );
        assert!(
            err < DARE_GAIN_TOL,
            "relative gain error {err} ({doublings} doublings)"
        );
        assert_eq!(off, 0.0, "integrators that are off must get zero gain");
    }

    #[test]
    fn long_horizon_gain_equals_sda_dare_gain_with_the_default_integrators() {
        // C = I: the five unweighted integrators get exactly zero gain and the rest equals
        // the DARE gain of the 7-state problem (see `reduced_system`).
        let (err, off, rho, _) = dare_comparison(&paper_cost(), DARE_HORIZON);
        assert!(
            rho.powi(2 * DARE_HORIZON as i32) < DARE_GAIN_TOL,
            "rho = {rho}"
        );
        assert!(err < DARE_GAIN_TOL, "relative gain error {err}");
        assert_eq!(off, 0.0, "unweighted integrators must get zero gain");
    }

    /// Closed-loop `Az - Bz K_0` on the straight road, dense 12×12.
    fn lti_closed_loop(settings: &LqrSettings) -> DMatrix<f64> {
        let p = KinematicParams::default();
        let mut lqr = Tvlqr::new(settings, p, DARE_HORIZON).unwrap();
        let (x_nom, u_ff) = straight(DARE_HORIZON, settings.dt);
        assert!(lqr.update(&x_nom, &u_ff).is_updated());
        let a = StateMatrix::from_fn(|i, j| straight_a(&p, settings.dt, V0)[(i, j)]);
        let (az, bz) = augmented(&a, lqr.b(), &settings.integrate);
        let acl = az - bz * lqr.gain(0);
        DMatrix::from_fn(NZ, NZ, |i, j| acl[(i, j)])
    }

    /// Margin below 1 that a stable eigenvalue must keep (the slowest is ≈ 0.9968; a
    /// marginal one would be 1 to rounding, ~1e-15).
    const STABILITY_MARGIN: f64 = 1e-3;

    #[test]
    fn lti_closed_loop_is_schur_stable_on_the_active_states() {
        for settings in [only_s_integrator(), LqrSettings::default()] {
            let acl = lti_closed_loop(&settings);
            let (_, _, _, active) = reduced_system(
                &settings,
                &DMatrix::identity(NX, NX),
                &DMatrix::zeros(NX, NU),
            );
            let sub = acl.select_rows(&active).select_columns(&active);
            let rho = spectral_radius(&sub);
            assert!(rho < 1.0 - STABILITY_MARGIN, "active spectral radius {rho}");
            // The column of an inert integrator (off, or on but unweighted) is exactly e_j
            // (zero gain, identity dynamics), so the matrix is block triangular and its
            // spectrum is the active block's plus an eigenvalue 1 per inert integrator:
            // never driven back, which is harmless because nothing reads it.
            for j in (0..NZ).filter(|j| !active.contains(j)) {
                for i in 0..NZ {
                    assert_eq!(acl[(i, j)], f64::from(u8::from(i == j)), "Acl[{i},{j}]");
                }
            }
        }
    }

    /// The paper's lateral accuracy target, 1 cm.
    const LATERAL_TARGET: f64 = 0.01;

    #[test]
    fn half_metre_lateral_error_decays_below_one_centimetre_within_five_seconds() {
        let settings = LqrSettings::default();
        let p = KinematicParams::default();
        let n = settings.horizon_steps(5.0);
        let mut lqr = Tvlqr::new(&settings, p, n).unwrap();
        let (x_nom, u_ff) = straight(n, settings.dt);
        assert!(lqr.update(&x_nom, &u_ff).is_updated());
        let a = StateMatrix::from_fn(|i, j| straight_a(&p, settings.dt, V0)[(i, j)]);
        let mut x_err = State::zeros();
        x_err[idx::Y] = 0.5;
        let mut v_int = State::zeros();
        // Every sample of the last second (t in [4, 5] s) must be within the target.
        let last_second = n - (1.0 / settings.dt).round() as usize;
        for k in 0..n {
            let u = lqr.feedback(k, &x_err, &v_int);
            v_int = lqr.next_integral(&v_int, &x_err);
            x_err = a * x_err + lqr.b() * u;
            if k + 1 >= last_second {
                let t = (k + 1) as f64 * settings.dt;
                assert!(
                    x_err[idx::Y].abs() < LATERAL_TARGET,
                    "y({t} s) = {}",
                    x_err[idx::Y]
                );
            }
        }
    }

    /// `A_fb(k) = I + dt df/dx` from the models' own Jacobians (`jacobian_x` of
    /// [`KinematicModel`], or of [`FrenetModel`] with `curvature`, the progress entry
    /// dropped when `decouple_progress`), dense.
    fn model_a(
        settings: &LqrSettings,
        p: &KinematicParams,
        x: &State,
        u: &Input,
        curvature: Option<(f64, f64)>,
    ) -> DMatrix<f64> {
        let jx = match curvature {
            None => KinematicModel::new(*p).jacobian_x(x, u),
            Some((kappa, dkappa)) => crate::linearize::FrenetModel {
                params: *p,
                kappa,
                dkappa,
                sigma_0: x[idx::S],
            }
            .jacobian_x(x, u),
        };
        let mut a = DMatrix::from_fn(NX, NX, |i, j| {
            f64::from(u8::from(i == j)) + settings.dt * jx[(i, j)]
        });
        if curvature.is_some() && settings.decouple_progress {
            a[(idx::S, idx::Y)] = 0.0;
        }
        a
    }

    /// A plain dense Riccati recursion over 12×12 `DMatrix` (module doc, first form),
    /// with `Az(k)` assembled entry by entry from [`model_a`]; also returns `P_0`.
    fn dense_gains(
        settings: &LqrSettings,
        p: &KinematicParams,
        x_nom: &[State],
        u_ff: &[Input],
        curvature: Option<&[(f64, f64)]>,
    ) -> (Vec<DMatrix<f64>>, DMatrix<f64>) {
        let n = u_ff.len();
        let dt = settings.dt;
        let bz = DMatrix::from_fn(
            NZ,
            NU,
            |i, j| if i < NX { dense_b(p, dt)[(i, j)] } else { 0.0 },
        );
        let mut q = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(
            settings.q_bar_diagonal().as_slice(),
        ));
        let mut r = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(
            &settings.input_weight,
        ));
        // The steering-rate cost w (lambda_1 (u_1 - x~_delta))^2 written out as it is: the
        // stage cost z'Qz + u'Ru + 2 z'N u with the cross term N, solved directly
        // (K = S^-1 (Bz'P Az + N'), P = Q + Az'P Az - (Az'P Bz + N) K), not by the change of
        // variables the structured pass uses.
        let delta = crate::model::idx::DELTA;
        let rho = settings.steer_rate_weight * p.steer_lag * p.steer_lag;
        q[(delta, delta)] += rho;
        r[(0, 0)] += rho;
        let mut nn = DMatrix::zeros(NZ, NU);
        nn[(delta, 0)] = -rho;
        let mut pk = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(
            settings.p_bar_diagonal().as_slice(),
        ));
        let mut gains = vec![DMatrix::zeros(NU, NZ); n];
        for k in (0..n).rev() {
            let a = model_a(settings, p, &x_nom[k], &u_ff[k], curvature.map(|c| c[k]));
            let az = DMatrix::from_fn(NZ, NZ, |i, j| match (i < NX, j < NX) {
                (true, true) => a[(i, j)],
                (true, false) => 0.0,
                (false, true) => f64::from(u8::from(i - NX == j && settings.integrate[j])),
                (false, false) => f64::from(u8::from(i == j)),
            });
            let s = &r + bz.transpose() * &pk * &bz;
            let kk = s
                .lu()
                .solve(&(bz.transpose() * &pk * &az + nn.transpose()))
                .unwrap();
            let next = &q + az.transpose() * &pk * &az - (az.transpose() * &pk * &bz + &nn) * &kk;
            pk = (&next + next.transpose()) * 0.5;
            gains[k] = kk;
        }
        (gains, pk)
    }

    /// A random time-varying nominal: pose, steering, speed and acceleration drawn per
    /// stage (so `A_fb(k)` has all its nonzeros and changes every step).
    fn random_nominal(rng: &mut ChaCha8Rng, n: usize) -> (Vec<State>, Vec<Input>) {
        let x = (0..=n)
            .map(|_| {
                State::new(
                    rng.random_range(-100.0..100.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-0.8..0.8),
                    rng.random_range(-0.4..0.4),
                    rng.random_range(0.0..35.0),
                    rng.random_range(-4.0..3.0),
                )
            })
            .collect();
        let u = (0..n)
            .map(|_| Input::new(rng.random_range(-0.1..0.1), rng.random_range(-4.0..2.5)))
            .collect();
        (x, u)
    }

    fn random_settings(rng: &mut ChaCha8Rng) -> LqrSettings {
        let mut s = LqrSettings::default();
        for w in &mut s.error_weight {
            *w = rng.random_range(0.0..20.0);
        }
        for w in &mut s.integral_weight {
            *w = if rng.random_bool(0.5) {
                rng.random_range(0.0..1e-2)
            } else {
                0.0
            };
        }
        for w in &mut s.input_weight {
            *w = rng.random_range(0.1..10.0);
        }
        for c in &mut s.integrate {
            *c = rng.random_bool(0.7);
        }
        if rng.random_bool(0.5) {
            let mut p = [0.0; NZ];
            for w in &mut p {
                *w = rng.random_range(1e-3..50.0);
            }
            s.terminal_weight = Some(p);
        }
        if rng.random_bool(0.5) {
            s.steer_rate_weight = rng.random_range(0.0..5.0);
        }
        s
    }

    /// Both passes evaluate the same recursion with sums in a different order (and the
    /// AVX-512 kernel with fused multiply-adds); rounding enters at ~eps relative per
    /// step. The Riccati map does not contract the integral modes of zero or tiny weight
    /// (eigenvalue 1), so the differences add up over the `n = 250` steps, amplified by the
    /// spread of the weights (`error_weight` and `terminal_weight` up to 50 against
    /// `integral_weight` and `terminal_weight` down to 1e-3: 5e4): `250 * 5e4 * eps =
    /// 2.8e-9`. Measured: the worst of 600 seeds was 2.3e-11 (most are below 1e-12).
    const EQUIVALENCE_TOL: f64 = 250.0 * 5e4 * f64::EPSILON;

    proptest! {
        // A fixed seed: the same 32 cases in every run.
        #![proptest_config(ProptestConfig {
            cases: 32,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x7476_6c71_7200_0001),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        #[test]
        fn structured_pass_equals_dense_riccati(seed in any::<u64>()) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut settings = random_settings(&mut rng);
            settings.decouple_progress = rng.random_bool(0.5);
            let p = KinematicParams::default();
            let n = 250;
            let (x_nom, u_ff) = random_nominal(&mut rng, n);
            // Half the cases in the path frame, about a random curvature.
            let curvature: Option<Vec<(f64, f64)>> = rng.random_bool(0.5).then(|| {
                (0..n)
                    .map(|_| (rng.random_range(-0.05..0.05), rng.random_range(-1e-3..1e-3)))
                    .collect()
            });
            let curvature = curvature.as_deref();
            let mut lqr = Tvlqr::new(&settings, p, n).unwrap();
            prop_assert!(lqr.update_on_path(&x_nom, &u_ff, curvature).is_updated());
            let (dense, p0) = dense_gains(&settings, &p, &x_nom, &u_ff, curvature);
            let scale = dense.iter().map(|k| k.amax()).fold(0.0, f64::max);
            for (k, kd) in dense.iter().enumerate() {
                let kf = DMatrix::from_fn(NU, NZ, |i, j| lqr.gain(k)[(i, j)]);
                let err = (kf - kd).amax() / scale;
                prop_assert!(err < EQUIVALENCE_TOL, "stage {}: relative error {}", k, err);
            }
            let pf = DMatrix::from_fn(NZ, NZ, |i, j| lqr.cost_to_go()[(i, j)]);
            let err = (pf - &p0).amax() / p0.amax();
            prop_assert!(err < EQUIVALENCE_TOL, "P_0: relative error {}", err);
            // Every level the CPU has (the portable one, the fallback elsewhere, included)
            // against the dense recursion, into the work buffer.
            for level in crate::kernels::available() {
                prop_assert!(lqr.backward_pass_at(level, &x_nom, curvature).is_ok());
                for (k, kd) in dense.iter().enumerate() {
                    let kp = &lqr.gains_work[k];
                    let kf = DMatrix::from_fn(NU, NZ, |i, j| kp[(i, j)]);
                    let err = (kf - kd).amax() / scale;
                    prop_assert!(err < EQUIVALENCE_TOL, "{}, stage {}: relative error {}", level, k, err);
                }
            }
        }
    }

    /// The stages' rows against the models' own Jacobians: they differ only by the
    /// vectorised sines and cosines (a few ulp of the library's, relative to 1) and
    /// `tan = sin / cos` (2 ulp), carried through products of at most four factors and
    /// scaled by `dt`: 64 eps absolute on entries of magnitude up to 1 (the diagonal)
    /// is a bound with room, a wrong sign or index is off by 1e-3 or more.
    const STAGE_TOL: f64 = 64.0 * f64::EPSILON;

    #[test]
    fn stages_equal_the_model_jacobians_and_have_the_kernel_structure() {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let p = KinematicParams::default();
        let n = 200;
        let (x_nom, u_ff) = random_nominal(&mut rng, n);
        let curv: Vec<(f64, f64)> = (0..n)
            .map(|_| (rng.random_range(-0.05..0.05), rng.random_range(-1e-3..1e-3)))
            .collect();
        for (curvature, decouple) in [
            (None, true),
            (Some(&curv[..]), true),
            (Some(&curv[..]), false),
        ] {
            let settings = LqrSettings {
                decouple_progress: decouple,
                ..LqrSettings::default()
            };
            let mut lqr = Tvlqr::new(&settings, p, n).unwrap();
            for level in crate::kernels::available() {
                lqr.form_stages(level, &x_nom, curvature);
                for k in 0..n {
                    let a = model_a(&settings, &p, &x_nom[k], &u_ff[k], curvature.map(|c| c[k]));
                    let sa = StateMatrix::from_fn(|i, j| a[(i, j)]);
                    assert!(has_kernel_structure(&sa, &p, settings.dt), "stage {k}");
                    for r in 0..3 {
                        for c in 0..8 {
                            let want = if c < NX { a[(r, c)] } else { 0.0 };
                            let got = lqr.stages[k][r][c];
                            assert!(
                                (got - want).abs() <= STAGE_TOL,
                                "{level}, stage {k}, A[{r},{c}]: {got} vs {want}"
                            );
                        }
                    }
                    if k == 0 {
                        let d = (lqr.a_first_work - sa).amax();
                        assert!(d <= STAGE_TOL, "A_fb(0): {d}");
                    }
                }
            }
        }
    }

    #[test]
    fn augmented_has_the_block_form() {
        let a = StateMatrix::from_fn(|i, j| (i * NX + j) as f64 + 1.0);
        let b = InputMatrix::from_fn(|i, j| (i + 10 * j) as f64 + 0.5);
        let mask = [true, false, true, false, false, true];
        let (az, bz) = augmented(&a, &b, &mask);
        for i in 0..NZ {
            for j in 0..NZ {
                let expected = match (i < NX, j < NX) {
                    (true, true) => a[(i, j)],
                    (true, false) => 0.0,
                    (false, true) => f64::from(u8::from(i - NX == j && mask[j])),
                    (false, false) => f64::from(u8::from(i == j)),
                };
                assert_eq!(az[(i, j)], expected, "Az[{i},{j}]");
            }
            for j in 0..NU {
                assert_eq!(bz[(i, j)], if i < NX { b[(i, j)] } else { 0.0 });
            }
        }
    }

    #[test]
    fn feedback_is_minus_gain_times_z_and_the_index_clamps() {
        let settings = LqrSettings::default();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (x_nom, u_ff) = random_nominal(&mut rng, 20);
        let mut lqr = Tvlqr::new(&settings, KinematicParams::default(), 20).unwrap();
        assert!(!lqr.has_gains());
        assert!(lqr.update(&x_nom, &u_ff).is_updated());
        assert!(lqr.has_gains());
        assert_eq!(lqr.horizon(), 20);
        assert_eq!(lqr.gain(19), lqr.gain(1000));
        let x_err = State::new(0.3, -0.2, 0.01, 0.002, -0.5, 0.1);
        let v_int = State::new(2.0, 1.0, 0.0, 0.0, -1.0, 0.0);
        let mut z = AugState::zeros();
        z.fixed_rows_mut::<NX>(0).copy_from(&x_err);
        z.fixed_rows_mut::<NX>(NX).copy_from(&v_int);
        for k in [0, 5, 19, 25] {
            let u = lqr.feedback(k, &x_err, &v_int);
            assert_eq!(u, -(lqr.gain(k) * z));
        }
    }

    #[test]
    fn next_integral_applies_the_mask() {
        let settings = LqrSettings {
            integrate: [true, false, true, false, false, false],
            ..Default::default()
        };
        let lqr = Tvlqr::new(&settings, KinematicParams::default(), 1).unwrap();
        let v = lqr.next_integral(&State::repeat(1.0), &State::repeat(2.0));
        assert_eq!(v, State::new(3.0, 1.0, 3.0, 1.0, 1.0, 1.0));
    }

    #[test]
    fn terminal_state_is_optional() {
        let settings = LqrSettings::default();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (x_nom, u_ff) = random_nominal(&mut rng, 30);
        let mut with = Tvlqr::new(&settings, KinematicParams::default(), 30).unwrap();
        let mut without = with.clone();
        assert!(with.update(&x_nom, &u_ff).is_updated());
        assert!(without.update(&x_nom[..30], &u_ff).is_updated());
        assert_eq!(with.gains(), without.gains());
        assert_eq!(with.cost_to_go(), without.cost_to_go());
    }

    #[test]
    fn short_or_non_finite_input_keeps_the_previous_gains() {
        let settings = LqrSettings::default();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut x_nom, mut u_ff) = random_nominal(&mut rng, 40);
        let mut lqr = Tvlqr::new(&settings, KinematicParams::default(), 40).unwrap();
        assert_eq!(lqr.update(&x_nom, &u_ff), LqrStatus::Updated);
        let (gains, p0) = (lqr.gains().to_vec(), *lqr.cost_to_go());

        let short = lqr.update(&x_nom[..39], &u_ff);
        assert_eq!(
            short,
            LqrStatus::ShortInput {
                needed: 40,
                x_nom: 39,
                u_ff: 40,
                curvature: None,
            }
        );
        x_nom[7][idx::Y] = f64::NAN;
        assert_eq!(lqr.update(&x_nom, &u_ff), LqrStatus::NonFinite { stage: 7 });
        x_nom[7][idx::Y] = 0.0;
        u_ff[3][0] = f64::INFINITY;
        assert_eq!(lqr.update(&x_nom, &u_ff), LqrStatus::NonFinite { stage: 3 });
        u_ff[3][0] = 0.0;
        // Finite but absurd: the recursion overflows; reported, not a panic.
        for x in &mut x_nom {
            x[idx::V] = 1e200;
        }
        assert!(matches!(
            lqr.update(&x_nom, &u_ff),
            LqrStatus::NonFinite { .. }
        ));
        assert_eq!(lqr.gains(), &gains[..]);
        assert_eq!(lqr.cost_to_go(), &p0);
    }

    #[test]
    fn horizon_defaults_to_the_optimizer_horizon() {
        let s = LqrSettings::default();
        assert_eq!(s.horizon_steps(5.0), 250);
        assert_eq!(s.horizon_steps(f64::NAN), 1);
        let s = LqrSettings {
            horizon: Some(40),
            ..s
        };
        assert_eq!(s.horizon_steps(5.0), 40);
    }

    #[test]
    fn defaults_are_the_papers() {
        let s = LqrSettings::default();
        let q: Vec<f64> = s.q_bar_diagonal().iter().copied().collect();
        // Sec. IV.B's eleven entries and our trailing zero.
        assert_eq!(
            q,
            [
                10.0, 5.0, 10.0, 1.0, 10.0, 1e-4, 1e-4, 0.0, 0.0, 0.0, 0.0, 0.0
            ]
        );
        assert_eq!(s.input_weight, [1.0, 5.0]);
        assert_eq!(s.dt, 0.02);
        assert_eq!(s.p_bar_diagonal(), s.q_bar_diagonal());
        assert_eq!(s.integrate, [true; NX]);
        assert!(s.validate().is_ok());
    }

    #[test]
    fn validate_names_the_field() {
        let d = LqrSettings::default;
        let cases: Vec<(LqrSettings, &str)> = vec![
            (LqrSettings { dt: 0.0, ..d() }, "feedback.dt"),
            (
                LqrSettings {
                    horizon: Some(0),
                    ..d()
                },
                "feedback.horizon",
            ),
            (
                LqrSettings {
                    error_weight: [1.0, 1.0, -1.0, 1.0, 1.0, 1.0],
                    ..d()
                },
                "feedback.error_weight[2]",
            ),
            (
                LqrSettings {
                    integral_weight: [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
                    ..d()
                },
                "feedback.integral_weight[0]",
            ),
            (
                LqrSettings {
                    input_weight: [1.0, f64::INFINITY],
                    ..d()
                },
                "feedback.input_weight[1]",
            ),
            (
                LqrSettings {
                    terminal_weight: Some([1.0; NZ]).map(|mut p| {
                        p[9] = 0.0;
                        p
                    }),
                    ..d()
                },
                "feedback.terminal_weight[9]",
            ),
        ];
        for (s, field) in cases {
            assert_eq!(s.validate().unwrap_err().field, field);
            let e = Tvlqr::new(&s, KinematicParams::default(), 10).unwrap_err();
            assert_eq!(e.field, field);
        }
        let e = Tvlqr::new(&d(), KinematicParams::default(), 0).unwrap_err();
        assert_eq!(e.field, "feedback.horizon");
        let bad = KinematicParams {
            wheelbase: -1.0,
            ..Default::default()
        };
        assert_eq!(
            Tvlqr::new(&d(), bad, 10).unwrap_err().field,
            "vehicle.wheelbase"
        );
    }

    #[test]
    fn zero_input_weight_is_rejected() {
        for i in 0..NU {
            let mut s = LqrSettings::default();
            s.input_weight[i] = 0.0;
            assert_eq!(
                s.validate().unwrap_err().field,
                format!("feedback.input_weight[{i}]")
            );
        }
    }

    #[test]
    fn positive_definite_terminal_weight_is_accepted() {
        let s = LqrSettings {
            terminal_weight: Some([1e-3; NZ]),
            ..Default::default()
        };
        assert!(s.validate().is_ok());
        assert_eq!(s.p_bar_diagonal(), AugState::repeat(1e-3));
    }

    #[test]
    fn settings_round_trip_through_toml() {
        let d = LqrSettings::default();
        let text = toml::to_string(&d).unwrap();
        assert_eq!(toml::from_str::<LqrSettings>(&text).unwrap(), d);
        assert_eq!(toml::from_str::<LqrSettings>("").unwrap(), d);
        let s = LqrSettings {
            horizon: Some(100),
            terminal_weight: Some([2.0; NZ]),
            integrate: [true, false, false, false, false, false],
            ..d.clone()
        };
        let text = toml::to_string(&s).unwrap();
        assert_eq!(toml::from_str::<LqrSettings>(&text).unwrap(), s);
        let partial: LqrSettings = toml::from_str("dt = 0.01\ninput_weight = [2.0, 3.0]").unwrap();
        assert_eq!(
            partial,
            LqrSettings {
                dt: 0.01,
                input_weight: [2.0, 3.0],
                ..d
            }
        );
        let e = toml::from_str::<LqrSettings>("error_weigth = [1, 1, 1, 1, 1, 1]").unwrap_err();
        assert!(e.to_string().contains("error_weigth"), "{e}");
    }

    /// Prints the time of one full backward pass (run with
    /// `cargo test -p mptrack --release lqr -- --ignored --nocapture`). Asserts nothing
    /// about time: speed is measured, never tested.
    #[test]
    #[ignore]
    fn timing_report_only() {
        let settings = LqrSettings::default();
        let n = settings.horizon_steps(5.0);
        // A curving, accelerating nominal: A_fb(k) has all its nonzeros.
        let x_nom: Vec<State> = (0..=n)
            .map(|k| {
                let t = k as f64 * settings.dt;
                State::new(
                    20.0 * t,
                    0.5 * t.sin(),
                    0.1 * t.cos(),
                    0.02 * t.sin(),
                    20.0 + t,
                    0.3,
                )
            })
            .collect();
        let u_ff = vec![Input::new(0.02, 0.3); n];
        let mut lqr = Tvlqr::new(&settings, KinematicParams::default(), n).unwrap();
        let reps = 2000;
        let mut best = f64::INFINITY;
        let start = std::time::Instant::now();
        for _ in 0..reps {
            let t0 = std::time::Instant::now();
            assert!(lqr.update(&x_nom, &u_ff).is_updated());
            best = best.min(t0.elapsed().as_secs_f64());
        }
        let mean = start.elapsed().as_secs_f64() / reps as f64;
        println!(
            "TVLQR backward pass, N = {n}: mean {:.1} us, best {:.1} us",
            mean * 1e6,
            best * 1e6
        );
    }
}
