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
//!
//! # Files
//!
//! `read` (the XML into a [`Document`]), `map` (a [`Document`] onto the road and a
//! [`Scenario`]), `goal` (the goal verdict), `solution` (the vehicles and `solution.xml`);
//! distances to polylines are [`crate::lanelet_graph`]'s. This file holds the caps, the error
//! type and the re-exports; every item is used as `commonroad::X`.
//!
//! [`Scenario`]: crate::scenario::Scenario
//! [`Actor`]: crate::road::Actor

use std::fmt;

use roxmltree::Node;

#[cfg(test)]
mod fixtures;
mod goal;
mod map;
mod read;
mod solution;

pub use goal::{GoalInterval, GoalPlace, GoalVerdict};
pub use map::{
    AfterTrajectory, MapOptions, Mapped, ROUTE_LATERAL_ACCEL, ROUTE_MARGIN, ROUTE_MAX_CURVATURE,
    ROUTE_MAX_SHIFT, RoadLayout, RouteRoad,
};
pub use read::{
    CrShape, CrState, Document, Goal, GoalPosition, Lanelet, Obstacle, Occupancy, PlanningProblem,
    TrafficSign, parse,
};
pub use solution::{
    COST_FUNCTION, CrModel, CrVehicle, DEFAULT_VEHICLE, SolutionSpec, SolutionState, VEHICLES,
    WorldSample, benchmark_id, solution_states, solution_xml, world_samples,
};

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

/// A point (m), world coordinates.
pub type Point = [f64; 2];

pub use crate::lanelet_graph::DrivingDir;
