//! Pure pursuit with a speed-scheduled look-ahead, plus the PI speed loop.
//!
//! After R. C. Coulter, "Implementation of the Pure Pursuit Path Tracking Algorithm",
//! Carnegie Mellon University, Robotics Institute, CMU-RI-TR-92-01, 1992. The vehicle
//! steers its rear axle onto the circular arc that passes through a goal point on the path
//! at the look-ahead distance `l_d` ahead. In the vehicle frame at the rear axle, with the
//! goal point at bearing `eta` (relative to the heading) and distance `l_d`, the arc's
//! curvature and the bicycle's steering angle are
//!
//! ```text
//! gamma = 2 sin(eta) / l_d          (= 2 x_lat / l_d^2, Coulter's eq. for the arc)
//! delta = atan(L gamma) = atan(2 L sin(eta) / l_d)
//! l_d   = clamp(k_v v + l_0, l_min, l_max)
//! ```
//!
//! The goal point is the intersection of the circle of radius `l_d` about the rear axle
//! with the path ahead of the closest point ([`super::path::Path::lookahead`]); when the
//! car is further than `l_d` from the path there is no intersection and the closest point
//! is the goal (then `l_d` in the formula is its actual distance). Forward driving only
//! (`v` below 0 counts as 0 in the schedule). The speed loop is [`super::speed`] (PI with
//! the reference acceleration as feedforward).
//!
//! # Memory
//! [`PurePursuit::new`] allocates; [`Controller::step`] allocates nothing.

use serde::{Deserialize, Serialize};

use super::{BaselineSettings, Common, Path, Setup};
use crate::control::step::{Controller, StepOutput};
use crate::error::{Error, SettingsError, non_negative, positive};
use crate::model::{State, idx};
use crate::reference::Reference;

/// `[baseline.pure_pursuit]`: the look-ahead schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PurePursuitSettings {
    /// Look-ahead per unit speed `k_v` \[s\]. Default 0.6, measured on the single-track
    /// plant (the plant the comparison is judged on) over the six shipped closed-loop
    /// scenarios among 0.3-1.5 s: at 0.3 s (the best value on the kinematic plant, where
    /// the loop oscillates below 0.15 s) the tyre dynamics make it oscillate at the steering
    /// limit on the lane change, the curve and the ISO lane change (4.9-10 m RMS); 0.5 s
    /// still does on the ISO lane change; above 0.6 s the car cuts the corners more.
    pub lookahead_gain: f64,
    /// Look-ahead at standstill `l_0` \[m\]. Default 2.0.
    pub lookahead_offset: f64,
    /// Smallest look-ahead `l_min` \[m\]. Default 3.0 (about one wheelbase).
    pub lookahead_min: f64,
    /// Largest look-ahead `l_max` \[m\]. Default 40.
    pub lookahead_max: f64,
}

impl Default for PurePursuitSettings {
    fn default() -> Self {
        Self {
            lookahead_gain: 0.6,
            lookahead_offset: 2.0,
            lookahead_min: 3.0,
            lookahead_max: 40.0,
        }
    }
}

impl PurePursuitSettings {
    /// Checks the schedule; errors name `baseline.pure_pursuit.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative("baseline.pure_pursuit.lookahead_gain", self.lookahead_gain)?;
        non_negative(
            "baseline.pure_pursuit.lookahead_offset",
            self.lookahead_offset,
        )?;
        positive("baseline.pure_pursuit.lookahead_min", self.lookahead_min)?;
        positive("baseline.pure_pursuit.lookahead_max", self.lookahead_max)?;
        if self.lookahead_max < self.lookahead_min {
            return Err(SettingsError::new(
                "baseline.pure_pursuit.lookahead_max",
                format!(
                    "must be at least lookahead_min = {} m, got {}",
                    self.lookahead_min, self.lookahead_max
                ),
            ));
        }
        Ok(())
    }

    /// `l_d(v) = clamp(k_v max(v, 0) + l_0, l_min, l_max)` \[m\].
    pub fn lookahead(&self, v: f64) -> f64 {
        (self.lookahead_gain * v.max(0.0) + self.lookahead_offset)
            .clamp(self.lookahead_min, self.lookahead_max)
    }
}

/// The pure-pursuit steering law for a rear axle at `q` with heading `theta` and a goal
/// point `g`: `(gamma, delta)` with `gamma = 2 sin(eta) / |g - q|` [1/m] and `delta =
/// atan(L gamma)` \[rad\]. A goal at the rear axle gives zero.
pub fn steering(q: [f64; 2], theta: f64, g: [f64; 2], wheelbase: f64) -> (f64, f64) {
    let (dx, dy) = (g[0] - q[0], g[1] - q[1]);
    let d = dx.hypot(dy);
    if d < 1e-9 {
        return (0.0, 0.0);
    }
    // sin(eta) = (heading x goal direction) / d.
    let sin_eta = (theta.cos() * dy - theta.sin() * dx) / d;
    let gamma = 2.0 * sin_eta / d;
    (gamma, (wheelbase * gamma).atan())
}

/// Pure pursuit + PI.
#[derive(Debug, Clone)]
pub struct PurePursuit {
    s: PurePursuitSettings,
    common: Common,
    path: Path,
}

impl PurePursuit {
    /// Sets up the controller on `reference` (which must cover the run).
    pub fn new(
        settings: &BaselineSettings,
        setup: &Setup,
        reference: Reference,
    ) -> Result<Self, Error> {
        settings.pure_pursuit.validate()?;
        let path = Path::rear(&reference);
        Ok(Self {
            s: settings.pure_pursuit,
            common: Common::new(setup, settings.speed, reference)?,
            path,
        })
    }

    /// The look-ahead schedule.
    pub fn settings(&self) -> &PurePursuitSettings {
        &self.s
    }
}

impl Controller for PurePursuit {
    fn dt(&self) -> f64 {
        self.common.dt
    }

    fn step(&mut self, t: f64, y: &State) -> StepOutput {
        let x = self.common.estimate(y);
        let q = [x[idx::S], x[idx::Y]];
        let proj = self.path.project(q);
        let l_d = self.s.lookahead(x[idx::V]);
        let g = self.path.lookahead(&proj, q, l_d);
        let (_, delta) = steering(q, x[idx::THETA], g, self.common.wheelbase);
        self.common.steer(t, x, delta, proj.t, proj.kappa, None)
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{arc_reference, setup};
    use super::*;

    /// The goal point lands on a vertex of the polygon inscribed in the circle, so the
    /// only error is rounding in the intersection and the trigonometry (~1e-15 relative).
    const CURVATURE_TOL: f64 = 1e-9;

    #[test]
    fn curvature_on_a_circle_is_one_over_r() {
        // Vertices every 0.1 s at 10 m/s on R = 50 m: 1 m arcs. The look-ahead is the chord
        // to the 8th vertex, 2 R sin(8 / (2 R)).
        let r = 50.0;
        let reference = arc_reference(10.0, r, 0.1, 400);
        let chord = 2.0 * r * (8.0 / (2.0 * r)).sin();
        let bs = BaselineSettings {
            pure_pursuit: PurePursuitSettings {
                lookahead_gain: 0.0,
                lookahead_offset: chord,
                lookahead_min: 1.0,
                lookahead_max: 100.0,
            },
            ..Default::default()
        };
        let mut path = Path::rear(&reference);
        for j in [0usize, 17, 100] {
            let x = reference.states()[j];
            let q = [x[idx::S], x[idx::Y]];
            let proj = path.project(q);
            let g = path.lookahead(&proj, q, bs.pure_pursuit.lookahead(10.0));
            let (gamma, delta) = steering(q, x[idx::THETA], g, 2.8);
            assert!(
                (gamma * r - 1.0).abs() < CURVATURE_TOL,
                "vertex {j}: {gamma}"
            );
            assert!((delta - (2.8 / r).atan()).abs() < CURVATURE_TOL);
        }
    }

    #[test]
    fn straight_reference_with_zero_error_gives_zero_steering() {
        let reference = arc_reference(20.0, f64::INFINITY, 0.1, 200);
        let mut c = PurePursuit::new(&BaselineSettings::default(), &setup(), reference).unwrap();
        for k in 0..100 {
            let t = 0.02 * k as f64;
            let x = State::new(20.0 * t, 0.0, 0.0, 0.0, 20.0, 0.0);
            let out = c.step(t, &x);
            assert_eq!(out.u_cmd[0], 0.0, "step {k}");
            assert!(!out.saturated);
        }
    }

    #[test]
    fn lookahead_is_clamped() {
        let s = PurePursuitSettings::default();
        assert_eq!(s.lookahead(0.0), 3.0);
        assert_eq!(s.lookahead(-5.0), 3.0);
        assert_eq!(s.lookahead(200.0), 40.0);
        // k_v v + l_0 = 0.6 * 20 + 2.
        assert!((s.lookahead(20.0) - 14.0).abs() < 1e-12);
    }
}
