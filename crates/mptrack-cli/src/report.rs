//! `report.html`: a self-contained report of a closed-loop run (being written).

use mptrack::model::State;
use mptrack::road::{Actor, HostParams, RoadParams};

/// What the report shows.
pub struct ReportInput {
    /// Title (the scenario's name).
    pub title: String,
    /// Where the scenario came from (file path or built-in name).
    pub origin: String,
    /// The scenario as TOML text (all parameters, defaults filled in).
    pub scenario_toml: String,
    /// `metrics.json` content (tracking errors, QP and TVLQR statistics, safety).
    pub metrics: serde_json::Value,
    /// Free-form key/value lines about the plan (maneuver, cost, planner clearances).
    pub plan_summary: Vec<(String, String)>,
    /// Figures as SVG strings with a caption each (tracking profile, inputs, errors).
    pub figures: Vec<(String, String)>,
    /// Data for the top view, when the scenario has a road.
    pub top_view: Option<TopView>,
}

/// The road scene over the run.
pub struct TopView {
    /// Road.
    pub road: RoadParams,
    /// Actors (their footprints at time t come from `mptrack::road::actor_footprint`).
    pub actors: Vec<Actor>,
    /// Host size and initial pose.
    pub host: HostParams,
    /// Times of the feedback log [s].
    pub t: Vec<f64>,
    /// Actual plant states at those times.
    pub actual: Vec<State>,
    /// Nominal states at those times.
    pub nominal: Vec<State>,
    /// The planner's reference: times [s] and states.
    pub planned_t: Vec<f64>,
    /// The planner's reference states.
    pub planned: Vec<State>,
}
