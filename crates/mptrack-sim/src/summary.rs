//! The summary of a closed-loop run: what `metrics.json` holds and the report shows.
//!
//! One typed value, [`RunSummary`], is serialised to `metrics.json` and read field by field
//! by the report, so that renaming or adding a metric is a compile error in every reader
//! rather than a key that silently goes missing.

use serde::Serialize;

use crate::safety::SafetyMetrics;
use crate::scenario::Scenario;
use crate::sim::{Metrics, SimResult};

/// Everything `metrics.json` holds about one run.
///
/// Serialised, it is one JSON object: the fields of [`Metrics`] at the top level
/// (`rms`, `max`, `qp`, `lqr`, ...) and, when the scenario has a road, `safety`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Tracking errors, optimizer and TVLQR statistics, vehicle extremes (top-level keys).
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Clearances, headway and overlap of the actual trajectory (`"safety"`); `None` (the
    /// key left out) when the scenario has no road or no host.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetyMetrics>,
    /// Whether the run tracked its reference, and if not why (`"outcome"`, `"verdict"`,
    /// `"final_distance"` at the top level).
    #[serde(flatten)]
    pub outcome: RunOutcome,
    /// How the run met the goal of its CommonRoad planning problem (`"goal"`); `None` (the
    /// key left out) for other scenarios. Set by the caller: [`RunSummary::new`] leaves it
    /// `None`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal: Option<crate::commonroad::GoalVerdict>,
}

/// Farthest the plant may end from its reference for a run to count as tracked \[m\]:
/// the distance of the last logged plant position to the reference's position at that
/// time (`hypot(e_lon, e_lat)`). A tracked run ends centimetres away; a lane is 3.5 m wide,
/// so 10 m is a car that has left the road, or never was near the reference.
pub const MAX_FINAL_DISTANCE: f64 = 10.0;

/// What a run came to (`"outcome"` in `metrics.json`); a bad outcome is also the exit
/// status of `mptrack run` (README).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The plant ended within [`MAX_FINAL_DISTANCE`] of its reference, and the optimizer
    /// succeeded at least once (or the scheme has none).
    Tracked,
    /// Every trajectory optimization of the run failed or was discarded
    /// (`qp.failures + faults.solver_failures + faults.deadline_misses == qp.solves > 0`):
    /// the controller never had a plan of its own.
    OptimizerNeverSucceeded,
    /// The plant ended farther than [`MAX_FINAL_DISTANCE`] from its reference.
    Diverged,
}

impl Outcome {
    /// The name written to `metrics.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Tracked => "tracked",
            Outcome::OptimizerNeverSucceeded => "optimizer_never_succeeded",
            Outcome::Diverged => "diverged",
        }
    }
}

/// The outcome of a run with its reason.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunOutcome {
    /// What the run came to.
    pub outcome: Outcome,
    /// Why, in words (for a tracked run too).
    pub verdict: String,
    /// Distance of the plant from the reference at the last logged step \[m\].
    pub final_distance: f64,
}

impl RunOutcome {
    /// The outcome of a run with `metrics` whose last logged path-frame errors are
    /// `(e_lon, e_lat)` (`None`: no step logged, distance 0).
    pub fn of(metrics: &Metrics, last_error: Option<(f64, f64)>) -> Self {
        let d = last_error.map_or(0.0, |(lon, lat)| lon.hypot(lat));
        let qp = &metrics.qp;
        // A solve that returned but was discarded (an injected failure, a missed deadline)
        // is a failure too: its nominal was never used.
        let failed =
            (qp.failures + metrics.faults.solver_failures + metrics.faults.deadline_misses)
                .min(qp.solves);
        if qp.solves > 0 && failed == qp.solves {
            return Self {
                outcome: Outcome::OptimizerNeverSucceeded,
                verdict: format!(
                    "every trajectory optimization failed or was discarded ({failed} of {}): \
                     the plan was never the controller's own; the plant ended {d:.3} m from \
                     the reference",
                    qp.solves
                ),
                final_distance: d,
            };
        }
        // A distance that is not a number is no tracking either.
        if d.is_nan() || d > MAX_FINAL_DISTANCE {
            return Self {
                outcome: Outcome::Diverged,
                verdict: format!(
                    "the plant ended {d:.3} m from the reference, more than {MAX_FINAL_DISTANCE} m"
                ),
                final_distance: if d.is_finite() { d } else { f64::MAX },
            };
        }
        Self {
            outcome: Outcome::Tracked,
            verdict: format!(
                "the plant ended {d:.3} m from the reference (at most {MAX_FINAL_DISTANCE} m)"
            ),
            final_distance: d,
        }
    }
}

impl RunSummary {
    /// The summary of `result`, a run of `scenario`.
    pub fn new(scenario: &Scenario, result: &SimResult) -> Self {
        let last = result.log.last().map(|r| (r.err.lon, r.err.lat));
        Self {
            metrics: result.metrics,
            safety: safety_of(scenario, result),
            outcome: RunOutcome::of(&result.metrics, last),
            goal: None,
        }
    }
}

/// Safety metrics of the actual trajectory of `result`, when `scenario` has a road and a
/// host.
pub fn safety_of(scenario: &Scenario, result: &SimResult) -> Option<SafetyMetrics> {
    scenario.safety(&result.log)
}
