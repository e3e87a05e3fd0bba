//! Vehicle models: the paper's kinematic model with actuator lags (eq. 2).
//!
//! State and input (SI units, radians):
//!
//! ```text
//! x = [s, y, theta, delta, v, alpha]      u = [delta_in, alpha_in]
//!
//! s'     = v cos(theta)                   (2a)  [m/s]
//! y'     = v sin(theta)                   (2b)  [m/s]
//! theta' = v / L tan(delta)               (2c)  [rad/s]
//! delta' = -lambda_1 delta + lambda_1 delta_in   (2d)  [rad/s]
//! v'     = alpha                          (2e)  [m/s^2]
//! alpha' = -lambda_2 alpha + lambda_2 alpha_in   (2f)  [m/s^3]
//! ```
//!
//! `s, y, theta` is the pose of the rear-axle centre in an inertial frame, `delta` the
//! (road-wheel) steering angle, `v` the longitudinal speed, `alpha` the longitudinal
//! acceleration; `L` is the wheelbase and `lambda_1, lambda_2 > 0` the response
//! coefficients of the first-order steering and acceleration lags.
//!
//! Models sit behind [`VehicleModel`] so that other dynamics can replace eq. 2 (the paper:
//! "can be easily adapted to different dynamic vehicle models"); everything downstream uses
//! the derivative and its analytic Jacobians only.

pub mod integrate;

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::error::{SettingsError, positive};

/// Number of states, `dim(x)`.
pub const NX: usize = 6;
/// Number of inputs, `dim(u)`.
pub const NU: usize = 2;

/// Vehicle state `x = [s, y, theta, delta, v, alpha]` (m, m, rad, rad, m/s, m/s^2).
pub type State = SVector<f64, NX>;
/// Input `u = [delta_in, alpha_in]` (rad, m/s^2).
pub type Input = SVector<f64, NU>;
/// A 6×6 state matrix (`A`, Jacobians).
pub type StateMatrix = SMatrix<f64, NX, NX>;
/// A 6×2 input matrix (`B`).
pub type InputMatrix = SMatrix<f64, NX, NU>;

/// Indices of the state components.
pub mod idx {
    /// Longitudinal position `s` \[m\].
    pub const S: usize = 0;
    /// Lateral position `y` \[m\].
    pub const Y: usize = 1;
    /// Heading `theta` \[rad\].
    pub const THETA: usize = 2;
    /// Steering angle `delta` \[rad\].
    pub const DELTA: usize = 3;
    /// Speed `v` [m/s].
    pub const V: usize = 4;
    /// Acceleration `alpha` [m/s^2].
    pub const ALPHA: usize = 5;
    /// Names of the state components, in order (also the CSV column names).
    pub const NAMES: [&str; super::NX] = ["s", "y", "theta", "delta", "v", "alpha"];
    /// Steering input `delta_in` \[rad\].
    pub const DELTA_IN: usize = 0;
    /// Acceleration input `alpha_in` [m/s^2].
    pub const ALPHA_IN: usize = 1;
    /// Names of the input components (also the CSV column names).
    pub const INPUT_NAMES: [&str; super::NU] = ["delta_in", "alpha_in"];
}

/// A continuous-time vehicle model `x' = f(x, u)` with analytic Jacobians.
pub trait VehicleModel {
    /// The state derivative `f(x, u)`.
    fn derivative(&self, x: &State, u: &Input) -> State;
    /// `df/dx` at `(x, u)`.
    fn jacobian_x(&self, x: &State, u: &Input) -> StateMatrix;
    /// `df/du` at `(x, u)`.
    fn jacobian_u(&self, x: &State, u: &Input) -> InputMatrix;
}

/// Parameters of the kinematic model of eq. 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KinematicParams {
    /// Wheelbase `L` \[m\]. Default 2.8.
    pub wheelbase: f64,
    /// Steering response coefficient `lambda_1` [1/s]. Default 4.0.
    pub steer_lag: f64,
    /// Acceleration response coefficient `lambda_2` [1/s]. Default 2.5.
    pub accel_lag: f64,
    /// Dead time of the steering command \[s\] the controller compensates: a command sent
    /// at `t` acts from `t + steer_delay`. In `[0, MAX_DELAY]`. Default 0 (the paper's model).
    pub steer_delay: f64,
    /// Dead time of the acceleration command \[s\], likewise. Default 0.
    pub accel_delay: f64,
    /// Largest steering rate `|delta'|` the car's actuator delivers \[rad/s\] (at the road
    /// wheels; real steering systems: 0.3-0.6 rad/s), or `inf` (the paper's model, where
    /// the lag alone limits the rate). The trajectory optimization keeps the rate of the
    /// lag, `lambda_1 |delta_in - delta|`, within it less `controller.steer_rate_headroom`
    /// at every step of the plan, and the feedback limits every command so that the lag's
    /// rate from the predicted steering angle stays within it (docs/robustness.md). In
    /// `(0, MAX_STEER_RATE]`, or `inf`. Default `inf`: set it to your car's.
    pub max_steer_rate: f64,
    /// Rear-axle slip per lateral acceleration `D_r` \[rad/(m/s^2)\]: on tyres the rear axle
    /// moves at the angle `D_r a_y` outside its heading (a kinematic model's is 0), so a car
    /// on its nominal path points `D_r a_y` into the turn. The feedback takes the nominal's
    /// heading as `theta_nom + D_r v^2 tan(delta_nom) / L`, so that the slip is not
    /// corrected away with a lateral offset (docs/robustness.md). For a tyre of cornering
    /// stiffness `C_r = k F_z`, `D_r = 1 / (k g)` (BMW 320i: k = 21.9 1/rad gives 0.0047).
    /// In `[0, 0.1]`. Default 0 (the paper's kinematic model).
    pub rear_slip_compliance: f64,
}

/// Largest `vehicle.max_steer_rate` \[rad/s\] (about 3 turns of a 15:1 steering wheel per
/// second).
pub const MAX_STEER_RATE: f64 = 10.0;

/// Largest dead time a model or plant accepts \[s\] (real actuators: 0.05-0.15 s).
pub const MAX_DELAY: f64 = 1.0;

impl Default for KinematicParams {
    fn default() -> Self {
        Self {
            wheelbase: 2.8,
            steer_lag: 4.0,
            accel_lag: 2.5,
            steer_delay: 0.0,
            accel_delay: 0.0,
            max_steer_rate: f64::INFINITY,
            rear_slip_compliance: 0.0,
        }
    }
}

impl KinematicParams {
    /// Checks that every parameter is finite and positive.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("vehicle.wheelbase", self.wheelbase)?;
        crate::error::in_range("vehicle.wheelbase", self.wheelbase, 0.0, MAX_WHEELBASE)?;
        positive("vehicle.steer_lag", self.steer_lag)?;
        positive("vehicle.accel_lag", self.accel_lag)?;
        delay("vehicle.steer_delay", self.steer_delay)?;
        delay("vehicle.accel_delay", self.accel_delay)?;
        crate::error::in_range(
            "vehicle.rear_slip_compliance",
            self.rear_slip_compliance,
            0.0,
            0.1,
        )?;
        let r = self.max_steer_rate;
        if r != f64::INFINITY && !(r > 0.0 && r <= MAX_STEER_RATE) {
            return Err(SettingsError::new(
                "vehicle.max_steer_rate",
                format!("must be in (0, {MAX_STEER_RATE}] rad/s, or inf (no limit), got {r}"),
            )
            .with_value(r));
        }
        Ok(())
    }
}

/// Largest wheelbase `L` of the model and of the plant \[m\] (a road vehicle's is below
/// 20 m; beyond, a typo).
pub const MAX_WHEELBASE: f64 = 100.0;

/// Checks a dead time: finite, in `[0, MAX_DELAY]` \[s\].
pub fn delay(field: &str, d: f64) -> Result<(), SettingsError> {
    crate::error::non_negative(field, d)?;
    if d > MAX_DELAY {
        return Err(SettingsError::new(
            field,
            format!("must be at most {MAX_DELAY} s, got {d}"),
        ));
    }
    Ok(())
}

/// The kinematic bicycle model with first-order actuator lags (eq. 2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KinematicModel {
    /// Model parameters.
    pub params: KinematicParams,
}

impl KinematicModel {
    /// A model with the given parameters.
    pub fn new(params: KinematicParams) -> Self {
        Self { params }
    }
}

impl VehicleModel for KinematicModel {
    fn derivative(&self, x: &State, u: &Input) -> State {
        let p = &self.params;
        let (theta, delta, v, alpha) = (x[idx::THETA], x[idx::DELTA], x[idx::V], x[idx::ALPHA]);
        State::new(
            v * theta.cos(),
            v * theta.sin(),
            v / p.wheelbase * delta.tan(),
            p.steer_lag * (u[idx::DELTA_IN] - delta),
            alpha,
            p.accel_lag * (u[idx::ALPHA_IN] - alpha),
        )
    }

    fn jacobian_x(&self, x: &State, _u: &Input) -> StateMatrix {
        let p = &self.params;
        let (theta, delta, v) = (x[idx::THETA], x[idx::DELTA], x[idx::V]);
        let (st, ct) = theta.sin_cos();
        let cd = delta.cos();
        let mut a = StateMatrix::zeros();
        a[(idx::S, idx::THETA)] = -v * st;
        a[(idx::S, idx::V)] = ct;
        a[(idx::Y, idx::THETA)] = v * ct;
        a[(idx::Y, idx::V)] = st;
        a[(idx::THETA, idx::DELTA)] = v / (p.wheelbase * cd * cd);
        a[(idx::THETA, idx::V)] = delta.tan() / p.wheelbase;
        a[(idx::DELTA, idx::DELTA)] = -p.steer_lag;
        a[(idx::V, idx::ALPHA)] = 1.0;
        a[(idx::ALPHA, idx::ALPHA)] = -p.accel_lag;
        a
    }

    fn jacobian_u(&self, _x: &State, _u: &Input) -> InputMatrix {
        let mut b = InputMatrix::zeros();
        b[(idx::DELTA, idx::DELTA_IN)] = self.params.steer_lag;
        b[(idx::ALPHA, idx::ALPHA_IN)] = self.params.accel_lag;
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central differences with step h have truncation error O(h^2 f''') ~ 1e-10 and
    /// rounding error O(eps |f| / h) ~ 1e-10 for h = 1e-5 at these magnitudes.
    const FD_TOL: f64 = 1e-6;

    #[test]
    fn straight_constant_speed_has_zero_heading_rate() {
        let m = KinematicModel::default();
        let x = State::new(0.0, 0.0, 0.0, 0.0, 20.0, 0.0);
        let d = m.derivative(&x, &Input::zeros());
        assert_eq!(d, State::new(20.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn jacobians_match_central_differences() {
        let m = KinematicModel::default();
        let x = State::new(3.0, -1.0, 0.3, 0.05, 17.0, -0.7);
        let u = Input::new(0.02, 1.1);
        let (ja, jb) = (m.jacobian_x(&x, &u), m.jacobian_u(&x, &u));
        let h = 1e-5;
        for j in 0..NX {
            let mut e = State::zeros();
            e[j] = h;
            let fd = (m.derivative(&(x + e), &u) - m.derivative(&(x - e), &u)) / (2.0 * h);
            for i in 0..NX {
                assert!((fd[i] - ja[(i, j)]).abs() < FD_TOL, "A[{i},{j}]");
            }
        }
        for j in 0..NU {
            let mut e = Input::zeros();
            e[j] = h;
            let fd = (m.derivative(&x, &(u + e)) - m.derivative(&x, &(u - e))) / (2.0 * h);
            for i in 0..NX {
                assert!((fd[i] - jb[(i, j)]).abs() < FD_TOL, "B[{i},{j}]");
            }
        }
    }

    #[test]
    fn validate_names_the_field() {
        let p = KinematicParams {
            steer_lag: 0.0,
            ..Default::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "vehicle.steer_lag");
    }
}
