//! The feedback-feedforward scheme of Fig. 1 and its two rates (Sec. III.B).
//!
//! Every optimizer step (`dt = 0.1 s`) the trajectory optimization runs on the reference
//! window `[t, t + N dt]` and yields the feedforward `U_ff*` (held over each optimizer
//! step) and the nominal trajectory `tau`, which is interpolated linearly onto the feedback
//! grid (`dt_fb = 0.02 s`); the TVLQR gains are recomputed about it. Every feedback step the
//! filtered state `x_est` gives the error `x_err = x_est - x_nom(t)` and
//!
//! ```text
//! u = sat(u_ff(t) + u_fb),   u_fb = -K_k [x_err; v_int],   v_int <- v_int + C x_err
//! ```
//!
//! Replanning is driven by time: the optimizer runs at the first step whose `t` reaches the
//! next optimizer instant `t_0 + j dt`, so a loop that jitters or drops ticks replans on
//! schedule.
//!
//! # Frames
//! With `optimizer.frame = "path"` the scheme works in the Frenet coordinates of the
//! reference's own path ([`crate::path`]): the reference, the measured state, the nominal and
//! the errors are all `[sigma, d, theta_e, delta, v, alpha]`, the optimizer uses eq. 3 (or the
//! Jacobian) in that frame and the TVLQR the Jacobian of [`crate::linearize::FrenetModel`].
//! Inputs are frame-free. What the controller reports ([`StepOutput`]) is in world
//! coordinates.
//!
//! # Initial state and resets
//! The optimizer's initial state is the nominal state at `t` of the previous solution (the
//! feedforward path of Fig. 1 has no arrow from the vehicle; `initial_state = "nominal"`), or
//! the filtered measured state (`"measured"`); in both modes the scheme resets to the measured
//! state (and clears the integrator) when the nominal drifts further than the reset
//! thresholds from it. The previous inputs `u(t-1), ..., u(t-M)` of eq. 6 are the feedforward
//! values actually applied; after a reset `u(t-1)` is the command actually applied (clipped
//! into the optimizer's box), so that the rate costs start from what the car does and the new
//! plan does not jump back into saturation.
//!
//! # Saturation
//! * **Headroom**: the optimizer plans its feedforward inside the input box narrowed by
//!   `controller.headroom` on each side, so that the feedback keeps authority around it.
//! * **Anti-windup** (`controller.anti_windup = "conditional"`): the integrator does not
//!   integrate in a step whose command was clipped when integrating would push the clipped
//!   channel further into its limit (conditional integration).
//! * **Steering rate** (`vehicle.max_steer_rate = r`, when finite): the optimizer keeps the
//!   lag's rate `lambda_1 |delta_in - delta|` of its plan within `r` less
//!   `controller.steer_rate_headroom`, and the steering command is clipped to the moving box
//!   `delta_pred +- r / lambda_1` around the steering angle predicted for when it acts (inside
//!   the input box), so that the lag never asks the actuator for more than `r`; the
//!   anti-windup treats that box like the input box.
//!
//! # Slip
//! With `vehicle.rear_slip_compliance = D_r`, a car on tyres points `D_r a_y` into the turn
//! while it follows its path; the heading error of the feedback is taken against
//! `theta_nom + D_r v_nom^2 tan(delta_nom) / L`.
//!
//! # Dead time
//! With `vehicle.steer_delay = d_1` and `vehicle.accel_delay = d_2`, a command sent at `t`
//! acts at `t + d_i`. The controller keeps the commands in flight, predicts the state at
//! `t + d_i` with eq. 2 (RK4 from `x_est`, each channel driven by the commands sent `d_i`
//! earlier), and computes channel `i` of the command against the nominal at `t + d_i`:
//! `u_i = u_ff,i(t + d_i) - K_i(t + d_i) [x_pred(t + d_i) - x_nom(t + d_i); v_int]`. The filter is
//! driven by the commands acting on the plant now. The integrator integrates the error of the
//! later of the two predictions.
//!
//! # Failures
//! A solve that is not `Solved` leaves the previous nominal and feedforward in force (they
//! are indexed by time, so they shift by themselves), is counted, and the loop carries on;
//! when there is no previous nominal, or it has less than half its horizon left, the TVLQR
//! tracks the raw reference with the reference-derived input until a solve succeeds. The
//! command is always finite.
//!
//! Three schemes are available for comparison: the full scheme, the feedforward alone
//! (no feedback, no resets: the open-loop path of Fig. 1), and the TVLQR alone tracking the
//! raw reference, with the input derived from the reference without the lags as its
//! feedforward (no trajectory optimization).
//!
//! # Memory
//! [`FeedbackFeedforward::new`] allocates; [`Controller::step`] allocates nothing with our QP
//! backend.

pub(crate) mod config;
mod history;
pub(crate) mod step;

use std::time::{Duration, Instant};

pub use config::{
    AntiWindup, BaselineKind, ControllerConfig, ControllerSettings, InitialStateMode, Layers,
    Scheme,
};
pub use step::{Controller, StepOutput, StepStatus};

use crate::error::{Error, SettingsError};
use crate::estimate::Filter;
use crate::linearize::Frame;
use crate::lqr::Tvlqr;
use crate::model::{Input, KinematicModel, NU, State, idx, integrate::rk4_step};
use crate::optimizer::TrajectoryOptimizer;
use crate::path::Path;
use crate::qp::{SolveInfo, SolveStatus};
use crate::reference::{Reference, path_errors, wrap_angle};
use history::CommandHistory;

/// Longest RK4 step of the dead-time prediction \[s\]: eq. 2 over 0.1 s at 5 ms is exact
/// to ~1e-9 m, far below the measurement noise.
const PREDICT_DT: f64 = 5e-3;

/// Slack on the optimizer instants, as a fraction of the feedback step: a step within this
/// of the next instant replans (grid times are sums of dt).
const SCHEDULE_SLACK: f64 = 1e-6;

/// A time this close to a feedback-grid point, as a fraction of `dt_fb`, is on it (grid
/// times are sums of dt): the feedforward there is the grid value, bit for bit.
const GRID_FRACTION_TOL: f64 = 1e-6;

/// The input derived from a reference with eq. 3 without the first-order lags (the
/// paper's dashed grey line): `delta_in(k) = L (theta(k+1) - theta(k)) / (v(k) dt)` and
/// `alpha_in(k) = (v(k+1) - v(k)) / dt`, on the grid `t0 + k dt`, `k = 0..n`.
pub fn reference_inputs(r: &Reference, t0: f64, dt: f64, n: usize, wheelbase: f64) -> Vec<Input> {
    (0..n)
        .map(|k| {
            let t = t0 + k as f64 * dt;
            derived_input(&r.sample(t), &r.sample(t + dt), dt, wheelbase)
        })
        .collect()
}

/// The input that takes reference state `a` to `b` in `dt` by eq. 3 without the lags
/// (speeds below 0.1 m/s count as 0.1 m/s in the steering quotient).
fn derived_input(a: &State, b: &State, dt: f64, wheelbase: f64) -> Input {
    let v = a[idx::V].abs().max(0.1);
    Input::new(
        wheelbase * (b[idx::THETA] - a[idx::THETA]) / (v * dt),
        (b[idx::V] - a[idx::V]) / dt,
    )
}

/// The paper's feedback-feedforward controller (module doc).
pub struct FeedbackFeedforward {
    settings: ControllerSettings,
    /// The reference in world coordinates.
    world: Reference,
    /// The reference in the working frame (path coordinates, or `world` again).
    local: Reference,
    /// The reference's path in the path frame.
    path: Option<Path>,
    /// Projection hint: the path interval of the last measured state.
    hint: usize,
    optimizer: TrajectoryOptimizer,
    lqr: Tvlqr,
    filter: Filter,
    /// Eq. 2 for the dead-time prediction.
    model: KinematicModel,
    /// `vehicle.max_steer_rate / lambda_1` \[rad\]: the command stays within this of the
    /// predicted steering angle (`inf` without a rate limit).
    steer_step: f64,
    /// `[steer_delay, accel_delay]` \[s\].
    delay: [f64; NU],
    history: CommandHistory,
    dt_fb: f64,
    dt_opt: f64,
    /// Feedback steps per optimizer step.
    ratio: usize,
    /// Time of the first step, and optimizer instants passed since \[s\].
    t_first: Option<f64>,
    plans: u64,
    /// Time at which the current nominal starts \[s\].
    t_nom: f64,
    /// Nominal on the feedback grid, `H + 1` states (working frame).
    x_nom: Vec<State>,
    /// Path curvature `(kappa, d kappa / d sigma)` at each nominal state (path frame).
    kappa_nom: Vec<(f64, f64)>,
    /// Feedforward on the feedback grid, `H` inputs.
    u_ff: Vec<Input>,
    /// Feedforward on the optimizer grid of the current solution, N inputs.
    u_ff_opt: Vec<Input>,
    /// `u(t-1), u(t-2), ...`: applied feedforward on the optimizer grid, M entries.
    u_prev: Vec<Input>,
    /// Integrator state `v_int`.
    v_int: State,
    /// Integrator mask `C`.
    c_mask: [bool; 6],
    /// Input limits of the command.
    u_min: Input,
    u_max: Input,
    /// Input limits of the optimizer (narrowed by the headroom).
    u_min_opt: Input,
    u_max_opt: Input,
    has_nominal: bool,
    failures: usize,
    lqr_failures: usize,
    /// A reference given by `set_reference`, installed at the next optimizer instant:
    /// `(world, working frame, path)`.
    pending: Option<(Reference, Reference, Option<Path>)>,
    /// Set after a new path is installed: the next projection searches the whole path.
    rehint: bool,
    /// The error of the last optimizer call that returned one.
    last_error: Option<Error>,
    /// Time of the last computed step \[s\].
    last_t: Option<f64>,
    /// The last computed output (held by rejected steps).
    last_output: StepOutput,
    /// Clock of the solve deadline: seconds since an arbitrary origin.
    clock: Clock,
    /// Injected solver failures: `fail(k)` for the `k`-th trajectory optimization (only
    /// ever set with the feature `fault-injection`).
    solve_faults: Option<FaultPredicate>,
    /// Trajectory optimizations attempted.
    solves: u64,
    /// The layers that run (`settings.scheme` without the baselines).
    layers: Layers,
}

/// A clock for the solve deadline \[s since an arbitrary origin\].
pub type Clock = Box<dyn FnMut() -> f64 + Send>;

/// A predicate that makes the `k`-th trajectory optimization (from 0) fail (feature
/// `fault-injection`, [`FeedbackFeedforward::with_solve_faults`]).
#[cfg(feature = "fault-injection")]
pub type SolveFaults = FaultPredicate;

/// What [`SolveFaults`] is, also where the feature is off (the controller then holds none).
type FaultPredicate = Box<dyn FnMut(u64) -> bool + Send>;

/// The monotonic wall clock.
fn wall_clock() -> Clock {
    let origin = Instant::now();
    Box::new(move || origin.elapsed().as_secs_f64())
}

/// The reference in the working frame of `frame`, and its path in the path frame.
fn working_reference(
    frame: Frame,
    reference: &Reference,
) -> Result<(Reference, Option<Path>), Error> {
    Ok(crate::optimizer::WorkingFrame::new(frame, reference)?.into_parts())
}

impl std::fmt::Debug for FeedbackFeedforward {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FeedbackFeedforward")
            .field("settings", &self.settings)
            .field("dt_fb", &self.dt_fb)
            .finish_non_exhaustive()
    }
}

impl FeedbackFeedforward {
    /// Sets up the scheme. The reference (world coordinates) must cover the whole run plus
    /// one horizon (see [`Reference::extended_to`]); the feedback dt must divide the
    /// optimizer dt; the headroom must leave a box that contains 0.
    pub fn new(
        config: &ControllerConfig,
        reference: Reference,
        previous_inputs: &[Input],
    ) -> Result<Self, Error> {
        config.validate()?;
        let settings = config.controller;
        let layers = settings.scheme.layers().ok_or_else(|| {
            SettingsError::new(
                "controller.scheme",
                format!(
                    "`{}` is a baseline controller (crate::baseline::Baseline runs it); the \
                     feedback-feedforward controller runs \"full\", \"feedforward\" or \"feedback\"",
                    settings.scheme.as_str()
                ),
            )
        })?;
        let params = config.vehicle;
        let lqr_settings = &config.feedback;
        let filter_params = config.filter;
        let dt_opt = config.optimizer.dt;
        let dt_fb = lqr_settings.dt;
        let ratio = config.feedback_ratio()?;
        let m = config.optimizer.order();
        let u_min = Input::new(
            config.optimizer.steer_input_limits[0],
            config.optimizer.accel_input_limits[0],
        );
        let u_max = Input::new(
            config.optimizer.steer_input_limits[1],
            config.optimizer.accel_input_limits[1],
        );
        let opt_settings = config.planned_input_limits()?;
        let u_min_opt = Input::new(
            opt_settings.steer_input_limits[0],
            opt_settings.accel_input_limits[0],
        );
        let u_max_opt = Input::new(
            opt_settings.steer_input_limits[1],
            opt_settings.accel_input_limits[1],
        );
        let (local, path) = working_reference(opt_settings.frame, &reference)?;
        let horizon = lqr_settings.horizon_steps(opt_settings.horizon_time());
        let n_opt = opt_settings.horizon;
        // The plan keeps the steering rate within the car's less the headroom.
        let plan_params = config.planned_max_steer_rate()?;
        let optimizer = TrajectoryOptimizer::new(opt_settings, plan_params)?;
        let lqr = Tvlqr::new(lqr_settings, lqr_settings.design_params(&params), horizon)?;
        let filter = Filter::new(filter_params, params.steer_lag, params.accel_lag, dt_fb)?;
        let mut u_prev: Vec<Input> = previous_inputs.iter().copied().take(m).collect();
        u_prev.resize(m, Input::zeros());
        let delay = [params.steer_delay, params.accel_delay];
        let in_flight = (delay[0].max(delay[1]) / dt_fb).ceil() as usize + 2;
        for (k, u) in previous_inputs.iter().enumerate() {
            if !u.iter().all(|v| v.is_finite()) {
                return Err(SettingsError::new(
                    format!("initial.previous_inputs[{k}]"),
                    "must be finite",
                )
                .into());
            }
        }
        // What a step that cannot be computed holds before the first command: `u(t-1)`
        // clipped into the command's box, so that a held command is within the limits too
        // (found by fuzzing: an out-of-box `u(t-1)` was held as it was).
        let initial = previous_inputs
            .first()
            .copied()
            .unwrap_or_else(Input::zeros);
        let held = Input::new(
            initial[0].clamp(u_min[0], u_max[0]),
            initial[1].clamp(u_min[1], u_max[1]),
        );
        Ok(Self {
            settings,
            world: reference,
            local,
            path,
            hint: 0,
            optimizer,
            lqr,
            filter,
            model: KinematicModel::new(params),
            steer_step: params.max_steer_rate / params.steer_lag,
            delay,
            history: CommandHistory::new(in_flight, initial),
            dt_fb,
            dt_opt,
            ratio,
            t_first: None,
            plans: 0,
            t_nom: 0.0,
            x_nom: vec![State::zeros(); horizon + 1],
            kappa_nom: vec![(0.0, 0.0); horizon + 1],
            u_ff: vec![Input::zeros(); horizon],
            u_ff_opt: vec![Input::zeros(); n_opt],
            u_prev,
            v_int: State::zeros(),
            c_mask: lqr_settings.integrate,
            u_min,
            u_max,
            u_min_opt,
            u_max_opt,
            has_nominal: false,
            failures: 0,
            lqr_failures: 0,
            pending: None,
            rehint: false,
            last_error: None,
            last_t: None,
            last_output: StepOutput {
                u_cmd: held,
                ..Default::default()
            },
            clock: wall_clock(),
            solve_faults: None,
            solves: 0,
            layers,
        })
    }

    /// The same controller timing its solves against `controller.solve_deadline_us` with
    /// `clock` instead of the wall clock (deterministic deadline tests).
    pub fn with_clock(mut self, clock: Clock) -> Self {
        self.clock = clock;
        self
    }

    /// The same controller with injected solver failures: the `k`-th trajectory
    /// optimization (from 0) is treated as failed when `fail(k)`
    /// ([`StepStatus::InjectedFailure`]). A test hook: only with the feature
    /// `fault-injection`.
    #[cfg(feature = "fault-injection")]
    pub fn with_solve_faults(mut self, fail: SolveFaults) -> Self {
        self.solve_faults = Some(fail);
        self
    }

    /// Replaces the reference (world coordinates), e.g. when the motion planner publishes
    /// a new trajectory. It takes effect at the next optimizer instant: until then the
    /// current nominal is tracked; then the nominal in force is carried over into the new
    /// reference's frame (so that `initial_state = "nominal"` starts from it) and the
    /// optimizer's warm start is kept. Errors (and changes nothing) if the reference defines
    /// no path in the path frame.
    ///
    /// # Memory
    /// Allocates (the new path); the control steps do not.
    pub fn set_reference(&mut self, reference: Reference) -> Result<(), Error> {
        let (local, path) = working_reference(self.optimizer.settings().frame, &reference)?;
        self.pending = Some((reference, local, path));
        Ok(())
    }

    /// Installs a pending reference: the nominal in force moves into its frame.
    fn apply_pending_reference(&mut self) {
        let Some((world, local, path)) = self.pending.take() else {
            return;
        };
        let old_path = std::mem::replace(&mut self.path, path);
        let mut hint = 0;
        let mut first = true;
        for x in self.x_nom.iter_mut() {
            let w = match &old_path {
                Some(p) => p.to_world(x),
                None => *x,
            };
            *x = match &self.path {
                Some(p) => {
                    if first {
                        hint = p.project_nearest([w[idx::S], w[idx::Y]]).segment;
                        first = false;
                    }
                    p.to_frenet(&w, &mut hint)
                }
                None => w,
            };
        }
        self.hint = 0;
        self.world = world;
        self.local = local;
        self.rehint = true;
        self.update_nominal_curvature();
    }

    /// The error of the last optimizer call that returned one (bad input, reference too
    /// short), as a value; `None` after a call that built its QP.
    pub fn last_error(&self) -> Option<&Error> {
        self.last_error.as_ref()
    }

    /// One step with the caller's own state estimate (world coordinates) instead of the
    /// built-in filter: the estimator seam. Same contract as [`Controller::step`].
    pub fn step_with_estimate(&mut self, t: f64, x_est: &State) -> StepOutput {
        if let Some(out) = self.reject(t, x_est) {
            return out;
        }
        self.control(t, *x_est)
    }

    /// The held output for a step that cannot be computed (time going backwards, a
    /// non-finite input), or `None`.
    fn reject(&mut self, t: f64, y: &State) -> Option<StepOutput> {
        let status = match self.last_t {
            _ if !t.is_finite() => StepStatus::TimeWentBackwards {
                previous: self.last_t.unwrap_or(f64::NAN),
            },
            Some(prev) if t < prev => StepStatus::TimeWentBackwards { previous: prev },
            _ if !y.iter().all(|v| v.is_finite()) => StepStatus::MeasurementRejected,
            _ => return None,
        };
        let mut out = self.last_output;
        out.status = status;
        out.solve = None;
        out.lqr_time = None;
        out.reset = false;
        Some(out)
    }

    /// The trajectory optimizer (its last solution, settings, QP; in the working frame).
    pub fn optimizer(&self) -> &TrajectoryOptimizer {
        &self.optimizer
    }

    /// The reference being tracked (world coordinates).
    pub fn reference(&self) -> &Reference {
        &self.world
    }

    /// The reference's path, in the path frame.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_ref()
    }

    /// The nominal trajectory in force, in world coordinates: `(t_k, x_nom(t_k))` for every
    /// `stride`-th state of the feedback grid (`H + 1` states from the nominal's start), as
    /// many as fit in `out`; returns how many were written, 0 before the first nominal.
    /// `stride = optimizer.dt / feedback.dt` gives the optimizer's grid. A consumer such as
    /// a ROS node's predicted trajectory reads it after each step that planned.
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn nominal_into(&self, stride: usize, out: &mut [(f64, State)]) -> usize {
        if !self.has_nominal {
            return 0;
        }
        let stride = stride.max(1);
        let mut n = 0;
        for (slot, (k, x)) in out
            .iter_mut()
            .zip(self.x_nom.iter().enumerate().step_by(stride))
        {
            *slot = (self.t_nom + k as f64 * self.dt_fb, self.to_world(x));
            n += 1;
        }
        n
    }

    /// The number of states of the nominal on the feedback grid, `H + 1`.
    pub fn nominal_len(&self) -> usize {
        self.x_nom.len()
    }

    /// Optimizer solves that did not return `Solved`.
    pub fn failures(&self) -> usize {
        self.failures
    }

    /// TVLQR passes that met a non-finite value (the previous gains were kept).
    pub fn lqr_failures(&self) -> usize {
        self.lqr_failures
    }

    /// A working-frame state in world coordinates.
    fn to_world(&self, x: &State) -> State {
        match &self.path {
            Some(p) => p.to_world(x),
            None => *x,
        }
    }

    /// A world state in the working frame; `hint` tracks the path interval.
    fn to_local(&self, x: &State, hint: &mut usize) -> State {
        match &self.path {
            Some(p) => p.to_frenet(x, hint),
            None => *x,
        }
    }

    /// The nominal state at time `t` (interpolated on the feedback grid; held past its end).
    fn nominal_at(&self, t: f64) -> State {
        let h = self.x_nom.len() - 1;
        let tau = ((t - self.t_nom) / self.dt_fb).max(0.0);
        let i = tau.floor() as usize;
        if i >= h {
            return self.x_nom[h];
        }
        let w = tau - i as f64;
        self.x_nom[i] + (self.x_nom[i + 1] - self.x_nom[i]) * w
    }

    /// The heading a car on tyres has on top of the nominal's course, `D_r a_y` with
    /// `a_y = v^2 tan(delta) / L` of the nominal (`vehicle.rear_slip_compliance`).
    fn slip_heading(&self, nom: &State) -> f64 {
        let p = &self.model.params;
        if p.rear_slip_compliance == 0.0 {
            return 0.0;
        }
        let v = nom[idx::V];
        p.rear_slip_compliance * v * v * nom[idx::DELTA].tan() / p.wheelbase
    }

    /// Index of the feedback-grid sample holding `t`.
    fn grid_index(&self, t: f64) -> usize {
        ((t - self.t_nom) / self.dt_fb + 1e-9).floor().max(0.0) as usize
    }

    fn feedforward_at(&self, t: f64) -> Input {
        self.u_ff[self.grid_index(t).min(self.u_ff.len() - 1)]
    }

    /// The plan's feedforward averaged over `[t, t + dt_fb]`, the interval a command that
    /// acts at `t` is held for. The plan's input is constant on each feedback-grid interval;
    /// when `t` falls between grid points (a dead time that is not a multiple of `dt_fb`)
    /// the held command straddles two of them, and its best constant value (least squares)
    /// is their average weighted by the overlap. On the grid it is `feedforward_at(t)`.
    fn feedforward_over(&self, t: f64) -> Input {
        let k = self.grid_index(t);
        let last = self.u_ff.len() - 1;
        let w = (t - self.t_nom) / self.dt_fb - k as f64;
        if k >= last || w <= GRID_FRACTION_TOL {
            return self.u_ff[k.min(last)];
        }
        self.u_ff[k] * (1.0 - w) + self.u_ff[k + 1] * w
    }

    /// Curvature of the path at each nominal state (path frame).
    fn update_nominal_curvature(&mut self) {
        if let Some(p) = &self.path {
            // The nominal states are in station order: each search starts at the last one.
            let mut hint = 0;
            for (k, x) in self.kappa_nom.iter_mut().zip(self.x_nom.iter()) {
                *k = p.curvature_from(x[idx::S], &mut hint);
            }
        }
    }

    /// Nominal = the raw reference from `t`, feedforward = the input derived from the world
    /// reference with eq. 3 without the lags (the feedback-only scheme, and the fallback
    /// after failures).
    fn load_reference_nominal(&mut self, t: f64) {
        let h = self.u_ff.len();
        let wb = self.optimizer.params().wheelbase;
        for i in 0..=h {
            let ti = t + i as f64 * self.dt_fb;
            self.x_nom[i] = self.local.sample(ti);
            if i < h {
                let (a, b) = (self.world.sample(ti), self.world.sample(ti + self.dt_fb));
                self.u_ff[i] = derived_input(&a, &b, self.dt_fb, wb);
            }
        }
        self.t_nom = t;
        self.has_nominal = true;
    }

    /// The state at `t + delay[i]` for each channel, predicted with eq. 2 from `x` at `t`
    /// through the commands in flight (module doc). Allocates nothing.
    fn predict(&self, x: &State, t: f64) -> [State; NU] {
        let (d_lo, d_hi) = (
            self.delay[0].min(self.delay[1]),
            self.delay[0].max(self.delay[1]),
        );
        let mut z = *x;
        let mut tau = t;
        let mut at_lo = z;
        for (target, store) in [(d_lo, true), (d_hi, false)] {
            let span = t + target - tau;
            if span > 0.0 {
                let n = (span / PREDICT_DT).ceil().max(1.0) as usize;
                let h = span / n as f64;
                for _ in 0..n {
                    let u = self.history.acting(tau + 0.5 * h, &self.delay);
                    z = rk4_step(&self.model, &z, &u, h);
                    tau += h;
                }
            }
            if store {
                at_lo = z;
            }
        }
        if self.delay[0] <= self.delay[1] {
            [at_lo, z]
        } else {
            [z, at_lo]
        }
    }

    /// Runs the optimizer at `t` (or, for the feedback-only scheme, loads the reference)
    /// and the TVLQR pass. `x_est` is the filtered state at `t` in world coordinates and
    /// `x_loc` the same in the working frame. Returns the solve report, the LQR time and
    /// whether a reset happened.
    fn replan(
        &mut self,
        t: f64,
        x_est: &State,
        x_loc: &State,
    ) -> (Option<SolveInfo>, Option<Duration>, bool, StepStatus) {
        let mut reset = false;
        let mut new_nominal = false;
        let mut status = StepStatus::Solved;
        let solve = match self.layers {
            Layers::Feedback => {
                self.load_reference_nominal(t);
                new_nominal = true;
                status = StepStatus::ReferenceLoaded;
                None
            }
            Layers::Full | Layers::Feedforward => {
                let mut x0 = *x_loc;
                if self.has_nominal {
                    let nom = self.nominal_at(t);
                    let e = path_errors(&self.to_world(&nom), x_est);
                    let far = e.lon.hypot(e.lat) > self.settings.reset_position
                        || e.heading.abs() > self.settings.reset_heading
                        || e.speed.abs() > self.settings.reset_speed;
                    let use_nominal = match self.layers {
                        Layers::Feedforward => true,
                        _ => self.settings.initial_state == InitialStateMode::Nominal && !far,
                    };
                    if use_nominal {
                        x0 = nom;
                    } else if far {
                        reset = true;
                        self.v_int = State::zeros();
                    }
                }
                // The applied feedforward of the last optimizer interval becomes u(t-1);
                // after a reset, the command actually applied (inside the optimizer's box).
                if self.has_nominal && !self.u_prev.is_empty() {
                    let applied = if reset {
                        let u = self.history.acting(t, &self.delay);
                        Input::new(
                            u[0].clamp(self.u_min_opt[0], self.u_max_opt[0]),
                            u[1].clamp(self.u_min_opt[1], self.u_max_opt[1]),
                        )
                    } else {
                        self.feedforward_at(t - 0.5 * self.dt_opt)
                    };
                    self.u_prev.rotate_right(1);
                    self.u_prev[0] = applied;
                }
                let started = Instant::now();
                let clock_start = (self.clock)();
                let result = self.optimizer.solve(&self.local, t, &x0, &self.u_prev);
                let elapsed = started.elapsed();
                let solve_us = ((self.clock)() - clock_start) * 1e6;
                let k = self.solves;
                self.solves += 1;
                let injected = self.solve_faults.as_mut().is_some_and(|f| f(k));
                let late = self
                    .settings
                    .solve_deadline_us
                    .is_some_and(|d| solve_us > d);
                let info = match result {
                    Ok(mut info) => {
                        // The whole trajectory optimization: build (eq. 3, condensing) + solve.
                        info.solve_time = elapsed;
                        self.last_error = None;
                        Some(info)
                    }
                    Err(e) => {
                        self.last_error = Some(e);
                        None
                    }
                };
                let solved = info.is_some_and(|i| i.status == SolveStatus::Solved);
                if solved && !injected && !late {
                    self.u_ff_opt.copy_from_slice(self.optimizer.feedforward());
                    let nominal = self.optimizer.nominal();
                    let h = self.u_ff.len();
                    let n_opt = nominal.len() - 1;
                    for i in 0..=h {
                        let tau = i as f64 / self.ratio as f64;
                        let j = (tau.floor() as usize).min(n_opt);
                        self.x_nom[i] = if j >= n_opt {
                            nominal[n_opt]
                        } else {
                            let w = tau - j as f64;
                            nominal[j] + (nominal[j + 1] - nominal[j]) * w
                        };
                        if i < h {
                            self.u_ff[i] = self.u_ff_opt[(i / self.ratio).min(n_opt - 1)];
                        }
                    }
                    self.t_nom = t;
                    self.has_nominal = true;
                    new_nominal = true;
                } else {
                    self.failures += 1;
                    // Keep the previous nominal while it still covers half its horizon;
                    // without one (or past that), track the raw reference instead.
                    let horizon = self.u_ff.len() as f64 * self.dt_fb;
                    let fallback = !self.has_nominal || t - self.t_nom > 0.5 * horizon;
                    if fallback {
                        self.load_reference_nominal(t);
                        new_nominal = true;
                    }
                    status = match (&info, &self.last_error) {
                        _ if solved && injected => StepStatus::InjectedFailure { fallback },
                        _ if solved && late => StepStatus::DeadlineMissed { solve_us, fallback },
                        (Some(i), _) if fallback => {
                            StepStatus::ReferenceFallback { solve: i.status }
                        }
                        (Some(i), _) => StepStatus::KeptNominal { solve: i.status },
                        (
                            None,
                            Some(Error::ReferenceTooShort {
                                end, needed_end, ..
                            }),
                        ) => StepStatus::ReferenceTooShort {
                            short_by: needed_end - end,
                            fallback,
                        },
                        (None, _) => StepStatus::OptimizerError { fallback },
                    };
                }
                info
            }
        };
        if self.layers == Layers::Feedforward {
            return (solve, None, reset, status);
        }
        let lqr_time = if new_nominal {
            self.update_nominal_curvature();
            let t0 = Instant::now();
            let curvature = self.path.as_ref().map(|_| &self.kappa_nom[..]);
            let status = self.lqr.update_on_path(&self.x_nom, &self.u_ff, curvature);
            if !status.is_updated() {
                // The previous gains stay in force (see `Tvlqr::update`).
                self.lqr_failures += 1;
            }
            Some(t0.elapsed())
        } else {
            None
        };
        (solve, lqr_time, reset, status)
    }
}

impl Controller for FeedbackFeedforward {
    fn dt(&self) -> f64 {
        self.dt_fb
    }

    fn steering_margins(&self) -> Option<crate::margins::Margins> {
        if self.layers == Layers::Feedforward {
            return None;
        }
        crate::margins::first_stage(&self.lqr)
    }

    /// Never panics and never returns a non-finite command: a step it cannot compute
    /// (time going backwards, a non-finite measurement) holds the previous command and says
    /// so in [`StepOutput::status`].
    fn step(&mut self, t: f64, y: &State) -> StepOutput {
        if let Some(out) = self.reject(t, y) {
            return out;
        }
        // The filter is driven by what acted on the plant over the step that just ended.
        let acting = self.history.acting_over(t - self.dt_fb, t, &self.delay);
        let x_est = self.filter.update(y, &acting);
        self.control(t, x_est)
    }
}

impl FeedbackFeedforward {
    /// The step after the filter: replanning on schedule, feedback, saturation.
    fn control(&mut self, t: f64, x_est: State) -> StepOutput {
        let t_first = *self.t_first.get_or_insert(t);
        let next_plan = t_first + self.plans as f64 * self.dt_opt;
        let replan_now = t >= next_plan - SCHEDULE_SLACK * self.dt_fb;
        if replan_now {
            self.apply_pending_reference();
        }
        let mut hint = self.hint;
        if (self.last_t.is_none() || self.rehint)
            && let Some(p) = &self.path
        {
            hint = p.project_nearest([x_est[idx::S], x_est[idx::Y]]).segment;
            self.rehint = false;
        }
        let x_loc = self.to_local(&x_est, &mut hint);
        self.hint = hint;
        let (solve, lqr_time, reset, status) = if replan_now {
            // Every instant passed is consumed, so dropped ticks do not queue replans.
            // (Saturating: a time ~1e300 s after the first must not overflow the count;
            // found by fuzzing.)
            self.plans =
                (((t - t_first) / self.dt_opt + SCHEDULE_SLACK).floor() as u64).saturating_add(1);
            self.replan(t, &x_est, &x_loc)
        } else {
            (None, None, false, StepStatus::Tracking)
        };
        let delayed = self.delay[0] > 0.0 || self.delay[1] > 0.0;
        // Each channel acts at t + d_i: its error and feedforward are taken there.
        let x_pred = if delayed {
            let pred = self.predict(&x_est, t);
            let mut h = self.hint;
            [
                self.to_local(&pred[0], &mut h),
                self.to_local(&pred[1], &mut h),
            ]
        } else {
            [x_loc, x_loc]
        };
        let mut u_ff = Input::zeros();
        let mut u_fb = Input::zeros();
        let mut x_err_int = State::zeros();
        let mut k_int = 0;
        for i in 0..NU {
            let ti = t + self.delay[i];
            u_ff[i] = self.feedforward_over(ti)[i];
            if self.layers != Layers::Feedforward {
                let nom = self.nominal_at(ti);
                let mut x_err = x_pred[i] - nom;
                x_err[idx::THETA] = wrap_angle(x_err[idx::THETA] - self.slip_heading(&nom));
                let kk = self.grid_index(ti);
                u_fb[i] = self.lqr.feedback(kk, &x_err, &self.v_int)[i];
                if self.delay[i] >= self.delay[1 - i] {
                    x_err_int = x_err;
                    k_int = kk;
                }
            }
        }
        let raw = u_ff + u_fb;
        let mut u_cmd = Input::zeros();
        let mut saturated = false;
        let mut excess = Input::zeros();
        // The rate limit as a moving box on the steering command: the lag's rate
        // lambda_1 (delta_in - delta) from the steering angle predicted for when the command
        // acts stays within vehicle.max_steer_rate, so the actuator does what the model says
        // and the integrator sees the limit as a saturation.
        let (mut lo, mut hi) = (self.u_min, self.u_max);
        let delta_then = x_pred[0][idx::DELTA];
        if self.steer_step.is_finite() && delta_then.is_finite() {
            let (a, b) = (delta_then - self.steer_step, delta_then + self.steer_step);
            // Inside the box; a steering angle beyond the box moves back at the full rate.
            lo[0] = a.max(self.u_min[0]).min(self.u_max[0]);
            hi[0] = b.min(self.u_max[0]).max(self.u_min[0]);
        }
        for i in 0..NU {
            let v = if raw[i].is_finite() { raw[i] } else { u_ff[i] };
            let v = if v.is_finite() { v } else { 0.0 };
            u_cmd[i] = v.clamp(lo[i], hi[i]);
            saturated |= u_cmd[i] != raw[i];
            excess[i] = v - u_cmd[i];
        }
        if self.layers != Layers::Feedforward {
            let mut dv = State::zeros();
            for i in 0..6 {
                if self.c_mask[i] {
                    dv[i] = x_err_int[i];
                }
            }
            // Conditional integration: the change of the integral's command, -K_v dv.
            let winds_up = self.settings.anti_windup == AntiWindup::Conditional && saturated && {
                let du = self.lqr.feedback(k_int, &State::zeros(), &dv);
                (0..NU).any(|i| excess[i] != 0.0 && du[i] * excess[i] > 0.0)
            };
            if !winds_up {
                self.v_int += dv;
            }
        }
        self.history.push(t, u_cmd);
        let x_nom = self.to_world(&self.nominal_at(t));
        let out = StepOutput {
            status,
            u_cmd,
            u_ff,
            u_fb,
            saturated,
            x_est,
            x_nom,
            solve,
            lqr_time,
            reset,
        };
        self.last_t = Some(t);
        self.last_output = out;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_does_the_checks_across_sections_that_new_does() {
        let reference = Reference::from_segments(
            [0.0, 0.0, 0.0],
            &[crate::reference::Segment {
                duration: 10.0,
                speed: 20.0,
                steer: 0.0,
            }],
            0.1,
            2.8,
        )
        .expect("valid segments");
        let mut cases = Vec::new();
        let mut c = ControllerConfig::default();
        c.feedback.dt = 0.03;
        cases.push((c, "feedback.dt"));
        let mut c = ControllerConfig::default();
        c.controller.headroom[0] = 1.0;
        cases.push((c, "controller.headroom[0]"));
        let mut c = ControllerConfig::default();
        c.vehicle.max_steer_rate = 0.05;
        cases.push((c, "controller.steer_rate_headroom"));
        for (c, field) in cases {
            c.validate_sections().expect("each section is valid alone");
            assert_eq!(c.validate().unwrap_err().field, field);
            let Err(Error::Settings(e)) = FeedbackFeedforward::new(&c, reference.clone(), &[])
            else {
                panic!("{field}: the controller is refused");
            };
            assert_eq!(e.field, field);
        }
        let ok = ControllerConfig::default();
        ok.validate().expect("the defaults");
        FeedbackFeedforward::new(&ok, reference.clone(), &[]).expect("the defaults");
        // A baseline scheme is refused by name (it ran silently as `feedback` before).
        for scheme in [Scheme::PurePursuit, Scheme::Stanley, Scheme::LateralMpc] {
            let mut c = ControllerConfig::default();
            c.controller.scheme = scheme;
            let Err(Error::Settings(e)) = FeedbackFeedforward::new(&c, reference.clone(), &[])
            else {
                panic!("{}: the controller is refused", scheme.as_str());
            };
            assert_eq!(e.field, "controller.scheme");
            assert!(e.to_string().contains(scheme.as_str()), "{e}");
        }
    }
}
