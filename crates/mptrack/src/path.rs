//! The path frame: the reference's own path and the Frenet coordinates along it.
//!
//! Eq. 3 is a small-heading model: its lateral row `y' = beta v theta + (1 - beta) sin(theta) v`
//! holds where `theta` stays near zero, i.e. in a frame aligned with the road (the paper's
//! `s, y` are a straight road's station and offset). On a curve in world coordinates the
//! heading grows without bound and eq. 3 mispredicts the lateral motion. The path frame
//! restores the paper's setting on any road: `s` becomes the arc length `sigma` along the
//! reference path, `y` the signed offset `d` from it (left positive) and `theta` the heading
//! relative to the path tangent, `theta_e = theta - psi(sigma)`:
//!
//! ```text
//! x_f = [sigma, d, theta_e, delta, v, alpha]
//!
//! sigma'   = v cos(theta_e) / (1 - kappa(sigma) d)
//! d'       = v sin(theta_e)
//! theta_e' = v tan(delta) / L - kappa(sigma) sigma'
//! ```
//!
//! with the path curvature `kappa(sigma)`; the lag rows of eq. 2 are unchanged. On a straight
//! path along the world `s` axis (`kappa = 0`, `psi = 0`) the path frame *is* the world frame.
//!
//! # The path
//!
//! [`Path::from_reference`] builds the path through the reference's positions `(s_k, y_k)`
//! with the reference's headings `theta_k` as tangents: a cubic Hermite curve per interval
//! (tangent length = chord length), sampled at most [`MAX_SPACING`] apart (at most
//! [`MAX_SUBDIVISIONS`] pieces per interval). Between samples the path is the chord
//! `c(u) = p_i + u (p_{i+1} - p_i)` with the heading `psi(u)` and curvature `kappa(u)`
//! interpolated linearly and the arc length `sigma(u) = sigma_i + u (sigma_{i+1} - sigma_i)`
//! (chord sums; on a circle of radius `R` sampled `h` apart they are short by a relative
//! `h^2 / (24 R^2)`, 1e-6 at `h = 0.5 m`, `R = 100 m`).
//!
//! The Frenet map `(sigma, d) -> c(sigma) + d n(psi(sigma))`, `n = (-sin psi, cos psi)`, and
//! its inverse [`Path::project`] (the root of `(q - c(u)) . t(psi(u)) = 0` on the bracketing
//! interval, by safeguarded Newton) are exact inverses of each other to rounding within the
//! radius of curvature. Before the first and after the last sample the path continues
//! straight along its end tangents.
//!
//! # Memory
//! [`Path::from_reference`] and [`Path::frenet_reference`] allocate; projections, the maps
//! and the curvature look-ups allocate nothing.

use crate::error::Error;
use crate::model::{State, idx};
use crate::reference::{Reference, wrap_angle};

/// Longest distance between two path samples \[m\].
pub const MAX_SPACING: f64 = 0.5;

/// Most pieces one reference interval is cut into.
pub const MAX_SUBDIVISIONS: usize = 16;

/// Reference rows closer than this to the previous kept row are skipped (standstill) \[m\].
pub const MIN_CHORD: f64 = 1e-6;

/// Iterations of a projection at most: Newton converges quadratically in 2-3; the
/// bisection fallback needs at most ~50 to reach rounding.
const PROJECT_ITERATIONS: usize = 60;

/// A reference path with its Frenet frame (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// Arc length `sigma_i` \[m\], strictly increasing from 0.
    sigma: Vec<f64>,
    /// Sample points `p_i` \[m\].
    px: Vec<f64>,
    py: Vec<f64>,
    /// Heading `psi_i` \[rad\], unwrapped.
    psi: Vec<f64>,
    /// Curvature `kappa_i` \[1/m\].
    kappa: Vec<f64>,
}

/// Where a point lies along a path: the result of [`Path::project`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length `sigma` of the foot point \[m\] (negative before the start).
    pub sigma: f64,
    /// Signed offset `d` from the path, left positive \[m\].
    pub d: f64,
    /// Path heading `psi(sigma)` \[rad\].
    pub psi: f64,
    /// Path curvature `kappa(sigma)` \[1/m\].
    pub kappa: f64,
    /// Index of the interval `[sigma_i, sigma_{i+1}]` holding the foot point; a hint for the
    /// next projection.
    pub segment: usize,
}

/// Cubic Hermite point, first and second derivative at `u` in [0, 1].
fn hermite(p0: [f64; 2], m0: [f64; 2], p1: [f64; 2], m1: [f64; 2], u: f64) -> [[f64; 2]; 3] {
    let (u2, u3) = (u * u, u * u * u);
    let h = [
        2.0 * u3 - 3.0 * u2 + 1.0,
        u3 - 2.0 * u2 + u,
        -2.0 * u3 + 3.0 * u2,
        u3 - u2,
    ];
    let dh = [
        6.0 * u2 - 6.0 * u,
        3.0 * u2 - 4.0 * u + 1.0,
        -6.0 * u2 + 6.0 * u,
        3.0 * u2 - 2.0 * u,
    ];
    let ddh = [
        12.0 * u - 6.0,
        6.0 * u - 4.0,
        -12.0 * u + 6.0,
        6.0 * u - 2.0,
    ];
    let comb =
        |w: &[f64; 4]| [0, 1].map(|j| w[0] * p0[j] + w[1] * m0[j] + w[2] * p1[j] + w[3] * m1[j]);
    [comb(&h), comb(&dh), comb(&ddh)]
}

impl Path {
    /// The path through the reference's positions with its headings as tangents (module
    /// doc). Errors if the reference never moves, or moves against its own heading (reverse
    /// driving: the path frame needs forward motion; use the world frame).
    pub fn from_reference(r: &Reference) -> Result<Self, Error> {
        let rows = r.states();
        let mut keep: Vec<usize> = Vec::with_capacity(rows.len());
        for (k, x) in rows.iter().enumerate() {
            match keep.last() {
                None => keep.push(k),
                Some(&j) => {
                    let (dx, dy) = (x[idx::S] - rows[j][idx::S], x[idx::Y] - rows[j][idx::Y]);
                    let chord = dx.hypot(dy);
                    if chord < MIN_CHORD {
                        continue;
                    }
                    let th = rows[j][idx::THETA];
                    if dx * th.cos() + dy * th.sin() <= 0.0 {
                        return Err(crate::error::ReferenceError::at(
                            k + 1,
                            "theta",
                            "the reference moves against its heading (reverse driving); \
                             the path frame needs forward motion (set optimizer.frame = \"world\")",
                        )
                        .into());
                    }
                    keep.push(k);
                }
            }
        }
        if keep.len() < 2 {
            return Err(Error::reference(
                "the reference does not move, so it defines no path; \
                 set optimizer.frame = \"world\"",
            ));
        }
        let cap = (keep.len() - 1) * MAX_SUBDIVISIONS + 1;
        let mut path = Path {
            sigma: Vec::with_capacity(cap),
            px: Vec::with_capacity(cap),
            py: Vec::with_capacity(cap),
            psi: Vec::with_capacity(cap),
            kappa: Vec::with_capacity(cap),
        };
        let push = |path: &mut Path, q: [[f64; 2]; 3]| {
            let [p, d1, d2] = q;
            let speed = d1[0].hypot(d1[1]);
            let mut psi = d1[1].atan2(d1[0]);
            if let Some(&prev) = path.psi.last() {
                psi = prev + wrap_angle(psi - prev);
            }
            let sigma = match (path.px.last(), path.py.last(), path.sigma.last()) {
                (Some(&x), Some(&y), Some(&s)) => s + (p[0] - x).hypot(p[1] - y),
                _ => 0.0,
            };
            path.sigma.push(sigma);
            path.px.push(p[0]);
            path.py.push(p[1]);
            path.psi.push(psi);
            path.kappa
                .push((d1[0] * d2[1] - d1[1] * d2[0]) / (speed * speed * speed));
        };
        for w in keep.windows(2) {
            let (a, b) = (&rows[w[0]], &rows[w[1]]);
            let p0 = [a[idx::S], a[idx::Y]];
            let p1 = [b[idx::S], b[idx::Y]];
            let chord = (p1[0] - p0[0]).hypot(p1[1] - p0[1]);
            let m0 = [chord * a[idx::THETA].cos(), chord * a[idx::THETA].sin()];
            let m1 = [chord * b[idx::THETA].cos(), chord * b[idx::THETA].sin()];
            let pieces = ((chord / MAX_SPACING).ceil() as usize).clamp(1, MAX_SUBDIVISIONS);
            let first = if path.sigma.is_empty() { 0 } else { 1 };
            for j in first..=pieces {
                let u = j as f64 / pieces as f64;
                push(&mut path, hermite(p0, m0, p1, m1, u));
            }
        }
        if !path.kappa.iter().all(|k| k.is_finite()) {
            return Err(Error::reference(
                "the reference's path has a cusp (non-finite curvature); set optimizer.frame = \"world\"",
            ));
        }
        Ok(path)
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.sigma.len()
    }

    /// Always false: a path has at least two samples.
    pub fn is_empty(&self) -> bool {
        self.sigma.is_empty()
    }

    /// Arc length of the last sample \[m\].
    pub fn length(&self) -> f64 {
        self.sigma[self.sigma.len() - 1]
    }

    /// Interval holding `sigma` and the fraction `u` in it (`u` outside [0, 1] before the
    /// first and after the last sample).
    fn locate(&self, sigma: f64) -> (usize, f64) {
        let n = self.sigma.len();
        let i = self.sigma.partition_point(|&s| s <= sigma).clamp(1, n - 1) - 1;
        let u = (sigma - self.sigma[i]) / (self.sigma[i + 1] - self.sigma[i]);
        (i, u)
    }

    /// [`Path::locate`] searched from the interval `hint` (the previous look-up's interval):
    /// the largest `i <= n - 2` with `sigma_i <= sigma` (0 if none), as `locate` gives, found
    /// by a walk that is short when consecutive queries are close in station.
    fn locate_from(&self, sigma: f64, hint: usize) -> (usize, f64) {
        let n = self.sigma.len();
        // The predicate of `locate`'s partition point (false for a NaN `sigma`).
        let at_or_before = |s: f64| s <= sigma;
        let mut i = hint.min(n - 2);
        while i > 0 && !at_or_before(self.sigma[i]) {
            i -= 1;
        }
        while i + 2 < n && at_or_before(self.sigma[i + 1]) {
            i += 1;
        }
        let u = (sigma - self.sigma[i]) / (self.sigma[i + 1] - self.sigma[i]);
        (i, u)
    }

    /// Chord point, heading and curvature at fraction `u` of interval `i`; before the first
    /// and after the last sample the end tangent is extended straight (zero curvature).
    fn frame_at(&self, i: usize, u: f64) -> ([f64; 2], f64, f64) {
        let n = self.sigma.len();
        let straight = |j: usize, ds: f64| {
            let psi = self.psi[j];
            (
                [self.px[j] + ds * psi.cos(), self.py[j] + ds * psi.sin()],
                psi,
                0.0,
            )
        };
        if i == 0 && u < 0.0 {
            return straight(0, u * (self.sigma[1] - self.sigma[0]));
        }
        if i == n - 2 && u > 1.0 {
            return straight(n - 1, (u - 1.0) * (self.sigma[n - 1] - self.sigma[n - 2]));
        }
        let u = u.clamp(0.0, 1.0);
        let p = [
            self.px[i] + u * (self.px[i + 1] - self.px[i]),
            self.py[i] + u * (self.py[i + 1] - self.py[i]),
        ];
        let psi = self.psi[i] + u * (self.psi[i + 1] - self.psi[i]);
        let kappa = self.kappa[i] + u * (self.kappa[i + 1] - self.kappa[i]);
        (p, psi, kappa)
    }

    /// Curvature `kappa(sigma)` \[1/m\] and its slope `d kappa / d sigma` \[1/m^2\] (zero
    /// beyond the ends).
    pub fn curvature(&self, sigma: f64) -> (f64, f64) {
        let (i, u) = self.locate(sigma);
        self.curvature_in(i, u)
    }

    /// [`Path::curvature`] searched from the interval `hint` and leaving there the interval
    /// found: for queries in station order (the nominal states) each search is a step or
    /// two. The result is the same as `curvature(sigma)` for any `hint` (start with 0).
    pub fn curvature_from(&self, sigma: f64, hint: &mut usize) -> (f64, f64) {
        let (i, u) = self.locate_from(sigma, *hint);
        *hint = i;
        self.curvature_in(i, u)
    }

    fn curvature_in(&self, i: usize, u: f64) -> (f64, f64) {
        if !(0.0..=1.0).contains(&u) {
            return (0.0, 0.0);
        }
        let ds = self.sigma[i + 1] - self.sigma[i];
        (
            self.kappa[i] + u * (self.kappa[i + 1] - self.kappa[i]),
            (self.kappa[i + 1] - self.kappa[i]) / ds,
        )
    }

    /// Signed along-tangent distance of `q` from sample `i`.
    fn along(&self, i: usize, q: [f64; 2]) -> f64 {
        let (s, c) = self.psi[i].sin_cos();
        (q[0] - self.px[i]) * c + (q[1] - self.py[i]) * s
    }

    /// The foot point of `q = (x, y)` \[m\] on the path, searched from the interval `hint`
    /// (use the previous projection's `segment`, or 0): the walk goes forward or back to the
    /// nearest interval whose end samples bracket `q`, so a projection follows the vehicle
    /// along the path even where the path comes back near itself.
    pub fn project(&self, q: [f64; 2], hint: usize) -> Projection {
        let n = self.sigma.len();
        let mut i = hint.min(n - 2);
        // Walk to the bracket along(i) >= 0 > along(i + 1).
        while i > 0 && self.along(i, q) < 0.0 {
            i -= 1;
        }
        while i + 2 < n && self.along(i + 1, q) >= 0.0 {
            i += 1;
        }
        let g0 = self.along(i, q);
        let g1 = self.along(i + 1, q);
        let ds = self.sigma[i + 1] - self.sigma[i];
        let u = if g0 < 0.0 && i == 0 {
            g0 / ds
        } else if g1 >= 0.0 && i == n - 2 {
            1.0 + g1 / ds
        } else {
            self.solve_foot(i, q, g0, g1)
        };
        let (p, psi, kappa) = self.frame_at(i, u);
        let (s, c) = psi.sin_cos();
        Projection {
            sigma: self.sigma[i] + u * ds,
            d: -(q[0] - p[0]) * s + (q[1] - p[1]) * c,
            psi,
            kappa,
            segment: i,
        }
    }

    /// The root `u` in [0, 1] of `f(u) = (q - c(u)) . t(psi(u))` on interval `i`, with
    /// `f(0) = g0 >= 0 > g1 = f(1)`: Newton steps kept inside the shrinking bracket.
    fn solve_foot(&self, i: usize, q: [f64; 2], g0: f64, g1: f64) -> f64 {
        let (dx, dy) = (self.px[i + 1] - self.px[i], self.py[i + 1] - self.py[i]);
        let dpsi = self.psi[i + 1] - self.psi[i];
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut u = g0 / (g0 - g1);
        for _ in 0..PROJECT_ITERATIONS {
            let psi = self.psi[i] + u * dpsi;
            let (s, c) = psi.sin_cos();
            let (rx, ry) = (q[0] - self.px[i] - u * dx, q[1] - self.py[i] - u * dy);
            let f = rx * c + ry * s;
            if f == 0.0 {
                return u;
            }
            if f > 0.0 {
                lo = u;
            } else {
                hi = u;
            }
            let df = -(dx * c + dy * s) + (-rx * s + ry * c) * dpsi;
            let next = u - f / df;
            let next = if next.is_finite() && next >= lo && next <= hi {
                next
            } else {
                0.5 * (lo + hi)
            };
            if (next - u).abs() < 1e-14 {
                return next;
            }
            u = next;
        }
        u
    }

    /// The foot point of `q` searched over the whole path: of the intervals that bracket
    /// `q`, the one nearest to it (for a first projection, with no previous one as a hint).
    /// O(samples).
    pub fn project_nearest(&self, q: [f64; 2]) -> Projection {
        let n = self.sigma.len();
        let mut best = self.project(q, 0);
        let mut prev = self.along(0, q);
        for i in 0..n - 1 {
            let next = self.along(i + 1, q);
            if prev >= 0.0 && next < 0.0 {
                let pr = self.project(q, i);
                if pr.d.abs() < best.d.abs() {
                    best = pr;
                }
            }
            prev = next;
        }
        let last = self.project(q, n - 2);
        if last.d.abs() < best.d.abs() {
            last
        } else {
            best
        }
    }

    /// The world point at arc length `sigma` and offset `d` \[m\], and the path heading there.
    pub fn point(&self, sigma: f64, d: f64) -> ([f64; 2], f64) {
        let (i, u) = self.locate(sigma);
        let (p, psi, _) = self.frame_at(i, u);
        let (s, c) = psi.sin_cos();
        ([p[0] - d * s, p[1] + d * c], psi)
    }

    /// A world state `[s, y, theta, delta, v, alpha]` in path coordinates
    /// `[sigma, d, theta - psi, delta, v, alpha]`; `hint` as in [`Path::project`], updated.
    pub fn to_frenet(&self, x: &State, hint: &mut usize) -> State {
        let pr = self.project([x[idx::S], x[idx::Y]], *hint);
        *hint = pr.segment;
        let mut f = *x;
        f[idx::S] = pr.sigma;
        f[idx::Y] = pr.d;
        f[idx::THETA] = wrap_angle(x[idx::THETA] - pr.psi);
        f
    }

    /// A path-coordinate state back in world coordinates (inverse of [`Path::to_frenet`]).
    pub fn to_world(&self, f: &State) -> State {
        let (p, psi) = self.point(f[idx::S], f[idx::Y]);
        let mut x = *f;
        x[idx::S] = p[0];
        x[idx::Y] = p[1];
        x[idx::THETA] = f[idx::THETA] + psi;
        x
    }

    /// The reference in path coordinates (each row projected, searching on from the
    /// previous row), carrying the path curvature at each row.
    pub fn frenet_reference(&self, r: &Reference) -> Result<Reference, Error> {
        let mut hint = 0;
        let mut xs = Vec::with_capacity(r.states().len());
        let mut kappa = Vec::with_capacity(r.states().len());
        for x in r.states() {
            let f = self.to_frenet(x, &mut hint);
            kappa.push(self.curvature(f[idx::S]).0);
            xs.push(f);
        }
        Reference::new(r.times().to_vec(), xs)?.with_curvature(kappa)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::Segment;

    /// Round trips are exact up to the rounding of a few dozen operations on coordinates of
    /// ~100 m: 1e-9 m is a million ulps of margin at that size.
    const ROUND_TRIP_TOL: f64 = 1e-9;

    /// A circle of radius R sampled 0.1 s apart at 20 m/s: the Hermite curve through
    /// points 2 m apart with exact tangents deviates from the circle by O(h^4 / R^3)
    /// (~1e-7 m at h = 2 m, R = 100 m), its curvature by O(h^2 / R^3) ~ 4e-6 1/m; between
    /// samples the chord lies inside the arc by up to the sagitta MAX_SPACING^2 / (8 R)
    /// (3.1e-4 m at R = 100 m).
    const CIRCLE_POS_TOL: f64 = MAX_SPACING * MAX_SPACING / (8.0 * 100.0) + 1e-5;
    const CIRCLE_KAPPA_TOL: f64 = 2e-5;

    fn circle(radius: f64) -> Reference {
        // Constant steering gives an arc of radius L / tan(steer).
        let steer = (2.8 / radius).atan();
        let seg = Segment {
            duration: 20.0,
            speed: 20.0,
            steer,
        };
        Reference::from_segments([0.0, 0.0, 0.0], &[seg], 0.1, 2.8).unwrap()
    }

    #[test]
    fn circle_has_its_radius_and_arc_length() {
        let r = circle(100.0);
        let p = Path::from_reference(&r).unwrap();
        // 400 m of arc: chord sums at 0.5 m short by h^2 / (24 R^2) relative.
        let want = 400.0 * (1.0 - 0.25 / (24.0 * 1e4));
        assert!((p.length() - want).abs() < 1e-3, "{}", p.length());
        for k in [0.0, 57.3, 200.0, 399.0] {
            let (kappa, dk) = p.curvature(k);
            assert!((kappa - 0.01).abs() < CIRCLE_KAPPA_TOL, "{kappa}");
            assert!(dk.abs() < 1e-4, "{dk}");
            // Points lie on the circle centred at (0, R).
            let (q, psi) = p.point(k, 0.0);
            let rad = q[0].hypot(q[1] - 100.0);
            assert!((rad - 100.0).abs() < CIRCLE_POS_TOL, "{rad}");
            assert!((psi - k / 100.0).abs() < 1e-4, "{psi}");
        }
    }

    /// The hinted search is only a different walk to the same interval: its answer must be
    /// bit-identical to the unhinted one for any hint, on queries in station order (as the
    /// nominal states are), out of order, beyond both ends, on sample stations and NaN.
    #[test]
    fn hinted_curvature_is_the_unhinted_one() {
        use rand::{RngExt, SeedableRng};
        use rand_chacha::ChaCha8Rng;
        let r = Reference::from_segments(
            [0.0, 0.0, 0.0],
            &[
                Segment {
                    duration: 3.0,
                    speed: 15.0,
                    steer: 0.0,
                },
                Segment {
                    duration: 4.0,
                    speed: 15.0,
                    steer: 0.05,
                },
                Segment {
                    duration: 4.0,
                    speed: 15.0,
                    steer: -0.03,
                },
            ],
            0.1,
            2.8,
        )
        .unwrap();
        let p = Path::from_reference(&r).unwrap();
        let len = p.length();
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let same = |a: (f64, f64), b: (f64, f64)| {
            a.0.to_bits() == b.0.to_bits() && a.1.to_bits() == b.1.to_bits()
        };
        // Monotone runs from a random start, with a carried hint.
        for _ in 0..200 {
            let mut s = rng.random_range(-20.0..len);
            let step = rng.random_range(0.0..3.0);
            let mut hint = 0;
            for _ in 0..251 {
                let got = p.curvature_from(s, &mut hint);
                assert!(same(got, p.curvature(s)), "sigma {s}");
                s += step;
            }
        }
        // Random order with a carried hint, and random hints (beyond the end too).
        let mut hint = 0;
        for _ in 0..20_000 {
            let s = rng.random_range(-30.0..len + 30.0);
            assert!(
                same(p.curvature_from(s, &mut hint), p.curvature(s)),
                "sigma {s}"
            );
            let mut h = rng.random_range(0..p.len() + 5);
            assert!(
                same(p.curvature_from(s, &mut h), p.curvature(s)),
                "sigma {s}"
            );
        }
        // Exactly on the samples, the ends, and NaN.
        for (k, &s) in p.sigma.iter().enumerate() {
            for h0 in [0, k.saturating_sub(1), k, k + 1, p.len()] {
                let mut h = h0;
                assert!(
                    same(p.curvature_from(s, &mut h), p.curvature(s)),
                    "sample {k}"
                );
            }
        }
        for s in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for h0 in [0, p.len() / 2, p.len()] {
                let mut h = h0;
                let (a, b) = (p.curvature_from(s, &mut h), p.curvature(s));
                assert!(same(a, b) || (a.0.is_nan() && b.0.is_nan()), "sigma {s}");
            }
        }
    }

    #[test]
    fn frenet_of_points_off_a_circle_is_radial_distance() {
        let p = Path::from_reference(&circle(100.0)).unwrap();
        // A point at angle phi on a circle of radius 100 - d about the centre (0, 100).
        for (phi, d) in [(0.3, 1.5), (1.2, -2.0), (3.5, 0.7)] {
            let q = [
                (100.0 - d) * f64::sin(phi),
                100.0 - (100.0 - d) * f64::cos(phi),
            ];
            let pr = p.project_nearest(q);
            assert!((pr.d - d).abs() < CIRCLE_POS_TOL, "{} vs {d}", pr.d);
            assert!((pr.sigma - 100.0 * phi).abs() < 1e-3, "{}", pr.sigma);
        }
    }

    #[test]
    fn world_and_frenet_are_inverse() {
        let p = Path::from_reference(&circle(60.0)).unwrap();
        let mut hint = 0;
        for k in 0..200 {
            let sigma = -5.0 + 2.1 * k as f64;
            let d = 3.0 * f64::sin(0.37 * k as f64);
            let f = State::new(sigma, d, 0.05, 0.01, 19.0, 0.3);
            let x = p.to_world(&f);
            let back = p.to_frenet(&x, &mut hint);
            assert!(
                (back - f).amax() < ROUND_TRIP_TOL,
                "{k}: {}",
                (back - f).amax()
            );
        }
    }

    #[test]
    fn straight_path_along_s_is_the_world_frame() {
        let seg = Segment {
            duration: 5.0,
            speed: 10.0,
            steer: 0.0,
        };
        let r = Reference::from_segments([3.0, 0.0, 0.0], &[seg], 0.1, 2.8).unwrap();
        let p = Path::from_reference(&r).unwrap();
        let x = State::new(20.0, 1.3, 0.2, 0.0, 10.0, 0.0);
        let f = p.to_frenet(&x, &mut 0);
        assert!((f[idx::S] - 17.0).abs() < ROUND_TRIP_TOL);
        assert!((f[idx::Y] - 1.3).abs() < ROUND_TRIP_TOL);
        assert!((f[idx::THETA] - 0.2).abs() < ROUND_TRIP_TOL);
    }

    #[test]
    fn standstill_and_reverse_are_errors() {
        let still = State::new(1.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        let r = Reference::new(vec![0.0, 1.0], vec![still, still]).unwrap();
        assert!(Path::from_reference(&r).is_err());
        let back = State::new(0.0, 1.0, 0.0, 0.0, 1.0, 0.0);
        let r = Reference::new(vec![0.0, 1.0], vec![still, back]).unwrap();
        let e = Path::from_reference(&r).unwrap_err();
        assert!(e.to_string().contains("reverse"), "{e}");
    }
}
