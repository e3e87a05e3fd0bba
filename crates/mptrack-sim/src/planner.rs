//! The motion planner of Sec. IV.B: a sampling planner that "minimizes deviations to a
//! desired velocity profile calculated using time-headway and speed limits with forward
//! kinematic simulation". Its output is the reference `T_hat` for the trajectory optimizer.
//!
//! The world is [`crate::road`]: a straight road of lanes, a host with a rectangular
//! footprint and actors driving at constant speed along constant headings. Symbols (SI
//! units): `dt` the step, `t_k = k dt`, `k = 0..N`, `N = ceil(horizon / dt)`; `v_lim` the
//! speed limit; `tau_h` the time headway; `g_0` the standstill gap; `b` the comfort
//! deceleration magnitude; `a_min < 0 < a_max` the acceleration bounds; `tau_v` the speed
//! time constant; `L` the wheelbase.
//!
//! # 1. Desired speed
//!
//! At each step the host follows every actor `j` that shares a lane with it and is ahead
//! (the lanes occupied by a footprint are those its `y`-extent overlaps, so while changing
//! lanes the host follows the leaders of *both* lanes). With the bumper-to-bumper gap
//! `g_j` and the actor's speed along the road `v_j`, both at the actor's predicted position
//! at `t_k`:
//!
//! ```text
//! v_hw,j   = (g_j - g_0) / tau_h                    time-headway speed: g = g_0 + tau_h v
//! v_brk,j  = v_j + sqrt(2 b max(0, g_j - g_0))      can still match v_j within g_j - g_0
//! v_des(t) = clamp(min(v_lim, min_j min(v_hw,j, v_brk,j)), 0, v_lim)
//! ```
//!
//! `v_hw` alone is the classical constant-time-headway rule; it brakes too late for a
//! stopped or much slower actor (the deceleration it asks is `(v - v_j) / tau_h`), so
//! `v_brk` caps the speed at what a comfortable deceleration `b` can still shed. The profile
//! is the forward simulation of a first-order speed loop with bounded acceleration:
//!
//! ```text
//! a_k     = clamp((v_des(t_k) - v_k) / tau_v, a_min, a_max)
//! v_k+1   = max(0, v_k + a_k dt)                    (a_k reduced when the speed would go < 0)
//! ```
//!
//! With `tau_v < tau_h / 4` the following dynamics `tau_v v'' + v' + v / tau_h = v_j / tau_h`
//! are overdamped: the gap settles at `g_0 + tau_h v_j` without overshoot.
//!
//! # 2. Candidates and forward kinematic simulation
//!
//! Candidates, in this order (which breaks cost ties): keep the current lane; for every
//! start `t_0` of `change_start` and duration `T` of `change_duration`, change to the target
//! lane; with `return_to_lane`, each change is followed by a hold `t_h` from `return_hold`
//! and a return of the same duration `T` (candidates whose lateral motion does not end
//! within the horizon are not generated). The lateral position is a piecewise quintic of
//! time: from `y_a` with lateral speed `y'_a` to the lane centre `y_b` (at rest, zero
//! lateral acceleration at both ends), `u = (t - t_s) / T`, `p = y'_a T`:
//!
//! ```text
//! y(t) = y_a + p (u - 6 u^3 + 8 u^4 - 3 u^5) + (y_b - y_a) (10 u^3 - 15 u^4 + 6 u^5)
//! ```
//!
//! Before `t_0` (and for keeping the lane, over the shortest `change_duration`) the host
//! settles from its initial `(y, v sin theta)` to its lane centre; when it starts there at
//! rest that piece is constant. The pose follows the kinematic model of eq. 2 with the
//! speed profile of step 1:
//!
//! ```text
//! theta_k = asin(y'(t_k) / v_k)                     (y' = v sin theta; needs |y'| < v)
//! s_k+1   = s_k + dt/2 (v_k cos theta_k + v_k+1 cos theta_k+1)
//! delta_k = atan(L (theta_k+1 - theta_k) / (dt (v_k + v_k+1)/2))   needs |delta| <= max_steer
//! ```
//!
//! # 3. Feasibility
//!
//! A candidate is discarded at the first step where any of these fails:
//!
//! - clearance: `d(host(t), actor_j(t)) >= safety_margin` for every actor over the whole
//!   horizon, continuously along the linearly interpolated poses (see *Clearance* below);
//! - the road: every host corner stays within `0 <= y <= n w`;
//! - headway after a merge: from the end of a lane change (and again after a return), the
//!   gap to every leader in the host's lanes must satisfy `g >= g_0 + tau_h v`, and the gap
//!   to every follower `g >= g_0 + tau_h v_j` (no cut-in in front of a car that would then
//!   be too close), each up to `HEADWAY_GAP_SLACK`; a violation may last at most
//!   `headway_grace` seconds at a time;
//! - progress: the desired speed is bound by a parked actor while the host is below
//!   `STANDSTILL_SPEED`, or still at the end of the horizon ("queued behind a parked
//!   vehicle": the planner plans passing manoeuvres, not stops, and leaves that decision to
//!   the caller);
//! - kinematics: `|y'| < v` and `|delta| <= max_steer` as above.
//!
//! *Clearance.* Between two steps the host pose `(s, y, theta)` is interpolated linearly and
//! the actors move linearly, so the distance `f(u)`, `u in [0, 1]`, is Lipschitz with
//! constant `D = |Delta(s, y) - Delta c_j| + (|l/2 - o_r| + r_host) |Delta theta|`, and
//! `min f >= (f(0) + f(1) - D) / 2`. When that bound is looser than `SWEEP_STEP / 2` the
//! interval is cut into `m = ceil(D / SWEEP_STEP)` pieces and the bound applied to each. The
//! reported clearance is therefore a lower bound of the continuous clearance, at most
//! `SWEEP_STEP / 2` below it. A coarse test with circumscribed circles skips actors that are
//! far away.
//!
//! # 4. Cost
//!
//! ```text
//! J = sum_k dt [ (v_k - v_lim)^2 + w_lat y''(t_k)^2 + w_acc a_k^2 + w_jerk ((a_k - a_k-1) / dt)^2 ]
//!     + w_done t_done
//! ```
//!
//! over `k = 0..N-1`, with `a_-1 = 0` and `t_done` the end of the last lateral motion (0 for
//! keeping a centred lane). The deviation from the desired velocity profile is measured from
//! the free-road desired speed `v_lim`; the headway part of the profile enters through the
//! simulation. The plan is the feasible candidate of least `J`; ties go to the earlier
//! candidate, so the result is deterministic. The reference it returns is the world rows
//! `[x, y_w, psi, 0, v, 0]`, what the controller tracks.
//!
//! # Memory
//!
//! [`plan`] allocates once: the actors' predicted footprints (`(N + 1) × n_actors`), the
//! curve speed grid, four row buffers of `N + 1` poses (road frame and world, current and
//! best) and the candidate list. Simulating a candidate allocates
//! nothing; the best rows are kept by swapping buffers.

use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::road::{
    Actor, Extent, Footprint, HostParams, LaneSpan, Relative, Road, RoadParams, SPEED_EPS,
    distance, relative_extents, validate_actors,
};
pub use crate::road::{actor_footprint, host_footprint, time_headway};
use mptrack::error::{Error, SettingsError, finite, non_negative, positive};
use mptrack::model::State;
use mptrack::reference::Reference;

/// Slack when counting grid samples and horizon steps: `(max - min) / step` and
/// `horizon / dt` are ratios of decimal literals whose rounding (~1e-16 relative) must not
/// drop the last sample (`8.0 / 0.25` is 32, not 31.999...).
pub const GRID_SLACK: f64 = 1e-9;

/// Largest relative motion between two clearance evaluations (m). The reported clearance is
/// at most half of this below the continuous one: 5 cm is a tenth of the default margin.
pub const SWEEP_STEP: f64 = 0.1;

/// Cap on the pieces of one step of the clearance check; the bound stays a valid lower
/// bound beyond it (only looser). 512 pieces of 0.1 m cover 51 m of relative motion per step.
const MAX_SWEEP_PIECES: usize = 512;

/// Deficit of the gap below `g_0 + tau_h v` tolerated after a merge (m): the speed rule
/// closes the gap exponentially (time constant ~ `tau_h`), so a merge that ends a few
/// decimetres short recovers for practical purposes but never exactly.
pub const HEADWAY_GAP_SLACK: f64 = 0.25;

/// Host speed below which a host bound by a parked actor counts as stopped behind it (m/s).
pub const STANDSTILL_SPEED: f64 = 0.5;

/// Actors slower than this along the road count as parked (m/s).
pub const PARKED_SPEED: f64 = 0.1;

/// Largest number of reference rows `N + 1` accepted (a 20 s plan at 0.1 s has 201).
pub const MAX_ROWS: usize = 1_000_000;

/// Largest number of samples per grid.
pub const MAX_GRID_SAMPLES: usize = 10_000;

/// Station step of the curve speed profile (m): the curvature is sampled at this spacing
/// (and each sample takes the larger of its two ends), so a piece shorter than it may be
/// missed; road pieces are tens of metres long.
pub const CURVE_GRID_STEP: f64 = 1.0;

/// Most points of the curve speed profile (the step grows when needed).
const MAX_CURVE_GRID: usize = 1_000_000;

/// Largest planner work accepted: candidates (an upper bound from the grids) times
/// reference rows times `1 + actors`. The shipped double lane change needs about 1.5e6
/// (2.3 s in a release build); 5e6 keeps a plan below ~10 s. Found while bounding the work
/// of the scenario fuzz target (issue 9): grids within `MAX_GRID_SAMPLES` each multiplied
/// to ~1e12 candidates (an endless plan, and its candidate list exhausted memory).
pub const MAX_PLANNER_WORK: f64 = 5e6;

/// A uniform grid `min, min + step, ..., <= max` of times (s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleGrid {
    /// First sample (s).
    pub min: f64,
    /// Last sample, included when `(max - min) / step` is an integer (s).
    pub max: f64,
    /// Spacing (s), > 0.
    pub step: f64,
}

impl SampleGrid {
    /// A grid from `min` to `max` in steps of `step`.
    pub const fn new(min: f64, max: f64, step: f64) -> Self {
        Self { min, max, step }
    }

    /// Number of samples, `floor((max - min) / step + GRID_SLACK) + 1`.
    pub fn count(&self) -> usize {
        ((self.max - self.min) / self.step + GRID_SLACK).floor() as usize + 1
    }

    /// Sample `i`, `min + i step` (computed, not accumulated).
    pub fn value(&self, i: usize) -> f64 {
        self.min + i as f64 * self.step
    }

    /// The samples in increasing order.
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.count()).map(|i| self.value(i))
    }

    /// Checks finite values, `min >= lowest` (`min > 0` if `positive_min`), `max >= min`,
    /// `step > 0` and at most `MAX_GRID_SAMPLES` samples; `field` is the grid's dotted path.
    fn validate(&self, field: &str, positive_min: bool) -> Result<(), SettingsError> {
        if positive_min {
            positive(format!("{field}.min"), self.min)?;
        } else {
            non_negative(format!("{field}.min"), self.min)?;
        }
        positive(format!("{field}.step"), self.step)?;
        finite(format!("{field}.max"), self.max)?;
        if self.max < self.min {
            return Err(SettingsError::new(
                format!("{field}.max"),
                format!("must be >= {field}.min = {}, got {}", self.min, self.max),
            ));
        }
        if (self.max - self.min) / self.step > MAX_GRID_SAMPLES as f64 {
            return Err(SettingsError::new(
                format!("{field}.step"),
                format!("gives more than {MAX_GRID_SAMPLES} samples"),
            ));
        }
        Ok(())
    }
}

/// Settings of the motion planner. Field paths in errors are `planner.<field>`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerParams {
    /// Step `dt` of the simulation and of the reference rows (s); the optimizer's `dt`.
    /// Default 0.1 (Sec. IV.A).
    pub dt: f64,
    /// Plan length (s); the reference covers `[0, N dt]`, `N = ceil(horizon / dt)`.
    /// Default 20.
    pub horizon: f64,
    /// Time headway `tau_h` (s). Default 1.8.
    pub time_headway: f64,
    /// Standstill gap `g_0` (m). Default 5.0.
    pub min_gap: f64,
    /// Required clearance between the host's and every actor's footprint (m), > 0.
    /// Default 0.5.
    pub safety_margin: f64,
    /// Lane to change to. Default (`None`): the lane left of the host's, or the lane to its
    /// right when the host is in the leftmost lane; on a one-lane road only keeping the lane
    /// is planned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_lane: Option<usize>,
    /// After the lane change, return to the original lane. Default false.
    pub return_to_lane: bool,
    /// Lane change start times `t_0` (s). Default 0 to 8 in steps of 0.25.
    pub change_start: SampleGrid,
    /// Lane change durations `T` (s), min > 0. Default 3 to 7 in steps of 0.5.
    pub change_duration: SampleGrid,
    /// Time in the target lane before returning, `t_h` (s) (with `return_to_lane`).
    /// Default 1 to 8 in steps of 1.
    pub return_hold: SampleGrid,
    /// Largest acceleration `a_max` of the speed profile (m/s^2). Default 2.0.
    pub max_accel: f64,
    /// Largest deceleration `a_min` of the speed profile (m/s^2), negative. Default -4.0
    /// (the optimizer's bound on `alpha_in` in Sec. IV.A).
    pub max_decel: f64,
    /// Deceleration `-b` the desired speed plans with when closing on a slower actor
    /// (m/s^2), in `[max_decel, 0)`. Default -2.0.
    pub comfort_decel: f64,
    /// Time constant `tau_v` of the speed loop (s), `>= dt`. Default 0.4 (`< tau_h / 4`).
    pub speed_tau: f64,
    /// Longest continuous violation of the headway rule after a merge (s). Default 1.0.
    pub headway_grace: f64,
    /// Largest steering angle the reference may imply (rad), in (0, pi/2). Default 0.1
    /// (the optimizer's bound on `delta_in` in Sec. IV.A).
    pub max_steer: f64,
    /// Wheelbase `L` (m) for the implied steering. Default 2.8.
    pub wheelbase: f64,
    /// Largest lateral acceleration `a_lat` of the speed profile in curves (m/s^2):
    /// `v <= sqrt(a_lat / |kappa|)`, braked for in advance at `comfort_decel`. Default 3.0
    /// (about 0.3 g, comfortable; R = 300 m allows 30 m/s, R = 100 m 17.3 m/s). No effect
    /// on a straight road.
    pub max_lateral_accel: f64,
    /// Weight `w_lat` of the lateral acceleration `y''^2` (s^2). Default 1.0.
    pub w_lat_accel: f64,
    /// Weight `w_acc` of the longitudinal acceleration `a^2` (s^2). Default 0.1.
    pub w_accel: f64,
    /// Weight `w_jerk` of the longitudinal jerk (s^4). Default 0.01.
    pub w_jerk: f64,
    /// Weight `w_done` of the completion time of the lateral motion (m^2/s^3): a small
    /// preference for finishing early. Default 0.5.
    pub w_completion: f64,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            dt: 0.1,
            horizon: 20.0,
            time_headway: 1.8,
            min_gap: 5.0,
            safety_margin: 0.5,
            target_lane: None,
            return_to_lane: false,
            change_start: SampleGrid::new(0.0, 8.0, 0.25),
            change_duration: SampleGrid::new(3.0, 7.0, 0.5),
            return_hold: SampleGrid::new(1.0, 8.0, 1.0),
            max_accel: 2.0,
            max_decel: -4.0,
            comfort_decel: -2.0,
            speed_tau: 0.4,
            headway_grace: 1.0,
            max_steer: 0.1,
            wheelbase: 2.8,
            max_lateral_accel: 3.0,
            w_lat_accel: 1.0,
            w_accel: 0.1,
            w_jerk: 0.01,
            w_completion: 0.5,
        }
    }
}

impl PlannerParams {
    /// Checks every field on its own (the target lane is checked against the road by
    /// [`plan`]).
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("planner.dt", self.dt)?;
        positive("planner.horizon", self.horizon)?;
        if self.horizon < self.dt {
            return Err(SettingsError::new(
                "planner.horizon",
                format!("must be >= planner.dt = {}, got {}", self.dt, self.horizon),
            ));
        }
        if self.horizon / self.dt >= MAX_ROWS as f64 {
            return Err(SettingsError::new(
                "planner.horizon",
                format!(
                    "gives more than {MAX_ROWS} rows at planner.dt = {}",
                    self.dt
                ),
            ));
        }
        positive("planner.time_headway", self.time_headway)?;
        non_negative("planner.min_gap", self.min_gap)?;
        positive("planner.safety_margin", self.safety_margin)?;
        self.change_start.validate("planner.change_start", false)?;
        self.change_duration
            .validate("planner.change_duration", true)?;
        self.return_hold.validate("planner.return_hold", false)?;
        positive("planner.max_accel", self.max_accel)?;
        if !(self.max_decel.is_finite() && self.max_decel < 0.0) {
            return Err(SettingsError::new(
                "planner.max_decel",
                format!("must be finite and negative, got {}", self.max_decel),
            ));
        }
        if !(self.comfort_decel.is_finite()
            && self.comfort_decel < 0.0
            && self.comfort_decel >= self.max_decel)
        {
            return Err(SettingsError::new(
                "planner.comfort_decel",
                format!(
                    "must be in [planner.max_decel = {}, 0), got {}",
                    self.max_decel, self.comfort_decel
                ),
            ));
        }
        positive("planner.speed_tau", self.speed_tau)?;
        if self.speed_tau < self.dt {
            return Err(SettingsError::new(
                "planner.speed_tau",
                format!(
                    "must be >= planner.dt = {} (a faster loop overshoots), got {}",
                    self.dt, self.speed_tau
                ),
            ));
        }
        non_negative("planner.headway_grace", self.headway_grace)?;
        if !(self.max_steer > 0.0 && self.max_steer < std::f64::consts::FRAC_PI_2) {
            return Err(SettingsError::new(
                "planner.max_steer",
                format!("must be in (0, pi/2), got {}", self.max_steer),
            ));
        }
        positive("planner.wheelbase", self.wheelbase)?;
        positive("planner.max_lateral_accel", self.max_lateral_accel)?;
        non_negative("planner.w_lat_accel", self.w_lat_accel)?;
        non_negative("planner.w_accel", self.w_accel)?;
        non_negative("planner.w_jerk", self.w_jerk)?;
        non_negative("planner.w_completion", self.w_completion)
    }

    /// Checks the plan's work against [`MAX_PLANNER_WORK`] for `actors` actors (after
    /// [`PlannerParams::validate`]).
    pub fn check_work(&self, actors: usize) -> Result<(), SettingsError> {
        let mut candidates = self.change_start.count() as f64 * self.change_duration.count() as f64;
        if self.return_to_lane {
            candidates *= self.return_hold.count() as f64;
        }
        let work = (1.0 + candidates) * (self.steps() as f64 + 1.0) * (1.0 + actors as f64);
        if work > MAX_PLANNER_WORK {
            return Err(SettingsError::new(
                "planner.change_start.step",
                format!(
                    "{:.0} candidates x {} rows x (1 + {actors} actors) = {work:.2e} exceeds \
                     {MAX_PLANNER_WORK:e}: coarsen the grids (change_start, change_duration, \
                     return_hold), shorten planner.horizon or remove actors",
                    1.0 + candidates,
                    self.steps() + 1
                ),
            ));
        }
        Ok(())
    }

    /// Number of steps `N = ceil(horizon / dt)`.
    pub fn steps(&self) -> usize {
        ((self.horizon / self.dt - GRID_SLACK).ceil() as usize).max(1)
    }
}

/// The manoeuvre of a plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Maneuver {
    /// Stay in `lane` (settling to its centre first if the host starts off it).
    KeepLane {
        /// The lane kept.
        lane: usize,
    },
    /// Change from lane `from` to lane `to` during `[start, start + duration]` (s), and
    /// with `return_start = Some(t_r)` back to `from` during `[t_r, t_r + duration]`.
    LaneChange {
        /// Original lane.
        from: usize,
        /// Target lane.
        to: usize,
        /// Start `t_0` of the lateral motion (s).
        start: f64,
        /// Duration `T` of the lateral motion (s).
        duration: f64,
        /// Start of the return to `from` (s), if any.
        return_start: Option<f64>,
    },
}

impl Maneuver {
    /// End of the last merge (s): `t_0 + T`, or `t_r + T` with a return; `None` when
    /// keeping the lane.
    pub fn merge_end(&self) -> Option<f64> {
        match *self {
            Maneuver::KeepLane { .. } => None,
            Maneuver::LaneChange {
                start,
                duration,
                return_start,
                ..
            } => Some(return_start.unwrap_or(start) + duration),
        }
    }

    /// Whether the headway rule after a merge applies at time `t` (s): after the change
    /// and, with a return, outside the return.
    fn post_merge(&self, t: f64) -> bool {
        match *self {
            Maneuver::KeepLane { .. } => false,
            Maneuver::LaneChange {
                start,
                duration,
                return_start,
                ..
            } => {
                t >= start + duration && return_start.is_none_or(|tr| t < tr || t >= tr + duration)
            }
        }
    }
}

impl fmt::Display for Maneuver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Maneuver::KeepLane { lane } => write!(f, "keep lane {lane}"),
            Maneuver::LaneChange {
                from,
                to,
                start,
                duration,
                return_start,
            } => {
                write!(
                    f,
                    "change from lane {from} to lane {to} at t = {start:.2} s over {duration:.2} s"
                )?;
                if let Some(tr) = return_start {
                    write!(f, ", return to lane {from} at t = {tr:.2} s")?;
                }
                Ok(())
            }
        }
    }
}

/// The planner's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The reference: rows at `t_k = k dt`, `k = 0..N`, with the world `[x, y, psi, v]` of
    /// the forward simulation and `delta = alpha = 0` (on the default straight road the
    /// road-frame `[s, y, theta, v]`).
    pub reference: Reference,
    /// The chosen manoeuvre.
    pub maneuver: Maneuver,
    /// Its cost `J`.
    pub cost: f64,
    /// Smallest clearance to each actor over the plan (m), in the order of the actor list: a
    /// lower bound of the continuous clearance, at most `SWEEP_STEP / 2` below it.
    pub min_clearance: Vec<f64>,
    /// Smallest time headway (s) to a leader at the rows (`+inf` if none ever leads).
    pub min_headway: f64,
    /// Smallest time headway (s) at the rows from the end of the last merge on (the whole
    /// plan when keeping the lane).
    pub min_headway_after_merge: f64,
    /// Number of candidates simulated.
    pub candidates: usize,
    /// Number of them that were feasible.
    pub feasible: usize,
}

/// Why [`plan`] did not return a plan.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    /// A setting or input is out of its domain.
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// Every candidate violated a feasibility rule; `closest` describes the one that held
    /// out longest.
    #[error("no feasible candidate among the {checked} checked; the closest ({closest})")]
    NoFeasibleCandidate {
        /// Number of candidates simulated.
        checked: usize,
        /// The candidate whose first violation came latest, and that violation.
        closest: String,
    },
    /// The planned rows did not make a valid reference (not expected for valid input).
    #[error("the planned reference is invalid: {0}")]
    Reference(#[from] Error),
}

// ---------------------------------------------------------------------------------------
// Lateral profile
// ---------------------------------------------------------------------------------------

/// One quintic piece: from `y_a` with lateral speed `p / dur` to `y_a + d` at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Quintic {
    /// Start time `t_s` (s).
    t0: f64,
    /// Duration `T` (s), > 0.
    dur: f64,
    /// Start position `y_a` (m).
    ya: f64,
    /// `p = y'_a T` (m).
    p: f64,
    /// `y_b - y_a` (m).
    d: f64,
}

impl Quintic {
    /// `(y, y', y'')` at time `t` inside the piece.
    fn eval(&self, t: f64) -> (f64, f64, f64) {
        let u = ((t - self.t0) / self.dur).clamp(0.0, 1.0);
        let (u2, u3) = (u * u, u * u * u);
        let (u4, u5) = (u3 * u, u3 * u2);
        let (p, d) = (self.p, self.d);
        let y = self.ya
            + p * (u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5)
            + d * (10.0 * u3 - 15.0 * u4 + 6.0 * u5);
        let yu =
            p * (1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4) + d * (30.0 * u2 - 60.0 * u3 + 30.0 * u4);
        let yuu =
            p * (-36.0 * u + 96.0 * u2 - 60.0 * u3) + d * (60.0 * u - 180.0 * u2 + 120.0 * u3);
        (y, yu / self.dur, yuu / (self.dur * self.dur))
    }
}

/// A lateral profile: contiguous quintic pieces from `t = 0`, then constant.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Lateral {
    pieces: [Quintic; 4],
    n: usize,
    /// Position after the last piece (m).
    y_end: f64,
}

impl Lateral {
    fn constant(y: f64) -> Self {
        let q = Quintic {
            t0: 0.0,
            dur: 1.0,
            ya: y,
            p: 0.0,
            d: 0.0,
        };
        Self {
            pieces: [q; 4],
            n: 0,
            y_end: y,
        }
    }

    /// Appends a piece from the current end (at rest, or with lateral speed `yd_a` for the
    /// first piece) to `y_b` over `[t0, t0 + dur]`.
    fn push(&mut self, t0: f64, dur: f64, yd_a: f64, y_b: f64) {
        let ya = self.y_end;
        self.pieces[self.n] = Quintic {
            t0,
            dur,
            ya,
            p: yd_a * dur,
            d: y_b - ya,
        };
        self.n += 1;
        self.y_end = y_b;
    }

    /// End of the last piece (s) (0 without pieces).
    fn end(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            let q = &self.pieces[self.n - 1];
            q.t0 + q.dur
        }
    }

    /// `(y, y', y'')` at time `t >= 0`.
    fn eval(&self, t: f64) -> (f64, f64, f64) {
        for q in &self.pieces[..self.n] {
            if t <= q.t0 + q.dur {
                return q.eval(t);
            }
        }
        (self.y_end, 0.0, 0.0)
    }
}

#[derive(Debug, Clone, Copy)]
struct Candidate {
    maneuver: Maneuver,
    lateral: Lateral,
}

// ---------------------------------------------------------------------------------------
// Simulation
// ---------------------------------------------------------------------------------------

/// Why a candidate was discarded.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Reason {
    Collision { actor: usize, clearance: f64 },
    OffRoad,
    Headway { actor: usize, follower: bool },
    Blocked { actor: usize },
    LateralSpeed,
    Steering { delta: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Rejection {
    t: f64,
    reason: Reason,
}

/// An actor's predicted footprint at one step, with what the checks need.
#[derive(Debug, Clone, Copy)]
struct ActorSample {
    /// World footprint.
    fp: Footprint,
    /// Station of its centre (m).
    cs: f64,
    /// Road-frame extent.
    ext: Extent,
    lanes: Option<LaneSpan>,
    /// Speed along the road (m/s).
    v_along: f64,
}

/// Per-actor state of the clearance sweep between steps.
#[derive(Debug, Clone, Copy)]
struct Sweep {
    /// Circle lower bound at the previous step (m).
    circle: f64,
    /// Exact distance at the previous step, if computed (m).
    exact: Option<f64>,
}

struct Outcome {
    cost: f64,
    min_headway: f64,
    min_headway_after: f64,
}

/// The curve speed profile `v_curve` on a uniform station grid (see the module doc).
#[derive(Debug, Clone, PartialEq)]
struct CurveSpeed {
    /// Station of the first grid point (m).
    s0: f64,
    /// Grid step (m).
    ds: f64,
    /// `v_curve` at the grid points (m/s); empty on a straight road (no limit).
    v: Vec<f64>,
}

impl CurveSpeed {
    fn new(road: &Road, host: &HostParams, p: &PlannerParams) -> Self {
        let none = Self {
            s0: 0.0,
            ds: CURVE_GRID_STEP,
            v: Vec::new(),
        };
        let line = &road.line;
        if line.is_straight() {
            return none;
        }
        let w = road.width();
        let squeeze = 1.0 - line.max_left_curvature() * w;
        let v_max = host.state[3].max(road.speed_limit);
        let b = -p.comfort_decel;
        let reach = v_max * (p.horizon + p.speed_tau) / squeeze
            + v_max * v_max / (2.0 * b)
            + 2.0 * CURVE_GRID_STEP;
        let m = ((reach / CURVE_GRID_STEP).ceil() as usize).clamp(2, MAX_CURVE_GRID);
        let ds = reach / (m - 1) as f64;
        let s0 = host.state[0];
        let k_eff = |s: f64| {
            let k = line.curvature_at(s);
            k.abs() / (1.0 - k.max(0.0) * w)
        };
        let mut v: Vec<f64> = (0..m)
            .map(|i| {
                let s = s0 + i as f64 * ds;
                let k = k_eff(s).max(k_eff(s + ds));
                if k > 0.0 {
                    (p.max_lateral_accel / k).sqrt()
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        for i in (0..m - 1).rev() {
            v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * b * ds).sqrt());
        }
        Self { s0, ds, v }
    }

    /// `v_curve(s)` (m/s), linearly interpolated, the end values held outside the grid;
    /// `+inf` on a straight road.
    fn at(&self, s: f64) -> f64 {
        let m = self.v.len();
        if m == 0 {
            return f64::INFINITY;
        }
        let u = (s - self.s0) / self.ds;
        if u.is_nan() || u <= 0.0 {
            return self.v[0];
        }
        let i = u.floor() as usize;
        if i + 1 >= m {
            return self.v[m - 1];
        }
        let f = u - i as f64;
        let (a, b) = (self.v[i], self.v[i + 1]);
        if a.is_infinite() || b.is_infinite() {
            return if f < 0.5 { a.min(b) } else { b.min(a) };
        }
        a + f * (b - a)
    }
}

/// Everything shared by the candidates, and the reusable buffers.
struct Planner<'a> {
    road: &'a Road,
    host: &'a HostParams,
    actors: &'a [Actor],
    p: &'a PlannerParams,
    /// Number of steps `N`.
    n: usize,
    /// Actor samples, stage-major: `samples[k * n_actors + j]`, `(N + 1) × n_actors`.
    samples: Vec<ActorSample>,
    /// Road-frame rows `[s, y, theta, v]` of the candidate being simulated, `N + 1`.
    rows: Vec<[f64; 4]>,
    /// The same rows in the world, `[x, y, psi, v]`, `N + 1`.
    world: Vec<[f64; 4]>,
    /// The curve speed profile (see the module doc); empty on a straight road.
    curve: CurveSpeed,
    /// Smallest clearance per actor of the candidate being simulated (m).
    clearance: Vec<f64>,
    /// Sweep state per actor.
    sweep: Vec<Sweep>,
}

impl<'a> Planner<'a> {
    fn new(
        road: &'a Road,
        host: &'a HostParams,
        actors: &'a [Actor],
        p: &'a PlannerParams,
    ) -> Self {
        let n = p.steps();
        let mut samples = Vec::with_capacity((n + 1) * actors.len());
        for k in 0..=n {
            let t = k as f64 * p.dt;
            for a in actors {
                let fp = a.footprint_at(&road.line, t);
                let (cs, ext) = road.frenet_extent(&fp);
                samples.push(ActorSample {
                    fp,
                    cs,
                    ext,
                    lanes: road.lanes_overlapped(ext.y_lo, ext.y_hi),
                    v_along: a.speed_along_road_at(&road.line, t),
                });
            }
        }
        Self {
            road,
            host,
            actors,
            p,
            n,
            samples,
            curve: CurveSpeed::new(road, host, p),
            rows: Vec::with_capacity(n + 1),
            world: Vec::with_capacity(n + 1),
            clearance: vec![f64::INFINITY; actors.len()],
            sweep: vec![
                Sweep {
                    circle: f64::INFINITY,
                    exact: None,
                };
                actors.len()
            ],
        }
    }

    /// Forward-simulates one candidate into `self.rows`; the first violation rejects it.
    fn simulate(&mut self, c: &Candidate) -> Result<Outcome, Rejection> {
        let p = *self.p;
        let (dt, n, na) = (p.dt, self.n, self.actors.len());
        let v_lim = self.road.speed_limit;
        let b = -p.comfort_decel;
        let road_w = self.road.width();
        let merge_end = c.maneuver.merge_end().unwrap_or(0.0);
        let line = &self.road.line;
        let a_lat = p.max_lateral_accel;

        self.rows.clear();
        self.world.clear();
        let [s0, y0, th0, v0] = self.host.state;
        self.rows.push([s0, y0, th0, v0]);
        let (x0w, y0w, psi0) = line.pose_to_world(s0, y0, th0);
        self.world.push([x0w, y0w, psi0, v0]);
        self.clearance.fill(f64::INFINITY);

        let mut a_prev = 0.0;
        let mut cost = 0.0;
        let mut violation_since: Option<f64> = None;
        let mut min_headway = f64::INFINITY;
        let mut min_headway_after = f64::INFINITY;

        for k in 0..=n {
            let t = k as f64 * dt;
            let [s, y, th, v] = self.rows[k];
            let [xw, yw, psi, _] = self.world[k];
            let fp = self.host.footprint_at_pose(xw, yw, psi);
            let (cs, ext) = self.road.frenet_extent(&fp);
            let reject = |reason| Rejection { t, reason };

            // The road.
            if !(ext.y_lo >= 0.0 && ext.y_hi <= road_w) {
                return Err(reject(Reason::OffRoad));
            }

            // Clearance.
            for j in 0..na {
                let cl = self.clearance_step(k, j, &fp);
                if cl < self.clearance[j] {
                    self.clearance[j] = cl;
                }
                if self.clearance[j] < p.safety_margin {
                    return Err(reject(Reason::Collision {
                        actor: j,
                        clearance: self.clearance[j],
                    }));
                }
            }

            // Leaders, followers, desired speed.
            let lanes = self.road.lanes_overlapped(ext.y_lo, ext.y_hi);
            let post = c.maneuver.post_merge(t);
            let mut v_des = v_lim;
            let mut binding: Option<usize> = None;
            let mut nearest = f64::INFINITY;
            let mut violated: Option<(usize, bool)> = None;
            for j in 0..na {
                let a = &self.samples[k * na + j];
                let shares = match (lanes, a.lanes) {
                    (Some(h), Some(o)) => h.intersects(&o),
                    _ => false,
                };
                if !shares {
                    continue;
                }
                let vj = a.v_along;
                match relative_extents(cs, &ext, a.cs, &a.ext) {
                    Relative::Ahead(g) => {
                        let v_hw = (g - p.min_gap) / p.time_headway;
                        let v_brk = vj + (2.0 * b * (g - p.min_gap).max(0.0)).sqrt();
                        let vj_des = v_hw.min(v_brk);
                        if vj_des < v_des {
                            v_des = vj_des;
                            binding = Some(j);
                        }
                        nearest = nearest.min(g);
                        if post && g < p.min_gap + p.time_headway * v - HEADWAY_GAP_SLACK {
                            violated.get_or_insert((j, false));
                        }
                    }
                    Relative::Behind(g) => {
                        if post && g < p.min_gap + p.time_headway * vj.max(0.0) - HEADWAY_GAP_SLACK
                        {
                            violated.get_or_insert((j, true));
                        }
                    }
                }
            }
            let v_des = v_des
                .min(self.curve.at(s + v * p.speed_tau))
                .clamp(0.0, v_lim);
            if v >= SPEED_EPS {
                let h = nearest / v;
                min_headway = min_headway.min(h);
                if t >= merge_end {
                    min_headway_after = min_headway_after.min(h);
                }
            }
            match violated {
                Some((actor, follower)) => {
                    let since = *violation_since.get_or_insert(t);
                    if t - since > p.headway_grace + GRID_SLACK {
                        return Err(reject(Reason::Headway { actor, follower }));
                    }
                }
                None => violation_since = None,
            }
            if let Some(j) = binding
                && self.samples[k * na + j].v_along.abs() < PARKED_SPEED
                && (v < STANDSTILL_SPEED || k == n)
            {
                return Err(reject(Reason::Blocked { actor: j }));
            }
            if k == n {
                break;
            }

            // Longitudinal step.
            let kap = line.curvature_at(s);
            let sd = v * th.cos() / (1.0 - kap * y);
            let mut a = ((v_des - v) / p.speed_tau).clamp(p.max_decel, p.max_accel);
            let mut v1 = v + a * dt;
            if v1 < 0.0 {
                v1 = 0.0;
                a = -v / dt;
            }
            // The curve limit at the predicted station, as far as the deceleration allows.
            let s_pred = s + dt * sd;
            let k_pred = line.curvature_at(s_pred);
            if k_pred != 0.0 {
                let v_cap = (a_lat * (1.0 - k_pred * y) / k_pred.abs()).sqrt();
                let v_floor = (v + p.max_decel * dt).max(0.0);
                if v1 > v_cap.max(v_floor) {
                    v1 = v_cap.max(v_floor);
                    a = (v1 - v) / dt;
                }
            }

            // Lateral step and the pose.
            let (_, _, ydd) = c.lateral.eval(t);
            let (y1, yd1, _) = c.lateral.eval(t + dt);
            let th1 = if v1 >= SPEED_EPS {
                let r = yd1 / v1;
                if r.abs() >= 1.0 {
                    return Err(reject(Reason::LateralSpeed));
                }
                r.asin()
            } else if yd1 == 0.0 {
                th
            } else {
                return Err(reject(Reason::LateralSpeed));
            };
            let k1 = line.curvature_at(s_pred);
            let s1 = s + 0.5 * dt * (sd + v1 * th1.cos() / (1.0 - k1 * y1));
            let (x1w, y1w, psi1) = line.pose_to_world(s1, y1, th1);
            let v_mid = 0.5 * (v + v1);
            if v_mid >= SPEED_EPS {
                let delta = (p.wheelbase * (psi1 - psi) / (dt * v_mid)).atan();
                if delta.abs() > p.max_steer {
                    return Err(reject(Reason::Steering { delta }));
                }
            }

            let jerk = (a - a_prev) / dt;
            cost += dt
                * ((v - v_lim).powi(2)
                    + p.w_lat_accel * ydd * ydd
                    + p.w_accel * a * a
                    + p.w_jerk * jerk * jerk);
            a_prev = a;
            self.rows.push([s1, y1, th1, v1]);
            self.world.push([x1w, y1w, psi1, v1]);
        }
        cost += p.w_completion * c.lateral.end();
        Ok(Outcome {
            cost,
            min_headway,
            min_headway_after,
        })
    }

    /// A lower bound of the clearance to actor `j` over the step ending at `k` (at `k = 0`:
    /// the distance at `t = 0`); `+inf` when the coarse test shows it cannot lower the
    /// running minimum. Updates the sweep state.
    fn clearance_step(&mut self, k: usize, j: usize, fp: &Footprint) -> f64 {
        let na = self.actors.len();
        let a = self.samples[k * na + j];
        let r_sum = fp.circumradius() + a.fp.circumradius();
        let circle = (fp.center.0 - a.fp.center.0).hypot(fp.center.1 - a.fp.center.1) - r_sum;
        if k == 0 {
            let f = distance(fp, &a.fp);
            self.sweep[j] = Sweep {
                circle,
                exact: Some(f),
            };
            return f;
        }
        let prev = self.sweep[j];
        let [s0, y0, th0, _] = self.world[k - 1];
        let [s1, y1, th1, _] = self.world[k];
        let a0 = self.samples[(k - 1) * na + j];
        let rel = (
            (s1 - s0) - (a.fp.center.0 - a0.fp.center.0),
            (y1 - y0) - (a.fp.center.1 - a0.fp.center.1),
        );
        let arm = (0.5 * self.host.length - self.host.rear_overhang).abs() + fp.circumradius();
        let d_lip = rel.0.hypot(rel.1)
            + arm * (th1 - th0).abs()
            + a.fp.circumradius() * (a.fp.heading - a0.fp.heading).abs();
        if 0.5 * (prev.circle + circle - d_lip) >= self.clearance[j] {
            self.sweep[j] = Sweep {
                circle,
                exact: None,
            };
            return f64::INFINITY;
        }
        let f0 = match prev.exact {
            Some(f) => f,
            None => distance(&self.host.footprint_at_pose(s0, y0, th0), &a0.fp),
        };
        let f1 = distance(fp, &a.fp);
        self.sweep[j] = Sweep {
            circle,
            exact: Some(f1),
        };
        let bound = 0.5 * (f0 + f1 - d_lip);
        if bound >= f0.min(f1) - 0.5 * SWEEP_STEP || bound >= self.clearance[j] {
            return bound.max(0.0);
        }
        // Refine: m pieces of relative motion <= SWEEP_STEP each.
        let m = ((d_lip / SWEEP_STEP).ceil() as usize).clamp(1, MAX_SWEEP_PIECES);
        let piece = d_lip / m as f64;
        let t0 = (k - 1) as f64 * self.p.dt;
        let actor = &self.actors[j];
        let mut best = f64::INFINITY;
        let mut f_prev = f0;
        for i in 1..=m {
            let f_i = if i == m {
                f1
            } else {
                let u = i as f64 / m as f64;
                let h = self.host.footprint_at_pose(
                    s0 + u * (s1 - s0),
                    y0 + u * (y1 - y0),
                    th0 + u * (th1 - th0),
                );
                distance(&h, &actor.footprint_at(&self.road.line, t0 + u * self.p.dt))
            };
            best = best.min(0.5 * (f_prev + f_i - piece));
            f_prev = f_i;
        }
        best.max(0.0)
    }
}

/// The candidate list in the documented order.
fn candidates(
    road: &RoadParams,
    host: &HostParams,
    p: &PlannerParams,
    lane: usize,
    target: Option<usize>,
) -> Vec<Candidate> {
    let [_, y0, th0, v0] = host.state;
    let yd0 = v0 * th0.sin();
    let y_c = road.lane_center(lane);
    let settle_needed = y0 != y_c || yd0 != 0.0;
    let t_end = p.steps() as f64 * p.dt + GRID_SLACK;
    let mut out = Vec::new();

    let mut keep = Lateral::constant(y0);
    if settle_needed {
        keep.push(0.0, p.change_duration.min, yd0, y_c);
    }
    out.push(Candidate {
        maneuver: Maneuver::KeepLane { lane },
        lateral: keep,
    });

    let Some(to) = target else {
        return out;
    };
    let y_t = road.lane_center(to);
    for t0 in p.change_start.values() {
        for dur in p.change_duration.values() {
            let mut lat = Lateral::constant(y0);
            if t0 > 0.0 {
                lat.push(0.0, t0, yd0, y_c);
                lat.push(t0, dur, 0.0, y_t);
            } else {
                lat.push(0.0, dur, yd0, y_t);
            }
            let change = |return_start| Maneuver::LaneChange {
                from: lane,
                to,
                start: t0,
                duration: dur,
                return_start,
            };
            if !p.return_to_lane {
                if lat.end() <= t_end {
                    out.push(Candidate {
                        maneuver: change(None),
                        lateral: lat,
                    });
                }
                continue;
            }
            for hold in p.return_hold.values() {
                let tr = t0 + dur + hold;
                let mut l = lat;
                if hold > 0.0 {
                    l.push(t0 + dur, hold, 0.0, y_t);
                }
                l.push(tr, dur, 0.0, y_c);
                if l.end() <= t_end {
                    out.push(Candidate {
                        maneuver: change(Some(tr)),
                        lateral: l,
                    });
                }
            }
        }
    }
    out
}

fn describe(r: &Rejection, c: &Candidate, actors: &[Actor], p: &PlannerParams) -> String {
    let why = match r.reason {
        Reason::Collision { actor, clearance } => format!(
            "clearance {clearance:.2} m to `{}` below planner.safety_margin = {} m",
            actors[actor].name, p.safety_margin
        ),
        Reason::OffRoad => "the host footprint leaves the road".to_string(),
        Reason::Headway {
            actor,
            follower: false,
        } => format!(
            "gap to `{}` ahead below min_gap + time_headway * v for more than {} s after the merge",
            actors[actor].name, p.headway_grace
        ),
        Reason::Headway {
            actor,
            follower: true,
        } => format!(
            "cuts in: `{}` behind closer than min_gap + time_headway * its speed for more than {} s",
            actors[actor].name, p.headway_grace
        ),
        Reason::Blocked { actor } => {
            format!("queued behind the parked `{}`", actors[actor].name)
        }
        Reason::LateralSpeed => "the lateral speed exceeds the speed".to_string(),
        Reason::Steering { delta } => format!(
            "needs a steering angle of {delta:.3} rad beyond planner.max_steer = {} rad",
            p.max_steer
        ),
    };
    format!("{}: {} at t = {:.2} s", c.maneuver, why, r.t)
}

/// Plans the host's motion among the actors: the least-cost feasible candidate of the
/// module doc, as a reference at the planner's `dt`.
///
/// # Errors
///
/// [`PlanError::Settings`] for invalid road, host, actors or settings (a host that is off
/// the road, or a target lane that does not exist or is the host's own lane, is named by
/// `host.state` and `planner.target_lane`), and [`PlanError::NoFeasibleCandidate`] when
/// every candidate violates a rule of the module doc.
pub fn plan(
    road: &RoadParams,
    host: &HostParams,
    actors: &[Actor],
    params: &PlannerParams,
) -> Result<Plan, PlanError> {
    let road = &Road::new(road)?;
    host.validate()?;
    validate_actors(actors)?;
    params.validate()?;
    params.check_work(actors.len())?;
    let x0 = road.host_initial_state(host);
    if !road.contains(&host.footprint(&x0)) {
        return Err(SettingsError::new(
            "host.state",
            format!(
                "the host footprint at y = {} m is not within the road [0, {}] m",
                host.state[1],
                road.width()
            ),
        )
        .into());
    }
    let lane = road
        .lane_of(host.state[1])
        .expect("the footprint is on the road, so is its rear axle");
    let target = match params.target_lane {
        Some(t) if t >= road.lanes => {
            return Err(SettingsError::new(
                "planner.target_lane",
                format!(
                    "lane {t} does not exist (the road has {} lanes)",
                    road.lanes
                ),
            )
            .into());
        }
        Some(t) if t == lane => {
            return Err(SettingsError::new(
                "planner.target_lane",
                format!("is the host's own lane {t}"),
            )
            .into());
        }
        Some(t) => Some(t),
        None if lane + 1 < road.lanes => Some(lane + 1),
        None if lane > 0 => Some(lane - 1),
        None => None,
    };

    let cands = candidates(road, host, params, lane, target);
    let mut pl = Planner::new(road, host, actors, params);
    let mut best_rows: Vec<[f64; 4]> = Vec::with_capacity(pl.n + 1);
    let mut best_world: Vec<[f64; 4]> = Vec::with_capacity(pl.n + 1);
    let mut best: Option<(usize, Outcome, Vec<f64>)> = None;
    let mut closest: Option<(usize, Rejection)> = None;
    let mut feasible = 0;
    for (i, c) in cands.iter().enumerate() {
        match pl.simulate(c) {
            Ok(out) => {
                feasible += 1;
                if best.as_ref().is_none_or(|(_, b, _)| out.cost < b.cost) {
                    std::mem::swap(&mut pl.rows, &mut best_rows);
                    std::mem::swap(&mut pl.world, &mut best_world);
                    let mut cl = best.take().map(|(_, _, v)| v).unwrap_or_default();
                    cl.clone_from(&pl.clearance);
                    best = Some((i, out, cl));
                }
            }
            Err(r) => {
                if closest.as_ref().is_none_or(|(_, b)| r.t > b.t) {
                    closest = Some((i, r));
                }
            }
        }
    }
    let Some((i, out, min_clearance)) = best else {
        let (ci, r) = closest.expect("at least the keep-lane candidate was checked");
        return Err(PlanError::NoFeasibleCandidate {
            checked: cands.len(),
            closest: describe(&r, &cands[ci], actors, params),
        });
    };
    let t: Vec<f64> = (0..best_rows.len()).map(|k| k as f64 * params.dt).collect();
    let x: Vec<State> = best_world
        .iter()
        .map(|&[s, y, th, v]| State::new(s, y, th, 0.0, v, 0.0))
        .collect();
    Ok(Plan {
        reference: Reference::new(t, x)?,
        maneuver: cands[i].maneuver,
        cost: out.cost,
        min_clearance,
        min_headway: out.min_headway,
        min_headway_after_merge: out.min_headway_after,
        candidates: cands.len(),
        feasible,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road::LaneSpan;
    use mptrack::model::idx;

    /// Rounding of sums of O(100) m positions: far below any physical length.
    const FP_TOL: f64 = 1e-9;
    /// The trapezoid rows against `y' = v sin theta`: consistent with eq. 2b to the
    /// O(dt^2 |y'''|) error of the trapezoid rule, ~1e-3 m/s for these lane changes.
    const KINEMATIC_TOL: f64 = 1e-2;
    /// Central differences of the quintic with h = 1e-5 s: truncation ~ h^2 |y''''| ~ 1e-9,
    /// rounding ~ eps |y'| / h ~ 1e-10.
    const FD_TOL: f64 = 1e-6;
    /// Euler discretisation of the speed loop at dt = 0.1 s changes the distance lost to
    /// the acceleration by about 0.04 m against the continuous-time value.
    const LOSS_TOL: f64 = 0.1;

    fn evasion() -> (RoadParams, HostParams, Vec<Actor>, PlannerParams) {
        let road = RoadParams::default();
        let host = HostParams::new([0.0, 1.75, 0.0, 25.0]);
        let actors = vec![
            Actor::new("van", 120.0, 1.2, 0.0).with_size(5.5, 2.1),
            Actor::new("car", 10.0, 5.25, 22.0),
        ];
        (road, host, actors, PlannerParams::default())
    }

    fn rows(plan: &Plan) -> impl Iterator<Item = (f64, &State)> {
        let r = &plan.reference;
        r.times().iter().copied().zip(r.states().iter())
    }

    #[test]
    fn quintic_meets_its_boundary_conditions() {
        let q = Quintic {
            t0: 2.0,
            dur: 4.0,
            ya: 1.0,
            p: 0.3 * 4.0,
            d: 3.5,
        };
        let (y, yd, ydd) = q.eval(2.0);
        assert!((y - 1.0).abs() < FP_TOL && (yd - 0.3).abs() < FP_TOL && ydd.abs() < FP_TOL);
        let (y, yd, ydd) = q.eval(6.0);
        assert!((y - 4.5).abs() < FP_TOL && yd.abs() < FP_TOL && ydd.abs() < FP_TOL);
        let h = 1e-5;
        for t in [2.5, 3.7, 5.1] {
            let (_, yd, ydd) = q.eval(t);
            let (yp, ydp, _) = q.eval(t + h);
            let (ym, ydm, _) = q.eval(t - h);
            assert!(((yp - ym) / (2.0 * h) - yd).abs() < FD_TOL);
            assert!(((ydp - ydm) / (2.0 * h) - ydd).abs() < FD_TOL);
        }
    }

    #[test]
    fn evasion_changes_lanes_behind_the_car_without_collision() {
        let (road, host, actors, p) = evasion();
        let plan = plan(&road, &host, &actors, &p).unwrap();
        let road = Road::new(&road).unwrap();
        let line = road.line.clone();
        let Maneuver::LaneChange {
            from,
            to,
            return_start,
            ..
        } = plan.maneuver
        else {
            panic!("expected a lane change, got {}", plan.maneuver);
        };
        assert_eq!((from, to, return_start), (0, 1, None));
        let merge_end = plan.maneuver.merge_end().unwrap();

        // Clearance as reported, and re-checked at 10 ms on the interpolated reference.
        for (j, c) in plan.min_clearance.iter().enumerate() {
            assert!(*c >= p.safety_margin, "{}: {c}", actors[j].name);
        }
        let r = &plan.reference;
        let mut k = 0;
        while k as f64 * 0.01 <= r.t_end() {
            let t = k as f64 * 0.01;
            let fp = host_footprint(&host, &r.sample(t));
            assert!(road.contains(&fp), "off the road at {t}");
            for (j, a) in actors.iter().enumerate() {
                let d = distance(&fp, &actor_footprint(&line, a, t));
                assert!(
                    d >= plan.min_clearance[j] - FP_TOL,
                    "{} at {t}: {d}",
                    a.name
                );
            }
            k += 1;
        }

        // Alongside the van the host is out of its way by the margin.
        let van = actor_footprint(&line, &actors[0], 0.0).extent();
        let mut passed = false;
        for (t, x) in rows(&plan) {
            let e = host_footprint(&host, x).extent();
            if e.s_hi >= van.s_lo && e.s_lo <= van.s_hi {
                assert!(
                    e.y_lo >= van.y_hi + p.safety_margin,
                    "beside the van at {t}"
                );
            }
            passed |= e.s_lo > van.s_hi;
        }
        assert!(passed, "the host never passes the van");

        // After the merge: in the left lane behind the car, with the headway.
        for (t, x) in rows(&plan) {
            if t < merge_end {
                continue;
            }
            let fp = host_footprint(&host, x);
            let car = actor_footprint(&line, &actors[1], t).extent();
            assert!(fp.extent().s_hi < car.s_lo, "not behind the car at {t}");
            assert_eq!(
                road.lanes_of(&fp),
                Some(LaneSpan { first: 1, last: 1 }),
                "{t}"
            );
        }
        assert!(
            plan.min_headway_after_merge >= p.time_headway,
            "{}",
            plan.min_headway_after_merge
        );
        // The reported headway is the public helper's over the rows.
        let h = rows(&plan)
            .map(|(t, x)| time_headway(x, &host, &actors, t, &road))
            .fold(f64::INFINITY, f64::min);
        assert_eq!(h, plan.min_headway);
        assert_eq!(plan.candidates, 1 + 33 * 9);
    }

    #[test]
    fn reference_follows_the_kinematics_and_the_bounds() {
        let (road, host, actors, p) = evasion();
        let plan = plan(&road, &host, &actors, &p).unwrap();
        let x = plan.reference.states();
        assert_eq!(x.len(), 201);
        assert!((plan.reference.t_end() - 20.0).abs() < FP_TOL);
        for k in 0..x.len() - 1 {
            let (a, b) = (&x[k], &x[k + 1]);
            let acc = (b[idx::V] - a[idx::V]) / p.dt;
            assert!(
                acc <= p.max_accel + FP_TOL && acc >= p.max_decel - FP_TOL,
                "{k}: {acc}"
            );
            let yd = (b[idx::Y] - a[idx::Y]) / p.dt;
            let yd_model =
                0.5 * (a[idx::V] * a[idx::THETA].sin() + b[idx::V] * b[idx::THETA].sin());
            assert!(
                (yd - yd_model).abs() < KINEMATIC_TOL,
                "{k}: {yd} vs {yd_model}"
            );
            assert!(b[idx::DELTA] == 0.0 && b[idx::ALPHA] == 0.0);
            assert!(b[idx::V] <= road.speed_limit);
        }
    }

    #[test]
    fn keeps_the_lane_and_reaches_the_limit_on_an_empty_road() {
        let (road, host, _, p) = evasion();
        let plan = plan(&road, &host, &[], &p).unwrap();
        assert_eq!(plan.maneuver, Maneuver::KeepLane { lane: 0 });
        let x = plan.reference.states();
        for k in 0..x.len() {
            assert_eq!((x[k][idx::Y], x[k][idx::THETA]), (1.75, 0.0));
            if k > 0 {
                let dv = x[k][idx::V] - x[k - 1][idx::V];
                assert!(dv >= 0.0 && dv <= p.max_accel * p.dt + FP_TOL, "{k}: {dv}");
            }
        }
        let last = x[x.len() - 1];
        assert!((last[idx::V] - 27.0).abs() < FP_TOL);
        // Distance lost to the acceleration from 25 to 27 m/s in continuous time: 0.84 m
        // while saturated at 2 m/s^2 (to 26.2 m/s, 0.6 s), then the exponential tail
        // 0.8 m/s * tau_v = 0.32 m.
        let lost = 27.0 * 20.0 - last[idx::S];
        assert!((lost - 1.16).abs() < LOSS_TOL, "{lost}");
        assert_eq!(plan.min_headway, f64::INFINITY);
    }

    #[test]
    fn blocked_road_is_an_error() {
        let (road, host, _, p) = evasion();
        let vans = [
            Actor::new("van_right", 120.0, 1.75, 0.0).with_size(5.5, 2.1),
            Actor::new("van_left", 120.0, 5.25, 0.0).with_size(5.5, 2.1),
        ];
        match plan(&road, &host, &vans, &p) {
            Err(PlanError::NoFeasibleCandidate { checked, closest }) => {
                assert_eq!(checked, 1 + 33 * 9);
                assert!(closest.contains("van"), "{closest}");
            }
            other => panic!("expected NoFeasibleCandidate, got {other:?}"),
        }
    }

    #[test]
    fn same_input_same_plan() {
        let (road, host, actors, p) = evasion();
        let a = plan(&road, &host, &actors, &p).unwrap();
        let b = plan(&road, &host, &actors, &p).unwrap();
        assert_eq!(a, b);
        let bits = |p: &Plan| -> Vec<u64> {
            p.reference
                .states()
                .iter()
                .flat_map(|x| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                .collect()
        };
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.cost.to_bits(), b.cost.to_bits());
    }

    #[test]
    fn returns_to_the_lane_after_passing() {
        let (road, host, mut actors, p) = evasion();
        actors.truncate(1);
        let p = PlannerParams {
            return_to_lane: true,
            ..p
        };
        let plan = plan(&road, &host, &actors, &p).unwrap();
        let Maneuver::LaneChange {
            return_start: Some(_),
            ..
        } = plan.maneuver
        else {
            panic!("expected a return, got {}", plan.maneuver);
        };
        assert!(plan.min_clearance[0] >= p.safety_margin);
        let last = plan.reference.states().last().copied().unwrap();
        assert!((last[idx::Y] - 1.75).abs() < FP_TOL);
        assert!(last[idx::S] > 120.0);
    }

    /// A left curve of R = 300 m (clothoid entry) with a slower car ahead in the host's lane.
    fn curve_scene(k: f64) -> (RoadParams, HostParams, Vec<Actor>, PlannerParams) {
        use crate::road::RoadSegment;
        let road = RoadParams {
            speed_limit: 25.0,
            segments: vec![
                RoadSegment::line(30.0),
                RoadSegment::clothoid(60.0, 0.0, k),
                // At most 2.5 rad of turn: the line must not come back near itself.
                RoadSegment::arc((2.5 / k).min(900.0), k),
            ],
            ..RoadParams::default()
        };
        let host = HostParams::new([100.0, 1.75, 0.0, 25.0]);
        let actors = vec![Actor::new("slow", 160.0, 1.75, 15.0)];
        (road, host, actors, PlannerParams::default())
    }

    /// The Frenet projection of O(1e3) m world points is exact to ~1e-9 m; corners of
    /// footprints are compared with the road edges at this tolerance.
    const FRENET_TOL: f64 = 1e-7;
    /// The curve cap uses the curvature at the Euler-predicted station `s_k + dt s'_k`,
    /// which differs from the planned `s_k+1` by `dt^2 |a| / 2 <= 0.02` m; on the clothoid
    /// the curvature changes by `0.02 m * kappa / 60 m` over that, i.e. the speed bound by
    /// a relative 1e-6 (2.5e-5 m/s at 25 m/s), and the offset used is `y_k`, not `y_k+1`,
    /// a relative `kappa |y_k+1 - y_k| / 2 <= 1e-4`.
    const CURVE_CAP_TOL: f64 = 5e-3;
    /// The preview plans for the tightest lane path (`kappa_eff` at the left edge, a 1.8 %
    /// lower speed bound than the lane centre's at R = 100 m on a 3.5 m road): the speed in
    /// the arc is between `sqrt(a_lat / kappa_eff)` and the host lane's bound.
    const ARC_SPEED_SLACK: f64 = 0.04;

    #[test]
    fn lane_change_on_a_curve_stays_on_the_road_and_ends_on_the_lane_centre() {
        let (road_p, host, actors, p) = curve_scene(1.0 / 300.0);
        let plan = plan(&road_p, &host, &actors, &p).unwrap();
        let Maneuver::LaneChange { to: 1, .. } = plan.maneuver else {
            panic!("expected a change to lane 1, got {}", plan.maneuver);
        };
        let merge_end = plan.maneuver.merge_end().unwrap();
        let road = Road::new(&road_p).unwrap();
        let r = &plan.reference;
        let mut k = 0;
        while k as f64 * 0.01 <= r.t_end() {
            let t = k as f64 * 0.01;
            let fp = host_footprint(&host, &r.sample(t));
            let (_, e) = road.frenet_extent(&fp);
            assert!(
                e.y_lo >= -FRENET_TOL && e.y_hi <= road.width() + FRENET_TOL,
                "off the road at {t}: {e:?}"
            );
            for a in &actors {
                assert!(
                    distance(&fp, &a.footprint_at(&road.line, t)) >= p.safety_margin - SWEEP_STEP
                );
            }
            k += 1;
        }
        // After the merge: on the centre of lane 1, heading along the road.
        for (t, x) in rows(&plan) {
            if t < merge_end {
                continue;
            }
            let (s, y) = road.line.to_frenet(x[idx::S], x[idx::Y]);
            assert!((y - road.lane_center(1)).abs() < FRENET_TOL, "{t}: y = {y}");
            let rel = x[idx::THETA] - road.line.heading_at(s);
            assert!(rel.abs() < FRENET_TOL, "{t}: relative heading {rel}");
        }
        // The world reference is the road frame mapped: the first row is the host's pose.
        let x0 = r.states()[0];
        let w0 = road.host_initial_state(&host);
        assert_eq!(
            (x0[idx::S], x0[idx::Y], x0[idx::THETA]),
            (w0[idx::S], w0[idx::Y], w0[idx::THETA])
        );
    }

    #[test]
    fn curve_speed_limit_holds_along_the_plan() {
        // R = 100 m: 25 m/s would need 6.25 m/s^2; the limit of 3 m/s^2 allows ~17 m/s.
        let (mut road_p, _, _, p) = curve_scene(0.01);
        road_p.lanes = 1;
        let host = HostParams::new([0.0, 1.75, 0.0, 25.0]);
        let plan = plan(&road_p, &host, &[], &p).unwrap();
        assert_eq!(plan.maneuver, Maneuver::KeepLane { lane: 0 });
        let road = Road::new(&road_p).unwrap();
        let mut braked_before = false;
        let mut min_v = f64::INFINITY;
        for (t, x) in rows(&plan) {
            let (s, y) = road.line.to_frenet(x[idx::S], x[idx::Y]);
            let k = road.line.curvature_at(s);
            let v = x[idx::V];
            min_v = min_v.min(v);
            if k != 0.0 {
                let v_cap = (p.max_lateral_accel * (1.0 - k * y) / k.abs()).sqrt();
                assert!(v <= v_cap * (1.0 + CURVE_CAP_TOL), "{t}: v = {v} > {v_cap}");
            } else if v < 25.0 - 1.0 {
                braked_before = true;
            }
        }
        assert!(braked_before, "no braking before the curve");
        // In the arc the speed settles at the bound of the lane: sqrt(3 (100 - 1.75)).
        let v_arc = (3.0f64 * (100.0 - 1.75)).sqrt();
        assert!(
            min_v > v_arc * (1.0 - ARC_SPEED_SLACK) && min_v <= v_arc * (1.0 + CURVE_CAP_TOL),
            "{min_v} vs {v_arc}"
        );
        // The implied steering accounts for the road's curvature: within the optimizer's
        // bound although the road alone needs atan(2.8 / 98.25) = 0.0285 rad.
        let xs = plan.reference.states();
        let in_arc = |x: &State| {
            let (s, _) = road.line.to_frenet(x[idx::S], x[idx::Y]);
            s > 90.0 + 1.0 && s < road.line.length() - 1.0
        };
        let mut checked = 0;
        for w in xs.windows(2) {
            if in_arc(&w[0]) && in_arc(&w[1]) {
                let dpsi = w[1][idx::THETA] - w[0][idx::THETA];
                let v_mid = 0.5 * (w[0][idx::V] + w[1][idx::V]);
                let delta = (p.wheelbase * dpsi / (p.dt * v_mid)).atan();
                assert!((delta - (2.8f64 / 98.25).atan()).abs() < FP_TOL, "{delta}");
                checked += 1;
            }
        }
        assert!(checked > 50, "{checked}");
    }

    /// Points on a circle make the circle (module doc of `reference_line`); the plans on the
    /// two descriptions of the road differ by the rounding of the biarc construction over
    /// ~100 arcs, far below a millimetre.
    const POLYLINE_PLAN_TOL: f64 = 1e-6;

    #[test]
    fn a_polyline_road_plans_like_the_segments_it_samples() {
        let r = 300.0;
        let (seg_road, host, actors, p) = curve_scene(1.0 / r);
        let line = seg_road.reference_line();
        // The arc part sampled every 5 m; the road before it given as a straight start.
        let pts: Vec<[f64; 2]> = (0..=180)
            .map(|i| {
                let (x, y) = line.to_world(90.0 + 5.0 * i as f64, 0.0);
                [x, y]
            })
            .collect();
        let poly_road = RoadParams {
            segments: Vec::new(),
            points: pts,
            ..seg_road.clone()
        };
        // The host and the actor moved to the polyline's stations (it starts at s = 90).
        let host2 = HostParams::new([host.state[0] + 10.0, 1.75, 0.0, 25.0]);
        let seg_host = HostParams::new([host.state[0] + 100.0, 1.75, 0.0, 25.0]);
        let shift = |a: &Actor, ds: f64| Actor::new(a.name.clone(), a.s + ds, a.y, a.speed);
        let a = plan(&seg_road, &seg_host, &[shift(&actors[0], 100.0)], &p).unwrap();
        let b = plan(&poly_road, &host2, &[shift(&actors[0], 10.0)], &p).unwrap();
        assert_eq!(a.maneuver, b.maneuver);
        for (x, y) in a.reference.states().iter().zip(b.reference.states()) {
            assert!((x - y).abs().max() < POLYLINE_PLAN_TOL, "{x} vs {y}");
        }
    }

    /// A trajectory sampled from constant-speed motion is interpolated exactly up to the
    /// rounding of O(500) m positions.
    const TRAJECTORY_TOL: f64 = 1e-9;

    #[test]
    fn a_trajectory_actor_is_planned_around_like_the_lane_actor_it_copies() {
        let (road, host, actors, p) = evasion();
        let car = &actors[1];
        // The car's motion as world samples every 2 s (linear motion: exact interpolation).
        let traj: Vec<[f64; 5]> = (0..=12)
            .map(|i| {
                let t = 2.0 * i as f64;
                [t, car.s + car.speed * t, car.y, 0.0, car.speed]
            })
            .collect();
        let copy = Actor::with_trajectory("car", traj);
        let line = crate::road::ReferenceLine::default();
        for t in [0.0, 0.05, 3.3, 17.9] {
            let (a, b) = (car.footprint_at(&line, t), copy.footprint_at(&line, t));
            assert!((a.center.0 - b.center.0).abs() < TRAJECTORY_TOL);
            assert_eq!((a.center.1, a.heading), (b.center.1, b.heading));
        }
        let a = plan(&road, &host, &actors, &p).unwrap();
        let b = plan(&road, &host, &[actors[0].clone(), copy], &p).unwrap();
        assert_eq!(a.maneuver, b.maneuver);
        for (x, y) in a.reference.states().iter().zip(b.reference.states()) {
            assert!((x - y).abs().max() < TRAJECTORY_TOL * 10.0, "{x} vs {y}");
        }
    }

    #[test]
    fn validation_names_fields() {
        let (road, host, actors, p) = evasion();
        let field = |q: PlannerParams| q.validate().unwrap_err().field;
        assert_eq!(field(PlannerParams { dt: 0.0, ..p }), "planner.dt");
        assert_eq!(
            field(PlannerParams {
                comfort_decel: -5.0,
                ..p
            }),
            "planner.comfort_decel"
        );
        assert_eq!(
            field(PlannerParams {
                speed_tau: 0.05,
                ..p
            }),
            "planner.speed_tau"
        );
        let grid = SampleGrid::new(0.0, 7.0, 0.5);
        assert_eq!(
            field(PlannerParams {
                change_duration: grid,
                ..p
            }),
            "planner.change_duration.min"
        );
        let err = |q: &PlannerParams, h: &HostParams| match plan(&road, h, &actors, q) {
            Err(PlanError::Settings(e)) => e.field,
            other => panic!("{other:?}"),
        };
        let to = |lane| PlannerParams {
            target_lane: Some(lane),
            ..p
        };
        assert_eq!(err(&to(2), &host), "planner.target_lane");
        assert_eq!(err(&to(0), &host), "planner.target_lane");
        assert_eq!(
            err(&p, &HostParams::new([0.0, 0.5, 0.0, 25.0])),
            "host.state"
        );
    }

    #[test]
    fn serde_defaults_and_unknown_fields() {
        let q: PlannerParams = toml::from_str("horizon = 15.0\ntarget_lane = 1").unwrap();
        assert_eq!(
            q,
            PlannerParams {
                horizon: 15.0,
                target_lane: Some(1),
                ..Default::default()
            }
        );
        let q: PlannerParams =
            toml::from_str("change_start = { min = 1.0, max = 2.0, step = 0.5 }").unwrap();
        assert_eq!(
            q.change_start.values().collect::<Vec<_>>(),
            vec![1.0, 1.5, 2.0]
        );
        assert!(toml::from_str::<PlannerParams>("headway = 2.0").is_err());
        let d = PlannerParams::default();
        assert_eq!(
            (d.change_start.count(), d.change_duration.count(), d.steps()),
            (33, 9, 200)
        );
    }
}
