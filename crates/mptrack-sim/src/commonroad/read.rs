//! Reading: a CommonRoad scenario XML text into a [`Document`] of lanelets, obstacles,
//! traffic signs and the planning problem ([`parse`]), every error naming the element and
//! its line.

use std::collections::{HashMap, HashSet};

use roxmltree::Node;

use super::{
    CommonRoadError, DrivingDir, MAX_BOUND_POINTS, MAX_COORDINATE, MAX_LANELETS, MAX_OBSTACLES,
    MAX_POLYGON_POINTS, MAX_SHAPE_SIZE, MAX_SHAPES, MAX_TIME_STEP, MAX_TIME_STEP_INDEX,
    MAX_TRAJECTORY_STATES, MAX_XML_BYTES, MIN_TIME_STEP, Origin, Point, Result, whole_file,
};

fn error(n: Node, message: impl Into<String>) -> CommonRoadError {
    Origin::of(n).error(message)
}

/// A `<lanelet>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lanelet {
    /// `id`.
    pub id: i64,
    /// `<leftBound>` points (m).
    pub left: Vec<Point>,
    /// `<rightBound>` points (m).
    pub right: Vec<Point>,
    /// `<predecessor ref>`s.
    pub predecessors: Vec<i64>,
    /// `<successor ref>`s.
    pub successors: Vec<i64>,
    /// `<adjacentLeft ref drivingDir>`.
    pub adjacent_left: Option<(i64, DrivingDir)>,
    /// `<adjacentRight ref drivingDir>`.
    pub adjacent_right: Option<(i64, DrivingDir)>,
    /// Whether it has a `<stopLine>`.
    pub stop_line: bool,
    /// `<trafficSignRef ref>`s.
    pub traffic_signs: Vec<i64>,
    /// `<trafficLightRef ref>`s.
    pub traffic_lights: Vec<i64>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// A state of an obstacle or the initial state of a planning problem: exact values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrState {
    /// Time step (integer, in units of `timeStepSize`).
    pub time_step: i64,
    /// Position of the centre (CoG for a vehicle) (m).
    pub position: Point,
    /// Orientation (rad).
    pub orientation: f64,
    /// Speed (m/s); 0 when the file gives none (a static obstacle).
    pub velocity: f64,
}

/// One shape of CommonRoad's `<shape>`: a rectangle, a circle or a polygon (a
/// `<shapeGroup>` is a list of them). Coordinates are in the obstacle's frame (origin at its
/// state's position, `x` along its orientation), for an occupancy of a set-based prediction
/// in the world frame (m, rad).
#[derive(Debug, Clone, PartialEq)]
pub enum CrShape {
    /// `<rectangle>`: `length` along `orientation`, `width` across it, around `center`.
    Rectangle {
        /// Length (m).
        length: f64,
        /// Width (m).
        width: f64,
        /// `<center>` (m); the origin when absent.
        center: Point,
        /// `<orientation>` (rad); 0 when absent.
        orientation: f64,
    },
    /// `<circle>` of `radius` around `center`.
    Circle {
        /// Radius (m).
        radius: f64,
        /// `<center>` (m); the origin when absent.
        center: Point,
    },
    /// `<polygon>`: its vertices (m), the closing repeat of the first one dropped.
    Polygon(Vec<Point>),
}

/// One `<occupancy>` of a set-based prediction (`<occupancySet>`): the shapes the obstacle
/// occupies over a time interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Occupancy {
    /// `<time>` interval `[start, end]` (time steps; `start == end` for an exact time).
    pub time: (i64, i64),
    /// The occupied shapes, world coordinates.
    pub shapes: Vec<CrShape>,
}

/// A `<staticObstacle>` or `<dynamicObstacle>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// `id`.
    pub id: i64,
    /// `<type>`, for example `car` or `parkedVehicle`.
    pub kind: String,
    /// Whether it is a dynamic obstacle.
    pub dynamic: bool,
    /// Length of the shapes' bounding box along the obstacle's orientation (m): a single
    /// rectangle's `length`, a circle's diameter.
    pub length: f64,
    /// Width of the shapes' bounding box across the orientation (m).
    pub width: f64,
    /// `<shape>`: its shapes, in the obstacle's frame.
    pub shapes: Vec<CrShape>,
    /// `<initialState>`.
    pub initial: CrState,
    /// `<trajectory>` states, in increasing time (empty for a static obstacle).
    pub trajectory: Vec<CrState>,
    /// `<occupancySet>`: a set-based prediction, in increasing time (empty without one).
    pub occupancies: Vec<Occupancy>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// The position part of a goal state.
#[derive(Debug, Clone, PartialEq)]
pub enum GoalPosition {
    /// No position: any place.
    Anywhere,
    /// `<lanelet ref>`s.
    Lanelets(Vec<i64>),
    /// A shape, by its centre (m): a rectangle's or circle's centre, a polygon's vertex mean.
    Shape(Point),
}

/// A `<goalState>`.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// `<time>` interval `[start, end]` (time steps).
    pub time: (i64, i64),
    /// `<velocity>` interval (m/s), if given.
    pub velocity: Option<(f64, f64)>,
    /// `<orientation>` interval (rad), if given.
    pub orientation: Option<(f64, f64)>,
    /// `<position>`.
    pub position: GoalPosition,
    /// The shape of a [`GoalPosition::Shape`] (world coordinates), empty otherwise.
    pub shapes: Vec<CrShape>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// A `<planningProblem>`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanningProblem {
    /// `id`.
    pub id: i64,
    /// `<initialState>`.
    pub initial: CrState,
    /// `<goalState>`s (one of them must be reached).
    pub goals: Vec<Goal>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// A `<trafficSign>`: its id, its `<trafficSignID>`s and `<additionalValue>`s.
#[derive(Debug, Clone, PartialEq)]
pub struct TrafficSign {
    /// `id`.
    pub id: i64,
    /// `(trafficSignID, additional values)` of each `<trafficSignElement>`.
    pub elements: Vec<(String, Vec<String>)>,
    /// Where it is in the file.
    pub origin: Origin,
}

/// A CommonRoad scenario file as read.
#[derive(Debug, Clone, PartialEq)]
pub struct Document {
    /// `benchmarkID` (2020a; `-1` when the file has none).
    pub benchmark_id: String,
    /// `commonRoadVersion`.
    pub version: String,
    /// `timeStepSize` (s).
    pub dt: f64,
    /// The lanelets.
    pub lanelets: Vec<Lanelet>,
    /// The traffic signs.
    pub traffic_signs: Vec<TrafficSign>,
    /// Ids of the traffic lights.
    pub traffic_lights: Vec<(i64, Origin)>,
    /// Ids of the intersections and the lanelets they name.
    pub intersections: Vec<(i64, Vec<i64>, Origin)>,
    /// Static and dynamic obstacles, in file order.
    pub obstacles: Vec<Obstacle>,
    /// The planning problem (the first one of the file).
    pub planning_problem: PlanningProblem,
    /// Warnings of the reading (elements ignored).
    pub warnings: Vec<String>,
}

// ---------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------

pub(super) fn children<'a, 'i>(
    n: Node<'a, 'i>,
    name: &'a str,
) -> impl Iterator<Item = Node<'a, 'i>> + 'a {
    n.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == name)
}

pub(super) fn child<'a, 'i>(n: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    n.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn req_child<'a, 'i>(n: Node<'a, 'i>, name: &str) -> Result<Node<'a, 'i>> {
    child(n, name).ok_or_else(|| error(n, format!("missing <{name}>")))
}

fn attr<'a>(n: Node<'a, '_>, name: &str) -> Result<&'a str> {
    n.attribute(name)
        .ok_or_else(|| error(n, format!("missing attribute `{name}`")))
}

fn attr_i64(n: Node, name: &str) -> Result<i64> {
    let v = attr(n, name)?;
    v.trim()
        .parse()
        .map_err(|_| error(n, format!("attribute `{name}` = `{v}` is not an integer")))
}

pub(super) fn text<'a>(n: Node<'a, '_>) -> &'a str {
    n.text().map(str::trim).unwrap_or("")
}

pub(super) fn number(n: Node) -> Result<f64> {
    let t = text(n);
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(error(n, format!("`{t}` is not a finite number"))),
    }
}

fn integer(n: Node) -> Result<i64> {
    let t = text(n);
    match t.parse::<i64>() {
        Ok(v) if (-MAX_TIME_STEP_INDEX..=MAX_TIME_STEP_INDEX).contains(&v) => Ok(v),
        Ok(v) => Err(error(
            n,
            format!("time step {v} is beyond the largest accepted, {MAX_TIME_STEP_INDEX}"),
        )),
        Err(_) => Err(error(n, format!("`{t}` is not an integer"))),
    }
}

fn coordinate(n: Node) -> Result<f64> {
    let v = number(n)?;
    if v.abs() > MAX_COORDINATE {
        return Err(error(
            n,
            format!("{v} m is beyond the largest coordinate, {MAX_COORDINATE} m"),
        ));
    }
    Ok(v)
}

fn point(n: Node) -> Result<Point> {
    Ok([
        coordinate(req_child(n, "x")?)?,
        coordinate(req_child(n, "y")?)?,
    ])
}

/// `<exact>v</exact>` of a state field; an interval is refused (mptrack needs exact values).
fn exact<'a, 'i>(n: Node<'a, 'i>) -> Result<Node<'a, 'i>> {
    match child(n, "exact") {
        Some(e) => Ok(e),
        None if child(n, "intervalStart").is_some() => Err(error(
            n,
            "an interval where an exact value is needed (uncertain states are not supported)",
        )),
        None => Err(error(n, "missing <exact>")),
    }
}

/// `<intervalStart>`, `<intervalEnd>` (or `<exact>`, an interval of one value).
fn interval(n: Node, f: fn(Node) -> Result<f64>) -> Result<(f64, f64)> {
    if let Some(e) = child(n, "exact") {
        let v = f(e)?;
        return Ok((v, v));
    }
    let lo = f(req_child(n, "intervalStart")?)?;
    let hi = f(req_child(n, "intervalEnd")?)?;
    if hi < lo {
        return Err(error(
            n,
            format!("the interval ends ({hi}) before it starts ({lo})"),
        ));
    }
    Ok((lo, hi))
}

fn bound(n: Node) -> Result<Vec<Point>> {
    let mut pts = Vec::new();
    for p in children(n, "point") {
        if pts.len() == MAX_BOUND_POINTS {
            return Err(error(n, format!("more than {MAX_BOUND_POINTS} points")));
        }
        pts.push(point(p)?);
    }
    if pts.len() < 2 {
        return Err(error(
            n,
            format!("needs at least 2 points, has {}", pts.len()),
        ));
    }
    Ok(pts)
}

fn reference(n: Node) -> Result<i64> {
    attr_i64(n, "ref")
}

fn adjacent(n: Node) -> Result<(i64, DrivingDir)> {
    let dir = match attr(n, "drivingDir")? {
        "same" => DrivingDir::Same,
        "opposite" => DrivingDir::Opposite,
        other => {
            return Err(error(
                n,
                format!("drivingDir `{other}` is neither `same` nor `opposite`"),
            ));
        }
    };
    Ok((reference(n)?, dir))
}

fn lanelet(n: Node, warnings: &mut Vec<String>) -> Result<Lanelet> {
    let id = attr_i64(n, "id")?;
    let left = bound(req_child(n, "leftBound")?)?;
    let right = bound(req_child(n, "rightBound")?)?;
    let refs = |name| children(n, name).map(reference).collect::<Result<Vec<_>>>();
    let one = |name| child(n, name).map(adjacent).transpose();
    let l = Lanelet {
        id,
        left,
        right,
        predecessors: refs("predecessor")?,
        successors: refs("successor")?,
        adjacent_left: one("adjacentLeft")?,
        adjacent_right: one("adjacentRight")?,
        stop_line: child(n, "stopLine").is_some(),
        traffic_signs: refs("trafficSignRef")?,
        traffic_lights: refs("trafficLightRef")?,
        origin: Origin::of(n),
    };
    for c in n.children().filter(|c| c.is_element()) {
        let name = c.tag_name().name();
        if !matches!(
            name,
            "leftBound"
                | "rightBound"
                | "predecessor"
                | "successor"
                | "adjacentLeft"
                | "adjacentRight"
                | "stopLine"
                | "laneletType"
                | "userOneWay"
                | "userBidirectional"
                | "trafficSignRef"
                | "trafficLightRef"
        ) {
            warnings.push(format!(
                "line {}: <{name}> of lanelet {id} is not read",
                Origin::of(c).line
            ));
        }
    }
    Ok(l)
}

/// An exact state: `<time>`, `<position><point>`, `<orientation>`, `<velocity>` (optional
/// for a static obstacle: 0).
fn state(n: Node, need_velocity: bool) -> Result<CrState> {
    let time_step = integer(exact(req_child(n, "time")?)?)?;
    let pos = req_child(n, "position")?;
    let position = match child(pos, "point") {
        Some(p) => point(p)?,
        None => {
            return Err(error(
                pos,
                "a position that is not a <point> (an uncertain position) is not supported",
            ));
        }
    };
    let orientation = number(exact(req_child(n, "orientation")?)?)?;
    let velocity = match child(n, "velocity") {
        Some(v) => number(exact(v)?)?,
        None if need_velocity => return Err(error(n, "missing <velocity>")),
        None => 0.0,
    };
    Ok(CrState {
        time_step,
        position,
        orientation,
        velocity,
    })
}

/// A length, width or radius: in `(0, MAX_SHAPE_SIZE]` m.
fn shape_size(c: Node) -> Result<f64> {
    let v = number(c)?;
    if v > 0.0 && v <= MAX_SHAPE_SIZE {
        Ok(v)
    } else {
        Err(error(
            c,
            format!("must be in (0, {MAX_SHAPE_SIZE}] m, got {v}"),
        ))
    }
}

/// The shapes of a `<shape>` element (or of an occupancy's): its rectangles, circles and
/// polygons, a `<shapeGroup>`'s parts each on its own.
fn shapes(s: Node, owner: &str) -> Result<Vec<CrShape>> {
    let mut out = Vec::new();
    let mut parts: Vec<Node> = Vec::new();
    for c in s.children().filter(|c| c.is_element()) {
        if c.tag_name().name() == "shapeGroup" {
            parts.extend(c.children().filter(|g| g.is_element()));
        } else {
            parts.push(c);
        }
    }
    for part in parts {
        if out.len() == MAX_SHAPES {
            return Err(error(s, format!("{owner}: more than {MAX_SHAPES} shapes")));
        }
        let center = match child(part, "center") {
            Some(c) => point(c)?,
            None => [0.0, 0.0],
        };
        out.push(match part.tag_name().name() {
            "rectangle" => CrShape::Rectangle {
                length: shape_size(req_child(part, "length")?)?,
                width: shape_size(req_child(part, "width")?)?,
                center,
                orientation: child(part, "orientation")
                    .map(number)
                    .transpose()?
                    .unwrap_or(0.0),
            },
            "circle" => CrShape::Circle {
                radius: shape_size(req_child(part, "radius")?)?,
                center,
            },
            "polygon" => {
                let mut pts = Vec::new();
                for p in children(part, "point") {
                    if pts.len() == MAX_POLYGON_POINTS + 1 {
                        return Err(error(
                            part,
                            format!("{owner}: a polygon of more than {MAX_POLYGON_POINTS} points"),
                        ));
                    }
                    pts.push(point(p)?);
                }
                if pts.len() > 1 && pts[0] == pts[pts.len() - 1] {
                    pts.pop();
                }
                if pts.len() < 3 {
                    return Err(error(
                        part,
                        format!("{owner}: a polygon needs at least 3 distinct points"),
                    ));
                }
                let extent = |c: usize| {
                    let (lo, hi) = pts
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                            (lo.min(p[c]), hi.max(p[c]))
                        });
                    hi - lo
                };
                if extent(0).max(extent(1)) > MAX_SHAPE_SIZE {
                    return Err(error(
                        part,
                        format!(
                            "{owner}: a polygon {:.1} m across, more than {MAX_SHAPE_SIZE} m",
                            extent(0).max(extent(1))
                        ),
                    ));
                }
                CrShape::Polygon(pts)
            }
            other => {
                return Err(error(
                    part,
                    format!(
                        "{owner}: a <{other}> shape is not a CommonRoad shape (rectangle, \
                         circle, polygon, shapeGroup)"
                    ),
                ));
            }
        });
    }
    if out.is_empty() {
        return Err(error(s, format!("{owner}: an empty shape")));
    }
    Ok(out)
}

/// The vertices of a shape (a circle's bounding square's), in its own coordinates (m).
pub(super) fn shape_vertices(sh: &CrShape) -> Vec<Point> {
    let rect = |c: Point, o: f64, l: f64, w: f64| {
        let (so, co) = o.sin_cos();
        [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .iter()
            .map(|(a, b)| {
                let (u, v) = (0.5 * l * a, 0.5 * w * b);
                [c[0] + u * co - v * so, c[1] + u * so + v * co]
            })
            .collect()
    };
    match sh {
        CrShape::Rectangle {
            length,
            width,
            center,
            orientation,
        } => rect(*center, *orientation, *length, *width),
        CrShape::Circle { radius, center } => rect(*center, 0.0, 2.0 * radius, 2.0 * radius),
        CrShape::Polygon(p) => p.clone(),
    }
}

/// The axis-aligned bounding box `(center, length, width)` of shapes, rotated by
/// `-orientation` first: the box along `orientation` (m).
pub(super) fn bounding_box(shapes: &[CrShape], orientation: f64) -> (Point, f64, f64) {
    let (so, co) = orientation.sin_cos();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in shapes.iter().flat_map(shape_vertices) {
        let q = [p[0] * co + p[1] * so, -p[0] * so + p[1] * co];
        for c in 0..2 {
            lo[c] = lo[c].min(q[c]);
            hi[c] = hi[c].max(q[c]);
        }
    }
    let m = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    (
        [m[0] * co - m[1] * so, m[0] * so + m[1] * co],
        hi[0] - lo[0],
        hi[1] - lo[1],
    )
}

fn obstacle(n: Node, dynamic: bool, warnings: &mut Vec<String>) -> Result<Obstacle> {
    let id = attr_i64(n, "id")?;
    let kind = text(req_child(n, "type")?).to_string();
    let shape_node = req_child(n, "shape")?;
    let shapes = shapes(shape_node, &format!("obstacle {id}"))?;
    for sh in &shapes {
        if let CrShape::Circle { radius, .. } = sh {
            warnings.push(format!(
                "line {}: obstacle {id}: the circle of radius {radius} m is taken as its bounding \
                 square ({} m; the clearance is up to {:.3} m smaller at its diagonals)",
                Origin::of(shape_node).line,
                2.0 * radius,
                (std::f64::consts::SQRT_2 - 1.0) * radius
            ));
        }
    }
    let (_, length, width) = bounding_box(&shapes, 0.0);
    let initial = state(req_child(n, "initialState")?, dynamic)?;
    let mut occupancies = Vec::new();
    let mut trajectory = Vec::new();
    if dynamic {
        if let Some(t) = child(n, "trajectory") {
            for s in children(t, "state") {
                if trajectory.len() == MAX_TRAJECTORY_STATES {
                    return Err(error(
                        t,
                        format!("more than {MAX_TRAJECTORY_STATES} states"),
                    ));
                }
                let st = state(s, true)?;
                if trajectory.is_empty() && st.time_step == initial.time_step {
                    // A first state at the initial time step: commonroad-io reads such files
                    // and answers the initial state at that step (`state_at_time`), so the
                    // repeat is shadowed. Dropped, with a warning if it differs.
                    if st.position != initial.position
                        || st.orientation != initial.orientation
                        || st.velocity != initial.velocity
                    {
                        warnings.push(format!(
                            "line {}: obstacle {id}: the trajectory's first state repeats the \
                             initial time step {} with another pose or speed; the initial state \
                             is used at that step, as commonroad-io does",
                            Origin::of(s).line,
                            st.time_step
                        ));
                    }
                    continue;
                }
                let last = trajectory
                    .last()
                    .map_or(initial.time_step, |p: &CrState| p.time_step);
                if st.time_step <= last {
                    return Err(error(
                        s,
                        format!(
                            "time step {} does not follow the previous one ({last})",
                            st.time_step
                        ),
                    ));
                }
                trajectory.push(st);
            }
        } else if let Some(o) = child(n, "occupancySet") {
            occupancies = occupancy_set(o, id, initial.time_step)?;
        } else {
            warnings.push(format!(
                "line {}: dynamic obstacle {id} has no trajectory: it is taken to drive on at its initial speed and heading",
                Origin::of(n).line
            ));
        }
    }
    for c in n.children().filter(|c| c.is_element()) {
        let name = c.tag_name().name();
        if !matches!(
            name,
            "type" | "shape" | "initialState" | "trajectory" | "occupancySet"
        ) {
            warnings.push(format!(
                "line {}: <{name}> of obstacle {id} is not read",
                Origin::of(c).line
            ));
        }
    }
    Ok(Obstacle {
        id,
        kind,
        dynamic,
        length,
        width,
        shapes,
        initial,
        trajectory,
        occupancies,
        origin: Origin::of(n),
    })
}

/// The occupancies of an `<occupancySet>`, in time order, each after the initial time
/// step `k_init` and after the one before it (intervals may share their ends).
fn occupancy_set(o: Node, id: i64, k_init: i64) -> Result<Vec<Occupancy>> {
    let mut out: Vec<Occupancy> = Vec::new();
    for oc in children(o, "occupancy") {
        if out.len() == MAX_TRAJECTORY_STATES {
            return Err(error(
                o,
                format!("obstacle {id}: more than {MAX_TRAJECTORY_STATES} occupancies"),
            ));
        }
        let t = req_child(oc, "time")?;
        let (lo, hi) = interval(t, |c| integer(c).map(|v| v as f64))?;
        let time = (lo as i64, hi as i64);
        let last = out.last().map_or(k_init, |p| p.time.1);
        if time.0 < last {
            return Err(error(
                oc,
                format!(
                    "obstacle {id}: an occupancy at time steps [{}, {}] does not follow the \
                     previous one (ending at {last})",
                    time.0, time.1
                ),
            ));
        }
        out.push(Occupancy {
            time,
            shapes: shapes(req_child(oc, "shape")?, &format!("obstacle {id}"))?,
        });
    }
    if out.is_empty() {
        return Err(error(o, format!("obstacle {id}: an empty occupancySet")));
    }
    Ok(out)
}

fn shape_centre(n: Node) -> Result<Point> {
    match n.tag_name().name() {
        "rectangle" | "circle" => point(req_child(n, "center")?),
        "polygon" => {
            let pts = children(n, "point")
                .map(point)
                .collect::<Result<Vec<_>>>()?;
            if pts.len() < 3 {
                return Err(error(n, "a polygon needs at least 3 points"));
            }
            let k = pts.len() as f64;
            Ok([
                pts.iter().map(|p| p[0]).sum::<f64>() / k,
                pts.iter().map(|p| p[1]).sum::<f64>() / k,
            ])
        }
        other => Err(error(
            n,
            format!("a goal position <{other}> is not supported"),
        )),
    }
}

fn goal(n: Node) -> Result<Goal> {
    let t = req_child(n, "time")?;
    let (lo, hi) = interval(t, |c| integer(c).map(|v| v as f64))?;
    let velocity = child(n, "velocity")
        .map(|v| interval(v, number))
        .transpose()?;
    let position = match child(n, "position") {
        None => GoalPosition::Anywhere,
        Some(p) => {
            let lanelets = children(p, "lanelet")
                .map(reference)
                .collect::<Result<Vec<_>>>()?;
            if !lanelets.is_empty() {
                GoalPosition::Lanelets(lanelets)
            } else {
                let shapes: Vec<Node> = p.children().filter(|c| c.is_element()).collect();
                match shapes[..] {
                    [] => return Err(error(p, "an empty goal position")),
                    [s] => GoalPosition::Shape(shape_centre(s)?),
                    _ => {
                        return Err(error(
                            p,
                            "a goal position of several shapes is not supported",
                        ));
                    }
                }
            }
        }
    };
    let orientation = child(n, "orientation")
        .map(|v| interval(v, number))
        .transpose()?;
    let shapes = match (&position, child(n, "position")) {
        (GoalPosition::Shape(_), Some(p)) => shapes(p, "the goal's position")?,
        _ => Vec::new(),
    };
    Ok(Goal {
        time: (lo as i64, hi as i64),
        velocity,
        orientation,
        position,
        shapes,
        origin: Origin::of(n),
    })
}

fn planning_problem(n: Node) -> Result<PlanningProblem> {
    let id = attr_i64(n, "id")?;
    let initial = state(req_child(n, "initialState")?, true)?;
    let goals = children(n, "goalState")
        .map(goal)
        .collect::<Result<Vec<_>>>()?;
    if goals.is_empty() {
        return Err(error(
            n,
            format!(
                "missing <goalState>: planning problem {id} has no goal, so no solution can \
                 reach it (CommonRoad's solution checker needs a state in one of its goal states)"
            ),
        ));
    }
    Ok(PlanningProblem {
        id,
        initial,
        goals,
        origin: Origin::of(n),
    })
}

fn traffic_sign(n: Node) -> Result<TrafficSign> {
    let id = attr_i64(n, "id")?;
    let elements = children(n, "trafficSignElement")
        .map(|e| {
            Ok((
                text(req_child(e, "trafficSignID")?).to_string(),
                children(e, "additionalValue")
                    .map(|v| text(v).to_string())
                    .collect(),
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(TrafficSign {
        id,
        elements,
        origin: Origin::of(n),
    })
}

/// Reads a CommonRoad scenario (format 2020a) from XML text.
pub fn parse(text: &str) -> Result<Document> {
    if text.len() > MAX_XML_BYTES {
        return Err(whole_file(format!(
            "the file has {} bytes, more than the {MAX_XML_BYTES} accepted",
            text.len()
        )));
    }
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let p = e.pos();
        CommonRoadError {
            line: p.row,
            element: "xml".into(),
            message: format!("not well-formed XML: {e}"),
        }
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "commonRoad" {
        return Err(error(
            root,
            "the root element is not <commonRoad>: not a CommonRoad scenario",
        ));
    }
    let version = attr(root, "commonRoadVersion")?.to_string();
    if version != "2020a" {
        return Err(error(
            root,
            format!("commonRoadVersion `{version}`: only format 2020a is read"),
        ));
    }
    let dt = match attr(root, "timeStepSize")?.trim().parse::<f64>() {
        Ok(v) if (MIN_TIME_STEP..=MAX_TIME_STEP).contains(&v) => v,
        _ => {
            return Err(error(
                root,
                format!(
                    "timeStepSize `{}` is not a number in [{MIN_TIME_STEP}, {MAX_TIME_STEP}] s",
                    attr(root, "timeStepSize")?
                ),
            ));
        }
    };
    let benchmark_id = root
        .attribute("benchmarkID")
        .unwrap_or("-1")
        .trim()
        .to_string();
    let mut warnings = Vec::new();
    let mut lanelets = Vec::new();
    let mut traffic_signs = Vec::new();
    let mut traffic_lights = Vec::new();
    let mut intersections = Vec::new();
    let mut obstacles = Vec::new();
    let mut problems = Vec::new();
    for n in root.children().filter(|c| c.is_element()) {
        let line = Origin::of(n).line;
        match n.tag_name().name() {
            "location" | "scenarioTags" => {}
            "lanelet" => {
                if lanelets.len() == MAX_LANELETS {
                    return Err(error(n, format!("more than {MAX_LANELETS} lanelets")));
                }
                lanelets.push(lanelet(n, &mut warnings)?);
            }
            "trafficSign" => traffic_signs.push(traffic_sign(n)?),
            "trafficLight" => traffic_lights.push((attr_i64(n, "id")?, Origin::of(n))),
            "intersection" => {
                let mut refs = Vec::new();
                for d in n.descendants().filter(|d| d.is_element()) {
                    if let Some(r) = d.attribute("ref") {
                        refs.push(r.trim().parse::<i64>().map_err(|_| {
                            error(d, format!("attribute `ref` = `{r}` is not an integer"))
                        })?);
                    }
                }
                intersections.push((attr_i64(n, "id")?, refs, Origin::of(n)));
            }
            name @ ("staticObstacle" | "dynamicObstacle") => {
                if obstacles.len() == MAX_OBSTACLES {
                    return Err(error(n, format!("more than {MAX_OBSTACLES} obstacles")));
                }
                obstacles.push(obstacle(n, name == "dynamicObstacle", &mut warnings)?);
            }
            "obstacle" => {
                return Err(error(
                    n,
                    "an <obstacle> element is format 2018b; only 2020a is read",
                ));
            }
            "planningProblem" => problems.push(n),
            name @ ("environmentObstacle" | "phantomObstacle") => {
                warnings.push(format!(
                    "line {line}: <{name}> {} is ignored (mptrack's world has vehicles only)",
                    n.attribute("id").unwrap_or("?")
                ));
            }
            other => warnings.push(format!("line {line}: <{other}> is not read")),
        }
    }
    let Some(&first) = problems.first() else {
        return Err(error(root, "the file has no <planningProblem>"));
    };
    if let [_, second, ..] = problems[..] {
        // One run drives one host: a solution for the first problem alone would leave the
        // others unsolved, which CommonRoad's solution checker rejects.
        return Err(error(
            second,
            format!(
                "the file has {} planning problems (ids {}): mptrack solves scenarios of one \
                 planning problem (one host per run), and a solution must solve every one",
                problems.len(),
                problems
                    .iter()
                    .map(|p| p.attribute("id").unwrap_or("?"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let planning_problem = planning_problem(first)?;
    check_unique_ids(&lanelets, &obstacles)?;
    Ok(Document {
        benchmark_id,
        version,
        dt,
        lanelets,
        traffic_signs,
        traffic_lights,
        intersections,
        obstacles,
        planning_problem,
        warnings,
    })
}

fn check_unique_ids(lanelets: &[Lanelet], obstacles: &[Obstacle]) -> Result<()> {
    let mut seen = HashSet::new();
    for l in lanelets {
        if !seen.insert(l.id) {
            return Err(l.origin.error(format!("lanelet id {} is used twice", l.id)));
        }
    }
    let mut seen = HashSet::new();
    for o in obstacles {
        if !seen.insert(o.id) {
            return Err(o
                .origin
                .error(format!("obstacle id {} is used twice", o.id)));
        }
    }
    Ok(())
}

impl Document {
    /// The index in [`Document::lanelets`] of each lanelet id.
    pub(super) fn index(&self) -> HashMap<i64, usize> {
        self.lanelets
            .iter()
            .enumerate()
            .map(|(k, l)| (l.id, k))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::*;
    use super::*;
    use crate::commonroad::*;

    /// The shipped file's coordinates have 4 decimals (commonroad-io's default precision):
    /// each is within half a unit of the last place of the exact value.
    const FILE_ROUNDING: f64 = 0.5e-4;

    #[test]
    fn shipped_file_is_read() {
        let d = parse(SHIPPED).expect("the shipped scenario parses");
        assert_eq!(d.version, "2020a");
        assert_eq!(d.benchmark_id, "ZAM_CurvedLaneChange-1_1_T-1");
        assert_eq!(d.dt, 0.1);
        assert_eq!(d.lanelets.len(), 8);
        assert_eq!(d.obstacles.len(), 2);
        let van = &d.obstacles[0];
        assert!(!van.dynamic && van.kind == "parkedVehicle");
        assert_eq!((van.length, van.width), (5.5, 2.1));
        let car = &d.obstacles[1];
        assert!(car.dynamic && car.trajectory.len() == 250);
        assert_eq!(car.trajectory[0].time_step, 1);
        assert_eq!(car.trajectory[249].time_step, 250);
        let pp = &d.planning_problem;
        assert_eq!(pp.id, 1);
        assert_eq!(pp.initial.velocity, 20.0);
        // CoG = rear axle (10, 1.75) + l_r along +x.
        assert!((pp.initial.position[0] - (10.0 + DEFAULT_VEHICLE.b)).abs() <= FILE_ROUNDING);
        assert_eq!(pp.goals.len(), 1);
        assert_eq!(pp.goals[0].time, (50, 150));
        assert_eq!(pp.goals[0].velocity, Some((10.0, 30.0)));
        assert_eq!(pp.goals[0].position, GoalPosition::Lanelets(vec![7]));
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);

        let road = d.road_layout().expect("the road");
        let ids = |lane: &Vec<usize>| lane.iter().map(|&k| d.lanelets[k].id).collect::<Vec<_>>();
        assert_eq!(ids(&road.lanes[0]), [1, 2, 3, 4]);
        assert_eq!(ids(&road.lanes[1]), [5, 6, 7, 8]);
        // The width: the bounds are polylines of 2 m chords on R = 300 m (sagitta
        // 2^2 / (8 R) = 1.7 mm) with 4-decimal vertices.
        let sagitta = 2.0f64.powi(2) / (8.0 * 300.0);
        assert!(
            (road.lane_width - 3.5).abs() <= sagitta + 2.0 * FILE_ROUNDING,
            "{}",
            road.lane_width
        );
        // The reference line starts at the origin and has the four bounds' points, shared
        // ends once.
        assert_eq!(road.reference[0], [0.0, 0.0]);
        let n: usize = road.lanes[0]
            .iter()
            .map(|&k| d.lanelets[k].right.len())
            .sum();
        assert_eq!(road.reference.len(), n - 3);
    }

    #[test]
    fn obstacles_are_read() {
        let obstacles = format!(
            "<staticObstacle id=\"30\"><type>parkedVehicle</type><shape><rectangle><length>5</length><width>2</width></rectangle></shape>\
             <initialState><time><exact>0</exact></time><position><point><x>80</x><y>1.2</y></point></position>\
             <orientation><exact>0.1</exact></orientation></initialState></staticObstacle>\n\
             <dynamicObstacle id=\"31\"><type>car</type><shape><circle><radius>1</radius></circle></shape>\
             <initialState>{}</initialState><trajectory><state>{}</state><state>{}</state></trajectory></dynamicObstacle>\n",
            state_xml(0, 30.0, 5.25, 0.0, 15.0),
            state_xml(1, 31.5, 5.25, 0.0, 15.0),
            state_xml(2, 33.0, 5.25, 0.0, 15.0)
        );
        let d = parse(&two_lanes(&obstacles, GOAL_LANELET_4)).unwrap();
        let (a, b) = (&d.obstacles[0], &d.obstacles[1]);
        assert_eq!((a.id, a.dynamic, a.length, a.width), (30, false, 5.0, 2.0));
        assert_eq!(a.initial.position, [80.0, 1.2]);
        assert_eq!((a.initial.orientation, a.initial.velocity), (0.1, 0.0));
        assert_eq!((b.id, b.dynamic, b.length, b.width), (31, true, 2.0, 2.0));
        assert_eq!(
            b.trajectory.iter().map(|s| s.time_step).collect::<Vec<_>>(),
            [1, 2]
        );
        assert_eq!(b.trajectory[1].position, [33.0, 5.25]);
        // The circle is approximated, and says so.
        assert_eq!(d.warnings.len(), 1);
        assert!(
            d.warnings[0].contains("bounding square"),
            "{}",
            d.warnings[0]
        );
    }

    /// A trajectory whose first state repeats the initial time step is read as commonroad-io
    /// reads it: the initial state holds at that step; a repeat later is still an error.
    #[test]
    fn a_repeated_initial_time_step_is_accepted() {
        let car = |first: &str, rest: &str| {
            format!(
                "<dynamicObstacle id=\"31\"><type>car</type><shape><rectangle><length>4.5</length>\
                 <width>1.8</width></rectangle></shape><initialState>{}</initialState>\
                 <trajectory><state>{first}</state><state>{rest}</state></trajectory></dynamicObstacle>\n",
                state_xml(0, 30.0, 5.25, 0.0, 15.0)
            )
        };
        let same = car(
            &state_xml(0, 30.0, 5.25, 0.0, 15.0),
            &state_xml(1, 31.5, 5.25, 0.0, 15.0),
        );
        let d = parse(&two_lanes(&same, GOAL_LANELET_4)).expect("a repeated step is read");
        let b = &d.obstacles[0];
        assert_eq!(
            b.trajectory.iter().map(|s| s.time_step).collect::<Vec<_>>(),
            [1]
        );
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);
        // A repeat with another pose: read, the initial state kept, and said.
        let other = car(
            &state_xml(0, 30.2, 5.25, 0.0, 15.0),
            &state_xml(1, 31.5, 5.25, 0.0, 15.0),
        );
        let d = parse(&two_lanes(&other, GOAL_LANELET_4)).expect("read");
        assert_eq!(d.obstacles[0].initial.position, [30.0, 5.25]);
        assert_eq!(d.obstacles[0].trajectory.len(), 1);
        assert_eq!(d.warnings.len(), 1, "{:?}", d.warnings);
        assert!(d.warnings[0].contains("repeats the initial time step 0"));
        // A step that repeats a trajectory state is still refused.
        let twice = car(
            &state_xml(1, 31.5, 5.25, 0.0, 15.0),
            &state_xml(1, 31.5, 5.25, 0.0, 15.0),
        );
        let e = err(&two_lanes(&twice, GOAL_LANELET_4));
        assert!(
            e.to_string()
                .contains("does not follow the previous one (1)"),
            "{e}"
        );
    }

    #[test]
    fn goal_shapes() {
        let g = "<goalState><time><intervalStart>5</intervalStart><intervalEnd>9</intervalEnd></time>\
                 <position><rectangle><length>10</length><width>3</width><orientation>0</orientation>\
                 <center><x>150</x><y>5.25</y></center></rectangle></position></goalState>";
        let d = parse(&two_lanes("", g)).unwrap();
        let goal = &d.planning_problem.goals[0];
        assert_eq!(goal.time, (5, 9));
        assert_eq!(goal.position, GoalPosition::Shape([150.0, 5.25]));
        assert_eq!(goal.velocity, None);
    }

    /// Each broken input gives an error naming the element and its line, never a panic.
    #[test]
    fn bad_input_is_named() {
        let ok = two_lanes("", GOAL_LANELET_4);
        let line_of = |text: &str, needle: &str| -> u32 {
            text[..text.find(needle).unwrap()].matches('\n').count() as u32 + 1
        };
        // Not well-formed.
        let e = err(&ok.replace("</lanelet>\n<lanelet id=\"2\"", "\n<lanelet id=\"2\""));
        assert_eq!(e.element, "xml");
        assert!(e.message.contains("not well-formed"), "{e}");
        // A missing attribute.
        let text = ok.replace("<lanelet id=\"3\">", "<lanelet>");
        let e = err(&text);
        assert_eq!(
            (e.element.as_str(), e.line),
            ("lanelet", line_of(&text, "<lanelet><left"))
        );
        assert!(e.message.contains("`id`"), "{e}");
        // A missing element.
        let e = err(&ok.replace("<velocity><exact>20</exact></velocity>", ""));
        assert_eq!(e.element, "initialState");
        assert!(e.message.contains("<velocity>"), "{e}");
        // Not a number.
        let e = err(&ok.replace("<x>11.42</x>", "<x>eleven</x>"));
        assert_eq!(e.element, "x");
        assert!(e.message.contains("`eleven`"), "{e}");
        // An unsupported shape.
        let poly = "<staticObstacle id=\"9\"><type>unknown</type><shape><polygon><point><x>0</x><y>0</y></point></polygon></shape>\
                    <initialState><time><exact>0</exact></time><position><point><x>80</x><y>1</y></point></position>\
                    <orientation><exact>0</exact></orientation></initialState></staticObstacle>\n";
        let e = err(&two_lanes(poly, GOAL_LANELET_4));
        assert_eq!(e.element, "polygon");
        assert!(e.message.contains("at least 3 distinct points"), "{e}");
        // Format 2018b.
        let e = err(&ok.replace("2020a", "2018b"));
        assert_eq!(e.element, "commonRoad");
        assert!(e.message.contains("2018b"), "{e}");
        // An uncertain initial state.
        let e = err(&ok.replace(
            "<orientation><exact>0</exact></orientation><velocity><exact>20</exact>",
            "<orientation><intervalStart>0</intervalStart><intervalEnd>0.1</intervalEnd></orientation><velocity><exact>20</exact>",
        ));
        assert_eq!(e.element, "orientation");
        // A time step that would overflow the arithmetic on it.
        let e = err(&ok.replace(
            "<time><exact>0</exact></time>",
            "<time><exact>-9223372036854775808</exact></time>",
        ));
        assert_eq!(e.element, "exact");
        assert!(e.message.contains("beyond the largest"), "{e}");
        // No planning problem.
        let text = ok[..ok.find("<planningProblem").unwrap()].to_string() + "</commonRoad>";
        assert!(err(&text).message.contains("no <planningProblem>"));
        // Not CommonRoad at all; empty; binary garbage.
        assert!(err("<root/>").message.contains("not <commonRoad>"));
        assert_eq!(err("").element, "xml");
        assert_eq!(err("\u{0}\u{1}<").element, "xml");
    }

    #[test]
    fn caps_are_enforced() {
        let big = " ".repeat(MAX_XML_BYTES + 1);
        assert!(err(&big).message.contains("bytes"));
        let mut many = String::new();
        for k in 0..=MAX_OBSTACLES {
            many += &format!(
                "<staticObstacle id=\"{}\"><type>unknown</type><shape><rectangle><length>1</length><width>1</width></rectangle></shape>\
                 <initialState><time><exact>0</exact></time><position><point><x>1</x><y>1</y></point></position>\
                 <orientation><exact>0</exact></orientation></initialState></staticObstacle>",
                1000 + k
            );
        }
        assert!(
            err(&two_lanes(&many, GOAL_LANELET_4))
                .message
                .contains("obstacles")
        );
    }

    #[test]
    fn several_planning_problems_are_refused_by_name() {
        let text = two_lanes("", GOAL_LANELET_4).replace(
            "</commonRoad>",
            &format!(
                "<planningProblem id=\"8\"><initialState>{}</initialState>{GOAL_LANELET_4}</planningProblem>\n</commonRoad>",
                state_xml(0, 20.0, 1.75, 0.0, 20.0)
            ),
        );
        let e = parse(&text).unwrap_err();
        assert_eq!(e.element, "planningProblem");
        assert!(e.message.contains("2 planning problems (ids 7, 8)"), "{e}");
    }
}
