//! The controller's settings: which scheme runs (`Scheme`, split into the `Layers` of the
//! paper's scheme and the `BaselineKind`s that replace it), the `[controller]` section
//! (`ControllerSettings`) and the controller's whole configuration (`ControllerConfig`),
//! each with its `validate()`.

use serde::{Deserialize, Serialize};

use crate::error::SettingsError;
use crate::estimate::FilterParams;
use crate::lqr::LqrSettings;
use crate::model::NU;
use crate::optimizer::OptimizerSettings;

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

/// How the integrator of the TVLQR treats a saturated command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AntiWindup {
    /// Conditional integration: no integration in a step whose clipped channel the
    /// integral would push further into its limit.
    #[default]
    Conditional,
    /// Always integrate (the paper).
    None,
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

    /// The layers of the paper's scheme that run ([`FeedbackFeedforward`]), or `None` when
    /// a baseline replaces it.
    ///
    /// [`FeedbackFeedforward`]: super::FeedbackFeedforward
    pub fn layers(self) -> Option<Layers> {
        match self {
            Scheme::Full => Some(Layers::Full),
            Scheme::Feedforward => Some(Layers::Feedforward),
            Scheme::Feedback => Some(Layers::Feedback),
            Scheme::PurePursuit | Scheme::Stanley | Scheme::LateralMpc => None,
        }
    }

    /// The baseline controller that runs ([`crate::baseline::Baseline`]), or `None` for
    /// the paper's scheme.
    pub fn baseline(self) -> Option<BaselineKind> {
        match self {
            Scheme::PurePursuit => Some(BaselineKind::PurePursuit),
            Scheme::Stanley => Some(BaselineKind::Stanley),
            Scheme::LateralMpc => Some(BaselineKind::LateralMpc),
            Scheme::Full | Scheme::Feedforward | Scheme::Feedback => None,
        }
    }
}

/// Which layers of the paper's scheme (Fig. 1) [`FeedbackFeedforward`] runs: the part of
/// [`Scheme`] that is not a baseline.
///
/// [`FeedbackFeedforward`]: super::FeedbackFeedforward
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layers {
    /// Trajectory optimization + TVLQR.
    Full,
    /// The feedforward alone: no feedback and no resets.
    Feedforward,
    /// The TVLQR alone about the raw reference, with the reference-derived input as
    /// feedforward; no trajectory optimization.
    Feedback,
}

/// The baseline controller that replaces the paper's scheme: the part of [`Scheme`] that
/// [`crate::baseline::Baseline`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaselineKind {
    /// Pure pursuit + PI speed loop ([`crate::baseline::pure_pursuit`]).
    PurePursuit,
    /// Stanley + PI speed loop ([`crate::baseline::stanley`]).
    Stanley,
    /// Autoware-style lateral linear MPC + PID speed loop ([`crate::baseline::lateral_mpc`]).
    LateralMpc,
}

impl From<Layers> for Scheme {
    fn from(l: Layers) -> Self {
        match l {
            Layers::Full => Scheme::Full,
            Layers::Feedforward => Scheme::Feedforward,
            Layers::Feedback => Scheme::Feedback,
        }
    }
}

impl From<BaselineKind> for Scheme {
    fn from(b: BaselineKind) -> Self {
        match b {
            BaselineKind::PurePursuit => Scheme::PurePursuit,
            BaselineKind::Stanley => Scheme::Stanley,
            BaselineKind::LateralMpc => Scheme::LateralMpc,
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
    /// `"nominal"` (the paper) or `"measured"`. Default `"nominal"`. On the kinematic plant
    /// `"measured"` tracks 3-10 times closer (the nominal drifts with the prediction model's
    /// errors and the feedback pulls the car back onto it), but on the single-track plant it
    /// closes a second, model-based loop around the TVLQR that oscillates at the steering
    /// limit on the ISO 3888-1 lane change and the lane-change scenario (docs/scenario.md).
    pub initial_state: InitialStateMode,
    /// Reset when the nominal and the filtered state are further apart than this in
    /// position \[m\]. Default 1.0.
    pub reset_position: f64,
    /// ... or in heading \[rad\]. Default 0.2: a car on tyres near its friction limit goes
    /// through heading transients of 0.1 rad that the TVLQR brings back, and a replan from
    /// the measured state there does harm (docs/robustness.md, sections 6 and 7; the
    /// default was 0.1).
    pub reset_heading: f64,
    /// ... or in speed [m/s]. Default 1.0.
    pub reset_speed: f64,
    /// Headroom `[steer, accel]` \[rad, m/s^2\] left to the feedback: the optimizer plans
    /// within the `[optimizer]` input limits narrowed by this on each side. Default
    /// `[0.01, 0.25]` (a tenth of the paper's steering box); `[0, 0]` is the paper.
    #[serde(deserialize_with = "crate::serde_len::array")]
    pub headroom: [f64; NU],
    /// `"conditional"` or `"none"` (the paper). Default `"conditional"`.
    pub anti_windup: AntiWindup,
    /// Steering-rate headroom left to the feedback \[rad/s\]: the optimizer plans the lag's
    /// rate within `vehicle.max_steer_rate` less this (no effect when the rate is `inf`).
    /// Default 0.1 (docs/robustness.md).
    pub steer_rate_headroom: f64,
    /// Deadline of one trajectory optimization (build + solve) \[us\]: a solve that takes
    /// longer counts as failed and the previous nominal stays in force
    /// ([`StepStatus::DeadlineMissed`]). Default none.
    ///
    /// [`StepStatus::DeadlineMissed`]: super::StepStatus::DeadlineMissed
    pub solve_deadline_us: Option<f64>,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        Self {
            scheme: Scheme::Full,
            initial_state: InitialStateMode::Nominal,
            reset_position: 1.0,
            reset_heading: 0.2,
            reset_speed: 1.0,
            headroom: [0.01, 0.25],
            anti_windup: AntiWindup::Conditional,
            steer_rate_headroom: 0.1,
            solve_deadline_us: None,
        }
    }
}

impl ControllerSettings {
    /// Checks the thresholds; errors name `controller.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        crate::error::positive("controller.reset_position", self.reset_position)?;
        crate::error::positive("controller.reset_heading", self.reset_heading)?;
        crate::error::positive("controller.reset_speed", self.reset_speed)?;
        crate::error::non_negative("controller.headroom[0]", self.headroom[0])?;
        crate::error::non_negative("controller.headroom[1]", self.headroom[1])?;
        crate::error::non_negative("controller.steer_rate_headroom", self.steer_rate_headroom)?;
        if let Some(d) = self.solve_deadline_us {
            crate::error::positive("controller.solve_deadline_us", d)?;
        }
        Ok(())
    }
}

/// The settings of the controller alone: the `[vehicle]`, `[optimizer]`, `[feedback]`,
/// `[controller]` and `[filter]` sections of a scenario file (other sections are ignored, so
/// a scenario file is also a controller configuration). Defaults are the paper's except
/// where docs/scenario.md says a measurement chose otherwise.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ControllerConfig {
    /// `[vehicle]`: the prediction model.
    pub vehicle: crate::model::KinematicParams,
    /// `[optimizer]`: the trajectory optimization.
    pub optimizer: OptimizerSettings,
    /// `[feedback]`: the TVLQR.
    pub feedback: LqrSettings,
    /// `[controller]`: how the two layers combine.
    pub controller: ControllerSettings,
    /// `[filter]`: the filtering block.
    pub filter: FilterParams,
}

impl ControllerConfig {
    /// Checks every section, then the settings across sections: `feedback.dt` divides
    /// `optimizer.dt` into whole steps, `controller.headroom` leaves the optimizer an input
    /// box around 0, and `controller.steer_rate_headroom` leaves the plan some of
    /// `vehicle.max_steer_rate`, the lags' Euler steps over `optimizer.dt` are stable, and
    /// the TVLQR's design lags (`feedback.design_lag_factor`) are valid. Errors name the
    /// field (`section.field`).
    /// [`FeedbackFeedforward::new`] accepts exactly the configurations that pass.
    ///
    /// [`FeedbackFeedforward::new`]: super::FeedbackFeedforward::new
    pub fn validate(&self) -> Result<(), SettingsError> {
        self.validate_sections()?;
        self.feedback_ratio()?;
        let planned = self.planned_input_limits()?;
        let plan_params = self.planned_max_steer_rate()?;
        crate::optimizer::check_lag_steps(&planned, &plan_params)?;
        self.feedback.design_params(&self.vehicle).validate()?;
        Ok(())
    }

    /// Checks each section alone, not the settings across sections: enough for a user of
    /// one part, such as a [`TrajectoryOptimizer`] built from `vehicle` and `optimizer`
    /// (which checks what it needs of the two itself). Errors name the field.
    ///
    /// [`TrajectoryOptimizer`]: crate::optimizer::TrajectoryOptimizer
    pub fn validate_sections(&self) -> Result<(), SettingsError> {
        self.vehicle.validate()?;
        self.optimizer.validate()?;
        self.feedback.validate()?;
        self.controller.validate()?;
        self.filter.validate()
    }

    /// Feedback steps per optimizer step: `optimizer.dt / feedback.dt`, a whole number.
    pub(super) fn feedback_ratio(&self) -> Result<usize, SettingsError> {
        let dt_opt = self.optimizer.dt;
        let dt_fb = self.feedback.dt;
        let ratio_f = dt_opt / dt_fb;
        let error = || {
            SettingsError::new(
                "feedback.dt",
                format!("must divide optimizer.dt = {dt_opt} s into whole steps, got {dt_fb} s"),
            )
        };
        if !(0.5..=1e6).contains(&ratio_f) {
            return Err(error());
        }
        let ratio = ratio_f.round() as usize;
        if ratio == 0 || (ratio_f - ratio as f64).abs() > 1e-9 * ratio_f {
            return Err(error());
        }
        Ok(ratio)
    }

    /// The optimizer's settings with its input limits narrowed by `controller.headroom` on
    /// each side.
    pub(super) fn planned_input_limits(&self) -> Result<OptimizerSettings, SettingsError> {
        let lim = [
            self.optimizer.steer_input_limits,
            self.optimizer.accel_input_limits,
        ];
        let mut planned = self.optimizer.clone();
        for (i, name) in ["steer_input_limits", "accel_input_limits"]
            .iter()
            .enumerate()
        {
            let h = self.controller.headroom[i];
            let (lo, hi) = (lim[i][0] + h, lim[i][1] - h);
            if !(lo <= 0.0 && hi >= 0.0 && lo < hi) {
                return Err(SettingsError::new(
                    format!("controller.headroom[{i}]"),
                    format!(
                        "{h} leaves optimizer.{name} = {:?} without a box around 0",
                        lim[i]
                    ),
                ));
            }
            if i == 0 {
                planned.steer_input_limits = [lo, hi];
            } else {
                planned.accel_input_limits = [lo, hi];
            }
        }
        Ok(planned)
    }

    /// The vehicle the optimizer plans for: `vehicle.max_steer_rate` less
    /// `controller.steer_rate_headroom` (unchanged when the rate is not limited).
    pub(super) fn planned_max_steer_rate(
        &self,
    ) -> Result<crate::model::KinematicParams, SettingsError> {
        let params = self.vehicle;
        let mut plan_params = params;
        if params.max_steer_rate.is_finite() {
            plan_params.max_steer_rate =
                params.max_steer_rate - self.controller.steer_rate_headroom;
            if plan_params.max_steer_rate <= 0.0 {
                return Err(SettingsError::new(
                    "controller.steer_rate_headroom",
                    format!(
                        "{} rad/s leaves nothing of vehicle.max_steer_rate = {} rad/s to the plan",
                        self.controller.steer_rate_headroom, params.max_steer_rate
                    ),
                ));
            }
        }
        Ok(plan_params)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every scheme is either layers of the paper's scheme or a baseline, never both, and
    /// comes back from its part.
    #[test]
    fn every_scheme_is_layers_or_a_baseline() {
        for s in [
            Scheme::Full,
            Scheme::Feedforward,
            Scheme::Feedback,
            Scheme::PurePursuit,
            Scheme::Stanley,
            Scheme::LateralMpc,
        ] {
            match (s.layers(), s.baseline()) {
                (Some(l), None) => assert_eq!(Scheme::from(l), s),
                (None, Some(b)) => assert_eq!(Scheme::from(b), s),
                other => panic!("{}: {other:?}", s.as_str()),
            }
        }
    }
}
