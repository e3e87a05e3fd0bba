//! Time integration of a [`VehicleModel`] under a zero-order hold of the input.
//!
//! Fixed-step explicit Euler and classical Runge-Kutta 4, and the adaptive embedded
//! Dormand-Prince 5(4) pair (with the FSAL property and the standard error norm
//! `sqrt(mean((err_i / (atol + rtol max(|x_i|, |x_new_i|)))^2))`) for baseline solutions.

use serde::{Deserialize, Serialize};

use super::{Input, State, VehicleModel};

/// Fixed-step integration schemes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Explicit (forward) Euler, first order.
    Euler,
    /// Classical Runge-Kutta, fourth order.
    #[default]
    Rk4,
}

/// One explicit Euler step: `x + dt f(x, u)`.
pub fn euler_step<M: VehicleModel + ?Sized>(m: &M, x: &State, u: &Input, dt: f64) -> State {
    x + m.derivative(x, u) * dt
}

/// One classical RK4 step of length `dt` with `u` held constant.
pub fn rk4_step<M: VehicleModel + ?Sized>(m: &M, x: &State, u: &Input, dt: f64) -> State {
    let k1 = m.derivative(x, u);
    let k2 = m.derivative(&(x + k1 * (0.5 * dt)), u);
    let k3 = m.derivative(&(x + k2 * (0.5 * dt)), u);
    let k4 = m.derivative(&(x + k3 * dt), u);
    x + (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0)
}

/// One step of the chosen fixed-step scheme.
pub fn step<M: VehicleModel + ?Sized>(
    m: &M,
    integrator: Integrator,
    x: &State,
    u: &Input,
    dt: f64,
) -> State {
    match integrator {
        Integrator::Euler => euler_step(m, x, u, dt),
        Integrator::Rk4 => rk4_step(m, x, u, dt),
    }
}

/// Tolerances and limits of the adaptive integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveSettings {
    /// Relative tolerance. Default 1e-10.
    pub rtol: f64,
    /// Absolute tolerance. Default 1e-12.
    pub atol: f64,
    /// Largest number of accepted plus rejected steps per call. Default 100 000.
    pub max_steps: usize,
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        Self {
            rtol: 1e-10,
            atol: 1e-12,
            max_steps: 100_000,
        }
    }
}

/// Statistics of one adaptive integration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AdaptiveStats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
}

/// The adaptive integration did not reach the end of the interval.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("adaptive integration stopped at t = {t} after {steps} steps (step size {h})")]
pub struct AdaptiveFailure {
    /// Time reached, relative to the start of the interval \[s\].
    pub t: f64,
    /// Steps taken.
    pub steps: usize,
    /// Last step size tried \[s\].
    pub h: f64,
}

// Dormand-Prince 5(4) tableau (Dormand & Prince 1980); the nodes c_i are not needed
// because the input is held constant (autonomous right-hand side).
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Error coefficients: fifth-order weights minus the embedded fourth-order ones.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Integrates `x' = f(x, u)` with `u` held constant over `[0, duration]` with the adaptive
/// Dormand-Prince 5(4) pair, landing exactly on `duration`.
pub fn dopri5<M: VehicleModel + ?Sized>(
    m: &M,
    x0: &State,
    u: &Input,
    duration: f64,
    settings: &AdaptiveSettings,
    stats: &mut AdaptiveStats,
) -> Result<State, AdaptiveFailure> {
    let mut x = *x0;
    let mut t = 0.0;
    if duration <= 0.0 {
        return Ok(x);
    }
    let mut k1 = m.derivative(&x, u);
    // Initial step: a fraction of the interval, refined by the controller.
    let mut h = (duration * 0.01).max(1e-6).min(duration);
    let mut steps = 0;
    while t < duration {
        if steps >= settings.max_steps || h < 1e-14 * duration.max(1.0) {
            return Err(AdaptiveFailure { t, steps, h });
        }
        steps += 1;
        let last = t + h >= duration;
        let h_try = if last { duration - t } else { h };
        let k2 = m.derivative(&(x + k1 * (A21 * h_try)), u);
        let k3 = m.derivative(&(x + (k1 * A31 + k2 * A32) * h_try), u);
        let k4 = m.derivative(&(x + (k1 * A41 + k2 * A42 + k3 * A43) * h_try), u);
        let k5 = m.derivative(
            &(x + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h_try),
            u,
        );
        let k6 = m.derivative(
            &(x + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h_try),
            u,
        );
        let x_new = x + (k1 * B1 + k3 * B3 + k4 * B4 + k5 * B5 + k6 * B6) * h_try;
        let k7 = m.derivative(&x_new, u);
        let err = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h_try;
        let mut sum = 0.0;
        for i in 0..x.len() {
            let sc = settings.atol + settings.rtol * x[i].abs().max(x_new[i].abs());
            sum += (err[i] / sc).powi(2);
        }
        let norm = (sum / x.len() as f64).sqrt();
        if norm <= 1.0 {
            t = if last { duration } else { t + h_try };
            x = x_new;
            k1 = k7;
            stats.accepted += 1;
        } else {
            stats.rejected += 1;
        }
        // Standard step-size controller with safety factor 0.9 and growth limits [0.2, 5].
        let factor = if norm == 0.0 {
            5.0
        } else {
            (0.9 * norm.powf(-0.2)).clamp(0.2, 5.0)
        };
        h = h_try * factor;
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{KinematicModel, idx};

    /// The lag states have the closed form delta(t) = delta_in + (delta0 - delta_in) e^{-lambda t};
    /// a 1e-10 relative tolerance on states of order 1 allows an error of a few 1e-10.
    const DOPRI_TOL: f64 = 1e-8;

    #[test]
    fn dopri5_matches_closed_form_lag_and_circle() {
        let m = KinematicModel::default();
        let x0 = State::new(0.0, 0.0, 0.0, 0.0, 10.0, 0.0);
        let u = Input::new(0.05, 0.0);
        let mut st = AdaptiveStats::default();
        let t = 2.0;
        let x = dopri5(&m, &x0, &u, t, &AdaptiveSettings::default(), &mut st).unwrap();
        let lam = m.params.steer_lag;
        let delta = 0.05 * (1.0 - (-lam * t).exp());
        assert!((x[idx::DELTA] - delta).abs() < DOPRI_TOL);
        // theta = v/L * int tan(delta) dt; check against a fine RK4 integration instead.
        let mut xr = x0;
        let n = 20_000;
        for _ in 0..n {
            xr = rk4_step(&m, &xr, &u, t / n as f64);
        }
        assert!((x - xr).amax() < DOPRI_TOL, "{}", (x - xr).amax());
        assert!(st.accepted > 0);
    }

    #[test]
    fn euler_and_rk4_orders() {
        // Halving the step divides the error by ~2 (Euler) and ~16 (RK4).
        let m = KinematicModel::default();
        let x0 = State::new(0.0, 0.0, 0.1, 0.02, 15.0, 1.0);
        let u = Input::new(0.08, -2.0);
        let mut st = AdaptiveStats::default();
        let exact = dopri5(&m, &x0, &u, 1.0, &AdaptiveSettings::default(), &mut st).unwrap();
        let err = |integ: Integrator, n: usize| {
            let mut x = x0;
            for _ in 0..n {
                x = step(&m, integ, &x, &u, 1.0 / n as f64);
            }
            (x - exact).norm()
        };
        let re = err(Integrator::Euler, 100) / err(Integrator::Euler, 200);
        let rr = err(Integrator::Rk4, 10) / err(Integrator::Rk4, 20);
        assert!((1.8..2.2).contains(&re), "euler ratio {re}");
        assert!((13.0..19.0).contains(&rr), "rk4 ratio {rr}");
    }
}
