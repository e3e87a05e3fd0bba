//! The road, the other traffic participants ("actors") and vehicle footprints: the world of
//! the evasion scenario of Sec. IV.B.
//!
//! # Road
//!
//! A road of `n` lanes of width `w` (m) on the left of its reference line, the right road
//! edge (a [`ReferenceLine`]: lines, arcs and clothoids from `road.segments`, or a
//! polyline `road.points`; by default the `x` axis from the origin). Positions on the road
//! are in its Frenet frame: station `s` (m) along the reference line and offset `y` (m),
//! left positive, with the right road edge at `y = 0` and the left edge at `y = n w`; the
//! world point is `r(s) + y n(s)` (see [`crate::reference_line`]). On the default straight
//! road the Frenet frame is the world frame. Lane `i` (`0` = rightmost) is the strip
//! `[i w, (i + 1) w]` with centre
//!
//! ```text
//! y_i = (i + 1/2) w
//! ```
//!
//! The curved part must leave every lane a positive radius: `kappa n w <= MAX_KAPPA_WIDTH`
//! wherever the road turns left (`kappa > 0`; the left edge is the inner one).
//!
//! # Footprints
//!
//! A footprint is an oriented rectangle in the world plane of length `l` and width `b`
//! (m), centre `c = (c_x, c_y)` (m) and heading `psi` (rad); its corners are
//!
//! ```text
//! c + R(psi) (±l/2, ±b/2),   R(psi) = [cos psi  -sin psi; sin psi  cos psi]
//! ```
//!
//! The host is described by its rear-axle world pose `(x, y, theta)` (the model state of
//! eq. 2) and `o_r`, the distance from the rear axle back to the rear bumper, so
//!
//! ```text
//! c_host = (x, y) + (l/2 - o_r) (cos theta, sin theta)
//! ```
//!
//! Its initial `[s, y, theta, v]` (`[host] state`) is in the road frame: the world pose is
//! `(r(s) + y n(s), phi(s) + theta)`.
//!
//! An actor `j` follows the lanes: from its road-frame centre `(s_j, y_j)` it drives at a
//! constant speed `v_j` (m/s, `0`: parked) at the constant heading `psi_j` relative to the
//! road, so at time `t` (s) its offset is `y_j(t) = y_j + v_j t sin psi_j` and its station
//! `s_j(t)` is where the distance covered along the curve at the mean offset
//! `ybar = (y_j + y_j(t)) / 2` equals `v_j t cos psi_j`:
//!
//! ```text
//! (s_j(t) - s_j) - ybar (phi(s_j(t)) - phi(s_j)) = v_j t cos psi_j     (int (1 - kappa ybar) ds)
//! ```
//!
//! (solved by Newton's method; on a straight road `s_j(t) = s_j + v_j t cos psi_j` and the
//! centre moves as `c_j(t) = c_j(0) + v_j t (cos psi_j, sin psi_j)`). Its world heading is
//! `phi(s_j(t)) + psi_j`. Alternatively it follows a given `trajectory` of world samples
//! `[t, x, y, heading, speed]`, linearly interpolated in time (the heading on the shorter
//! arc), with the first pose held before the first sample and the last after the last.
//!
//! The clearance of two footprints `A, B` is the Euclidean distance
//! `d(A, B) = min { |p - q| : p in A, q in B }`, zero when they overlap. [`distance`] tests
//! overlap with the separating-axis theorem (two rectangles are disjoint if and only if
//! their projections on one of the four edge normals are disjoint) and otherwise returns
//! the smallest of the 16 edge-edge (segment-segment) distances.
//!
//! # Lanes occupied, leaders and time headway
//!
//! Lanes and gaps are measured in the road frame: the Frenet coordinates `(s, y)` of the
//! four corners of a footprint give its extents `[s_lo, s_hi]`, `[y_lo, y_hi]` (on a curve
//! the long edges bulge by at most `l^2 |kappa| / 8` between the corners, 1 cm for a car on
//! R = 300 m; on the default straight road the extents are exact). A footprint occupies
//! lane `i` when its `y`-extent overlaps the lane strip with positive length: `y_lo < (i + 1) w` and `y_hi > i w`. A
//! footprint entirely off the road occupies no lane. An actor *shares a lane* with the host
//! when the two sets of occupied lanes intersect; this is what makes a host in the middle of
//! a lane change follow the leaders of both lanes. Among the actors sharing a lane, a
//! *leader* has its centre's station ahead of the host's (`c_s,j > c_s,host`), a *follower*
//! behind. With `[s_lo, s_hi]` the `s`-extents, the bumper-to-bumper gaps are
//!
//! ```text
//! g_lead   = max(0, s_lo,j - s_hi,host)        g_follow = max(0, s_lo,host - s_hi,j)
//! ```
//!
//! (station differences along the reference line: at offset `y` on a curve they are
//! `1 / (1 - kappa y)` times the distance along the lane, 1.8 % more at `y = 5.25` m on
//! R = 300 m) and the time headway of the host at speed `v` to its nearest leader is
//!
//! ```text
//! h = g_lead / v   (s),   h = +inf when no actor leads or v < SPEED_EPS
//! ```
//!
//! All lengths in metres, times in seconds, angles in radians.

use serde::{Deserialize, Serialize};

pub use crate::reference_line::{ReferenceLine, RoadSegment};
use mptrack::error::{SettingsError, finite, positive};
use mptrack::model::{State, idx};

/// Speeds below this are treated as standstill when dividing by a speed (m/s): a host
/// creeping at a millimetre per second has no meaningful time headway.
pub const SPEED_EPS: f64 = 1e-3;

/// Most lanes of a road.
pub const MAX_LANES: usize = 16;

/// Most actors of a scene (the planner checks every candidate against each).
pub const MAX_ACTORS: usize = 256;

/// Largest `|s|`, `|y|` of a host or actor position \[m\] (1000 km); defined with the
/// reference line, whose coordinates it also bounds.
pub use crate::reference_line::MAX_POSITION;

/// Largest `|heading|` of a host or actor relative to the road \[rad\] (the bound of
/// `host.state[2]`).
pub const MAX_HEADING: f64 = 100.0;

/// Largest speed of a road, host or actor [m/s] (540 km/h).
pub const MAX_SPEED: f64 = 150.0;

/// Largest length or width of a host or actor \[m\].
pub const MAX_SIZE: f64 = 100.0;

/// Largest `kappa n w` of a road turning left: the left (inner) edge keeps at least a tenth
/// of the reference line's radius, and the Frenet frame stays regular across the road.
pub const MAX_KAPPA_WIDTH: f64 = 0.9;

/// Most samples of an actor's `trajectory`.
pub const MAX_TRAJECTORY_SAMPLES: usize = 100_000;

/// Most points of one polyline of [`RoadParams::boundary_polylines`] (the step grows when
/// needed).
pub const MAX_BOUNDARY_POINTS: usize = 100_000;

/// Newton iterations of an actor's station on a curve (each squares the relative error of
/// `|kappa ybar| < MAX_KAPPA_WIDTH`; six reach rounding).
const ACTOR_NEWTON_ITERATIONS: usize = 6;

// ---------------------------------------------------------------------------------------
// Road
// ---------------------------------------------------------------------------------------

/// A multi-lane road: lanes of equal width on the left of a reference line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadParams {
    /// Number of lanes `n`, lane 0 the rightmost. Default 2.
    pub lanes: usize,
    /// Lane width `w` (m). Default 3.5.
    pub lane_width: f64,
    /// Speed limit (m/s), the free-road desired speed. Default 27.0 (about 97 km/h).
    pub speed_limit: f64,
    /// Start pose `[x, y, heading]` of the reference line (m, m, rad). Default `[0, 0, 0]`.
    /// Not used with `points` (the polyline starts at its first point).
    #[serde(skip_serializing_if = "is_zero_origin")]
    #[serde(deserialize_with = "mptrack::serde_len::array")]
    pub origin: [f64; 3],
    /// Geometry of the reference line (the right road edge) from `origin`: lines, arcs and
    /// clothoids (see [`RoadSegment`]). Default empty: a straight road along the origin's
    /// heading.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<RoadSegment>,
    /// Alternatively, the reference line as a polyline of world points `[x, y]` (m), made
    /// smooth by biarcs (see [`crate::reference_line`]); exclusive with `segments` and
    /// `origin`. Default empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    #[serde(default, deserialize_with = "mptrack::serde_len::rows")]
    pub points: Vec<[f64; 2]>,
}

fn is_zero_origin(o: &[f64; 3]) -> bool {
    o.iter().all(|v| *v == 0.0)
}

impl Default for RoadParams {
    fn default() -> Self {
        Self {
            lanes: 2,
            lane_width: 3.5,
            speed_limit: 27.0,
            origin: [0.0; 3],
            segments: Vec::new(),
            points: Vec::new(),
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
        mptrack::error::in_range("road.speed_limit", self.speed_limit, 0.0, MAX_SPEED)?;
        let line = self.try_reference_line()?;
        let k_left = line.max_left_curvature();
        if k_left * self.width() > MAX_KAPPA_WIDTH {
            let field = if self.points.is_empty() {
                "road.segments"
            } else {
                "road.points"
            };
            return Err(SettingsError::new(
                field,
                format!(
                    "turns left with a radius of {:.2} m, too tight for the road width {} m (kappa n w must be <= {MAX_KAPPA_WIDTH})",
                    1.0 / k_left,
                    self.width()
                ),
            ));
        }
        Ok(())
    }

    /// Whether the road has no geometry keys: the straight road along the `x` axis.
    pub fn is_default_geometry(&self) -> bool {
        is_zero_origin(&self.origin) && self.segments.is_empty() && self.points.is_empty()
    }

    /// The reference line, or the error naming the geometry field that is wrong
    /// (`road.origin`, `road.segments[i].<key>`, `road.points[i]`).
    pub fn try_reference_line(&self) -> Result<ReferenceLine, SettingsError> {
        if !self.points.is_empty() {
            if !self.segments.is_empty() {
                return Err(SettingsError::new(
                    "road.points",
                    "give either `segments` or `points`, not both",
                ));
            }
            if !is_zero_origin(&self.origin) {
                return Err(SettingsError::new(
                    "road.origin",
                    "does not apply to `points` (the polyline starts at its first point)",
                ));
            }
            let pts: Vec<(f64, f64)> = self.points.iter().map(|p| (p[0], p[1])).collect();
            return ReferenceLine::from_points(&pts);
        }
        ReferenceLine::from_segments(self.origin, &self.segments)
    }

    /// The reference line of validated parameters (for invalid geometry: the straight line
    /// through the origin; call [`RoadParams::validate`] first).
    pub fn reference_line(&self) -> ReferenceLine {
        self.try_reference_line().unwrap_or_default()
    }

    /// World polylines of the road edges and lane lines over stations `[s_from, s_to]`,
    /// sampled every `step` m (at most `MAX_BOUNDARY_POINTS` points each): the right edge
    /// (`y = 0`) first, then the lane lines `y = i w`, the left edge `y = n w` last.
    pub fn boundary_polylines(&self, s_from: f64, s_to: f64, step: f64) -> Vec<Vec<(f64, f64)>> {
        let line = self.reference_line();
        (0..=self.lanes)
            .map(|i| {
                line.sample_offset(
                    i as f64 * self.lane_width,
                    s_from,
                    s_to,
                    step,
                    MAX_BOUNDARY_POINTS,
                )
            })
            .collect()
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

    /// The lanes a footprint given in road coordinates occupies (its `y`-extent; on the
    /// default straight road road and world coordinates agree). For world footprints on any
    /// road use [`Road::lanes_of`].
    pub fn lanes_of(&self, fp: &Footprint) -> Option<LaneSpan> {
        let e = fp.extent();
        self.lanes_overlapped(e.y_lo, e.y_hi)
    }

    /// Whether every corner of a footprint given in road coordinates lies on the road,
    /// `0 <= y <= n w`. For world footprints on any road use [`Road::contains`].
    pub fn contains(&self, fp: &Footprint) -> bool {
        let e = fp.extent();
        e.y_lo >= 0.0 && e.y_hi <= self.width()
    }
}

/// A validated road with its reference line built: the Frenet frame of footprints.
#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    /// The parameters.
    pub params: RoadParams,
    /// The reference line (the right road edge).
    pub line: ReferenceLine,
    /// Whether the line is the `x` axis (Frenet = world, computed exactly as on a plain
    /// straight road).
    identity: bool,
}

impl std::ops::Deref for Road {
    type Target = RoadParams;
    fn deref(&self) -> &RoadParams {
        &self.params
    }
}

impl Road {
    /// Validates `params` and builds the reference line.
    pub fn new(params: &RoadParams) -> Result<Self, SettingsError> {
        params.validate()?;
        let line = params.try_reference_line()?;
        Ok(Self {
            identity: line.is_identity(),
            params: params.clone(),
            line,
        })
    }

    /// The road of parameters already validated, without checking them again (invalid
    /// geometry gives the straight line through the origin, see
    /// [`RoadParams::reference_line`]).
    pub fn from_validated(params: &RoadParams) -> Self {
        let line = params.reference_line();
        Self {
            identity: line.is_identity(),
            params: params.clone(),
            line,
        }
    }

    /// The road-frame extents of a world footprint (Frenet coordinates of its corners) and
    /// the station of its centre `c_s`.
    pub fn frenet_extent(&self, fp: &Footprint) -> (f64, Extent) {
        if self.identity {
            return (fp.center.0, fp.extent());
        }
        let mut e = Extent {
            s_lo: f64::INFINITY,
            s_hi: f64::NEG_INFINITY,
            y_lo: f64::INFINITY,
            y_hi: f64::NEG_INFINITY,
        };
        for (x, y) in fp.corners() {
            let (s, o) = self.line.to_frenet(x, y);
            e.s_lo = e.s_lo.min(s);
            e.s_hi = e.s_hi.max(s);
            e.y_lo = e.y_lo.min(o);
            e.y_hi = e.y_hi.max(o);
        }
        (self.line.to_frenet(fp.center.0, fp.center.1).0, e)
    }

    /// The lanes a world footprint occupies (see the module doc).
    pub fn lanes_of(&self, fp: &Footprint) -> Option<LaneSpan> {
        let (_, e) = self.frenet_extent(fp);
        self.params.lanes_overlapped(e.y_lo, e.y_hi)
    }

    /// Whether every corner of a world footprint lies on the road, `0 <= y <= n w`.
    pub fn contains(&self, fp: &Footprint) -> bool {
        let (_, e) = self.frenet_extent(fp);
        e.y_lo >= 0.0 && e.y_hi <= self.params.width()
    }

    /// The world model state of a road-frame host state `[s, y, theta, v]`:
    /// `[x, y, phi(s) + theta, 0, v, 0]`.
    pub fn host_initial_state(&self, host: &HostParams) -> State {
        let [s, y, theta, v] = host.state;
        if self.identity {
            return host.initial_state();
        }
        let (x, yw, th) = self.line.pose_to_world(s, y, theta);
        State::new(x, yw, th, 0.0, v, 0.0)
    }

    /// The longitudinal relation of `other` to `host` (both world footprints) in the road
    /// frame (see the module doc), ignoring lanes.
    pub fn relative(&self, host: &Footprint, other: &Footprint) -> Relative {
        let (hc, h) = self.frenet_extent(host);
        let (oc, o) = self.frenet_extent(other);
        relative_extents(hc, &h, oc, &o)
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

fn nan() -> f64 {
    f64::NAN
}
fn is_nan(v: &f64) -> bool {
    v.is_nan()
}

/// Another traffic participant: a rectangle following the lanes at constant speed, or a
/// given world trajectory (see the module doc).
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
    /// Initial station of the footprint centre in the road frame (m). Required without a
    /// `trajectory`, not allowed with one (`NaN` when absent).
    #[serde(default = "nan", skip_serializing_if = "is_nan")]
    pub s: f64,
    /// Initial offset of the footprint centre in the road frame (m). Required without a
    /// `trajectory`, not allowed with one (`NaN` when absent).
    #[serde(default = "nan", skip_serializing_if = "is_nan")]
    pub y: f64,
    /// Heading `psi_j` relative to the road (rad), constant. Default 0 (along the lanes).
    #[serde(default)]
    pub heading: f64,
    /// Speed `v_j` (m/s), constant, `>= 0`; 0 means parked. Default 0.
    #[serde(default)]
    pub speed: f64,
    /// World trajectory `[t, x, y, heading, speed]` rows (s, m, m, rad, m/s) of the
    /// footprint centre, `t` strictly increasing, linearly interpolated (the heading on the
    /// shorter arc); the first pose is held before the first row and the last after the
    /// last. Default empty: the actor follows the lanes from `s`, `y`.
    #[serde(
        default,
        skip_serializing_if = "Vec::is_empty",
        deserialize_with = "mptrack::serde_len::rows"
    )]
    pub trajectory: Vec<[f64; 5]>,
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
            trajectory: Vec::new(),
        }
    }

    /// An actor of the default size following the world `trajectory` (see the field).
    pub fn with_trajectory(name: impl Into<String>, trajectory: Vec<[f64; 5]>) -> Self {
        Self {
            trajectory,
            ..Self::new(name, f64::NAN, f64::NAN, 0.0)
        }
    }

    /// The same actor with another size (m).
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
        if !self.trajectory.is_empty() {
            return self.validate_trajectory(index);
        }
        for (name, v) in [("s", self.s), ("y", self.y)] {
            if v.is_nan() {
                return Err(SettingsError::new(
                    f(name),
                    "is required (m) for an actor without a trajectory",
                ));
            }
        }
        finite(f("s"), self.s)?;
        finite(f("y"), self.y)?;
        mptrack::error::in_range(f("s"), self.s, -MAX_POSITION, MAX_POSITION)?;
        mptrack::error::in_range(f("y"), self.y, -MAX_POSITION, MAX_POSITION)?;
        finite(f("heading"), self.heading)?;
        mptrack::error::in_range(f("heading"), self.heading, -MAX_HEADING, MAX_HEADING)?;
        mptrack::error::in_range(f("speed"), self.speed, f64::NEG_INFINITY, MAX_SPEED)?;
        if !(self.speed.is_finite() && self.speed >= 0.0) {
            return Err(SettingsError::new(
                f("speed"),
                format!("must be finite and >= 0 (0 = parked), got {}", self.speed),
            ));
        }
        Ok(())
    }

    fn validate_trajectory(&self, index: usize) -> Result<(), SettingsError> {
        let f = |name: &str| format!("actors[{index}].{name}");
        for (name, given) in [
            ("s", !self.s.is_nan()),
            ("y", !self.y.is_nan()),
            ("heading", self.heading != 0.0),
            ("speed", self.speed != 0.0),
        ] {
            if given {
                return Err(SettingsError::new(
                    f(name),
                    "does not apply to an actor with a `trajectory` (its rows give the pose)",
                ));
            }
        }
        if self.trajectory.len() > MAX_TRAJECTORY_SAMPLES {
            return Err(SettingsError::new(
                f("trajectory"),
                format!(
                    "at most {MAX_TRAJECTORY_SAMPLES} rows, got {}",
                    self.trajectory.len()
                ),
            ));
        }
        const COLUMNS: [&str; 5] = ["t", "x", "y", "heading", "speed"];
        let limits = [MAX_POSITION, MAX_POSITION, MAX_POSITION, 1e3, MAX_SPEED];
        for (r, row) in self.trajectory.iter().enumerate() {
            for c in 0..5 {
                mptrack::error::in_range(
                    format!("actors[{index}].trajectory[{r}][{c}]"),
                    row[c],
                    if c == 4 { 0.0 } else { -limits[c] },
                    limits[c],
                )
                .map_err(|e| {
                    SettingsError::new(e.field, format!("({}) {}", COLUMNS[c], e.message))
                })?;
            }
            if r > 0 && row[0] <= self.trajectory[r - 1][0] {
                return Err(SettingsError::new(
                    format!("actors[{index}].trajectory[{r}][0]"),
                    format!(
                        "times must increase strictly, got {} after {}",
                        row[0],
                        self.trajectory[r - 1][0]
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Speed along the road, `v_j cos psi_j` (m/s), of a lane-following actor (for a
    /// trajectory use [`Actor::speed_along_road_at`]).
    pub fn speed_along_road(&self) -> f64 {
        self.speed * self.heading.cos()
    }

    /// Speed along the road at time `t` (s): `v_j cos psi_j`, or for a trajectory its
    /// interpolated speed times the cosine of its heading relative to the road at its
    /// position (m/s).
    pub fn speed_along_road_at(&self, line: &ReferenceLine, t: f64) -> f64 {
        if self.trajectory.is_empty() {
            return self.speed_along_road();
        }
        let [x, y, heading, speed] = self.trajectory_at(t);
        let (s, _) = line.to_frenet(x, y);
        speed * (heading - line.heading_at(s)).cos()
    }

    /// The interpolated trajectory row `[x, y, heading, speed]` at time `t` (s), the end
    /// rows held outside. Needs a non-empty trajectory.
    fn trajectory_at(&self, t: f64) -> [f64; 4] {
        let tr = &self.trajectory;
        let row = |r: &[f64; 5]| [r[1], r[2], r[3], r[4]];
        if tr.is_empty() {
            return [f64::NAN; 4];
        }
        if t.is_nan() || t <= tr[0][0] {
            return row(&tr[0]);
        }
        let last = tr[tr.len() - 1];
        if t >= last[0] {
            return row(&last);
        }
        let i = tr.partition_point(|r| r[0] <= t);
        let (a, b) = (&tr[i - 1], &tr[i]);
        let u = (t - a[0]) / (b[0] - a[0]);
        let lerp = |c: usize| a[c] + u * (b[c] - a[c]);
        let dh = (b[3] - a[3] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        [lerp(1), lerp(2), a[3] + u * dh, lerp(4)]
    }

    /// The road-frame pose `(s, y, psi)` of a lane-following actor's centre at time `t` (s)
    /// (see the module doc; `psi` relative to the road).
    pub fn frenet_at(&self, line: &ReferenceLine, t: f64) -> (f64, f64, f64) {
        let (sh, ch) = self.heading.sin_cos();
        let along = self.speed * t * ch;
        let y = self.y + self.speed * t * sh;
        let mut s = self.s + along;
        if !line.is_straight() && along != 0.0 {
            let ybar = 0.5 * (self.y + y);
            let phi0 = line.heading_at(self.s);
            for _ in 0..ACTOR_NEWTON_ITERATIONS {
                let g = (s - self.s) - ybar * (line.heading_at(s) - phi0) - along;
                let dg = 1.0 - ybar * line.curvature_at(s);
                if dg.is_nan() || dg <= 0.0 {
                    break;
                }
                s -= g / dg;
            }
        }
        (s, y, self.heading)
    }

    /// The predicted world footprint at time `t` (s) on the road of reference line `line`
    /// (see the module doc).
    pub fn footprint_at(&self, line: &ReferenceLine, t: f64) -> Footprint {
        let (center, heading) = if self.trajectory.is_empty() {
            let (s, y, psi) = self.frenet_at(line, t);
            let (x, yw, h) = line.pose_to_world(s, y, psi);
            ((x, yw), h)
        } else {
            let [x, y, h, _] = self.trajectory_at(t);
            ((x, y), h)
        };
        Footprint {
            center,
            heading,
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
    /// Initial `[s, y, theta, v]` of the rear axle (m, m, rad, m/s) in the road frame
    /// (station, offset, heading relative to the road; on the default straight road the
    /// world pose of the model of eq. 2). Required.
    #[serde(deserialize_with = "mptrack::serde_len::array")]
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
        for (i, lim) in [MAX_POSITION, MAX_POSITION, MAX_HEADING, MAX_SPEED]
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

    /// The initial full model state `[s, y, theta, 0, v, 0]` taken as a world pose (right
    /// on the default straight road; on any road use [`Road::host_initial_state`]).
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

/// The predicted world footprint of `actor` at time `t` (s) on the road of reference line
/// `line`; see [`Actor::footprint_at`].
pub fn actor_footprint(line: &ReferenceLine, actor: &Actor, t: f64) -> Footprint {
    actor.footprint_at(line, t)
}

/// The host footprint at the rear-axle state `x`; see [`HostParams::footprint`].
pub fn host_footprint(host: &HostParams, x: &State) -> Footprint {
    host.footprint(x)
}

// ---------------------------------------------------------------------------------------
// Geometry
// ---------------------------------------------------------------------------------------

/// An oriented rectangle in the world plane (on the default straight road, the road frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Footprint {
    /// Centre `(c_x, c_y)` (m).
    pub center: (f64, f64),
    /// Heading `psi` of the length axis (rad).
    pub heading: f64,
    /// Length along the heading (m).
    pub length: f64,
    /// Width across the heading (m).
    pub width: f64,
}

/// The axis-aligned bounding box of a footprint (m): of its coordinates as given
/// ([`Footprint::extent`]), or in the road frame ([`Road::frenet_extent`]).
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

/// The longitudinal relation of `other` to `host` (see the module doc), ignoring lanes, for
/// footprints in road coordinates (on any road: [`Road::relative`]).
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

/// The nearest leader of the world host footprint at time `t` (s) among the actors sharing
/// a lane with it; `None` if no actor leads (or the host is off the road).
pub fn nearest_leader(
    road: &Road,
    host_fp: &Footprint,
    actors: &[Actor],
    t: f64,
) -> Option<Neighbour> {
    let (hc, he) = road.frenet_extent(host_fp);
    let lanes = road.lanes_overlapped(he.y_lo, he.y_hi)?;
    let mut best: Option<Neighbour> = None;
    for (index, a) in actors.iter().enumerate() {
        let fp = a.footprint_at(&road.line, t);
        let (oc, oe) = road.frenet_extent(&fp);
        if !road
            .lanes_overlapped(oe.y_lo, oe.y_hi)
            .is_some_and(|l| l.intersects(&lanes))
        {
            continue;
        }
        if let Relative::Ahead(gap) = relative_extents(hc, &he, oc, &oe)
            && best.is_none_or(|b| gap < b.gap)
        {
            best = Some(Neighbour { index, gap });
        }
    }
    best
}

/// Time headway `h = g_lead / v` (s) of the host at the world state `x` (rear-axle `x, y,
/// theta` and speed `v`) to its nearest leader at time `t` (s); `+inf` when no actor leads
/// or `v < SPEED_EPS`.
pub fn time_headway(x: &State, host: &HostParams, actors: &[Actor], t: f64, road: &Road) -> f64 {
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
        let line = ReferenceLine::default();
        let mut a = Actor::new("car", 10.0, 5.25, 22.0);
        assert!(close(a.footprint_at(&line, 2.0).center, (54.0, 5.25)));
        a.heading = PI / 6.0;
        let c = a.footprint_at(&line, 1.0).center;
        assert!(close(c, (10.0 + 22.0 * 3f64.sqrt() / 2.0, 5.25 + 11.0)));
        let parked = Actor::new("van", 120.0, 1.2, 0.0);
        assert_eq!(parked.footprint_at(&line, 7.0).center, (120.0, 1.2));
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
        let road = Road::new(&RoadParams::default()).unwrap();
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

    /// A left curve of R = 300 m between straights, two 3.5 m lanes.
    fn curved() -> Road {
        Road::new(&RoadParams {
            segments: vec![
                RoadSegment::line(50.0),
                RoadSegment::arc(600.0, 1.0 / 300.0),
                RoadSegment::line(50.0),
            ],
            ..RoadParams::default()
        })
        .unwrap()
    }

    /// Newton's method on the actor's station converges to rounding of O(100) m stations.
    const NEWTON_TOL: f64 = 1e-9;
    /// The Frenet extent of corners of O(100) m coordinates after the projection.
    const FRENET_TOL: f64 = 1e-7;

    #[test]
    fn actor_follows_its_lane_on_a_curve() {
        let road = curved();
        let r = 300.0;
        // At offset y the arc length along the lane is (R - y) dphi.
        let a = Actor::new("car", 60.0, 5.25, 20.0);
        for t in [0.0, 1.0, 5.0, 12.0] {
            let (s, y, psi) = a.frenet_at(&road.line, t);
            assert_eq!((y, psi), (5.25, 0.0));
            // On the arc: (s - 60) (R - y) / R = v t.
            let expect = 60.0 + 20.0 * t * r / (r - 5.25);
            assert!((s - expect).abs() < NEWTON_TOL, "{t}: {s} vs {expect}");
            let fp = a.footprint_at(&road.line, t);
            let (cs, e) = road.frenet_extent(&fp);
            assert!((cs - s).abs() < FRENET_TOL);
            assert!((fp.heading - road.line.heading_at(s)).abs() < NEWTON_TOL);
            // A car centred in lane 1 occupies lane 1 only.
            assert_eq!(road.lanes_of(&fp), Some(LaneSpan { first: 1, last: 1 }));
            assert!(e.y_lo > 3.5 && e.y_hi < 7.0);
        }
        // Parked: stays put.
        let van = Actor::new("van", 200.0, 1.2, 0.0);
        assert_eq!(
            van.footprint_at(&road.line, 9.0),
            van.footprint_at(&road.line, 0.0)
        );
    }

    #[test]
    fn trajectory_actor_interpolates_and_holds_its_ends() {
        let line = ReferenceLine::default();
        let a = Actor::with_trajectory(
            "ped",
            vec![[1.0, 10.0, 0.0, 3.0, 1.0], [3.0, 12.0, 4.0, -3.0, 2.0]],
        );
        a.validate(0).unwrap();
        assert_eq!(a.footprint_at(&line, 0.0).center, (10.0, 0.0));
        assert_eq!(a.footprint_at(&line, 9.0).center, (12.0, 4.0));
        let f = a.footprint_at(&line, 2.0);
        assert!(close(f.center, (11.0, 2.0)));
        // The heading goes the short way round through pi: 3 -> -3 is +0.283 rad.
        let dh = 2.0 * std::f64::consts::PI - 6.0;
        assert!(
            (f.heading - (3.0 + 0.5 * dh)).abs() < GEOM_TOL,
            "{}",
            f.heading
        );
        // Its speed along the road: 1.5 m/s times cos(heading).
        assert!((a.speed_along_road_at(&line, 2.0) - 1.5 * f.heading.cos()).abs() < GEOM_TOL);
        // Errors.
        let mut b = a.clone();
        b.trajectory[1][0] = 1.0;
        assert_eq!(
            b.validate(3).unwrap_err().field,
            "actors[3].trajectory[1][0]"
        );
        let mut b = a.clone();
        b.trajectory[0][4] = -1.0;
        assert_eq!(
            b.validate(0).unwrap_err().field,
            "actors[0].trajectory[0][4]"
        );
        let mut b = a.clone();
        b.trajectory[0][2] = f64::NAN;
        assert_eq!(
            b.validate(0).unwrap_err().field,
            "actors[0].trajectory[0][2]"
        );
        let mut b = a.clone();
        b.s = 3.0;
        assert_eq!(b.validate(0).unwrap_err().field, "actors[0].s");
        let t: Actor = toml::from_str(
            "name = \"p\"\ntrajectory = [[0.0, 1.0, 2.0, 0.0, 1.0], [1.0, 2.0, 2.0, 0.0, 1.0]]",
        )
        .unwrap();
        t.validate(0).unwrap();
        let missing: Actor = toml::from_str("name = \"p\"\ny = 1.0").unwrap();
        assert_eq!(missing.validate(0).unwrap_err().field, "actors[0].s");
    }

    #[test]
    fn curved_road_validation_and_boundaries() {
        let r = RoadParams {
            segments: vec![
                RoadSegment::line(1.0),
                RoadSegment::line(2.0),
                RoadSegment::arc(10.0, f64::NAN),
            ],
            ..RoadParams::default()
        };
        assert_eq!(
            r.validate().unwrap_err().field,
            "road.segments[2].curvature"
        );
        // A left turn of R = 7 m on a 7 m road leaves the left edge no radius.
        let r = RoadParams {
            segments: vec![RoadSegment::arc(10.0, 1.0 / 7.0)],
            ..RoadParams::default()
        };
        assert_eq!(r.validate().unwrap_err().field, "road.segments");
        let r = RoadParams {
            segments: vec![RoadSegment::line(10.0)],
            points: vec![[0.0, 0.0], [1.0, 0.0]],
            ..RoadParams::default()
        };
        assert_eq!(r.validate().unwrap_err().field, "road.points");
        let t: RoadParams = toml::from_str(
            "lanes = 2\norigin = [1.0, 2.0, 0.5]\nsegments = [{ line = 100.0 }, { arc = 200.0, curvature = 0.00333 }, { clothoid = 50.0, curvature_start = 0.00333, curvature_end = 0.0 }]",
        )
        .unwrap();
        t.validate().unwrap();
        assert_eq!(t.segments[1], RoadSegment::arc(200.0, 0.00333));
        assert!(toml::from_str::<RoadParams>("segments = [{ lin = 1.0 }]").is_err());
        // Boundaries: right edge first, on the reference line; the left edge n w to its left.
        let road = curved();
        let b = road.boundary_polylines(0.0, 700.0, 5.0);
        assert_eq!(b.len(), 3);
        for (i, pl) in b.iter().enumerate() {
            assert_eq!(pl.len(), 141);
            for &(x, y) in pl {
                let (_, o) = road.line.to_frenet(x, y);
                assert!((o - 3.5 * i as f64).abs() < FRENET_TOL, "{i}: {o}");
            }
        }
        // The default road: the old straight lines.
        let b = RoadParams::default().boundary_polylines(0.0, 10.0, 5.0);
        assert_eq!(b[1], vec![(0.0, 3.5), (5.0, 3.5), (10.0, 3.5)]);
    }

    #[test]
    fn headway_and_lanes_on_a_curve() {
        let road = curved();
        let host = HostParams::new([100.0, 1.75, 0.0, 20.0]);
        let x = road.host_initial_state(&host);
        let fp = host.footprint(&x);
        assert!(road.contains(&fp));
        assert_eq!(road.lanes_of(&fp), Some(LaneSpan { first: 0, last: 0 }));
        // A parked car 50 m of station ahead in the same lane.
        let car = Actor::new("car", 150.0, 1.75, 0.0);
        let h = time_headway(&x, &host, std::slice::from_ref(&car), 0.0, &road);
        // Gap in station between the inner corners (offset 2.7 m, radius 297.3 m): a corner
        // at distance d along the tangent is at the angle atan(d / 297.3) from its centre.
        let r: f64 = 300.0;
        let gap = 50.0 - r * ((2.4 / (r - 2.7)).atan() + (3.8 / (r - 2.7)).atan());
        assert!((h * 20.0 - gap).abs() < FRENET_TOL, "{} vs {gap}", h * 20.0);
        let other = Actor::new("other", 150.0, 5.25, 0.0);
        assert_eq!(time_headway(&x, &host, &[other], 0.0, &road), f64::INFINITY);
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
