//! The mapping of a [`Document`] onto an mptrack [`Scenario`]: the road (a chain of
//! lanelets, [`RoadLayout`], or the route's corridor, [`RouteRoad`]), the host, the obstacles
//! as actors (their shapes cut into rectangle pieces) and the planner's target lane
//! ([`Mapped`]).

use std::collections::{HashMap, HashSet};

use super::read::{
    CrShape, CrState, Document, Goal, GoalPosition, Lanelet, Obstacle, bounding_box, shape_vertices,
};
use super::solution::CrVehicle;
use super::{
    CommonRoadError, DrivingDir, JOIN_TOL, LANE_WIDTH_TOL, MAX_COORDINATE, POLYGON_EDGE_WIDTH,
    Point, RECTANGLE_TOL, Result,
};
use crate::lanelet_graph::{LaneletGraph, LaneletSpec, polygon_contains};
use crate::lanelet_graph::{dist, project};
use crate::road::{Actor, Footprint, HostParams, ReferenceLine, RoadParams};
use crate::route::{Route, RouteGoal, RouteSettings, SmoothSettings, host_lanelet, route, smooth};
use crate::scenario::Scenario;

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
                let d: Vec<f64> = l.left.iter().map(|&p| project(p, &l.right).0).collect();
                let lo = d.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = d.iter().copied().fold(0.0, f64::max);
                (k, lo, hi)
            })
            .collect();
        let (mut sum, mut count) = (0.0, 0usize);
        for &k in lanes.iter().flatten() {
            let l = &self.lanelets[k];
            for &p in &l.left {
                sum += project(p, &l.right).0;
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

#[cfg(test)]
mod tests {
    use super::super::fixtures::*;
    use super::*;
    use crate::commonroad::*;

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
