//! Discrete-time LTV models about a reference (eq. 3) and the Jacobian alternative.
//!
//! The paper's model (`Linearization::Paper`) is
//!
//! ```text
//! x(t+1) = A(t) x(t) + B u(t)
//!
//!        | 1  0  0          0              cos(th) dt            0         |
//!        | 0  1  beta v dt  0              (1-beta) sin(th) dt   0         |
//! A(t) = | 0  0  1          v dt / L       0                     0         |
//!        | 0  0  0          1 - l1 dt      0                     0         |
//!        | 0  0  0          0              1                     dt        |
//!        | 0  0  0          0              0                     1 - l2 dt |
//!
//! B = [0 0 0 l1 dt 0 0; 0 0 0 0 0 l2 dt]'
//! ```
//!
//! with `th = theta_hat(t)`, `v = v_hat(t)` taken from the (augmented) reference state and
//! `beta in [0, 1]` blending the two small-angle readings of `y' = v sin(theta)`.
//!
//! `Linearization::Jacobian` is the first-order Taylor expansion of the explicit-Euler
//! discretization of eq. 2 about `(x_r, u_r)`, with its affine term:
//! `x(t+1) = A x + B u + c`, `A = I + dt df/dx`, `B = dt df/du`,
//! `c = dt (f(x_r, u_r) - df/dx x_r - df/du u_r)`.
//!
//! # The path frame
//!
//! In the path frame ([`Frame::Path`], [`crate::path`]) the state is
//! `[sigma, d, theta_e, delta, v, alpha]` and eq. 2a-c become
//! `sigma' = v cos(theta_e) / (1 - kappa d)`, `d' = v sin(theta_e)`,
//! `theta_e' = v tan(delta) / L - kappa sigma'` ([`FrenetModel`]). Eq. 3 in this frame
//! ([`path_paper_stage`]) is the paper's `A(t)` at the path-frame reference (where
//! `theta_e` is near zero, as eq. 3 assumes) plus the first-order curvature terms of the
//! path frame at `d = 0`, `theta_e = 0`:
//!
//! ```text
//! A[sigma, d]     = kappa v dt          (sigma' = v (1 + kappa d))
//! A[theta_e, v]   = -kappa dt           (theta_e' = v delta / L - kappa v (1 + kappa d))
//! A[theta_e, d]   = -kappa^2 v dt
//! ```
//!
//! It is still linear (no affine term): on a straight path (`kappa = 0`) it is eq. 3 itself.
//! The Jacobian stage of the path frame is [`jacobian_stage`] of [`FrenetModel`].

use serde::{Deserialize, Serialize};

use crate::model::{Input, InputMatrix, KinematicParams, State, StateMatrix, VehicleModel, idx};

/// How the prediction model is obtained from the reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Linearization {
    /// Eq. 3 of the paper, with the blend coefficient `beta`.
    #[default]
    Paper,
    /// First-order Taylor expansion of the Euler-discretized eq. 2, with its affine term.
    Jacobian,
}

/// The coordinates the prediction model works in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// Along the reference's own path (Frenet coordinates, [`crate::path`]): eq. 3 holds at
    /// any heading and on curves of any length.
    #[default]
    Path,
    /// The inertial frame of the reference, as in the paper: eq. 3 assumes small headings
    /// (a road along the `s` axis); on a curve it mispredicts the lateral motion by
    /// `v (sin(theta) - beta theta - (1 - beta) sin(theta))`-type errors that grow with the
    /// heading (16 % of the lateral speed at 1.25 rad).
    World,
}

impl Frame {
    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Frame::Path => "path",
            Frame::World => "world",
        }
    }
}

/// The kinematic model of eq. 2 in path coordinates about a path of curvature
/// `kappa(sigma) = kappa + dkappa (sigma - sigma_0)` (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrenetModel {
    /// Vehicle parameters.
    pub params: KinematicParams,
    /// Path curvature at `sigma_0` \[1/m\].
    pub kappa: f64,
    /// Its slope `d kappa / d sigma` \[1/m^2\].
    pub dkappa: f64,
    /// Arc length where `kappa` holds \[m\].
    pub sigma_0: f64,
}

impl FrenetModel {
    fn kappa_at(&self, sigma: f64) -> f64 {
        self.kappa + self.dkappa * (sigma - self.sigma_0)
    }
}

impl VehicleModel for FrenetModel {
    fn derivative(&self, x: &State, u: &Input) -> State {
        let p = &self.params;
        let (d, th, delta, v) = (x[idx::Y], x[idx::THETA], x[idx::DELTA], x[idx::V]);
        let k = self.kappa_at(x[idx::S]);
        let sigma_dot = v * th.cos() / (1.0 - k * d);
        State::new(
            sigma_dot,
            v * th.sin(),
            v / p.wheelbase * delta.tan() - k * sigma_dot,
            p.steer_lag * (u[idx::DELTA_IN] - delta),
            x[idx::ALPHA],
            p.accel_lag * (u[idx::ALPHA_IN] - x[idx::ALPHA]),
        )
    }

    fn jacobian_x(&self, x: &State, _u: &Input) -> StateMatrix {
        let p = &self.params;
        let (d, th, delta, v) = (x[idx::Y], x[idx::THETA], x[idx::DELTA], x[idx::V]);
        let k = self.kappa_at(x[idx::S]);
        let (st, ct) = th.sin_cos();
        let g = 1.0 / (1.0 - k * d);
        let sigma_dot = v * ct * g;
        // d sigma' / d(sigma, d, theta_e, v)
        let ds_dsigma = sigma_dot * g * d * self.dkappa;
        let ds_dd = sigma_dot * g * k;
        let ds_dth = -v * st * g;
        let ds_dv = ct * g;
        // tan(delta) = sin(delta) / cos(delta) from one sincos: within 2 ulp of `tan`.
        let (sd, cd) = delta.sin_cos();
        let mut a = StateMatrix::zeros();
        a[(idx::S, idx::S)] = ds_dsigma;
        a[(idx::S, idx::Y)] = ds_dd;
        a[(idx::S, idx::THETA)] = ds_dth;
        a[(idx::S, idx::V)] = ds_dv;
        a[(idx::Y, idx::THETA)] = v * ct;
        a[(idx::Y, idx::V)] = st;
        a[(idx::THETA, idx::S)] = -self.dkappa * sigma_dot - k * ds_dsigma;
        a[(idx::THETA, idx::Y)] = -k * ds_dd;
        a[(idx::THETA, idx::THETA)] = -k * ds_dth;
        a[(idx::THETA, idx::DELTA)] = v / (p.wheelbase * cd * cd);
        a[(idx::THETA, idx::V)] = sd / cd / p.wheelbase - k * ds_dv;
        a[(idx::DELTA, idx::DELTA)] = -p.steer_lag;
        a[(idx::V, idx::ALPHA)] = 1.0;
        a[(idx::ALPHA, idx::ALPHA)] = -p.accel_lag;
        a
    }

    fn jacobian_u(&self, _x: &State, _u: &Input) -> InputMatrix {
        paper_b(&self.params, 1.0)
    }
}

/// One stage of an affine LTV model: `x(k+1) = a x(k) + b u(k) + c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LtvStage {
    /// `A(k)`, 6×6.
    pub a: StateMatrix,
    /// `B(k)`, 6×2.
    pub b: InputMatrix,
    /// Affine term `c(k)`, 6 (zero for eq. 3).
    pub c: State,
}

impl LtvStage {
    /// The successor state `a x + b u + c`.
    pub fn step(&self, x: &State, u: &Input) -> State {
        self.a * x + self.b * u + self.c
    }
}

/// The constant input matrix `B` of eq. 3.
pub fn paper_b(p: &KinematicParams, dt: f64) -> InputMatrix {
    let mut b = InputMatrix::zeros();
    b[(idx::DELTA, idx::DELTA_IN)] = p.steer_lag * dt;
    b[(idx::ALPHA, idx::ALPHA_IN)] = p.accel_lag * dt;
    b
}

/// `A(t)` of eq. 3 at the reference state `x_hat`.
pub(crate) fn paper_a(p: &KinematicParams, beta: f64, dt: f64, x_hat: &State) -> StateMatrix {
    let (th, v) = (x_hat[idx::THETA], x_hat[idx::V]);
    let mut a = StateMatrix::identity();
    a[(idx::S, idx::V)] = th.cos() * dt;
    a[(idx::Y, idx::THETA)] = beta * v * dt;
    a[(idx::Y, idx::V)] = (1.0 - beta) * th.sin() * dt;
    a[(idx::THETA, idx::DELTA)] = v * dt / p.wheelbase;
    a[(idx::DELTA, idx::DELTA)] = 1.0 - p.steer_lag * dt;
    a[(idx::V, idx::ALPHA)] = dt;
    a[(idx::ALPHA, idx::ALPHA)] = 1.0 - p.accel_lag * dt;
    a
}

/// The paper's stage at `x_hat`: `(A(t), B, 0)`.
pub fn paper_stage(p: &KinematicParams, beta: f64, dt: f64, x_hat: &State) -> LtvStage {
    LtvStage {
        a: paper_a(p, beta, dt, x_hat),
        b: paper_b(p, dt),
        c: State::zeros(),
    }
}

/// Eq. 3 in the path frame at the path-frame reference state `x_hat` on a path of curvature
/// `kappa` \[1/m\] there (module doc): `(A(t), B, 0)`.
pub fn path_paper_stage(
    p: &KinematicParams,
    beta: f64,
    dt: f64,
    x_hat: &State,
    kappa: f64,
) -> LtvStage {
    let mut st = paper_stage(p, beta, dt, x_hat);
    let v = x_hat[idx::V];
    st.a[(idx::S, idx::Y)] = kappa * v * dt;
    st.a[(idx::THETA, idx::V)] = -kappa * dt;
    st.a[(idx::THETA, idx::Y)] = -kappa * kappa * v * dt;
    st
}

/// The Euler-Taylor stage of `model` about `(x_r, u_r)`.
pub fn jacobian_stage<M: VehicleModel + ?Sized>(
    model: &M,
    dt: f64,
    x_r: &State,
    u_r: &Input,
) -> LtvStage {
    let jx = model.jacobian_x(x_r, u_r);
    let ju = model.jacobian_u(x_r, u_r);
    let f = model.derivative(x_r, u_r);
    LtvStage {
        a: StateMatrix::identity() + jx * dt,
        b: ju * dt,
        c: (f - jx * x_r - ju * u_r) * dt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{KinematicModel, integrate::euler_step};

    /// Both forms are exact rearrangements of floating-point sums of a few terms of size
    /// ~20 (speed × 1): agreement to a few ulps of 20.
    const ARITH_TOL: f64 = 1e-12;

    #[test]
    fn paper_a_reduces_to_euler_on_lag_and_speed_rows() {
        let p = KinematicParams::default();
        let m = KinematicModel::new(p);
        let x = State::new(1.0, 2.0, 0.0, 0.0, 20.0, 0.5);
        let u = Input::new(0.05, 1.0);
        let st = paper_stage(&p, 0.5, 0.1, &x);
        let lin = st.step(&x, &u);
        let eul = euler_step(&m, &x, &u, 0.1);
        // At theta = delta = 0 the only nonlinear terms vanish: eq. 3 equals Euler exactly.
        assert!((lin - eul).amax() < ARITH_TOL, "{}", (lin - eul).amax());
    }

    /// Central differences with step h on functions of size ~20 with third derivatives
    /// ~1: truncation h^2 ~ 1e-10 plus rounding 20 eps / h ~ 1e-9.
    const FD_TOL: f64 = 1e-6;

    #[test]
    fn frenet_jacobians_match_finite_differences() {
        let m = FrenetModel {
            params: KinematicParams::default(),
            kappa: 0.012,
            dkappa: -3e-4,
            sigma_0: 40.0,
        };
        let x = State::new(42.0, 0.7, 0.08, 0.03, 18.0, -0.5);
        let u = Input::new(0.05, 1.0);
        let jx = m.jacobian_x(&x, &u);
        let h = 1e-5;
        for j in 0..6 {
            let mut xp = x;
            let mut xm = x;
            xp[j] += h;
            xm[j] -= h;
            let col = (m.derivative(&xp, &u) - m.derivative(&xm, &u)) / (2.0 * h);
            for i in 0..6 {
                assert!(
                    (jx[(i, j)] - col[i]).abs() < FD_TOL,
                    "({i},{j}): {} vs {}",
                    jx[(i, j)],
                    col[i]
                );
            }
        }
    }

    #[test]
    fn path_paper_stage_is_the_linearised_frenet_model_on_the_path() {
        // At d = theta_e = delta = 0 the path-frame eq. 3 (beta = 1) equals the Euler-Taylor
        // stage of the Frenet model in every entry except the lag-free identities they share.
        let p = KinematicParams::default();
        let kappa = 0.01;
        let m = FrenetModel {
            params: p,
            kappa,
            dkappa: 0.0,
            sigma_0: 0.0,
        };
        let x = State::new(5.0, 0.0, 0.0, 0.0, 20.0, 0.0);
        let jac = jacobian_stage(&m, 0.1, &x, &Input::zeros());
        let pap = path_paper_stage(&p, 1.0, 0.1, &x, kappa);
        assert!((jac.a - pap.a).amax() < ARITH_TOL, "{}", jac.a - pap.a);
        assert!((jac.b - pap.b).amax() < ARITH_TOL);
        // The Jacobian's affine term carries the curvature drift -kappa v dt of theta_e
        // that eq. 3 expresses through A[theta_e, v] v instead.
        assert!((jac.c[idx::THETA] - 0.0).abs() < ARITH_TOL, "{}", jac.c);
    }

    #[test]
    fn path_paper_stage_on_a_straight_path_is_eq_3() {
        let p = KinematicParams::default();
        let x = State::new(5.0, 0.3, 0.02, 0.01, 20.0, 0.1);
        assert_eq!(
            path_paper_stage(&p, 0.5, 0.1, &x, 0.0),
            paper_stage(&p, 0.5, 0.1, &x)
        );
    }

    #[test]
    fn jacobian_stage_is_exact_at_the_linearization_point() {
        let m = KinematicModel::default();
        let x = State::new(1.0, -2.0, 0.4, 0.03, 18.0, -0.5);
        let u = Input::new(0.05, 1.0);
        let st = jacobian_stage(&m, 0.1, &x, &u);
        let diff = st.step(&x, &u) - euler_step(&m, &x, &u, 0.1);
        assert!(diff.amax() < ARITH_TOL, "{}", diff.amax());
    }
}
