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
//! The optimizer's initial state is, by default, the nominal state at `t` of the previous
//! solution (the feedforward path of Fig. 1 has no arrow from the vehicle), or the filtered
//! measured state (`initial_state = "measured"`); in both modes the scheme resets to the
//! measured state (and clears the integrator) when the nominal drifts further than the
//! reset thresholds from it. The previous inputs `u(t-1), ..., u(t-M)` of eq. 6 are the
//! feedforward values actually applied. A solve that is not `Solved` leaves the previous
//! nominal and feedforward in force (they are indexed by time, so they shift by
//! themselves), is counted, and the loop carries on; when there is no previous nominal, or
//! it has less than half its horizon left, the TVLQR tracks the raw reference with the
//! reference-derived input until a solve succeeds. The command is always finite.
//!
//! Three schemes are available for comparison: the full scheme, the feedforward alone
//! (no feedback, no resets: the open-loop path of Fig. 1), and the TVLQR alone tracking the
//! raw reference, with the input derived from the reference without the lags as its
//! feedforward (no trajectory optimization).
//!
//! # Memory
//! [`FeedbackFeedforward::new`] allocates; [`Controller::step`] allocates nothing with our QP
//! backend.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::error::{Error, SettingsError};
use crate::estimate::{Filter, FilterParams};
use crate::lqr::{LqrSettings, Tvlqr};
use crate::model::{Input, NU, State, idx};
use crate::optimizer::{OptimizerSettings, TrajectoryOptimizer};
use crate::qp::{SolveInfo, SolveStatus};
use crate::reference::{Reference, path_errors, wrap_angle};

/// Where the optimizer's initial state comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InitialStateMode {
    /// The previous nominal at `t` (Fig. 1), with resets past the thresholds.
    #[default]
    Nominal,
    /// The filtered measured state.
    Measured,
}

/// Which parts of the scheme run, or which baseline controller replaces it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Trajectory optimization + TVLQR (the paper's scheme).
    #[default]
    Full,
    /// The feedforward alone: no feedback and no resets.
    Feedforward,
    /// The TVLQR alone about the raw reference, with the reference-derived input as
    /// feedforward; no trajectory optimization.
    Feedback,
    /// Baseline: pure pursuit + PI speed loop ([`crate::baseline::pure_pursuit`]).
    PurePursuit,
    /// Baseline: Stanley + PI speed loop ([`crate::baseline::stanley`]).
    Stanley,
    /// Baseline: Autoware-style lateral linear MPC + PID speed loop
    /// ([`crate::baseline::lateral_mpc`]).
    LateralMpc,
}

impl Scheme {
    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Scheme::Full => "full",
            Scheme::Feedforward => "feedforward",
            Scheme::Feedback => "feedback",
            Scheme::PurePursuit => "pure_pursuit",
            Scheme::Stanley => "stanley",
            Scheme::LateralMpc => "lateral_mpc",
        }
    }
}

/// `[controller]`: how the two layers are combined.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSettings {
    /// `"full"`, `"feedforward"` or `"feedback"`, or a baseline: `"pure_pursuit"`,
    /// `"stanley"`, `"lateral_mpc"` (see [`crate::baseline`]). Default `"full"`.
    pub scheme: Scheme,
    /// `"nominal"` or `"measured"`. Default `"nominal"`.
    pub initial_state: InitialStateMode,
    /// Reset when the nominal and the filtered state are further apart than this in
    /// position \[m\]. Default 1.0.
    pub reset_position: f64,
    /// ... or in heading \[rad\]. Default 0.1.
    pub reset_heading: f64,
    /// ... or in speed [m/s]. Default 1.0.
    pub reset_speed: f64,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        Self {
            scheme: Scheme::Full,
            initial_state: InitialStateMode::Nominal,
            reset_position: 1.0,
            reset_heading: 0.1,
            reset_speed: 1.0,
        }
    }
}

impl ControllerSettings {
    /// Checks the thresholds; errors name `controller.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::error::positive("controller.reset_position", self.reset_position)?;
        crate::error::positive("controller.reset_heading", self.reset_heading)?;
        crate::error::positive("controller.reset_speed", self.reset_speed)
    }
}

/// What the controller did in one feedback step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutput {
    /// Command sent to the vehicle (saturated) `[delta_in, alpha_in]`.
    pub u_cmd: Input,
    /// Feedforward part.
    pub u_ff: Input,
    /// Feedback part (before saturation).
    pub u_fb: Input,
    /// Whether the command was clipped to the input limits.
    pub saturated: bool,
    /// The filtered state.
    pub x_est: State,
    /// The nominal state at this step.
    pub x_nom: State,
    /// The report of the optimizer if it ran in this step (`solve_time`: build + solve).
    pub solve: Option<SolveInfo>,
    /// Time of the TVLQR backward pass if it ran in this step.
    pub lqr_time: Option<Duration>,
    /// Whether the optimizer's initial state was reset to the measured state.
    pub reset: bool,
}

/// A controller as the simulator sees it: one call per feedback step.
pub trait Controller {
    /// The command for the step starting at `t` \[s\], given the measured state `y`.
    fn step(&mut self, t: f64, y: &State) -> ControlOutput;
    /// The feedback step \[s\].
    fn dt(&self) -> f64;
}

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

/// The paper's feedback-feedforward controller.
pub struct FeedbackFeedforward {
    settings: ControllerSettings,
    reference: Reference,
    optimizer: TrajectoryOptimizer,
    lqr: Tvlqr,
    filter: Filter,
    dt_fb: f64,
    dt_opt: f64,
    /// Feedback steps per optimizer step.
    ratio: usize,
    /// Feedback steps taken.
    k: usize,
    /// Time at which the current nominal starts \[s\].
    t_nom: f64,
    /// Nominal on the feedback grid, `H + 1` states.
    x_nom: Vec<State>,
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
    /// Input limits.
    u_min: Input,
    u_max: Input,
    /// Last command (drives the filter).
    u_last: Input,
    has_nominal: bool,
    failures: usize,
    lqr_failures: usize,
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
    /// Sets up the scheme. The reference must cover the whole run plus one horizon (see
    /// [`Reference::extended_to`]); the feedback dt must divide the optimizer dt.
    pub fn new(
        settings: ControllerSettings,
        optimizer_settings: OptimizerSettings,
        params: crate::model::KinematicParams,
        lqr_settings: &LqrSettings,
        filter_params: FilterParams,
        reference: Reference,
        previous_inputs: &[Input],
    ) -> Result<Self, Error> {
        settings.validate()?;
        lqr_settings.validate()?;
        let dt_opt = optimizer_settings.dt;
        let dt_fb = lqr_settings.dt;
        let ratio_f = dt_opt / dt_fb;
        let ratio = ratio_f.round() as usize;
        if ratio == 0 || (ratio_f - ratio as f64).abs() > 1e-9 * ratio_f {
            return Err(SettingsError::new(
                "feedback.dt",
                format!("must divide optimizer.dt = {dt_opt} s into whole steps, got {dt_fb} s"),
            )
            .into());
        }
        let m = optimizer_settings.order();
        let u_min = Input::new(
            optimizer_settings.steer_input_limits[0],
            optimizer_settings.accel_input_limits[0],
        );
        let u_max = Input::new(
            optimizer_settings.steer_input_limits[1],
            optimizer_settings.accel_input_limits[1],
        );
        let horizon = lqr_settings.horizon_steps(optimizer_settings.horizon_time());
        let n_opt = optimizer_settings.horizon;
        let optimizer = TrajectoryOptimizer::new(optimizer_settings, params)?;
        let lqr = Tvlqr::new(lqr_settings, params, horizon)?;
        let filter = Filter::new(filter_params, params.steer_lag, params.accel_lag, dt_fb)?;
        let mut u_prev: Vec<Input> = previous_inputs.iter().copied().take(m).collect();
        u_prev.resize(m, Input::zeros());
        Ok(Self {
            settings,
            reference,
            optimizer,
            lqr,
            filter,
            dt_fb,
            dt_opt,
            ratio,
            k: 0,
            t_nom: 0.0,
            x_nom: vec![State::zeros(); horizon + 1],
            u_ff: vec![Input::zeros(); horizon],
            u_ff_opt: vec![Input::zeros(); n_opt],
            u_prev,
            v_int: State::zeros(),
            c_mask: lqr_settings.integrate,
            u_min,
            u_max,
            u_last: Input::zeros(),
            has_nominal: false,
            failures: 0,
            lqr_failures: 0,
        })
    }

    /// The trajectory optimizer (its last solution, settings, QP).
    pub fn optimizer(&self) -> &TrajectoryOptimizer {
        &self.optimizer
    }

    /// The reference being tracked.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// Optimizer solves that did not return `Solved`.
    pub fn failures(&self) -> usize {
        self.failures
    }

    /// TVLQR passes that met a non-finite value (the previous gains were kept).
    pub fn lqr_failures(&self) -> usize {
        self.lqr_failures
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

    fn feedforward_at(&self, t: f64) -> Input {
        let i = ((t - self.t_nom) / self.dt_fb + 1e-9).floor().max(0.0) as usize;
        self.u_ff[i.min(self.u_ff.len() - 1)]
    }

    /// Nominal = the raw reference from `t`, feedforward = the input derived from it with
    /// eq. 3 without the lags (the feedback-only scheme, and the fallback after failures).
    fn load_reference_nominal(&mut self, t: f64) {
        let h = self.u_ff.len();
        let wb = self.optimizer.params().wheelbase;
        for i in 0..=h {
            let ti = t + i as f64 * self.dt_fb;
            self.x_nom[i] = self.reference.sample(ti);
            if i < h {
                let next = self.reference.sample(ti + self.dt_fb);
                self.u_ff[i] = derived_input(&self.x_nom[i], &next, self.dt_fb, wb);
            }
        }
        self.t_nom = t;
        self.has_nominal = true;
    }

    /// Runs the optimizer at `t` (or, for the feedback-only scheme, loads the reference)
    /// and the TVLQR pass. Returns the solve report and the LQR time.
    fn replan(&mut self, t: f64, x_est: &State) -> (Option<SolveInfo>, Option<Duration>, bool) {
        let mut reset = false;
        let solve = match self.settings.scheme {
            // The baselines are built by `crate::baseline`, never with this scheme.
            Scheme::Feedback | Scheme::PurePursuit | Scheme::Stanley | Scheme::LateralMpc => {
                self.load_reference_nominal(t);
                None
            }
            Scheme::Full | Scheme::Feedforward => {
                let mut x0 = *x_est;
                if self.has_nominal {
                    let nom = self.nominal_at(t);
                    let e = path_errors(&nom, x_est);
                    let far = e.lon.hypot(e.lat) > self.settings.reset_position
                        || e.heading.abs() > self.settings.reset_heading
                        || e.speed.abs() > self.settings.reset_speed;
                    let use_nominal = match self.settings.scheme {
                        Scheme::Feedforward => true,
                        _ => self.settings.initial_state == InitialStateMode::Nominal && !far,
                    };
                    if use_nominal {
                        x0 = nom;
                    } else if far {
                        reset = true;
                        self.v_int = State::zeros();
                    }
                }
                // The applied feedforward of the last optimizer interval becomes u(t-1).
                if self.has_nominal && !self.u_prev.is_empty() {
                    let applied = self.feedforward_at(t - 0.5 * self.dt_opt);
                    self.u_prev.rotate_right(1);
                    self.u_prev[0] = applied;
                }
                let started = Instant::now();
                let mut info = match self.optimizer.solve(&self.reference, t, &x0, &self.u_prev) {
                    Ok(info) => info,
                    Err(_) => SolveInfo {
                        status: SolveStatus::NumericalError,
                        ..Default::default()
                    },
                };
                // Report the whole trajectory optimization: build (eq. 3, condensing) + solve.
                info.solve_time = started.elapsed();
                if info.status == SolveStatus::Solved {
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
                } else {
                    self.failures += 1;
                    // Keep the previous nominal while it still covers half its horizon;
                    // without one (or past that), track the raw reference instead.
                    let horizon = self.u_ff.len() as f64 * self.dt_fb;
                    if !self.has_nominal || t - self.t_nom > 0.5 * horizon {
                        self.load_reference_nominal(t);
                    }
                }
                Some(info)
            }
        };
        if self.settings.scheme == Scheme::Feedforward {
            return (solve, None, reset);
        }
        // A new nominal (a solve, or the reference fallback) sets t_nom = t.
        let updated = self.t_nom == t || self.k == 0;
        let lqr_time = if updated {
            let t0 = Instant::now();
            let status = self.lqr.update(&self.x_nom, &self.u_ff);
            if !status.is_updated() {
                // The previous gains stay in force (see `Tvlqr::update`).
                self.lqr_failures += 1;
            }
            Some(t0.elapsed())
        } else {
            None
        };
        (solve, lqr_time, reset)
    }
}

impl Controller for FeedbackFeedforward {
    fn dt(&self) -> f64 {
        self.dt_fb
    }

    fn step(&mut self, t: f64, y: &State) -> ControlOutput {
        let x_est = self.filter.update(y, &self.u_last);
        let (solve, lqr_time, reset) = if self.k.is_multiple_of(self.ratio) {
            self.replan(t, &x_est)
        } else {
            (None, None, false)
        };
        self.k += 1;
        let x_nom = self.nominal_at(t);
        let u_ff = self.feedforward_at(t);
        let mut u_fb = Input::zeros();
        if self.settings.scheme != Scheme::Feedforward {
            let mut x_err = x_est - x_nom;
            x_err[idx::THETA] = wrap_angle(x_err[idx::THETA]);
            let kk = ((t - self.t_nom) / self.dt_fb + 1e-9).floor().max(0.0) as usize;
            u_fb = self.lqr.feedback(kk, &x_err, &self.v_int);
            for i in 0..6 {
                if self.c_mask[i] {
                    self.v_int[i] += x_err[i];
                }
            }
        }
        let raw = u_ff + u_fb;
        let mut u_cmd = Input::zeros();
        let mut saturated = false;
        for i in 0..NU {
            let v = if raw[i].is_finite() { raw[i] } else { u_ff[i] };
            let v = if v.is_finite() { v } else { 0.0 };
            u_cmd[i] = v.clamp(self.u_min[i], self.u_max[i]);
            saturated |= u_cmd[i] != raw[i];
        }
        self.u_last = u_cmd;
        ControlOutput {
            u_cmd,
            u_ff,
            u_fb,
            saturated,
            x_est,
            x_nom,
            solve,
            lqr_time,
            reset,
        }
    }
}
