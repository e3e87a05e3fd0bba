//! CommonRoad scenarios in (format 2020a), CommonRoad solutions out.
//!
//! [`parse`] reads a CommonRoad scenario XML text into a [`Document`]: the lanelets with
//! their bounds and neighbours, the static and dynamic obstacles, the (first) planning
//! problem and `timeStepSize`. [`Document::to_scenario`] maps it onto a [`Scenario`] for a
//! CommonRoad vehicle ([`CrVehicle`]), so that everything downstream (planner, closed loop,
//! metrics) runs unchanged, and returns the warnings about what it did not take over.
//! [`solution_xml`] writes the executed trajectory as a CommonRoad solution. docs/commonroad.md
//! describes the mapping, what is refused and the solution format.
//!
//! # The road
//!
//! The host's lanelet is the one whose polygon contains the planning problem's initial
//! position. From it, `adjacentRight` neighbours of the same driving direction lead to the
//! rightmost lane; that lane's chain of predecessors and successors (one each, no branching)
//! is lane 0, and the `adjacentLeft` neighbours of the same direction of each lanelet of the
//! chain are lanes 1, 2, ... The reference line is the right bound of lane 0, its polylines
//! joined; the lane width `w` is the mean distance between the bounds. Refused with an error:
//! branching, lane chains that do not line up (the left neighbour's successor is not the
//! successor's left neighbour), a lane count that changes along the road, lanes whose width
//! differs from `w` by more than [`LANE_WIDTH_TOL`], a goal on a lane of the opposite
//! direction.
//!
//! A map that is not one such chain (branching, lanes of other widths, lane-count changes,
//! stop lines or intersections on it) maps onto the route's corridor instead
//! ([`Document::route_road`]): the [`crate::lanelet_graph`] of all lanelets, a
//! [`crate::route`] from the host's lanelet to the goal, and one lane, as wide as the
//! narrowest route lanelet, around the route's smoothed centreline.
//!
//! # Positions
//!
//! CommonRoad positions are world coordinates (m) of the shape's centre; a vehicle's state
//! is at its centre of gravity (CoG). mptrack's host state is at the rear axle, `l_r`
//! ([`CrVehicle::b`]) behind the CoG along the heading `psi`:
//!
//! ```text
//! (x_rear, y_rear) = (x_cog, y_cog) - l_r (cos psi, sin psi)
//! ```
//!
//! and the solution shifts the executed trajectory back by `+ l_r (cos psi, sin psi)`.
//!
//! # Obstacles
//!
//! Each obstacle becomes one [`Actor`] per rectangle *piece* of its shape, so that every
//! shape keeps its geometry for the clearance: a rectangle (its `center` and
//! `orientation` in the obstacle's frame) is one piece; a circle its bounding square; a
//! four-point polygon that is a rectangle (within [`RECTANGLE_TOL`]) that rectangle, any
//! other polygon one strip of width [`POLYGON_EDGE_WIDTH`] per edge; a `shapeGroup` its
//! shapes. A piece longer or wider than [`crate::road::MAX_SIZE`] is cut into equal pieces
//! under it. A piece at offset `(u, v)` and turn `o` of an obstacle at `(x, y, psi)` is at
//!
//! ```text
//! (x, y) + R(psi) (u, v),   heading psi + o
//! ```
//!
//! A dynamic obstacle's pieces follow its states as world trajectories; past the last state
//! they drive on at its speed `v` along its heading, `(x, y) + v tau (cos psi, sin psi)`
//! ([`AfterTrajectory::Drive`]), or hold ([`AfterTrajectory::Hold`]). A set-based
//! prediction is one actor through the boxes of its occupancies ([`Obstacle::occupancies`]).
//! An obstacle that overlaps the host's footprint at the start is an error, or dropped
//! ([`MapOptions::drop_overlapping`]).
//!
//! # The goal
//!
//! [`Document::goal_verdict`] checks the solution states against the goal states as
//! CommonRoad's solution checker does (one state meeting every part of one goal state) and
//! gives each part's verdict ([`GoalVerdict`]).
//!
//! # Errors
//!
//! Every error names the element and its line in the file ([`CommonRoadError`]); nothing
//! panics on any input. The sizes are capped by the `MAX_*` constants.

use std::collections::{HashMap, HashSet};
use std::fmt;

use roxmltree::Node;

use crate::lanelet_graph::{LaneletGraph, LaneletSpec, polygon_contains};
use crate::road::{Actor, Footprint, HostParams, ReferenceLine, RoadParams};
use crate::route::{Route, RouteGoal, RouteSettings, SmoothSettings, host_lanelet, route, smooth};
use crate::scenario::Scenario;
use crate::sim::LogRow;
use mptrack::model::idx;

/// Largest scenario text accepted (bytes): 64 MiB, a few hundred km of lanelets.
pub const MAX_XML_BYTES: usize = 64 << 20;

/// Most lanelets of a file.
pub const MAX_LANELETS: usize = 10_000;

/// Most points of one lanelet bound.
pub const MAX_BOUND_POINTS: usize = 100_000;

/// Most obstacles (static and dynamic) of a file: the planner's cap on actors.
pub const MAX_OBSTACLES: usize = crate::road::MAX_ACTORS;

/// Most states of one obstacle trajectory (an hour at 0.1 s, over twice
/// [`crate::sim::MAX_DURATION`] at the usual step).
pub const MAX_TRAJECTORY_STATES: usize = 100_000;

/// Most shapes of one obstacle's `<shape>` (the parts of a `<shapeGroup>`) or of one
/// occupancy of a set-based prediction.
pub const MAX_SHAPES: usize = 64;

/// Most vertices of one `<polygon>`.
pub const MAX_POLYGON_POINTS: usize = 1_000;

/// Largest length, width or radius of one shape, and largest extent of a polygon (m): 1 km.
/// The actors mptrack makes of a shape are at most [`crate::road::MAX_SIZE`] (100 m) long
/// and wide; a longer shape (a 160 m road boundary) is cut into pieces of equal size.
pub const MAX_SHAPE_SIZE: f64 = 1_000.0;

/// Width of the strip that stands for each edge of a polygon that is not a rectangle (m):
/// the clearance to the polygon is taken as the clearance to these strips, half this
/// width (5 cm) less than the clearance to its edges.
pub const POLYGON_EDGE_WIDTH: f64 = 0.1;

/// Largest deviation of a four-point polygon from a rectangle for it to be read as one
/// (m): `|e0 + e2|`, `|e1 + e3|` (opposite edges) and `|e0 . e1| / |e1|` (the right angle).
pub const RECTANGLE_TOL: f64 = 1e-3;

/// Largest `|x|`, `|y|` of a position (m), [`crate::road::MAX_POSITION`].
pub const MAX_COORDINATE: f64 = crate::road::MAX_POSITION;

/// Largest deviation of a lanelet's width from the road's lane width (m): mptrack's road has
/// one lane width, so a lane 0.25 m narrower or wider than the mean would move its bounds
/// by up to that much, a quarter of the planner's default clearance budget per side.
pub const LANE_WIDTH_TOL: f64 = 0.25;

/// Largest gap between the end of a lanelet's bound and the start of its successor's (m):
/// CommonRoad maps share the vertex exactly, up to the files' 4 decimals.
pub const JOIN_TOL: f64 = 0.01;

/// Largest `|time step|` accepted: a billion steps (over three years at 0.1 s), so that
/// differences and sums of time steps never overflow.
pub const MAX_TIME_STEP_INDEX: i64 = 1_000_000_000;

/// Smallest `timeStepSize` accepted (s).
pub const MIN_TIME_STEP: f64 = 1e-3;

/// Largest `timeStepSize` accepted (s).
pub const MAX_TIME_STEP: f64 = 10.0;

/// A CommonRoad scenario that could not be read: the element, its line, what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommonRoadError {
    /// Line in the file (1-based), as an editor shows it; 0 when the error is about the
    /// whole file.
    pub line: u32,
    /// The element (tag name), for example `lanelet`; empty when about the whole file.
    pub element: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for CommonRoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.element.is_empty() {
            write!(f, "CommonRoad: {}", self.message)
        } else {
            write!(
                f,
                "CommonRoad: line {}, <{}>: {}",
                self.line, self.element, self.message
            )
        }
    }
}

impl std::error::Error for CommonRoadError {}

impl From<CommonRoadError> for crate::ParseError {
    /// The same error as the library's structured parse error: format `xml`, the line and
    /// the element as the field.
    fn from(e: CommonRoadError) -> Self {
        let mut p = crate::ParseError::new("xml", e.to_string());
        if e.line > 0 {
            p.line = Some(e.line as usize);
        }
        if !e.element.is_empty() {
            p.field = Some(e.element);
        }
        p
    }
}

type Result<T> = std::result::Result<T, CommonRoadError>;

fn whole_file(message: impl Into<String>) -> CommonRoadError {
    CommonRoadError {
        line: 0,
        element: String::new(),
        message: message.into(),
    }
}

/// Where an element is in the file: its tag and line.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Origin {
    /// Tag name.
    pub element: String,
    /// Line (1-based).
    pub line: u32,
}

impl Origin {
    fn of(n: Node) -> Self {
        Self {
            element: n.tag_name().name().to_string(),
            line: n.document().text_pos_at(n.range().start).row,
        }
    }

    /// An error about this element.
    pub fn error(&self, message: impl Into<String>) -> CommonRoadError {
        CommonRoadError {
            line: self.line,
            element: self.element.clone(),
            message: message.into(),
        }
    }
}

fn error(n: Node, message: impl Into<String>) -> CommonRoadError {
    Origin::of(n).error(message)
}

// ---------------------------------------------------------------------------------------
// The document model
// ---------------------------------------------------------------------------------------

/// A point (m), world coordinates.
pub type Point = [f64; 2];

pub use crate::lanelet_graph::DrivingDir;

/// A `<lanelet>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lanelet {
    /// `id`.
    pub id: i64,
    /// `<leftBound>` points (m).
    pub left: Vec<Point>,
    /// `<rightBound>` points (m).
    pub right: Vec<Point>,
    /// `<predecessor ref>`s.
    pub predecessors: Vec<i64>,
    /// `<successor ref>`s.
    pub successors: Vec<i64>,
    /// `<adjacentLeft ref drivingDir>`.
    pub adjacent_left: Option<(i64, DrivingDir)>,
    /// `<adjacentRight ref drivingDir>`.
    pub adjacent_right: Option<(i64, DrivingDir)>,
    /// Whether it has a `<stopLine>`.
    pub stop_line: bool,
    /// `<trafficSignRef ref>`s.
    pub traffic_signs: Vec<i64>,
    /// `<trafficLightRef ref>`s.
    pub traffic_lights: Vec<i64>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// A state of an obstacle or the initial state of a planning problem: exact values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrState {
    /// Time step (integer, in units of `timeStepSize`).
    pub time_step: i64,
    /// Position of the centre (CoG for a vehicle) (m).
    pub position: Point,
    /// Orientation (rad).
    pub orientation: f64,
    /// Speed (m/s); 0 when the file gives none (a static obstacle).
    pub velocity: f64,
}

/// One shape of CommonRoad's `<shape>`: a rectangle, a circle or a polygon (a
/// `<shapeGroup>` is a list of them). Coordinates are in the obstacle's frame (origin at its
/// state's position, `x` along its orientation), for an occupancy of a set-based prediction
/// in the world frame (m, rad).
#[derive(Debug, Clone, PartialEq)]
pub enum CrShape {
    /// `<rectangle>`: `length` along `orientation`, `width` across it, around `center`.
    Rectangle {
        /// Length (m).
        length: f64,
        /// Width (m).
        width: f64,
        /// `<center>` (m); the origin when absent.
        center: Point,
        /// `<orientation>` (rad); 0 when absent.
        orientation: f64,
    },
    /// `<circle>` of `radius` around `center`.
    Circle {
        /// Radius (m).
        radius: f64,
        /// `<center>` (m); the origin when absent.
        center: Point,
    },
    /// `<polygon>`: its vertices (m), the closing repeat of the first one dropped.
    Polygon(Vec<Point>),
}

/// One `<occupancy>` of a set-based prediction (`<occupancySet>`): the shapes the obstacle
/// occupies over a time interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Occupancy {
    /// `<time>` interval `[start, end]` (time steps; `start == end` for an exact time).
    pub time: (i64, i64),
    /// The occupied shapes, world coordinates.
    pub shapes: Vec<CrShape>,
}

/// A `<staticObstacle>` or `<dynamicObstacle>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// `id`.
    pub id: i64,
    /// `<type>`, for example `car` or `parkedVehicle`.
    pub kind: String,
    /// Whether it is a dynamic obstacle.
    pub dynamic: bool,
    /// Length of the shapes' bounding box along the obstacle's orientation (m): a single
    /// rectangle's `length`, a circle's diameter.
    pub length: f64,
    /// Width of the shapes' bounding box across the orientation (m).
    pub width: f64,
    /// `<shape>`: its shapes, in the obstacle's frame.
    pub shapes: Vec<CrShape>,
    /// `<initialState>`.
    pub initial: CrState,
    /// `<trajectory>` states, in increasing time (empty for a static obstacle).
    pub trajectory: Vec<CrState>,
    /// `<occupancySet>`: a set-based prediction, in increasing time (empty without one).
    pub occupancies: Vec<Occupancy>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// What an obstacle does after the last state of its trajectory (or set-based prediction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AfterTrajectory {
    /// It drives on at its last speed along its last heading (default): a trajectory that
    /// ends with the scenario is not a wall.
    #[default]
    Drive,
    /// It holds its last pose: it stops dead there (what the reader did before `Drive`).
    Hold,
}

impl AfterTrajectory {
    /// The name of the choice: `drive` or `hold`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Drive => "drive",
            Self::Hold => "hold",
        }
    }
}

/// Options of the mapping of a CommonRoad document onto a scenario
/// ([`Document::to_scenario_with`]); the default is what [`Document::to_scenario`] does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MapOptions {
    /// What obstacles do past their last state. Default [`AfterTrajectory::Drive`].
    pub after_trajectory: AfterTrajectory,
    /// Drop the obstacles that overlap the host at the start (with a warning each) instead
    /// of refusing the scenario. Default `false`.
    pub drop_overlapping: bool,
}

/// The position part of a goal state.
#[derive(Debug, Clone, PartialEq)]
pub enum GoalPosition {
    /// No position: any place.
    Anywhere,
    /// `<lanelet ref>`s.
    Lanelets(Vec<i64>),
    /// A shape, by its centre (m): a rectangle's or circle's centre, a polygon's vertex mean.
    Shape(Point),
}

/// A `<goalState>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// `<time>` interval `[start, end]` (time steps).
    pub time: (i64, i64),
    /// `<velocity>` interval (m/s), if given.
    pub velocity: Option<(f64, f64)>,
    /// `<orientation>` interval (rad), if given.
    pub orientation: Option<(f64, f64)>,
    /// `<position>`.
    pub position: GoalPosition,
    /// The shape of a [`GoalPosition::Shape`] (world coordinates), empty otherwise.
    pub shapes: Vec<CrShape>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// A `<planningProblem>`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanningProblem {
    /// `id`.
    pub id: i64,
    /// `<initialState>`.
    pub initial: CrState,
    /// `<goalState>`s (one of them must be reached).
    pub goals: Vec<Goal>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// A `<trafficSign>`: its id, its `<trafficSignID>`s and `<additionalValue>`s.
#[derive(Debug, Clone, PartialEq)]
pub struct TrafficSign {
    /// `id`.
    pub id: i64,
    /// `(trafficSignID, additional values)` of each `<trafficSignElement>`.
    pub elements: Vec<(String, Vec<String>)>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// A CommonRoad scenario file as read.
#[derive(Debug, Clone, PartialEq)]
pub struct Document {
    /// `benchmarkID` (2020a; `-1` when the file has none).
    pub benchmark_id: String,
    /// `commonRoadVersion`.
    pub version: String,
    /// `timeStepSize` (s).
    pub dt: f64,
    /// The lanelets.
    pub lanelets: Vec<Lanelet>,
    /// The traffic signs.
    pub traffic_signs: Vec<TrafficSign>,
    /// Ids of the traffic lights.
    pub traffic_lights: Vec<(i64, Origin)>,
    /// Ids of the intersections and the lanelets they name.
    pub intersections: Vec<(i64, Vec<i64>, Origin)>,
    /// Static and dynamic obstacles, in file order.
    pub obstacles: Vec<Obstacle>,
    /// The planning problem (the first one of the file).
    pub planning_problem: PlanningProblem,
    /// Warnings of the reading (elements ignored).
    pub warnings: Vec<String>,
}

// ---------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------

fn children<'a, 'i>(n: Node<'a, 'i>, name: &'a str) -> impl Iterator<Item = Node<'a, 'i>> + 'a {
    n.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == name)
}

fn child<'a, 'i>(n: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    n.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn req_child<'a, 'i>(n: Node<'a, 'i>, name: &str) -> Result<Node<'a, 'i>> {
    child(n, name).ok_or_else(|| error(n, format!("missing <{name}>")))
}

fn attr<'a>(n: Node<'a, '_>, name: &str) -> Result<&'a str> {
    n.attribute(name)
        .ok_or_else(|| error(n, format!("missing attribute `{name}`")))
}

fn attr_i64(n: Node, name: &str) -> Result<i64> {
    let v = attr(n, name)?;
    v.trim()
        .parse()
        .map_err(|_| error(n, format!("attribute `{name}` = `{v}` is not an integer")))
}

fn text<'a>(n: Node<'a, '_>) -> &'a str {
    n.text().map(str::trim).unwrap_or("")
}

fn number(n: Node) -> Result<f64> {
    let t = text(n);
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(error(n, format!("`{t}` is not a finite number"))),
    }
}

fn integer(n: Node) -> Result<i64> {
    let t = text(n);
    match t.parse::<i64>() {
        Ok(v) if (-MAX_TIME_STEP_INDEX..=MAX_TIME_STEP_INDEX).contains(&v) => Ok(v),
        Ok(v) => Err(error(
            n,
            format!("time step {v} is beyond the largest accepted, {MAX_TIME_STEP_INDEX}"),
        )),
        Err(_) => Err(error(n, format!("`{t}` is not an integer"))),
    }
}

fn coordinate(n: Node) -> Result<f64> {
    let v = number(n)?;
    if v.abs() > MAX_COORDINATE {
        return Err(error(
            n,
            format!("{v} m is beyond the largest coordinate, {MAX_COORDINATE} m"),
        ));
    }
    Ok(v)
}

fn point(n: Node) -> Result<Point> {
    Ok([
        coordinate(req_child(n, "x")?)?,
        coordinate(req_child(n, "y")?)?,
    ])
}

/// `<exact>v</exact>` of a state field; an interval is refused (mptrack needs exact values).
fn exact<'a, 'i>(n: Node<'a, 'i>) -> Result<Node<'a, 'i>> {
    match child(n, "exact") {
        Some(e) => Ok(e),
        None if child(n, "intervalStart").is_some() => Err(error(
            n,
            "an interval where an exact value is needed (uncertain states are not supported)",
        )),
        None => Err(error(n, "missing <exact>")),
    }
}

/// `<intervalStart>`, `<intervalEnd>` (or `<exact>`, an interval of one value).
fn interval(n: Node, f: fn(Node) -> Result<f64>) -> Result<(f64, f64)> {
    if let Some(e) = child(n, "exact") {
        let v = f(e)?;
        return Ok((v, v));
    }
    let lo = f(req_child(n, "intervalStart")?)?;
    let hi = f(req_child(n, "intervalEnd")?)?;
    if hi < lo {
        return Err(error(
            n,
            format!("the interval ends ({hi}) before it starts ({lo})"),
        ));
    }
    Ok((lo, hi))
}

fn bound(n: Node) -> Result<Vec<Point>> {
    let mut pts = Vec::new();
    for p in children(n, "point") {
        if pts.len() == MAX_BOUND_POINTS {
            return Err(error(n, format!("more than {MAX_BOUND_POINTS} points")));
        }
        pts.push(point(p)?);
    }
    if pts.len() < 2 {
        return Err(error(
            n,
            format!("needs at least 2 points, has {}", pts.len()),
        ));
    }
    Ok(pts)
}

fn reference(n: Node) -> Result<i64> {
    attr_i64(n, "ref")
}

fn adjacent(n: Node) -> Result<(i64, DrivingDir)> {
    let dir = match attr(n, "drivingDir")? {
        "same" => DrivingDir::Same,
        "opposite" => DrivingDir::Opposite,
        other => {
            return Err(error(
                n,
                format!("drivingDir `{other}` is neither `same` nor `opposite`"),
            ));
        }
    };
    Ok((reference(n)?, dir))
}

fn lanelet(n: Node, warnings: &mut Vec<String>) -> Result<Lanelet> {
    let id = attr_i64(n, "id")?;
    let left = bound(req_child(n, "leftBound")?)?;
    let right = bound(req_child(n, "rightBound")?)?;
    let refs = |name| children(n, name).map(reference).collect::<Result<Vec<_>>>();
    let one = |name| child(n, name).map(adjacent).transpose();
    let l = Lanelet {
        id,
        left,
        right,
        predecessors: refs("predecessor")?,
        successors: refs("successor")?,
        adjacent_left: one("adjacentLeft")?,
        adjacent_right: one("adjacentRight")?,
        stop_line: child(n, "stopLine").is_some(),
        traffic_signs: refs("trafficSignRef")?,
        traffic_lights: refs("trafficLightRef")?,
        origin: Origin::of(n),
    };
    for c in n.children().filter(|c| c.is_element()) {
        let name = c.tag_name().name();
        if !matches!(
            name,
            "leftBound"
                | "rightBound"
                | "predecessor"
                | "successor"
                | "adjacentLeft"
                | "adjacentRight"
                | "stopLine"
                | "laneletType"
                | "userOneWay"
                | "userBidirectional"
                | "trafficSignRef"
                | "trafficLightRef"
        ) {
            warnings.push(format!(
                "line {}: <{name}> of lanelet {id} is not read",
                Origin::of(c).line
            ));
        }
    }
    Ok(l)
}

/// An exact state: `<time>`, `<position><point>`, `<orientation>`, `<velocity>` (optional
/// for a static obstacle: 0).
fn state(n: Node, need_velocity: bool) -> Result<CrState> {
    let time_step = integer(exact(req_child(n, "time")?)?)?;
    let pos = req_child(n, "position")?;
    let position = match child(pos, "point") {
        Some(p) => point(p)?,
        None => {
            return Err(error(
                pos,
                "a position that is not a <point> (an uncertain position) is not supported",
            ));
        }
    };
    let orientation = number(exact(req_child(n, "orientation")?)?)?;
    let velocity = match child(n, "velocity") {
        Some(v) => number(exact(v)?)?,
        None if need_velocity => return Err(error(n, "missing <velocity>")),
        None => 0.0,
    };
    Ok(CrState {
        time_step,
        position,
        orientation,
        velocity,
    })
}

/// A length, width or radius: in `(0, MAX_SHAPE_SIZE]` m.
fn shape_size(c: Node) -> Result<f64> {
    let v = number(c)?;
    if v > 0.0 && v <= MAX_SHAPE_SIZE {
        Ok(v)
    } else {
        Err(error(
            c,
            format!("must be in (0, {MAX_SHAPE_SIZE}] m, got {v}"),
        ))
    }
}

/// The shapes of a `<shape>` element (or of an occupancy's): its rectangles, circles and
/// polygons, a `<shapeGroup>`'s parts each on its own.
fn shapes(s: Node, owner: &str) -> Result<Vec<CrShape>> {
    let mut out = Vec::new();
    let mut parts: Vec<Node> = Vec::new();
    for c in s.children().filter(|c| c.is_element()) {
        if c.tag_name().name() == "shapeGroup" {
            parts.extend(c.children().filter(|g| g.is_element()));
        } else {
            parts.push(c);
        }
    }
    for part in parts {
        if out.len() == MAX_SHAPES {
            return Err(error(s, format!("{owner}: more than {MAX_SHAPES} shapes")));
        }
        let center = match child(part, "center") {
            Some(c) => point(c)?,
            None => [0.0, 0.0],
        };
        out.push(match part.tag_name().name() {
            "rectangle" => CrShape::Rectangle {
                length: shape_size(req_child(part, "length")?)?,
                width: shape_size(req_child(part, "width")?)?,
                center,
                orientation: child(part, "orientation")
                    .map(number)
                    .transpose()?
                    .unwrap_or(0.0),
            },
            "circle" => CrShape::Circle {
                radius: shape_size(req_child(part, "radius")?)?,
                center,
            },
            "polygon" => {
                let mut pts = Vec::new();
                for p in children(part, "point") {
                    if pts.len() == MAX_POLYGON_POINTS + 1 {
                        return Err(error(
                            part,
                            format!("{owner}: a polygon of more than {MAX_POLYGON_POINTS} points"),
                        ));
                    }
                    pts.push(point(p)?);
                }
                if pts.len() > 1 && pts[0] == pts[pts.len() - 1] {
                    pts.pop();
                }
                if pts.len() < 3 {
                    return Err(error(
                        part,
                        format!("{owner}: a polygon needs at least 3 distinct points"),
                    ));
                }
                let extent = |c: usize| {
                    let (lo, hi) = pts
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                            (lo.min(p[c]), hi.max(p[c]))
                        });
                    hi - lo
                };
                if extent(0).max(extent(1)) > MAX_SHAPE_SIZE {
                    return Err(error(
                        part,
                        format!(
                            "{owner}: a polygon {:.1} m across, more than {MAX_SHAPE_SIZE} m",
                            extent(0).max(extent(1))
                        ),
                    ));
                }
                CrShape::Polygon(pts)
            }
            other => {
                return Err(error(
                    part,
                    format!(
                        "{owner}: a <{other}> shape is not a CommonRoad shape (rectangle, \
                         circle, polygon, shapeGroup)"
                    ),
                ));
            }
        });
    }
    if out.is_empty() {
        return Err(error(s, format!("{owner}: an empty shape")));
    }
    Ok(out)
}

/// The vertices of a shape (a circle's bounding square's), in its own coordinates (m).
fn shape_vertices(sh: &CrShape) -> Vec<Point> {
    let rect = |c: Point, o: f64, l: f64, w: f64| {
        let (so, co) = o.sin_cos();
        [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .iter()
            .map(|(a, b)| {
                let (u, v) = (0.5 * l * a, 0.5 * w * b);
                [c[0] + u * co - v * so, c[1] + u * so + v * co]
            })
            .collect()
    };
    match sh {
        CrShape::Rectangle {
            length,
            width,
            center,
            orientation,
        } => rect(*center, *orientation, *length, *width),
        CrShape::Circle { radius, center } => rect(*center, 0.0, 2.0 * radius, 2.0 * radius),
        CrShape::Polygon(p) => p.clone(),
    }
}

/// The axis-aligned bounding box `(center, length, width)` of shapes, rotated by
/// `-orientation` first: the box along `orientation` (m).
fn bounding_box(shapes: &[CrShape], orientation: f64) -> (Point, f64, f64) {
    let (so, co) = orientation.sin_cos();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in shapes.iter().flat_map(shape_vertices) {
        let q = [p[0] * co + p[1] * so, -p[0] * so + p[1] * co];
        for c in 0..2 {
            lo[c] = lo[c].min(q[c]);
            hi[c] = hi[c].max(q[c]);
        }
    }
    let m = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    (
        [m[0] * co - m[1] * so, m[0] * so + m[1] * co],
        hi[0] - lo[0],
        hi[1] - lo[1],
    )
}

fn obstacle(n: Node, dynamic: bool, warnings: &mut Vec<String>) -> Result<Obstacle> {
    let id = attr_i64(n, "id")?;
    let kind = text(req_child(n, "type")?).to_string();
    let shape_node = req_child(n, "shape")?;
    let shapes = shapes(shape_node, &format!("obstacle {id}"))?;
    for sh in &shapes {
        if let CrShape::Circle { radius, .. } = sh {
            warnings.push(format!(
                "line {}: obstacle {id}: the circle of radius {radius} m is taken as its bounding \
                 square ({} m; the clearance is up to {:.3} m smaller at its diagonals)",
                Origin::of(shape_node).line,
                2.0 * radius,
                (std::f64::consts::SQRT_2 - 1.0) * radius
            ));
        }
    }
    let (_, length, width) = bounding_box(&shapes, 0.0);
    let initial = state(req_child(n, "initialState")?, dynamic)?;
    let mut occupancies = Vec::new();
    let mut trajectory = Vec::new();
    if dynamic {
        if let Some(t) = child(n, "trajectory") {
            for s in children(t, "state") {
                if trajectory.len() == MAX_TRAJECTORY_STATES {
                    return Err(error(
                        t,
                        format!("more than {MAX_TRAJECTORY_STATES} states"),
                    ));
                }
                let st = state(s, true)?;
                if trajectory.is_empty() && st.time_step == initial.time_step {
                    // A first state at the initial time step: commonroad-io reads such files
                    // and answers the initial state at that step (`state_at_time`), so the
                    // repeat is shadowed. Dropped, with a warning if it differs.
                    if st.position != initial.position
                        || st.orientation != initial.orientation
                        || st.velocity != initial.velocity
                    {
                        warnings.push(format!(
                            "line {}: obstacle {id}: the trajectory's first state repeats the \
                             initial time step {} with another pose or speed; the initial state \
                             is used at that step, as commonroad-io does",
                            Origin::of(s).line,
                            st.time_step
                        ));
                    }
                    continue;
                }
                let last = trajectory
                    .last()
                    .map_or(initial.time_step, |p: &CrState| p.time_step);
                if st.time_step <= last {
                    return Err(error(
                        s,
                        format!(
                            "time step {} does not follow the previous one ({last})",
                            st.time_step
                        ),
                    ));
                }
                trajectory.push(st);
            }
        } else if let Some(o) = child(n, "occupancySet") {
            occupancies = occupancy_set(o, id, initial.time_step)?;
        } else {
            warnings.push(format!(
                "line {}: dynamic obstacle {id} has no trajectory: it is taken to drive on at its initial speed and heading",
                Origin::of(n).line
            ));
        }
    }
    for c in n.children().filter(|c| c.is_element()) {
        let name = c.tag_name().name();
        if !matches!(
            name,
            "type" | "shape" | "initialState" | "trajectory" | "occupancySet"
        ) {
            warnings.push(format!(
                "line {}: <{name}> of obstacle {id} is not read",
                Origin::of(c).line
            ));
        }
    }
    Ok(Obstacle {
        id,
        kind,
        dynamic,
        length,
        width,
        shapes,
        initial,
        trajectory,
        occupancies,
        origin: Origin::of(n),
    })
}

/// The occupancies of an `<occupancySet>`, in time order, each after the initial time
/// step `k_init` and after the one before it (intervals may share their ends).
fn occupancy_set(o: Node, id: i64, k_init: i64) -> Result<Vec<Occupancy>> {
    let mut out: Vec<Occupancy> = Vec::new();
    for oc in children(o, "occupancy") {
        if out.len() == MAX_TRAJECTORY_STATES {
            return Err(error(
                o,
                format!("obstacle {id}: more than {MAX_TRAJECTORY_STATES} occupancies"),
            ));
        }
        let t = req_child(oc, "time")?;
        let (lo, hi) = interval(t, |c| integer(c).map(|v| v as f64))?;
        let time = (lo as i64, hi as i64);
        let last = out.last().map_or(k_init, |p| p.time.1);
        if time.0 < last {
            return Err(error(
                oc,
                format!(
                    "obstacle {id}: an occupancy at time steps [{}, {}] does not follow the \
                     previous one (ending at {last})",
                    time.0, time.1
                ),
            ));
        }
        out.push(Occupancy {
            time,
            shapes: shapes(req_child(oc, "shape")?, &format!("obstacle {id}"))?,
        });
    }
    if out.is_empty() {
        return Err(error(o, format!("obstacle {id}: an empty occupancySet")));
    }
    Ok(out)
}

fn shape_centre(n: Node) -> Result<Point> {
    match n.tag_name().name() {
        "rectangle" | "circle" => point(req_child(n, "center")?),
        "polygon" => {
            let pts = children(n, "point")
                .map(point)
                .collect::<Result<Vec<_>>>()?;
            if pts.len() < 3 {
                return Err(error(n, "a polygon needs at least 3 points"));
            }
            let k = pts.len() as f64;
            Ok([
                pts.iter().map(|p| p[0]).sum::<f64>() / k,
                pts.iter().map(|p| p[1]).sum::<f64>() / k,
            ])
        }
        other => Err(error(
            n,
            format!("a goal position <{other}> is not supported"),
        )),
    }
}

fn goal(n: Node) -> Result<Goal> {
    let t = req_child(n, "time")?;
    let (lo, hi) = interval(t, |c| integer(c).map(|v| v as f64))?;
    let velocity = child(n, "velocity")
        .map(|v| interval(v, number))
        .transpose()?;
    let position = match child(n, "position") {
        None => GoalPosition::Anywhere,
        Some(p) => {
            let lanelets = children(p, "lanelet")
                .map(reference)
                .collect::<Result<Vec<_>>>()?;
            if !lanelets.is_empty() {
                GoalPosition::Lanelets(lanelets)
            } else {
                let shapes: Vec<Node> = p.children().filter(|c| c.is_element()).collect();
                match shapes[..] {
                    [] => return Err(error(p, "an empty goal position")),
                    [s] => GoalPosition::Shape(shape_centre(s)?),
                    _ => {
                        return Err(error(
                            p,
                            "a goal position of several shapes is not supported",
                        ));
                    }
                }
            }
        }
    };
    let orientation = child(n, "orientation")
        .map(|v| interval(v, number))
        .transpose()?;
    let shapes = match (&position, child(n, "position")) {
        (GoalPosition::Shape(_), Some(p)) => shapes(p, "the goal's position")?,
        _ => Vec::new(),
    };
    Ok(Goal {
        time: (lo as i64, hi as i64),
        velocity,
        orientation,
        position,
        shapes,
        origin: Origin::of(n),
    })
}

fn planning_problem(n: Node) -> Result<PlanningProblem> {
    let id = attr_i64(n, "id")?;
    let initial = state(req_child(n, "initialState")?, true)?;
    let goals = children(n, "goalState")
        .map(goal)
        .collect::<Result<Vec<_>>>()?;
    if goals.is_empty() {
        return Err(error(
            n,
            format!(
                "missing <goalState>: planning problem {id} has no goal, so no solution can \
                 reach it (CommonRoad's solution checker needs a state in one of its goal states)"
            ),
        ));
    }
    Ok(PlanningProblem {
        id,
        initial,
        goals,
        origin: Origin::of(n),
    })
}

fn traffic_sign(n: Node) -> Result<TrafficSign> {
    let id = attr_i64(n, "id")?;
    let elements = children(n, "trafficSignElement")
        .map(|e| {
            Ok((
                text(req_child(e, "trafficSignID")?).to_string(),
                children(e, "additionalValue")
                    .map(|v| text(v).to_string())
                    .collect(),
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(TrafficSign {
        id,
        elements,
        origin: Origin::of(n),
    })
}

/// Reads a CommonRoad scenario (format 2020a) from XML text.
pub fn parse(text: &str) -> Result<Document> {
    if text.len() > MAX_XML_BYTES {
        return Err(whole_file(format!(
            "the file has {} bytes, more than the {MAX_XML_BYTES} accepted",
            text.len()
        )));
    }
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let p = e.pos();
        CommonRoadError {
            line: p.row,
            element: "xml".into(),
            message: format!("not well-formed XML: {e}"),
        }
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "commonRoad" {
        return Err(error(
            root,
            "the root element is not <commonRoad>: not a CommonRoad scenario",
        ));
    }
    let version = attr(root, "commonRoadVersion")?.to_string();
    if version != "2020a" {
        return Err(error(
            root,
            format!("commonRoadVersion `{version}`: only format 2020a is read"),
        ));
    }
    let dt = match attr(root, "timeStepSize")?.trim().parse::<f64>() {
        Ok(v) if (MIN_TIME_STEP..=MAX_TIME_STEP).contains(&v) => v,
        _ => {
            return Err(error(
                root,
                format!(
                    "timeStepSize `{}` is not a number in [{MIN_TIME_STEP}, {MAX_TIME_STEP}] s",
                    attr(root, "timeStepSize")?
                ),
            ));
        }
    };
    let benchmark_id = root
        .attribute("benchmarkID")
        .unwrap_or("-1")
        .trim()
        .to_string();
    let mut warnings = Vec::new();
    let mut lanelets = Vec::new();
    let mut traffic_signs = Vec::new();
    let mut traffic_lights = Vec::new();
    let mut intersections = Vec::new();
    let mut obstacles = Vec::new();
    let mut problems = Vec::new();
    for n in root.children().filter(|c| c.is_element()) {
        let line = Origin::of(n).line;
        match n.tag_name().name() {
            "location" | "scenarioTags" => {}
            "lanelet" => {
                if lanelets.len() == MAX_LANELETS {
                    return Err(error(n, format!("more than {MAX_LANELETS} lanelets")));
                }
                lanelets.push(lanelet(n, &mut warnings)?);
            }
            "trafficSign" => traffic_signs.push(traffic_sign(n)?),
            "trafficLight" => traffic_lights.push((attr_i64(n, "id")?, Origin::of(n))),
            "intersection" => {
                let mut refs = Vec::new();
                for d in n.descendants().filter(|d| d.is_element()) {
                    if let Some(r) = d.attribute("ref") {
                        refs.push(r.trim().parse::<i64>().map_err(|_| {
                            error(d, format!("attribute `ref` = `{r}` is not an integer"))
                        })?);
                    }
                }
                intersections.push((attr_i64(n, "id")?, refs, Origin::of(n)));
            }
            name @ ("staticObstacle" | "dynamicObstacle") => {
                if obstacles.len() == MAX_OBSTACLES {
                    return Err(error(n, format!("more than {MAX_OBSTACLES} obstacles")));
                }
                obstacles.push(obstacle(n, name == "dynamicObstacle", &mut warnings)?);
            }
            "obstacle" => {
                return Err(error(
                    n,
                    "an <obstacle> element is format 2018b; only 2020a is read",
                ));
            }
            "planningProblem" => problems.push(n),
            name @ ("environmentObstacle" | "phantomObstacle") => {
                warnings.push(format!(
                    "line {line}: <{name}> {} is ignored (mptrack's world has vehicles only)",
                    n.attribute("id").unwrap_or("?")
                ));
            }
            other => warnings.push(format!("line {line}: <{other}> is not read")),
        }
    }
    let Some(&first) = problems.first() else {
        return Err(error(root, "the file has no <planningProblem>"));
    };
    if let [_, second, ..] = problems[..] {
        // One run drives one host: a solution for the first problem alone would leave the
        // others unsolved, which CommonRoad's solution checker rejects.
        return Err(error(
            second,
            format!(
                "the file has {} planning problems (ids {}): mptrack solves scenarios of one \
                 planning problem (one host per run), and a solution must solve every one",
                problems.len(),
                problems
                    .iter()
                    .map(|p| p.attribute("id").unwrap_or("?"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let planning_problem = planning_problem(first)?;
    check_unique_ids(&lanelets, &obstacles)?;
    Ok(Document {
        benchmark_id,
        version,
        dt,
        lanelets,
        traffic_signs,
        traffic_lights,
        intersections,
        obstacles,
        planning_problem,
        warnings,
    })
}

fn check_unique_ids(lanelets: &[Lanelet], obstacles: &[Obstacle]) -> Result<()> {
    let mut seen = HashSet::new();
    for l in lanelets {
        if !seen.insert(l.id) {
            return Err(l.origin.error(format!("lanelet id {} is used twice", l.id)));
        }
    }
    let mut seen = HashSet::new();
    for o in obstacles {
        if !seen.insert(o.id) {
            return Err(o
                .origin
                .error(format!("obstacle id {} is used twice", o.id)));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Geometry helpers
// ---------------------------------------------------------------------------------------

fn dist(a: Point, b: Point) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the polyline `line` (m).
fn distance_to_polyline(p: Point, line: &[Point]) -> f64 {
    line.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let d = [b[0] - a[0], b[1] - a[1]];
            let l2 = d[0] * d[0] + d[1] * d[1];
            let u = if l2 > 0.0 {
                (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            dist(p, [a[0] + u * d[0], a[1] + u * d[1]])
        })
        .fold(f64::INFINITY, f64::min)
}

/// Whether `p` lies in the polygon of a lanelet (right bound forward, left bound back),
/// by the even-odd rule.
fn lanelet_contains(l: &Lanelet, p: Point) -> bool {
    let ring: Vec<Point> = l.right.iter().chain(l.left.iter().rev()).copied().collect();
    polygon_contains(&ring, p)
}

// ---------------------------------------------------------------------------------------
// The road
// ---------------------------------------------------------------------------------------

/// The lanes of the road found around the host: `lanes[i][j]` is the index (into
/// [`Document::lanelets`]) of the lanelet of lane `i` (0 = rightmost) in column `j` along
/// the road.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadLayout {
    /// Lanelet indices per lane and column.
    pub lanes: Vec<Vec<usize>>,
    /// The reference line: the right bound of lane 0, joined (m).
    pub reference: Vec<Point>,
    /// The lane width `w` (m).
    pub lane_width: f64,
}

impl RoadLayout {
    /// The lane of the lanelet with index `k`, if it is on the road.
    pub fn lane_of_lanelet(&self, k: usize) -> Option<usize> {
        self.lanes.iter().position(|lane| lane.contains(&k))
    }
}

impl Document {
    fn index(&self) -> HashMap<i64, usize> {
        self.lanelets
            .iter()
            .enumerate()
            .map(|(k, l)| (l.id, k))
            .collect()
    }

    fn lookup(&self, ids: &HashMap<i64, usize>, id: i64, from: &Lanelet) -> Result<usize> {
        ids.get(&id).copied().ok_or_else(|| {
            from.origin.error(format!(
                "lanelet {} refers to lanelet {id}, which does not exist",
                from.id
            ))
        })
    }

    /// The lanes of the road around the host (see the module doc).
    pub fn road_layout(&self) -> Result<RoadLayout> {
        let ids = self.index();
        let pp = &self.planning_problem;
        let p0 = pp.initial.position;
        let Some(start) = self.lanelets.iter().position(|l| lanelet_contains(l, p0)) else {
            return Err(pp.origin.error(format!(
                "the initial position ({}, {}) is on no lanelet",
                p0[0], p0[1]
            )));
        };
        // To the rightmost lane of the same direction.
        let mut k = start;
        let mut guard = 0;
        while let Some((r, DrivingDir::Same)) = self.lanelets[k].adjacent_right {
            k = self.lookup(&ids, r, &self.lanelets[k])?;
            guard += 1;
            if guard > crate::road::MAX_LANES {
                return Err(self.lanelets[k].origin.error(format!(
                    "more than {} lanes to the right, or a loop of adjacentRight",
                    crate::road::MAX_LANES
                )));
            }
        }
        // Its chain: back to the first lanelet, then forward.
        let single = |l: &Lanelet, refs: &[i64], what: &str| -> Result<Option<i64>> {
            match refs {
                [] => Ok(None),
                [r] => Ok(Some(*r)),
                _ => Err(l.origin.error(format!(
                    "lanelet {} has {} {what}s: branching roads are not supported",
                    l.id,
                    refs.len()
                ))),
            }
        };
        let mut first = k;
        let mut visited = HashSet::from([k]);
        while let Some(p) = single(
            &self.lanelets[first],
            &self.lanelets[first].predecessors,
            "predecessor",
        )? {
            let q = self.lookup(&ids, p, &self.lanelets[first])?;
            if !visited.insert(q) {
                return Err(self.lanelets[q].origin.error(format!(
                    "lanelet {} is on a loop of predecessors: closed roads are not supported",
                    self.lanelets[q].id
                )));
            }
            first = q;
        }
        let mut chain = vec![first];
        let mut visited = HashSet::from([first]);
        let mut cur = first;
        while let Some(s) = single(
            &self.lanelets[cur],
            &self.lanelets[cur].successors,
            "successor",
        )? {
            let q = self.lookup(&ids, s, &self.lanelets[cur])?;
            if !visited.insert(q) {
                return Err(self.lanelets[q].origin.error(format!(
                    "lanelet {} is on a loop of successors: closed roads are not supported",
                    self.lanelets[q].id
                )));
            }
            chain.push(q);
            cur = q;
        }
        // The lanes to the left, column by column.
        let mut lanes = vec![chain];
        loop {
            let prev = lanes.last().expect("lane 0");
            let lefts: Vec<Option<usize>> = prev
                .iter()
                .map(|&k| match self.lanelets[k].adjacent_left {
                    Some((l, DrivingDir::Same)) => {
                        self.lookup(&ids, l, &self.lanelets[k]).map(Some)
                    }
                    _ => Ok(None),
                })
                .collect::<Result<_>>()?;
            if lefts.iter().all(Option::is_none) {
                break;
            }
            if let Some(j) = lefts.iter().position(Option::is_none) {
                let l = &self.lanelets[prev[j]];
                return Err(l.origin.error(format!(
                    "lanelet {} has no left neighbour of the same direction while the lanelets \
                     beside it do: a lane count that changes along the road is not supported",
                    l.id
                )));
            }
            let lane: Vec<usize> = lefts.into_iter().flatten().collect();
            if lanes.len() == crate::road::MAX_LANES {
                return Err(self.lanelets[lane[0]]
                    .origin
                    .error(format!("more than {} lanes", crate::road::MAX_LANES)));
            }
            lanes.push(lane);
        }
        // Every lane's chain must be the column-wise neighbours.
        for lane in &lanes[1..] {
            for w in lane.windows(2) {
                let (a, b) = (&self.lanelets[w[0]], &self.lanelets[w[1]]);
                if a.successors != [b.id] {
                    return Err(a.origin.error(format!(
                        "lanelet {}'s successors are {:?}, not lanelet {}, its right neighbour's \
                         successor's left neighbour: lanes that do not line up are not supported",
                        a.id, a.successors, b.id
                    )));
                }
            }
        }
        // The reference line: lane 0's right bounds, joined.
        let mut reference: Vec<Point> = Vec::new();
        for &k in &lanes[0] {
            let l = &self.lanelets[k];
            if let Some(&last) = reference.last() {
                let gap = dist(last, l.right[0]);
                if gap > JOIN_TOL {
                    return Err(l.origin.error(format!(
                        "the right bound of lanelet {} starts {gap:.3} m from the end of its \
                         predecessor's (more than {JOIN_TOL} m): the lanes do not join",
                        l.id
                    )));
                }
                reference.extend_from_slice(&l.right[1..]);
            } else {
                reference.extend_from_slice(&l.right);
            }
        }
        // The lane width: mean over the left-bound vertices of every lanelet of their
        // distance to its right bound; each within LANE_WIDTH_TOL of the mean.
        let widths: Vec<(usize, f64, f64)> = lanes
            .iter()
            .flatten()
            .map(|&k| {
                let l = &self.lanelets[k];
                let d: Vec<f64> = l
                    .left
                    .iter()
                    .map(|&p| distance_to_polyline(p, &l.right))
                    .collect();
                let lo = d.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = d.iter().copied().fold(0.0, f64::max);
                (k, lo, hi)
            })
            .collect();
        let (mut sum, mut count) = (0.0, 0usize);
        for &k in lanes.iter().flatten() {
            let l = &self.lanelets[k];
            for &p in &l.left {
                sum += distance_to_polyline(p, &l.right);
                count += 1;
            }
        }
        let lane_width = sum / count as f64;
        for (k, lo, hi) in widths {
            if (hi - lane_width).abs() > LANE_WIDTH_TOL || (lo - lane_width).abs() > LANE_WIDTH_TOL
            {
                let l = &self.lanelets[k];
                return Err(l.origin.error(format!(
                    "lanelet {} is {lo:.3} to {hi:.3} m wide, the road's lanes {lane_width:.3} m on \
                     average: lanes of different widths (by more than {LANE_WIDTH_TOL} m) are not \
                     supported",
                    l.id
                )));
            }
        }
        Ok(RoadLayout {
            lanes,
            reference,
            lane_width,
        })
    }
}

/// Lateral acceleration that sets the curvature the route's reference line is smoothed to,
/// `kappa <= ROUTE_LATERAL_ACCEL / v^2` at the desired speed `v` (m/s^2).
pub const ROUTE_LATERAL_ACCEL: f64 = 2.0;

/// Largest curvature the route's reference line is smoothed to at any speed (1/m): a
/// radius of 100 m. Recorded maps' kinks (curvature flipping sign every few metres, a few
/// centimetres across) go within it; real turns are smoothed only until the path has moved
/// `ROUTE_MAX_SHIFT`.
pub const ROUTE_MAX_CURVATURE: f64 = 0.01;

/// Largest distance the smoothing moves the route's centreline (m): a sixth of a 3 m
/// lane, so that the host stays inside its lanelets.
pub const ROUTE_MAX_SHIFT: f64 = 0.5;

/// Length of the route beyond the distance the host covers at the desired speed within
/// the goal's time interval (m).
pub const ROUTE_MARGIN: f64 = 100.0;

/// The road of the route corridor (see docs/commonroad.md, "The route").
#[derive(Debug, Clone, PartialEq)]
pub struct RouteRoad {
    /// The lanelet graph.
    pub graph: LaneletGraph,
    /// The route through it.
    pub route: Route,
    /// The smoothed centreline of the route (m).
    pub centre: Vec<Point>,
    /// The corridor width `w`: the smallest mean width of the route's lanelets from the
    /// host's lanelet on (m).
    pub width: f64,
    /// The road: one lane of width `w` whose centre is `centre`.
    pub road: RoadParams,
}

impl Document {
    /// The lanelet graph of the document; a reference to a lanelet that does not exist is
    /// an error naming the lanelet and its line.
    pub fn lanelet_graph(&self) -> Result<LaneletGraph> {
        let specs: Vec<LaneletSpec> = self
            .lanelets
            .iter()
            .map(|l| LaneletSpec {
                id: l.id,
                line: l.origin.line,
                left: &l.left,
                right: &l.right,
                predecessors: &l.predecessors,
                successors: &l.successors,
                adjacent_left: l.adjacent_left,
                adjacent_right: l.adjacent_right,
            })
            .collect();
        LaneletGraph::new(&specs).map_err(|e| CommonRoadError {
            line: e.line,
            element: "lanelet".into(),
            message: format!("lanelet {}: {}", e.lanelet, e.message),
        })
    }

    /// The route corridor as the road: the route from the host's lanelet to the goal, its
    /// centreline smoothed for the desired speed `speed` (m/s), the road one lane wide
    /// around it, long enough for `duration` s at `speed` (see docs/commonroad.md).
    pub fn route_road(&self, speed: f64, duration: f64) -> Result<RouteRoad> {
        let graph = self.lanelet_graph()?;
        let pp = &self.planning_problem;
        let p0 = pp.initial.position;
        let Some(start) = host_lanelet(&graph, p0, pp.initial.orientation) else {
            return Err(pp.origin.error(format!(
                "the initial position ({}, {}) is on no lanelet",
                p0[0], p0[1]
            )));
        };
        let goal = &pp.goals[0];
        let target = match &goal.position {
            GoalPosition::Anywhere => RouteGoal::Anywhere,
            GoalPosition::Shape(c) => RouteGoal::Position(*c),
            GoalPosition::Lanelets(ids) => {
                let mut v = Vec::with_capacity(ids.len());
                for id in ids {
                    v.push(graph.index_of(*id).ok_or_else(|| {
                        goal.origin
                            .error(format!("goal lanelet {id} does not exist"))
                    })?);
                }
                RouteGoal::Lanelets(v)
            }
        };
        let settings = RouteSettings {
            min_length: speed * duration.max(0.0) + ROUTE_MARGIN,
            ..RouteSettings::default()
        };
        let route = route(&graph, start, p0, &target, &settings)
            .map_err(|e| goal.origin.error(e.message))?;
        let raw = route.raw_path(&graph);
        let smooth_settings = SmoothSettings {
            max_curvature: (ROUTE_LATERAL_ACCEL / (speed * speed)).min(ROUTE_MAX_CURVATURE),
            max_shift: ROUTE_MAX_SHIFT,
            ..SmoothSettings::default()
        };
        let centre = smooth(&raw, &smooth_settings);
        // The corridor width: the narrowest mean width of the route's lanelets from the
        // host's on (those behind it are only the frame of obstacles behind).
        let width = route.lanelets[route.host..]
            .iter()
            .map(|&k| {
                let n = &graph.nodes[k];
                let w = n.widths(n.centre.len());
                w.iter().sum::<f64>() / w.len() as f64
            })
            .fold(f64::INFINITY, f64::min);
        let first = &self.lanelets[route.lanelets[0]];
        if !(width > 0.0 && width <= 10.0) {
            return Err(first.origin.error(format!(
                "the route's lanelets are {width:.3} m wide at the narrowest: the road needs a \
                 width in (0, 10] m"
            )));
        }
        // The reference line is the corridor's right edge, w/2 right of the centre.
        let m = centre.len();
        let points: Vec<[f64; 2]> = (0..m)
            .map(|i| {
                let (a, b) = (centre[i.saturating_sub(1)], centre[(i + 1).min(m - 1)]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let l = dx.hypot(dy).max(f64::MIN_POSITIVE);
                let c = centre[i];
                [c[0] + 0.5 * width * dy / l, c[1] - 0.5 * width * dx / l]
            })
            .collect();
        let road = RoadParams {
            lanes: 1,
            lane_width: width,
            speed_limit: speed,
            points,
            ..RoadParams::default()
        };
        Ok(RouteRoad {
            graph,
            route,
            centre,
            width,
            road,
        })
    }
}

// ---------------------------------------------------------------------------------------
// The mapping onto a Scenario
// ---------------------------------------------------------------------------------------

/// A CommonRoad scenario as an mptrack [`Scenario`], and the warnings of the mapping.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapped {
    /// The scenario (road, host, actors, planner target lane, duration).
    pub scenario: Scenario,
    /// What was not taken over (the reading's warnings are in [`Document::warnings`]).
    pub warnings: Vec<String>,
}

/// Most ids listed in one warning.
const MAX_LISTED: usize = 10;

fn id_list(ids: &[i64]) -> String {
    let mut s = ids
        .iter()
        .take(MAX_LISTED)
        .map(i64::to_string)
        .collect::<Vec<_>>()
        .join(", ");
    if ids.len() > MAX_LISTED {
        s += &format!(" and {} more", ids.len() - MAX_LISTED);
    }
    s
}

/// Time from the planning problem's initial time step to `time_step` (s).
fn time_of(time_step: i64, k0: i64, dt: f64) -> f64 {
    (time_step - k0) as f64 * dt
}

impl Document {
    /// The scenario for the CommonRoad vehicle `vehicle` with the default [`MapOptions`]
    /// (see the module doc and docs/commonroad.md).
    pub fn to_scenario(&self, vehicle: &CrVehicle) -> Result<Mapped> {
        self.to_scenario_with(vehicle, &MapOptions::default())
    }

    /// The scenario for the CommonRoad vehicle `vehicle` with the mapping options `options`.
    pub fn to_scenario_with(&self, vehicle: &CrVehicle, options: &MapOptions) -> Result<Mapped> {
        let mut warnings = Vec::new();
        let pp = &self.planning_problem;
        let k0 = pp.initial.time_step;
        let goal = &pp.goals[0];
        if pp.goals.len() > 1 {
            warnings.push(format!(
                "planning problem {}: {} goal states; only the first (line {}) is planned for",
                pp.id,
                pp.goals.len(),
                goal.origin.line
            ));
        }
        // Speed: the initial speed, clamped into the goal's velocity interval.
        let speed_limit = match goal.velocity {
            Some((lo, hi)) => pp.initial.velocity.clamp(lo, hi),
            None => pp.initial.velocity,
        };
        if !(crate::planner::STANDSTILL_SPEED..=crate::road::MAX_SPEED).contains(&speed_limit) {
            return Err(goal.origin.error(format!(
                "the desired speed (the initial speed {} m/s in the goal's velocity interval) is \
                 {speed_limit} m/s: mptrack plans drives between {} and {} m/s, not stops",
                pp.initial.velocity,
                crate::planner::STANDSTILL_SPEED,
                crate::road::MAX_SPEED
            )));
        }
        // The road: the lanes of one straight chain of lanelets when the map is one,
        // otherwise the route's corridor.
        let (road, line, layout) = match self.chain_road(speed_limit) {
            Ok((layout, road, line, road_warnings)) => {
                warnings.splice(0..0, road_warnings);
                (road, line, Some(layout))
            }
            Err(chain) => {
                let duration = time_of(goal.time.1, k0, self.dt);
                let rr = self.route_road(speed_limit, duration)?;
                let ids: Vec<i64> = rr
                    .route
                    .lanelets
                    .iter()
                    .map(|&k| rr.graph.nodes[k].id)
                    .collect();
                warnings.push(format!(
                    "the lanelets are not one chain of parallel lanes ({}): the road is the route's \
                     corridor, one lane {:.2} m wide along lanelets {} ({} lane changes)",
                    chain.message,
                    rr.width,
                    id_list(&ids),
                    rr.route.lane_changes()
                ));
                let line = rr.road.try_reference_line().map_err(|e| {
                    self.lanelets[rr.route.lanelets[0]].origin.error(format!(
                        "the route's corridor is not a usable reference line: {e}"
                    ))
                })?;
                rr.road.validate().map_err(|e| {
                    self.lanelets[rr.route.lanelets[0]]
                        .origin
                        .error(format!("the route's corridor: {e}"))
                })?;
                self.check_route_elements(&rr.route.lanelets, &mut warnings)?;
                (rr.road, line, None)
            }
        };

        // The host, at the rear axle, in the road frame.
        let (sp, cp) = pp.initial.orientation.sin_cos();
        let rear = [
            pp.initial.position[0] - vehicle.b * cp,
            pp.initial.position[1] - vehicle.b * sp,
        ];
        let (s0, y0) = line.to_frenet(rear[0], rear[1]);
        let theta0 = wrap(pp.initial.orientation - line.heading_at(s0));
        let host = HostParams {
            state: [s0, y0, theta0, pp.initial.velocity],
            length: vehicle.length,
            width: vehicle.width,
            rear_overhang: 0.5 * vehicle.length - vehicle.b,
        };

        // The target lane.
        let host_lane = road.lane_of(y0).ok_or_else(|| {
            pp.origin
                .error("the host's rear axle is off the road (between the road's lanes)")
        })?;
        let target = match &layout {
            Some(layout) => self.goal_lane(goal, layout, &road, &line)?,
            None => None,
        };
        // A goal in the host's own lane: the planner keeps it, or changes lanes and comes
        // back (`return_to_lane`), so that every candidate ends in the goal's lane.
        let own_lane_goal = target == Some(host_lane);
        let target_lane = match target {
            Some(t) if t == host_lane => {
                warnings.push(format!(
                    "line {}: the goal is in the host's own lane {t}: the planner keeps it, or \
                     changes to the lane beside it and returns",
                    goal.origin.line
                ));
                None
            }
            t => t,
        };

        // Obstacles.
        let host_fp = Footprint {
            center: (pp.initial.position[0], pp.initial.position[1]),
            heading: pp.initial.orientation,
            length: vehicle.length,
            width: vehicle.width,
        };
        let actors = self.actors(k0, &line, &host_fp, options, &mut warnings)?;

        // Duration and horizons.
        // One time step past the end of the goal's interval, so that the solution (whose
        // last state is at the run's last feedback step) holds the interval's last step.
        let duration = time_of(goal.time.1, k0, self.dt) + self.dt;
        if !(goal.time.1 > k0 && duration <= crate::sim::MAX_DURATION) {
            return Err(goal.origin.error(format!(
                "the goal's time interval ends at time step {}, {duration} s after the initial \
                 state (time step {k0}): the run needs (0, {}] s",
                goal.time.1,
                crate::sim::MAX_DURATION
            )));
        }
        let mut scenario = Scenario::closed_loop_defaults();
        scenario.name = Some(format!("CommonRoad {}", self.benchmark_id));
        let optimizer_horizon = scenario.optimizer.horizon as f64 * scenario.optimizer.dt;
        scenario.simulation.duration = duration;
        scenario.planner.horizon = scenario
            .planner
            .horizon
            .max(duration + optimizer_horizon + PLAN_MARGIN);
        scenario.planner.target_lane = target_lane;
        scenario.planner.return_to_lane = own_lane_goal;
        // The TVLQR with the exact path-frame Jacobian, the setting for a car on tyres
        // (docs/robustness.md, section 3): CommonRoad's solutions are checked on the
        // single-track model as well, and with the decoupled design (the default) the host
        // of an own-lane goal left its lane early and missed the goal (the CLI test
        // `a_commonroad_goal_is_reached_or_its_miss_is_the_exit_status`; cause not yet found).
        scenario.feedback.decouple_progress = false;
        scenario.planner.wheelbase = vehicle.wheelbase();
        scenario.vehicle.wheelbase = vehicle.wheelbase();
        scenario.plant.wheelbase = vehicle.wheelbase();
        scenario.plant.max_steer_rate = scenario.plant.max_steer_rate.min(vehicle.max_steer_rate);
        scenario.plant.max_steer = scenario.plant.max_steer.min(vehicle.max_steer);
        if layout.is_none() {
            // The corridor follows the route's turns: the steering bounds of the planner and
            // the optimizer cover twice the steering of its tightest turn (at the lane
            // centre, `kappa / (1 - kappa w / 2)`), within the vehicle's.
            let k = line.max_abs_curvature(0.0, line.length());
            let k_centre = k / (1.0 - 0.5 * k * road.lane_width).max(0.1);
            let need = 2.0 * (vehicle.wheelbase() * k_centre).atan();
            let limit = need.clamp(scenario.planner.max_steer, vehicle.max_steer);
            scenario.planner.max_steer = limit;
            let [lo, hi] = scenario.optimizer.steer_input_limits;
            scenario.optimizer.steer_input_limits = [lo.min(-limit), hi.max(limit)];
        }
        scenario.road = Some(road);
        scenario.host = Some(host);
        scenario.actors = actors;
        if own_lane_goal && scenario.planner.check_work(scenario.actors.len()).is_err() {
            // Returning multiplies the candidates by the return holds: with many actors
            // that exceeds the planner's work cap, so the plan may end in the other lane.
            scenario.planner.return_to_lane = false;
            warnings.push(format!(
                "line {}: the planner does not plan returns to the goal's lane (with {} actors \
                 they exceed planner::MAX_PLANNER_WORK): a change to the lane beside may end \
                 the run off the goal",
                goal.origin.line,
                scenario.actors.len()
            ));
        }
        scenario
            .validate()
            .map_err(|e| pp.origin.error(format!("the mapped scenario: {e}")))?;
        Ok(Mapped { scenario, warnings })
    }

    /// The road of one straight chain of parallel lanes ([`Document::road_layout`]), its
    /// reference line checked; the error says why the map is not one.
    fn chain_road(
        &self,
        speed_limit: f64,
    ) -> Result<(RoadLayout, RoadParams, ReferenceLine, Vec<String>)> {
        let layout = self.road_layout()?;
        let mut warnings = Vec::new();
        let on_road: HashSet<usize> = layout.lanes.iter().flatten().copied().collect();
        let road_ids: HashSet<i64> = on_road.iter().map(|&k| self.lanelets[k].id).collect();
        self.check_road_elements(&layout, &road_ids, &mut warnings)?;
        let road = RoadParams {
            lanes: layout.lanes.len(),
            lane_width: layout.lane_width,
            speed_limit,
            points: layout.reference.clone(),
            ..RoadParams::default()
        };
        let line = road.try_reference_line().map_err(|e| {
            self.lanelets[layout.lanes[0][0]].origin.error(format!(
                "the right bound of the rightmost lane is not a usable reference line: {e}"
            ))
        })?;
        road.validate().map_err(|e| {
            self.lanelets[layout.lanes[0][0]]
                .origin
                .error(format!("the road: {e}"))
        })?;
        self.check_lane_offsets(&layout, &line)?;
        Ok((layout, road, line, warnings))
    }

    /// Errors for traffic lights on the route's lanelets; warnings for stop lines on them
    /// and for what is ignored (the intersections the route crosses, the lanelets off it).
    fn check_route_elements(&self, route: &[usize], warnings: &mut Vec<String>) -> Result<()> {
        let on: HashSet<i64> = route.iter().map(|&k| self.lanelets[k].id).collect();
        let mut stops = Vec::new();
        for &k in route {
            let l = &self.lanelets[k];
            if let Some(t) = l.traffic_lights.first() {
                return Err(l.origin.error(format!(
                    "lanelet {} of the route has traffic light {t}: traffic lights are not supported",
                    l.id
                )));
            }
            if l.stop_line {
                stops.push(l.id);
            }
        }
        if !stops.is_empty() {
            warnings.push(format!(
                "the route's lanelets {} have stop lines: the host does not stop at them",
                id_list(&stops)
            ));
        }
        for (id, refs, origin) in &self.intersections {
            let crossed: Vec<i64> = refs.iter().copied().filter(|r| on.contains(r)).collect();
            warnings.push(if crossed.is_empty() {
                format!(
                    "line {}: intersection {id} is off the route and ignored",
                    origin.line
                )
            } else {
                format!(
                    "line {}: the route crosses intersection {id} on lanelets {}; its other \
                     lanelets are not part of the road (obstacles on them still count)",
                    origin.line,
                    id_list(&crossed)
                )
            });
        }
        if !self.traffic_lights.is_empty() {
            let ids: Vec<i64> = self.traffic_lights.iter().map(|t| t.0).collect();
            warnings.push(format!(
                "traffic lights {} are off the route and ignored",
                id_list(&ids)
            ));
        }
        if !self.traffic_signs.is_empty() {
            let ids: Vec<i64> = self.traffic_signs.iter().map(|t| t.id).collect();
            warnings.push(format!(
                "traffic signs {} are ignored (the desired speed comes from the planning problem)",
                id_list(&ids)
            ));
        }
        let off: Vec<i64> = self
            .lanelets
            .iter()
            .filter(|l| !on.contains(&l.id))
            .map(|l| l.id)
            .collect();
        if !off.is_empty() {
            warnings.push(format!(
                "lanelets {} are not on the route and are not part of the road",
                id_list(&off)
            ));
        }
        Ok(())
    }

    /// Errors for traffic lights, stop lines and intersections on the road; warnings for
    /// what is ignored.
    fn check_road_elements(
        &self,
        layout: &RoadLayout,
        road_ids: &HashSet<i64>,
        warnings: &mut Vec<String>,
    ) -> Result<()> {
        for &k in layout.lanes.iter().flatten() {
            let l = &self.lanelets[k];
            if l.stop_line {
                return Err(l.origin.error(format!(
                    "lanelet {} has a stop line: mptrack's road has none",
                    l.id
                )));
            }
            if let Some(t) = l.traffic_lights.first() {
                return Err(l.origin.error(format!(
                    "lanelet {} has traffic light {t}: traffic lights are not supported",
                    l.id
                )));
            }
        }
        for (id, refs, origin) in &self.intersections {
            if let Some(r) = refs.iter().find(|r| road_ids.contains(r)) {
                return Err(origin.error(format!(
                    "intersection {id} includes lanelet {r} of the road: intersections are not supported"
                )));
            }
            warnings.push(format!(
                "line {}: intersection {id} is off the road and ignored",
                origin.line
            ));
        }
        if !self.traffic_lights.is_empty() {
            let ids: Vec<i64> = self.traffic_lights.iter().map(|t| t.0).collect();
            warnings.push(format!(
                "traffic lights {} are off the road and ignored",
                id_list(&ids)
            ));
        }
        let mut sign_ids: Vec<i64> = self.traffic_signs.iter().map(|t| t.id).collect();
        for &k in layout.lanes.iter().flatten() {
            for r in &self.lanelets[k].traffic_signs {
                if !sign_ids.contains(r) {
                    sign_ids.push(*r);
                }
            }
        }
        if !sign_ids.is_empty() {
            let ids = sign_ids;
            warnings.push(format!(
                "traffic signs {} are ignored (the desired speed comes from the planning problem)",
                id_list(&ids)
            ));
        }
        let off: Vec<i64> = self
            .lanelets
            .iter()
            .filter(|l| !road_ids.contains(&l.id))
            .map(|l| l.id)
            .collect();
        if !off.is_empty() {
            warnings.push(format!(
                "lanelets {} are not on the host's road (not same-direction neighbours of its lanes) and are ignored",
                id_list(&off)
            ));
        }
        Ok(())
    }

    /// Every lane's left bound lies `(i + 1) w` left of the reference line, within
    /// `LANE_WIDTH_TOL`.
    fn check_lane_offsets(&self, layout: &RoadLayout, line: &ReferenceLine) -> Result<()> {
        let w = layout.lane_width;
        for (i, lane) in layout.lanes.iter().enumerate() {
            let want = (i + 1) as f64 * w;
            for &k in lane {
                let l = &self.lanelets[k];
                for p in &l.left {
                    let (_, y) = line.to_frenet(p[0], p[1]);
                    if (y - want).abs() > LANE_WIDTH_TOL {
                        return Err(l.origin.error(format!(
                            "the left bound of lanelet {} (lane {i}) passes ({}, {}) at {y:.3} m \
                             from the road's right edge, not {want:.3} m: lanes of different widths \
                             (by more than {LANE_WIDTH_TOL} m) are not supported",
                            l.id, p[0], p[1]
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// The lane of the goal position; `None` for a goal anywhere.
    fn goal_lane(
        &self,
        goal: &Goal,
        layout: &RoadLayout,
        road: &RoadParams,
        line: &ReferenceLine,
    ) -> Result<Option<usize>> {
        match &goal.position {
            GoalPosition::Anywhere => Ok(None),
            GoalPosition::Shape(c) => {
                let (_, y) = line.to_frenet(c[0], c[1]);
                road.lane_of(y).map(Some).ok_or_else(|| {
                    goal.origin.error(format!(
                        "the goal's centre ({}, {}) is {y:.2} m from the road's right edge, off \
                         the road's {} m",
                        c[0],
                        c[1],
                        road.width()
                    ))
                })
            }
            GoalPosition::Lanelets(ids) => {
                let index = self.index();
                let mut lane = None;
                for id in ids {
                    let Some(&k) = index.get(id) else {
                        return Err(goal
                            .origin
                            .error(format!("goal lanelet {id} does not exist")));
                    };
                    let Some(i) = layout.lane_of_lanelet(k) else {
                        let opposite = layout.lanes.iter().flatten().any(|&r| {
                            let l = &self.lanelets[r];
                            l.adjacent_left == Some((*id, DrivingDir::Opposite))
                                || l.adjacent_right == Some((*id, DrivingDir::Opposite))
                        });
                        return Err(goal.origin.error(if opposite {
                            format!(
                                "goal lanelet {id} is a lane of the opposite direction: mptrack \
                                 plans on the lanes of the host's direction only"
                            )
                        } else {
                            format!("goal lanelet {id} is not on the host's road")
                        }));
                    };
                    match lane {
                        Some(j) if j != i => {
                            return Err(goal.origin.error(format!(
                                "the goal's lanelets lie on lanes {j} and {i}: a goal on one lane is needed"
                            )));
                        }
                        _ => lane = Some(i),
                    }
                }
                Ok(lane)
            }
        }
    }

    /// The actors of every obstacle; an obstacle that overlaps the host's footprint
    /// `host` at the start is an error, or dropped with a warning
    /// ([`MapOptions::drop_overlapping`]).
    fn actors(
        &self,
        k0: i64,
        line: &ReferenceLine,
        host: &Footprint,
        options: &MapOptions,
        warnings: &mut Vec<String>,
    ) -> Result<Vec<Actor>> {
        let mut actors = Vec::with_capacity(self.obstacles.len());
        let corners = host.corners();
        for o in &self.obstacles {
            let mine = self.obstacle_actors(o, k0, line, options, warnings);
            let present =
                o.initial.time_step <= k0 && o.occupancies.first().is_none_or(|oc| oc.time.0 <= k0);
            let area: f64 = if present {
                mine.iter()
                    .map(|a| overlap_area(&corners, &a.footprint_at(line, 0.0).corners()))
                    .sum()
            } else {
                0.0
            };
            if area > 0.0 {
                let at = format!(
                    "obstacle {} (`{}`) overlaps the host at the start (time step {k0}): their \
                     footprints share {area:.2} m^2, the centres {:.2} m apart",
                    o.id,
                    mine.first().map_or("", |a| a.name.as_str()),
                    (o.initial.position[0] - host.center.0)
                        .hypot(o.initial.position[1] - host.center.1)
                );
                if !options.drop_overlapping {
                    return Err(o.origin.error(format!(
                        "{at}; often the recorded vehicle that the planning problem replaces. \
                         Dropping it is an option (`MapOptions::drop_overlapping`; `mptrack run \
                         --commonroad-drop-overlapping`)"
                    )));
                }
                warnings.push(format!("line {}: {at}: dropped", o.origin.line));
                continue;
            }
            actors.extend(mine);
            if actors.len() > crate::road::MAX_ACTORS {
                return Err(o.origin.error(format!(
                    "the obstacles up to obstacle {} make {} actors (one per rectangle piece of \
                     their shapes), more than the planner's {}",
                    o.id,
                    actors.len(),
                    crate::road::MAX_ACTORS
                )));
            }
        }
        Ok(actors)
    }

    /// The actors of an obstacle (see the module doc, *Obstacles*): one per rectangle piece
    /// of its shapes, or one for a set-based prediction.
    fn obstacle_actors(
        &self,
        o: &Obstacle,
        k0: i64,
        line: &ReferenceLine,
        options: &MapOptions,
        warnings: &mut Vec<String>,
    ) -> Vec<Actor> {
        let kind = if o.kind.is_empty() {
            "obstacle"
        } else {
            &o.kind
        };
        if o.initial.time_step > k0 {
            warnings.push(format!(
                "line {}: obstacle {} appears at time step {}, after the initial state's {k0}: \
                 it stands at its first pose before",
                o.origin.line, o.id, o.initial.time_step
            ));
        }
        if !o.occupancies.is_empty() {
            let rows = self.occupancy_rows(o, k0, options);
            let (l, w) = rows
                .iter()
                .fold((0.0f64, 0.0f64), |(l, w), r| (l.max(r.1[0]), w.max(r.1[1])));
            let a = Actor::with_trajectory(
                format!("{kind}_{}", o.id),
                rows.into_iter().map(|r| r.0).collect(),
            )
            .with_size(l, w);
            return vec![a];
        }
        let mut pieces = Vec::new();
        for sh in &o.shapes {
            shape_pieces(sh, &mut pieces);
        }
        let name = |i: usize| {
            if pieces.len() == 1 {
                format!("{kind}_{}", o.id)
            } else {
                format!("{kind}_{}.{i}", o.id)
            }
        };
        let states: Vec<&CrState> = std::iter::once(&o.initial).chain(&o.trajectory).collect();
        let mut out = Vec::with_capacity(pieces.len());
        for (i, pc) in pieces.iter().enumerate() {
            let mut a = Actor::new(name(i), 0.0, 0.0, 0.0).with_size(pc.length, pc.width);
            let world = |st: &CrState| {
                let (sp, cp) = st.orientation.sin_cos();
                [
                    st.position[0] + pc.center[0] * cp - pc.center[1] * sp,
                    st.position[1] + pc.center[0] * sp + pc.center[1] * cp,
                    st.orientation + pc.orientation,
                ]
            };
            if !o.dynamic {
                let [x, y, h] = world(&o.initial);
                let (s, yf) = line.to_frenet(x, y);
                a.s = s;
                a.y = yf;
                a.heading = wrap(h - line.heading_at(s));
                out.push(a);
                continue;
            }
            let mut rows: Vec<[f64; 5]> = states
                .iter()
                .map(|st| {
                    let [x, y, h] = world(st);
                    [time_of(st.time_step, k0, self.dt), x, y, h, st.velocity]
                })
                .collect();
            // Past the last state (or, without a trajectory, from the initial one): on at
            // its last speed along its last heading, unless `hold`.
            let last = states[states.len() - 1];
            if o.trajectory.is_empty() || options.after_trajectory == AfterTrajectory::Drive {
                let [t, x, y, h, _] = rows[rows.len() - 1];
                let v = last.velocity;
                let (sd, cd) = last.orientation.sin_cos();
                let tau = drive_on_time(x, y, v);
                if tau > 0.0 && v > 0.0 {
                    rows.push([t + tau, x + v * tau * cd, y + v * tau * sd, h, v]);
                }
            }
            a.s = f64::NAN;
            a.y = f64::NAN;
            a.trajectory = rows;
            out.push(a);
        }
        out
    }

    /// The trajectory rows `[t, x, y, heading, speed]` of a set-based prediction, each with
    /// the size `[length, width]` of its occupancy's box: the smallest rectangle around the
    /// occupancy's shapes among those along one of their edges (or along the obstacle's
    /// orientation), turned by a multiple of 90 degrees to lie closest to the obstacle's
    /// orientation; a row at each end of each occupancy's interval; the speed is that
    /// between the boxes' centres.
    fn occupancy_rows(
        &self,
        o: &Obstacle,
        k0: i64,
        options: &MapOptions,
    ) -> Vec<([f64; 5], [f64; 2])> {
        let psi0 = o.initial.orientation;
        let mut rows: Vec<([f64; 5], [f64; 2])> = Vec::new();
        for oc in &o.occupancies {
            let (c, h, l, w) = min_box(&oc.shapes, psi0);
            for k in [oc.time.0, oc.time.1] {
                let t = time_of(k, k0, self.dt);
                match rows.last_mut() {
                    Some(r) if r.0[0] >= t => {}
                    _ => rows.push(([t, c[0], c[1], h, 0.0], [l, w])),
                }
            }
        }
        for i in 0..rows.len() {
            let (a, b) = if i + 1 < rows.len() {
                (rows[i].0, rows[i + 1].0)
            } else if i > 0 {
                (rows[i - 1].0, rows[i].0)
            } else {
                continue;
            };
            rows[i].0[4] = (b[1] - a[1]).hypot(b[2] - a[2]) / (b[0] - a[0]);
        }
        if options.after_trajectory == AfterTrajectory::Drive && rows.len() > 1 {
            let (a, b) = (rows[rows.len() - 2].0, rows[rows.len() - 1].0);
            let v = b[4];
            let dir = (b[2] - a[2]).atan2(b[1] - a[1]);
            let tau = drive_on_time(b[1], b[2], v);
            if tau > 0.0 && v > 0.0 {
                let (sd, cd) = dir.sin_cos();
                let size = rows[rows.len() - 1].1;
                rows.push((
                    [
                        b[0] + tau,
                        b[1] + v * tau * cd,
                        b[2] + v * tau * sd,
                        b[3],
                        v,
                    ],
                    size,
                ));
            }
        }
        rows
    }

    /// The solution parameters for a run of the planning problem.
    pub fn solution_spec(
        &self,
        model: CrModel,
        vehicle: &CrVehicle,
        plant_wheelbase: f64,
    ) -> SolutionSpec {
        SolutionSpec {
            scenario_id: self.benchmark_id.clone(),
            planning_problem_id: self.planning_problem.id,
            dt: self.dt,
            initial_time_step: self.planning_problem.initial.time_step,
            model,
            vehicle: *vehicle,
            plant_wheelbase,
        }
    }

    /// The CommonRoad solution XML of a run of `scenario` (mapped from this document) with
    /// the log `log` (world-frame plant states).
    pub fn solution_xml(
        &self,
        scenario: &Scenario,
        log: &[LogRow],
        model: CrModel,
        vehicle: &CrVehicle,
    ) -> Result<String> {
        let spec = self.solution_spec(model, vehicle, scenario.plant.wheelbase);
        let samples = world_samples(log);
        let mut states = solution_states(&samples, &spec);
        let Some(first) = states.first() else {
            return Err(whole_file(
                "the run's log is empty or not increasing in time: no solution",
            ));
        };
        // The plant's heading is continuous from the road's direction, which may differ
        // from the planning problem's initial orientation by whole turns (found on
        // ITA_Foggia-6_1: 3.308 against -2.975 rad); CommonRoad's checker compares the first
        // state's orientation as a number, so every state is shifted by those turns.
        let turns = ((self.planning_problem.initial.orientation - first.orientation)
            / std::f64::consts::TAU)
            .round();
        if turns != 0.0 {
            for st in &mut states {
                st.orientation += turns * std::f64::consts::TAU;
            }
        }
        Ok(solution_xml(&states, &spec))
    }
}

/// Time the plan covers beyond the run and the optimizer's horizon (s), so that the last
/// horizon never needs the reference extended.
const PLAN_MARGIN: f64 = 1.0;

/// An angle wrapped into `(-pi, pi]` (rad).
fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// How long an obstacle at `(x, y)` (m) driving at `v` (m/s) is extrapolated (s): the
/// longest run, [`crate::sim::MAX_DURATION`], or less so that it stays within
/// [`MAX_COORDINATE`].
fn drive_on_time(x: f64, y: f64, v: f64) -> f64 {
    if v <= 0.0 {
        return 0.0;
    }
    let room = MAX_COORDINATE - x.abs().max(y.abs());
    crate::sim::MAX_DURATION.min(room / v).max(0.0)
}

/// A rectangle of an obstacle's footprint in the obstacle's frame (m, rad): what one actor
/// stands for.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    center: Point,
    orientation: f64,
    length: f64,
    width: f64,
}

/// A rectangle cut into equal pieces of at most [`crate::road::MAX_SIZE`] each way.
fn tiles(center: Point, orientation: f64, length: f64, width: f64, out: &mut Vec<Piece>) {
    let m = crate::road::MAX_SIZE;
    let nl = (length / m).ceil().max(1.0) as usize;
    let nw = (width / m).ceil().max(1.0) as usize;
    let (pl, pw) = (length / nl as f64, width / nw as f64);
    let (so, co) = orientation.sin_cos();
    for i in 0..nl {
        for j in 0..nw {
            let u = -0.5 * length + (i as f64 + 0.5) * pl;
            let v = -0.5 * width + (j as f64 + 0.5) * pw;
            out.push(Piece {
                center: [center[0] + u * co - v * so, center[1] + u * so + v * co],
                orientation,
                length: pl,
                width: pw,
            });
        }
    }
}

/// A four-point polygon that is a rectangle (within [`RECTANGLE_TOL`]) as
/// `(center, orientation, length, width)`.
fn as_rectangle(p: &[Point]) -> Option<(Point, f64, f64, f64)> {
    let [a, b, c, d] = p else {
        return None;
    };
    let e = |p: &Point, q: &Point| [q[0] - p[0], q[1] - p[1]];
    let (e0, e1, e2, e3) = (e(a, b), e(b, c), e(c, d), e(d, a));
    let n = |v: [f64; 2]| v[0].hypot(v[1]);
    let (l, w) = (n(e0), n(e1));
    if l <= RECTANGLE_TOL
        || w <= RECTANGLE_TOL
        || n([e0[0] + e2[0], e0[1] + e2[1]]) > RECTANGLE_TOL
        || n([e1[0] + e3[0], e1[1] + e3[1]]) > RECTANGLE_TOL
        || (e0[0] * e1[0] + e0[1] * e1[1]).abs() / w > RECTANGLE_TOL
    {
        return None;
    }
    let center = [
        0.25 * (a[0] + b[0] + c[0] + d[0]),
        0.25 * (a[1] + b[1] + c[1] + d[1]),
    ];
    Some((center, e0[1].atan2(e0[0]), l, w))
}

/// The rectangle pieces of one shape (see the module doc, *Obstacles*).
fn shape_pieces(sh: &CrShape, out: &mut Vec<Piece>) {
    match sh {
        CrShape::Rectangle {
            length,
            width,
            center,
            orientation,
        } => tiles(*center, *orientation, *length, *width, out),
        CrShape::Circle { radius, center } => tiles(*center, 0.0, 2.0 * radius, 2.0 * radius, out),
        CrShape::Polygon(p) => {
            if let Some((c, o, l, w)) = as_rectangle(p) {
                return tiles(c, o, l, w, out);
            }
            for (i, a) in p.iter().enumerate() {
                let b = p[(i + 1) % p.len()];
                let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                if len > 0.0 {
                    tiles(
                        [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])],
                        (b[1] - a[1]).atan2(b[0] - a[0]),
                        len,
                        POLYGON_EDGE_WIDTH,
                        out,
                    );
                }
            }
        }
    }
}

/// The box of an occupancy (see [`Document::occupancy_rows`]): `(center, heading, length,
/// width)`.
fn min_box(shapes: &[CrShape], psi0: f64) -> (Point, f64, f64, f64) {
    let mut dirs = vec![psi0];
    for sh in shapes {
        let v = shape_vertices(sh);
        for (i, a) in v.iter().enumerate() {
            let b = v[(i + 1) % v.len()];
            if a != &b {
                dirs.push((b[1] - a[1]).atan2(b[0] - a[0]));
            }
        }
    }
    let mut best: Option<(Point, f64, f64, f64)> = None;
    for d in dirs {
        let (c, l, w) = bounding_box(shapes, d);
        if best.is_none_or(|b| l * w < b.2 * b.3 - 1e-12) {
            best = Some((c, d, l, w));
        }
    }
    let (c, d, l, w) = best.expect("at least the obstacle's orientation");
    // The quarter turn of the box closest to the obstacle's heading.
    let k = (wrap(psi0 - d) / std::f64::consts::FRAC_PI_2).round();
    let h = d + k * std::f64::consts::FRAC_PI_2;
    if (k as i64).rem_euclid(2) == 1 {
        (c, h, w, l)
    } else {
        (c, h, l, w)
    }
}

/// The area two convex polygons (counter-clockwise) share (m^2): Sutherland-Hodgman
/// clipping of `a` by each edge of `b`, then the shoelace formula.
fn overlap_area(a: &[(f64, f64)], b: &[(f64, f64)]) -> f64 {
    let mut poly: Vec<(f64, f64)> = a.to_vec();
    for i in 0..b.len() {
        let (p, q) = (b[i], b[(i + 1) % b.len()]);
        let side = |r: (f64, f64)| (q.0 - p.0) * (r.1 - p.1) - (q.1 - p.1) * (r.0 - p.0);
        let input = std::mem::take(&mut poly);
        for j in 0..input.len() {
            let (c, d) = (input[j], input[(j + 1) % input.len()]);
            let (sc, sd) = (side(c), side(d));
            if sc >= 0.0 {
                poly.push(c);
            }
            if (sc >= 0.0) != (sd >= 0.0) {
                let u = sc / (sc - sd);
                poly.push((c.0 + u * (d.0 - c.0), c.1 + u * (d.1 - c.1)));
            }
        }
        if poly.is_empty() {
            return 0.0;
        }
    }
    let n = poly.len();
    0.5 * (0..n)
        .map(|i| {
            let (p, q) = (poly[i], poly[(i + 1) % n]);
            p.0 * q.1 - q.0 * p.1
        })
        .sum::<f64>()
        .abs()
}

// ---------------------------------------------------------------------------------------
// The goal
// ---------------------------------------------------------------------------------------

/// A goal's time part and how a solution state meets it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GoalInterval {
    /// Whether `value` lies in `interval`.
    pub reached: bool,
    /// The solution state's value: a time step, a speed (m/s), an orientation (rad).
    pub value: f64,
    /// The goal's interval `[start, end]` (same unit; an orientation interval is met by
    /// `value + 2 pi k` for any integer `k`).
    pub interval: [f64; 2],
}

impl GoalInterval {
    fn of(value: f64, (lo, hi): (f64, f64)) -> Self {
        Self {
            reached: (lo..=hi).contains(&value),
            value,
            interval: [lo, hi],
        }
    }

    fn angle(value: f64, (lo, hi): (f64, f64)) -> Self {
        use std::f64::consts::TAU;
        // The turn of `value` at or after `lo`.
        let v = lo + (value - lo).rem_euclid(TAU);
        Self {
            reached: v <= hi || hi - lo >= TAU,
            value,
            interval: [lo, hi],
        }
    }
}

/// A goal's position part and how a solution state meets it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GoalPlace {
    /// Whether the state's position lies in the goal's region.
    pub reached: bool,
    /// The state's position `[x, y]` (m, the CoG).
    pub value: [f64; 2],
    /// Its distance from the goal's region (m), 0 inside.
    pub distance: f64,
    /// The goal's lanelets (empty for a shape).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lanelets: Vec<i64>,
}

/// How a run met its planning problem's goal (`goal` in metrics.json): whether one state
/// of the solution reaches a goal state (every part of it at once, as CommonRoad's solution
/// checker asks), and each part's verdict at the state judged: the first state that reaches
/// the goal, or else the last of the states that meet the most of its parts.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GoalVerdict {
    /// Whether the goal was reached.
    pub reached: bool,
    /// The goal state judged (0-based, of the planning problem's `goalState`s): the one
    /// reached, or the one nearest to being reached.
    pub goal_state: usize,
    /// The solution state judged: its time step.
    pub time_step: i64,
    /// The time part.
    pub time: GoalInterval,
    /// The position part, when the goal has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<GoalPlace>,
    /// The velocity part, when the goal has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity: Option<GoalInterval>,
    /// The orientation part, when the goal has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub orientation: Option<GoalInterval>,
}

impl GoalVerdict {
    /// The parts missed, in words (`"velocity 3.20 m/s not in [0, 0.5]"`); empty when
    /// reached.
    pub fn missed(&self) -> Vec<String> {
        let mut out = Vec::new();
        let iv = |name: &str, unit: &str, g: &GoalInterval, out: &mut Vec<String>| {
            if !g.reached {
                out.push(format!(
                    "{name} {:.2}{unit} not in [{}, {}]",
                    g.value, g.interval[0], g.interval[1]
                ));
            }
        };
        iv("time step", "", &self.time, &mut out);
        if let Some(p) = &self.position
            && !p.reached
        {
            out.push(format!(
                "position ({:.2}, {:.2}) {:.2} m from the goal region",
                p.value[0], p.value[1], p.distance
            ));
        }
        if let Some(v) = &self.velocity {
            iv("velocity", " m/s", v, &mut out);
        }
        if let Some(o) = &self.orientation {
            iv("orientation", " rad", o, &mut out);
        }
        out
    }

    fn parts_met(&self) -> usize {
        [
            Some(self.time.reached),
            self.position.as_ref().map(|p| p.reached),
            self.velocity.map(|v| v.reached),
            self.orientation.map(|o| o.reached),
        ]
        .iter()
        .filter(|p| **p == Some(true))
        .count()
    }
}

/// The distance from `p` to the polygon `ring` (m), 0 inside.
fn polygon_distance(ring: &[Point], p: Point) -> f64 {
    if polygon_contains(ring, p) {
        return 0.0;
    }
    let closed: Vec<Point> = ring.iter().chain(ring.first()).copied().collect();
    distance_to_polyline(p, &closed)
}

/// The distance from `p` to a shape (m), 0 inside (a circle exactly, the rest as polygons).
fn shape_distance(sh: &CrShape, p: Point) -> f64 {
    match sh {
        CrShape::Circle { radius, center } => (dist(p, *center) - radius).max(0.0),
        _ => polygon_distance(&shape_vertices(sh), p),
    }
}

impl Document {
    /// How the solution `states` meet the planning problem's goal (see [`GoalVerdict`]).
    /// `None` when there are no states.
    pub fn goal_verdict(&self, states: &[SolutionState]) -> Option<GoalVerdict> {
        let index = self.index();
        let mut best: Option<GoalVerdict> = None;
        for (g, goal) in self.planning_problem.goals.iter().enumerate() {
            let rings: Vec<Vec<Point>> = match &goal.position {
                GoalPosition::Lanelets(ids) => ids
                    .iter()
                    .filter_map(|id| index.get(id))
                    .map(|&k| {
                        let l = &self.lanelets[k];
                        l.right.iter().chain(l.left.iter().rev()).copied().collect()
                    })
                    .collect(),
                _ => Vec::new(),
            };
            for st in states {
                let p = [st.x, st.y];
                let position = match &goal.position {
                    GoalPosition::Anywhere => None,
                    GoalPosition::Lanelets(ids) => {
                        let d = rings
                            .iter()
                            .map(|r| polygon_distance(r, p))
                            .fold(f64::INFINITY, f64::min);
                        Some(GoalPlace {
                            reached: d == 0.0,
                            value: p,
                            distance: d,
                            lanelets: ids.clone(),
                        })
                    }
                    GoalPosition::Shape(_) => {
                        let d = goal
                            .shapes
                            .iter()
                            .map(|sh| shape_distance(sh, p))
                            .fold(f64::INFINITY, f64::min);
                        Some(GoalPlace {
                            reached: d == 0.0,
                            value: p,
                            distance: d,
                            lanelets: Vec::new(),
                        })
                    }
                };
                let v = GoalVerdict {
                    reached: false,
                    goal_state: g,
                    time_step: st.time_step,
                    time: GoalInterval::of(
                        st.time_step as f64,
                        (goal.time.0 as f64, goal.time.1 as f64),
                    ),
                    position,
                    velocity: goal.velocity.map(|iv| GoalInterval::of(st.velocity, iv)),
                    orientation: goal
                        .orientation
                        .map(|iv| GoalInterval::angle(st.orientation, iv)),
                };
                let all = v.missed().is_empty();
                if all {
                    return Some(GoalVerdict { reached: true, ..v });
                }
                if best.as_ref().is_none_or(|b| v.parts_met() >= b.parts_met()) {
                    best = Some(v);
                }
            }
        }
        best
    }

    /// [`Document::goal_verdict`] of a run of `scenario` with the log `log`, on the
    /// solution's time grid (the states `solution.xml` holds).
    pub fn goal_verdict_of_log(
        &self,
        scenario: &Scenario,
        log: &[LogRow],
        vehicle: &CrVehicle,
    ) -> Option<GoalVerdict> {
        let spec = self.solution_spec(CrModel::Ks, vehicle, scenario.plant.wheelbase);
        self.goal_verdict(&solution_states(&world_samples(log), &spec))
    }
}

/// The plant's states of a log as world samples (the closed loop runs in world coordinates:
/// `s, y, theta` of the plant are `x, y, psi`), times from the first row.
pub fn world_samples(log: &[LogRow]) -> Vec<WorldSample> {
    let t0 = log.first().map_or(0.0, |r| r.t);
    log.iter()
        .map(|r| WorldSample {
            t: r.t - t0,
            x: r.plant[idx::S],
            y: r.plant[idx::Y],
            psi: r.plant[idx::THETA],
            v: r.plant[idx::V],
            delta: r.plant[idx::DELTA],
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// Vehicles and solutions
// ---------------------------------------------------------------------------------------

/// A CommonRoad vehicle type: the parameters of commonroad-vehicle-models
/// (`parameters_vehicle<id>`) that mptrack uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrVehicle {
    /// The vehicle type id of CommonRoad's vehicle ids (`KS2`: 2).
    pub id: u8,
    /// The car the parameters come from.
    pub name: &'static str,
    /// Length `l` (m).
    pub length: f64,
    /// Width `w` (m).
    pub width: f64,
    /// Distance `a` from the centre of gravity to the front axle (m).
    pub a: f64,
    /// Distance `b` = `l_r` from the centre of gravity to the rear axle (m).
    pub b: f64,
    /// Largest steering angle (rad).
    pub max_steer: f64,
    /// Largest steering rate (rad/s).
    pub max_steer_rate: f64,
    /// Largest speed (m/s).
    pub max_speed: f64,
}

impl CrVehicle {
    /// The wheelbase `a + b` (m).
    pub fn wheelbase(&self) -> f64 {
        self.a + self.b
    }

    /// The vehicle of type `id` (1, 2 or 3).
    pub fn by_id(id: u8) -> Option<&'static CrVehicle> {
        VEHICLES.iter().find(|v| v.id == id)
    }
}

/// CommonRoad's passenger cars, from commonroad-vehicle-models 3.0.2
/// (`parameters/parameters_vehicle{1,2,3}.yaml`). Type 4, the truck, is a trailer model (KST)
/// and is not offered.
pub const VEHICLES: [CrVehicle; 3] = [
    CrVehicle {
        id: 1,
        name: "Ford Escort",
        length: 4.298,
        width: 1.674,
        a: 0.88392,
        b: 1.50876,
        max_steer: 0.91,
        max_steer_rate: 0.4,
        max_speed: 45.8,
    },
    CrVehicle {
        id: 2,
        name: "BMW 320i",
        length: 4.508,
        width: 1.61,
        a: 1.1561957064,
        b: 1.4227170936,
        max_steer: 1.066,
        max_steer_rate: 0.4,
        max_speed: 50.8,
    },
    CrVehicle {
        id: 3,
        name: "VW Vanagon",
        length: 4.569,
        width: 1.844,
        a: 1.1507916024,
        b: 1.3211363976,
        max_steer: 1.023,
        max_steer_rate: 0.4,
        max_speed: 41.7,
    },
];

/// The default vehicle: the BMW 320i (type 2).
pub const DEFAULT_VEHICLE: CrVehicle = VEHICLES[1];

/// The vehicle model of a solution's trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CrModel {
    /// Kinematic single track (`ksState`: position, steering angle, velocity, orientation).
    #[default]
    Ks,
    /// Single track (`stState`: KS's fields and yaw rate and slip angle).
    St,
}

impl CrModel {
    /// `KS` or `ST`, as in a vehicle id.
    pub fn as_str(&self) -> &'static str {
        match self {
            CrModel::Ks => "KS",
            CrModel::St => "ST",
        }
    }
}

/// The cost function id of the solutions: `SM1`, CommonRoad's smoothness cost (in
/// commonroad-drivability-checker's evaluation: 50 acceleration + 50 steering angle + 50
/// steering rate + 50 orientation offset + 20 velocity offset + 1 path length), the closest
/// of the standard ids to what the trajectory optimizer minimises. Every id is valid for KS
/// and ST; the id names how a solution is scored, it changes nothing in the trajectory.
pub const COST_FUNCTION: &str = "SM1";

/// One sample of the executed trajectory in world coordinates, at the rear axle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldSample {
    /// Time since the planning problem's initial state (s).
    pub t: f64,
    /// Rear-axle position (m).
    pub x: f64,
    /// Rear-axle position (m).
    pub y: f64,
    /// Heading `psi` (rad), world frame, continuous (not wrapped).
    pub psi: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Front-wheel steering angle of mptrack's plant (rad).
    pub delta: f64,
}

/// A state of the solution, at the centre of gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolutionState {
    /// Time step (the planning problem's initial time step + k).
    pub time_step: i64,
    /// CoG position (m).
    pub x: f64,
    /// CoG position (m).
    pub y: f64,
    /// Steering angle of the CommonRoad vehicle (rad).
    pub steering_angle: f64,
    /// Speed (m/s).
    pub velocity: f64,
    /// Orientation (rad).
    pub orientation: f64,
    /// Yaw rate (rad/s) (ST).
    pub yaw_rate: f64,
    /// Slip angle at the CoG (rad) (ST).
    pub slip_angle: f64,
}

/// What a solution is for.
#[derive(Debug, Clone, PartialEq)]
pub struct SolutionSpec {
    /// The scenario's `benchmarkID`.
    pub scenario_id: String,
    /// The planning problem's id.
    pub planning_problem_id: i64,
    /// `timeStepSize` (s).
    pub dt: f64,
    /// The planning problem's initial time step.
    pub initial_time_step: i64,
    /// The vehicle model of the states.
    pub model: CrModel,
    /// The vehicle.
    pub vehicle: CrVehicle,
    /// The wheelbase of the plant that produced the samples (m): the steering angle is
    /// converted to the CommonRoad vehicle's so that both turn on the same curvature.
    pub plant_wheelbase: f64,
}

/// Slack when counting time steps: `t_end / dt` is a ratio of decimal numbers whose rounding
/// must not drop the last step.
const STEP_SLACK: f64 = 1e-9;

/// The samples resampled on the scenario's time grid `t_k = k dt` (linear interpolation),
/// shifted from the rear axle to the centre of gravity, `k = 0 ..= floor(t_end / dt)`.
///
/// The steering angle is that of the CommonRoad vehicle on the same curvature,
/// `delta_cr = atan(L_cr / L tan delta)`; for ST the yaw rate and slip angle are the
/// kinematic ones, `psi' = v tan(delta_cr) / L_cr`, `beta = atan(l_r / L_cr tan delta_cr)`.
/// Samples must start at `t = 0` and increase in time; otherwise the result is empty.
pub fn solution_states(samples: &[WorldSample], spec: &SolutionSpec) -> Vec<SolutionState> {
    let Some(last) = samples.last() else {
        return Vec::new();
    };
    if samples[0].t.abs() > STEP_SLACK * spec.dt.max(1.0)
        || samples
            .windows(2)
            .any(|w| w[1].t.partial_cmp(&w[0].t) != Some(std::cmp::Ordering::Greater))
    {
        return Vec::new();
    }
    let steps = (last.t / spec.dt + STEP_SLACK).floor() as usize;
    let l_cr = spec.vehicle.wheelbase();
    let mut j = 0;
    (0..=steps)
        .map(|k| {
            let t = k as f64 * spec.dt;
            while j + 2 < samples.len() && samples[j + 1].t <= t {
                j += 1;
            }
            let (a, b) = if samples.len() == 1 {
                (samples[0], samples[0])
            } else {
                (samples[j], samples[j + 1])
            };
            let u = if b.t > a.t {
                ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let lerp = |p: f64, q: f64| p + u * (q - p);
            let psi = lerp(a.psi, b.psi);
            let v = lerp(a.v, b.v);
            let delta = lerp(a.delta, b.delta);
            let steering = (l_cr / spec.plant_wheelbase * delta.tan()).atan();
            let (sp, cp) = psi.sin_cos();
            SolutionState {
                time_step: spec.initial_time_step + k as i64,
                x: lerp(a.x, b.x) + spec.vehicle.b * cp,
                y: lerp(a.y, b.y) + spec.vehicle.b * sp,
                steering_angle: steering,
                velocity: v,
                orientation: psi,
                yaw_rate: v * steering.tan() / l_cr,
                slip_angle: (spec.vehicle.b / l_cr * steering.tan()).atan(),
            }
        })
        .collect()
}

/// The benchmark id of a solution: `<model><vehicle>:<cost>:<scenario id>:2020a`.
pub fn benchmark_id(spec: &SolutionSpec) -> String {
    format!(
        "{}{}:{COST_FUNCTION}:{}:2020a",
        spec.model.as_str(),
        spec.vehicle.id,
        spec.scenario_id
    )
}

/// The CommonRoad solution XML of the states (see docs/commonroad.md).
pub fn solution_xml(states: &[SolutionState], spec: &SolutionSpec) -> String {
    use std::fmt::Write;
    let (traj, st) = match spec.model {
        CrModel::Ks => ("ksTrajectory", "ksState"),
        CrModel::St => ("stTrajectory", "stState"),
    };
    let mut s = String::with_capacity(256 + states.len() * 320);
    let _ = writeln!(s, r#"<?xml version="1.0" encoding="utf-8"?>"#);
    let _ = writeln!(
        s,
        r#"<CommonRoadSolution benchmark_id="{}">"#,
        xml_escape(&benchmark_id(spec))
    );
    let _ = writeln!(
        s,
        r#"  <{traj} planningProblem="{}">"#,
        spec.planning_problem_id
    );
    for x in states {
        let _ = writeln!(s, "    <{st}>");
        let mut field = |name: &str, v: f64| {
            let _ = writeln!(s, "      <{name}>{v:?}</{name}>");
        };
        field("x", x.x);
        field("y", x.y);
        field("steeringAngle", x.steering_angle);
        field("velocity", x.velocity);
        field("orientation", x.orientation);
        if spec.model == CrModel::St {
            field("yawRate", x.yaw_rate);
            field("slipAngle", x.slip_angle);
        }
        let _ = writeln!(s, "      <time>{}</time>", x.time_step);
        let _ = writeln!(s, "    </{st}>");
    }
    let _ = writeln!(s, "  </{traj}>");
    let _ = writeln!(s, "</CommonRoadSolution>");
    s
}

fn xml_escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../../scenarios/commonroad/curved_lane_change.xml");

    /// The shipped file's coordinates have 4 decimals (commonroad-io's default precision):
    /// each is within half a unit of the last place of the exact value.
    const FILE_ROUNDING: f64 = 0.5e-4;

    /// A straight lanelet from x0 to x1 between y = lo and y = hi.
    fn lanelet_xml(id: i64, x0: f64, x1: f64, lo: f64, hi: f64, extra: &str) -> String {
        let b = |y: f64| {
            format!(
                "<point><x>{x0}</x><y>{y}</y></point><point><x>{}</x><y>{y}</y></point><point><x>{x1}</x><y>{y}</y></point>",
                0.5 * (x0 + x1)
            )
        };
        format!(
            "<lanelet id=\"{id}\"><leftBound>{}</leftBound><rightBound>{}</rightBound>{extra}</lanelet>\n",
            b(hi),
            b(lo)
        )
    }

    fn state_xml(t: i64, x: f64, y: f64, psi: f64, v: f64) -> String {
        format!(
            "<time><exact>{t}</exact></time><position><point><x>{x}</x><y>{y}</y></point></position>\
             <orientation><exact>{psi}</exact></orientation><velocity><exact>{v}</exact></velocity>"
        )
    }

    /// Two straight lanes of 3.5 m, two columns (0..100, 100..200 m): lane 0 = 1, 2; lane
    /// 1 = 3, 4. `obstacles` and `goal` are inserted as given.
    fn two_lanes(obstacles: &str, goal: &str) -> String {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n<commonRoad timeStepSize=\"0.1\" commonRoadVersion=\"2020a\" benchmarkID=\"ZAM_Test-1_1_T-1\">\n",
        );
        let adj = |l: Option<i64>, r: Option<i64>| {
            let mut e = String::new();
            if let Some(l) = l {
                e += &format!("<adjacentLeft ref=\"{l}\" drivingDir=\"same\"/>");
            }
            if let Some(r) = r {
                e += &format!("<adjacentRight ref=\"{r}\" drivingDir=\"same\"/>");
            }
            e
        };
        s += &lanelet_xml(
            1,
            0.0,
            100.0,
            0.0,
            3.5,
            &format!("<successor ref=\"2\"/>{}", adj(Some(3), None)),
        );
        s += &lanelet_xml(
            2,
            100.0,
            200.0,
            0.0,
            3.5,
            &format!("<predecessor ref=\"1\"/>{}", adj(Some(4), None)),
        );
        s += &lanelet_xml(
            3,
            0.0,
            100.0,
            3.5,
            7.0,
            &format!("<successor ref=\"4\"/>{}", adj(None, Some(1))),
        );
        s += &lanelet_xml(
            4,
            100.0,
            200.0,
            3.5,
            7.0,
            &format!("<predecessor ref=\"3\"/>{}", adj(None, Some(2))),
        );
        s += obstacles;
        s += &format!(
            "<planningProblem id=\"7\"><initialState>{}</initialState>{goal}</planningProblem>\n</commonRoad>\n",
            state_xml(0, 11.42, 1.75, 0.0, 20.0)
        );
        s
    }

    const GOAL_LANELET_4: &str = "<goalState><time><intervalStart>20</intervalStart><intervalEnd>80</intervalEnd></time>\
        <position><lanelet ref=\"4\"/></position></goalState>";

    fn err(text: &str) -> CommonRoadError {
        parse(text)
            .and_then(|d| d.road_layout().map(|_| d))
            .unwrap_err()
    }

    #[test]
    fn shipped_file_is_read() {
        let d = parse(SHIPPED).expect("the shipped scenario parses");
        assert_eq!(d.version, "2020a");
        assert_eq!(d.benchmark_id, "ZAM_CurvedLaneChange-1_1_T-1");
        assert_eq!(d.dt, 0.1);
        assert_eq!(d.lanelets.len(), 8);
        assert_eq!(d.obstacles.len(), 2);
        let van = &d.obstacles[0];
        assert!(!van.dynamic && van.kind == "parkedVehicle");
        assert_eq!((van.length, van.width), (5.5, 2.1));
        let car = &d.obstacles[1];
        assert!(car.dynamic && car.trajectory.len() == 250);
        assert_eq!(car.trajectory[0].time_step, 1);
        assert_eq!(car.trajectory[249].time_step, 250);
        let pp = &d.planning_problem;
        assert_eq!(pp.id, 1);
        assert_eq!(pp.initial.velocity, 20.0);
        // CoG = rear axle (10, 1.75) + l_r along +x.
        assert!((pp.initial.position[0] - (10.0 + DEFAULT_VEHICLE.b)).abs() <= FILE_ROUNDING);
        assert_eq!(pp.goals.len(), 1);
        assert_eq!(pp.goals[0].time, (50, 150));
        assert_eq!(pp.goals[0].velocity, Some((10.0, 30.0)));
        assert_eq!(pp.goals[0].position, GoalPosition::Lanelets(vec![7]));
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);

        let road = d.road_layout().expect("the road");
        let ids = |lane: &Vec<usize>| lane.iter().map(|&k| d.lanelets[k].id).collect::<Vec<_>>();
        assert_eq!(ids(&road.lanes[0]), [1, 2, 3, 4]);
        assert_eq!(ids(&road.lanes[1]), [5, 6, 7, 8]);
        // The width: the bounds are polylines of 2 m chords on R = 300 m (sagitta
        // 2^2 / (8 R) = 1.7 mm) with 4-decimal vertices.
        let sagitta = 2.0f64.powi(2) / (8.0 * 300.0);
        assert!(
            (road.lane_width - 3.5).abs() <= sagitta + 2.0 * FILE_ROUNDING,
            "{}",
            road.lane_width
        );
        // The reference line starts at the origin and has the four bounds' points, shared
        // ends once.
        assert_eq!(road.reference[0], [0.0, 0.0]);
        let n: usize = road.lanes[0]
            .iter()
            .map(|&k| d.lanelets[k].right.len())
            .sum();
        assert_eq!(road.reference.len(), n - 3);
    }

    #[test]
    fn adjacency_gives_lanes() {
        let d = parse(&two_lanes("", GOAL_LANELET_4)).unwrap();
        let road = d.road_layout().unwrap();
        assert_eq!(road.lanes, vec![vec![0, 1], vec![2, 3]]);
        assert_eq!(road.lane_width, 3.5);
        assert_eq!(
            road.reference,
            [
                [0.0, 0.0],
                [50.0, 0.0],
                [100.0, 0.0],
                [150.0, 0.0],
                [200.0, 0.0]
            ]
        );
        assert_eq!(road.lane_of_lanelet(3), Some(1));
        // The host in the left lane still finds lane 0 to its right.
        let text = two_lanes("", GOAL_LANELET_4).replace("<y>1.75</y>", "<y>5.25</y>");
        assert_eq!(
            parse(&text).unwrap().road_layout().unwrap().lanes[0],
            [0, 1]
        );
    }

    #[test]
    fn obstacles_are_read() {
        let obstacles = format!(
            "<staticObstacle id=\"30\"><type>parkedVehicle</type><shape><rectangle><length>5</length><width>2</width></rectangle></shape>\
             <initialState><time><exact>0</exact></time><position><point><x>80</x><y>1.2</y></point></position>\
             <orientation><exact>0.1</exact></orientation></initialState></staticObstacle>\n\
             <dynamicObstacle id=\"31\"><type>car</type><shape><circle><radius>1</radius></circle></shape>\
             <initialState>{}</initialState><trajectory><state>{}</state><state>{}</state></trajectory></dynamicObstacle>\n",
            state_xml(0, 30.0, 5.25, 0.0, 15.0),
            state_xml(1, 31.5, 5.25, 0.0, 15.0),
            state_xml(2, 33.0, 5.25, 0.0, 15.0)
        );
        let d = parse(&two_lanes(&obstacles, GOAL_LANELET_4)).unwrap();
        let (a, b) = (&d.obstacles[0], &d.obstacles[1]);
        assert_eq!((a.id, a.dynamic, a.length, a.width), (30, false, 5.0, 2.0));
        assert_eq!(a.initial.position, [80.0, 1.2]);
        assert_eq!((a.initial.orientation, a.initial.velocity), (0.1, 0.0));
        assert_eq!((b.id, b.dynamic, b.length, b.width), (31, true, 2.0, 2.0));
        assert_eq!(
            b.trajectory.iter().map(|s| s.time_step).collect::<Vec<_>>(),
            [1, 2]
        );
        assert_eq!(b.trajectory[1].position, [33.0, 5.25]);
        // The circle is approximated, and says so.
        assert_eq!(d.warnings.len(), 1);
        assert!(
            d.warnings[0].contains("bounding square"),
            "{}",
            d.warnings[0]
        );
    }

    /// A trajectory whose first state repeats the initial time step is read as commonroad-io
    /// reads it: the initial state holds at that step; a repeat later is still an error.
    #[test]
    fn a_repeated_initial_time_step_is_accepted() {
        let car = |first: &str, rest: &str| {
            format!(
                "<dynamicObstacle id=\"31\"><type>car</type><shape><rectangle><length>4.5</length>\
                 <width>1.8</width></rectangle></shape><initialState>{}</initialState>\
                 <trajectory><state>{first}</state><state>{rest}</state></trajectory></dynamicObstacle>\n",
                state_xml(0, 30.0, 5.25, 0.0, 15.0)
            )
        };
        let same = car(
            &state_xml(0, 30.0, 5.25, 0.0, 15.0),
            &state_xml(1, 31.5, 5.25, 0.0, 15.0),
        );
        let d = parse(&two_lanes(&same, GOAL_LANELET_4)).expect("a repeated step is read");
        let b = &d.obstacles[0];
        assert_eq!(
            b.trajectory.iter().map(|s| s.time_step).collect::<Vec<_>>(),
            [1]
        );
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);
        // A repeat with another pose: read, the initial state kept, and said.
        let other = car(
            &state_xml(0, 30.2, 5.25, 0.0, 15.0),
            &state_xml(1, 31.5, 5.25, 0.0, 15.0),
        );
        let d = parse(&two_lanes(&other, GOAL_LANELET_4)).expect("read");
        assert_eq!(d.obstacles[0].initial.position, [30.0, 5.25]);
        assert_eq!(d.obstacles[0].trajectory.len(), 1);
        assert_eq!(d.warnings.len(), 1, "{:?}", d.warnings);
        assert!(d.warnings[0].contains("repeats the initial time step 0"));
        // A step that repeats a trajectory state is still refused.
        let twice = car(
            &state_xml(1, 31.5, 5.25, 0.0, 15.0),
            &state_xml(1, 31.5, 5.25, 0.0, 15.0),
        );
        let e = err(&two_lanes(&twice, GOAL_LANELET_4));
        assert!(
            e.to_string()
                .contains("does not follow the previous one (1)"),
            "{e}"
        );
    }

    #[test]
    fn goal_shapes() {
        let g = "<goalState><time><intervalStart>5</intervalStart><intervalEnd>9</intervalEnd></time>\
                 <position><rectangle><length>10</length><width>3</width><orientation>0</orientation>\
                 <center><x>150</x><y>5.25</y></center></rectangle></position></goalState>";
        let d = parse(&two_lanes("", g)).unwrap();
        let goal = &d.planning_problem.goals[0];
        assert_eq!(goal.time, (5, 9));
        assert_eq!(goal.position, GoalPosition::Shape([150.0, 5.25]));
        assert_eq!(goal.velocity, None);
    }

    /// Each broken input gives an error naming the element and its line, never a panic.
    #[test]
    fn bad_input_is_named() {
        let ok = two_lanes("", GOAL_LANELET_4);
        let line_of = |text: &str, needle: &str| -> u32 {
            text[..text.find(needle).unwrap()].matches('\n').count() as u32 + 1
        };
        // Not well-formed.
        let e = err(&ok.replace("</lanelet>\n<lanelet id=\"2\"", "\n<lanelet id=\"2\""));
        assert_eq!(e.element, "xml");
        assert!(e.message.contains("not well-formed"), "{e}");
        // A missing attribute.
        let text = ok.replace("<lanelet id=\"3\">", "<lanelet>");
        let e = err(&text);
        assert_eq!(
            (e.element.as_str(), e.line),
            ("lanelet", line_of(&text, "<lanelet><left"))
        );
        assert!(e.message.contains("`id`"), "{e}");
        // A missing element.
        let e = err(&ok.replace("<velocity><exact>20</exact></velocity>", ""));
        assert_eq!(e.element, "initialState");
        assert!(e.message.contains("<velocity>"), "{e}");
        // Not a number.
        let e = err(&ok.replace("<x>11.42</x>", "<x>eleven</x>"));
        assert_eq!(e.element, "x");
        assert!(e.message.contains("`eleven`"), "{e}");
        // An unsupported shape.
        let poly = "<staticObstacle id=\"9\"><type>unknown</type><shape><polygon><point><x>0</x><y>0</y></point></polygon></shape>\
                    <initialState><time><exact>0</exact></time><position><point><x>80</x><y>1</y></point></position>\
                    <orientation><exact>0</exact></orientation></initialState></staticObstacle>\n";
        let e = err(&two_lanes(poly, GOAL_LANELET_4));
        assert_eq!(e.element, "polygon");
        assert!(e.message.contains("at least 3 distinct points"), "{e}");
        // Format 2018b.
        let e = err(&ok.replace("2020a", "2018b"));
        assert_eq!(e.element, "commonRoad");
        assert!(e.message.contains("2018b"), "{e}");
        // An uncertain initial state.
        let e = err(&ok.replace(
            "<orientation><exact>0</exact></orientation><velocity><exact>20</exact>",
            "<orientation><intervalStart>0</intervalStart><intervalEnd>0.1</intervalEnd></orientation><velocity><exact>20</exact>",
        ));
        assert_eq!(e.element, "orientation");
        // A time step that would overflow the arithmetic on it.
        let e = err(&ok.replace(
            "<time><exact>0</exact></time>",
            "<time><exact>-9223372036854775808</exact></time>",
        ));
        assert_eq!(e.element, "exact");
        assert!(e.message.contains("beyond the largest"), "{e}");
        // No planning problem.
        let text = ok[..ok.find("<planningProblem").unwrap()].to_string() + "</commonRoad>";
        assert!(err(&text).message.contains("no <planningProblem>"));
        // Not CommonRoad at all; empty; binary garbage.
        assert!(err("<root/>").message.contains("not <commonRoad>"));
        assert_eq!(err("").element, "xml");
        assert_eq!(err("\u{0}\u{1}<").element, "xml");
    }

    #[test]
    fn unsupported_networks_are_refused() {
        let ok = two_lanes("", GOAL_LANELET_4);
        // Branching: lanelet 1 with two successors.
        let e = err(&ok.replace(
            "<successor ref=\"2\"/>",
            "<successor ref=\"2\"/><successor ref=\"4\"/>",
        ));
        assert_eq!(e.element, "lanelet");
        assert!(e.message.contains("branching"), "{e}");
        // A lane of another width: lanelet 4 is 4.5 m wide.
        let text = ok.replace(
            "<y>7</y></point><point><x>150</x><y>7</y></point><point><x>200</x><y>7</y>",
            "<y>8</y></point><point><x>150</x><y>8</y></point><point><x>200</x><y>8</y>",
        );
        let e = err(&text);
        assert!(e.message.contains("different widths"), "{e}");
        // A lane that ends: lanelet 2 has no left neighbour.
        let e = err(&ok.replace(
            "<predecessor ref=\"1\"/><adjacentLeft ref=\"4\" drivingDir=\"same\"/>",
            "<predecessor ref=\"1\"/>",
        ));
        assert!(e.message.contains("lane count"), "{e}");
        // A reference to a lanelet that does not exist.
        let e = err(&ok.replace("<successor ref=\"2\"/>", "<successor ref=\"99\"/>"));
        assert!(e.message.contains("lanelet 99"), "{e}");
        // The host off the road.
        let e = err(&ok.replace("<y>1.75</y>", "<y>-5</y>"));
        assert_eq!(e.element, "planningProblem");
    }

    #[test]
    fn caps_are_enforced() {
        let big = " ".repeat(MAX_XML_BYTES + 1);
        assert!(err(&big).message.contains("bytes"));
        let mut many = String::new();
        for k in 0..=MAX_OBSTACLES {
            many += &format!(
                "<staticObstacle id=\"{}\"><type>unknown</type><shape><rectangle><length>1</length><width>1</width></rectangle></shape>\
                 <initialState><time><exact>0</exact></time><position><point><x>1</x><y>1</y></point></position>\
                 <orientation><exact>0</exact></orientation></initialState></staticObstacle>",
                1000 + k
            );
        }
        assert!(
            err(&two_lanes(&many, GOAL_LANELET_4))
                .message
                .contains("obstacles")
        );
    }

    fn spec(model: CrModel) -> SolutionSpec {
        SolutionSpec {
            scenario_id: "ZAM_Test-1_1_T-1".into(),
            planning_problem_id: 7,
            dt: 0.1,
            initial_time_step: 3,
            model,
            vehicle: DEFAULT_VEHICLE,
            plant_wheelbase: DEFAULT_VEHICLE.wheelbase(),
        }
    }

    /// Interpolating a straight, constant-speed drive is exact to rounding: the positions
    /// are a few hundred metres, so a few ulps of that.
    const GRID_TOL: f64 = 1e-9;

    #[test]
    fn solution_states_lie_on_the_grid_at_the_cog() {
        // A straight drive at 20 m/s along psi = 0.3, logged every 0.03 s (not a divisor
        // of the 0.1 s step) for 2.0 s.
        let psi: f64 = 0.3;
        let samples: Vec<WorldSample> = (0..=66)
            .map(|k| {
                let t = k as f64 * 0.03;
                WorldSample {
                    t,
                    x: 5.0 + 20.0 * t * psi.cos(),
                    y: -2.0 + 20.0 * t * psi.sin(),
                    psi,
                    v: 20.0,
                    delta: 0.0,
                }
            })
            .collect();
        let s = spec(CrModel::Ks);
        let states = solution_states(&samples, &s);
        // 1.98 s of log: steps 0..=19.
        assert_eq!(states.len(), 20);
        for (k, x) in states.iter().enumerate() {
            let t = k as f64 * 0.1;
            assert_eq!(x.time_step, 3 + k as i64);
            let (xr, yr) = (5.0 + 20.0 * t * psi.cos(), -2.0 + 20.0 * t * psi.sin());
            assert!((x.x - (xr + DEFAULT_VEHICLE.b * psi.cos())).abs() < GRID_TOL);
            assert!((x.y - (yr + DEFAULT_VEHICLE.b * psi.sin())).abs() < GRID_TOL);
            assert_eq!(
                (x.orientation, x.velocity, x.steering_angle),
                (psi, 20.0, 0.0)
            );
        }
        let xml = solution_xml(&states, &s);
        let doc = roxmltree::Document::parse(&xml).expect("well-formed");
        let root = doc.root_element();
        assert_eq!(
            root.attribute("benchmark_id"),
            Some("KS2:SM1:ZAM_Test-1_1_T-1:2020a")
        );
        let traj = child(root, "ksTrajectory").expect("ksTrajectory");
        assert_eq!(traj.attribute("planningProblem"), Some("7"));
        let first = child(traj, "ksState").unwrap();
        let names: Vec<&str> = first
            .children()
            .filter(|c| c.is_element())
            .map(|c| c.tag_name().name())
            .collect();
        assert_eq!(
            names,
            ["x", "y", "steeringAngle", "velocity", "orientation", "time"]
        );
        assert_eq!(text(child(first, "time").unwrap()), "3");
        // Numbers round-trip exactly.
        assert_eq!(number(child(first, "x").unwrap()).unwrap(), states[0].x);
        assert_eq!(children(traj, "ksState").count(), 20);
    }

    #[test]
    fn st_states_carry_the_kinematic_yaw_rate_and_slip() {
        // A plant of wheelbase 2.8 m on a circle of curvature kappa = tan(0.05) / 2.8.
        let l = 2.8;
        let delta: f64 = 0.05;
        let samples = [0.0, 0.1].map(|t| WorldSample {
            t,
            x: 0.0,
            y: 0.0,
            psi: 0.0,
            v: 10.0,
            delta,
        });
        let mut s = spec(CrModel::St);
        s.plant_wheelbase = l;
        let st = solution_states(&samples, &s);
        let kappa = delta.tan() / l;
        let l_cr = DEFAULT_VEHICLE.wheelbase();
        assert!((st[0].steering_angle.tan() / l_cr - kappa).abs() < GRID_TOL);
        assert!((st[0].yaw_rate - 10.0 * kappa).abs() < GRID_TOL);
        assert!((st[0].slip_angle.tan() - DEFAULT_VEHICLE.b * kappa).abs() < GRID_TOL);
        let xml = solution_xml(&st, &s);
        assert!(xml.contains("<stTrajectory planningProblem=\"7\">") && xml.contains("<yawRate>"));
        assert!(xml.contains("ST2:SM1:"));
        // Unordered samples give nothing rather than a wrong trajectory.
        assert!(solution_states(&[samples[1], samples[0]], &s).is_empty());
    }

    /// Positions through the reference line's Frenet frame: the straight test road is the
    /// x axis, so the frame is exact to rounding of a few hundred metres.
    const FRAME_TOL: f64 = 1e-9;

    #[test]
    fn two_lanes_map_onto_a_scenario() {
        let obstacles = format!(
            "<staticObstacle id=\"30\"><type>parkedVehicle</type><shape><rectangle><length>5</length><width>2</width></rectangle></shape>\
             <initialState><time><exact>0</exact></time><position><point><x>80</x><y>1.2</y></point></position>\
             <orientation><exact>0.1</exact></orientation></initialState></staticObstacle>\n\
             <dynamicObstacle id=\"31\"><type>car</type><shape><rectangle><length>4</length><width>1.8</width></rectangle></shape>\
             <initialState>{}</initialState><trajectory><state>{}</state></trajectory></dynamicObstacle>\n",
            state_xml(0, 30.0, 5.25, 0.0, 15.0),
            state_xml(1, 31.5, 5.25, 0.0, 15.0),
        );
        let d = parse(&two_lanes(&obstacles, GOAL_LANELET_4)).unwrap();
        let m = d.to_scenario(&DEFAULT_VEHICLE).unwrap();
        let sc = &m.scenario;
        let road = sc.road.as_ref().unwrap();
        assert_eq!(
            (road.lanes, road.lane_width, road.speed_limit),
            (2, 3.5, 20.0)
        );
        assert_eq!(road.points.len(), 5);
        // The host: CoG at x = 11.42, the rear axle l_r behind it.
        let host = sc.host.as_ref().unwrap();
        assert!((host.state[0] - (11.42 - DEFAULT_VEHICLE.b)).abs() < FRAME_TOL);
        assert!((host.state[1] - 1.75).abs() < FRAME_TOL);
        assert_eq!((host.state[2], host.state[3]), (0.0, 20.0));
        assert_eq!((host.length, host.width), (4.508, 1.61));
        assert!((host.rear_overhang - (0.5 * 4.508 - DEFAULT_VEHICLE.b)).abs() < FRAME_TOL);
        assert_eq!(sc.vehicle.wheelbase, DEFAULT_VEHICLE.wheelbase());
        assert_eq!(sc.plant.wheelbase, DEFAULT_VEHICLE.wheelbase());
        assert_eq!(sc.planner.wheelbase, DEFAULT_VEHICLE.wheelbase());
        assert_eq!(sc.plant.max_steer_rate, 0.4);
        // The goal: lanelet 4 is lane 1; its time interval ends at step 80 = 8 s, the run
        // one step later.
        assert_eq!(sc.planner.target_lane, Some(1));
        assert!((sc.simulation.duration - 8.1).abs() < FRAME_TOL);
        assert!(sc.planner.horizon >= 8.0 + 5.0);
        // The obstacles.
        let (van, car) = (&sc.actors[0], &sc.actors[1]);
        assert_eq!(van.name, "parkedVehicle_30");
        assert!((van.s - 80.0).abs() < FRAME_TOL && (van.y - 1.2).abs() < FRAME_TOL);
        assert!((van.heading - 0.1).abs() < FRAME_TOL);
        assert_eq!((van.speed, van.length, van.width), (0.0, 5.0, 2.0));
        assert!(van.trajectory.is_empty());
        assert_eq!(car.name, "car_31");
        // Its two states, then on at 15 m/s along its heading (0) for the longest run.
        let tau = crate::sim::MAX_DURATION;
        assert_eq!(
            car.trajectory,
            [
                [0.0, 30.0, 5.25, 0.0, 15.0],
                [0.1, 31.5, 5.25, 0.0, 15.0],
                [0.1 + tau, 31.5 + 15.0 * tau, 5.25, 0.0, 15.0]
            ]
        );
        assert!(m.warnings.is_empty(), "{:?}", m.warnings);

        // Another vehicle: the Ford Escort's size and l_r.
        let v1 = CrVehicle::by_id(1).unwrap();
        let m1 = d.to_scenario(v1).unwrap();
        let h1 = m1.scenario.host.unwrap();
        assert!((h1.state[0] - (11.42 - v1.b)).abs() < FRAME_TOL);
        assert_eq!((h1.length, h1.width), (v1.length, v1.width));
        assert!(CrVehicle::by_id(4).is_none());
    }

    #[test]
    fn goals_give_the_target_lane() {
        let with_goal = |g: &str| two_lanes("", g);
        let rect = |y: f64| {
            format!(
                "<goalState><time><intervalStart>5</intervalStart><intervalEnd>90</intervalEnd></time>\
                 <position><rectangle><length>10</length><width>3</width><center><x>150</x><y>{y}</y></center></rectangle></position></goalState>"
            )
        };
        let lane = |g: &str| {
            parse(&with_goal(g))
                .unwrap()
                .to_scenario(&DEFAULT_VEHICLE)
                .map(|m| (m.scenario.planner.target_lane, m.warnings))
        };
        assert_eq!(lane(&rect(5.0)).unwrap().0, Some(1));
        // In the host's lane: no change is forced, and a warning says so.
        let (t, w) = lane(&rect(1.0)).unwrap();
        assert_eq!(t, None);
        assert!(w[0].contains("own lane"), "{w:?}");
        // Off the road.
        let e = lane(&rect(12.0)).unwrap_err();
        assert_eq!(e.element, "goalState");
        assert!(e.message.contains("off the road"), "{e}");
        // Lanelets on two lanes.
        let two = GOAL_LANELET_4.replace(
            "<lanelet ref=\"4\"/>",
            "<lanelet ref=\"4\"/><lanelet ref=\"1\"/>",
        );
        assert!(lane(&two).unwrap_err().message.contains("lanes 1 and 0"));
        // Velocity: the initial 20 m/s clamped into [10, 15].
        let slow = GOAL_LANELET_4.replace(
            "<position>",
            "<velocity><intervalStart>10</intervalStart><intervalEnd>15</intervalEnd></velocity><position>",
        );
        let d = parse(&with_goal(&slow)).unwrap();
        assert_eq!(
            d.to_scenario(&DEFAULT_VEHICLE)
                .unwrap()
                .scenario
                .road
                .unwrap()
                .speed_limit,
            15.0
        );
        // A stop is not a drive.
        let stop = slow.replace(
            "<intervalStart>10</intervalStart><intervalEnd>15</intervalEnd>",
            "<exact>0</exact>",
        );
        assert!(lane(&stop).unwrap_err().message.contains("not stops"));
    }

    #[test]
    fn an_oncoming_goal_and_road_furniture_are_refused() {
        // Lanelet 5: an oncoming lane left of lane 1's second lanelet.
        let ok = two_lanes("", GOAL_LANELET_4);
        let oncoming = lanelet_xml(
            5,
            200.0,
            100.0,
            10.5,
            7.0,
            "<adjacentLeft ref=\"4\" drivingDir=\"opposite\"/>",
        );
        let with5 = ok
            .replace(
                "<predecessor ref=\"3\"/><adjacentRight ref=\"2\" drivingDir=\"same\"/>",
                "<predecessor ref=\"3\"/><adjacentLeft ref=\"5\" drivingDir=\"opposite\"/><adjacentRight ref=\"2\" drivingDir=\"same\"/>",
            )
            .replace("<planningProblem", &format!("{oncoming}<planningProblem"));
        let m = parse(&with5)
            .unwrap()
            .to_scenario(&DEFAULT_VEHICLE)
            .unwrap();
        assert_eq!(m.scenario.road.unwrap().lanes, 2);
        assert!(
            m.warnings
                .iter()
                .any(|w| w.contains("lanelets 5 are not on the host's road")),
            "{:?}",
            m.warnings
        );
        let e = parse(&with5.replace("<lanelet ref=\"4\"/>", "<lanelet ref=\"5\"/>"))
            .unwrap()
            .to_scenario(&DEFAULT_VEHICLE)
            .unwrap_err();
        assert!(e.message.contains("opposite direction"), "{e}");
        // A traffic light on the road.
        let light = ok.replace(
            "<successor ref=\"2\"/>",
            "<successor ref=\"2\"/><trafficLightRef ref=\"50\"/>",
        );
        let e = parse(&light)
            .unwrap()
            .to_scenario(&DEFAULT_VEHICLE)
            .unwrap_err();
        assert_eq!(e.element, "lanelet");
        assert!(e.message.contains("traffic light 50"), "{e}");
        // A stop line.
        let stop = ok.replace(
            "<successor ref=\"2\"/>",
            "<successor ref=\"2\"/><stopLine><point><x>90</x><y>0</y></point><point><x>90</x><y>3.5</y></point><lineMarking>solid</lineMarking></stopLine>",
        );
        // ... is not on the chain road: the road becomes the route's corridor, and a
        // warning says that the host does not stop at it.
        let m = parse(&stop).unwrap().to_scenario(&DEFAULT_VEHICLE).unwrap();
        assert!(
            m.warnings
                .iter()
                .any(|w| w.contains("stop line") && w.contains("route's corridor")),
            "{:?}",
            m.warnings
        );
        assert!(
            m.warnings
                .iter()
                .any(|w| w.contains("lanelets 1 have stop lines")),
            "{:?}",
            m.warnings
        );
        // An intersection over a road lanelet: the route crosses it, with a warning.
        let inter = ok.replace(
            "<planningProblem",
            "<intersection id=\"60\"><incoming id=\"61\"><incomingLanelet ref=\"4\"/></incoming></intersection>\n<planningProblem",
        );
        let m = parse(&inter)
            .unwrap()
            .to_scenario(&DEFAULT_VEHICLE)
            .unwrap();
        assert!(
            m.warnings
                .iter()
                .any(|w| w.contains("crosses intersection 60 on lanelets 4")),
            "{:?}",
            m.warnings
        );
    }

    #[test]
    fn branching_networks_map_onto_the_route_corridor() {
        // Lanelet 1 also leads to 5, an exit turning right from x = 100: the chain is
        // refused, the route to the goal lanelet 4 changes lanes once (1 -> 3 -> 4 or
        // 1 -> 2 -> 4) and the corridor is one lane of 3.5 m.
        let exit = lanelet_xml(5, 100.0, 160.0, -20.0, -16.5, "<predecessor ref=\"1\"/>");
        let text = two_lanes("", GOAL_LANELET_4)
            .replace(
                "<successor ref=\"2\"/>",
                "<successor ref=\"2\"/><successor ref=\"5\"/>",
            )
            .replace("<planningProblem", &format!("{exit}<planningProblem"));
        let d = parse(&text).unwrap();
        assert!(d.road_layout().unwrap_err().message.contains("branching"));
        let rr = d.route_road(20.0, 8.0).unwrap();
        let ids: Vec<i64> = rr
            .route
            .lanelets
            .iter()
            .map(|&k| d.lanelets[k].id)
            .collect();
        assert_eq!(rr.route.lane_changes(), 1, "{ids:?}");
        assert_eq!(ids[0], 1);
        assert_eq!(*ids.last().unwrap(), 4);
        assert!((rr.width - 3.5).abs() < 1e-9);
        let m = d.to_scenario(&DEFAULT_VEHICLE).unwrap();
        let road = m.scenario.road.as_ref().unwrap();
        assert_eq!((road.lanes, road.lane_width), (1, rr.width));
        assert_eq!(m.scenario.planner.target_lane, None);
        // The host starts on the corridor's centre line, 1.75 m left of its right edge.
        let host = m.scenario.host.as_ref().unwrap();
        assert!((host.state[1] - 1.75).abs() < 0.05, "{:?}", host.state);
        // A goal on the exit: the route takes the branch.
        let e = parse(&text.replace("<lanelet ref=\"4\"/>", "<lanelet ref=\"5\"/>"))
            .unwrap()
            .route_road(20.0, 8.0)
            .map(|r| r.route.lanelets.len());
        assert_eq!(e, Ok(2));
    }

    /// The shipped scenario through the biarc reference line: its vertices are on the exact
    /// road to 4 decimals and the biarcs through points of a circle are that circle, so
    /// Frenet positions are exact to the file's rounding except near the two junctions of
    /// straight and arc, where the biarcs round the curvature step off: 1 cm covers both.
    const SHIPPED_FRAME_TOL: f64 = 0.01;

    #[test]
    fn shipped_file_maps_onto_a_scenario() {
        let d = parse(SHIPPED).unwrap();
        let m = d.to_scenario(&DEFAULT_VEHICLE).unwrap();
        assert!(m.warnings.is_empty(), "{:?}", m.warnings);
        let sc = &m.scenario;
        let road = sc.road.as_ref().unwrap();
        assert_eq!(road.lanes, 2);
        assert!((road.lane_width - 3.5).abs() < SHIPPED_FRAME_TOL);
        let host = sc.host.unwrap();
        assert!(
            (host.state[0] - 10.0).abs() < SHIPPED_FRAME_TOL,
            "{:?}",
            host.state
        );
        assert!((host.state[1] - 1.75).abs() < SHIPPED_FRAME_TOL);
        assert!(host.state[2].abs() < SHIPPED_FRAME_TOL);
        assert_eq!(sc.planner.target_lane, Some(1));
        assert!((sc.simulation.duration - 15.1).abs() < FRAME_TOL);
        let van = &sc.actors[0];
        assert!(
            (van.s - 150.0).abs() < SHIPPED_FRAME_TOL && (van.y - 1.2).abs() < SHIPPED_FRAME_TOL
        );
        assert!(van.heading.abs() < SHIPPED_FRAME_TOL);
        // The car's 251 states, then one row that drives it on past its last state.
        let car = &sc.actors[1];
        assert_eq!(car.trajectory.len(), 252);
        assert!((car.trajectory[250][0] - 25.0).abs() < FRAME_TOL);
        assert!((car.trajectory[251][0] - (25.0 + crate::sim::MAX_DURATION)).abs() < FRAME_TOL);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Cut or corrupted files give errors, never panics: a prefix of a valid file, and
        /// a valid file with one character replaced (digits into letters, signs, dots...).
        #[test]
        fn broken_files_never_panic(cut in 0.0..1.0f64, at in 0.0..1.0f64, c in proptest::char::any()) {
            let ok = two_lanes(
                &format!(
                    "<dynamicObstacle id=\"31\"><type>car</type><shape><rectangle><length>4</length><width>1.8</width></rectangle></shape>\
                     <initialState>{}</initialState><trajectory><state>{}</state></trajectory></dynamicObstacle>\n",
                    state_xml(0, 30.0, 5.25, 0.0, 15.0),
                    state_xml(1, 31.5, 5.25, 0.0, 15.0)
                ),
                GOAL_LANELET_4,
            );
            let chars: Vec<char> = ok.chars().collect();
            let prefix: String = chars[..(cut * chars.len() as f64) as usize].iter().collect();
            let mut changed = chars.clone();
            let k = ((at * chars.len() as f64) as usize).min(chars.len() - 1);
            changed[k] = c;
            let changed: String = changed.into_iter().collect();
            for text in [prefix, changed] {
                if let Ok(d) = parse(&text) {
                    let _ = d.to_scenario(&DEFAULT_VEHICLE);
                }
            }
        }
    }

    // -----------------------------------------------------------------------------------
    // Obstacles as CommonRoad defines them

    /// Positions computed by hand agree with the mapping to this (m).
    const GEOM_TOL: f64 = 1e-9;

    fn static_xml(id: i64, shape: &str, x: f64, y: f64, psi: f64) -> String {
        format!(
            "<staticObstacle id=\"{id}\"><type>unknown</type><shape>{shape}</shape>\
             <initialState><time><exact>0</exact></time><position><point><x>{x}</x><y>{y}</y></point></position>\
             <orientation><exact>{psi}</exact></orientation></initialState></staticObstacle>\n"
        )
    }

    fn mapped(obstacles: &str, options: &MapOptions) -> Result<Mapped> {
        parse(&two_lanes(obstacles, GOAL_LANELET_4))?.to_scenario_with(&DEFAULT_VEHICLE, options)
    }

    fn pts(p: &[(f64, f64)]) -> String {
        p.iter()
            .map(|(x, y)| format!("<point><x>{x}</x><y>{y}</y></point>"))
            .collect()
    }

    /// The world centre of an actor at time t on the straight two-lane road (where road and
    /// world frames agree).
    fn centre(m: &Mapped, i: usize, t: f64) -> Footprint {
        let line = m
            .scenario
            .road
            .as_ref()
            .unwrap()
            .try_reference_line()
            .unwrap();
        m.scenario.actors[i].footprint_at(&line, t)
    }

    #[test]
    fn every_shape_keeps_its_own_geometry() {
        // A rectangle off the obstacle's position and turned against it: obstacle at
        // (80, 1.2) heading 0.5, rectangle centred at (1, 0.5) of its frame, turned 0.25.
        let rect = "<rectangle><length>4</length><width>2</width><orientation>0.25</orientation>\
                    <center><x>1</x><y>0.5</y></center></rectangle>";
        let m = mapped(
            &static_xml(40, rect, 80.0, 1.2, 0.5),
            &MapOptions::default(),
        )
        .unwrap();
        let fp = centre(&m, 0, 0.0);
        let (s5, c5) = 0.5f64.sin_cos();
        let want = (80.0 + 1.0 * c5 - 0.5 * s5, 1.2 + 1.0 * s5 + 0.5 * c5);
        assert!(
            (fp.center.0 - want.0).abs() < GEOM_TOL && (fp.center.1 - want.1).abs() < GEOM_TOL,
            "{fp:?}"
        );
        assert!((fp.heading - 0.75).abs() < GEOM_TOL);
        assert_eq!((fp.length, fp.width), (4.0, 2.0));

        // A four-point polygon that is a rectangle: one actor, exactly it. The square
        // (70..74) x (0.5..2.5), closed (first point repeated).
        let sq = format!(
            "<polygon>{}</polygon>",
            pts(&[
                (70.0, 0.5),
                (74.0, 0.5),
                (74.0, 2.5),
                (70.0, 2.5),
                (70.0, 0.5)
            ])
        );
        let m = mapped(&static_xml(41, &sq, 0.0, 0.0, 0.0), &MapOptions::default()).unwrap();
        assert_eq!(m.scenario.actors.len(), 1);
        let fp = centre(&m, 0, 0.0);
        assert!((fp.center.0 - 72.0).abs() < GEOM_TOL && (fp.center.1 - 1.5).abs() < GEOM_TOL);
        assert!((fp.length - 4.0).abs() < GEOM_TOL && (fp.width - 2.0).abs() < GEOM_TOL);

        // A triangle: one strip per edge. The clearance of a point to the strips is its
        // distance to the nearest edge less half the strip width.
        let tri = format!(
            "<polygon>{}</polygon>",
            pts(&[(60.0, 1.0), (66.0, 1.0), (60.0, 3.0)])
        );
        let m = mapped(&static_xml(42, &tri, 0.0, 0.0, 0.0), &MapOptions::default()).unwrap();
        let names: Vec<&str> = m.scenario.actors.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(names, ["unknown_42.0", "unknown_42.1", "unknown_42.2"]);
        // A 1 mm square at (63, 4): its distance to the hypotenuse (60,3)-(66,1), by hand:
        // the line x + 3y = 69 is |63 + 12 - 69| / sqrt(10) away.
        let probe = Footprint {
            center: (63.0, 4.0),
            heading: 0.0,
            length: 1e-3,
            width: 1e-3,
        };
        let d = (0..3)
            .map(|i| crate::road::distance(&probe, &centre(&m, i, 0.0)))
            .fold(f64::INFINITY, f64::min);
        let want = 6.0 / 10f64.sqrt() - 0.5 * POLYGON_EDGE_WIDTH;
        // The probe's half diagonal bounds what its size changes.
        assert!((d - want).abs() <= 1e-3, "{d} vs {want}");

        // A shape group: a rectangle and a circle, each its own actor; the circle is its
        // bounding square, with a warning.
        let group = "<shapeGroup><rectangle><length>2</length><width>1</width></rectangle>\
                     <circle><radius>0.5</radius><center><x>3</x><y>0</y></center></circle></shapeGroup>";
        let text = two_lanes(&static_xml(43, group, 90.0, 1.75, 0.0), GOAL_LANELET_4);
        let d = parse(&text).unwrap();
        assert!(
            d.warnings.iter().any(|w| w.contains("bounding square")),
            "{:?}",
            d.warnings
        );
        let m = d.to_scenario(&DEFAULT_VEHICLE).unwrap();
        assert_eq!(m.scenario.actors.len(), 2);
        let c = centre(&m, 1, 0.0);
        assert!((c.center.0 - 93.0).abs() < GEOM_TOL && (c.length, c.width) == (1.0, 1.0));

        // A 160 m road boundary: two pieces of 80 m, end to end, under the 100 m cap.
        let long = "<rectangle><length>160</length><width>0.5</width></rectangle>";
        let m = mapped(
            &static_xml(44, long, 100.0, -1.0, 0.0),
            &MapOptions::default(),
        )
        .unwrap();
        assert_eq!(m.scenario.actors.len(), 2);
        let (a, b) = (centre(&m, 0, 0.0), centre(&m, 1, 0.0));
        assert!((a.center.0 - 60.0).abs() < GEOM_TOL && (b.center.0 - 140.0).abs() < GEOM_TOL);
        assert!((a.length - 80.0).abs() < GEOM_TOL && (a.width - 0.5).abs() < GEOM_TOL);
        // Beyond the shape cap: an error naming it.
        let huge = format!(
            "<rectangle><length>{}</length><width>1</width></rectangle>",
            2.0 * MAX_SHAPE_SIZE
        );
        let e = mapped(
            &static_xml(45, &huge, 100.0, -1.0, 0.0),
            &MapOptions::default(),
        )
        .unwrap_err();
        assert_eq!(e.element, "length");
    }

    /// A car whose trajectory ends at time step 2 (0.2 s) at (33, 5.25), heading 0.1 rad,
    /// 15 m/s.
    fn ending_car() -> String {
        format!(
            "<dynamicObstacle id=\"31\"><type>car</type><shape><rectangle><length>4</length><width>1.8</width></rectangle></shape>\
             <initialState>{}</initialState><trajectory><state>{}</state><state>{}</state></trajectory></dynamicObstacle>\n",
            state_xml(0, 30.0, 5.25, 0.1, 15.0),
            state_xml(1, 31.5, 5.25, 0.1, 15.0),
            state_xml(2, 33.0, 5.25, 0.1, 15.0)
        )
    }

    #[test]
    fn a_trajectory_that_ends_drives_on_or_holds() {
        let m = mapped(&ending_car(), &MapOptions::default()).unwrap();
        // 3 s after its last state it is 45 m further along its heading.
        let fp = centre(&m, 0, 3.2);
        let want = (33.0 + 45.0 * 0.1f64.cos(), 5.25 + 45.0 * 0.1f64.sin());
        assert!(
            (fp.center.0 - want.0).abs() < 1e-6 && (fp.center.1 - want.1).abs() < 1e-6,
            "{fp:?}"
        );
        assert!((fp.heading - 0.1).abs() < GEOM_TOL);
        let hold = MapOptions {
            after_trajectory: AfterTrajectory::Hold,
            ..MapOptions::default()
        };
        let m = mapped(&ending_car(), &hold).unwrap();
        let fp = centre(&m, 0, 3.2);
        assert_eq!(fp.center, (33.0, 5.25));
        assert_eq!(m.scenario.actors[0].trajectory.len(), 3);
    }

    #[test]
    fn a_set_based_prediction_is_an_actor_through_its_occupancies() {
        // Two occupancies: at step 1 the box (60..66) x (4..6), over steps [2, 3] the box
        // (62..70) x (3.8..6.2), as polygons. The actor is the larger box size (8 x 2.4)
        // through their centres.
        let occ = |t: &str, x0: f64, x1: f64, y0: f64, y1: f64| {
            format!(
                "<occupancy><shape><polygon>{}</polygon></shape><time>{t}</time></occupancy>",
                pts(&[(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            )
        };
        let text = format!(
            "<dynamicObstacle id=\"99\"><type>car</type><shape><rectangle><length>4.5</length><width>2</width></rectangle></shape>\
             <initialState>{}</initialState><occupancySet>{}{}</occupancySet></dynamicObstacle>\n",
            state_xml(0, 62.0, 5.0, 0.0, 10.0),
            occ("<exact>1</exact>", 60.0, 66.0, 4.0, 6.0),
            occ(
                "<intervalStart>2</intervalStart><intervalEnd>3</intervalEnd>",
                62.0,
                70.0,
                3.8,
                6.2
            ),
        );
        let hold = MapOptions {
            after_trajectory: AfterTrajectory::Hold,
            ..MapOptions::default()
        };
        let m = mapped(&text, &hold).unwrap();
        let a = &m.scenario.actors[0];
        assert_eq!(a.name, "car_99");
        assert!((a.length - 8.0).abs() < GEOM_TOL && (a.width - 2.4).abs() < GEOM_TOL);
        let t: Vec<f64> = a.trajectory.iter().map(|r| r[0]).collect();
        assert_eq!(t.len(), 3);
        for (got, want) in t.iter().zip([0.1, 0.2, 0.3]) {
            assert!((got - want).abs() < GEOM_TOL);
        }
        for (r, (x, y)) in a
            .trajectory
            .iter()
            .zip([(63.0, 5.0), (66.0, 5.0), (66.0, 5.0)])
        {
            assert!(
                (r[1] - x).abs() < GEOM_TOL && (r[2] - y).abs() < GEOM_TOL,
                "{r:?}"
            );
            assert!(r[3].abs() < GEOM_TOL);
        }
        // Driving on: from the last centre at the last speed between centres (0 here,
        // standing over [2, 3]), so no row is added.
        let m = mapped(&text, &MapOptions::default()).unwrap();
        assert_eq!(m.scenario.actors[0].trajectory.len(), 3);
    }

    #[test]
    fn an_obstacle_on_the_host_at_the_start_is_named_or_dropped() {
        // The host's CoG is at (11.42, 1.75); a car of 4 x 1.8 centred 1 m ahead of it.
        let car = format!(
            "<dynamicObstacle id=\"77\"><type>car</type><shape><rectangle><length>4</length><width>1.8</width></rectangle></shape>\
             <initialState>{}</initialState><trajectory><state>{}</state></trajectory></dynamicObstacle>\n",
            state_xml(0, 12.42, 1.75, 0.0, 20.0),
            state_xml(1, 14.42, 1.75, 0.0, 20.0)
        );
        let e = mapped(&car, &MapOptions::default()).unwrap_err();
        assert_eq!(e.element, "dynamicObstacle");
        assert!(
            e.message
                .contains("obstacle 77 (`car_77`) overlaps the host at the start"),
            "{e}"
        );
        // The shared area by hand: along x the host spans 11.42 -+ 2.254, the car
        // 12.42 -+ 2; across, 1.61 and 1.8 wide, both centred on 1.75.
        let dx = (11.42f64 + 2.254).min(14.42) - (11.42f64 - 2.254).max(10.42);
        let area = dx * 1.61;
        assert!(e.message.contains(&format!("share {area:.2} m^2")), "{e}");
        let drop = MapOptions {
            drop_overlapping: true,
            ..MapOptions::default()
        };
        let m = mapped(&car, &drop).unwrap();
        assert!(m.scenario.actors.is_empty());
        assert!(
            m.warnings
                .iter()
                .any(|w| w.contains("obstacle 77") && w.contains("dropped")),
            "{:?}",
            m.warnings
        );
        // One that only appears later is no overlap at the start.
        let later = car
            .replace("<time><exact>0</exact>", "<time><exact>5</exact>")
            .replace("<time><exact>1</exact>", "<time><exact>6</exact>");
        assert_eq!(
            mapped(&later, &MapOptions::default())
                .unwrap()
                .scenario
                .actors
                .len(),
            1
        );
    }

    #[test]
    fn several_planning_problems_are_refused_by_name() {
        let text = two_lanes("", GOAL_LANELET_4).replace(
            "</commonRoad>",
            &format!(
                "<planningProblem id=\"8\"><initialState>{}</initialState>{GOAL_LANELET_4}</planningProblem>\n</commonRoad>",
                state_xml(0, 20.0, 1.75, 0.0, 20.0)
            ),
        );
        let e = parse(&text).unwrap_err();
        assert_eq!(e.element, "planningProblem");
        assert!(e.message.contains("2 planning problems (ids 7, 8)"), "{e}");
    }

    // -----------------------------------------------------------------------------------
    // The goal

    fn state_at(k: i64, x: f64, y: f64, v: f64, psi: f64) -> SolutionState {
        SolutionState {
            time_step: k,
            x,
            y,
            steering_angle: 0.0,
            velocity: v,
            orientation: psi,
            yaw_rate: 0.0,
            slip_angle: 0.0,
        }
    }

    #[test]
    fn goal_parts_each_get_a_verdict() {
        // Lanelet 4 (x 100..200, y 3.5..7), steps 20..80, 10..30 m/s, orientation -0.2..0.2.
        let goal = "<goalState><time><intervalStart>20</intervalStart><intervalEnd>80</intervalEnd></time>\
            <position><lanelet ref=\"4\"/></position><velocity><intervalStart>10</intervalStart><intervalEnd>30</intervalEnd></velocity>\
            <orientation><intervalStart>-0.2</intervalStart><intervalEnd>0.2</intervalEnd></orientation></goalState>";
        let d = parse(&two_lanes("", goal)).unwrap();
        // Reached at step 60, in lanelet 4 at 20 m/s heading 0.1 (and 2 pi later, the
        // same angle).
        let states = [
            state_at(10, 50.0, 1.75, 20.0, 0.0),
            state_at(60, 150.0, 5.0, 20.0, 0.1 + std::f64::consts::TAU),
        ];
        let v = d.goal_verdict(&states).unwrap();
        assert!(v.reached && v.missed().is_empty(), "{v:?}");
        assert_eq!(v.time_step, 60);
        let p = v.position.as_ref().unwrap();
        assert_eq!(
            (p.reached, p.distance, p.lanelets.as_slice()),
            (true, 0.0, &[4][..])
        );
        // Missed: in time and place but at 35 m/s; and one in the right lane at 20 m/s,
        // 1.5 m right of lanelet 4 (y = 2 vs its right bound 3.5).
        let states = [
            state_at(60, 150.0, 5.0, 35.0, 0.0),
            state_at(61, 150.0, 2.0, 20.0, 0.0),
        ];
        let v = d.goal_verdict(&states).unwrap();
        assert!(!v.reached);
        // Both states meet three of four parts: the later one is judged.
        assert_eq!(v.time_step, 61);
        let p = v.position.as_ref().unwrap();
        assert!(!p.reached && (p.distance - 1.5).abs() < GEOM_TOL, "{p:?}");
        assert!(v.velocity.unwrap().reached && v.orientation.unwrap().reached);
        assert_eq!(v.missed().len(), 1, "{:?}", v.missed());
        // A shape goal: the circle of radius 2 around (150, 5.25), speed 0..0.5.
        let circle = "<goalState><time><intervalStart>20</intervalStart><intervalEnd>80</intervalEnd></time>\
            <position><circle><radius>2</radius><center><x>150</x><y>5.25</y></center></circle></position>\
            <velocity><intervalStart>0</intervalStart><intervalEnd>0.5</intervalEnd></velocity></goalState>";
        let d = parse(&two_lanes("", circle)).unwrap();
        let v = d
            .goal_verdict(&[state_at(30, 155.0, 5.25, 3.0, 0.0)])
            .unwrap();
        assert!(!v.reached);
        assert!((v.position.as_ref().unwrap().distance - 3.0).abs() < GEOM_TOL);
        assert_eq!(v.velocity.unwrap().value, 3.0);
        assert!(v.orientation.is_none());
        assert_eq!(v.velocity.unwrap().interval, [0.0, 0.5]);
        assert!(d.goal_verdict(&[]).is_none());
    }

    #[test]
    fn a_goal_in_the_host_lane_makes_the_plan_return_to_it() {
        let own = GOAL_LANELET_4.replace("ref=\"4\"", "ref=\"2\"");
        let m = parse(&two_lanes("", &own))
            .unwrap()
            .to_scenario(&DEFAULT_VEHICLE)
            .unwrap();
        assert_eq!(m.scenario.planner.target_lane, None);
        assert!(m.scenario.planner.return_to_lane);
        // With 60 parked cars (beside the road, y = -20 m) the returns would exceed the
        // planner's work cap: the plan keeps the single changes, and says so.
        let many: String = (0..60)
            .map(|k| {
                static_xml(
                    500 + k,
                    "<rectangle><length>4</length><width>2</width></rectangle>",
                    3.0 * k as f64,
                    -20.0,
                    0.0,
                )
            })
            .collect();
        let m = parse(&two_lanes(&many, &own))
            .unwrap()
            .to_scenario(&DEFAULT_VEHICLE)
            .unwrap();
        assert!(!m.scenario.planner.return_to_lane);
        let mut with_return = m.scenario.planner;
        with_return.return_to_lane = true;
        assert!(with_return.check_work(60).is_err());
        assert!(
            m.warnings.iter().any(|w| w.contains("MAX_PLANNER_WORK")),
            "{:?}",
            m.warnings
        );
    }
}
