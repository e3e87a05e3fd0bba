//! The reference as a geometric path: projection onto the polyline and the look-ahead point.
//!
//! The vertices are the reference rows `p_j = (s_j, y_j)` (the rear-axle path) or, for the
//! Stanley law, the front-axle points `p_j + L (cos theta_j, sin theta_j)` of the same
//! rows. Each vertex carries its time `t_j`, the cumulative arc length
//! `sigma_j = sum_{i<j} |p_{i+1} - p_i|`, a heading and the geometric curvature
//!
//! ```text
//! kappa_j = (theta_{j+1} - theta_{j-1}) / (sigma_{j+1} - sigma_{j-1})   (central difference,
//!           one-sided at the ends, 0 where the rows do not move)
//! ```
//!
//! The rear-axle path's heading is the reference `theta_j` (the rear axle of the kinematic
//! bicycle moves along its heading); the front axle moves along `theta_j + atan(L kappa_j)`.
//!
//! **Projection** of a point `q`: the closest point of the polyline, `p_j + w (p_{j+1} -
//! p_j)` with `w` in `[0, 1]` clamped per segment, and every vertex quantity interpolated
//! linearly with the same `w`. The signed lateral offset is `lat = -sin(theta_p) (q_x -
//! p_x) + cos(theta_p) (q_y - p_y)` (positive to the left, as in
//! [`crate::reference::path_errors`]). The first projection searches the whole path; later
//! ones search the segments within [`SEARCH_WINDOW`] of arc length around the previous
//! one, so that a path that comes back near itself is not jumped across.
//!
//! **Look-ahead point** (Coulter 1992): the first point of the path ahead of the projection
//! at Euclidean distance `l_d` from `q` (the intersection of the circle of radius `l_d`
//! about `q` with the path); when the projection itself is already further than `l_d`, the
//! projection; when the path ends first, its last vertex.
//!
//! # Memory
//! [`Path::rear`] and [`Path::front`] allocate; projection and look-ahead allocate nothing.

use crate::model::idx;
use crate::reference::Reference;

/// Arc length searched on either side of the previous projection \[m\]: far more than the
/// distance a car covers in one feedback step (0.6 m at 30 m/s and 0.02 s), so the
/// projection cannot fall behind, and short enough not to reach a distant part of the path.
pub const SEARCH_WINDOW: f64 = 20.0;

/// Segments shorter than this \[m\] (a standing reference) carry no direction.
const MIN_SEGMENT: f64 = 1e-9;

/// A polyline path with times, headings and curvatures at its vertices.
#[derive(Debug, Clone)]
pub struct Path {
    /// Vertices `p_j` \[m\].
    p: Vec<[f64; 2]>,
    /// Heading of the path at each vertex \[rad\] (unwrapped).
    theta: Vec<f64>,
    /// Curvature `kappa_j` of the rear-axle path [1/m].
    kappa: Vec<f64>,
    /// Cumulative arc length `sigma_j` \[m\].
    arc: Vec<f64>,
    /// Reference time `t_j` of each vertex \[s\].
    t: Vec<f64>,
    /// Segment of the previous projection; `None` before the first.
    hint: Option<usize>,
}

/// The closest point of a path to a query point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Projection {
    /// Segment index `j` (from vertex `j` to `j + 1`).
    pub segment: usize,
    /// Position on the segment, `w` in `[0, 1]`.
    pub w: f64,
    /// The closest point \[m\].
    pub point: [f64; 2],
    /// Path heading there \[rad\].
    pub theta: f64,
    /// Rear-axle path curvature there [1/m].
    pub kappa: f64,
    /// Reference time there \[s\].
    pub t: f64,
    /// Arc length there \[m\].
    pub arc: f64,
    /// Signed lateral offset of the query point, positive to the left \[m\].
    pub lat: f64,
}

impl Path {
    /// The rear-axle path of `reference`.
    pub fn rear(reference: &Reference) -> Self {
        let p = reference
            .states()
            .iter()
            .map(|x| [x[idx::S], x[idx::Y]])
            .collect();
        let theta = reference.states().iter().map(|x| x[idx::THETA]).collect();
        Self::build(p, theta, reference.times().to_vec())
    }

    /// The front-axle path of `reference` for wheelbase `l` \[m\]: vertices
    /// `p_j + L (cos theta_j, sin theta_j)`, headings `theta_j + atan(L kappa_j)`.
    pub fn front(reference: &Reference, l: f64) -> Self {
        let mut path = Self::rear(reference);
        for j in 0..path.p.len() {
            let (st, ct) = path.theta[j].sin_cos();
            path.p[j][0] += l * ct;
            path.p[j][1] += l * st;
            path.theta[j] += (l * path.kappa[j]).atan();
        }
        // Arc lengths of the new vertices (the curvatures stay those of the rear path).
        for j in 1..path.p.len() {
            path.arc[j] = path.arc[j - 1] + dist(path.p[j - 1], path.p[j]);
        }
        path
    }

    fn build(p: Vec<[f64; 2]>, theta: Vec<f64>, t: Vec<f64>) -> Self {
        let n = p.len();
        let mut arc = vec![0.0; n];
        for j in 1..n {
            arc[j] = arc[j - 1] + dist(p[j - 1], p[j]);
        }
        let mut kappa = vec![0.0; n];
        for j in 0..n {
            let (a, b) = (j.saturating_sub(1), (j + 1).min(n - 1));
            let ds = arc[b] - arc[a];
            if ds > MIN_SEGMENT {
                kappa[j] = (theta[b] - theta[a]) / ds;
            }
        }
        Self {
            p,
            theta,
            kappa,
            arc,
            t,
            hint: None,
        }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.p.len()
    }

    /// Whether the path has no vertices (never, for a valid reference).
    pub fn is_empty(&self) -> bool {
        self.p.is_empty()
    }

    /// The vertices \[m\].
    pub fn points(&self) -> &[[f64; 2]] {
        &self.p
    }

    /// Curvature at the vertices [1/m].
    pub fn curvatures(&self) -> &[f64] {
        &self.kappa
    }

    /// Curvature of the path at reference time `t` \[s\] [1/m], interpolated between the
    /// vertices (held beyond the ends). Allocates nothing.
    pub fn curvature_at_time(&self, t: f64) -> f64 {
        let n = self.t.len();
        if t <= self.t[0] {
            return self.kappa[0];
        }
        if t >= self.t[n - 1] {
            return self.kappa[n - 1];
        }
        let hi = self.t.partition_point(|&ti| ti <= t);
        let lo = hi - 1;
        let w = (t - self.t[lo]) / (self.t[hi] - self.t[lo]);
        self.kappa[lo] + w * (self.kappa[hi] - self.kappa[lo])
    }

    /// Forgets the previous projection (the next one searches the whole path).
    pub fn reset(&mut self) {
        self.hint = None;
    }

    /// The closest point of the path to `q` (see the module doc). Allocates nothing.
    pub fn project(&mut self, q: [f64; 2]) -> Projection {
        let last = self.p.len() - 2;
        let (lo, hi) = match self.hint {
            None => (0, last),
            Some(h) => {
                let mut lo = h;
                while lo > 0 && self.arc[h] - self.arc[lo] < SEARCH_WINDOW {
                    lo -= 1;
                }
                let mut hi = h;
                while hi < last && self.arc[hi] - self.arc[h + 1] < SEARCH_WINDOW {
                    hi += 1;
                }
                (lo, hi)
            }
        };
        let mut best = (f64::INFINITY, lo, 0.0);
        for j in lo..=hi {
            let (w, d2) = self.closest_on_segment(j, q);
            if d2 < best.0 {
                best = (d2, j, w);
            }
        }
        let (_, j, w) = best;
        self.hint = Some(j);
        self.at(j, w, q)
    }

    /// `(w, |point - q|^2)` of the closest point of segment `j` to `q`.
    fn closest_on_segment(&self, j: usize, q: [f64; 2]) -> (f64, f64) {
        let (a, b) = (self.p[j], self.p[j + 1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len2 = d[0] * d[0] + d[1] * d[1];
        let w = if len2 > MIN_SEGMENT * MIN_SEGMENT {
            (((q[0] - a[0]) * d[0] + (q[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let e = [a[0] + w * d[0] - q[0], a[1] + w * d[1] - q[1]];
        (w, e[0] * e[0] + e[1] * e[1])
    }

    fn at(&self, j: usize, w: f64, q: [f64; 2]) -> Projection {
        let lerp = |v: &[f64]| v[j] + w * (v[j + 1] - v[j]);
        let point = [
            self.p[j][0] + w * (self.p[j + 1][0] - self.p[j][0]),
            self.p[j][1] + w * (self.p[j + 1][1] - self.p[j][1]),
        ];
        let theta = lerp(&self.theta);
        let (st, ct) = theta.sin_cos();
        Projection {
            segment: j,
            w,
            point,
            theta,
            kappa: lerp(&self.kappa),
            t: lerp(&self.t),
            arc: lerp(&self.arc),
            lat: -st * (q[0] - point[0]) + ct * (q[1] - point[1]),
        }
    }

    /// The look-ahead point at distance `l_d` \[m\] from `q` ahead of `proj` (see the
    /// module doc). Allocates nothing.
    pub fn lookahead(&self, proj: &Projection, q: [f64; 2], l_d: f64) -> [f64; 2] {
        let l2 = l_d * l_d;
        if dist2(proj.point, q) >= l2 {
            return proj.point;
        }
        for j in proj.segment..self.p.len() - 1 {
            let a = if j == proj.segment {
                proj.point
            } else {
                self.p[j]
            };
            let b = self.p[j + 1];
            if dist2(b, q) < l2 {
                continue;
            }
            // |a + lambda d - q|^2 = l_d^2 with |a - q| < l_d <= |b - q|: one root in [0, 1].
            let d = [b[0] - a[0], b[1] - a[1]];
            let aq = [a[0] - q[0], a[1] - q[1]];
            let qa = d[0] * d[0] + d[1] * d[1];
            let qb = 2.0 * (d[0] * aq[0] + d[1] * aq[1]);
            let qc = aq[0] * aq[0] + aq[1] * aq[1] - l2;
            let disc = (qb * qb - 4.0 * qa * qc).max(0.0);
            let lambda = if qa > 0.0 {
                ((-qb + disc.sqrt()) / (2.0 * qa)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            return [a[0] + lambda * d[0], a[1] + lambda * d[1]];
        }
        self.p[self.p.len() - 1]
    }
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    dist2(a, b).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::State;

    /// Exact geometry up to rounding of quantities of size ~100 m.
    const GEOM_TOL: f64 = 1e-9;

    fn straight() -> Reference {
        let t: Vec<f64> = (0..50).map(|k| 0.1 * k as f64).collect();
        let x = t
            .iter()
            .map(|&tk| State::new(10.0 * tk, 0.0, 0.0, 0.0, 10.0, 0.0))
            .collect();
        Reference::new(t, x).unwrap()
    }

    #[test]
    fn projection_on_a_straight_line() {
        let mut p = Path::rear(&straight());
        let pr = p.project([12.34, -0.7]);
        assert!((pr.point[0] - 12.34).abs() < GEOM_TOL && pr.point[1].abs() < GEOM_TOL);
        assert!((pr.lat + 0.7).abs() < GEOM_TOL);
        assert!((pr.t - 1.234).abs() < GEOM_TOL && (pr.arc - 12.34).abs() < GEOM_TOL);
        assert_eq!(pr.kappa, 0.0);
        // Look-ahead of 5 m from (12.34, -0.7): x = 12.34 + sqrt(25 - 0.49).
        let g = p.lookahead(&pr, [12.34, -0.7], 5.0);
        assert!((g[0] - (12.34 + (25.0f64 - 0.49).sqrt())).abs() < GEOM_TOL);
        assert!(g[1].abs() < GEOM_TOL);
    }

    #[test]
    fn front_path_is_offset_by_the_wheelbase() {
        let p = Path::front(&straight(), 2.8);
        assert!((p.points()[3][0] - (3.0 + 2.8)).abs() < GEOM_TOL);
    }
}
