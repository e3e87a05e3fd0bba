//! A short run written as MCAP and read back with the mcap crate.

use std::collections::BTreeMap;
use std::io::Cursor;

use mptrack::model::idx;
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{ClosedLoopSettings, SimResult};
use serde_json::Value;

use super::*;
use crate::pipeline::{Overrides, prepare, simulate};
use crate::scenario_file::LoadedScenario;

/// Simulated seconds of the test run: two optimizer periods and more than one
/// [`STATIC_PERIOD`], so that every rate publishes at least twice.
const TEST_DURATION: f64 = 2.5;

/// Log times are integers of nanoseconds rounded from `t 1e9` with `t` a multiple of the
/// feedback step: the rounding is at most half a nanosecond.
const LOG_TIME_TOL_NS: u64 = 1;

/// Poses and states are copied from the log rows as f64 and printed by serde_json in
/// shortest round-trip form: they come back exactly.
const EXACT: f64 = 0.0;

fn short_run() -> (Scenario, ClosedLoopSettings, SimResult) {
    let mut scenario = Scenario::evasive_lane_change();
    scenario.simulation.duration = TEST_DURATION;
    let ls = LoadedScenario {
        scenario,
        base: ".".into(),
        origin: "test".into(),
        commonroad: None,
    };
    let p = prepare(&ls, &Overrides::default()).expect("prepare");
    let (_, res) = simulate(&p, "test", false).expect("simulate");
    (ls.scenario, p.settings, res)
}

/// A validator for the JSON Schema keywords that [`schemas`] uses: `type` (one or a list),
/// `properties`, `required`, `additionalProperties: false`, `items`, `enum`, `minimum`,
/// `maximum`. Returns the first violation with its path.
fn validate(schema: &Value, v: &Value, path: &str) -> Result<(), String> {
    let type_ok = |t: &str| match t {
        "object" => v.is_object(),
        "array" => v.is_array(),
        "string" => v.is_string(),
        "boolean" => v.is_boolean(),
        "null" => v.is_null(),
        "number" => v.is_number(),
        "integer" => v.is_u64() || v.is_i64(),
        other => panic!("schema type {other} not handled"),
    };
    match &schema["type"] {
        Value::String(t) if !type_ok(t) => return Err(format!("{path}: not {t}: {v}")),
        Value::Array(ts) if !ts.iter().any(|t| type_ok(t.as_str().unwrap())) => {
            return Err(format!("{path}: not one of {ts:?}: {v}"));
        }
        _ => {}
    }
    if let Some(e) = schema.get("enum").and_then(Value::as_array)
        && !e.contains(v)
    {
        return Err(format!("{path}: {v} not in {e:?}"));
    }
    if let Some(x) = v.as_f64() {
        if let Some(lo) = schema.get("minimum").and_then(Value::as_f64)
            && x < lo
        {
            return Err(format!("{path}: {x} < {lo}"));
        }
        if let Some(hi) = schema.get("maximum").and_then(Value::as_f64)
            && x > hi
        {
            return Err(format!("{path}: {x} > {hi}"));
        }
    }
    if let (Some(obj), Some(props)) = (v.as_object(), schema.get("properties")) {
        let props = props.as_object().unwrap();
        for r in schema["required"].as_array().unwrap() {
            if !obj.contains_key(r.as_str().unwrap()) {
                return Err(format!("{path}: missing {r}"));
            }
        }
        for (k, c) in obj {
            match props.get(k) {
                Some(s) => validate(s, c, &format!("{path}.{k}"))?,
                None if schema["additionalProperties"] == Value::Bool(false) => {
                    return Err(format!("{path}: unexpected {k}"));
                }
                None => {}
            }
        }
    }
    if let (Some(items), Some(a)) = (schema.get("items"), v.as_array()) {
        for (i, c) in a.iter().enumerate() {
            validate(items, c, &format!("{path}[{i}]"))?;
        }
    }
    Ok(())
}

#[test]
fn a_short_run_reads_back_with_its_channels_counts_and_schemas() {
    let (sc, settings, res) = short_run();
    let n = res.log.len();
    assert!(n > 0);
    let (cursor, written) =
        write_to(Cursor::new(Vec::new()), &sc, &settings, &res).expect("write the MCAP");
    let buf = cursor.into_inner();

    let summary = mcap::read::Summary::read(&buf)
        .expect("read the summary")
        .expect("a summary section");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, written);
    assert_eq!(stats.metadata_count, 1);
    let mut topics: Vec<(String, String)> = summary
        .channels
        .values()
        .map(|c| {
            assert_eq!(c.message_encoding, "json", "{}", c.topic);
            let s = c.schema.as_ref().expect("a schema");
            assert_eq!(s.encoding, "jsonschema", "{}", c.topic);
            (c.topic.clone(), s.name.clone())
        })
        .collect();
    topics.sort();
    let mut expected: Vec<(String, String)> = TOPICS
        .iter()
        .map(|(t, s)| (t.to_string(), s.to_string()))
        .collect();
    expected.sort();
    assert_eq!(topics, expected);

    let dt = settings.feedback.dt;
    let every = |period: f64| n.div_ceil(stride(period, dt)) as u64;
    let want: BTreeMap<&str, u64> = TOPICS
        .iter()
        .map(|(t, _)| {
            let count = match *t {
                TOPIC_ROAD | TOPIC_REFERENCE => every(STATIC_PERIOD),
                TOPIC_NOMINAL | TOPIC_ACTUAL => every(TRAIL_PERIOD),
                _ => n as u64,
            };
            (*t, count)
        })
        .collect();
    assert!(want[TOPIC_ROAD] >= 2 && want[TOPIC_ACTUAL] > want[TOPIC_ROAD]);

    let mut count: BTreeMap<String, u64> = BTreeMap::new();
    let mut last_time: BTreeMap<String, u64> = BTreeMap::new();
    let mut file_order_time = 0;
    let t0 = res.log[0].t;
    for m in mcap::MessageStream::new(&buf).expect("a message stream") {
        let m = m.expect("a message");
        let topic = m.channel.topic.clone();
        let k = count.entry(topic.clone()).or_default();
        assert_eq!(u64::from(m.sequence), *k, "{topic}: sequence");
        *k += 1;
        assert!(m.log_time >= file_order_time, "{topic}: time goes back");
        file_order_time = m.log_time;
        if let Some(prev) = last_time.insert(topic.clone(), m.log_time) {
            assert!(m.log_time > prev, "{topic}: log time not increasing");
        }
        assert_eq!(m.publish_time, m.log_time);
        let v: Value = serde_json::from_slice(&m.data)
            .unwrap_or_else(|e| panic!("{topic}: message is not JSON: {e}"));
        let schema: Value = serde_json::from_slice(&m.channel.schema.as_ref().unwrap().data)
            .expect("the schema is JSON");
        validate(&schema, &v, &topic).unwrap();
        // Spot checks of content against the log row of the message's time.
        let row_index = ((m.log_time as f64 * 1e-9 - (t0 - t0.min(0.0))) / dt).round() as usize;
        let row = &res.log[row_index];
        match topic.as_str() {
            TOPIC_STATE => {
                assert!(m.log_time.abs_diff(log_time_ns(row.t, t0)) <= LOG_TIME_TOL_NS);
                assert!((v["t"].as_f64().unwrap() - row.t).abs() <= EXACT);
                assert!((v["ref_y"].as_f64().unwrap() - row.reference[idx::Y]).abs() <= EXACT);
                assert!((v["est_v"].as_f64().unwrap() - row.est[idx::V]).abs() <= EXACT);
            }
            TOPIC_INPUTS => {
                assert!((v["delta_cmd"].as_f64().unwrap() - row.u_cmd[0]).abs() <= EXACT);
                assert_eq!(v["saturated"], Value::Bool(row.saturated));
            }
            TOPIC_ERRORS => {
                assert!((v["e_lat"].as_f64().unwrap() - row.err.lat).abs() <= EXACT);
            }
            TOPIC_SOLVER => {
                assert_eq!(v["status"], row.status.as_str());
                assert_eq!(
                    v["qp_iterations"].as_u64(),
                    row.qp.map(|q| q.iterations as u64)
                );
            }
            TOPIC_TF => {
                assert_eq!(v["child_frame_id"], "host");
                assert!(
                    (v["translation"]["x"].as_f64().unwrap() - row.plant[idx::S]).abs() <= EXACT
                );
            }
            TOPIC_ACTUAL => {
                let poses = v["poses"].as_array().unwrap();
                assert_eq!(poses.len(), row_index / stride(TRAIL_PERIOD, dt) + 1);
                let p = &poses.last().unwrap()["position"];
                assert!((p["y"].as_f64().unwrap() - row.plant[idx::Y]).abs() <= EXACT);
            }
            TOPIC_VEHICLES => {
                let ids: Vec<&str> = v["entities"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|e| e["id"].as_str().unwrap())
                    .collect();
                assert_eq!(ids, ["host", "actor/van", "actor/car"]);
            }
            TOPIC_ROAD => {
                let lines = v["entities"][0]["lines"].as_array().unwrap();
                assert_eq!(lines.len(), sc.road.as_ref().unwrap().lanes + 1);
            }
            _ => {}
        }
    }
    let count: BTreeMap<&str, u64> = count.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    assert_eq!(count, want);
    assert_eq!(count.values().sum::<u64>(), written);
}

/// The yaw quaternion turns the x axis to `(cos yaw, sin yaw, 0)`: its rotation matrix's
/// first column `(1 - 2(y^2 + z^2), 2(xy + zw), 2(xz - yw))`.
#[test]
fn yaw_quaternion_rotates_x_to_the_heading() {
    /// A few ulps of the trigonometric identities.
    const TOL: f64 = 1e-15;
    for yaw in [-3.0, -0.4, 0.0, 0.3, 1.5, 3.1] {
        let q = Quaternion::yaw(yaw);
        let col = [
            1.0 - 2.0 * (q.y * q.y + q.z * q.z),
            2.0 * (q.x * q.y + q.z * q.w),
            2.0 * (q.x * q.z - q.y * q.w),
        ];
        assert!((col[0] - yaw.cos()).abs() <= TOL, "{yaw}");
        assert!((col[1] - yaw.sin()).abs() <= TOL, "{yaw}");
        assert!(col[2].abs() <= TOL, "{yaw}");
        let norm = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
        assert!((norm - 1.0).abs() <= TOL);
    }
}

#[test]
fn log_time_starts_at_zero_for_negative_start_times() {
    assert_eq!(log_time_ns(1.5, 0.0), 1_500_000_000);
    assert_eq!(log_time_ns(-2.0, -2.0), 0);
    assert_eq!(log_time_ns(-1.0, -2.0), 1_000_000_000);
    assert_eq!(Time::of(2_000_000_001).sec, 2);
    assert_eq!(Time::of(2_000_000_001).nsec, 1);
}

#[test]
fn strides_follow_the_periods() {
    assert_eq!(stride(TRAIL_PERIOD, 0.02), 5);
    assert_eq!(stride(STATIC_PERIOD, 0.02), 50);
    assert_eq!(stride(TRAIL_PERIOD, 0.5), 1);
}

/// docs/foxglove.md documents every topic, and the layout names only topics of the log.
#[test]
fn the_docs_and_the_layout_name_the_topics() {
    let doc = include_str!("../../../../docs/foxglove.md");
    for (topic, schema) in TOPICS {
        assert!(
            doc.contains(&format!("| `{topic}` | `{schema}` |")),
            "docs/foxglove.md: no row for {topic}"
        );
    }
    let layout: Value = serde_json::from_str(include_str!("../../../../docs/foxglove_layout.json"))
        .expect("docs/foxglove_layout.json is JSON");
    let mut named = Vec::new();
    for (id, config) in layout["configById"].as_object().expect("configById") {
        if let Some(topics) = config.get("topics").and_then(Value::as_object) {
            named.extend(topics.keys().cloned());
        }
        for p in config
            .get("paths")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            named.push(p["value"].as_str().expect("a path").to_string());
        }
        if let Some(p) = config.get("topicPath").and_then(Value::as_str) {
            named.push(p.to_string());
        }
        assert!(id.contains('!'), "{id}: panel ids are Type!name");
    }
    assert!(named.len() >= 8);
    for path in named {
        let (topic, field) = path.split_once('.').unwrap_or((path.as_str(), ""));
        assert!(
            TOPICS.iter().any(|(t, _)| *t == topic),
            "layout names {topic}, not a topic of run.mcap"
        );
        if !field.is_empty() {
            assert!(
                LOG_COLUMNS.contains(&field),
                "layout plots {path}: {field} is not a log column"
            );
        }
    }
}

/// The validator of these tests rejects what the schemas forbid.
#[test]
fn the_test_validator_rejects_bad_messages() {
    let tf = schemas::frame_transform();
    let good = serde_json::to_value(FrameTransform {
        timestamp: Time::of(1),
        parent_frame_id: FRAME_WORLD,
        child_frame_id: FRAME_HOST,
        translation: Vector3::new(1.0, 2.0, 0.0),
        rotation: Quaternion::yaw(0.5),
    })
    .unwrap();
    validate(&tf, &good, "tf").unwrap();
    let mut missing = good.clone();
    missing.as_object_mut().unwrap().remove("rotation");
    assert!(validate(&tf, &missing, "tf").is_err());
    let mut extra = good.clone();
    extra["translation"]["w"] = Value::from(1.0);
    assert!(validate(&tf, &extra, "tf").is_err());
    let mut negative = good;
    negative["timestamp"]["sec"] = Value::from(-1);
    assert!(validate(&tf, &negative, "tf").is_err());
}

/// Radius of the curved test road \[m\].
const ARC_RADIUS: f64 = 200.0;

/// Positions on an arc are closed-form sines and cosines of `s / R` at 200 m from the
/// centre: exact to about 1e-13 m; a micron leaves room for the line's own evaluation.
const CIRCLE_TOL: f64 = 1e-6;

/// A run of 2 s at 20 m/s along the centre of lane 0 of a left arc of radius
/// [`ARC_RADIUS`] from the origin (heading 0), with a parked actor at station 120 m.
fn arc_run() -> (Scenario, ClosedLoopSettings, SimResult) {
    use mptrack::model::State;
    use mptrack_sim::road::{Actor, RoadParams, RoadSegment};
    let road = RoadParams {
        segments: vec![RoadSegment::arc(400.0, 1.0 / ARC_RADIUS)],
        ..RoadParams::default()
    };
    let line = road.reference_line();
    let mut sc = Scenario::evasive_lane_change();
    sc.actors = vec![Actor::new("parked", 120.0, 5.25, 0.0)];
    sc.road = Some(road);
    let settings = ClosedLoopSettings::default();
    let dt = settings.feedback.dt;
    let log = (0..100)
        .map(|k| {
            let t = k as f64 * dt;
            let (x, y, theta) = line.pose_to_world(60.0 + 20.0 * t, 1.75, 0.0);
            let st = State::new(x, y, theta, 0.0, 20.0, 0.0);
            mptrack_sim::sim::LogRow {
                t,
                plant: st,
                est: st,
                nom: st,
                reference: st,
                u_ff: Default::default(),
                u_fb: Default::default(),
                u_cmd: Default::default(),
                err: Default::default(),
                saturated: false,
                status: StepStatus::Tracking,
                qp: None,
                reset: false,
            }
        })
        .collect::<Vec<_>>();
    let res = SimResult {
        solve_time_us: vec![None; log.len()],
        log,
        metrics: Default::default(),
        wall_time: Duration::ZERO,
    };
    (sc, settings, res)
}

/// The world point at station `s`, offset `y` of the test arc: the centre `(0, R)` plus
/// `(R - y) (sin(s/R), -cos(s/R))`.
fn on_arc(s: f64, y: f64) -> (f64, f64) {
    let a = s / ARC_RADIUS;
    (
        (ARC_RADIUS - y) * a.sin(),
        ARC_RADIUS - (ARC_RADIUS - y) * a.cos(),
    )
}

#[test]
fn a_curved_road_is_drawn_along_its_arc_with_the_actors_on_it() {
    let (sc, settings, res) = arc_run();
    let (cursor, _) = write_to(Cursor::new(Vec::new()), &sc, &settings, &res).expect("write");
    let buf = cursor.into_inner();
    let road = sc.road.as_ref().unwrap();
    let mut checked = 0;
    for m in mcap::MessageStream::new(&buf).expect("a stream") {
        let m = m.expect("a message");
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        if m.channel.topic == TOPIC_ROAD {
            let lines = v["entities"][0]["lines"].as_array().unwrap();
            assert_eq!(lines.len(), road.lanes + 1);
            for (i, l) in lines.iter().enumerate() {
                let offset = i as f64 * road.lane_width;
                let pts = l["points"].as_array().unwrap();
                for p in pts {
                    let (x, y) = (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
                    let r = x.hypot(y - ARC_RADIUS);
                    assert!(
                        (r - (ARC_RADIUS - offset)).abs() <= CIRCLE_TOL,
                        "line {i}: r {r}"
                    );
                }
                // From ROAD_MARGIN before the first station of the run (60 m) to
                // ROAD_MARGIN after the last (60 + 20 * 1.98 m).
                let station = |p: &Value| {
                    let (x, y) = (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap());
                    ARC_RADIUS * x.atan2(ARC_RADIUS - y)
                };
                let last_s = 60.0 + 20.0 * 99.0 * settings.feedback.dt;
                assert!((station(&pts[0]) - (60.0 - ROAD_MARGIN)).abs() <= CIRCLE_TOL);
                assert!(
                    (station(pts.last().unwrap()) - (last_s + ROAD_MARGIN)).abs() <= CIRCLE_TOL
                );
            }
            checked += 1;
        }
        if m.channel.topic == TOPIC_VEHICLES {
            let cube = &v["entities"][1]["cubes"][0]["pose"];
            let (x, y) = on_arc(120.0, 5.25);
            assert!((cube["position"]["x"].as_f64().unwrap() - x).abs() <= CIRCLE_TOL);
            assert!((cube["position"]["y"].as_f64().unwrap() - y).abs() <= CIRCLE_TOL);
            // The actor heads along the arc: yaw s / R, so q_z = sin(s / 2R).
            let qz = (0.5 * 120.0 / ARC_RADIUS).sin();
            assert!((cube["orientation"]["z"].as_f64().unwrap() - qz).abs() <= CIRCLE_TOL);
            checked += 1;
        }
    }
    assert!(checked > 100);
}
