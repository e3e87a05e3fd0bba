//! An Autoware-style lateral linear MPC (kinematic bicycle with steering lag in path-error
//! coordinates), solved every feedback step by our QP solver, plus the PID speed loop.
//!
//! The design follows the "kinematics model with steering delay" of the Autoware.Universe
//! `mpc_lateral_controller` documentation: the state is the lateral error, the heading
//! error and the steering angle against the reference path, the steering follows its
//! command through a first-order lag, and the model is linearised about the reference
//! curvature. (The code is ours; nothing is taken from Autoware's sources.) With the rear
//! axle's lateral error `e_y` (closest point of the rear-axle path, positive to the left),
//! heading error `e_psi = theta - theta_path`, steering angle `delta`, command `u =
//! delta_in`, speed `v_k`, path curvature `kappa_k`, `delta_r,k = atan(L kappa_k)`,
//! `lambda = [vehicle] steer_lag` and `c_k = cos(delta_r,k)`:
//!
//! ```text
//! e_y'   = v sin(e_psi)                       ~ v e_psi
//! e_psi' = v tan(delta) / L - v kappa         ~ v / (L c^2) delta - v delta_r / (L c^2)
//! delta' = lambda (u - delta)
//!
//! x' = A_k x + B u + w_k,   x = [e_y, e_psi, delta]
//! A_k = [[0, v_k, 0], [0, 0, v_k / (L c_k^2)], [0, 0, -lambda]],  B = [0, 0, lambda]',
//! w_k = [0, -v_k delta_r,k / (L c_k^2), 0]'
//! ```
//!
//! (first order in the errors; the `kappa^2 e_y` term of the curvilinear frame is dropped).
//! Each stage is discretised with the bilinear (Tustin) transform over the prediction step
//! `dt`: `A_d = M^-1 (I + dt/2 A)`, `b_d = M^-1 B dt`, `w_d = M^-1 w dt`, `M = I - dt/2 A`.
//! Stage `k` uses the reference at time `t_p + k dt`, `t_p` the reference time of the
//! closest point: its speed `v_k` and the path curvature there. The cost over the horizon
//! `N` is
//!
//! ```text
//! J = sum_{k=1..N-1} (q_y e_y,k^2 + q_psi e_psi,k^2) + q_y,N e_y,N^2 + q_psi,N e_psi,N^2
//!   + sum_{k=0..N-1} r_u (u_k - delta_r,k)^2 + r_rate ((u_k - u_{k-1}) / dt)^2
//! ```
//!
//! with `u_{-1}` the previous command, subject to the input box `delta_in_min <= u_k <=
//! delta_in_max` and the steering-rate box `|u_k - u_{k-1}| <= rate_max dt` (`dt_fb`,
//! the feedback step, for `k = 0`: the first move happens within one feedback step).
//! The prediction `x_k = x_free,k + sum_{j<k} G_{k,j} u_j` (`G_{k,j} = A_d,k-1 ... A_d,j+1
//! b_d,j`) is condensed into a dense QP in `U = [u_0, ..., u_{N-1}]` (`P = 2H`, `q = 2f`),
//! strictly convex because `r_rate > 0` makes the difference operator positive definite.
//! It is solved every feedback step by [`GoldfarbIdnani`], warm-started from the previous
//! active set, and `u_0` is applied. A solve that is not `Solved` keeps the previous
//! steering command and is counted; the QP report is in [`StepOutput::solve`] (time:
//! condensing + solve). The speed loop is [`super::speed`].
//!
//! # Memory
//! [`LateralMpc::new`] allocates every buffer; [`Controller::step`] allocates nothing.

use std::time::Instant;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::{BaselineSettings, Common, Path, Setup};
use crate::control::step::{Controller, StepOutput};
use crate::error::{Error, SettingsError, non_negative, positive};
use crate::model::{State, idx};
use crate::qp::gi::GoldfarbIdnani;
use crate::qp::{ActiveSet, DenseQp, QpSolver, SolveStatus};
use crate::reference::{Reference, wrap_angle};

/// Largest horizon accepted (the dense QP grows as `N^2`).
pub const MAX_HORIZON: usize = 200;

/// `[baseline.lateral_mpc]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LateralMpcSettings {
    /// Prediction step `dt` \[s\]. Default 0.1.
    pub dt: f64,
    /// Horizon `N` (steps). Default 30 (3 s: about twelve steering time constants).
    pub horizon: usize,
    /// Weight `q_y` on the lateral error [1/m^2]. Default 1.0.
    pub lateral_weight: f64,
    /// Weight `q_psi` on the heading error [1/rad^2]. Default 1.0.
    pub heading_weight: f64,
    /// Weight `r_rate` on the command rate `((u_k - u_{k-1}) / dt)^2` [s^2/rad^2].
    /// Default 0.1; must be positive (it makes the QP strictly convex).
    pub steer_rate_weight: f64,
    /// Weight `r_u` on the command's deviation from the reference steering `(u_k -
    /// delta_r,k)^2` [1/rad^2]. Default 0.
    pub input_weight: f64,
    /// Terminal weight `q_y,N` on the lateral error [1/m^2]. Default 10.
    pub terminal_lateral_weight: f64,
    /// Terminal weight `q_psi,N` on the heading error [1/rad^2]. Default 10.
    pub terminal_heading_weight: f64,
    /// Largest command rate `rate_max` [rad/s]. Default 0.6 (the plant's default steering
    /// rate limit, `[plant] max_steer_rate`).
    pub steer_rate_limit: f64,
}

impl Default for LateralMpcSettings {
    fn default() -> Self {
        Self {
            dt: 0.1,
            horizon: 30,
            lateral_weight: 1.0,
            heading_weight: 1.0,
            steer_rate_weight: 0.1,
            input_weight: 0.0,
            terminal_lateral_weight: 10.0,
            terminal_heading_weight: 10.0,
            steer_rate_limit: 0.6,
        }
    }
}

impl LateralMpcSettings {
    /// Checks the fields; errors name `baseline.lateral_mpc.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let f = |n: &str| format!("baseline.lateral_mpc.{n}");
        positive(f("dt"), self.dt)?;
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return Err(SettingsError::new(
                f("horizon"),
                format!("must be in 1..={MAX_HORIZON}, got {}", self.horizon),
            ));
        }
        non_negative(f("lateral_weight"), self.lateral_weight)?;
        non_negative(f("heading_weight"), self.heading_weight)?;
        positive(f("steer_rate_weight"), self.steer_rate_weight)?;
        non_negative(f("input_weight"), self.input_weight)?;
        non_negative(f("terminal_lateral_weight"), self.terminal_lateral_weight)?;
        non_negative(f("terminal_heading_weight"), self.terminal_heading_weight)?;
        positive(f("steer_rate_limit"), self.steer_rate_limit)
    }
}

/// The lateral MPC + PID.
pub struct LateralMpc {
    s: LateralMpcSettings,
    common: Common,
    /// The rear-axle path.
    path: Path,
    /// `lambda`, the model's steering response coefficient [1/s].
    lambda: f64,
    /// `A_d,k`, 3×3 per stage, `k = 0..N`.
    ad: Vec<Matrix3<f64>>,
    /// `b_d,k`, 3 per stage.
    bd: Vec<Vector3<f64>>,
    /// `w_d,k`, 3 per stage.
    wd: Vec<Vector3<f64>>,
    /// `delta_r,k` \[rad\] per stage.
    delta_r: Vec<f64>,
    /// Free response `x_free,k`, `k = 0..=N`.
    x_free: Vec<Vector3<f64>>,
    /// `G_{k,j}` at `k N + j` (`x_{k+1}` per `u_j`, `j <= k`), N×N blocks of 3.
    g: Vec<Vector3<f64>>,
    /// The condensed QP (n = N, m = N rate rows).
    qp: DenseQp,
    solver: GoldfarbIdnani,
    /// Active set of the last solution (warm start).
    warm: ActiveSet,
    has_warm: bool,
    /// Initial error state `[e_y, e_psi, delta]` of the last step.
    x0: Vector3<f64>,
    failures: usize,
}

impl std::fmt::Debug for LateralMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LateralMpc")
            .field("settings", &self.s)
            .field("failures", &self.failures)
            .finish_non_exhaustive()
    }
}

impl LateralMpc {
    /// Sets up the controller on `reference` (which must cover the run plus one horizon)
    /// and allocates every buffer.
    pub fn new(
        settings: &BaselineSettings,
        setup: &Setup,
        reference: Reference,
    ) -> Result<Self, Error> {
        let s = settings.lateral_mpc;
        s.validate()?;
        let n = s.horizon;
        let path = Path::rear(&reference);
        let mut qp = DenseQp::zeros(n, n);
        for k in 0..n {
            qp.lb[k] = setup.u_min[idx::DELTA_IN];
            qp.ub[k] = setup.u_max[idx::DELTA_IN];
            qp.a[(k, k)] = 1.0;
            if k > 0 {
                qp.a[(k, k - 1)] = -1.0;
                qp.l[k] = -s.steer_rate_limit * s.dt;
                qp.u[k] = s.steer_rate_limit * s.dt;
            }
        }
        Ok(Self {
            common: Common::new(setup, settings.speed, reference)?,
            path,
            lambda: setup.vehicle.steer_lag,
            ad: vec![Matrix3::zeros(); n],
            bd: vec![Vector3::zeros(); n],
            wd: vec![Vector3::zeros(); n],
            delta_r: vec![0.0; n],
            x_free: vec![Vector3::zeros(); n + 1],
            g: vec![Vector3::zeros(); n * n],
            qp,
            solver: GoldfarbIdnani::new(n, n),
            warm: ActiveSet {
                bounds: vec![0; n],
                rows: vec![0; n],
            },
            has_warm: false,
            x0: Vector3::zeros(),
            failures: 0,
            s,
        })
    }

    /// The QP of the last step.
    pub fn qp(&self) -> &DenseQp {
        &self.qp
    }

    /// The last solution `U = [u_0, ..., u_{N-1}]` \[rad\].
    pub fn solution(&self) -> &[f64] {
        self.solver.x()
    }

    /// The initial error state `[e_y, e_psi, delta]` of the last step.
    pub fn error_state(&self) -> Vector3<f64> {
        self.x0
    }

    /// Solves that did not return `Solved`.
    pub fn failures(&self) -> usize {
        self.failures
    }

    /// Fills the stage matrices for the reference from time `t_p`.
    fn linearize(&mut self, t_p: f64) {
        let (dt, l, lambda) = (self.s.dt, self.common.wheelbase, self.lambda);
        let i3 = Matrix3::identity();
        for k in 0..self.s.horizon {
            let tk = t_p + k as f64 * dt;
            let v = self.common.reference.sample(tk)[idx::V];
            let kappa = self.path.curvature_at_time(tk);
            let dr = (l * kappa).atan();
            let c = dr.cos();
            let a23 = v / (l * c * c);
            let a = Matrix3::new(0.0, v, 0.0, 0.0, 0.0, a23, 0.0, 0.0, -lambda);
            let b = Vector3::new(0.0, 0.0, lambda);
            let w = Vector3::new(0.0, -a23 * dr, 0.0);
            let m = i3 - a * (0.5 * dt);
            // M is upper triangular with diagonal (1, 1, 1 + lambda dt / 2): invertible.
            let mi = m.try_inverse().unwrap_or(i3);
            self.ad[k] = mi * (i3 + a * (0.5 * dt));
            self.bd[k] = mi * b * dt;
            self.wd[k] = mi * w * dt;
            self.delta_r[k] = dr;
        }
    }

    /// Condenses the problem from `x0` with previous command `u_prev` into `self.qp`.
    fn condense(&mut self, u_prev: f64) {
        let n = self.s.horizon;
        let s = &self.s;
        self.x_free[0] = self.x0;
        for k in 0..n {
            self.x_free[k + 1] = self.ad[k] * self.x_free[k] + self.wd[k];
            for j in 0..k {
                self.g[k * n + j] = self.ad[k] * self.g[(k - 1) * n + j];
            }
            self.g[k * n + k] = self.bd[k];
        }
        // Weight of x_{k+1}: stage weights, terminal at k + 1 = N.
        let weight = |k: usize| {
            if k + 1 == n {
                (s.terminal_lateral_weight, s.terminal_heading_weight)
            } else {
                (s.lateral_weight, s.heading_weight)
            }
        };
        let rho = s.steer_rate_weight / (s.dt * s.dt);
        for i in 0..n {
            for j in 0..=i {
                let mut h = 0.0;
                for k in i..n {
                    let (wy, wp) = weight(k);
                    let (gi, gj) = (&self.g[k * n + i], &self.g[k * n + j]);
                    h += wy * gi[0] * gj[0] + wp * gi[1] * gj[1];
                }
                self.qp.p[(i, j)] = 2.0 * h;
                self.qp.p[(j, i)] = 2.0 * h;
            }
            let mut f = -s.input_weight * self.delta_r[i];
            for k in i..n {
                let (wy, wp) = weight(k);
                let (gi, xf) = (&self.g[k * n + i], &self.x_free[k + 1]);
                f += wy * gi[0] * xf[0] + wp * gi[1] * xf[1];
            }
            self.qp.q[i] = 2.0 * f;
            self.qp.p[(i, i)] += 2.0 * (s.input_weight + rho);
            if i > 0 {
                self.qp.p[(i - 1, i - 1)] += 2.0 * rho;
                self.qp.p[(i, i - 1)] -= 2.0 * rho;
                self.qp.p[(i - 1, i)] -= 2.0 * rho;
            }
        }
        self.qp.q[0] -= 2.0 * rho * u_prev;
        // The first move happens within one feedback step.
        let du0 = s.steer_rate_limit * self.common.dt;
        self.qp.l[0] = u_prev - du0;
        self.qp.u[0] = u_prev + du0;
    }
}

impl Controller for LateralMpc {
    fn dt(&self) -> f64 {
        self.common.dt
    }

    fn step(&mut self, t: f64, y: &State) -> StepOutput {
        let x = self.common.estimate(y);
        let started = Instant::now();
        let proj = self.path.project([x[idx::S], x[idx::Y]]);
        self.x0 = Vector3::new(
            proj.lat,
            wrap_angle(x[idx::THETA] - proj.theta),
            x[idx::DELTA],
        );
        let u_prev = self.common.u_last[idx::DELTA_IN];
        self.linearize(proj.t);
        self.condense(u_prev);
        let warm = if self.has_warm {
            Some(&self.warm)
        } else {
            None
        };
        let mut info = self.solver.solve(&self.qp, warm);
        info.solve_time = started.elapsed();
        let delta = if info.status == SolveStatus::Solved {
            self.solver.active_set(&mut self.warm);
            self.has_warm = true;
            self.solver.x()[0]
        } else {
            self.failures += 1;
            self.has_warm = false;
            u_prev
        };
        self.common
            .steer(t, x, delta, proj.t, proj.kappa, Some(info))
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{arc_reference, setup};
    use super::*;

    /// Rounding of the condensed products of O(1) numbers over N = 30 stages.
    const PRED_TOL: f64 = 1e-10;

    #[test]
    fn condensed_prediction_equals_stage_by_stage_simulation() {
        let reference = arc_reference(20.0, 80.0, 0.1, 200);
        let mut c = LateralMpc::new(&BaselineSettings::default(), &setup(), reference).unwrap();
        c.x0 = Vector3::new(0.3, -0.02, 0.01);
        c.linearize(1.0);
        c.condense(0.0);
        let n = c.s.horizon;
        let u: Vec<f64> = (0..n).map(|k| 0.03 * (0.3 * k as f64).sin()).collect();
        let mut x = c.x0;
        for k in 0..n {
            x = c.ad[k] * x + c.bd[k] * u[k] + c.wd[k];
            let mut pred = c.x_free[k + 1];
            for j in 0..=k {
                pred += c.g[k * n + j] * u[j];
            }
            assert!((pred - x).amax() < PRED_TOL, "stage {}", k + 1);
        }
    }

    #[test]
    fn straight_reference_with_zero_error_gives_zero_steering() {
        let reference = arc_reference(20.0, f64::INFINITY, 0.1, 300);
        let mut c = LateralMpc::new(&BaselineSettings::default(), &setup(), reference).unwrap();
        for k in 0..100 {
            let t = 0.02 * k as f64;
            let out = c.step(t, &State::new(20.0 * t, 0.0, 0.0, 0.0, 20.0, 0.0));
            assert_eq!(out.solve.unwrap().status, SolveStatus::Solved);
            assert!(out.u_cmd[0].abs() < PRED_TOL, "step {k}: {}", out.u_cmd[0]);
        }
    }

    #[test]
    fn bad_horizon_is_named() {
        let s = LateralMpcSettings {
            horizon: 0,
            ..Default::default()
        };
        assert_eq!(
            s.validate().unwrap_err().field,
            "baseline.lateral_mpc.horizon"
        );
    }
}
