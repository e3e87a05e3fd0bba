//! Baseline path-tracking controllers on the same plant, reference and metrics as the
//! paper's scheme: pure pursuit, Stanley and an Autoware-style lateral linear MPC, each
//! with a speed loop on the reference speed ([`speed`]).
//!
//! Selected by `[controller] scheme = "pure_pursuit" | "stanley" | "lateral_mpc"`; tuned in
//! `[baseline.pure_pursuit]`, `[baseline.stanley]`, `[baseline.lateral_mpc]` and
//! `[baseline.speed]` (the one speed loop all three use, so that a comparison differs in
//! the lateral law only).
//!
//! **What the errors are taken against.** The lateral laws work on the reference as a
//! path: the lateral and heading errors are those of the closest point of the path
//! ([`path::Path::project`]; pure pursuit and the MPC project the rear axle onto the
//! rear-axle path, Stanley the front axle onto the front-axle path). The speed loop works on
//! the reference as a trajectory: its target is `v_ref(t)` at the current time `t`, with
//! `a_ref(t)` as feedforward. The metrics of the simulator (`mptrack_sim::sim`) are, as for every scheme, the
//! errors against the time-indexed reference.
//!
//! **Common to all three.** The measurement passes through the same filtering block as in
//! the paper's scheme ([`crate::estimate::Filter`], driven by the last command). The command
//! is clipped to the optimizer's input box (`[optimizer] steer_input_limits`,
//! `accel_input_limits`), `saturated` tells when it was, and a non-finite raw command
//! falls back to the feedforward part (or 0): the command is always finite.
//! [`StepOutput::x_nom`] is the reference state used: the reference at the time of the
//! projection, with the reference steering `atan(L kappa)` of the path there and the
//! speed target `v_ref(t)`, `a_ref(t)`. `u_ff` is `[0, a_ref]`, `u_fb` the rest of the raw
//! command.
//!
//! # Memory
//! The constructors allocate; [`Controller::step`] allocates nothing.

pub mod lateral_mpc;
pub mod path;
pub mod pure_pursuit;
pub mod speed;
pub mod stanley;

use serde::{Deserialize, Serialize};

use crate::control::config::{BaselineKind, ControllerConfig};
use crate::control::step::{Controller, StepOutput, StepStatus};
use crate::error::{Error, SettingsError};
use crate::estimate::{Filter, FilterParams};
use crate::model::{Input, KinematicParams, NU, State, idx};
use crate::qp::{SolveInfo, SolveStatus};
use crate::reference::Reference;

pub use lateral_mpc::{LateralMpc, LateralMpcSettings};
pub use path::{Path, Projection};
pub use pure_pursuit::{PurePursuit, PurePursuitSettings};
pub use speed::{SpeedLoop, SpeedSettings};
pub use stanley::{Stanley, StanleySettings};

/// `[baseline]`: the settings of the baseline controllers.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaselineSettings {
    /// `[baseline.pure_pursuit]`.
    pub pure_pursuit: PurePursuitSettings,
    /// `[baseline.stanley]`.
    pub stanley: StanleySettings,
    /// `[baseline.lateral_mpc]`.
    pub lateral_mpc: LateralMpcSettings,
    /// `[baseline.speed]`: the speed loop of all three.
    pub speed: SpeedSettings,
}

impl BaselineSettings {
    /// Checks every sub-table; errors name `baseline.<table>.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        self.pure_pursuit.validate()?;
        self.stanley.validate()?;
        self.lateral_mpc.validate()?;
        self.speed.validate("baseline.speed")
    }

    /// Whether every field has its default (scenario files then omit the section).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// What a baseline needs to know about the loop it runs in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    /// The controller's vehicle model (`[vehicle]`): wheelbase and steering lag.
    pub vehicle: KinematicParams,
    /// The filtering block (`[filter]`).
    pub filter: FilterParams,
    /// Lower input limits `[delta_in, alpha_in]` (`[optimizer]` `*_input_limits[0]`).
    pub u_min: Input,
    /// Upper input limits.
    pub u_max: Input,
    /// The feedback step \[s\] (`[feedback] dt`).
    pub dt: f64,
}

impl Setup {
    /// The setup a baseline gets from a controller configuration: its `[vehicle]`,
    /// `[filter]`, the optimizer's input box (`[optimizer] steer_input_limits`,
    /// `accel_input_limits`) and `[feedback] dt`, as the simulator and the Python
    /// `Controller` run it.
    pub fn new(config: &ControllerConfig) -> Self {
        let o = &config.optimizer;
        Self {
            vehicle: config.vehicle,
            filter: config.filter,
            u_min: Input::new(o.steer_input_limits[0], o.accel_input_limits[0]),
            u_max: Input::new(o.steer_input_limits[1], o.accel_input_limits[1]),
            dt: config.feedback.dt,
        }
    }
}

/// The parts every baseline shares: reference, filter, speed loop, input box.
#[derive(Debug, Clone)]
pub(crate) struct Common {
    reference: Reference,
    filter: Filter,
    speed: SpeedLoop,
    u_min: Input,
    u_max: Input,
    dt: f64,
    /// Preview of the acceleration feedforward \[s\].
    preview: f64,
    wheelbase: f64,
    /// Last command (drives the filter; `u(t-1)` of the MPC's rate limit).
    u_last: Input,
}

impl Common {
    fn new(setup: &Setup, speed: SpeedSettings, reference: Reference) -> Result<Self, Error> {
        setup.vehicle.validate()?;
        speed.validate("baseline.speed")?;
        crate::error::positive("feedback.dt", setup.dt)?;
        let filter = Filter::new(
            setup.filter,
            setup.vehicle.steer_lag,
            setup.vehicle.accel_lag,
            setup.dt,
        )?;
        Ok(Self {
            reference,
            filter,
            speed: SpeedLoop::new(speed),
            u_min: setup.u_min,
            u_max: setup.u_max,
            dt: setup.dt,
            preview: speed.preview,
            wheelbase: setup.vehicle.wheelbase,
            u_last: Input::zeros(),
        })
    }

    /// The filtered state.
    fn estimate(&mut self, y: &State) -> State {
        self.filter.update(y, &self.u_last)
    }

    /// `(v_ref(t), a_ref(t + t_pre))`, `a_ref` a central difference over one feedback
    /// step, `t_pre` = `[baseline.speed] preview`.
    fn speed_target(&self, t: f64) -> (f64, f64) {
        let h = 0.5 * self.dt;
        let tp = t + self.preview;
        let a = (self.reference.sample(tp + h)[idx::V] - self.reference.sample(tp - h)[idx::V])
            / self.dt;
        (self.reference.sample(t)[idx::V], a)
    }

    /// The speed loop's raw command and the reference acceleration.
    fn accel(&mut self, t: f64, v: f64) -> (f64, f64) {
        let (v_ref, a_ref) = self.speed_target(t);
        let raw = self.speed.step(
            v_ref,
            a_ref,
            v,
            self.dt,
            self.u_min[idx::ALPHA_IN],
            self.u_max[idx::ALPHA_IN],
        );
        (raw, a_ref)
    }

    /// The reference state used at time `t` for a projection at reference time `t_p`
    /// with path curvature `kappa` (module doc).
    fn nominal(&self, t: f64, t_p: f64, kappa: f64) -> State {
        let mut x = self.reference.sample(t_p);
        let (v_ref, a_ref) = self.speed_target(t);
        x[idx::DELTA] = (self.wheelbase * kappa).atan();
        x[idx::V] = v_ref;
        x[idx::ALPHA] = a_ref;
        x
    }

    /// The output of a step that steers `delta`: the speed loop gives the acceleration and
    /// the reference at the projection time `t_p` (curvature `kappa`) is the nominal.
    fn steer(
        &mut self,
        t: f64,
        x: State,
        delta: f64,
        t_p: f64,
        kappa: f64,
        solve: Option<SolveInfo>,
    ) -> StepOutput {
        let (accel, a_ref) = self.accel(t, x[idx::V]);
        let x_nom = self.nominal(t, t_p, kappa);
        self.finish(
            Input::new(delta, accel),
            Input::new(0.0, a_ref),
            x,
            x_nom,
            solve,
        )
    }

    /// Saturates `raw` into the input box (non-finite parts fall back to `u_ff`, then 0)
    /// and assembles the output.
    fn finish(
        &mut self,
        raw: Input,
        u_ff: Input,
        x_est: State,
        x_nom: State,
        solve: Option<SolveInfo>,
    ) -> StepOutput {
        let mut u_cmd = Input::zeros();
        let mut saturated = false;
        for i in 0..NU {
            let v = if raw[i].is_finite() { raw[i] } else { u_ff[i] };
            let v = if v.is_finite() { v } else { 0.0 };
            u_cmd[i] = v.clamp(self.u_min[i], self.u_max[i]);
            saturated |= u_cmd[i] != raw[i];
        }
        self.u_last = u_cmd;
        let u_ff = u_ff.map(|v| if v.is_finite() { v } else { 0.0 });
        let status = match &solve {
            None => StepStatus::Tracking,
            Some(info) if info.status == SolveStatus::Solved => StepStatus::Solved,
            Some(info) => StepStatus::KeptNominal { solve: info.status },
        };
        StepOutput {
            status,
            u_cmd,
            u_ff,
            u_fb: raw - u_ff,
            saturated,
            x_est,
            x_nom,
            solve,
            lqr_time: None,
            reset: false,
        }
    }
}

/// One of the baselines, chosen by [`crate::control::Scheme`].
#[derive(Debug)]
pub enum Baseline {
    /// Pure pursuit + PI.
    PurePursuit(PurePursuit),
    /// Stanley + PI.
    Stanley(Stanley),
    /// Lateral linear MPC + PID.
    LateralMpc(Box<LateralMpc>),
}

impl Baseline {
    /// The baseline `kind` ([`crate::control::Scheme::baseline`] of `controller.scheme`).
    pub fn new(
        kind: BaselineKind,
        settings: &BaselineSettings,
        setup: &Setup,
        reference: Reference,
    ) -> Result<Self, Error> {
        Ok(match kind {
            BaselineKind::PurePursuit => {
                Baseline::PurePursuit(PurePursuit::new(settings, setup, reference)?)
            }
            BaselineKind::Stanley => Baseline::Stanley(Stanley::new(settings, setup, reference)?),
            BaselineKind::LateralMpc => {
                Baseline::LateralMpc(Box::new(LateralMpc::new(settings, setup, reference)?))
            }
        })
    }
}

impl Controller for Baseline {
    fn step(&mut self, t: f64, y: &State) -> StepOutput {
        match self {
            Baseline::PurePursuit(c) => c.step(t, y),
            Baseline::Stanley(c) => c.step(t, y),
            Baseline::LateralMpc(c) => c.step(t, y),
        }
    }

    fn dt(&self) -> f64 {
        match self {
            Baseline::PurePursuit(c) => c.dt(),
            Baseline::Stanley(c) => c.dt(),
            Baseline::LateralMpc(c) => c.dt(),
        }
    }
}

#[cfg(test)]
pub(crate) mod test_util {
    use super::*;

    /// A reference at constant speed `v` on a circle of radius `r` (counter-clockwise,
    /// starting at the origin heading along +s), sampled every `dt` for `n` rows; `r =
    /// INFINITY` gives a straight line.
    pub fn arc_reference(v: f64, r: f64, dt: f64, n: usize) -> Reference {
        let t: Vec<f64> = (0..n).map(|k| dt * k as f64).collect();
        let x = t
            .iter()
            .map(|&tk| {
                let sigma = v * tk;
                if r.is_infinite() {
                    State::new(sigma, 0.0, 0.0, 0.0, v, 0.0)
                } else {
                    let phi = sigma / r;
                    State::new(r * phi.sin(), r * (1.0 - phi.cos()), phi, 0.0, v, 0.0)
                }
            })
            .collect();
        Reference::new(t, x).unwrap()
    }

    /// The default setup with no filtering.
    pub fn setup() -> Setup {
        Setup {
            vehicle: KinematicParams::default(),
            filter: FilterParams {
                kind: crate::estimate::FilterKind::None,
                ..FilterParams::default()
            },
            u_min: Input::new(-0.1, -4.0),
            u_max: Input::new(0.1, 2.5),
            dt: 0.02,
        }
    }
}
