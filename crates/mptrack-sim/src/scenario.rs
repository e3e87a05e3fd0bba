//! Scenario types and the built-in defaults.
//!
//! A scenario is what a scenario TOML file holds (see the README for every key and its
//! unit). Parsing takes text; the caller reads files and resolves the paths given in them
//! (the reference CSV is relative to the TOML file).

use serde::{Deserialize, Serialize};

use crate::faults::FaultSettings;
use crate::planner::{Plan, PlanError, PlannerParams};
use crate::plant::PlantParams;
use crate::road::{Actor, HostParams, RoadParams};
use crate::safety::SafetyMetrics;
use crate::sim::{ClosedLoopSettings, LogRow, SimulationSettings};
use crate::toml_pos;
use mptrack::baseline::BaselineSettings;
use mptrack::control::ControllerSettings;
use mptrack::error::SettingsError;

use crate::error::{Error, ParseError};
use mptrack::estimate::FilterParams;
use mptrack::linearize::Frame;
use mptrack::lqr::LqrSettings;
use mptrack::model::{Input, KinematicParams, NU, NX, State, idx};
use mptrack::optimizer::OptimizerSettings;
use mptrack::reference::{Reference, Segment};

/// `[initial]`: the optimizer's initial condition.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialSettings {
    /// `x(t)` over `[s, y, theta, delta, v, alpha]`; default: the first reference row with
    /// `delta = alpha = 0`.
    #[serde(default, deserialize_with = "mptrack::serde_len::option_array")]
    pub state: Option<[f64; NX]>,
    /// `u(t-1), u(t-2), ...` as `[delta_in, alpha_in]` rows; default zeros.
    #[serde(default, deserialize_with = "mptrack::serde_len::rows")]
    pub previous_inputs: Vec<[f64; NU]>,
}

/// `[reference]`: a CSV file, or piecewise-constant segments (Sec. IV.A).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSettings {
    /// CSV file with columns `t, s, y, theta, v` (+ optional `delta, alpha`), relative to
    /// the scenario file.
    pub csv: Option<String>,
    /// Segments of constant speed [m/s] and steering \[rad\], each `duration` \[s\] long.
    pub segments: Option<Vec<Segment>>,
    /// `[s, y, theta]` at `t = 0` for `segments` [m, m, rad]. Default zeros.
    #[serde(default)]
    #[serde(deserialize_with = "mptrack::serde_len::array")]
    pub start: [f64; 3],
}

/// The top-level keys of a scenario file: the fields of [`Scenario`], in order (a test
/// checks them against serde's). The bindings accept a scenario file as their
/// configuration and refuse any other key as a misspelt section.
pub const SCENARIO_SECTIONS: [&str; 16] = [
    "name",
    "vehicle",
    "optimizer",
    "initial",
    "reference",
    "feedback",
    "controller",
    "baseline",
    "plant",
    "filter",
    "simulation",
    "road",
    "host",
    "actors",
    "planner",
    "faults",
];

/// A scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Optional human-readable name.
    #[serde(default)]
    pub name: Option<String>,
    /// `[vehicle]`: the prediction model's parameters.
    #[serde(default)]
    pub vehicle: KinematicParams,
    /// `[optimizer]`.
    #[serde(default)]
    pub optimizer: OptimizerSettings,
    /// `[initial]`.
    #[serde(default)]
    pub initial: InitialSettings,
    /// `[reference]`.
    #[serde(default)]
    pub reference: Option<ReferenceSettings>,
    /// `[feedback]`: the TVLQR (Sec. III.B).
    #[serde(default)]
    pub feedback: LqrSettings,
    /// `[controller]`: how feedforward and feedback are combined.
    #[serde(default)]
    pub controller: ControllerSettings,
    /// `[baseline]`: the baseline controllers (`[controller] scheme = "pure_pursuit"`,
    /// `"stanley"`, `"lateral_mpc"`). Omitted from written files when all defaults.
    #[serde(default, skip_serializing_if = "BaselineSettings::is_default")]
    pub baseline: BaselineSettings,
    /// `[plant]`: the nonlinear test vehicle (with `[plant.noise]`).
    #[serde(default)]
    pub plant: PlantParams,
    /// `[filter]`: the filtering block.
    #[serde(default)]
    pub filter: FilterParams,
    /// `[simulation]`: duration, seed, initial plant state.
    #[serde(default)]
    pub simulation: SimulationSettings,
    /// `[road]`: lanes, lane width, speed limit. With `[host]`, the reference comes from
    /// the motion planner.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub road: Option<RoadParams>,
    /// `[host]`: the host's initial pose and speed and its size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<HostParams>,
    /// `[[actors]]`: other road users (rectangles at constant speed; 0 = parked).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub actors: Vec<Actor>,
    /// `[planner]`: the motion planner.
    #[serde(default)]
    pub planner: PlannerParams,
    /// `[faults]`: fault injection (all off by default).
    #[serde(default, skip_serializing_if = "is_default_faults")]
    pub faults: FaultSettings,
}

fn is_default_faults(f: &FaultSettings) -> bool {
    !f.any()
}

/// Where the reference comes from, once the scenario is parsed.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSource<'a> {
    /// A CSV path, as written in the scenario (relative to it).
    Csv(&'a str),
    /// Segments, to be forward-simulated.
    Segments(&'a [Segment], [f64; 3]),
}

impl Scenario {
    /// Parses and validates a scenario from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, Error> {
        let s: Scenario = toml::from_str(text).map_err(|e| {
            let mut p = ParseError::new("toml", e.to_string());
            if let Some(span) = e.span() {
                let (line, column) = toml_pos::line_col(text, span.start);
                p.line = Some(line);
                p.column = Some(column);
                p.field = toml_pos::key_at_line(text, line);
                p.value = text.get(span).map(str::to_string);
            }
            // The parser's message names the line and the leaf key at most: lead with the
            // dotted path (`optimizer.horizon`, `actors[1].trajectory`).
            if let Some(field) = &p.field {
                p.message = format!("{field}: {}", p.message);
            }
            Error::Parse(p)
        })?;
        s.validate().map_err(|mut e| {
            e.line = toml_pos::line_of_field(text, &e.field);
            e
        })?;
        Ok(s)
    }

    /// Checks every section; errors name the field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        self.vehicle.validate()?;
        self.optimizer.validate()?;
        self.feedback.validate()?;
        self.controller.validate()?;
        self.baseline.validate()?;
        self.plant.validate()?;
        self.filter.validate()?;
        self.simulation.validate()?;
        self.faults.validate()?;
        if let Some(x) = self.initial.state {
            if let Some(i) = (0..NX).find(|&i| !x[i].is_finite()) {
                return Err(SettingsError::new(
                    format!("initial.state[{i}]"),
                    format!("{} must be finite", idx::NAMES[i]),
                ));
            }
            for (i, lim) in crate::sim::INITIAL_STATE_LIMITS.iter().enumerate() {
                mptrack::error::in_range(format!("initial.state[{i}]"), x[i], -lim, *lim)?;
            }
        }
        for (r, u) in self.initial.previous_inputs.iter().enumerate() {
            if !u.iter().all(|v| v.is_finite()) {
                return Err(SettingsError::new(
                    format!("initial.previous_inputs[{r}]"),
                    "must be finite",
                ));
            }
        }
        match (&self.road, &self.host, &self.reference) {
            (Some(_), Some(_), Some(_)) => {
                return Err(SettingsError::new(
                    "reference",
                    "a scenario with [road] and [host] is planned by the motion planner: \
                     remove [reference] or the [host] section",
                ));
            }
            (None, Some(_), _) => {
                return Err(SettingsError::new("road", "[host] needs a [road] section"));
            }
            (Some(_), None, _) => {
                return Err(SettingsError::new("host", "[road] needs a [host] section"));
            }
            _ => {}
        }
        if let Some(r) = &self.road {
            r.validate()?;
        }
        if !self.actors.is_empty() && self.road.is_none() {
            return Err(SettingsError::new(
                "actors",
                "[[actors]] need a [road] and a [host]",
            ));
        }
        if self.road.is_some() && (self.planner.dt - self.optimizer.dt).abs() > 1e-12 {
            return Err(SettingsError::new(
                "planner.dt",
                format!(
                    "must equal optimizer.dt = {} s (the planner's rows are the optimizer's grid), got {}",
                    self.optimizer.dt, self.planner.dt
                ),
            ));
        }
        if let Some(r) = &self.reference {
            match (&r.csv, &r.segments) {
                (Some(_), Some(_)) => {
                    return Err(SettingsError::new(
                        "reference",
                        "give either `csv` or `segments`, not both",
                    ));
                }
                (None, None) => {
                    return Err(SettingsError::new("reference", "needs `csv` or `segments`"));
                }
                _ => {}
            }
            if !r.start.iter().all(|v| v.is_finite()) {
                return Err(SettingsError::new("reference.start", "must be finite"));
            }
            // `[s, y, theta]`: the bounds of `simulation.initial_state`.
            for (i, lim) in crate::sim::INITIAL_STATE_LIMITS[..3].iter().enumerate() {
                mptrack::error::in_range(format!("reference.start[{i}]"), r.start[i], -lim, *lim)?;
            }
        }
        Ok(())
    }

    /// The reference source; `None` when the scenario has no `[reference]` section.
    pub fn reference_source(&self) -> Option<ReferenceSource<'_>> {
        let r = self.reference.as_ref()?;
        if let Some(csv) = &r.csv {
            return Some(ReferenceSource::Csv(csv));
        }
        r.segments
            .as_deref()
            .map(|s| ReferenceSource::Segments(s, r.start))
    }

    /// The segment reference sampled at the optimizer's dt, if the scenario has one.
    pub fn segment_reference(&self) -> Option<Result<Reference, mptrack::Error>> {
        match self.reference_source()? {
            ReferenceSource::Segments(s, start) => Some(Reference::from_segments(
                start,
                s,
                self.optimizer.dt,
                self.vehicle.wheelbase,
            )),
            ReferenceSource::Csv(_) => None,
        }
    }

    /// `x(t)`: `[initial] state`, or the reference at `t0` with `delta = alpha = 0`.
    pub fn initial_state(&self, reference: &Reference, t0: f64) -> State {
        match self.initial.state {
            Some(x) => State::from(x),
            None => reference.rest_state(t0),
        }
    }

    /// `[u(t-1), u(t-2), ...]` padded with zeros to the difference order `M`.
    pub fn previous_inputs(&self) -> Vec<Input> {
        let m = self
            .optimizer
            .order()
            .max(self.initial.previous_inputs.len());
        (0..m)
            .map(|i| {
                self.initial
                    .previous_inputs
                    .get(i)
                    .map(|u| Input::from(*u))
                    .unwrap_or_else(Input::zeros)
            })
            .collect()
    }

    /// Whether the reference comes from the motion planner (`[road]` and `[host]`).
    pub fn is_planned(&self) -> bool {
        self.road.is_some() && self.host.is_some()
    }

    /// Runs the motion planner, when the scenario has a road and a host.
    pub fn plan(&self) -> Option<Result<Plan, PlanError>> {
        let (road, host) = (self.road.as_ref()?, self.host.as_ref()?);
        Some(crate::planner::plan(
            road,
            host,
            &self.actors,
            &self.planner,
        ))
    }

    /// Safety metrics of a run's actual trajectory (the `safety` object of
    /// `metrics.json`), when the scenario has a road and a host.
    pub fn safety(&self, log: &[LogRow]) -> Option<SafetyMetrics> {
        let (road, host) = (self.road.as_ref()?, self.host.as_ref()?);
        Some(crate::safety::evaluate(
            log.iter().map(|r| (r.t, &r.plant)),
            road,
            host,
            &self.actors,
        ))
    }

    /// The settings of a closed-loop run of this scenario.
    pub fn closed_loop_settings(&self) -> ClosedLoopSettings {
        let mut simulation = self.simulation.clone();
        if simulation.initial_state.is_none()
            && let (Some(h), Some(r)) = (&self.host, &self.road)
        {
            let x0 = crate::road::Road::from_validated(r).host_initial_state(h);
            simulation.initial_state = Some(x0.into());
        }
        ClosedLoopSettings {
            vehicle: self.vehicle,
            optimizer: self.optimizer.clone(),
            feedback: self.feedback.clone(),
            controller: self.controller,
            baseline: self.baseline,
            plant: self.plant,
            filter: self.filter,
            simulation,
            previous_inputs: self.previous_inputs(),
            faults: self.faults,
        }
    }

    /// The paper's trajectory-optimization test (Sec. IV.A): dt = 0.1 s, N = 50,
    /// beta = 0.5, Q = diag(10, 10, 10, 0, 10, 0), R0 = diag(0.1, 0.1), R1 = diag(1, 1),
    /// -0.1 <= delta_in <= 0.1 rad, -4 <= alpha_in <= 2.5 m/s^2; the reference is five 1 s
    /// segments of (speed, steer) = (20, 0), (22, 0.02), (22, -0.02), (20, 0), (18, 0.01)
    /// from s = y = theta = 0; x(t) = [0, 0, 0, 0, 20, 0]; u(t-1) = 0.
    pub fn paper_trajectory_optimization() -> Self {
        let segments = mptrack::reference::PAPER_SEGMENTS.to_vec();
        Self {
            name: Some("paper trajectory optimization (Sec. IV.A)".into()),
            vehicle: KinematicParams::default(),
            // The paper's QP: eq. 3 in the world frame, with the paper's weights.
            optimizer: OptimizerSettings {
                frame: Frame::World,
                state_weight: [10.0, 10.0, 10.0, 0.0, 10.0, 0.0],
                difference_weights: vec![[1.0, 1.0]],
                ..Default::default()
            },
            initial: InitialSettings {
                state: Some([0.0, 0.0, 0.0, 0.0, 20.0, 0.0]),
                previous_inputs: vec![[0.0, 0.0]],
            },
            reference: Some(ReferenceSettings {
                csv: None,
                segments: Some(segments),
                start: [0.0, 0.0, 0.0],
            }),
            ..Self::closed_loop_defaults()
        }
    }

    /// The evasive lane change of Sec. IV.B (the default of `mptrack run`): two lanes of
    /// 3.5 m, speed limit 27 m/s; the host in the right lane at 25 m/s; a van (5.5 × 2.1 m)
    /// pulled over at s = 230 m, y = 1.2 m, partly blocking the right lane; a car cruising
    /// at 22 m/s in the left lane 30 m ahead, which the host must merge behind with a
    /// 1.8 s time headway; a 21 s plan, 15 s of closed loop. Equal to
    /// `scenarios/evasive_lane_change.toml`.
    pub fn evasive_lane_change() -> Self {
        let host = HostParams::new([0.0, 1.75, 0.0, 25.0]);
        let van = Actor::new("van", 230.0, 1.2, 0.0).with_size(5.5, 2.1);
        let car = Actor::new("car", 30.0, 5.25, 22.0).with_size(4.8, 1.9);
        Self {
            name: Some("evasive lane change (Sec. IV.B)".into()),
            road: Some(RoadParams {
                lanes: 2,
                lane_width: 3.5,
                speed_limit: 27.0,
                ..RoadParams::default()
            }),
            host: Some(host),
            actors: vec![van, car],
            planner: PlannerParams {
                horizon: 21.0,
                ..PlannerParams::default()
            },
            ..Self::closed_loop_defaults()
        }
    }

    /// Defaults for every section, with no reference.
    pub fn closed_loop_defaults() -> Self {
        Self {
            name: None,
            vehicle: KinematicParams::default(),
            optimizer: OptimizerSettings::default(),
            initial: InitialSettings::default(),
            reference: None,
            feedback: LqrSettings::default(),
            controller: ControllerSettings::default(),
            baseline: BaselineSettings::default(),
            plant: PlantParams::default(),
            filter: FilterParams::default(),
            simulation: SimulationSettings::default(),
            road: None,
            host: None,
            actors: Vec::new(),
            planner: PlannerParams::default(),
            faults: FaultSettings::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn misspelled_key_is_named() {
        let e = Scenario::from_toml_str("[optimizer]\nhorizn = 5\n").unwrap_err();
        assert!(e.to_string().contains("horizn"), "{e}");
    }

    #[test]
    fn bad_value_is_named() {
        let e = Scenario::from_toml_str("[optimizer]\nbeta = 1.5\n").unwrap_err();
        assert!(e.to_string().contains("optimizer.beta"), "{e}");
        let e = Scenario::from_toml_str("[optimizer]\ninput_weight = [0.1, -1]\n").unwrap_err();
        assert!(e.to_string().contains("optimizer.input_weight[1]"), "{e}");
    }

    #[test]
    fn evasive_file_equals_builtin() {
        let text = include_str!("../../../scenarios/evasive_lane_change.toml");
        assert_eq!(
            Scenario::from_toml_str(text).unwrap(),
            Scenario::evasive_lane_change()
        );
    }

    /// The list is serde's: the error for an unknown key names every field of `Scenario`.
    #[test]
    fn scenario_sections_are_the_fields_of_scenario() {
        let e = toml::from_str::<Scenario>("[no_such_section]").unwrap_err();
        let msg = e.message().to_string();
        let expected = msg
            .split_once("expected one of ")
            .map(|(_, list)| list)
            .unwrap_or_else(|| panic!("{msg}"));
        let fields: Vec<&str> = expected
            .split(", ")
            .map(|f| f.trim().trim_matches('`'))
            .collect();
        assert_eq!(fields, SCENARIO_SECTIONS, "{msg}");
    }

    #[test]
    fn paper_file_equals_builtin() {
        let text = include_str!("../../../scenarios/paper_trajectory_optimization.toml");
        assert_eq!(
            Scenario::from_toml_str(text).unwrap(),
            Scenario::paper_trajectory_optimization()
        );
    }

    fn curve_file() -> String {
        include_str!("../../../scenarios/curve_lane_change_r300.toml").to_owned()
    }

    #[test]
    fn road_geometry_errors_name_the_field() {
        let bad = curve_file().replace(
            "{ arc = 900.0, curvature = 0.0033333333333333335 }",
            "{ arc = 900.0, curvature = nan }",
        );
        let e = Scenario::from_toml_str(&bad).unwrap_err();
        assert!(e.to_string().contains("road.segments[2].curvature"), "{e}");
        let bad = curve_file().replace("{ line = 30.0 }", "{ line = 0.0 }");
        let e = Scenario::from_toml_str(&bad).unwrap_err();
        assert!(e.to_string().contains("road.segments[0].line"), "{e}");
        let bad = curve_file().replace("{ line = 30.0 }", "{ line = 30.0, arc = 1.0 }");
        let e = Scenario::from_toml_str(&bad).unwrap_err();
        assert!(e.to_string().contains("road.segments[0]"), "{e}");
        let bad = curve_file().replace(
            "s = 165.0",
            "trajectory = [[0.0, 1.0, 2.0, 0.0, 1.0]]\ns = 165.0",
        );
        let s = Scenario::from_toml_str(&bad).unwrap();
        match s.plan().unwrap() {
            Err(crate::planner::PlanError::Settings(e)) => assert_eq!(e.field, "actors[0].s"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn curved_scenario_round_trips_through_toml() {
        let s = Scenario::from_toml_str(&curve_file()).unwrap();
        let text = toml::to_string(&s).unwrap();
        assert_eq!(Scenario::from_toml_str(&text).unwrap(), s);
        // The host starts at the world pose of its road-frame state.
        let x0 = s.closed_loop_settings().simulation.initial_state.unwrap();
        let line = s.road.as_ref().unwrap().reference_line();
        let (x, y, th) = line.pose_to_world(100.0, 1.75, 0.0);
        assert_eq!((x0[0], x0[1], x0[2]), (x, y, th));
    }

    #[test]
    fn paper_scenario_round_trips_through_toml() {
        let s = Scenario::paper_trajectory_optimization();
        let text = toml::to_string(&s).unwrap();
        let back = Scenario::from_toml_str(&text).unwrap();
        assert_eq!(s, back);
    }
}
