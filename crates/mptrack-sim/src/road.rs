//! The road, the other traffic participants ("actors") and vehicle footprints: the world of
//! the evasion scenario of Sec. IV.B.
//!
//! # Road
//!
//! A straight road along `s` (m) with `n` lanes of width `w` (m); `y` (m) is lateral, left
//! positive, with the right road edge at `y = 0` and the left edge at `y = n w`. Lane `i`
//! (`0` = rightmost) is the strip `[i w, (i + 1) w]` with centre
//!
//! ```text
//! y_i = (i + 1/2) w
//! ```
//!
//! # Footprints
//!
//! A footprint is an oriented rectangle of length `l` and width `b` (m), centre
//! `c = (c_s, c_y)` (m) and heading `psi` (rad); its corners are
//!
//! ```text
//! c + R(psi) (±l/2, ±b/2),   R(psi) = [cos psi  -sin psi; sin psi  cos psi]
//! ```
//!
//! The host is described by its rear-axle pose `(s, y, theta)` (as in the model of eq. 2)
//! and `o_r`, the distance from the rear axle back to the rear bumper, so
//!
//! ```text
//! c_host = (s, y) + (l/2 - o_r) (cos theta, sin theta)
//! ```
//!
//! An actor `j` drives at a constant speed `v_j` (m/s) along its constant heading `psi_j`
//! (`v_j = 0`: parked), so its predicted footprint at time `t` (s) is centred at
//!
//! ```text
//! c_j(t) = c_j(0) + v_j t (cos psi_j, sin psi_j)
//! ```
//!
//! The clearance of two footprints `A, B` is the Euclidean distance
//! `d(A, B) = min { |p - q| : p in A, q in B }`, zero when they overlap. [`distance`] tests
//! overlap with the separating-axis theorem (two rectangles are disjoint if and only if
//! their projections on one of the four edge normals are disjoint) and otherwise returns
//! the smallest of the 16 edge-edge (segment-segment) distances.
//!
//! # Lanes occupied, leaders and time headway
//!
//! A footprint occupies lane `i` when its `y`-extent `[y_lo, y_hi]` (of its corners)
//! overlaps the lane strip with positive length: `y_lo < (i + 1) w` and `y_hi > i w`. A
//! footprint entirely off the road occupies no lane. An actor *shares a lane* with the host
//! when the two sets of occupied lanes intersect; this is what makes a host in the middle of
//! a lane change follow the leaders of both lanes. Among the actors sharing a lane, a
//! *leader* has its centre ahead of the host's centre (`c_s,j > c_s,host`), a *follower*
//! behind. With `[s_lo, s_hi]` the `s`-extents, the bumper-to-bumper gaps are
//!
//! ```text
//! g_lead   = max(0, s_lo,j - s_hi,host)        g_follow = max(0, s_lo,host - s_hi,j)
//! ```
//!
//! and the time headway of the host at speed `v` to its nearest leader is
//!
//! ```text
//! h = g_lead / v   (s),   h = +inf when no actor leads or v < SPEED_EPS
//! ```
//!
//! All lengths in metres, times in seconds, angles in radians.

use serde::{Deserialize, Serialize};

use mptrack::error::{SettingsError, finite, positive};
use mptrack::model::{State, idx};

/// Speeds below this are treated as standstill when dividing by a speed (m/s): a host
/// creeping at a millimetre per second has no meaningful time headway.
pub const SPEED_EPS: f64 = 1e-3;

/// Most lanes of a road.
pub const MAX_LANES: usize = 16;

/// Most actors of a scene (the planner checks every candidate against each).
pub const MAX_ACTORS: usize = 256;

/// Largest `|s|`, `|y|` of a host or actor position \[m\] (1000 km).
pub const MAX_POSITION: f64 = 1e6;

/// Largest speed of a road, host or actor [m/s] (540 km/h).
pub const MAX_SPEED: f64 = 150.0;

/// Largest length or width of a host or actor \[m\].
pub const MAX_SIZE: f64 = 100.0;

// ---------------------------------------------------------------------------------------
// Road
// ---------------------------------------------------------------------------------------

/// A straight multi-lane road.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadParams {
    /// Number of lanes `n`, lane 0 the rightmost. Default 2.
    pub lanes: usize,
    /// Lane width `w` (m). Default 3.5.
    pub lane_width: f64,
    /// Speed limit (m/s), the free-road desired speed. Default 27.0 (about 97 km/h).
    pub speed_limit: f64,
}

impl Default for RoadParams {
    fn default() -> Self {
        Self {
            lanes: 2,
            lane_width: 3.5,
            speed_limit: 27.0,
        }
    }
}

/// A contiguous range of lanes `first..=last`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LaneSpan {
    /// Lowest (rightmost) lane index.
    pub first: usize,
    /// Highest (leftmost) lane index, `>= first`.
    pub last: usize,
}

impl LaneSpan {
    /// Whether the two spans share a lane.
    pub fn intersects(&self, other: &LaneSpan) -> bool {
        self.first <= other.last && other.first <= self.last
    }

    /// Whether lane `i` is in the span.
    pub fn contains(&self, i: usize) -> bool {
        self.first <= i && i <= self.last
    }
}

impl RoadParams {
    /// Checks the lane count and that the widths and the limit are finite and positive.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if self.lanes == 0 || self.lanes > MAX_LANES {
            return Err(SettingsError::new(
                "road.lanes",
                format!("must be in 1..={MAX_LANES}, got {}", self.lanes),
            ));
        }
        positive("road.lane_width", self.lane_width)?;
        mptrack::error::in_range("road.lane_width", self.lane_width, 0.0, 10.0)?;
        positive("road.speed_limit", self.speed_limit)?;
        mptrack::error::in_range("road.speed_limit", self.speed_limit, 0.0, MAX_SPEED)
    }

    /// Total road width `n w` (m): the left edge is at `y = n w`.
    pub fn width(&self) -> f64 {
        self.lanes as f64 * self.lane_width
    }

    /// Centre `y_i = (i + 1/2) w` of lane `i` (m). Does not check that the lane exists.
    pub fn lane_center(&self, i: usize) -> f64 {
        (i as f64 + 0.5) * self.lane_width
    }

    /// The lane containing the lateral position `y` (m), `None` off the road. A point on the
    /// boundary between two lanes belongs to the left one; the left road edge itself to the
    /// leftmost lane.
    pub fn lane_of(&self, y: f64) -> Option<usize> {
        if !(y >= 0.0 && y <= self.width()) {
            return None;
        }
        Some(((y / self.lane_width).floor() as usize).min(self.lanes - 1))
    }

    /// The lanes that the lateral interval `[y_lo, y_hi]` overlaps with positive length;
    /// `None` if it lies entirely off the road (or touches it only at an edge).
    pub fn lanes_overlapped(&self, y_lo: f64, y_hi: f64) -> Option<LaneSpan> {
        let w = self.lane_width;
        let lo = y_lo.max(0.0);
        let hi = y_hi.min(self.width());
        if hi.is_nan() || lo.is_nan() || hi <= lo {
            return None;
        }
        let first = ((lo / w).floor() as usize).min(self.lanes - 1);
        // The last lane whose strip starts strictly below `hi`.
        let last = (((hi / w).ceil() as usize).saturating_sub(1)).clamp(first, self.lanes - 1);
        Some(LaneSpan { first, last })
    }

    /// The lanes a footprint occupies (see the module doc).
    pub fn lanes_of(&self, fp: &Footprint) -> Option<LaneSpan> {
        let e = fp.extent();
        self.lanes_overlapped(e.y_lo, e.y_hi)
    }

    /// Whether every corner of the footprint lies on the road, `0 <= y <= n w`.
    pub fn contains(&self, fp: &Footprint) -> bool {
        let e = fp.extent();
        e.y_lo >= 0.0 && e.y_hi <= self.width()
    }
}

// ---------------------------------------------------------------------------------------
// Actors and the host
// ---------------------------------------------------------------------------------------

fn default_length() -> f64 {
    4.8
}
fn default_width() -> f64 {
    1.9
}
fn default_rear_overhang() -> f64 {
    1.0
}

/// Another traffic participant: a rectangle moving at constant speed along its heading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actor {
    /// Name used in reports and messages (for example `van`), non-empty and unique.
    pub name: String,
    /// Length (m). Default 4.8.
    #[serde(default = "default_length")]
    pub length: f64,
    /// Width (m). Default 1.9.
    #[serde(default = "default_width")]
    pub width: f64,
    /// Initial longitudinal position of the footprint centre (m). Required.
    pub s: f64,
    /// Initial lateral position of the footprint centre (m). Required.
    pub y: f64,
    /// Heading `psi_j` (rad), constant. Default 0 (along the road).
    #[serde(default)]
    pub heading: f64,
    /// Speed `v_j` along the heading (m/s), constant, `>= 0`; 0 means parked. Default 0.
    #[serde(default)]
    pub speed: f64,
}

impl Actor {
    /// An actor of the default size (4.8 m × 1.9 m) heading along the road.
    pub fn new(name: impl Into<String>, s: f64, y: f64, speed: f64) -> Self {
        Self {
            name: name.into(),
            length: default_length(),
            width: default_width(),
            s,
            y,
            heading: 0.0,
            speed,
        }
    }

    /// The same actor with another length and width (m).
    pub fn with_size(mut self, length: f64, width: f64) -> Self {
        self.length = length;
        self.width = width;
        self
    }

    /// Checks the actor at position `index` of the actor list; fields are named
    /// `actors[index].<field>`.
    pub fn validate(&self, index: usize) -> Result<(), SettingsError> {
        let f = |name: &str| format!("actors[{index}].{name}");
        if self.name.trim().is_empty() {
            return Err(SettingsError::new(f("name"), "must not be empty"));
        }
        positive(f("length"), self.length)?;
        positive(f("width"), self.width)?;
        mptrack::error::in_range(f("length"), self.length, 0.0, MAX_SIZE)?;
        mptrack::error::in_range(f("width"), self.width, 0.0, MAX_SIZE)?;
        finite(f("s"), self.s)?;
        finite(f("y"), self.y)?;
        mptrack::error::in_range(f("s"), self.s, -MAX_POSITION, MAX_POSITION)?;
        mptrack::error::in_range(f("y"), self.y, -MAX_POSITION, MAX_POSITION)?;
        finite(f("heading"), self.heading)?;
        mptrack::error::in_range(f("speed"), self.speed, f64::NEG_INFINITY, MAX_SPEED)?;
        if !(self.speed.is_finite() && self.speed >= 0.0) {
            return Err(SettingsError::new(
                f("speed"),
                format!("must be finite and >= 0 (0 = parked), got {}", self.speed),
            ));
        }
        Ok(())
    }

    /// Speed along the road, `v_j cos psi_j` (m/s).
    pub fn speed_along_road(&self) -> f64 {
        self.speed * self.heading.cos()
    }

    /// The predicted footprint at time `t` (s) (constant speed along the heading).
    pub fn footprint_at(&self, t: f64) -> Footprint {
        let (sh, ch) = self.heading.sin_cos();
        Footprint {
            center: (self.s + self.speed * t * ch, self.y + self.speed * t * sh),
            heading: self.heading,
            length: self.length,
            width: self.width,
        }
    }
}

/// Checks every actor and that the names are unique.
pub fn validate_actors(actors: &[Actor]) -> Result<(), SettingsError> {
    if actors.len() > MAX_ACTORS {
        return Err(SettingsError::new(
            "actors",
            format!("at most {MAX_ACTORS} actors, got {}", actors.len()),
        ));
    }
    for (i, a) in actors.iter().enumerate() {
        a.validate(i)?;
        if let Some(j) = actors[..i].iter().position(|b| b.name == a.name) {
            return Err(SettingsError::new(
                format!("actors[{i}].name"),
                format!("`{}` is already the name of actors[{j}]", a.name),
            ));
        }
    }
    Ok(())
}

/// The host vehicle: its initial rear-axle pose and speed, and its dimensions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostParams {
    /// Initial `[s, y, theta, v]` of the rear axle (m, m, rad, m/s), as in the model of
    /// eq. 2. Required.
    pub state: [f64; 4],
    /// Length bumper to bumper (m). Default 4.8.
    #[serde(default = "default_length")]
    pub length: f64,
    /// Width (m). Default 1.9.
    #[serde(default = "default_width")]
    pub width: f64,
    /// Distance `o_r` from the rear axle back to the rear bumper (m), `0 <= o_r < length`.
    /// Default 1.0.
    #[serde(default = "default_rear_overhang")]
    pub rear_overhang: f64,
}

impl HostParams {
    /// A host of the default size at the initial `[s, y, theta, v]`.
    pub fn new(state: [f64; 4]) -> Self {
        Self {
            state,
            length: default_length(),
            width: default_width(),
            rear_overhang: default_rear_overhang(),
        }
    }

    /// Checks the initial state and the dimensions.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if let Some(i) = self.state.iter().position(|x| !x.is_finite()) {
            return Err(SettingsError::new(
                "host.state",
                format!("component {i} of [s, y, theta, v] is not finite"),
            ));
        }
        if self.state[3] < 0.0 {
            return Err(SettingsError::new(
                "host.state",
                format!("the speed v = state[3] must be >= 0, got {}", self.state[3]),
            ));
        }
        for (i, lim) in [MAX_POSITION, MAX_POSITION, 100.0, MAX_SPEED]
            .iter()
            .enumerate()
        {
            mptrack::error::in_range(format!("host.state[{i}]"), self.state[i], -lim, *lim)?;
        }
        positive("host.length", self.length)?;
        positive("host.width", self.width)?;
        mptrack::error::in_range("host.length", self.length, 0.0, MAX_SIZE)?;
        mptrack::error::in_range("host.width", self.width, 0.0, MAX_SIZE)?;
        if !(self.rear_overhang.is_finite()
            && self.rear_overhang >= 0.0
            && self.rear_overhang < self.length)
        {
            return Err(SettingsError::new(
                "host.rear_overhang",
                format!(
                    "must be in [0, host.length = {}), got {}",
                    self.length, self.rear_overhang
                ),
            ));
        }
        Ok(())
    }

    /// The initial full model state `[s, y, theta, 0, v, 0]`.
    pub fn initial_state(&self) -> State {
        let [s, y, theta, v] = self.state;
        State::new(s, y, theta, 0.0, v, 0.0)
    }

    /// The footprint at the rear-axle pose `(s, y, theta)` [m, m, rad].
    pub fn footprint_at_pose(&self, s: f64, y: f64, theta: f64) -> Footprint {
        let (st, ct) = theta.sin_cos();
        let off = 0.5 * self.length - self.rear_overhang;
        Footprint {
            center: (s + off * ct, y + off * st),
            heading: theta,
            length: self.length,
            width: self.width,
        }
    }

    /// The footprint at a model state (only `s, y, theta` are used).
    pub fn footprint(&self, x: &State) -> Footprint {
        self.footprint_at_pose(x[idx::S], x[idx::Y], x[idx::THETA])
    }
}

/// The predicted footprint of `actor` at time `t` (s); see [`Actor::footprint_at`].
pub fn actor_footprint(actor: &Actor, t: f64) -> Footprint {
    actor.footprint_at(t)
}

/// The host footprint at the rear-axle state `x`; see [`HostParams::footprint`].
pub fn host_footprint(host: &HostParams, x: &State) -> Footprint {
    host.footprint(x)
}

// ---------------------------------------------------------------------------------------
// Geometry
// ---------------------------------------------------------------------------------------

/// An oriented rectangle in the `(s, y)` plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Footprint {
    /// Centre `(c_s, c_y)` (m).
    pub center: (f64, f64),
    /// Heading `psi` of the length axis (rad).
    pub heading: f64,
    /// Length along the heading (m).
    pub length: f64,
    /// Width across the heading (m).
    pub width: f64,
}

/// The axis-aligned bounding box of a footprint (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extent {
    /// Smallest `s` of the corners.
    pub s_lo: f64,
    /// Largest `s` of the corners.
    pub s_hi: f64,
    /// Smallest `y` of the corners.
    pub y_lo: f64,
    /// Largest `y` of the corners.
    pub y_hi: f64,
}

impl Footprint {
    /// The corners, counter-clockwise: front-right, front-left, rear-left, rear-right
    /// ("front" along the heading, "left" to its left).
    pub fn corners(&self) -> [(f64, f64); 4] {
        let (sh, ch) = self.heading.sin_cos();
        let (hl, hw) = (0.5 * self.length, 0.5 * self.width);
        let (cx, cy) = self.center;
        let p = |u: f64, v: f64| (cx + u * ch - v * sh, cy + u * sh + v * ch);
        [p(hl, -hw), p(hl, hw), p(-hl, hw), p(-hl, -hw)]
    }

    /// The axis-aligned bounding box: half-extents `|cos| l/2 + |sin| b/2` along `s` and
    /// `|sin| l/2 + |cos| b/2` along `y`.
    pub fn extent(&self) -> Extent {
        let (sh, ch) = self.heading.sin_cos();
        let (hl, hw) = (0.5 * self.length, 0.5 * self.width);
        let hs = ch.abs() * hl + sh.abs() * hw;
        let hy = sh.abs() * hl + ch.abs() * hw;
        Extent {
            s_lo: self.center.0 - hs,
            s_hi: self.center.0 + hs,
            y_lo: self.center.1 - hy,
            y_hi: self.center.1 + hy,
        }
    }

    /// Radius of the circumscribed circle, `sqrt(l^2 + b^2) / 2` (m).
    pub fn circumradius(&self) -> f64 {
        0.5 * self.length.hypot(self.width)
    }
}

type P2 = (f64, f64);

fn sub(a: P2, b: P2) -> P2 {
    (a.0 - b.0, a.1 - b.1)
}
fn dot(a: P2, b: P2) -> f64 {
    a.0 * b.0 + a.1 * b.1
}
fn cross(a: P2, b: P2) -> f64 {
    a.0 * b.1 - a.1 * b.0
}

/// Distance from point `p` to the segment `[a, b]`.
fn point_segment(p: P2, a: P2, b: P2) -> f64 {
    let ab = sub(b, a);
    let ap = sub(p, a);
    let l2 = dot(ab, ab);
    let tau = if l2 > 0.0 {
        (dot(ap, ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = (a.0 + tau * ab.0, a.1 + tau * ab.1);
    (p.0 - q.0).hypot(p.1 - q.1)
}

/// Distance between the segments `[a, b]` and `[c, d]`: zero if they cross, otherwise the
/// smallest of the four endpoint-to-segment distances.
fn segment_segment(a: P2, b: P2, c: P2, d: P2) -> f64 {
    let (ab, cd) = (sub(b, a), sub(d, c));
    let d1 = cross(ab, sub(c, a));
    let d2 = cross(ab, sub(d, a));
    let d3 = cross(cd, sub(a, c));
    let d4 = cross(cd, sub(b, c));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return 0.0;
    }
    point_segment(a, c, d)
        .min(point_segment(b, c, d))
        .min(point_segment(c, a, b))
        .min(point_segment(d, a, b))
}

/// Whether the projections of the corner sets on `axis` are disjoint (a separating axis).
fn separated_along(axis: P2, ca: &[P2; 4], cb: &[P2; 4]) -> bool {
    let proj = |c: &[P2; 4]| {
        c.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &p| {
                let x = dot(axis, p);
                (lo.min(x), hi.max(x))
            })
    };
    let (alo, ahi) = proj(ca);
    let (blo, bhi) = proj(cb);
    ahi < blo || bhi < alo
}

/// The minimum Euclidean distance between two footprints (m), 0 when they overlap or touch.
///
/// Overlap by the separating-axis test on the four edge normals; otherwise the minimum over
/// the 16 pairs of edges of the segment-segment distance (for disjoint convex polygons the
/// closest points lie on the boundaries).
pub fn distance(a: &Footprint, b: &Footprint) -> f64 {
    let (ca, cb) = (a.corners(), b.corners());
    let (sa, ca_) = a.heading.sin_cos();
    let (sb, cb_) = b.heading.sin_cos();
    let axes = [(ca_, sa), (-sa, ca_), (cb_, sb), (-sb, cb_)];
    if !axes.iter().any(|&ax| separated_along(ax, &ca, &cb)) {
        return 0.0;
    }
    let mut best = f64::INFINITY;
    for i in 0..4 {
        let (p0, p1) = (ca[i], ca[(i + 1) % 4]);
        for j in 0..4 {
            best = best.min(segment_segment(p0, p1, cb[j], cb[(j + 1) % 4]));
        }
    }
    best
}

// ---------------------------------------------------------------------------------------
// Leaders, followers and time headway
// ---------------------------------------------------------------------------------------

/// Where another footprint is relative to the host along the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Relative {
    /// The other centre is ahead; bumper-to-bumper gap `g_lead >= 0` (m).
    Ahead(f64),
    /// The other centre is behind (or level); gap `g_follow >= 0` (m).
    Behind(f64),
}

/// The longitudinal relation of `other` to `host` (see the module doc), ignoring lanes.
pub fn relative(host: &Footprint, other: &Footprint) -> Relative {
    let (h, o) = (host.extent(), other.extent());
    relative_extents(host.center.0, &h, other.center.0, &o)
}

/// [`relative`] from precomputed centres `s` and extents.
pub fn relative_extents(host_cs: f64, host: &Extent, other_cs: f64, other: &Extent) -> Relative {
    if other_cs > host_cs {
        Relative::Ahead((other.s_lo - host.s_hi).max(0.0))
    } else {
        Relative::Behind((host.s_lo - other.s_hi).max(0.0))
    }
}

/// A neighbouring actor sharing a lane with the host.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index into the actor list.
    pub index: usize,
    /// Bumper-to-bumper gap (m), `>= 0`.
    pub gap: f64,
}

/// The nearest leader of the host footprint at time `t` (s) among the actors sharing a lane
/// with it; `None` if no actor leads (or the host is off the road).
pub fn nearest_leader(
    road: &RoadParams,
    host_fp: &Footprint,
    actors: &[Actor],
    t: f64,
) -> Option<Neighbour> {
    let lanes = road.lanes_of(host_fp)?;
    let mut best: Option<Neighbour> = None;
    for (index, a) in actors.iter().enumerate() {
        let fp = a.footprint_at(t);
        if !road.lanes_of(&fp).is_some_and(|l| l.intersects(&lanes)) {
            continue;
        }
        if let Relative::Ahead(gap) = relative(host_fp, &fp)
            && best.is_none_or(|b| gap < b.gap)
        {
            best = Some(Neighbour { index, gap });
        }
    }
    best
}

/// Time headway `h = g_lead / v` (s) of the host at state `x` (rear-axle `s, y, theta` and
/// speed `v`) to its nearest leader at time `t` (s); `+inf` when no actor leads or
/// `v < SPEED_EPS`.
pub fn time_headway(
    x: &State,
    host: &HostParams,
    actors: &[Actor],
    t: f64,
    road: &RoadParams,
) -> f64 {
    let v = x[idx::V];
    if v < SPEED_EPS {
        return f64::INFINITY;
    }
    match nearest_leader(road, &host.footprint(x), actors, t) {
        Some(n) => n.gap / v,
        None => f64::INFINITY,
    }
}

// ---------------------------------------------------------------------------------------
// Validation helpers
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    /// Hand-computed distances involve a few roundings of O(1) numbers: 1e-12 m is far
    /// above f64 rounding (~1e-15) and far below any physical length.
    const GEOM_TOL: f64 = 1e-12;
    /// Rotations and translations of O(100) m coordinates lose ~1e-13 m to rounding.
    const INVARIANCE_TOL: f64 = 1e-9;

    fn rect(cx: f64, cy: f64, heading: f64, length: f64, width: f64) -> Footprint {
        Footprint {
            center: (cx, cy),
            heading,
            length,
            width,
        }
    }

    fn close(a: (f64, f64), b: (f64, f64)) -> bool {
        (a.0 - b.0).abs() < GEOM_TOL && (a.1 - b.1).abs() < GEOM_TOL
    }

    #[test]
    fn lanes_and_centres() {
        let r = RoadParams::default();
        assert_eq!(r.lane_center(0), 1.75);
        assert_eq!(r.lane_center(1), 5.25);
        assert_eq!(r.width(), 7.0);
        assert_eq!(r.lane_of(1.75), Some(0));
        assert_eq!(r.lane_of(3.5), Some(1));
        assert_eq!(r.lane_of(7.0), Some(1));
        assert_eq!(r.lane_of(-0.01), None);
        assert_eq!(r.lane_of(7.01), None);
        assert_eq!(r.lane_of(f64::NAN), None);
        let span = |lo, hi| r.lanes_overlapped(lo, hi);
        assert_eq!(span(0.8, 2.7), Some(LaneSpan { first: 0, last: 0 }));
        assert_eq!(span(2.7, 4.6), Some(LaneSpan { first: 0, last: 1 }));
        // Touching a lane boundary is not occupying the lane.
        assert_eq!(span(1.0, 3.5), Some(LaneSpan { first: 0, last: 0 }));
        assert_eq!(span(3.5, 5.0), Some(LaneSpan { first: 1, last: 1 }));
        assert_eq!(span(-3.0, -0.5), None);
        assert_eq!(span(6.5, 9.0), Some(LaneSpan { first: 1, last: 1 }));
    }

    #[test]
    fn footprint_corners_rotate() {
        let f = rect(1.0, 2.0, 0.0, 4.0, 2.0);
        let c = f.corners();
        assert!(close(c[0], (3.0, 1.0)) && close(c[1], (3.0, 3.0)));
        assert!(close(c[2], (-1.0, 3.0)) && close(c[3], (-1.0, 1.0)));
        // Heading +90 deg: the front points to +y, the left side to -s.
        let g = rect(0.0, 0.0, FRAC_PI_2, 4.0, 2.0);
        let c = g.corners();
        assert!(close(c[0], (1.0, 2.0)), "{:?}", c[0]);
        assert!(close(c[1], (-1.0, 2.0)), "{:?}", c[1]);
        assert!(close(c[2], (-1.0, -2.0)), "{:?}", c[2]);
        assert!(close(c[3], (1.0, -2.0)), "{:?}", c[3]);
        let e = g.extent();
        assert!((e.s_hi - 1.0).abs() < GEOM_TOL && (e.y_hi - 2.0).abs() < GEOM_TOL);
        // 45 deg square of side 2: the extent is the circumscribed half-diagonal sqrt(2).
        let e = rect(0.0, 0.0, FRAC_PI_4, 2.0, 2.0).extent();
        assert!((e.s_hi - 2f64.sqrt()).abs() < GEOM_TOL);
        assert!((e.y_lo + 2f64.sqrt()).abs() < GEOM_TOL);
    }

    #[test]
    fn host_footprint_sits_ahead_of_the_rear_axle() {
        let h = HostParams::new([0.0, 1.75, 0.0, 25.0]);
        let f = h.footprint(&h.initial_state());
        // Centre 4.8/2 - 1.0 = 1.4 m ahead of the axle; rear bumper 1.0 m behind it.
        assert!(close(f.center, (1.4, 1.75)));
        let e = f.extent();
        assert!((e.s_lo + 1.0).abs() < GEOM_TOL && (e.s_hi - 3.8).abs() < GEOM_TOL);
        let f = h.footprint_at_pose(10.0, 0.0, FRAC_PI_2);
        assert!(close(f.center, (10.0, 1.4)));
    }

    #[test]
    fn actor_moves_along_its_heading() {
        let mut a = Actor::new("car", 10.0, 5.25, 22.0);
        assert!(close(a.footprint_at(2.0).center, (54.0, 5.25)));
        a.heading = PI / 6.0;
        let c = a.footprint_at(1.0).center;
        assert!(close(c, (10.0 + 22.0 * 3f64.sqrt() / 2.0, 5.25 + 11.0)));
        let parked = Actor::new("van", 120.0, 1.2, 0.0);
        assert_eq!(parked.footprint_at(7.0).center, (120.0, 1.2));
    }

    #[test]
    fn distance_overlap_is_zero() {
        let a = rect(0.0, 0.0, 0.0, 4.0, 2.0);
        assert_eq!(distance(&a, &rect(1.0, 0.5, 0.3, 4.0, 2.0)), 0.0);
        // One inside the other.
        assert_eq!(distance(&a, &rect(0.0, 0.0, 0.1, 1.0, 0.5)), 0.0);
        // Touching edges.
        assert_eq!(distance(&a, &rect(4.0, 0.0, 0.0, 4.0, 2.0)), 0.0);
        // A cross: no corner of either inside the other, but the rectangles overlap.
        assert_eq!(
            distance(
                &rect(0.0, 0.0, 0.0, 10.0, 1.0),
                &rect(0.0, 0.0, FRAC_PI_2, 10.0, 1.0)
            ),
            0.0
        );
    }

    #[test]
    fn distance_parallel_rectangles_is_the_gap() {
        let a = rect(0.0, 0.0, 0.0, 4.0, 2.0);
        // Side by side: edges at y = 1 and y = 2.5.
        let b = rect(1.0, 3.5, 0.0, 4.0, 2.0);
        assert!((distance(&a, &b) - 1.5).abs() < GEOM_TOL);
        // In line: front at s = 2, rear of the other at s = 7.
        let c = rect(9.0, 0.3, 0.0, 4.0, 2.0);
        assert!((distance(&a, &c) - 5.0).abs() < GEOM_TOL);
        // Rotated together by 30 deg about the origin: same gap.
        let (s, c30) = (PI / 6.0).sin_cos();
        let b_rot = rect(c30 - 3.5 * s, s + 3.5 * c30, PI / 6.0, 4.0, 2.0);
        let a_rot = rect(0.0, 0.0, PI / 6.0, 4.0, 2.0);
        assert!((distance(&a_rot, &b_rot) - 1.5).abs() < GEOM_TOL);
    }

    #[test]
    fn distance_corner_to_corner_and_corner_to_edge() {
        // Unit squares (side 2) with corners (1, 1) and (2, 2) closest: sqrt(2).
        let a = rect(0.0, 0.0, 0.0, 2.0, 2.0);
        let b = rect(3.0, 3.0, 0.0, 2.0, 2.0);
        assert!((distance(&a, &b) - 2f64.sqrt()).abs() < GEOM_TOL);
        // Diagonal offsets in both s and y of a long and a wide box: corner (2, 0.5) to
        // corner (5, 4.5) -> hypot(3, 4) = 5.
        let c = rect(0.0, 0.0, 0.0, 4.0, 1.0);
        let d = rect(6.0, 6.0, 0.0, 2.0, 3.0);
        assert!((distance(&c, &d) - 5.0).abs() < GEOM_TOL);
        // A diamond (square of side 2 at 45 deg) at s = 3: its left vertex at
        // 3 - sqrt(2) faces the edge s = 1 of `a`.
        let e = rect(3.0, 0.0, FRAC_PI_4, 2.0, 2.0);
        assert!((distance(&a, &e) - (2.0 - 2f64.sqrt())).abs() < GEOM_TOL);
        assert!((distance(&e, &a) - (2.0 - 2f64.sqrt())).abs() < GEOM_TOL);
    }

    #[test]
    fn headway_to_leader_in_a_shared_lane() {
        let road = RoadParams::default();
        let host = HostParams::new([0.0, 1.75, 0.0, 20.0]);
        let x = host.initial_state();
        // Host front bumper at 3.8 m; car rear bumper at 50 - 2.4 = 47.6 m.
        let car = Actor::new("car", 50.0, 1.75, 20.0);
        let h = time_headway(&x, &host, std::slice::from_ref(&car), 0.0, &road);
        assert!((h - 43.8 / 20.0).abs() < GEOM_TOL, "{h}");
        // One second later the car is 20 m further (the host state is the same).
        let h1 = time_headway(&x, &host, std::slice::from_ref(&car), 1.0, &road);
        assert!((h1 - 63.8 / 20.0).abs() < GEOM_TOL);
        // In the other lane it does not lead; behind it does not lead.
        let other = Actor::new("other", 50.0, 5.25, 20.0);
        let behind = Actor::new("behind", -20.0, 1.75, 20.0);
        assert_eq!(
            time_headway(&x, &host, &[other, behind], 0.0, &road),
            f64::INFINITY
        );
        // A host straddling both lanes follows the leaders of both.
        let mid = HostParams::new([0.0, 3.5, 0.0, 20.0]);
        let lead = time_headway(
            &mid.initial_state(),
            &mid,
            &[Actor::new("o", 30.0, 5.25, 0.0)],
            0.0,
            &road,
        );
        assert!((lead - 23.8 / 20.0).abs() < GEOM_TOL);
        // Standstill: no headway.
        let stopped = HostParams::new([0.0, 1.75, 0.0, 0.0]);
        assert_eq!(
            time_headway(&stopped.initial_state(), &stopped, &[car], 0.0, &road),
            f64::INFINITY
        );
    }

    #[test]
    fn validation_names_fields() {
        let e = RoadParams {
            lane_width: -1.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "road.lane_width");
        let e = RoadParams {
            lanes: 0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field, "road.lanes");
        let mut actors = vec![
            Actor::new("van", 120.0, 1.2, 0.0),
            Actor::new("car", 10.0, 5.25, -1.0),
        ];
        assert_eq!(
            validate_actors(&actors).unwrap_err().field,
            "actors[1].speed"
        );
        actors[1].speed = 22.0;
        actors[1].name = "van".into();
        assert_eq!(
            validate_actors(&actors).unwrap_err().field,
            "actors[1].name"
        );
        let h = HostParams {
            width: 0.0,
            ..HostParams::new([0.0, 1.75, 0.0, 25.0])
        };
        assert_eq!(h.validate().unwrap_err().field, "host.width");
        let h = HostParams {
            rear_overhang: 5.0,
            ..HostParams::new([0.0, 1.75, 0.0, 25.0])
        };
        assert_eq!(h.validate().unwrap_err().field, "host.rear_overhang");
        let h = HostParams::new([0.0, f64::NAN, 0.0, 25.0]);
        assert_eq!(h.validate().unwrap_err().field, "host.state");
    }

    #[test]
    fn serde_defaults_and_unknown_fields() {
        let a: Actor = toml::from_str("name = \"van\"\ns = 120.0\ny = 1.2\nlength = 5.5").unwrap();
        assert_eq!(
            (a.length, a.width, a.heading, a.speed),
            (5.5, 1.9, 0.0, 0.0)
        );
        assert!(toml::from_str::<Actor>("name = \"x\"\ns = 1.0\ny = 1.0\nsped = 3.0").is_err());
        let h: HostParams = toml::from_str("state = [0.0, 1.75, 0.0, 25.0]").unwrap();
        assert_eq!(h, HostParams::new([0.0, 1.75, 0.0, 25.0]));
        let r: RoadParams = toml::from_str("lanes = 3").unwrap();
        assert_eq!(r.lane_width, 3.5);
        assert!(toml::from_str::<RoadParams>("lane_widht = 3.0").is_err());
    }

    /// Sampling the boundaries every `BOUNDARY_STEP` m gives an upper bound of the true
    /// distance that exceeds it by at most half the step on each rectangle.
    const BOUNDARY_STEP: f64 = 0.01;

    fn boundary_points(f: &Footprint) -> Vec<P2> {
        let c = f.corners();
        let mut pts = Vec::new();
        for i in 0..4 {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            let len = (b.0 - a.0).hypot(b.1 - a.1);
            let n = (len / BOUNDARY_STEP).ceil() as usize;
            for k in 0..n {
                let t = k as f64 / n as f64;
                pts.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
            }
        }
        pts
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Distance is symmetric and invariant under a common rotation and translation.
        #[test]
        fn distance_is_rigid_invariant(
            ax in -5.0..5.0f64, ay in -5.0..5.0f64, ah in -PI..PI,
            bx in -5.0..5.0f64, by in -5.0..5.0f64, bh in -PI..PI,
            rot in -PI..PI, tx in -100.0..100.0f64, ty in -100.0..100.0f64,
        ) {
            let a = rect(ax, ay, ah, 4.8, 1.9);
            let b = rect(bx, by, bh, 5.5, 2.1);
            let d = distance(&a, &b);
            prop_assert!((d - distance(&b, &a)).abs() < INVARIANCE_TOL);
            let (s, c) = rot.sin_cos();
            let mv = |f: &Footprint| rect(
                c * f.center.0 - s * f.center.1 + tx,
                s * f.center.0 + c * f.center.1 + ty,
                f.heading + rot, f.length, f.width);
            prop_assert!((d - distance(&mv(&a), &mv(&b))).abs() < INVARIANCE_TOL);
        }

        /// Against brute force over sampled boundary points (for disjoint rectangles the
        /// closest points are on the boundaries).
        #[test]
        fn distance_matches_sampled_boundaries(
            bx in -8.0..8.0f64, by in -8.0..8.0f64, ah in -PI..PI, bh in -PI..PI,
        ) {
            let a = rect(0.0, 0.0, ah, 4.0, 1.5);
            let b = rect(bx, by, bh, 3.0, 2.0);
            let d = distance(&a, &b);
            if d > 0.0 {
                let (pa, pb) = (boundary_points(&a), boundary_points(&b));
                let mut brute = f64::INFINITY;
                for p in &pa {
                    for q in &pb {
                        brute = brute.min((p.0 - q.0).hypot(p.1 - q.1));
                    }
                }
                prop_assert!(brute >= d - INVARIANCE_TOL, "brute {} < d {}", brute, d);
                prop_assert!(brute <= d + BOUNDARY_STEP, "brute {} >> d {}", brute, d);
            }
        }
    }
}
