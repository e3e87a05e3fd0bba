//! The model verification experiment of Sec. II.B (the paper's figure "Verification of the
//! linearized model").
//!
//! From `x(0) = [0, 0, 0, 0, 20, 0]` under `delta_in(t) = 0.2 cos(2 pi t / 5)` and
//! `alpha_in(t) = 2 cos(pi t / 5)`, sampled every `dt = 0.1 s` and held over each step,
//! `0 <= t <= 5 s`, with `beta = 0.5`, three trajectories are computed:
//! - the baseline: eq. 2 integrated step by step by the adaptive Dormand-Prince 5(4) pair
//!   (rtol 1e-10), in place of the paper's LSODA;
//! - explicit Euler of eq. 2;
//! - eq. 3 iterated, `x(k+1) = A(k) x(k) + B u(k)`, with `A(k)` evaluated at the baseline
//!   state at `t_k`.

use crate::linearize::paper_stage;
use crate::model::integrate::{AdaptiveSettings, AdaptiveStats, dopri5, euler_step};
use crate::model::{Input, KinematicModel, KinematicParams, State, idx};

/// Settings of the experiment; defaults are the paper's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelCheckSettings {
    /// Step \[s\]. Default 0.1.
    pub dt: f64,
    /// Duration \[s\]. Default 5.
    pub duration: f64,
    /// Blend coefficient of eq. 3. Default 0.5.
    pub beta: f64,
    /// Initial state. Default `[0, 0, 0, 0, 20, 0]`.
    pub x0: State,
    /// Relative tolerance of the baseline. Default 1e-10.
    pub rtol: f64,
}

impl Default for ModelCheckSettings {
    fn default() -> Self {
        Self {
            dt: 0.1,
            duration: 5.0,
            beta: 0.5,
            x0: State::new(0.0, 0.0, 0.0, 0.0, 20.0, 0.0),
            rtol: 1e-10,
        }
    }
}

/// The three trajectories, `duration / dt + 1` rows each.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelCheck {
    /// Times \[s\].
    pub t: Vec<f64>,
    /// Held inputs (the last row repeats the last input).
    pub u: Vec<Input>,
    /// Adaptive Runge-Kutta baseline.
    pub baseline: Vec<State>,
    /// Explicit Euler of eq. 2.
    pub euler: Vec<State>,
    /// Eq. 3 iterated along the baseline.
    pub ltv: Vec<State>,
}

/// Largest deviations of an approximation from the baseline.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Deviation {
    /// Largest Euclidean distance in the s-y plane \[m\].
    pub position: f64,
    /// Largest heading difference \[rad\].
    pub heading: f64,
    /// Largest speed difference [m/s].
    pub speed: f64,
}

/// The paper's test input at time `t`.
pub fn test_input(t: f64) -> Input {
    use std::f64::consts::PI;
    Input::new(0.2 * (2.0 * PI * t / 5.0).cos(), 2.0 * (PI * t / 5.0).cos())
}

impl ModelCheck {
    /// Runs the experiment.
    pub fn run(params: &KinematicParams, s: &ModelCheckSettings) -> Self {
        let model = KinematicModel::new(*params);
        let steps = (s.duration / s.dt).round() as usize;
        let adaptive = AdaptiveSettings {
            rtol: s.rtol,
            atol: s.rtol * 1e-2,
            ..Default::default()
        };
        let mut out = ModelCheck {
            t: Vec::with_capacity(steps + 1),
            u: Vec::with_capacity(steps + 1),
            baseline: vec![s.x0],
            euler: vec![s.x0],
            ltv: vec![s.x0],
        };
        let mut stats = AdaptiveStats::default();
        for k in 0..steps {
            let tk = k as f64 * s.dt;
            let u = test_input(tk);
            out.t.push(tk);
            out.u.push(u);
            let xb = out.baseline[k];
            let next = dopri5(&model, &xb, &u, s.dt, &adaptive, &mut stats)
                .expect("eq. 2 is smooth and bounded over the test: the adaptive step never fails");
            out.baseline.push(next);
            out.euler.push(euler_step(&model, &out.euler[k], &u, s.dt));
            let st = paper_stage(params, s.beta, s.dt, &xb);
            out.ltv.push(st.step(&out.ltv[k], &u));
        }
        out.t.push(steps as f64 * s.dt);
        out.u.push(*out.u.last().unwrap_or(&Input::zeros()));
        out
    }

    /// Largest deviations of `traj` from the baseline.
    pub fn deviation(&self, traj: &[State]) -> Deviation {
        let mut d = Deviation::default();
        for (x, b) in traj.iter().zip(&self.baseline) {
            let dp = (x[idx::S] - b[idx::S]).hypot(x[idx::Y] - b[idx::Y]);
            d.position = d.position.max(dp);
            d.heading = d.heading.max((x[idx::THETA] - b[idx::THETA]).abs());
            d.speed = d.speed.max((x[idx::V] - b[idx::V]).abs());
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approximations_stay_close_and_lag_states_agree() {
        let mc = ModelCheck::run(&KinematicParams::default(), &ModelCheckSettings::default());
        assert_eq!(mc.baseline.len(), 51);
        let e = mc.deviation(&mc.euler);
        let l = mc.deviation(&mc.ltv);
        // Euler's local error is dt^2/2 |x''|: with v' ~ 2 m/s^2 and theta' ~ 1 rad/s, the
        // global position error over 5 s is O(dt * 5 s * 20 m/s * theta'') ~ a few metres.
        assert!(e.position < 5.0 && l.position < 5.0, "{e:?} {l:?}");
        // Speed is linear in the inputs (v' = alpha, alpha' linear): Euler and eq. 3 give
        // the same speed, and both are within Euler's O(dt) error of the exact solution
        // (|alpha''| <= lambda_2^2 * 4 m/s^2 → error < 0.5 dt * 5 s * 25 = 6 m/s bound).
        assert!((e.speed - l.speed).abs() < 1e-9, "{e:?} {l:?}");
        assert!(e.speed < 1.0);
        // The lag rows of eq. 3 are Euler's, so delta and alpha coincide exactly.
        for (a, b) in mc.euler.iter().zip(&mc.ltv) {
            assert!((a[idx::DELTA] - b[idx::DELTA]).abs() < 1e-12);
            assert!((a[idx::ALPHA] - b[idx::ALPHA]).abs() < 1e-12);
        }
    }
}
