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
//!
//! # The curve case
//!
//! The paper's test stays within small headings (|theta| < 0.4 rad), where eq. 3 was meant
//! to hold. [`CurveCheck`] drives the same comparison through a left curve at any heading:
//! by default the R = 100 m curve at 20 m/s with 25 m clothoids in and out and
//! 1.25 rad of heading change in all (the equivalent of `scenarios/curve_r100_20mps.csv`,
//! generated here so that it needs no file). The curve's curvature profile `kappa(sigma)`
//! (zero, a linear ramp to `1 / R` over the clothoid length, the arc, the ramp back, zero)
//! is driven at constant speed `v` by the steering input `delta_in(t) = atan(L kappa(v t))`,
//! `alpha_in = 0`, sampled every `dt` and held. Along the baseline (eq. 2 by the adaptive
//! pair, as above) six trajectories are iterated open-loop over the whole run, all from the
//! baseline's initial state, all in world coordinates:
//! - `euler`: explicit Euler of eq. 2;
//! - `ltv_world`: eq. 3 in the world frame ([`paper_stage`] at the baseline state): its
//!   lateral row `y' = beta v theta + (1 - beta) v sin(theta_hat)` exceeds the true
//!   `v sin(theta)` by `beta v (theta - sin(theta))` at `theta = theta_hat`, 0.30 v beta at
//!   1.25 rad, which integrates into a lateral drift that grows for as long as the heading
//!   is large;
//! - `ltv_path`: eq. 3 in the path frame ([`path_paper_stage`]) along the [`Path`] of the
//!   baseline (as the controller builds it from its reference), at the baseline's
//!   path-frame state (`d`, `theta_e` near zero, eq. 3's own regime) with the path curvature
//!   there, mapped back to the world by [`Path::to_world`];
//! - `jacobian_world`, `jacobian_path`: the Euler-Taylor stages ([`jacobian_stage`]) of
//!   eq. 2 and of the [`FrenetModel`] at the same points.

use mptrack::error::{Error, SettingsError, finite, non_negative, positive};
use mptrack::linearize::{FrenetModel, jacobian_stage, paper_stage, path_paper_stage};
use mptrack::model::integrate::{AdaptiveSettings, AdaptiveStats, dopri5, euler_step};
use mptrack::model::{Input, KinematicModel, KinematicParams, State, idx};
use mptrack::path::Path;
use mptrack::reference::Reference;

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
        let adaptive = adaptive(s.rtol);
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
        deviation(&self.baseline, traj)
    }
}

/// Largest deviations of `traj` from `baseline`, row by row.
fn deviation(baseline: &[State], traj: &[State]) -> Deviation {
    let mut d = Deviation::default();
    for (x, b) in traj.iter().zip(baseline) {
        let dp = (x[idx::S] - b[idx::S]).hypot(x[idx::Y] - b[idx::Y]);
        d.position = d.position.max(dp);
        d.heading = d.heading.max((x[idx::THETA] - b[idx::THETA]).abs());
        d.speed = d.speed.max((x[idx::V] - b[idx::V]).abs());
    }
    d
}

/// The baseline's integrator settings for a relative tolerance `rtol`.
fn adaptive(rtol: f64) -> AdaptiveSettings {
    AdaptiveSettings {
        rtol,
        atol: rtol * 1e-2,
        ..Default::default()
    }
}

/// Settings of the curve case (module doc); defaults are the R = 100 m curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveCheckSettings {
    /// Step \[s\]. Default 0.1.
    pub dt: f64,
    /// Constant speed `v` \[m/s\], > 0. Default 20.
    pub speed: f64,
    /// Radius `R` of the arc \[m\], > 0. Default 100.
    pub radius: f64,
    /// Length of each clothoid, entry and exit \[m\], >= 0. Default 25.
    pub clothoid_length: f64,
    /// Heading change of the whole curve \[rad\], at least `clothoid_length / R` (an arc
    /// of zero length). Default 1.25.
    pub heading_change: f64,
    /// Straight driving before the curve \[s\], >= 0. Default 1.
    pub lead_in: f64,
    /// Straight driving after the curve \[s\], >= 0. Default 1.5.
    pub lead_out: f64,
    /// Blend coefficient of eq. 3, in \[0, 1\]. Default 0.5.
    pub beta: f64,
    /// Relative tolerance of the baseline, > 0. Default 1e-10.
    pub rtol: f64,
}

impl Default for CurveCheckSettings {
    fn default() -> Self {
        Self {
            dt: 0.1,
            speed: 20.0,
            radius: 100.0,
            clothoid_length: 25.0,
            heading_change: 1.25,
            lead_in: 1.0,
            lead_out: 1.5,
            beta: 0.5,
            rtol: 1e-10,
        }
    }
}

impl CurveCheckSettings {
    /// Checks every field; the error names it as `curve.field`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("curve.dt", self.dt)?;
        positive("curve.speed", self.speed)?;
        positive("curve.radius", self.radius)?;
        non_negative("curve.clothoid_length", self.clothoid_length)?;
        finite("curve.heading_change", self.heading_change)?;
        if self.heading_change < self.clothoid_length / self.radius {
            return Err(SettingsError::new(
                "curve.heading_change",
                format!(
                    "must be at least clothoid_length / radius = {} rad (the two clothoids \
                     alone turn that much), got {}",
                    self.clothoid_length / self.radius,
                    self.heading_change
                ),
            ));
        }
        non_negative("curve.lead_in", self.lead_in)?;
        non_negative("curve.lead_out", self.lead_out)?;
        finite("curve.beta", self.beta)?;
        if !(0.0..=1.0).contains(&self.beta) {
            return Err(SettingsError::new(
                "curve.beta",
                format!("must lie in [0, 1], got {}", self.beta),
            ));
        }
        positive("curve.rtol", self.rtol)
    }

    /// Length of the arc between the clothoids \[m\]: `R heading_change - clothoid_length`.
    pub fn arc_length(&self) -> f64 {
        self.radius * self.heading_change - self.clothoid_length
    }

    /// Duration of the run \[s\]: lead-in, the curve at `speed`, lead-out.
    pub fn duration(&self) -> f64 {
        self.lead_in + (2.0 * self.clothoid_length + self.arc_length()) / self.speed + self.lead_out
    }

    /// Curvature of the curve \[1/m\] at the distance `v t` driven by time `t` \[s\].
    pub fn curvature(&self, t: f64) -> f64 {
        let k = 1.0 / self.radius;
        let (l, a) = (self.clothoid_length, self.arc_length());
        let s = self.speed * (t - self.lead_in);
        if s <= 0.0 || s >= 2.0 * l + a {
            0.0
        } else if s < l {
            k * s / l
        } else if s <= l + a {
            k
        } else {
            k * (2.0 * l + a - s) / l
        }
    }

    /// The input at time `t`: `delta_in = atan(L kappa(v t))`, `alpha_in = 0`.
    pub fn input(&self, params: &KinematicParams, t: f64) -> Input {
        Input::new((params.wheelbase * self.curvature(t)).atan(), 0.0)
    }
}

/// The curve case's trajectories, `round(duration / dt) + 1` rows each, all in world
/// coordinates `[s, y, theta, delta, v, alpha]` (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct CurveCheck {
    /// Times \[s\].
    pub t: Vec<f64>,
    /// Held inputs (the last row repeats the last input).
    pub u: Vec<Input>,
    /// The curve's curvature `kappa(v t)` that the input steers for \[1/m\].
    pub kappa: Vec<f64>,
    /// Adaptive Runge-Kutta baseline of eq. 2.
    pub baseline: Vec<State>,
    /// Explicit Euler of eq. 2.
    pub euler: Vec<State>,
    /// Eq. 3 in the world frame, along the baseline.
    pub ltv_world: Vec<State>,
    /// Eq. 3 in the path frame of the baseline's path, mapped back to the world.
    pub ltv_path: Vec<State>,
    /// The Euler-Taylor stage of eq. 2 along the baseline.
    pub jacobian_world: Vec<State>,
    /// The Euler-Taylor stage of the path-frame model, mapped back to the world.
    pub jacobian_path: Vec<State>,
}

impl CurveCheck {
    /// Runs the curve case. Errors if a setting is out of its domain.
    pub fn run(params: &KinematicParams, s: &CurveCheckSettings) -> Result<Self, Error> {
        s.validate()?;
        params.validate()?;
        let model = KinematicModel::new(*params);
        let steps = (s.duration() / s.dt).round() as usize;
        let n = steps + 1;
        let x0 = State::new(0.0, 0.0, 0.0, 0.0, s.speed, 0.0);
        let t: Vec<f64> = (0..n).map(|k| k as f64 * s.dt).collect();
        let u: Vec<Input> = (0..n)
            .map(|k| s.input(params, t[k.min(steps.saturating_sub(1))]))
            .collect();
        let kappa = t.iter().map(|&tk| s.curvature(tk)).collect();
        let settings = adaptive(s.rtol);
        let mut stats = AdaptiveStats::default();
        let mut baseline = Vec::with_capacity(n);
        baseline.push(x0);
        for k in 0..steps {
            let next = dopri5(&model, &baseline[k], &u[k], s.dt, &settings, &mut stats)
                .map_err(|e| Error::reference(format!("the curve's baseline failed: {e:?}")))?;
            baseline.push(next);
        }
        // The path of the baseline, and the baseline in its path frame.
        let path = Path::from_reference(&Reference::new(t.clone(), baseline.clone())?)?;
        let mut hint = 0;
        let base_f: Vec<State> = baseline
            .iter()
            .map(|x| path.to_frenet(x, &mut hint))
            .collect();
        let mut out = CurveCheck {
            euler: vec![x0],
            ltv_world: vec![x0],
            ltv_path: vec![path.to_world(&base_f[0])],
            jacobian_world: vec![x0],
            jacobian_path: vec![path.to_world(&base_f[0])],
            t,
            u,
            kappa,
            baseline,
        };
        let (mut ltv_f, mut jac_f) = (base_f[0], base_f[0]);
        for k in 0..steps {
            let (xb, fb, uk) = (&out.baseline[k], &base_f[k], &out.u[k]);
            out.euler.push(euler_step(&model, &out.euler[k], uk, s.dt));
            let st = paper_stage(params, s.beta, s.dt, xb);
            out.ltv_world.push(st.step(&out.ltv_world[k], uk));
            let st = jacobian_stage(&model, s.dt, xb, uk);
            out.jacobian_world.push(st.step(&out.jacobian_world[k], uk));
            let (kap, dkap) = path.curvature(fb[idx::S]);
            ltv_f = path_paper_stage(params, s.beta, s.dt, fb, kap).step(&ltv_f, uk);
            out.ltv_path.push(path.to_world(&ltv_f));
            let frenet = FrenetModel {
                params: *params,
                kappa: kap,
                dkappa: dkap,
                sigma_0: fb[idx::S],
            };
            jac_f = jacobian_stage(&frenet, s.dt, fb, uk).step(&jac_f, uk);
            out.jacobian_path.push(path.to_world(&jac_f));
        }
        Ok(out)
    }

    /// The approximations with their names (the CSV column prefixes), in a fixed order.
    pub fn approximations(&self) -> [(&'static str, &[State]); 5] {
        [
            ("euler", &self.euler),
            ("ltv_world", &self.ltv_world),
            ("ltv_path", &self.ltv_path),
            ("jacobian_world", &self.jacobian_world),
            ("jacobian_path", &self.jacobian_path),
        ]
    }

    /// Largest deviations of `traj` from the baseline.
    pub fn deviation(&self, traj: &[State]) -> Deviation {
        deviation(&self.baseline, traj)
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
    /// The default curve: 10 s at 20 m/s through 1.25 rad.
    fn curve() -> (CurveCheckSettings, CurveCheck) {
        let s = CurveCheckSettings::default();
        (s, CurveCheck::run(&KinematicParams::default(), &s).unwrap())
    }

    #[test]
    fn curve_input_drives_the_whole_heading_change() {
        let (s, c) = curve();
        assert_eq!(c.t.len(), 101);
        assert!((s.arc_length() - 100.0).abs() < 1e-12);
        // With the input held over each step, the lag passes the input's integral through
        // (int delta = int delta_in - delta(T) / lambda_1), so the heading change is
        // v / L int tan(delta) = heading_change up to tan(delta) - delta ~ delta^3 / 3
        // relative (8e-4 at 0.028 rad, times the curve's 1.25 rad = 1e-3 rad) and the
        // steering still in flight at the end, v delta(T) / (L lambda_1).
        let p = KinematicParams::default();
        let end = c.baseline.last().unwrap();
        let in_flight = s.speed * end[idx::DELTA].abs() / (p.wheelbase * p.steer_lag);
        const TAN_TOL: f64 = 1e-3;
        assert!(
            (end[idx::THETA] - s.heading_change).abs() < TAN_TOL + in_flight,
            "{end}"
        );
        // Speed is constant (alpha_in = 0): every approximation keeps it exactly.
        for (name, traj) in c.approximations() {
            assert!(c.deviation(traj).speed < 1e-9, "{name}");
        }
    }

    #[test]
    fn path_frame_eq_3_holds_on_the_curve_where_world_eq_3_drifts() {
        let (s, c) = curve();
        let (v, big_t, beta) = (s.speed, s.duration(), s.beta);
        let n = c.t.len() - 1;
        let euler = c.deviation(&c.euler);
        let world = c.deviation(&c.ltv_world);
        let path = c.deviation(&c.ltv_path);

        // World eq. 3. Its s, theta, delta rows are Euler's (up to tan(delta) ~ delta), but
        // its lateral row v (beta theta + (1 - beta) sin(theta_hat)) exceeds Euler's
        // v sin(theta) by beta v (theta_hat - sin(theta_hat)) when theta = theta_hat: the
        // small-heading error, 0.30 beta v at 1.25 rad. Summed over the run it predicts the
        // lateral gap to Euler independently of the run:
        let excess: f64 = c.baseline[..n]
            .iter()
            .map(|x| s.dt * beta * x[idx::V] * (x[idx::THETA] - x[idx::THETA].sin()))
            .sum();
        // What is left per step is dt v (beta (theta_L - theta_hat) + sin(theta_hat) -
        // sin(theta_E)), at most dt v (beta h_L + h_E) with the heading gaps h of the two
        // to the baseline; over the run v T (beta h_L + h_E).
        let drift_tol = v * big_t * (beta * world.heading + euler.heading);
        let gap = c.ltv_world[n][idx::Y] - c.euler[n][idx::Y];
        assert!(
            (gap - excess).abs() <= drift_tol,
            "world eq. 3 lateral gap to Euler {gap} m, predicted {excess} +- {drift_tol} m"
        );
        assert!(
            excess > 5.0,
            "the curve must reach large headings: {excess}"
        );
        assert!(
            world.position >= excess - drift_tol - euler.position,
            "{world:?}"
        );

        // Path-frame eq. 3. There theta_e stays near zero, where eq. 3's small-angle residual
        // beta v (theta_e - sin(theta_e)) <= beta v theta_e^3 / 6 is negligible; what is left
        // is the first-order sampling of the lag and of the curvature at step starts. A
        // first-order scheme's heading error is at most about one step of the curve's turn,
        // v dt / R (0.02 rad):
        let path_heading_tol = v * s.dt / s.radius;
        assert!(path.heading <= path_heading_tol, "{path:?}");
        // Its position error stays at the level of Euler of the exact eq. 2, which has the
        // same first-order sampling (and in the world frame also a v dt / 2 lag along the
        // turning normal).
        assert!(
            path.position <= euler.position,
            "{path:?} vs Euler {euler:?}"
        );
        // "Far less": the chain above gives world / path >= (excess - drift_tol - Euler) /
        // Euler, about 7 on this curve; the point holds with margin at 5.
        const FAR_LESS_RATIO: f64 = 5.0;
        assert!(
            world.position >= FAR_LESS_RATIO * path.position,
            "world {world:?} vs path {path:?}"
        );

        // The world Jacobian stage reproduces Euler's step exactly at the baseline state; off
        // it they differ by the Taylor remainder of v sin(theta), at most v h^2 / 2 per unit
        // time with h the heading gap, so by v T h^2 / 2 over the run.
        let jac = c.deviation(&c.jacobian_world);
        let h = euler.heading.max(jac.heading);
        let taylor_tol = v * big_t * h * h / 2.0;
        assert!(
            (jac.position - euler.position).abs() <= taylor_tol,
            "{jac:?} vs {euler:?}"
        );
    }

    #[test]
    fn curve_settings_name_the_bad_field() {
        let bad = CurveCheckSettings {
            heading_change: 0.1,
            ..Default::default()
        };
        let e = bad.validate().unwrap_err();
        assert_eq!(e.field, "curve.heading_change");
        let bad = CurveCheckSettings {
            beta: 1.5,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "curve.beta");
        assert!(CurveCheck::run(&KinematicParams::default(), &bad).is_err());
    }
}
