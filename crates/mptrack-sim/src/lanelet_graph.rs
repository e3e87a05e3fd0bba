//! The lanelet network as a graph: which lanelet follows which, and which lies beside which.
//!
//! A lanelet `k` is a strip between a left and a right bound (polylines, m, world frame),
//! driven from the bounds' first points to their last. Its centreline is the mean of the two
//! bounds resampled at the same arc-length fraction,
//!
//! ```text
//! c_k(u) = (l_k(u) + r_k(u)) / 2,    u in [0, 1]  (fraction of each bound's length)
//! ```
//!
//! and its length `L_k` is the length of that centreline. The graph has, per lanelet, its
//! successors and predecessors (as the file names them; a lanelet named as a successor must
//! be there, and succession is made symmetric: `b` in `successors(a)` if and only if `a` in
//! `predecessors(b)`), and its left and right neighbours with their driving direction
//! (`adjacentLeft`, `adjacentRight`). Only same-direction neighbours are lane-change edges
//! (see [`crate::route`]); opposite-direction ones are kept so that callers can name them.
//!
//! The graph is built from plain [`LaneletSpec`]s (no I/O, no XML): the CommonRoad reader
//! ([`crate::commonroad`]) converts its lanelets. A reference to a lanelet that does not exist
//! is an error naming the lanelet and its line in the file.
//!
//! All lengths in metres.

use std::collections::HashMap;
use std::fmt;

/// A point (m), world coordinates.
pub type Point = [f64; 2];

/// The driving direction of a neighbour lanelet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DrivingDir {
    /// Same direction.
    Same,
    /// Opposite direction.
    Opposite,
}

/// A lanelet as the graph needs it: its id, where it is in the file, its bounds and its
/// references to other lanelets by id.
#[derive(Debug, Clone, Copy)]
pub struct LaneletSpec<'a> {
    /// The lanelet's id.
    pub id: i64,
    /// Its line in the file (1-based; for error messages).
    pub line: u32,
    /// Left bound, in driving direction (m), at least two points.
    pub left: &'a [Point],
    /// Right bound, in driving direction (m), at least two points.
    pub right: &'a [Point],
    /// Ids of its predecessors.
    pub predecessors: &'a [i64],
    /// Ids of its successors.
    pub successors: &'a [i64],
    /// The left neighbour's id and direction.
    pub adjacent_left: Option<(i64, DrivingDir)>,
    /// The right neighbour's id and direction.
    pub adjacent_right: Option<(i64, DrivingDir)>,
}

/// A bad reference in the network: the lanelet and line it is in, and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GraphError {
    /// The id of the lanelet whose reference is wrong.
    pub lanelet: i64,
    /// Its line in the file.
    pub line: u32,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "line {}: lanelet {}: {}",
            self.line, self.lanelet, self.message
        )
    }
}

impl std::error::Error for GraphError {}

/// A neighbour: the index of the lanelet beside and its driving direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Neighbour {
    /// Index (into [`LaneletGraph::nodes`]).
    pub index: usize,
    /// Its direction relative to this lanelet.
    pub dir: DrivingDir,
}

/// One lanelet of the graph, its geometry and its edges (indices into
/// [`LaneletGraph::nodes`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// The lanelet's id.
    pub id: i64,
    /// Its line in the file.
    pub line: u32,
    /// Left bound (m).
    pub left: Vec<Point>,
    /// Right bound (m).
    pub right: Vec<Point>,
    /// Centreline `c(u)`, at [`CENTRE_SAMPLES_PER_POINT`] times the bounds' vertex count
    /// (m).
    pub centre: Vec<Point>,
    /// Length `L` of the centreline (m).
    pub length: f64,
    /// Successors, in file order, without repeats.
    pub successors: Vec<usize>,
    /// Predecessors, in file order, without repeats.
    pub predecessors: Vec<usize>,
    /// The left neighbour.
    pub left_neighbour: Option<Neighbour>,
    /// The right neighbour.
    pub right_neighbour: Option<Neighbour>,
}

/// Centreline samples per vertex of the longer bound (at least two samples in all): dense
/// enough that the centreline follows both bounds' vertices.
pub const CENTRE_SAMPLES_PER_POINT: usize = 2;

/// The lanelet network.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneletGraph {
    /// The lanelets, in the order given.
    pub nodes: Vec<Node>,
    ids: HashMap<i64, usize>,
}

/// Length of a polyline (m).
pub fn polyline_length(p: &[Point]) -> f64 {
    p.windows(2).map(|w| dist(w[0], w[1])).sum()
}

pub(crate) fn dist(a: Point, b: Point) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The polyline `p` resampled at `m >= 2` points equally spaced in arc length (a polyline
/// of zero length gives its first point `m` times).
pub fn resample(p: &[Point], m: usize) -> Vec<Point> {
    let total = polyline_length(p);
    let mut out = Vec::with_capacity(m);
    let mut seg = 0;
    let mut seg_start = 0.0;
    for i in 0..m {
        let target = total * i as f64 / (m - 1).max(1) as f64;
        while seg + 2 < p.len() && seg_start + dist(p[seg], p[seg + 1]) < target {
            seg_start += dist(p[seg], p[seg + 1]);
            seg += 1;
        }
        let (a, b) = (p[seg], p[(seg + 1).min(p.len() - 1)]);
        let l = dist(a, b);
        let u = if l > 0.0 {
            ((target - seg_start) / l).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push([a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]);
    }
    out
}

/// Distance from `p` to the polyline `line` and the arc length of the closest point (m).
pub fn project(p: Point, line: &[Point]) -> (f64, f64) {
    let mut best = (f64::INFINITY, 0.0);
    let mut s0 = 0.0;
    for w in line.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let l2 = d[0] * d[0] + d[1] * d[1];
        let u = if l2 > 0.0 {
            (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let e = dist(p, [a[0] + u * d[0], a[1] + u * d[1]]);
        if e < best.0 {
            best = (e, s0 + u * l2.sqrt());
        }
        s0 += l2.sqrt();
    }
    best
}

/// Whether `p` lies in the polygon `ring` (even-odd rule; a point on an edge may count
/// either way).
pub(crate) fn polygon_contains(ring: &[Point], p: Point) -> bool {
    let mut inside = false;
    let n = ring.len();
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

impl Node {
    /// Whether `p` lies in the lanelet's polygon (right bound forward, left bound back), by
    /// the even-odd rule.
    pub fn contains(&self, p: Point) -> bool {
        let ring: Vec<Point> = self
            .right
            .iter()
            .chain(self.left.iter().rev())
            .copied()
            .collect();
        polygon_contains(&ring, p)
    }

    /// The centreline heading (rad) at the arc length `s` (m) along it, clamped to the
    /// lanelet.
    pub fn heading_at(&self, s: f64) -> f64 {
        let mut s0 = 0.0;
        let n = self.centre.len();
        for i in 0..n - 1 {
            let (a, b) = (self.centre[i], self.centre[i + 1]);
            let l = dist(a, b);
            if (s0 + l >= s || i + 2 == n) && l > 0.0 {
                return (b[1] - a[1]).atan2(b[0] - a[0]);
            }
            s0 += l;
        }
        let (a, b) = (self.centre[0], self.centre[n - 1]);
        (b[1] - a[1]).atan2(b[0] - a[0])
    }

    /// The widths at `m >= 2` equally spaced fractions `u` of the bounds: the distances
    /// between the two bounds' points at each fraction (m).
    pub fn widths(&self, m: usize) -> Vec<f64> {
        let l = resample(&self.left, m);
        let r = resample(&self.right, m);
        l.iter().zip(&r).map(|(a, b)| dist(*a, *b)).collect()
    }
}

impl LaneletGraph {
    /// The graph of `lanelets`; an error names the first lanelet whose reference is not in
    /// the set, or whose bound has fewer than two points.
    pub fn new(lanelets: &[LaneletSpec]) -> Result<Self, GraphError> {
        let mut ids = HashMap::with_capacity(lanelets.len());
        for (k, l) in lanelets.iter().enumerate() {
            if ids.insert(l.id, k).is_some() {
                return Err(GraphError {
                    lanelet: l.id,
                    line: l.line,
                    message: "the id is used by another lanelet".into(),
                });
            }
        }
        let find = |l: &LaneletSpec, r: i64, what: &str| -> Result<usize, GraphError> {
            ids.get(&r).copied().ok_or_else(|| GraphError {
                lanelet: l.id,
                line: l.line,
                message: format!("its {what} lanelet {r} does not exist"),
            })
        };
        let mut nodes = Vec::with_capacity(lanelets.len());
        for l in lanelets {
            if l.left.len() < 2 || l.right.len() < 2 {
                return Err(GraphError {
                    lanelet: l.id,
                    line: l.line,
                    message: "a bound has fewer than two points".into(),
                });
            }
            let m = (CENTRE_SAMPLES_PER_POINT * l.left.len().max(l.right.len())).max(2);
            let lb = resample(l.left, m);
            let rb = resample(l.right, m);
            let centre: Vec<Point> = lb
                .iter()
                .zip(&rb)
                .map(|(a, b)| [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])])
                .collect();
            let mut node = Node {
                id: l.id,
                line: l.line,
                left: l.left.to_vec(),
                right: l.right.to_vec(),
                length: polyline_length(&centre),
                centre,
                successors: Vec::new(),
                predecessors: Vec::new(),
                left_neighbour: None,
                right_neighbour: None,
            };
            for &r in l.successors {
                push_unique(&mut node.successors, find(l, r, "successor")?);
            }
            for &r in l.predecessors {
                push_unique(&mut node.predecessors, find(l, r, "predecessor")?);
            }
            if let Some((r, dir)) = l.adjacent_left {
                node.left_neighbour = Some(Neighbour {
                    index: find(l, r, "left neighbour")?,
                    dir,
                });
            }
            if let Some((r, dir)) = l.adjacent_right {
                node.right_neighbour = Some(Neighbour {
                    index: find(l, r, "right neighbour")?,
                    dir,
                });
            }
            nodes.push(node);
        }
        // Succession both ways.
        for k in 0..nodes.len() {
            for j in nodes[k].successors.clone() {
                push_unique(&mut nodes[j].predecessors, k);
            }
            for j in nodes[k].predecessors.clone() {
                push_unique(&mut nodes[j].successors, k);
            }
        }
        Ok(Self { nodes, ids })
    }

    /// The index of the lanelet with id `id`.
    pub fn index_of(&self, id: i64) -> Option<usize> {
        self.ids.get(&id).copied()
    }

    /// The left neighbour of lanelet `k` if it has the same direction.
    pub fn left_same(&self, k: usize) -> Option<usize> {
        match self.nodes[k].left_neighbour {
            Some(Neighbour {
                index,
                dir: DrivingDir::Same,
            }) => Some(index),
            _ => None,
        }
    }

    /// The right neighbour of lanelet `k` if it has the same direction.
    pub fn right_same(&self, k: usize) -> Option<usize> {
        match self.nodes[k].right_neighbour {
            Some(Neighbour {
                index,
                dir: DrivingDir::Same,
            }) => Some(index),
            _ => None,
        }
    }

    /// Whether lanelet `j` is an opposite-direction neighbour of lanelet `k`.
    pub fn is_opposite_neighbour(&self, k: usize, j: usize) -> bool {
        [self.nodes[k].left_neighbour, self.nodes[k].right_neighbour]
            .iter()
            .flatten()
            .any(|n| n.index == j && n.dir == DrivingDir::Opposite)
    }

    /// The lanelets whose polygon contains `p`.
    pub fn containing(&self, p: Point) -> Vec<usize> {
        (0..self.nodes.len())
            .filter(|&k| self.nodes[k].contains(p))
            .collect()
    }
}

fn push_unique(v: &mut Vec<usize>, k: usize) {
    if !v.contains(&k) {
        v.push(k);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A hand-written lanelet: a straight strip from `(x0, y_right)` to `(x1, y_right)`,
    /// `w` wide, with its references.
    pub(crate) struct Strip {
        pub id: i64,
        pub left: Vec<Point>,
        pub right: Vec<Point>,
        pub pred: Vec<i64>,
        pub succ: Vec<i64>,
        pub adj_left: Option<(i64, DrivingDir)>,
        pub adj_right: Option<(i64, DrivingDir)>,
    }

    impl Strip {
        pub fn new(id: i64, x0: f64, x1: f64, y_right: f64, w: f64) -> Self {
            Self {
                id,
                left: vec![[x0, y_right + w], [x1, y_right + w]],
                right: vec![[x0, y_right], [x1, y_right]],
                pred: vec![],
                succ: vec![],
                adj_left: None,
                adj_right: None,
            }
        }

        pub fn spec(&self) -> LaneletSpec<'_> {
            LaneletSpec {
                id: self.id,
                line: self.id as u32,
                left: &self.left,
                right: &self.right,
                predecessors: &self.pred,
                successors: &self.succ,
                adjacent_left: self.adj_left,
                adjacent_right: self.adj_right,
            }
        }
    }

    pub(crate) fn graph(strips: &[Strip]) -> Result<LaneletGraph, GraphError> {
        let specs: Vec<LaneletSpec> = strips.iter().map(Strip::spec).collect();
        LaneletGraph::new(&specs)
    }

    #[test]
    fn split_has_two_successors_and_symmetric_predecessors() {
        // 1 splits into 2 (straight on) and 3 (a ramp to the right); only 2 and 3 name 1.
        let mut a = Strip::new(1, 0.0, 50.0, 0.0, 3.5);
        a.succ = vec![2, 3];
        let mut b = Strip::new(2, 50.0, 100.0, 0.0, 3.5);
        b.adj_right = Some((3, DrivingDir::Same));
        let mut c = Strip::new(3, 50.0, 100.0, -3.5, 3.5);
        c.adj_left = Some((2, DrivingDir::Same));
        let g = graph(&[a, b, c]).unwrap();
        assert_eq!(g.nodes[0].successors, vec![1, 2]);
        assert_eq!(g.nodes[1].predecessors, vec![0]);
        assert_eq!(g.nodes[2].predecessors, vec![0]);
        assert_eq!(g.right_same(1), Some(2));
        assert_eq!(g.left_same(2), Some(1));
        assert_eq!(g.left_same(0), None);
        // A straight centreline: its length is the strip's.
        assert!((g.nodes[0].length - 50.0).abs() < 1e-12);
        assert_eq!(g.containing([75.0, -1.0]), vec![2]);
    }

    #[test]
    fn opposite_neighbours_are_not_lane_changes() {
        let mut a = Strip::new(1, 0.0, 50.0, 0.0, 3.5);
        a.adj_left = Some((2, DrivingDir::Opposite));
        let mut b = Strip::new(2, 50.0, 0.0, 7.0, -3.5);
        b.adj_left = Some((1, DrivingDir::Opposite));
        let g = graph(&[a, b]).unwrap();
        assert_eq!(g.left_same(0), None);
        assert!(g.is_opposite_neighbour(0, 1));
        assert!(g.is_opposite_neighbour(1, 0));
    }

    #[test]
    fn unknown_references_name_the_lanelet_and_line() {
        let mut a = Strip::new(7, 0.0, 50.0, 0.0, 3.5);
        a.succ = vec![99];
        let e = graph(&[a]).unwrap_err();
        assert_eq!((e.lanelet, e.line), (7, 7));
        assert!(e.message.contains("successor lanelet 99"), "{e}");
        let mut b = Strip::new(8, 0.0, 50.0, 0.0, 3.5);
        b.adj_left = Some((5, DrivingDir::Same));
        let e = graph(&[b]).unwrap_err();
        assert!(e.message.contains("left neighbour lanelet 5"), "{e}");
    }

    #[test]
    fn resample_keeps_the_length_and_ends() {
        let p = [[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]];
        let q = resample(&p, 12);
        assert_eq!(q.len(), 12);
        assert_eq!(q[0], p[0]);
        assert!(dist(q[11], p[2]) < 1e-12);
        // Equal spacing 11 / 11 = 1 m; the corner is cut by less than a spacing.
        for w in q.windows(2) {
            assert!(dist(w[0], w[1]) <= 1.0 + 1e-12);
        }
        let (e, s) = project([3.0, 7.0], &p);
        assert!(e < 1e-12 && (s - 8.0).abs() < 1e-12);
    }
}
