//! The goal verdict: how the solution states meet the planning problem's goal states, as
//! CommonRoad's solution checker decides it, each part with its value and interval.

use super::Point;
use super::read::{CrShape, Document, GoalPosition, shape_vertices};
use super::solution::{CrModel, CrVehicle, SolutionState, solution_states, world_samples};
use crate::lanelet_graph::polygon_contains;
use crate::lanelet_graph::{dist, project};
use crate::scenario::Scenario;
use crate::sim::LogRow;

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
    project(p, &closed).0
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

#[cfg(test)]
mod tests {
    use super::super::fixtures::*;
    use super::*;
    use crate::commonroad::*;

    /// Distances computed by hand agree with the verdict to this (m).
    const GEOM_TOL: f64 = 1e-9;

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
}
