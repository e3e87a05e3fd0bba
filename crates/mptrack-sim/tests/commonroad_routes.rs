//! The lanelet graph, the route and the route corridor's reference line on real CommonRoad
//! maps (tests/data/commonroad, copied unchanged from CommonRoad's public repositories; see
//! MANIFEST.tsv there): properties checked against the raw lanelets of the file, not the
//! graph.

use mptrack_sim::commonroad::{self, DEFAULT_VEHICLE, Document, DrivingDir, Lanelet};
use mptrack_sim::road::ReferenceLine;
use mptrack_sim::route::{Step, discrete_curvature};

const MOABIT: &str = include_str!("data/commonroad/DEU_Moabit-4_1_T-1.xml");
const US101: &str = include_str!("data/commonroad/USA_US101-4_1_T-1.xml");

fn len(p: &[[f64; 2]]) -> f64 {
    p.windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

/// Even-odd point-in-polygon of a lanelet's outline (right bound, left bound reversed).
fn inside(l: &Lanelet, p: [f64; 2]) -> bool {
    let ring: Vec<[f64; 2]> = l.right.iter().chain(l.left.iter().rev()).copied().collect();
    let mut c = false;
    for i in 0..ring.len() {
        let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
        {
            c = !c;
        }
    }
    c
}

fn by_id(d: &Document, id: i64) -> &Lanelet {
    d.lanelets.iter().find(|l| l.id == id).expect("a lanelet")
}

/// Every step of the route is an edge of the file: a successor (named on either side) or a
/// same-direction neighbour.
fn check_steps(d: &Document, ids: &[i64], steps: &[Step]) {
    for i in 1..ids.len() {
        let (a, b) = (by_id(d, ids[i - 1]), by_id(d, ids[i]));
        let ok = match steps[i] {
            Step::Follow => a.successors.contains(&b.id) || b.predecessors.contains(&a.id),
            Step::ChangeLeft => a.adjacent_left == Some((b.id, DrivingDir::Same)),
            Step::ChangeRight => a.adjacent_right == Some((b.id, DrivingDir::Same)),
            Step::Start => false,
        };
        assert!(ok, "step {i}: {} -> {} ({:?})", a.id, b.id, steps[i]);
    }
}

/// A lanelet's centreline length against the mean of its two bounds' lengths: equal for
/// bounds that are offsets of one curve; 2 % covers the recorded maps' uneven bounds.
const CENTRE_LENGTH_TOL: f64 = 0.02;

fn dt_duration(d: &Document) -> f64 {
    let pp = &d.planning_problem;
    (pp.goals[0].time.1 - pp.initial.time_step) as f64 * d.dt
}

#[test]
fn moabit_route_goes_straight_ahead_from_the_host() {
    let d = commonroad::parse(MOABIT).unwrap();
    // Refused before: lanelet 108700 has 3 successors.
    assert!(
        d.road_layout()
            .unwrap_err()
            .message
            .contains("3 successors")
    );
    let pp = &d.planning_problem;
    let v = pp.initial.velocity;
    let rr = d.route_road(v, dt_duration(&d)).unwrap();
    let ids: Vec<i64> = rr
        .route
        .lanelets
        .iter()
        .map(|&k| rr.graph.nodes[k].id)
        .collect();
    check_steps(&d, &ids, &rr.route.steps);
    // No goal position: no lane changes, and the host's lanelet contains its position.
    assert_eq!(rr.route.lane_changes(), 0);
    assert!(inside(by_id(&d, ids[rr.route.host]), pp.initial.position));
    // The route's length is the sum of its lanelets' lengths (one per column here).
    let want: f64 = ids
        .iter()
        .map(|&id| {
            let l = by_id(&d, id);
            0.5 * (len(&l.left) + len(&l.right))
        })
        .sum();
    let got = rr.route.length(&rr.graph);
    assert!(
        (got - want).abs() <= CENTRE_LENGTH_TOL * want,
        "{got} vs {want}"
    );
    // Long enough for the run (v T + 100 m ahead) unless the network ends.
    let last = by_id(&d, *ids.last().unwrap());
    if !last.successors.is_empty() {
        assert!(got >= v * dt_duration(&d) + commonroad::ROUTE_MARGIN);
    }
    // Straight ahead: each successor is the one of least heading change among the
    // alternatives, so the route turns by less than 90 degrees between lanelets.
    let heading = |p: &[[f64; 2]], end: bool| {
        let (a, b) = if end {
            (p[p.len() - 2], p[p.len() - 1])
        } else {
            (p[0], p[1])
        };
        (b[1] - a[1]).atan2(b[0] - a[0])
    };
    for w in ids.windows(2) {
        let (a, b) = (by_id(&d, w[0]), by_id(&d, w[1]));
        let turn = (heading(&b.right, false) - heading(&a.right, true)).sin_cos();
        assert!(turn.1 > 0.0, "{} -> {} turns back", a.id, b.id);
    }
    // The whole scenario maps, on the corridor.
    let m = d.to_scenario(&DEFAULT_VEHICLE).unwrap();
    let road = m.scenario.road.unwrap();
    assert_eq!(road.lanes, 1);
    assert!(m.warnings.iter().any(|w| w.contains("route's corridor")));
}

#[test]
fn us101_corridor_takes_the_kinks_out() {
    let d = commonroad::parse(US101).unwrap();
    // Refused before: lanes of different widths.
    assert!(
        d.road_layout()
            .unwrap_err()
            .message
            .contains("different widths")
    );
    let pp = &d.planning_problem;
    let v = pp.initial.velocity;
    let rr = d.route_road(v, dt_duration(&d)).unwrap();
    let ids: Vec<i64> = rr
        .route
        .lanelets
        .iter()
        .map(|&k| rr.graph.nodes[k].id)
        .collect();
    check_steps(&d, &ids, &rr.route.steps);
    assert!(inside(by_id(&d, ids[rr.route.host]), pp.initial.position));
    // The goal is a rectangle: its centre lies in the goal lanelet.
    let commonroad::GoalPosition::Shape(c) = pp.goals[0].position.clone() else {
        panic!("a shape goal");
    };
    let g = rr.route.goal.expect("a goal");
    assert!(inside(by_id(&d, ids[g]), c));
    // The old reader's reference line, the right bound of the rightmost lane's chain
    // joined, through biarcs turns tightly (uneven vertices and joins: the "6.6 m
    // radius"); the corridor's reference line is within the smoothing target.
    let mut k = by_id(&d, ids[rr.route.host]);
    while let Some((r, DrivingDir::Same)) = k.adjacent_right {
        k = by_id(&d, r);
    }
    while let [p] = k.predecessors[..] {
        k = by_id(&d, p);
    }
    let mut chain = vec![k];
    while let [n] = k.successors[..] {
        k = by_id(&d, n);
        chain.push(k);
    }
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for l in &chain {
        for p in &l.right {
            if pts
                .last()
                .is_none_or(|q| (q.0 - p[0]).hypot(q.1 - p[1]) > 0.01)
            {
                pts.push((p[0], p[1]));
            }
        }
    }
    let raw_line = ReferenceLine::from_points(&pts).unwrap();
    let k_raw = raw_line.max_abs_curvature(0.0, raw_line.length());
    let line = ReferenceLine::from_points(
        &rr.road
            .points
            .iter()
            .map(|p| (p[0], p[1]))
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let k = line.max_abs_curvature(0.0, line.length());
    let k_centre = discrete_curvature(&rr.centre)
        .iter()
        .fold(0.0f64, |a, x| a.max(x.abs()));
    // Resampled evenly (every 1 m, out every 2 m) and smoothed to at most
    // min(ROUTE_LATERAL_ACCEL / v^2, ROUTE_MAX_CURVATURE), the centre's discrete
    // curvature is within that target; the right edge w/2 to its right within
    // kappa / (1 - kappa w / 2) of it (the biarcs through the evenly spaced points add no
    // more than the points' own turn, checked against the raw line's).
    let v_des = d
        .to_scenario(&DEFAULT_VEHICLE)
        .unwrap()
        .scenario
        .road
        .unwrap()
        .speed_limit;
    let target =
        (commonroad::ROUTE_LATERAL_ACCEL / (v_des * v_des)).min(commonroad::ROUTE_MAX_CURVATURE);
    assert!(k_centre <= target, "centre {k_centre} > {target}");
    let k_edge_bound = target / (1.0 - 0.5 * target * rr.width);
    assert!(k <= k_edge_bound, "edge {k} > {k_edge_bound}");
    assert!(k_raw > 2.0 * k, "raw {k_raw}, corridor {k}");
    // The smoothed centre stays within ROUTE_MAX_SHIFT of the route lanelets' centrelines:
    // every point lies inside one of the route's lanelets.
    // (The two ends lie on the outline, where the even-odd test may go either way.)
    for p in &rr.centre[1..rr.centre.len() - 1] {
        assert!(
            ids.iter().any(|&id| inside(by_id(&d, id), *p)),
            "{p:?} off the route"
        );
    }
    // The whole scenario maps.
    let m = d.to_scenario(&DEFAULT_VEHICLE).unwrap();
    assert_eq!(m.scenario.road.unwrap().lanes, 1);
}
