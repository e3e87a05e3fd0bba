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
}

impl RunSummary {
    /// The summary of `result`, a run of `scenario`.
    pub fn new(scenario: &Scenario, result: &SimResult) -> Self {
        Self {
            metrics: result.metrics,
            safety: safety_of(scenario, result),
        }
    }
}

/// Safety metrics of the actual trajectory of `result`, when `scenario` has a road and a
/// host.
pub fn safety_of(scenario: &Scenario, result: &SimResult) -> Option<SafetyMetrics> {
    scenario.safety(&result.log)
}
