//! The Stanley steering law at the front axle, plus the PI speed loop.
//!
//! After S. Thrun et al., "Stanley: The robot that won the DARPA Grand Challenge", Journal
//! of Field Robotics 23(9), 2006, sec. 9, and G. M. Hoffmann, C. J. Tomlin, M. Montemerlo,
//! S. Thrun, "Autonomous Automobile Trajectory Tracking for Off-Road Driving: Controller
//! Design, Experimental Validation and Racing", American Control Conference 2007. With the
//! front axle's cross-track error `e` (to the closest point of the front-axle path,
//! positive when the axle is to the RIGHT of the path, as in the papers) and the heading
//! error `psi = theta_path - theta` of the car against the path tangent there,
//!
//! ```text
//! delta = psi + atan(k e / (k_soft + v))
//! ```
//!
//! so that `e' = -v sin(atan(k e / v)) ~ -k e` away from saturation (exponential
//! convergence at rate `k`), with `k_soft` keeping the gain finite at low speed (Hoffmann
//! et al.). The path is the reference's front-axle path ([`super::path::Path::front`]):
//! our reference is of the rear axle, and the front axle of a car that follows it moves
//! along `p + L (cos theta, sin theta)` with tangent `theta + atan(L kappa)`, so on a curve
//! the heading term alone gives the steady-state steering `atan(L kappa)`. Hoffmann et
//! al.'s yaw-rate damping `k_d,yaw (r_traj - r_meas)` is added (`yaw_damping`); their
//! steering damping term is not included. The speed loop is
//! [`super::speed`] (PI with the reference acceleration as feedforward).
//!
//! # Memory
//! [`Stanley::new`] allocates; [`Controller::step`] allocates nothing.

use serde::{Deserialize, Serialize};

use super::{BaselineSettings, Common, Path, Setup};
use crate::control::step::{Controller, StepOutput};
use crate::error::{Error, SettingsError, positive};
use crate::model::{State, idx};
use crate::reference::{Reference, wrap_angle};

/// `[baseline.stanley]`: the gains of the steering law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StanleySettings {
    /// Cross-track gain `k` [1/s]. Default 1.0, measured on the single-track plant (the
    /// plant the comparison is judged on) over the six shipped closed-loop scenarios among
    /// 0.8-3: at 3 (the best value on the kinematic plant, where the loop oscillates from
    /// 8 on) the tyre dynamics make it oscillate at the steering limit on the lane change,
    /// the curve and the double lane change (2.7-22 m RMS); 1.0 tracks them to 0.04-0.24 m.
    /// Without `yaw_damping` no gain tried keeps the ISO 3888-1 lane change at 60 km/h
    /// stable (6.36 m RMS at 1.0).
    pub gain: f64,
    /// Softening speed `k_soft` [m/s]. Default 1.0.
    pub softening: f64,
    /// Yaw-rate damping `k_d,yaw` \[s\] of Hoffmann et al.: `+ k_d,yaw (r_traj - r_meas)`,
    /// with `r_traj = v kappa` of the path at the front axle's projection and `r_meas` the
    /// estimated heading's change over the last feedback step. It damps the yaw mode of a
    /// car on tyres, which the kinematic law leaves undamped at speed. Default 0.4, measured
    /// on both plants over the seven shipped closed-loop scenarios among 0, 0.2 and 0.4
    /// (0.4 has the smallest sum on each plant): ISO 3888-1 on
    /// the single-track plant goes from 6.36 m RMS (diverging) to 0.200 m, and the single-track
    /// results summed over the seven from 7.19 m to 0.967 m (0.2: 1.02 m); 0 is the law
    /// without the term (docs/robustness.md).
    pub yaw_damping: f64,
}

impl Default for StanleySettings {
    fn default() -> Self {
        Self {
            gain: 1.0,
            softening: 1.0,
            yaw_damping: 0.4,
        }
    }
}

impl StanleySettings {
    /// Checks the gains; errors name `baseline.stanley.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("baseline.stanley.gain", self.gain)?;
        positive("baseline.stanley.softening", self.softening)?;
        crate::error::in_range("baseline.stanley.yaw_damping", self.yaw_damping, 0.0, 10.0)
    }

    /// `delta = psi + atan(k e / (k_soft + max(v, 0)))` \[rad\] for heading error `psi`
    /// \[rad\], cross-track error `e` (positive to the right) \[m\] and speed `v` [m/s].
    pub fn steering(&self, psi: f64, e: f64, v: f64) -> f64 {
        psi + (self.gain * e / (self.softening + v.max(0.0))).atan()
    }
}

/// Stanley + PI.
#[derive(Debug, Clone)]
pub struct Stanley {
    s: StanleySettings,
    common: Common,
    /// The front-axle path.
    path: Path,
    /// The estimated heading of the previous step \[rad\] (none before the first).
    last_theta: Option<f64>,
}

impl Stanley {
    /// Sets up the controller on `reference` (which must cover the run).
    pub fn new(
        settings: &BaselineSettings,
        setup: &Setup,
        reference: Reference,
    ) -> Result<Self, Error> {
        settings.stanley.validate()?;
        let path = Path::front(&reference, setup.vehicle.wheelbase);
        Ok(Self {
            s: settings.stanley,
            common: Common::new(setup, settings.speed, reference)?,
            path,
            last_theta: None,
        })
    }
}

impl Controller for Stanley {
    fn dt(&self) -> f64 {
        self.common.dt
    }

    fn step(&mut self, t: f64, y: &State) -> StepOutput {
        let x = self.common.estimate(y);
        let (st, ct) = x[idx::THETA].sin_cos();
        let l = self.common.wheelbase;
        let front = [x[idx::S] + l * ct, x[idx::Y] + l * st];
        let proj = self.path.project(front);
        let psi = wrap_angle(proj.theta - x[idx::THETA]);
        // `proj.lat` is positive to the left; the law's `e` is positive to the right.
        let mut delta = self.s.steering(psi, -proj.lat, x[idx::V]);
        if self.s.yaw_damping > 0.0
            && let Some(prev) = self.last_theta
        {
            let r_meas = wrap_angle(x[idx::THETA] - prev) / self.common.dt;
            delta += self.s.yaw_damping * (x[idx::V] * proj.kappa - r_meas);
        }
        self.last_theta = Some(x[idx::THETA]);
        self.common.steer(t, x, delta, proj.t, proj.kappa, None)
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{arc_reference, setup};
    use super::*;

    /// Projection and one atan of short decimals: rounding only.
    const LAW_TOL: f64 = 1e-12;

    #[test]
    fn steer_for_a_cross_track_error_by_hand() {
        // k = 2.5, k_soft = 1, v = 9 m/s, the front axle 0.5 m LEFT of a straight path,
        // heading along it: delta = -atan(2.5 * 0.5 / 10) = -atan(0.125) = -0.124354994546761.
        let bs = BaselineSettings {
            stanley: StanleySettings {
                gain: 2.5,
                softening: 1.0,
                yaw_damping: 0.0,
            },
            ..Default::default()
        };
        let mut s = setup();
        s.u_min[0] = -1.0;
        s.u_max[0] = 1.0;
        let reference = arc_reference(9.0, f64::INFINITY, 0.1, 100);
        let mut c = Stanley::new(&bs, &s, reference).unwrap();
        let out = c.step(0.0, &State::new(3.0, 0.5, 0.0, 0.0, 9.0, 0.0));
        assert!(
            (out.u_cmd[0] + 0.124_354_994_546_761_4).abs() < LAW_TOL,
            "{}",
            out.u_cmd[0]
        );
        // Heading error alone: the car turned 0.05 rad left of the path steers 0.05 right.
        let mut c = Stanley::new(&bs, &s, arc_reference(9.0, f64::INFINITY, 0.1, 100)).unwrap();
        let th: f64 = 0.05;
        // Front axle on the path: rear axle at (3 - L cos th, -L sin th).
        let x = State::new(3.0 - 2.8 * th.cos(), -2.8 * th.sin(), th, 0.0, 9.0, 0.0);
        let out = c.step(0.0, &x);
        assert!((out.u_cmd[0] + th).abs() < LAW_TOL, "{}", out.u_cmd[0]);
    }

    #[test]
    fn straight_reference_with_zero_error_gives_zero_steering() {
        let reference = arc_reference(20.0, f64::INFINITY, 0.1, 200);
        let mut c = Stanley::new(&BaselineSettings::default(), &setup(), reference).unwrap();
        for k in 0..100 {
            let t = 0.02 * k as f64;
            let out = c.step(t, &State::new(20.0 * t, 0.0, 0.0, 0.0, 20.0, 0.0));
            assert_eq!(out.u_cmd[0], 0.0, "step {k}");
        }
    }

    #[test]
    fn steady_state_on_a_circle_is_the_kinematic_steer() {
        // Rear axle exactly on the circle: the front axle is on the front-axle path, so the
        // law returns the heading term theta + atan(L / R) - theta.
        let r = 60.0;
        let reference = arc_reference(15.0, r, 0.1, 300);
        let mut s = setup();
        s.u_min[0] = -1.0;
        s.u_max[0] = 1.0;
        let mut c = Stanley::new(&BaselineSettings::default(), &s, reference.clone()).unwrap();
        let x = reference.states()[40];
        let out = c.step(4.0, &x);
        // The front axle is a vertex of the front path, so the only error is the curvature
        // from chords: (theta_{j+1} - theta_{j-1}) / (2 chord) overestimates 1/R by the
        // relative (d phi)^2 / 24 = (1.5 / 60)^2 / 24 = 2.6e-5, i.e. 1e-6 rad of steer.
        const CHORD_TOL: f64 = 1e-5;
        assert!(
            (out.u_cmd[0] - (2.8 / r).atan()).abs() < CHORD_TOL,
            "{}",
            out.u_cmd[0]
        );
    }
}
