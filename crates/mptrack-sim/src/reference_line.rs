//! The reference line of a road: a planar curve `r(s)` parametrised by arc length `s` (m),
//! with heading `phi(s)` (rad) and curvature `kappa(s) = phi'(s)` (1/m, left positive), and
//! the Frenet frame it induces.
//!
//! # Pieces
//!
//! The line is a chain of pieces of curvature linear in the arc length: a line
//! (`kappa = 0`), an arc (`kappa = const`) or a clothoid (`kappa` linear from `kappa_0` to
//! `kappa_1` over its length `l`). On a piece that starts at `s_0` with pose
//! `(x_0, y_0, phi_0)`, with `u = s - s_0`:
//!
//! ```text
//! kappa(u) = kappa_0 + c u,                    c = (kappa_1 - kappa_0) / l
//! phi(u)   = phi_0 + kappa_0 u + c u^2 / 2
//! r(u)     = (x_0, y_0) + int_0^u (cos phi, sin phi) dtau
//! ```
//!
//! For `c = 0` the integral is closed: `r(u) = r_0 + u sinc(kappa_0 u / 2) (cos, sin)(phi_0 +
//! kappa_0 u / 2)` (a chord of length `u sinc(kappa_0 u / 2)` at the mean heading, exact also
//! for a line). For a clothoid it is a Fresnel integral, evaluated by `GL_NODES`-point
//! Gauss-Legendre quadrature; curved pieces are cut into sub-pieces that turn by at most
//! `MAX_SUB_TURN` and are at most `MAX_SUB_LENGTH` long, so that the quadrature is exact to
//! rounding and the projection below converges from its first guess. Before `s = 0` and
//! beyond `s = length` the line continues straight along its end headings.
//!
//! # Polylines
//!
//! A polyline `P_0 .. P_m` (m) becomes a chain of biarcs: the tangent at each vertex is
//! that of the circle through it and its two neighbours (at the ends: through the first or
//! last three points), and each pair of consecutive vertices is joined by two arcs of equal
//! tangent lengths `d` that meet with a common tangent,
//!
//! ```text
//! d = |v|^2 / (v.t + sqrt((v.t)^2 + 2 (1 - t_0.t_1) |v|^2)),   v = P_1 - P_0, t = t_0 + t_1
//! ```
//!
//! so the line passes through every point with continuous heading and piecewise constant
//! curvature, and points sampled from a circle give that circle. Points closer than
//! `DUPLICATE_POINT_DISTANCE` to the previous kept point are dropped; a vertex where the
//! polyline turns by more than `MAX_VERTEX_TURN` is an error.
//!
//! # Frenet frame
//!
//! With the unit tangent `t(s) = (cos phi, sin phi)` and left normal `n(s) = (-sin phi,
//! cos phi)`, a point at station `s` and offset `y` (m, left positive) is
//!
//! ```text
//! p = r(s) + y n(s)
//! ```
//!
//! and [`ReferenceLine::to_frenet`] inverts it by the closest point: `s` minimises `|p -
//! r(s)|` (Newton on `(p - r(u)) . t(u) = 0` per sub-piece, clamped to it, the best over the
//! pieces), `y = t(s) x (p - r(s))`. The inverse is unique within `|y| < 1 / |kappa|` of the
//! line where the line does not come back near itself (self-overlap is not supported). A
//! body at `(s, y)` with heading `phi(s) + theta` relative to the line and speed `v` moves as
//!
//! ```text
//! s' = v cos(theta) / (1 - kappa(s) y),   y' = v sin(theta)
//! ```
//!
//! and a path at constant offset `y` has curvature `kappa / (1 - kappa y)`.
//!
//! The default line (no geometry) is the `x` axis from the origin: there `to_world` and
//! `to_frenet` are the identity, bit for bit.

use mptrack::error::SettingsError;

/// Most points of a polyline reference line.
pub const MAX_POINTS: usize = 10_000;

/// Largest `|x|`, `|y|` of a reference-line point and largest length of a line \[m\]
/// (1000 km); also the bound of host and actor positions (re-exported as
/// `crate::road::MAX_POSITION`).
pub const MAX_POSITION: f64 = 1e6;

/// Most segments of a reference line.
pub const MAX_SEGMENTS: usize = 10_000;

/// Largest `|curvature|` of a segment (1/m): a radius of 2 m, tighter than any road.
pub const MAX_CURVATURE: f64 = 0.5;

/// Polyline points closer than this to the previous kept point are dropped as duplicates (m).
pub const DUPLICATE_POINT_DISTANCE: f64 = 1e-6;

/// Largest turn of a polyline at one vertex (rad): a sharper corner is not a road (and the
/// biarc through it would loop).
pub const MAX_VERTEX_TURN: f64 = std::f64::consts::FRAC_PI_2;

/// Largest heading change of one sub-piece (rad).
const MAX_SUB_TURN: f64 = 0.1;

/// Largest length of one clothoid sub-piece (m).
const MAX_SUB_LENGTH: f64 = 10.0;

/// Newton iterations of the projection on one sub-piece: the first guess (the projection on
/// the chord) is within `l (turn)^2 / 8` of the foot point, and each iteration squares the
/// relative error, so four reach rounding from `MAX_SUB_TURN = 0.1`.
const NEWTON_ITERATIONS: usize = 4;

/// Number of Gauss-Legendre nodes of the clothoid quadrature: exact for polynomials of
/// degree 15, so on a sub-piece turning by `<= 0.1` rad the error is far below rounding.
const GL_NODES: usize = 8;
/// Gauss-Legendre nodes on `[-1, 1]` (positive half; the rule is symmetric).
const GL_X: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
/// Gauss-Legendre weights of `GL_X`.
const GL_W: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

/// One road geometry segment as written in `road.segments`: exactly one of `line`, `arc` or
/// `clothoid` (its length, m) with the curvature fields of its kind (1/m, left positive).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadSegment {
    /// Length of a straight segment (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line: Option<f64>,
    /// Length of a circular arc (m); needs `curvature`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arc: Option<f64>,
    /// Curvature of an arc (1/m, left positive).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curvature: Option<f64>,
    /// Length of a clothoid (m); needs `curvature_start` and `curvature_end`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clothoid: Option<f64>,
    /// Curvature at the start of a clothoid (1/m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curvature_start: Option<f64>,
    /// Curvature at the end of a clothoid (1/m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curvature_end: Option<f64>,
}

impl RoadSegment {
    /// A straight segment of `length` m.
    pub fn line(length: f64) -> Self {
        Self {
            line: Some(length),
            ..Self::default()
        }
    }

    /// An arc of `length` m and `curvature` 1/m.
    pub fn arc(length: f64, curvature: f64) -> Self {
        Self {
            arc: Some(length),
            curvature: Some(curvature),
            ..Self::default()
        }
    }

    /// A clothoid of `length` m from curvature `k0` to `k1` (1/m).
    pub fn clothoid(length: f64, k0: f64, k1: f64) -> Self {
        Self {
            clothoid: Some(length),
            curvature_start: Some(k0),
            curvature_end: Some(k1),
            ..Self::default()
        }
    }

    /// `(length, kappa_0, kappa_1)` after checking the kind and the values; `field` is the
    /// segment's dotted path (`road.segments[i]`).
    pub fn resolve(&self, field: &str) -> Result<(f64, f64, f64), SettingsError> {
        let kinds = [self.line, self.arc, self.clothoid]
            .iter()
            .filter(|k| k.is_some())
            .count();
        if kinds != 1 {
            return Err(SettingsError::new(
                field,
                "give exactly one of `line`, `arc` or `clothoid` (its length in m)",
            ));
        }
        let curv = |name: &str, k: Option<f64>| -> Result<f64, SettingsError> {
            let f = format!("{field}.{name}");
            let k = k.ok_or_else(|| SettingsError::new(&f, "is required (1/m)"))?;
            mptrack::error::in_range(&f, k, -MAX_CURVATURE, MAX_CURVATURE)?;
            Ok(k)
        };
        let unused = |name: &str, k: Option<f64>, kind: &str| match k {
            Some(_) => Err(SettingsError::new(
                format!("{field}.{name}"),
                format!("does not apply to a `{kind}` segment"),
            )),
            None => Ok(()),
        };
        let length = |name: &str, l: f64| -> Result<f64, SettingsError> {
            let f = format!("{field}.{name}");
            mptrack::error::positive(&f, l)?;
            mptrack::error::in_range(&f, l, 0.0, MAX_POSITION)?;
            Ok(l)
        };
        if let Some(l) = self.line {
            unused("curvature", self.curvature, "line")?;
            unused("curvature_start", self.curvature_start, "line")?;
            unused("curvature_end", self.curvature_end, "line")?;
            Ok((length("line", l)?, 0.0, 0.0))
        } else if let Some(l) = self.arc {
            unused("curvature_start", self.curvature_start, "arc")?;
            unused("curvature_end", self.curvature_end, "arc")?;
            let k = curv("curvature", self.curvature)?;
            Ok((length("arc", l)?, k, k))
        } else {
            let l = self.clothoid.unwrap_or_default();
            unused("curvature", self.curvature, "clothoid")?;
            let k0 = curv("curvature_start", self.curvature_start)?;
            let k1 = curv("curvature_end", self.curvature_end)?;
            Ok((length("clothoid", l)?, k0, k1))
        }
    }
}

/// One sub-piece of curvature linear in `u = s - s0`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    /// Start station `s_0` (m).
    s0: f64,
    /// Start point (m).
    x0: f64,
    y0: f64,
    /// Start heading `phi_0` (rad).
    phi0: f64,
    /// Length (m), > 0.
    len: f64,
    /// Curvature at the start `kappa_0` (1/m).
    k0: f64,
    /// Curvature slope `c` (1/m^2).
    c: f64,
    /// Index of the segment (or polyline span) it belongs to.
    source: usize,
}

/// `sin(x) / x`, with its Taylor series near 0 (where the quotient loses digits).
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

/// Wraps an angle into `(-pi, pi]`.
fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

impl Piece {
    fn heading(&self, u: f64) -> f64 {
        self.phi0 + self.k0 * u + 0.5 * self.c * u * u
    }

    fn curvature(&self, u: f64) -> f64 {
        self.k0 + self.c * u
    }

    /// The point at `u in [0, len]`.
    fn point(&self, u: f64) -> (f64, f64) {
        if self.c == 0.0 {
            let half = 0.5 * self.k0 * u;
            let chord = u * sinc(half);
            let (sd, cd) = (self.phi0 + half).sin_cos();
            return (self.x0 + chord * cd, self.y0 + chord * sd);
        }
        // Gauss-Legendre on [0, u].
        let (mut ix, mut iy) = (0.0, 0.0);
        let h = 0.5 * u;
        for i in 0..GL_NODES / 2 {
            for sign in [-1.0, 1.0] {
                let tau = h + sign * h * GL_X[i];
                let (sp, cp) = self.heading(tau).sin_cos();
                ix += GL_W[i] * cp;
                iy += GL_W[i] * sp;
            }
        }
        (self.x0 + h * ix, self.y0 + h * iy)
    }

    /// Foot point of `p` on the piece: `(u, squared distance)`, `u` clamped to `[0, len]`.
    fn project(&self, p: (f64, f64)) -> (f64, f64) {
        let (x1, y1) = self.point(self.len);
        let (cx, cy) = (x1 - self.x0, y1 - self.y0);
        let c2 = cx * cx + cy * cy;
        let mut u = if c2 > 0.0 {
            (((p.0 - self.x0) * cx + (p.1 - self.y0) * cy) / c2).clamp(0.0, 1.0) * self.len
        } else {
            0.0
        };
        if self.k0 != 0.0 || self.c != 0.0 {
            for _ in 0..NEWTON_ITERATIONS {
                let (rx, ry) = self.point(u);
                let (sp, cp) = self.heading(u).sin_cos();
                let (dx, dy) = (p.0 - rx, p.1 - ry);
                let f = dx * cp + dy * sp;
                let df = -1.0 + self.curvature(u) * (-dx * sp + dy * cp);
                if df >= -1e-3 {
                    break; // near the centre of curvature: keep the current guess
                }
                u = (u - f / df).clamp(0.0, self.len);
            }
        }
        let (rx, ry) = self.point(u);
        let d2 = (p.0 - rx).powi(2) + (p.1 - ry).powi(2);
        (u, d2)
    }
}

/// A reference line: pieces of linear curvature (see the module doc), straight beyond its
/// ends.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceLine {
    /// Start pose `(x, y, phi)` (m, m, rad).
    start: (f64, f64, f64),
    /// End pose.
    end: (f64, f64, f64),
    pieces: Vec<Piece>,
    length: f64,
    /// Runs of `CHUNK` consecutive pieces for the projection: `(first piece, start x, start
    /// y, length)`; every point of a run is within its length of its start.
    chunks: Vec<(usize, f64, f64, f64)>,
}

/// Pieces per run of the projection's two-level search.
const CHUNK: usize = 16;

impl Default for ReferenceLine {
    fn default() -> Self {
        Self::straight((0.0, 0.0, 0.0))
    }
}

impl ReferenceLine {
    /// The straight line through `origin = (x, y, phi)` (m, m, rad), of length 0 (it is all
    /// continuation).
    pub fn straight(origin: (f64, f64, f64)) -> Self {
        Self {
            start: origin,
            end: origin,
            pieces: Vec::new(),
            length: 0.0,
            chunks: Vec::new(),
        }
    }

    /// The line from `origin = [x, y, phi]` through the `segments` (validated; errors name
    /// `road.origin` and `road.segments[i]`).
    pub fn from_segments(
        origin: [f64; 3],
        segments: &[RoadSegment],
    ) -> Result<Self, SettingsError> {
        for (i, v) in origin.iter().enumerate() {
            mptrack::error::in_range(format!("road.origin[{i}]"), *v, -MAX_POSITION, MAX_POSITION)?;
        }
        if segments.len() > MAX_SEGMENTS {
            return Err(SettingsError::new(
                "road.segments",
                format!("at most {MAX_SEGMENTS} segments, got {}", segments.len()),
            ));
        }
        let mut spans = Vec::with_capacity(segments.len());
        let mut total = 0.0;
        for (i, seg) in segments.iter().enumerate() {
            let span = seg.resolve(&format!("road.segments[{i}]"))?;
            total += span.0;
            spans.push(span);
        }
        if total > MAX_POSITION {
            return Err(SettingsError::new(
                "road.segments",
                format!("total length {total} m exceeds {} m", MAX_POSITION),
            ));
        }
        let mut line = Self::straight((origin[0], origin[1], origin[2]));
        for (i, &(l, k0, k1)) in spans.iter().enumerate() {
            line.push(l, k0, k1, i);
        }
        line.build_chunks();
        Ok(line)
    }

    /// The line through the polyline `points` (m) as a chain of biarcs (see the module
    /// doc). Errors name `road.points` / `road.points[i]`.
    pub fn from_points(points: &[(f64, f64)]) -> Result<Self, SettingsError> {
        if points.len() > MAX_POINTS {
            return Err(SettingsError::new(
                "road.points",
                format!("at most {MAX_POINTS} points, got {}", points.len()),
            ));
        }
        let mut kept: Vec<(f64, f64)> = Vec::with_capacity(points.len());
        let mut index: Vec<usize> = Vec::with_capacity(points.len());
        for (i, &(x, y)) in points.iter().enumerate() {
            for (c, v) in [x, y].iter().enumerate() {
                mptrack::error::in_range(
                    format!("road.points[{i}][{c}]"),
                    *v,
                    -MAX_POSITION,
                    MAX_POSITION,
                )?;
            }
            if let Some(&(px, py)) = kept.last()
                && (x - px).hypot(y - py) < DUPLICATE_POINT_DISTANCE
            {
                continue;
            }
            kept.push((x, y));
            index.push(i);
        }
        if kept.len() < 2 {
            return Err(SettingsError::new(
                "road.points",
                format!(
                    "needs at least 2 distinct points (closer than {DUPLICATE_POINT_DISTANCE} m count as one), got {}",
                    kept.len()
                ),
            ));
        }
        let m = kept.len();
        let dir = |i: usize| {
            let (a, b) = (kept[i], kept[i + 1]);
            (b.1 - a.1).atan2(b.0 - a.0)
        };
        let len = |i: usize| {
            let (a, b) = (kept[i], kept[i + 1]);
            (b.0 - a.0).hypot(b.1 - a.1)
        };
        // Tangent-chord angles at interior vertex i (between chords i-1 and i): alpha_1 of
        // the chord before, alpha_2 = beta - alpha_1 of the chord after.
        let mut alpha = vec![(0.0, 0.0); m];
        for i in 1..m - 1 {
            let beta = wrap(dir(i) - dir(i - 1));
            if beta.abs() > MAX_VERTEX_TURN {
                return Err(SettingsError::new(
                    format!("road.points[{}]", index[i]),
                    format!(
                        "the polyline turns by {:.3} rad here, more than {MAX_VERTEX_TURN:.3} rad",
                        beta.abs()
                    ),
                ));
            }
            let (c1, c2) = (len(i - 1), len(i));
            let a1 = (c1 * beta.sin()).atan2(c2 + c1 * beta.cos());
            alpha[i] = (a1, beta - a1);
        }
        let mut tangent = vec![0.0; m];
        if m == 2 {
            tangent[0] = dir(0);
            tangent[1] = dir(0);
        } else {
            tangent[0] = dir(0) - alpha[1].0;
            for i in 1..m - 1 {
                tangent[i] = dir(i - 1) + alpha[i].0;
            }
            tangent[m - 1] = dir(m - 2) + alpha[m - 2].1;
        }
        let mut line = Self::straight((kept[0].0, kept[0].1, tangent[0]));
        for i in 0..m - 1 {
            let (p0, p1) = (kept[i], kept[i + 1]);
            // Unwrapped headings: phi_1 = phi_0 + the turn of the tangent.
            let phi0 = line.end.2;
            let phi1 = phi0 + wrap(tangent[i + 1] - wrap(phi0));
            let (t0, t1) = ((phi0.cos(), phi0.sin()), (phi1.cos(), phi1.sin()));
            let v = (p1.0 - p0.0, p1.1 - p0.1);
            let vv = v.0 * v.0 + v.1 * v.1;
            let vt = v.0 * (t0.0 + t1.0) + v.1 * (t0.1 + t1.1);
            let tt = t0.0 * t1.0 + t0.1 * t1.1;
            let disc = vt * vt + 2.0 * (1.0 - tt) * vv;
            let den = vt + disc.max(0.0).sqrt();
            if den.is_nan() || den <= 0.0 {
                return Err(SettingsError::new(
                    format!("road.points[{}]", index[i + 1]),
                    "the polyline doubles back here",
                ));
            }
            let d = vv / den;
            let joint = (
                0.5 * (p0.0 + d * t0.0 + p1.0 - d * t1.0),
                0.5 * (p0.1 + d * t0.1 + p1.1 - d * t1.1),
            );
            line.push_arc_to(joint, i);
            line.push_arc_to(p1, i);
        }
        line.build_chunks();
        Ok(line)
    }

    fn build_chunks(&mut self) {
        self.chunks = self
            .pieces
            .chunks(CHUNK)
            .enumerate()
            .map(|(c, run)| {
                let len = run.iter().map(|p| p.len).sum::<f64>();
                (c * CHUNK, run[0].x0, run[0].y0, len)
            })
            .collect();
    }

    /// Projects `p` on the pieces of run `c`, keeping the best `(s, d2)`.
    fn project_chunk(&self, c: usize, p: (f64, f64), best: &mut (f64, f64)) {
        let first = self.chunks[c].0;
        let last = (first + CHUNK).min(self.pieces.len());
        for pc in &self.pieces[first..last] {
            let lb = (p.0 - pc.x0).hypot(p.1 - pc.y0) - pc.len;
            if lb > 0.0 && lb * lb >= best.1 {
                continue;
            }
            let (u, d2) = pc.project(p);
            if d2 < best.1 {
                *best = (pc.s0 + u, d2);
            }
        }
    }

    /// Appends an arc from the end pose through `target` (a zero-length arc is skipped).
    fn push_arc_to(&mut self, target: (f64, f64), source: usize) {
        let (x0, y0, phi) = self.end;
        let (cx, cy) = (target.0 - x0, target.1 - y0);
        let chord = cx.hypot(cy);
        if chord < DUPLICATE_POINT_DISTANCE {
            return;
        }
        // Half the turn: the tangent-chord angle.
        let (sp, cp) = phi.sin_cos();
        let half = (cp * cy - sp * cx).atan2(cp * cx + sp * cy);
        let len = chord / sinc(half);
        let k = 2.0 * half / len;
        self.push(len, k, k, source);
        // Snap the end point to the target (removes the rounding of the chord formula).
        self.end.0 = target.0;
        self.end.1 = target.1;
    }

    /// Appends a segment of length `l` with curvature linear from `k0` to `k1`, cut into
    /// sub-pieces.
    fn push(&mut self, l: f64, k0: f64, k1: f64, source: usize) {
        let turn = l * k0.abs().max(k1.abs());
        let mut m = 1usize;
        if k0 != 0.0 || k1 != 0.0 {
            m = m.max((turn / MAX_SUB_TURN).ceil() as usize);
        }
        if k0 != k1 {
            m = m.max((l / MAX_SUB_LENGTH).ceil() as usize);
        }
        let c = (k1 - k0) / l;
        for i in 0..m {
            let u0 = l * i as f64 / m as f64;
            let u1 = l * (i + 1) as f64 / m as f64;
            let (x0, y0, phi0) = self.end;
            let p = Piece {
                s0: self.length,
                x0,
                y0,
                phi0,
                len: u1 - u0,
                k0: k0 + c * u0,
                c,
                source,
            };
            let (x1, y1) = p.point(p.len);
            self.end = (x1, y1, p.heading(p.len));
            self.length += p.len;
            self.pieces.push(p);
        }
    }

    /// Total length of the curved part (m); 0 for the default straight line.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Whether every piece is straight (the curvature is zero everywhere).
    pub fn is_straight(&self) -> bool {
        self.pieces.iter().all(|p| p.k0 == 0.0 && p.c == 0.0)
    }

    /// Whether this is the `x` axis from the origin (Frenet = world, bit for bit).
    pub fn is_identity(&self) -> bool {
        self.pieces.is_empty() && self.start == (0.0, 0.0, 0.0)
    }

    /// The piece containing station `s` in `[0, length]`.
    fn piece_at(&self, s: f64) -> Option<&Piece> {
        if self.pieces.is_empty() || !(s >= 0.0 && s <= self.length) {
            return None;
        }
        let i = self.pieces.partition_point(|p| p.s0 <= s).saturating_sub(1);
        Some(&self.pieces[i])
    }

    /// `(x, y, phi)` at station `s` (m, m, rad); straight continuation outside
    /// `[0, length]`. The heading is continuous (not wrapped).
    pub fn pose_at(&self, s: f64) -> (f64, f64, f64) {
        if let Some(p) = self.piece_at(s) {
            let u = (s - p.s0).min(p.len);
            let (x, y) = p.point(u);
            return (x, y, p.heading(u));
        }
        let ((x0, y0, phi), u) = if s < 0.0 {
            (self.start, s)
        } else {
            (self.end, s - self.length)
        };
        let (sp, cp) = phi.sin_cos();
        (x0 + u * cp, y0 + u * sp, phi)
    }

    /// Heading `phi(s)` (rad).
    pub fn heading_at(&self, s: f64) -> f64 {
        match self.piece_at(s) {
            Some(p) => p.heading((s - p.s0).min(p.len)),
            None if s < 0.0 => self.start.2,
            None => self.end.2,
        }
    }

    /// Curvature `kappa(s)` (1/m, left positive); 0 outside `[0, length]`.
    pub fn curvature_at(&self, s: f64) -> f64 {
        self.piece_at(s)
            .map_or(0.0, |p| p.curvature((s - p.s0).min(p.len)))
    }

    /// The largest `|kappa|` over `[s_from, s_to]`, sampled at the piece ends (exact: the
    /// curvature is linear on each piece) (1/m).
    pub fn max_abs_curvature(&self, s_from: f64, s_to: f64) -> f64 {
        let mut k: f64 = 0.0;
        for p in &self.pieces {
            if p.s0 + p.len < s_from || p.s0 > s_to {
                continue;
            }
            k = k.max(p.k0.abs()).max(p.curvature(p.len).abs());
        }
        k
    }

    /// The largest left curvature `max(0, kappa)` of the line (1/m).
    pub fn max_left_curvature(&self) -> f64 {
        self.pieces
            .iter()
            .fold(0.0, |k: f64, p| k.max(p.k0).max(p.curvature(p.len)))
    }

    /// The world point at station `s` and offset `y` (m): `r(s) + y n(s)`.
    pub fn to_world(&self, s: f64, offset: f64) -> (f64, f64) {
        if self.is_identity() {
            return (s, offset);
        }
        let (x, y, phi) = self.pose_at(s);
        let (sp, cp) = phi.sin_cos();
        (x - offset * sp, y + offset * cp)
    }

    /// The world pose of a body at station `s`, offset `y` and heading `theta` relative to
    /// the line: `(x, y, phi(s) + theta)`.
    pub fn pose_to_world(&self, s: f64, offset: f64, theta: f64) -> (f64, f64, f64) {
        if self.is_identity() {
            return (s, offset, theta);
        }
        let (x, y, phi) = self.pose_at(s);
        let (sp, cp) = phi.sin_cos();
        (x - offset * sp, y + offset * cp, phi + theta)
    }

    /// `(s, offset)` of the world point `(x, y)` (m): the closest point of the line (see
    /// the module doc).
    pub fn to_frenet(&self, x: f64, y: f64) -> (f64, f64) {
        if self.is_identity() {
            return (x, y);
        }
        let p = (x, y);
        // Continuations: the part of the start line before s = 0, the end line after.
        let along = |o: (f64, f64, f64)| {
            let (sp, cp) = o.2.sin_cos();
            let (dx, dy) = (x - o.0, y - o.1);
            (dx * cp + dy * sp, cp * dy - sp * dx)
        };
        if self.pieces.is_empty() {
            return along(self.start);
        }
        let mut best_s = 0.0;
        let mut best_d2 = f64::INFINITY;
        let (u, off) = along(self.start);
        // The foot point on a continuation is at distance |offset|.
        if u <= 0.0 {
            best_s = u;
            best_d2 = off * off;
        }
        let (u, off) = along(self.end);
        if u >= 0.0 && off * off < best_d2 {
            best_s = self.length + u;
            best_d2 = off * off;
        }
        // Every point of a piece (or run of pieces) lies within its length of its start: a
        // lower bound of the distance. The run whose start is nearest is searched first, so
        // that the bound prunes most of the others.
        let mut best = (best_s, best_d2);
        let nearest = (0..self.chunks.len())
            .min_by(|&a, &b| {
                let d = |c: usize| (x - self.chunks[c].1).hypot(y - self.chunks[c].2);
                d(a).total_cmp(&d(b))
            })
            .unwrap_or(0);
        for c in [nearest.saturating_sub(1), nearest, nearest + 1] {
            if c < self.chunks.len() {
                self.project_chunk(c, p, &mut best);
            }
        }
        for c in 0..self.chunks.len() {
            let (_, cx, cy, len) = self.chunks[c];
            let lb = (x - cx).hypot(y - cy) - len;
            if (lb > 0.0 && lb * lb >= best.1) || c + 1 >= nearest && c <= nearest + 1 {
                continue;
            }
            self.project_chunk(c, p, &mut best);
        }
        let best_s = best.0;
        let (rx, ry, phi) = self.pose_at(best_s);
        let (sp, cp) = phi.sin_cos();
        (best_s, cp * (y - ry) - sp * (x - rx))
    }

    /// The curve sampled at offset `y` from `s_from` to `s_to` every `step` m (both ends
    /// included, at most `max_points` points: the step grows when needed); empty for a
    /// non-finite or empty range.
    pub fn sample_offset(
        &self,
        offset: f64,
        s_from: f64,
        s_to: f64,
        step: f64,
        max_points: usize,
    ) -> Vec<(f64, f64)> {
        if !(s_from.is_finite() && s_to.is_finite() && s_to >= s_from && step > 0.0)
            || max_points < 2
        {
            return Vec::new();
        }
        let n = (((s_to - s_from) / step).ceil() as usize).clamp(1, max_points - 1);
        (0..=n)
            .map(|i| {
                let s = s_from + (s_to - s_from) * i as f64 / n as f64;
                self.to_world(s, offset)
            })
            .collect()
    }

    /// The segment (or polyline span) index at station `s`, `None` outside `[0, length]`.
    pub fn segment_at(&self, s: f64) -> Option<usize> {
        self.piece_at(s).map(|p| p.source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    /// Closed forms of O(100) m evaluated through a few transcendental calls: rounding of
    /// ~1e-16 relative on 1e2..1e3 m, accumulated over up to 100 sub-pieces.
    const GEOM_TOL: f64 = 1e-9;
    /// The Fresnel power series truncated where its terms fall below 1e-17 agrees with the
    /// quadrature to rounding; O(100) m coordinates: 1e-9 m.
    const FRESNEL_TOL: f64 = 1e-9;
    /// Round trip of the Frenet map: Newton converged to rounding of O(1e3) m.
    const ROUND_TRIP_TOL: f64 = 1e-7;

    fn r300() -> ReferenceLine {
        ReferenceLine::from_segments(
            [10.0, -5.0, 0.3],
            &[
                RoadSegment::line(100.0),
                RoadSegment::clothoid(50.0, 0.0, 1.0 / 300.0),
                RoadSegment::arc(300.0, 1.0 / 300.0),
                RoadSegment::clothoid(50.0, 1.0 / 300.0, 0.0),
                RoadSegment::line(100.0),
            ],
        )
        .unwrap()
    }

    #[test]
    fn default_line_is_the_identity_bit_for_bit() {
        let l = ReferenceLine::default();
        assert!(l.is_identity() && l.is_straight());
        for &(x, y) in &[(0.0, 0.0), (123.456, -7.25), (-3.5, 1e-300), (1e5, 3.5)] {
            assert_eq!(l.to_frenet(x, y), (x, y));
            assert_eq!(l.to_world(x, y), (x, y));
            assert_eq!(l.pose_at(x), (x, 0.0, 0.0));
        }
        assert_eq!(l.curvature_at(12.0), 0.0);
    }

    #[test]
    fn arc_matches_the_circle() {
        let r = 300.0;
        let l = ReferenceLine::from_segments([0.0, 0.0, 0.0], &[RoadSegment::arc(400.0, 1.0 / r)])
            .unwrap();
        assert!((l.length() - 400.0).abs() < GEOM_TOL);
        for s in [0.0, 1.0, 37.5, 200.0, 399.0, 400.0] {
            let (x, y, phi) = l.pose_at(s);
            let a = s / r;
            assert!((x - r * a.sin()).abs() < GEOM_TOL, "{s}: {x}");
            assert!((y - r * (1.0 - a.cos())).abs() < GEOM_TOL, "{s}: {y}");
            assert!((phi - a).abs() < GEOM_TOL);
            if s < 400.0 {
                assert!((l.curvature_at(s) - 1.0 / r).abs() < GEOM_TOL / r);
            }
        }
        // A right arc: the centre is on the right.
        let l = ReferenceLine::from_segments([0.0, 0.0, 0.0], &[RoadSegment::arc(100.0, -0.01)])
            .unwrap();
        let (x, y, _) = l.pose_at(50.0);
        assert!((x - 100.0 * 0.5f64.sin()).abs() < GEOM_TOL);
        assert!((y + 100.0 * (1.0 - 0.5f64.cos())).abs() < GEOM_TOL);
        // Beyond the end: straight on along the end heading.
        let (x1, y1, phi1) = l.pose_at(100.0);
        let (x2, y2, phi2) = l.pose_at(110.0);
        assert_eq!(phi1, phi2);
        assert!((x2 - x1 - 10.0 * phi1.cos()).abs() < GEOM_TOL);
        assert!((y2 - y1 - 10.0 * phi1.sin()).abs() < GEOM_TOL);
        assert_eq!(l.curvature_at(110.0), 0.0);
    }

    /// Fresnel-type integrals `int_0^u (cos, sin)(a tau^2 / 2) dtau` by their power series
    /// (independent of the quadrature).
    fn fresnel_series(a: f64, u: f64) -> (f64, f64) {
        // cos(z) = sum (-1)^n z^2n/(2n)!, z = a tau^2/2 -> term tau^(4n) -> u^(4n+1)/(4n+1).
        let (mut c, mut s) = (0.0, 0.0);
        let z = 0.5 * a;
        let mut fact = 1.0; // k!
        let mut zk = 1.0; // z^k
        for k in 0..40 {
            if k > 0 {
                fact *= k as f64;
                zk *= z;
            }
            let term = zk / fact * u.powi(2 * k + 1) / (2 * k + 1) as f64;
            match k % 4 {
                0 => c += term,
                1 => s += term,
                2 => c -= term,
                _ => s -= term,
            }
        }
        (c, s)
    }

    #[test]
    fn clothoid_matches_the_fresnel_series() {
        let (l, k1) = (80.0, 0.02);
        let line =
            ReferenceLine::from_segments([0.0, 0.0, 0.0], &[RoadSegment::clothoid(l, 0.0, k1)])
                .unwrap();
        let a = k1 / l;
        for u in [0.0, 5.0, 33.3, 60.0, 80.0] {
            let (x, y, phi) = line.pose_at(u);
            let (cx, sy) = fresnel_series(a, u);
            assert!((x - cx).abs() < FRESNEL_TOL, "{u}: {x} vs {cx}");
            assert!((y - sy).abs() < FRESNEL_TOL, "{u}: {y} vs {sy}");
            assert!((phi - 0.5 * a * u * u).abs() < GEOM_TOL);
            assert!((line.curvature_at(u.min(79.999)) - a * u.min(79.999)).abs() < GEOM_TOL);
        }
    }

    #[test]
    fn round_trip_and_offsets() {
        let l = r300();
        for s in [-50.0, 0.0, 20.0, 120.0, 151.0, 300.0, 480.0, 500.0, 650.0] {
            for y in [-3.0, 0.0, 1.75, 5.25, 7.0] {
                let (x, yw) = l.to_world(s, y);
                let (s2, y2) = l.to_frenet(x, yw);
                assert!((s2 - s).abs() < ROUND_TRIP_TOL, "{s},{y}: s {s2}");
                assert!((y2 - y).abs() < ROUND_TRIP_TOL, "{s},{y}: y {y2}");
            }
        }
        // Continuity of the pose across the joints.
        for s in [100.0, 150.0, 450.0, 500.0] {
            let (a, b) = (l.pose_at(s - 1e-9), l.pose_at(s + 1e-9));
            assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6);
            assert!((a.2 - b.2).abs() < 1e-9);
        }
        // Total turn: the arc plus half of each clothoid.
        let turn = l.heading_at(600.0) - 0.3;
        assert!((turn - (300.0 + 50.0) / 300.0).abs() < GEOM_TOL);
    }

    #[test]
    fn polyline_of_circle_points_is_the_circle() {
        let r = 200.0;
        let pts: Vec<(f64, f64)> = (0..=40)
            .map(|i| {
                // Uneven spacing on purpose.
                let a = 0.02 * i as f64 + 0.003 * (i % 3) as f64;
                (r * a.sin(), r * (1.0 - a.cos()))
            })
            .collect();
        let l = ReferenceLine::from_points(&pts).unwrap();
        let a_end = 0.8 + 0.003 * (40 % 3) as f64;
        assert!((l.length() - r * a_end).abs() < 1e-6, "{}", l.length());
        for s in [1.0, 50.0, 100.0, 150.0] {
            let (x, y, phi) = l.pose_at(s);
            assert!(((x).hypot(y - r) - r).abs() < 1e-6, "{s}");
            assert!((phi - s / r).abs() < 1e-8);
            assert!((l.curvature_at(s) - 1.0 / r).abs() < 1e-8);
        }
        // Passes through every point.
        for p in &pts {
            let (s, y) = l.to_frenet(p.0, p.1);
            assert!(y.abs() < 1e-7 && s.is_finite());
        }
    }

    #[test]
    fn polyline_errors_and_duplicates() {
        let e = ReferenceLine::from_points(&[(0.0, 0.0)]).unwrap_err();
        assert_eq!(e.field, "road.points");
        let e = ReferenceLine::from_points(&[(0.0, 0.0), (0.0, 0.0)]).unwrap_err();
        assert_eq!(e.field, "road.points");
        let e = ReferenceLine::from_points(&[(0.0, 0.0), (f64::NAN, 1.0)]).unwrap_err();
        assert_eq!(e.field, "road.points[1][0]");
        let e = ReferenceLine::from_points(&[(0.0, 0.0), (10.0, 0.0), (0.0, 0.5)]).unwrap_err();
        assert_eq!(e.field, "road.points[1]");
        // Duplicates are dropped: same line as without them.
        let a = ReferenceLine::from_points(&[(0.0, 0.0), (10.0, 0.0), (20.0, 1.0)]).unwrap();
        let b = ReferenceLine::from_points(&[
            (0.0, 0.0),
            (0.0, 0.0),
            (10.0, 0.0),
            (10.0, 0.0),
            (20.0, 1.0),
        ])
        .unwrap();
        assert_eq!(a, b);
        let many = vec![(0.0, 0.0); MAX_POINTS + 1];
        assert_eq!(
            ReferenceLine::from_points(&many).unwrap_err().field,
            "road.points"
        );
    }

    #[test]
    fn segment_errors_name_the_field() {
        let f = |segs: &[RoadSegment]| {
            ReferenceLine::from_segments([0.0; 3], segs)
                .unwrap_err()
                .field
        };
        let mut bad = RoadSegment::arc(100.0, 0.01);
        bad.curvature = Some(f64::NAN);
        assert_eq!(
            f(&[RoadSegment::line(1.0), RoadSegment::line(2.0), bad]),
            "road.segments[2].curvature"
        );
        assert_eq!(f(&[RoadSegment::line(0.0)]), "road.segments[0].line");
        assert_eq!(f(&[RoadSegment::arc(-1.0, 0.01)]), "road.segments[0].arc");
        assert_eq!(
            f(&[RoadSegment::arc(10.0, 2.0)]),
            "road.segments[0].curvature"
        );
        let mut both = RoadSegment::line(10.0);
        both.arc = Some(5.0);
        assert_eq!(f(&[both]), "road.segments[0]");
        assert_eq!(f(&[RoadSegment::default()]), "road.segments[0]");
        let mut c = RoadSegment::clothoid(10.0, 0.0, 0.01);
        c.curvature_end = None;
        assert_eq!(f(&[c]), "road.segments[0].curvature_end");
        let mut l = RoadSegment::line(10.0);
        l.curvature = Some(0.1);
        assert_eq!(f(&[l]), "road.segments[0].curvature");
        let e = ReferenceLine::from_segments([f64::INFINITY, 0.0, 0.0], &[]).unwrap_err();
        assert_eq!(e.field, "road.origin[0]");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// to_frenet o to_world is the identity within the unique-projection band.
        #[test]
        fn frenet_round_trip(s in -100.0..700.0f64, y in -10.0..12.0f64) {
            let l = r300();
            let (x, yw) = l.to_world(s, y);
            let (s2, y2) = l.to_frenet(x, yw);
            prop_assert!((s2 - s).abs() < ROUND_TRIP_TOL, "s {} -> {}", s, s2);
            prop_assert!((y2 - y).abs() < ROUND_TRIP_TOL, "y {} -> {}", y, y2);
        }

        /// A sharp polyline (random walk of bounded turn) is passed through exactly.
        #[test]
        fn polyline_passes_through_its_points(turns in proptest::collection::vec(-0.5..0.5f64, 2..12)) {
            let mut pts = vec![(0.0, 0.0)];
            let mut phi = 0.0f64;
            for (i, t) in turns.iter().enumerate() {
                phi += t;
                let step = 5.0 + i as f64;
                let last = *pts.last().unwrap();
                pts.push((last.0 + step * phi.cos(), last.1 + step * phi.sin()));
            }
            let l = ReferenceLine::from_points(&pts).unwrap();
            for p in &pts {
                let (s, y) = l.to_frenet(p.0, p.1);
                prop_assert!(y.abs() < ROUND_TRIP_TOL, "{:?}: {} {}", p, s, y);
            }
            let _ = PI;
        }
    }
}
