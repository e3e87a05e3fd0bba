//! `run --mcap`: the closed loop as an MCAP file for Foxglove (`DIR/run.mcap`,
//! docs/foxglove.md).
//!
//! Every message is JSON (message encoding `json`) with a JSON schema (schema encoding
//! `jsonschema`, see [`schemas`]); chunks are zstd-compressed. The scene is in frame
//! `world`, the model's inertial frame: `x = s`, `y = y` (m), `z` up, yaw `theta` (rad).
//!
//! # Log time
//!
//! The log time (and publish time, and every `timestamp`) of a message is the simulation
//! time `t` of its feedback step in nanoseconds since `t = 0`, so Foxglove shows the run
//! at the start of the Unix epoch (1970-01-01 00:00:00 UTC + `t`). A run whose reference
//! starts at a negative time is shifted by its start time `t_0`, so that its first step
//! is at 0 ns: `log_time = round((t - min(0, t_0)) 1e9)`.
//!
//! # Rates
//!
//! Per feedback step (one message per log.csv row): the vehicles, the host transform, the
//! state, inputs, errors and solver status. Every [`TRAIL_PERIOD`]: the actual and nominal
//! paths driven so far. Every [`STATIC_PERIOD`]: the road and the reference path, which do
//! not change, repeated so that a seek finds one close by.

mod schemas;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use mptrack::control::StepStatus;
use mptrack::model::{State, idx};
use mptrack_sim::road::{HostParams, ReferenceLine};
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{ClosedLoopSettings, LOG_COLUMNS, LogRow, SimResult};
use serde::Serialize;
use serde_json::{Map, Value};

/// File name of the log in the output folder.
pub const FILE_NAME: &str = "run.mcap";

/// The road: `foxglove.SceneUpdate`, entity `road`, its edges and lane lines.
pub const TOPIC_ROAD: &str = "/mptrack/scene/road";
/// The host and the actors: `foxglove.SceneUpdate`, entities `host` and `actor/<name>`.
pub const TOPIC_VEHICLES: &str = "/mptrack/scene/vehicles";
/// `world` to `host` (the plant's rear axle): `foxglove.FrameTransform`.
pub const TOPIC_TF: &str = "/mptrack/tf";
/// The reference over the run: `foxglove.PosesInFrame`.
pub const TOPIC_REFERENCE: &str = "/mptrack/path/reference";
/// The nominal state of each step so far: `foxglove.PosesInFrame`.
pub const TOPIC_NOMINAL: &str = "/mptrack/path/nominal";
/// The plant's path so far: `foxglove.PosesInFrame`.
pub const TOPIC_ACTUAL: &str = "/mptrack/path/actual";
/// Plant, filtered, nominal and reference states: `mptrack.State`.
pub const TOPIC_STATE: &str = "/mptrack/state";
/// Feedforward, feedback and applied inputs: `mptrack.Inputs`.
pub const TOPIC_INPUTS: &str = "/mptrack/inputs";
/// Path-frame errors against the reference: `mptrack.Errors`.
pub const TOPIC_ERRORS: &str = "/mptrack/errors";
/// The controller's step status and the QP's report: `mptrack.SolverStatus`.
pub const TOPIC_SOLVER: &str = "/mptrack/solver";

/// Period of the trail messages (actual and nominal paths) \[s\] of simulation time.
pub const TRAIL_PERIOD: f64 = 0.1;
/// Period of the messages that do not change (road, reference) \[s\].
pub const STATIC_PERIOD: f64 = 1.0;

/// How far the drawn road reaches beyond the first and last station of the run \[m\].
const ROAD_MARGIN: f64 = 50.0;
/// Sampling step of the road lines along the reference line \[m\]: a chord of 2 m is
/// `R - sqrt(R^2 - 1)` = 5 mm off an arc of radius `R` = 100 m.
const ROAD_STEP: f64 = 2.0;
/// Height of the vehicle boxes \[m\] (the scenario gives only length and width).
const VEHICLE_HEIGHT: f64 = 1.5;
/// Height of the paths above the road plane \[m\], so they are drawn over the lane lines.
const PATH_Z: f64 = 0.05;

const FRAME_WORLD: &str = "world";
const FRAME_HOST: &str = "host";

/// What [`write`] wrote.
#[derive(Debug, Clone, Copy)]
pub struct Written {
    /// File size \[bytes\].
    pub bytes: u64,
    /// Messages over all channels.
    pub messages: u64,
    /// Wall-clock time of the writing.
    pub elapsed: Duration,
}

/// Writes the run as MCAP to `path`.
pub fn write(
    path: &Path,
    scenario: &Scenario,
    settings: &ClosedLoopSettings,
    res: &SimResult,
) -> Result<Written> {
    let start = Instant::now();
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let (w, messages) = write_to(BufWriter::new(file), scenario, settings, res)
        .with_context(|| format!("writing {}", path.display()))?;
    let file = w
        .into_inner()
        .map_err(|e| e.into_error())
        .with_context(|| format!("writing {}", path.display()))?;
    let bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
    Ok(Written {
        bytes,
        messages,
        elapsed: start.elapsed(),
    })
}

/// The topics in the order they are added, with their schema names.
pub const TOPICS: [(&str, &str); 10] = [
    (TOPIC_ROAD, "foxglove.SceneUpdate"),
    (TOPIC_VEHICLES, "foxglove.SceneUpdate"),
    (TOPIC_TF, "foxglove.FrameTransform"),
    (TOPIC_REFERENCE, "foxglove.PosesInFrame"),
    (TOPIC_NOMINAL, "foxglove.PosesInFrame"),
    (TOPIC_ACTUAL, "foxglove.PosesInFrame"),
    (TOPIC_STATE, "mptrack.State"),
    (TOPIC_INPUTS, "mptrack.Inputs"),
    (TOPIC_ERRORS, "mptrack.Errors"),
    (TOPIC_SOLVER, "mptrack.SolverStatus"),
];

/// The row stride of a message of period `period` \[s\] for log rows `dt` \[s\] apart: it
/// is published at every `max(1, round(period / dt))`-th row from the first.
pub fn stride(period: f64, dt: f64) -> usize {
    ((period / dt).round() as usize).max(1)
}

/// Log time \[ns\] of simulation time `t` (see the module doc).
pub fn log_time_ns(t: f64, t0: f64) -> u64 {
    ((t - t0.min(0.0)) * 1e9).round().max(0.0) as u64
}

/// Writes the MCAP into `w`; returns the writer and the message count.
pub fn write_to<W: Write + Seek>(
    w: W,
    scenario: &Scenario,
    settings: &ClosedLoopSettings,
    res: &SimResult,
) -> Result<(W, u64)> {
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(format!("mptrack {} (mcap-rs)", env!("CARGO_PKG_VERSION")));
    let mut log = Log {
        w: opts.create(w)?,
        buf: Vec::new(),
        messages: 0,
    };
    let log_rows = &res.log;
    let t0 = log_rows.first().map_or(0.0, |r| r.t);
    write_metadata(&mut log.w, scenario, settings, t0)?;

    let mut road_ch = scenario
        .road
        .as_ref()
        .map(|_| log.channel(TOPIC_ROAD))
        .transpose()?;
    let mut vehicles_ch = log.channel(TOPIC_VEHICLES)?;
    let mut tf_ch = log.channel(TOPIC_TF)?;
    let mut ref_ch = log.channel(TOPIC_REFERENCE)?;
    let mut nom_ch = log.channel(TOPIC_NOMINAL)?;
    let mut act_ch = log.channel(TOPIC_ACTUAL)?;
    let mut state_ch = log.channel(TOPIC_STATE)?;
    let mut inputs_ch = log.channel(TOPIC_INPUTS)?;
    let mut errors_ch = log.channel(TOPIC_ERRORS)?;
    let mut solver_ch = log.channel(TOPIC_SOLVER)?;
    let (state_cols, input_cols, error_cols) = column_groups();

    let dt = settings.feedback.dt;
    let trail = stride(TRAIL_PERIOD, dt);
    let fixed = stride(STATIC_PERIOD, dt);
    let host = scenario
        .host
        .unwrap_or_else(|| HostParams::new([0.0, 0.0, 0.0, 0.0]));
    let line = scenario
        .road
        .as_ref()
        .map_or_else(ReferenceLine::default, |r| r.reference_line());
    let road_lines = scenario.road.as_ref().map(|road| {
        let (s_lo, s_hi) = station_range(&line, log_rows);
        road.boundary_polylines(s_lo - ROAD_MARGIN, s_hi + ROAD_MARGIN, ROAD_STEP)
    });
    let reference_path: Vec<Pose> = trail_rows(log_rows, trail)
        .map(|r| pose_of(&r.reference, PATH_Z))
        .collect();
    let mut nominal_path = Vec::new();
    let mut actual_path = Vec::new();

    for (k, row) in log_rows.iter().enumerate() {
        let ns = log_time_ns(row.t, t0);
        let stamp = Time::of(ns);
        if k % fixed == 0 {
            if let (Some(ch), Some(lines)) = (road_ch.as_mut(), road_lines.as_ref()) {
                log.put(ch, ns, &road_update(stamp, lines))?;
            }
            log.put(
                &mut ref_ch,
                ns,
                &PosesInFrame {
                    timestamp: stamp,
                    frame_id: FRAME_WORLD,
                    poses: &reference_path,
                },
            )?;
        }
        if k % trail == 0 {
            nominal_path.push(pose_of(&row.nom, PATH_Z));
            actual_path.push(pose_of(&row.plant, PATH_Z));
            for (ch, path) in [(&mut nom_ch, &nominal_path), (&mut act_ch, &actual_path)] {
                log.put(
                    ch,
                    ns,
                    &PosesInFrame {
                        timestamp: stamp,
                        frame_id: FRAME_WORLD,
                        poses: path,
                    },
                )?;
            }
        }
        log.put(
            &mut vehicles_ch,
            ns,
            &vehicles_update(stamp, row, &host, &line, scenario),
        )?;
        let x = &row.plant;
        log.put(
            &mut tf_ch,
            ns,
            &FrameTransform {
                timestamp: stamp,
                parent_frame_id: FRAME_WORLD,
                child_frame_id: FRAME_HOST,
                translation: Vector3::new(x[idx::S], x[idx::Y], 0.0),
                rotation: Quaternion::yaw(x[idx::THETA]),
            },
        )?;
        let values = row.values();
        let by_name = |names: &[&str]| -> Map<String, Value> {
            names
                .iter()
                .map(|n| {
                    let j = LOG_COLUMNS
                        .iter()
                        .position(|c| c == n)
                        .expect("a log column");
                    (n.to_string(), finite_or_null(values[j]))
                })
                .collect()
        };
        log.put(&mut state_ch, ns, &by_name(&state_cols))?;
        let mut inputs = by_name(&input_cols);
        inputs.insert("saturated".into(), Value::Bool(row.saturated));
        log.put(&mut inputs_ch, ns, &inputs)?;
        log.put(&mut errors_ch, ns, &by_name(&error_cols))?;
        let solve_us = res.solve_time_us.get(k).copied().flatten();
        log.put(&mut solver_ch, ns, &solver_message(row, solve_us))?;
    }
    log.w.finish()?;
    let messages = log.messages;
    Ok((log.w.into_inner(), messages))
}

/// The JSON schema of a schema name of [`TOPICS`].
fn schema_of(name: &str) -> Value {
    let (state_cols, input_cols, error_cols) = column_groups();
    match name {
        "foxglove.SceneUpdate" => schemas::scene_update(),
        "foxglove.FrameTransform" => schemas::frame_transform(),
        "foxglove.PosesInFrame" => schemas::poses_in_frame(),
        "mptrack.State" => schemas::state(&state_cols),
        "mptrack.Inputs" => schemas::inputs(&input_cols),
        "mptrack.Errors" => schemas::errors(&error_cols),
        "mptrack.SolverStatus" => schemas::solver_status(),
        other => unreachable!("no schema {other}"),
    }
}

/// The log columns of the state, inputs and errors channels, each with `t` first.
fn column_groups() -> (Vec<&'static str>, Vec<&'static str>, Vec<&'static str>) {
    let with_t = |range: std::ops::Range<usize>| {
        std::iter::once(LOG_COLUMNS[0])
            .chain(LOG_COLUMNS[range].iter().copied())
            .collect::<Vec<_>>()
    };
    // t | 4 states of 6 | 6 inputs | 4 errors ([`mptrack_sim::sim::LOG_COLUMNS`]).
    let u = 1 + 4 * mptrack::model::NX;
    (
        with_t(1..u),
        with_t(u..u + 6),
        with_t(u + 6..LOG_COLUMNS.len()),
    )
}

fn finite_or_null(v: f64) -> Value {
    if v.is_finite() {
        Value::from(v)
    } else {
        Value::Null
    }
}

/// The rows `0, stride, 2 stride, ...` and the last row.
fn trail_rows(rows: &[LogRow], stride: usize) -> impl Iterator<Item = &LogRow> {
    let last = rows.len().checked_sub(1).filter(|l| l % stride != 0);
    rows.iter().step_by(stride).chain(last.map(|l| &rows[l]))
}

/// Smallest and largest station along the road's reference line of the plant and the
/// reference positions over the run \[m\].
fn station_range(line: &ReferenceLine, rows: &[LogRow]) -> (f64, f64) {
    rows.iter()
        .flat_map(|r| [&r.plant, &r.reference])
        .map(|x| line.to_frenet(x[idx::S], x[idx::Y]).0)
        .filter(|s| s.is_finite())
        .fold(None, |acc: Option<(f64, f64)>, s| {
            Some(acc.map_or((s, s), |(lo, hi)| (lo.min(s), hi.max(s))))
        })
        .unwrap_or((0.0, 0.0))
}

fn write_metadata<W: Write + Seek>(
    w: &mut mcap::Writer<W>,
    scenario: &Scenario,
    settings: &ClosedLoopSettings,
    t0: f64,
) -> Result<()> {
    let mut m = BTreeMap::new();
    m.insert(
        "scenario".to_string(),
        scenario.name.clone().unwrap_or_default(),
    );
    m.insert("seed".into(), settings.simulation.seed.to_string());
    m.insert("solver".into(), settings.optimizer.solver.as_str().into());
    m.insert(
        "scheme".into(),
        serde_json::to_value(settings.controller.scheme)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default(),
    );
    m.insert("feedback_dt_s".into(), settings.feedback.dt.to_string());
    m.insert("t0_s".into(), t0.to_string());
    m.insert(
        "log_time".into(),
        "simulation time in ns since t = 0 (shifted by t0 when t0 < 0)".into(),
    );
    m.insert(
        "frame".into(),
        "world: x = s, y = y [m], z up; yaw theta [rad]".into(),
    );
    w.write_metadata(&mcap::records::Metadata {
        name: "mptrack.run".into(),
        metadata: m,
    })?;
    Ok(())
}

/// An MCAP writer with one serialization buffer.
struct Log<W: Write + Seek> {
    w: mcap::Writer<W>,
    buf: Vec<u8>,
    messages: u64,
}

/// A channel and its next sequence number.
struct Channel {
    id: u16,
    sequence: u32,
}

impl<W: Write + Seek> Log<W> {
    /// Adds `topic` with its schema of [`TOPICS`].
    fn channel(&mut self, topic: &str) -> Result<Channel> {
        let (_, schema_name) = TOPICS
            .iter()
            .find(|(t, _)| *t == topic)
            .expect("a topic of TOPICS");
        let data = serde_json::to_vec(&schema_of(schema_name))?;
        let schema_id = self.w.add_schema(schema_name, "jsonschema", &data)?;
        let id = self
            .w
            .add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        Ok(Channel { id, sequence: 0 })
    }

    fn put<T: Serialize>(&mut self, ch: &mut Channel, log_time: u64, msg: &T) -> Result<()> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg)?;
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch.id,
                sequence: ch.sequence,
                log_time,
                publish_time: log_time,
            },
            &self.buf,
        )?;
        ch.sequence += 1;
        self.messages += 1;
        Ok(())
    }
}

fn solver_message(row: &LogRow, solve_time_us: Option<f64>) -> Value {
    let (fallback, short_by) = match row.status {
        StepStatus::KeptNominal { .. } => (Some(false), None),
        StepStatus::ReferenceFallback { .. } => (Some(true), None),
        StepStatus::ReferenceTooShort { short_by, fallback } => (Some(fallback), Some(short_by)),
        StepStatus::OptimizerError { fallback }
        | StepStatus::DeadlineMissed { fallback, .. }
        | StepStatus::InjectedFailure { fallback } => (Some(fallback), None),
        _ => (None, None),
    };
    serde_json::json!({
        "t": finite_or_null(row.t),
        "status": row.status.as_str(),
        "fallback": fallback,
        "short_by": short_by.map(finite_or_null),
        "qp_status": row.qp.map(|q| q.status.as_str()),
        "qp_iterations": row.qp.map(|q| q.iterations),
        "qp_objective": row.qp.map(|q| finite_or_null(q.objective)),
        "solve_time_us": solve_time_us.map(finite_or_null),
        "reset": row.reset,
    })
}

// ---------------------------------------------------------------------------------------
// Foxglove messages (JSON encoding; field meanings in `schemas`)
// ---------------------------------------------------------------------------------------

/// `time`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, Serialize)]
struct Time {
    sec: u32,
    nsec: u32,
}

impl Time {
    fn of(ns: u64) -> Self {
        Self {
            sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `duration`; zero: an entity stays until it is replaced.
#[derive(Debug, Clone, Copy, Serialize)]
struct Lifetime {
    sec: i32,
    nsec: u32,
}

const FOREVER: Lifetime = Lifetime { sec: 0, nsec: 0 };

#[derive(Debug, Clone, Copy, Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

impl Vector3 {
    fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

impl Quaternion {
    /// A rotation by `yaw` \[rad\] about `z`: `(0, 0, sin(yaw/2), cos(yaw/2))`.
    fn yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

const IDENTITY: Pose = Pose {
    position: Vector3 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    },
    orientation: Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    },
};

/// The rear-axle pose of a model state at height `z`.
fn pose_of(x: &State, z: f64) -> Pose {
    Pose {
        position: Vector3::new(x[idx::S], x[idx::Y], z),
        orientation: Quaternion::yaw(x[idx::THETA]),
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

const HOST_COLOR: Color = Color {
    r: 0.12,
    g: 0.47,
    b: 0.71,
    a: 0.9,
};
const ACTOR_COLOR: Color = Color {
    r: 1.0,
    g: 0.5,
    b: 0.05,
    a: 0.9,
};
const EDGE_COLOR: Color = Color {
    r: 0.95,
    g: 0.95,
    b: 0.95,
    a: 1.0,
};
const LANE_COLOR: Color = Color {
    r: 0.6,
    g: 0.6,
    b: 0.6,
    a: 1.0,
};

#[derive(Debug, Serialize)]
struct CubePrimitive {
    pose: Pose,
    size: Vector3,
    color: Color,
}

/// `LINE_STRIP` of `foxglove.LineType`.
const LINE_STRIP: u8 = 0;

#[derive(Debug, Serialize)]
struct LinePrimitive {
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Vector3>,
    color: Color,
    /// Per-point colors: unused.
    colors: [Color; 0],
    /// Indices: unused.
    indices: [u32; 0],
}

#[derive(Debug, Serialize)]
struct TextPrimitive {
    pose: Pose,
    billboard: bool,
    font_size: f64,
    scale_invariant: bool,
    color: Color,
    text: String,
}

/// A primitive array this log does not use: always `[]`.
type Unused = [(); 0];

#[derive(Debug, Serialize)]
struct SceneEntity {
    timestamp: Time,
    frame_id: &'static str,
    id: String,
    lifetime: Lifetime,
    frame_locked: bool,
    metadata: Unused,
    arrows: Unused,
    cubes: Vec<CubePrimitive>,
    spheres: Unused,
    cylinders: Unused,
    lines: Vec<LinePrimitive>,
    triangles: Unused,
    texts: Vec<TextPrimitive>,
    models: Unused,
}

impl SceneEntity {
    fn new(timestamp: Time, id: String) -> Self {
        Self {
            timestamp,
            frame_id: FRAME_WORLD,
            id,
            lifetime: FOREVER,
            frame_locked: false,
            metadata: [],
            arrows: [],
            cubes: Vec::new(),
            spheres: [],
            cylinders: [],
            lines: Vec::new(),
            triangles: [],
            texts: Vec::new(),
            models: [],
        }
    }
}

#[derive(Debug, Serialize)]
struct SceneUpdate {
    deletions: Unused,
    entities: Vec<SceneEntity>,
}

#[derive(Debug, Serialize)]
struct FrameTransform {
    timestamp: Time,
    parent_frame_id: &'static str,
    child_frame_id: &'static str,
    translation: Vector3,
    rotation: Quaternion,
}

#[derive(Debug, Serialize)]
struct PosesInFrame<'a> {
    timestamp: Time,
    frame_id: &'static str,
    poses: &'a [Pose],
}

/// Road edges (the first and last polyline) 0.2 m wide, lane lines 0.12 m.
fn road_update(stamp: Time, lines: &[Vec<(f64, f64)>]) -> SceneUpdate {
    let mut e = SceneEntity::new(stamp, "road".into());
    let last = lines.len().saturating_sub(1);
    e.lines = lines
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let edge = i == 0 || i == last;
            LinePrimitive {
                kind: LINE_STRIP,
                pose: IDENTITY,
                thickness: if edge { 0.2 } else { 0.12 },
                scale_invariant: false,
                points: l.iter().map(|&(x, y)| Vector3::new(x, y, 0.0)).collect(),
                color: if edge { EDGE_COLOR } else { LANE_COLOR },
                colors: [],
                indices: [],
            }
        })
        .collect();
    SceneUpdate {
        deletions: [],
        entities: vec![e],
    }
}

/// A box of footprint `fp` and [`VEHICLE_HEIGHT`], standing on the road.
fn footprint_entity(
    stamp: Time,
    id: String,
    fp: &mptrack_sim::road::Footprint,
    color: Color,
    label: Option<&str>,
) -> SceneEntity {
    let mut e = SceneEntity::new(stamp, id);
    let (cx, cy) = fp.center;
    e.cubes.push(CubePrimitive {
        pose: Pose {
            position: Vector3::new(cx, cy, 0.5 * VEHICLE_HEIGHT),
            orientation: Quaternion::yaw(fp.heading),
        },
        size: Vector3::new(fp.length, fp.width, VEHICLE_HEIGHT),
        color,
    });
    if let Some(text) = label {
        e.texts.push(TextPrimitive {
            pose: Pose {
                position: Vector3::new(cx, cy, VEHICLE_HEIGHT + 0.5),
                orientation: IDENTITY.orientation,
            },
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: EDGE_COLOR,
            text: text.to_string(),
        });
    }
    e
}

/// The host at the plant's state and each actor at `t` (world footprints; `line` is the
/// road's reference line, which the actors' lane-following motion needs).
fn vehicles_update(
    stamp: Time,
    row: &LogRow,
    host: &HostParams,
    line: &ReferenceLine,
    sc: &Scenario,
) -> SceneUpdate {
    let mut entities = vec![footprint_entity(
        stamp,
        "host".into(),
        &host.footprint(&row.plant),
        HOST_COLOR,
        None,
    )];
    entities.extend(sc.actors.iter().map(|a| {
        footprint_entity(
            stamp,
            format!("actor/{}", a.name),
            &a.footprint_at(line, row.t),
            ACTOR_COLOR,
            Some(&a.name),
        )
    }));
    SceneUpdate {
        deletions: [],
        entities,
    }
}

#[cfg(test)]
mod tests;
