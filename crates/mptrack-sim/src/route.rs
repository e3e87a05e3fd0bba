//! A lane-level route through a [`LaneletGraph`] and the smooth path along it.
//!
//! # The route
//!
//! The route is a shortest path (Dijkstra) from the host's lanelet to a goal over two kinds
//! of edges:
//!
//! ```text
//! k -> j  (j a successor of k):                   cost (1 - f_k) L_k
//! k -> j  (j the same-direction left/right neighbour of k):   cost c_lc
//! ```
//!
//! with `L_k` the centreline length of `k`, `f_k` the fraction of `k` already behind the
//! host (its projection onto `k`'s centreline, for the host's lanelet and the lanelets
//! beside it reached by lane changes; 0 for all others) and `c_lc` the lane-change cost
//! ([`RouteSettings::lane_change_cost`], m). Opposite-direction neighbours are no edges.
//! The goal is reached on entering a goal lanelet: one of the goal's lanelets, or one of the
//! lanelets under the goal's position. Ties are broken by the lower lanelet index, so the
//! route is deterministic.
//!
//! Without a goal position the route goes *straight ahead*: from each lanelet to the
//! successor whose start heading is closest to the lanelet's end heading, without lane
//! changes. After the goal the route continues straight ahead in the same way until it
//! reaches [`RouteSettings::min_length`] ahead of the host (or the network ends), so the
//! run can drive past the goal; before the host it is extended by straight-behind
//! predecessors over [`RouteSettings::back_length`].
//!
//! # The path
//!
//! The route's lanelets are grouped in *columns*: a lanelet entered by succession opens a
//! column, one entered by a lane change joins the column of the lanelet it changes from.
//! In a column `[K_0, .., K_m]` the path moves from centreline to centreline: with all
//! centrelines resampled at the same `N` fractions `u_i` (`N` from the longest), part `j`
//! of the column's fraction range (from `f` to 1, cut in `m` equal parts) blends
//!
//! ```text
//! p(u) = (1 - sigma(t)) c_{K_j}(u) + sigma(t) c_{K_{j+1}}(u),  sigma(t) = 3 t^2 - 2 t^3
//! ```
//!
//! with `t` the fraction of the part covered. The columns' polylines are joined and then
//! [`smooth`]ed.
//!
//! All lengths in metres, angles in radians.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::lanelet_graph::{LaneletGraph, Point, polyline_length, project, resample};
use mptrack::error::{SettingsError, finite, positive};

/// Most lanelets of a route (beyond that the network is taken to be looping).
pub const MAX_ROUTE_LANELETS: usize = 10_000;

/// How a lanelet of the route was entered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// The first lanelet (behind the host, or the host's own).
    Start,
    /// By succession from the previous lanelet.
    Follow,
    /// By a lane change to the left neighbour of the previous lanelet.
    ChangeLeft,
    /// By a lane change to the right neighbour of the previous lanelet.
    ChangeRight,
}

/// Where the route goes.
#[derive(Debug, Clone, PartialEq)]
pub enum RouteGoal {
    /// No goal position: straight ahead.
    Anywhere,
    /// Any of these lanelets (indices into the graph).
    Lanelets(Vec<usize>),
    /// The lanelets under this point (m).
    Position(Point),
}

/// Settings of the route search and its extension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteSettings {
    /// Lane-change cost `c_lc` (m of driving). Default 20.
    pub lane_change_cost: f64,
    /// Length of the route ahead of the host, at least (m), when the network has it.
    /// Default 300.
    pub min_length: f64,
    /// Length of the route behind the host, at most (m). Default 50.
    pub back_length: f64,
}

impl Default for RouteSettings {
    fn default() -> Self {
        Self {
            lane_change_cost: 20.0,
            min_length: 300.0,
            back_length: 50.0,
        }
    }
}

impl RouteSettings {
    /// Checks that the lengths are finite and positive (the back length may be 0).
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("route.lane_change_cost", self.lane_change_cost)?;
        positive("route.min_length", self.min_length)?;
        finite("route.back_length", self.back_length)?;
        if self.back_length < 0.0 {
            return Err(SettingsError::new(
                "route.back_length",
                format!("must be >= 0, got {}", self.back_length),
            ));
        }
        Ok(())
    }
}

/// A route: lanelet indices in driving order, how each was entered.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// Lanelet indices (into the graph).
    pub lanelets: Vec<usize>,
    /// How each was entered (`steps[0]` is [`Step::Start`]).
    pub steps: Vec<Step>,
    /// Position in `lanelets` of the host's lanelet.
    pub host: usize,
    /// Position in `lanelets` of the goal lanelet (the last one the search entered); `None`
    /// for [`RouteGoal::Anywhere`].
    pub goal: Option<usize>,
    /// The host's fraction `f` along its lanelet.
    pub host_fraction: f64,
}

/// Why no route was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RouteError {
    /// What went wrong, naming the host's lanelet and the goal.
    pub message: String,
}

impl std::fmt::Display for RouteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for RouteError {}

#[derive(PartialEq)]
struct Item(f64, usize);
impl Eq for Item {}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on cost, then on index.
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).floor()
}

fn end_heading(g: &LaneletGraph, k: usize) -> f64 {
    let c = &g.nodes[k].centre;
    let (a, b) = (c[c.len() - 2], c[c.len() - 1]);
    (b[1] - a[1]).atan2(b[0] - a[0])
}

fn start_heading(g: &LaneletGraph, k: usize) -> f64 {
    let c = &g.nodes[k].centre;
    (c[1][1] - c[0][1]).atan2(c[1][0] - c[0][0])
}

/// The successor of `k` that goes on most straight (least heading change), if any.
pub fn straight_successor(g: &LaneletGraph, k: usize) -> Option<usize> {
    let h = end_heading(g, k);
    g.nodes[k].successors.iter().copied().min_by(|&a, &b| {
        let d = |j| wrap(start_heading(g, j) - h).abs();
        d(a).total_cmp(&d(b)).then(a.cmp(&b))
    })
}

/// The predecessor of `k` that comes in most straight, if any.
pub fn straight_predecessor(g: &LaneletGraph, k: usize) -> Option<usize> {
    let h = start_heading(g, k);
    g.nodes[k].predecessors.iter().copied().min_by(|&a, &b| {
        let d = |j| wrap(end_heading(g, j) - h).abs();
        d(a).total_cmp(&d(b)).then(a.cmp(&b))
    })
}

/// The host's lanelet: of the lanelets containing `p`, the one whose centreline heading
/// at the host's projection is closest to `heading`; `None` if no lanelet contains `p`.
pub fn host_lanelet(g: &LaneletGraph, p: Point, heading: f64) -> Option<usize> {
    g.containing(p).into_iter().min_by(|&a, &b| {
        let d = |k: usize| {
            let (_, s) = project(p, &g.nodes[k].centre);
            wrap(g.nodes[k].heading_at(s) - heading).abs()
        };
        d(a).total_cmp(&d(b)).then(a.cmp(&b))
    })
}

/// The fraction of lanelet `k` behind the point `p` (its projection onto the centreline).
pub fn fraction_along(g: &LaneletGraph, k: usize, p: Point) -> f64 {
    let n = &g.nodes[k];
    if n.length > 0.0 {
        (project(p, &n.centre).1 / n.length).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The route from the host at `p` on lanelet `start` to `goal` (see the module doc).
pub fn route(
    g: &LaneletGraph,
    start: usize,
    p: Point,
    goal: &RouteGoal,
    settings: &RouteSettings,
) -> Result<Route, RouteError> {
    let n = g.nodes.len();
    let host_id = g.nodes[start].id;
    let f0 = fraction_along(g, start, p);
    // The host's column: the lanelets beside the start reached by lane changes.
    let mut frac = vec![0.0; n];
    let mut seen = vec![false; n];
    for right in [false, true] {
        let mut side = Some(start);
        while let Some(k) = side {
            seen[k] = true;
            frac[k] = fraction_along(g, k, p);
            let next = if right {
                g.right_same(k)
            } else {
                g.left_same(k)
            };
            side = next.filter(|&j| !seen[j]);
        }
    }
    let goals: Vec<usize> = match goal {
        RouteGoal::Anywhere => Vec::new(),
        RouteGoal::Lanelets(v) => v.clone(),
        RouteGoal::Position(q) => {
            let v = g.containing(*q);
            if v.is_empty() {
                return Err(RouteError {
                    message: format!(
                        "the goal position ({}, {}) is on no lanelet: no route from the host's \
                         lanelet {host_id}",
                        q[0], q[1]
                    ),
                });
            }
            v
        }
    };
    let mut ahead: Vec<(usize, Step)> = vec![(start, Step::Start)];
    let mut goal_pos = None;
    if !goals.is_empty() {
        let mut cost = vec![f64::INFINITY; n];
        let mut prev: Vec<Option<(usize, Step)>> = vec![None; n];
        let mut heap = BinaryHeap::new();
        cost[start] = 0.0;
        heap.push(Item(0.0, start));
        let mut reached = None;
        while let Some(Item(c, k)) = heap.pop() {
            if c > cost[k] {
                continue;
            }
            if goals.contains(&k) {
                reached = Some(k);
                break;
            }
            let node = &g.nodes[k];
            let follow = (1.0 - frac[k]) * node.length;
            let edges = node
                .successors
                .iter()
                .map(|&j| (j, follow, Step::Follow))
                .chain(
                    g.left_same(k)
                        .map(|j| (j, settings.lane_change_cost, Step::ChangeLeft)),
                )
                .chain(
                    g.right_same(k)
                        .map(|j| (j, settings.lane_change_cost, Step::ChangeRight)),
                );
            for (j, w, step) in edges {
                if c + w < cost[j] {
                    cost[j] = c + w;
                    prev[j] = Some((k, step));
                    heap.push(Item(c + w, j));
                }
            }
        }
        let Some(end) = reached else {
            let ids: Vec<String> = goals.iter().map(|&k| g.nodes[k].id.to_string()).collect();
            return Err(RouteError {
                message: format!(
                    "no route from the host's lanelet {host_id} to the goal lanelet{} {} over \
                     successors and same-direction neighbours",
                    if ids.len() > 1 { "s" } else { "" },
                    ids.join(", ")
                ),
            });
        };
        let mut back = vec![];
        let mut k = end;
        while let Some((j, step)) = prev[k] {
            back.push((k, step));
            k = j;
        }
        back.reverse();
        ahead.extend(back);
        goal_pos = Some(ahead.len() - 1);
    }
    // Straight ahead to the minimum length.
    let mut length = route_length_ahead(g, &ahead, f0);
    let mut last = ahead.last().expect("start").0;
    while length < settings.min_length && ahead.len() < MAX_ROUTE_LANELETS {
        let Some(j) = straight_successor(g, last) else {
            break;
        };
        if ahead.iter().any(|&(k, _)| k == j) {
            break; // a loop
        }
        ahead.push((j, Step::Follow));
        length += g.nodes[j].length;
        last = j;
    }
    // Straight behind.
    let mut behind = Vec::new();
    let mut back_len = f0 * g.nodes[start].length;
    let mut first = start;
    while back_len < settings.back_length && behind.len() < MAX_ROUTE_LANELETS {
        let Some(j) = straight_predecessor(g, first) else {
            break;
        };
        if j == start || behind.contains(&j) || ahead.iter().any(|&(k, _)| k == j) {
            break;
        }
        behind.push(j);
        back_len += g.nodes[j].length;
        first = j;
    }
    behind.reverse();
    let nb = behind.len();
    let mut lanelets: Vec<usize> = behind;
    let mut steps = vec![Step::Follow; nb];
    for (k, s) in ahead {
        lanelets.push(k);
        steps.push(s);
    }
    steps[0] = Step::Start;
    if nb > 0 {
        steps[nb] = Step::Follow;
    }
    Ok(Route {
        lanelets,
        steps,
        host: nb,
        goal: goal_pos.map(|i| i + nb),
        host_fraction: f0,
    })
}

/// Length of the route ahead of the host: the rest of each column's last lanelet.
fn route_length_ahead(g: &LaneletGraph, ahead: &[(usize, Step)], f0: f64) -> f64 {
    let mut len = 0.0;
    for (i, &(k, _)) in ahead.iter().enumerate() {
        let column_ends = ahead
            .get(i + 1)
            .is_none_or(|&(_, next)| next == Step::Follow);
        if column_ends {
            len += g.nodes[k].length;
        }
    }
    (len - f0 * g.nodes[ahead[0].0].length).max(0.0)
}

impl Route {
    /// The columns (see the module doc): per column, the lanelet indices in the order
    /// driven.
    pub fn columns(&self) -> Vec<Vec<usize>> {
        let mut cols: Vec<Vec<usize>> = Vec::new();
        for (&k, &s) in self.lanelets.iter().zip(&self.steps) {
            match s {
                Step::Start | Step::Follow => cols.push(vec![k]),
                Step::ChangeLeft | Step::ChangeRight => cols.last_mut().expect("a start").push(k),
            }
        }
        cols
    }

    /// The column index of the host.
    pub fn host_column(&self) -> usize {
        self.steps[..=self.host]
            .iter()
            .filter(|s| matches!(s, Step::Start | Step::Follow))
            .count()
            - 1
    }

    /// Length along the route (m): the sum of the lengths of each column's last lanelet.
    pub fn length(&self, g: &LaneletGraph) -> f64 {
        self.columns()
            .iter()
            .map(|c| g.nodes[*c.last().expect("non-empty")].length)
            .sum()
    }

    /// The number of lane changes.
    pub fn lane_changes(&self) -> usize {
        self.steps
            .iter()
            .filter(|s| matches!(s, Step::ChangeLeft | Step::ChangeRight))
            .count()
    }

    /// The raw path of the route (see the module doc): the columns' blended centrelines,
    /// joined (m).
    pub fn raw_path(&self, g: &LaneletGraph) -> Vec<Point> {
        let host_col = self.host_column();
        let mut out: Vec<Point> = Vec::new();
        for (ci, col) in self.columns().iter().enumerate() {
            let m = col
                .iter()
                .map(|&k| g.nodes[k].centre.len())
                .max()
                .expect("non-empty")
                .max(2);
            let lines: Vec<Vec<Point>> = col
                .iter()
                .map(|&k| resample(&g.nodes[k].centre, m))
                .collect();
            let f = if ci == host_col {
                self.host_fraction
            } else {
                0.0
            };
            let parts = (lines.len() - 1) as f64;
            for i in 0..m {
                let u = i as f64 / (m - 1) as f64;
                let p = if lines.len() == 1 || u <= f {
                    lines[0][i]
                } else {
                    let x = ((u - f) / (1.0 - f).max(f64::EPSILON) * parts).min(parts);
                    let j = (x.floor() as usize).min(lines.len() - 2);
                    let t = x - j as f64;
                    let sg = t * t * (3.0 - 2.0 * t);
                    let (a, b) = (lines[j][i], lines[j + 1][i]);
                    [a[0] + sg * (b[0] - a[0]), a[1] + sg * (b[1] - a[1])]
                };
                if out
                    .last()
                    .is_none_or(|q| (q[0] - p[0]).hypot(q[1] - p[1]) > DUPLICATE_DISTANCE)
                {
                    out.push(p);
                }
            }
        }
        out
    }
}

/// Points of a path closer than this to the previous one are dropped (m).
pub const DUPLICATE_DISTANCE: f64 = 1e-3;

/// Settings of [`smooth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothSettings {
    /// Spacing of the smoothing grid `h` (m). Default 1.
    pub step: f64,
    /// The curvature to reach (1/m): smoothing stops once `|kappa| <= max_curvature`
    /// everywhere. Default 0.1 (a radius of 10 m).
    pub max_curvature: f64,
    /// The largest distance of the smoothed path from the raw one (m): smoothing stops
    /// before it moves further. Default 0.5.
    pub max_shift: f64,
    /// Spacing of the output points (m). Default 2.
    pub out_step: f64,
    /// Most output points (the spacing grows when needed). Default 5000.
    pub max_points: usize,
}

impl Default for SmoothSettings {
    fn default() -> Self {
        Self {
            step: 1.0,
            max_curvature: 0.1,
            max_shift: 0.5,
            out_step: 2.0,
            max_points: 5000,
        }
    }
}

/// Most smoothing sweeps of [`smooth`] (at `lambda = 1/2` the kernel's standard deviation
/// is `h sqrt(K / 2)`: 32 m at `h` = 1 m).
pub const MAX_SMOOTH_SWEEPS: usize = 2000;

/// The discrete curvature of a polyline: at each inner vertex, the turn angle over the mean
/// of the two adjacent segment lengths (1/m, left positive); 0 at the ends.
pub fn discrete_curvature(p: &[Point]) -> Vec<f64> {
    let mut k = vec![0.0; p.len()];
    for i in 1..p.len().saturating_sub(1) {
        let (a, b, c) = (p[i - 1], p[i], p[i + 1]);
        let h1 = (b[1] - a[1]).atan2(b[0] - a[0]);
        let h2 = (c[1] - b[1]).atan2(c[0] - b[0]);
        let l = 0.5 * ((b[0] - a[0]).hypot(b[1] - a[1]) + (c[0] - b[0]).hypot(c[1] - b[1]));
        k[i] = if l > 0.0 { wrap(h2 - h1) / l } else { 0.0 };
    }
    k
}

/// The path `raw` resampled every `h` m and smoothed by sweeps of the averaging
///
/// ```text
/// p_i <- p_i + lambda ((p_{i-1} + p_{i+1}) / 2 - p_i),   lambda = 1/2, ends fixed
/// ```
///
/// (a discrete heat flow: it straightens kinks first, in proportion to their curvature),
/// until the discrete curvature is at most `max_curvature`, the path would move more than
/// `max_shift` from the raw one, or after [`MAX_SMOOTH_SWEEPS`]; then resampled every
/// `out_step` m.
pub fn smooth(raw: &[Point], s: &SmoothSettings) -> Vec<Point> {
    let len = polyline_length(raw);
    if raw.len() < 3 || len <= 0.0 {
        return raw.to_vec();
    }
    let m = ((len / s.step).ceil() as usize + 1).clamp(3, 20 * s.max_points.max(2));
    let orig = resample(raw, m);
    let mut p = orig.clone();
    let mut next = p.clone();
    const CHECK_EVERY: usize = 10;
    for sweep in 0..MAX_SMOOTH_SWEEPS {
        if sweep % CHECK_EVERY == 0 {
            let kmax = discrete_curvature(&p)
                .iter()
                .fold(0.0f64, |a, k| a.max(k.abs()));
            if kmax <= s.max_curvature {
                break;
            }
        }
        for i in 1..m - 1 {
            for d in 0..2 {
                next[i][d] = p[i][d] + 0.5 * (0.5 * (p[i - 1][d] + p[i + 1][d]) - p[i][d]);
            }
        }
        let shift = next
            .iter()
            .zip(&orig)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .fold(0.0, f64::max);
        if shift > s.max_shift {
            break;
        }
        std::mem::swap(&mut p, &mut next);
    }
    let out = ((len / s.out_step).ceil() as usize + 1).clamp(2, s.max_points.max(2));
    resample(&p, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanelet_graph::DrivingDir;
    use crate::lanelet_graph::tests::{Strip, graph};

    const W: f64 = 3.5;

    /// Two lanes 0..100 (ids 1 right, 2 left), then lane 2 goes on (4) while lane 1 splits
    /// into 3 (straight on, beside 4) and 5 (an exit turning right).
    fn split() -> LaneletGraph {
        let mut a = Strip::new(1, 0.0, 100.0, 0.0, W);
        a.succ = vec![3, 5];
        a.adj_left = Some((2, DrivingDir::Same));
        let mut b = Strip::new(2, 0.0, 100.0, W, W);
        b.succ = vec![4];
        b.adj_right = Some((1, DrivingDir::Same));
        let mut c = Strip::new(3, 100.0, 200.0, 0.0, W);
        c.adj_left = Some((4, DrivingDir::Same));
        let mut d = Strip::new(4, 100.0, 200.0, W, W);
        d.adj_right = Some((3, DrivingDir::Same));
        // The exit: from (100, 0) down to the right.
        let e = Strip {
            id: 5,
            left: vec![[100.0, W], [150.0, -20.0]],
            right: vec![[100.0, 0.0], [147.0, -21.5]],
            pred: vec![1],
            succ: vec![],
            adj_left: None,
            adj_right: None,
        };
        graph(&[a, b, c, d, e]).unwrap()
    }

    fn ids(g: &LaneletGraph, r: &Route) -> Vec<i64> {
        r.lanelets.iter().map(|&k| g.nodes[k].id).collect()
    }

    fn settings() -> RouteSettings {
        RouteSettings {
            back_length: 0.0,
            min_length: 1.0,
            ..RouteSettings::default()
        }
    }

    #[test]
    fn split_to_the_left_lane_changes_once() {
        let g = split();
        let p = [10.0, 1.75];
        let start = host_lanelet(&g, p, 0.0).unwrap();
        assert_eq!(g.nodes[start].id, 1);
        let goal = RouteGoal::Lanelets(vec![g.index_of(4).unwrap()]);
        let r = route(&g, start, p, &goal, &settings()).unwrap();
        // 1 -> 2 (change, 20) -> 4 (90 m of 2): cheaper than 1 -> 3 -> 4 (90 + 20).
        // Both cost 110: the tie goes to the lower index popped first; either way one
        // lane change and the goal last.
        assert_eq!(r.lane_changes(), 1);
        assert_eq!(*ids(&g, &r).last().unwrap(), 4);
        assert_eq!(r.goal, Some(r.lanelets.len() - 1));
        // Two columns of 100 m.
        assert!((r.length(&g) - 200.0).abs() < 1e-9);
    }

    #[test]
    fn the_exit_is_a_successor_not_a_lane_change() {
        let g = split();
        let p = [10.0, 1.75];
        let start = host_lanelet(&g, p, 0.0).unwrap();
        let goal = RouteGoal::Position([140.0, -17.0]);
        let r = route(&g, start, p, &goal, &settings()).unwrap();
        assert_eq!(ids(&g, &r), vec![1, 5]);
        assert_eq!(r.steps, vec![Step::Start, Step::Follow]);
        // From the left lane the exit needs one change to the right first.
        let p2 = [10.0, 5.0];
        let s2 = host_lanelet(&g, p2, 0.0).unwrap();
        let r = route(&g, s2, p2, &goal, &settings()).unwrap();
        assert_eq!(ids(&g, &r), vec![2, 1, 5]);
        assert_eq!(r.steps[1], Step::ChangeRight);
    }

    #[test]
    fn straight_ahead_without_a_goal_keeps_the_lane() {
        let g = split();
        let p = [10.0, 1.75];
        let start = host_lanelet(&g, p, 0.0).unwrap();
        let r = route(
            &g,
            start,
            p,
            &RouteGoal::Anywhere,
            &RouteSettings::default(),
        )
        .unwrap();
        // 3 goes straight on (0 rad), the exit turns by about 0.5 rad.
        assert_eq!(ids(&g, &r), vec![1, 3]);
        assert_eq!(r.goal, None);
    }

    #[test]
    fn merge_and_lane_count_change() {
        // A two-lane road (1, 2) that narrows to one lane (3): lane 2 ends, its successor
        // is 3 as well (a merge), then 3 widens again to two lanes (4 right, 5 left).
        let mut a = Strip::new(1, 0.0, 50.0, 0.0, W);
        a.succ = vec![3];
        a.adj_left = Some((2, DrivingDir::Same));
        let mut b = Strip::new(2, 0.0, 50.0, W, W);
        b.succ = vec![3];
        b.adj_right = Some((1, DrivingDir::Same));
        let mut c = Strip::new(3, 50.0, 120.0, 0.0, W);
        c.succ = vec![4, 5];
        let mut d = Strip::new(4, 120.0, 200.0, 0.0, W);
        d.adj_left = Some((5, DrivingDir::Same));
        let mut e = Strip::new(5, 120.0, 200.0, W, W);
        e.adj_right = Some((4, DrivingDir::Same));
        let g = graph(&[a, b, c, d, e]).unwrap();
        assert_eq!(g.nodes[2].predecessors, vec![0, 1]);
        let p = [5.0, 5.0];
        let start = host_lanelet(&g, p, 0.0).unwrap();
        assert_eq!(g.nodes[start].id, 2);
        let goal = RouteGoal::Lanelets(vec![g.index_of(5).unwrap()]);
        let r = route(&g, start, p, &goal, &settings()).unwrap();
        assert_eq!(ids(&g, &r), vec![2, 3, 5]);
        assert_eq!(r.lane_changes(), 0);
        assert!((r.length(&g) - 200.0).abs() < 1e-9);
    }

    #[test]
    fn unreachable_goal_names_host_and_goal() {
        // The goal is the oncoming lane: no edge leads there.
        let mut a = Strip::new(1, 0.0, 50.0, 0.0, W);
        a.adj_left = Some((2, DrivingDir::Opposite));
        let mut b = Strip::new(2, 50.0, 0.0, 2.0 * W, -W);
        b.left = vec![[50.0, W], [0.0, W]];
        b.right = vec![[50.0, 2.0 * W], [0.0, 2.0 * W]];
        b.adj_left = Some((1, DrivingDir::Opposite));
        let g = graph(&[a, b]).unwrap();
        let p = [5.0, 1.0];
        let e = route(&g, 0, p, &RouteGoal::Lanelets(vec![1]), &settings()).unwrap_err();
        assert!(
            e.message.contains("lanelet 1") && e.message.contains("lanelet 2"),
            "{e}"
        );
        let e = route(&g, 0, p, &RouteGoal::Position([500.0, 0.0]), &settings()).unwrap_err();
        assert!(e.message.contains("on no lanelet"), "{e}");
    }

    #[test]
    fn raw_path_of_a_lane_change_ends_in_the_new_lane() {
        let g = split();
        let p = [0.0, 1.75];
        let goal = RouteGoal::Lanelets(vec![g.index_of(2).unwrap()]);
        let long = RouteSettings {
            min_length: 150.0,
            ..settings()
        };
        // After the goal, straight ahead to 150 m: on to 4.
        let r = route(&g, 0, p, &goal, &long).unwrap();
        assert_eq!(ids(&g, &r), vec![1, 2, 4]);
        assert_eq!(r.goal, Some(1));
        let path = r.raw_path(&g);
        assert!((path[0][1] - 0.5 * W).abs() < 1e-9);
        let end = path.last().unwrap();
        assert!((end[0] - 200.0).abs() < 1e-9 && (end[1] - 1.5 * W).abs() < 1e-9);
        // Over the first column the path moves by the smoothstep of x / 100 m.
        for q in path.iter().filter(|q| q[0] <= 100.0) {
            let t = q[0] / 100.0;
            let want = 0.5 * W + W * t * t * (3.0 - 2.0 * t);
            assert!((q[1] - want).abs() < 1e-9, "{q:?} vs {want}");
        }
        assert!(path.iter().filter(|q| q[0] <= 100.0).count() >= 3);
    }

    #[test]
    fn smoothing_takes_the_kinks_out_and_keeps_a_circle() {
        // A straight line with a 0.3 m zig-zag every 10 m (a recorded map's kinks: each
        // vertex turns by about 0.12 rad over 5 m, kappa 0.024; and every 10 m a spike).
        let raw: Vec<Point> = (0..=50)
            .map(|i| [5.0 * i as f64, if i % 2 == 0 { 0.0 } else { 0.3 }])
            .collect();
        let k_raw = discrete_curvature(&raw)
            .iter()
            .fold(0.0f64, |a, k| a.max(k.abs()));
        let s = SmoothSettings {
            max_curvature: 0.005,
            ..SmoothSettings::default()
        };
        let out = smooth(&raw, &s);
        let k = discrete_curvature(&out)
            .iter()
            .fold(0.0f64, |a, k| a.max(k.abs()));
        assert!(k_raw > 0.02 && k <= 0.005, "{k_raw} -> {k}");
        // Within max_shift of the raw path (the ends stay).
        for q in &out {
            assert!(project(*q, &raw).0 <= s.max_shift + 1e-9);
        }
        // A circle of R = 50 m (kappa 0.02 < max_curvature 0.1) is left as it is.
        let circle: Vec<Point> = (0..=60)
            .map(|i| {
                let a = i as f64 * 0.02;
                [50.0 * a.sin(), 50.0 - 50.0 * a.cos()]
            })
            .collect();
        let out = smooth(&circle, &SmoothSettings::default());
        for q in &out {
            let r = (q[0]).hypot(q[1] - 50.0);
            assert!((r - 50.0).abs() < 0.01, "{r}");
        }
    }
}
