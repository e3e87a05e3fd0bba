//! What one control step returns (`StepOutput`, with its `StepStatus`) and the
//! `Controller` trait the simulator and the bindings call once per feedback step.

use std::time::Duration;

use crate::model::{Input, State};
use crate::qp::{SolveInfo, SolveStatus};

/// What a control step did, with its cause. The underlying [`Error`] of an optimizer that
/// returned one stays available from [`FeedbackFeedforward::last_error`]. New causes may be
/// added: a `match` on it needs a wildcard arm.
///
/// [`Error`]: crate::error::Error
/// [`FeedbackFeedforward::last_error`]: super::FeedbackFeedforward::last_error
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub enum StepStatus {
    /// No optimizer instant fell in this step: the current nominal is tracked.
    #[default]
    Tracking,
    /// The trajectory optimization ran and solved; a new nominal is in force.
    Solved,
    /// The QP did not solve (`solve` says how); the previous nominal stays in force.
    KeptNominal {
        /// The solver's status.
        solve: SolveStatus,
    },
    /// The QP did not solve and the previous nominal had run out (or there was none): the
    /// TVLQR tracks the raw reference.
    ReferenceFallback {
        /// The solver's status.
        solve: SolveStatus,
    },
    /// The reference ends `short_by` seconds before the horizon does: no QP was built.
    /// `fallback` tells whether the raw reference replaced the nominal.
    ReferenceTooShort {
        /// Missing coverage \[s\].
        short_by: f64,
        /// Whether the raw reference is now tracked.
        fallback: bool,
    },
    /// The optimizer rejected its input for another reason ([`FeedbackFeedforward::last_error`]).
    ///
    /// [`FeedbackFeedforward::last_error`]: super::FeedbackFeedforward::last_error
    OptimizerError {
        /// Whether the raw reference is now tracked.
        fallback: bool,
    },
    /// The QP solved but later than `controller.solve_deadline_us`: the solution is not
    /// used and the previous nominal (or, past half its horizon, the reference) is tracked.
    DeadlineMissed {
        /// Build + solve time \[us\].
        solve_us: f64,
        /// Whether the raw reference is now tracked.
        fallback: bool,
    },
    /// A solver failure injected for testing (`FeedbackFeedforward::with_solve_faults`, with
    /// the feature `fault-injection`; never reported without it).
    InjectedFailure {
        /// Whether the raw reference is now tracked.
        fallback: bool,
    },
    /// The feedback-only scheme loaded the raw reference as its nominal.
    ReferenceLoaded,
    /// The measurement (or the given estimate) was not finite: it was ignored and the
    /// previous command is held.
    MeasurementRejected,
    /// `t` was earlier than the previous step's `previous` \[s\] (or not finite): nothing was
    /// computed and the previous command is held.
    TimeWentBackwards {
        /// Time of the previous step \[s\].
        previous: f64,
    },
}

impl StepStatus {
    /// The snake-case name of every variant, in declaration order: what
    /// [`StepStatus::as_str`] returns (the `status` of `run.mcap`'s `/mptrack/solver`
    /// messages, the values of the Python `mptrack.StepStatus`, the C API's status names).
    pub const NAMES: [&'static str; 11] = [
        "tracking",
        "solved",
        "kept_nominal",
        "reference_fallback",
        "reference_too_short",
        "optimizer_error",
        "deadline_missed",
        "injected_failure",
        "reference_loaded",
        "measurement_rejected",
        "time_went_backwards",
    ];

    /// Snake-case name (`"solved"`, `"kept_nominal"`, `"reference_fallback"`,
    /// `"reference_too_short"`, ...).
    pub fn as_str(&self) -> &'static str {
        match self {
            StepStatus::Tracking => "tracking",
            StepStatus::Solved => "solved",
            StepStatus::KeptNominal { .. } => "kept_nominal",
            StepStatus::ReferenceFallback { .. } => "reference_fallback",
            StepStatus::ReferenceTooShort { .. } => "reference_too_short",
            StepStatus::OptimizerError { .. } => "optimizer_error",
            StepStatus::DeadlineMissed { .. } => "deadline_missed",
            StepStatus::InjectedFailure { .. } => "injected_failure",
            StepStatus::ReferenceLoaded => "reference_loaded",
            StepStatus::MeasurementRejected => "measurement_rejected",
            StepStatus::TimeWentBackwards { .. } => "time_went_backwards",
        }
    }

    /// Whether a trajectory optimization was attempted and failed in this step.
    pub fn is_optimizer_failure(&self) -> bool {
        matches!(
            self,
            StepStatus::KeptNominal { .. }
                | StepStatus::ReferenceFallback { .. }
                | StepStatus::ReferenceTooShort { .. }
                | StepStatus::OptimizerError { .. }
                | StepStatus::DeadlineMissed { .. }
                | StepStatus::InjectedFailure { .. }
        )
    }
}

/// What the controller did in one feedback step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutput {
    /// What happened in this step, with its cause.
    pub status: StepStatus,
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
    fn step(&mut self, t: f64, y: &State) -> StepOutput;
    /// The feedback step \[s\].
    fn dt(&self) -> f64;
    /// Stability margins of the feedback's steering loop in force ([`crate::margins`]), if
    /// the controller has a linear feedback to analyse. About a millisecond: an analysis,
    /// not part of a control step.
    fn steering_margins(&self) -> Option<crate::margins::Margins> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One value of every variant, in declaration order. The `match` has no wildcard: a new
    /// variant does not compile until it is added to it, beside the list it checks (and then
    /// to [`StepStatus::NAMES`], which the Python package's `StepStatus` is tested against).
    fn every_variant() -> Vec<StepStatus> {
        let solve = SolveStatus::MaxIterations;
        let all = vec![
            StepStatus::Tracking,
            StepStatus::Solved,
            StepStatus::KeptNominal { solve },
            StepStatus::ReferenceFallback { solve },
            StepStatus::ReferenceTooShort {
                short_by: 1.0,
                fallback: true,
            },
            StepStatus::OptimizerError { fallback: false },
            StepStatus::DeadlineMissed {
                solve_us: 1.0,
                fallback: false,
            },
            StepStatus::InjectedFailure { fallback: false },
            StepStatus::ReferenceLoaded,
            StepStatus::MeasurementRejected,
            StepStatus::TimeWentBackwards { previous: 0.0 },
        ];
        for s in &all {
            match s {
                StepStatus::Tracking
                | StepStatus::Solved
                | StepStatus::KeptNominal { .. }
                | StepStatus::ReferenceFallback { .. }
                | StepStatus::ReferenceTooShort { .. }
                | StepStatus::OptimizerError { .. }
                | StepStatus::DeadlineMissed { .. }
                | StepStatus::InjectedFailure { .. }
                | StepStatus::ReferenceLoaded
                | StepStatus::MeasurementRejected
                | StepStatus::TimeWentBackwards { .. } => {}
            }
        }
        all
    }

    #[test]
    fn names_are_the_names_of_every_variant_in_order() {
        let names: Vec<&str> = every_variant().iter().map(StepStatus::as_str).collect();
        assert_eq!(names, StepStatus::NAMES);
    }
}
