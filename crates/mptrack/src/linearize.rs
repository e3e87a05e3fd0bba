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
pub fn paper_a(p: &KinematicParams, beta: f64, dt: f64, x_hat: &State) -> StateMatrix {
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
