//! The bad-input battery of issue 20: every key of `docs/scenario.md`, given NaN, +inf,
//! -inf, a value outside its documented range and (arrays) a wrong length, must make
//! `mptrack run` fail with a non-zero status, no panic, and the key's path in the message.
//!
//! [`KEYS`] is the list of keys; [`the_key_list_matches_docs_scenario_md`] reads the doc's
//! key tables and fails when a key is documented but missing here (or listed here but no
//! longer documented), so the two cannot drift.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Output};

use toml::Value;

/// How a key is written and what is bad for it.
#[derive(Clone, Copy)]
enum Kind {
    /// A number: NaN, +inf, -inf and the listed out-of-range values.
    Num(&'static [f64]),
    /// A number whose `+inf` is documented (none): NaN, -inf and the listed values.
    NumOrInf(&'static [f64]),
    /// An integer: a float (`nan`) and the listed out-of-range values.
    Int(&'static [i64]),
    /// `n` numbers: each entry NaN and ±inf, `n - 1` and `n + 1` entries, and the listed
    /// out-of-range arrays.
    Arr(usize, &'static [&'static [f64]]),
    /// Rows of `n` numbers (row 0 is tested like `Arr`).
    Rows(usize),
    /// A string: the listed bad values.
    Str(&'static [&'static str]),
    /// A boolean: a number instead.
    Bool,
    /// Only documented (a table of keys tested one by one, or text such as a name): the
    /// drift check sees it, the battery has no value to try.
    Doc,
}

use Kind::*;

/// Which base scenario a key is tried on.
#[derive(Clone, Copy, PartialEq)]
enum Base {
    /// A segment reference, no road (fast: no planner).
    Plain,
    /// A road, a host and two actors (the motion planner).
    Planned,
}

const BIG: f64 = 1e12;

/// Every key of docs/scenario.md: its path as written in a scenario (array-of-tables
/// entries by index: the base scenarios have them) and its kind.
const KEYS: &[(&str, Kind)] = &[
    ("name", Doc),
    // [vehicle]
    ("vehicle.wheelbase", Num(&[0.0, -1.0, BIG])),
    ("vehicle.steer_lag", Num(&[0.0, -1.0, 100.0])),
    ("vehicle.accel_lag", Num(&[0.0, -1.0, 100.0])),
    ("vehicle.steer_delay", Num(&[-0.1, 2.0])),
    ("vehicle.accel_delay", Num(&[-0.1, 2.0])),
    // `inf` is documented: no limit.
    ("vehicle.max_steer_rate", NumOrInf(&[0.0, -1.0, 11.0])),
    ("vehicle.rear_slip_compliance", Num(&[-0.01, 0.2])),
    // [optimizer]
    ("optimizer.dt", Num(&[0.0, -0.1, BIG])),
    ("optimizer.horizon", Int(&[0, -1, 201])),
    ("optimizer.beta", Num(&[-0.1, 1.5])),
    ("optimizer.linearization", Str(&["bogus"])),
    ("optimizer.frame", Str(&["bogus"])),
    (
        "optimizer.state_weight",
        Arr(6, &[&[-1.0, 10.0, 10.0, 0.0, 10.0, 0.0]]),
    ),
    // `[0, 0]` is strictly convex with the difference weights: not out of range.
    ("optimizer.input_weight", Arr(2, &[&[-0.1, 0.1]])),
    ("optimizer.difference_weights", Rows(2)),
    ("optimizer.steer_input_limits", Arr(2, &[&[0.1, -0.1]])),
    ("optimizer.accel_input_limits", Arr(2, &[&[2.5, -4.0]])),
    ("optimizer.steer_rate_limits", Arr(2, &[&[1.0, -1.0]])),
    ("optimizer.accel_rate_limits", Arr(2, &[&[1.0, -1.0]])),
    ("optimizer.state_constraints", Doc),
    ("optimizer.state_constraints[0].g", Arr(6, &[])),
    ("optimizer.state_constraints[0].h", Num(&[])),
    ("optimizer.state_constraints[0].soft", Bool),
    ("optimizer.state_constraints[0].weight", Num(&[-1.0])),
    ("optimizer.soft_constraints", Bool),
    ("optimizer.soft_weight", Num(&[-1.0, 0.0])),
    ("optimizer.soft_quadratic", Num(&[-1.0, 0.0])),
    ("optimizer.solver", Str(&["bogus"])),
    // [initial]
    ("initial.state", Arr(6, &[&[BIG, 0.0, 0.0, 0.0, 10.0, 0.0]])),
    ("initial.previous_inputs", Rows(2)),
    // [reference]
    ("reference.csv", Str(&["no_such_file.csv"])),
    ("reference.segments", Doc),
    ("reference.segments[0].duration", Num(&[-1.0, 0.0])),
    ("reference.segments[0].speed", Num(&[200.0, -200.0])),
    ("reference.segments[0].steer", Num(&[BIG])),
    ("reference.start", Arr(3, &[&[BIG, 0.0, 0.0]])),
    // [feedback]
    ("feedback.dt", Num(&[0.0, -0.02, 0.03])),
    ("feedback.horizon", Int(&[0, -1])),
    (
        "feedback.error_weight",
        Arr(6, &[&[-1.0, 5.0, 10.0, 1.0, 10.0, 1e-4]]),
    ),
    (
        "feedback.integral_weight",
        Arr(6, &[&[-1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]),
    ),
    (
        "feedback.input_weight",
        Arr(2, &[&[0.0, 5.0], &[1.0, -5.0]]),
    ),
    ("feedback.terminal_weight", Arr(12, &[&[0.0; 12]])),
    (
        "feedback.design_lag_factor",
        Arr(2, &[&[0.0, 1.0], &[-1.0, 1.0]]),
    ),
    ("feedback.integrate", Doc),
    ("feedback.steer_rate_weight", Num(&[-1.0])),
    ("feedback.decouple_progress", Bool),
    // [controller]
    ("controller.scheme", Str(&["bogus"])),
    ("controller.initial_state", Str(&["bogus"])),
    (
        "controller.headroom",
        Arr(2, &[&[-0.01, 0.25], &[1.0, 0.25]]),
    ),
    ("controller.steer_rate_headroom", Num(&[-0.1])),
    ("controller.anti_windup", Str(&["bogus"])),
    ("controller.solve_deadline_us", Num(&[-1.0, 0.0])),
    ("controller.reset_position", Num(&[-1.0, 0.0])),
    ("controller.reset_heading", Num(&[-1.0, 0.0])),
    ("controller.reset_speed", Num(&[-1.0, 0.0])),
    // [baseline.*]
    ("baseline.pure_pursuit.lookahead_gain", Num(&[-1.0])),
    ("baseline.pure_pursuit.lookahead_offset", Num(&[-1.0])),
    ("baseline.pure_pursuit.lookahead_min", Num(&[-1.0, 0.0])),
    ("baseline.pure_pursuit.lookahead_max", Num(&[1.0])),
    ("baseline.stanley.gain", Num(&[-1.0])),
    ("baseline.stanley.softening", Num(&[-1.0])),
    ("baseline.stanley.yaw_damping", Num(&[-0.1, 11.0])),
    ("baseline.lateral_mpc.dt", Num(&[0.0, -0.1])),
    ("baseline.lateral_mpc.horizon", Int(&[0, 201])),
    ("baseline.lateral_mpc.lateral_weight", Num(&[-1.0])),
    ("baseline.lateral_mpc.heading_weight", Num(&[-1.0])),
    ("baseline.lateral_mpc.steer_rate_weight", Num(&[0.0, -1.0])),
    ("baseline.lateral_mpc.input_weight", Num(&[-1.0])),
    ("baseline.lateral_mpc.terminal_lateral_weight", Num(&[-1.0])),
    ("baseline.lateral_mpc.terminal_heading_weight", Num(&[-1.0])),
    ("baseline.lateral_mpc.steer_rate_limit", Num(&[0.0, -1.0])),
    ("baseline.speed.kp", Num(&[-1.0])),
    ("baseline.speed.ki", Num(&[-1.0])),
    ("baseline.speed.kd", Num(&[-1.0])),
    ("baseline.speed.integral_limit", Num(&[-1.0])),
    ("baseline.speed.preview", Num(&[-1.0])),
    // [plant]
    ("plant.wheelbase", Num(&[0.0, -1.0, BIG])),
    ("plant.steer_lag", Num(&[0.0, -1.0, 2000.0])),
    ("plant.max_steer_rate", Num(&[0.0, -1.0])),
    ("plant.max_steer", Num(&[0.0, -1.0])),
    ("plant.accel_lag", Num(&[0.0, -1.0, 2000.0])),
    ("plant.mass", Num(&[0.0, -1.0, 2e6])),
    ("plant.drag_coefficient", Num(&[-1.0, 1e9])),
    ("plant.frontal_area", Num(&[-1.0])),
    ("plant.air_density", Num(&[-1.0])),
    ("plant.rolling_resistance", Num(&[-1.0, 1e6])),
    ("plant.max_power", Num(&[0.0, -1.0])),
    ("plant.max_traction_accel", Num(&[0.0, -1.0, 2000.0])),
    ("plant.max_brake_decel", Num(&[0.0, -1.0, 2000.0])),
    ("plant.power_min_speed", Num(&[0.0, -1.0])),
    ("plant.integration_dt", Num(&[0.0, -1e-3, 0.01])),
    ("plant.model", Str(&["bogus"])),
    ("plant.steer_delay", Num(&[-0.1, 2.0])),
    ("plant.accel_delay", Num(&[-0.1, 2.0])),
    (
        "plant.single_track.cg_to_front_axle",
        Num(&[0.0, -1.0, 2.8, 3.0]),
    ),
    ("plant.single_track.yaw_inertia", Num(&[0.0, -1.0])),
    ("plant.single_track.cg_height", Num(&[-1.0, 11.0])),
    ("plant.single_track.friction", Num(&[0.0, -1.0])),
    ("plant.single_track.blend_speed_low", Num(&[-1.0])),
    ("plant.single_track.blend_speed_high", Num(&[0.5])),
    ("plant.single_track.front_tyre.b", Num(&[0.0, -1.0])),
    ("plant.single_track.front_tyre.c", Num(&[0.0, 2.0])),
    ("plant.single_track.front_tyre.e", Num(&[1.5])),
    ("plant.single_track.rear_tyre.b", Num(&[0.0, -1.0])),
    ("plant.single_track.rear_tyre.c", Num(&[0.0, 2.0])),
    ("plant.single_track.rear_tyre.e", Num(&[1.5])),
    ("plant.noise.s_std", Num(&[-1.0])),
    ("plant.noise.y_std", Num(&[-1.0])),
    ("plant.noise.theta_std", Num(&[-1.0])),
    ("plant.noise.delta_std", Num(&[-1.0])),
    ("plant.noise.v_std", Num(&[-1.0])),
    ("plant.noise.alpha_std", Num(&[-1.0])),
    // [filter]
    ("filter.kind", Str(&["bogus"])),
    ("filter.lowpass_tau", Num(&[-1.0])),
    ("filter.delta_process_std", Num(&[-1.0])),
    ("filter.alpha_process_std", Num(&[-1.0])),
    ("filter.steer_lag_std", Num(&[-1.0, 1000.0])),
    ("filter.delta_measurement_std", Num(&[0.0, -1.0, 1000.0])),
    ("filter.alpha_measurement_std", Num(&[0.0, -1.0, 1000.0])),
    // [simulation]
    ("simulation.duration", Num(&[0.0, -1.0, 1e5])),
    ("simulation.seed", Int(&[-1])),
    (
        "simulation.initial_state",
        Arr(6, &[&[BIG, 0.0, 0.0, 0.0, 10.0, 0.0]]),
    ),
    // [road], [host], [[actors]]
    ("road.lanes", Int(&[0, -1])),
    ("road.lane_width", Num(&[0.0, -1.0])),
    ("road.speed_limit", Num(&[0.0, -1.0])),
    ("road.origin", Arr(3, &[&[BIG, 0.0, 0.0]])),
    ("road.segments", Doc),
    ("road.segments[0].arc", Num(&[0.0, -1.0])),
    ("road.segments[0].curvature", Num(&[1.0])),
    ("road.points", Doc),
    (
        "host.state",
        Arr(4, &[&[BIG, 1.75, 0.0, 10.0], &[0.0, 1.75, 0.0, -1.0]]),
    ),
    ("host.length", Num(&[0.0, -1.0])),
    ("host.width", Num(&[0.0, -1.0])),
    ("host.rear_overhang", Num(&[-1.0])),
    ("actors[0].name", Doc),
    ("actors[0].length", Num(&[0.0, -1.0])),
    ("actors[0].width", Num(&[0.0, -1.0])),
    ("actors[0].s", Num(&[BIG])),
    ("actors[0].y", Num(&[BIG])),
    ("actors[0].heading", Num(&[BIG])),
    ("actors[0].speed", Num(&[-1.0, BIG])),
    ("actors[1].trajectory", Rows(5)),
    // [planner]
    ("planner.dt", Num(&[0.0, -0.1])),
    ("planner.horizon", Num(&[0.0, -1.0])),
    ("planner.time_headway", Num(&[-1.0])),
    ("planner.min_gap", Num(&[-1.0])),
    ("planner.safety_margin", Num(&[-1.0])),
    ("planner.target_lane", Int(&[-1, 5])),
    ("planner.return_to_lane", Bool),
    ("planner.change_start", Doc),
    ("planner.change_start.min", Num(&[-1.0])),
    ("planner.change_start.max", Num(&[-1.0])),
    ("planner.change_start.step", Num(&[0.0, -1.0])),
    ("planner.change_duration", Doc),
    ("planner.change_duration.min", Num(&[0.0, -1.0])),
    ("planner.change_duration.max", Num(&[1.0])),
    ("planner.change_duration.step", Num(&[0.0, -1.0])),
    ("planner.return_hold", Doc),
    ("planner.return_hold.min", Num(&[-1.0])),
    ("planner.return_hold.max", Num(&[-1.0])),
    ("planner.return_hold.step", Num(&[0.0, -1.0])),
    ("planner.max_accel", Num(&[0.0, -1.0])),
    ("planner.max_decel", Num(&[0.0, 1.0])),
    ("planner.comfort_decel", Num(&[0.0, 1.0])),
    ("planner.speed_tau", Num(&[0.0, -1.0])),
    ("planner.headway_grace", Num(&[-1.0])),
    ("planner.max_steer", Num(&[0.0, -1.0])),
    ("planner.wheelbase", Num(&[0.0, -1.0])),
    ("planner.max_lateral_accel", Num(&[0.0, -1.0])),
    ("planner.w_lat_accel", Num(&[-1.0])),
    ("planner.w_accel", Num(&[-1.0])),
    ("planner.w_jerk", Num(&[-1.0])),
    ("planner.w_completion", Num(&[-1.0])),
    // [faults]
    ("faults.solver_failure_every", Int(&[-1])),
    ("faults.solver_failure_probability", Num(&[-0.1, 1.5])),
    ("faults.solve_time_us", Num(&[-1.0])),
    ("faults.dropout.start", Num(&[BIG])),
    ("faults.dropout.duration", Num(&[-1.0])),
    ("faults.dropout.mode", Str(&["bogus"])),
    ("faults.stuck.start", Num(&[BIG])),
    ("faults.stuck.duration", Num(&[-1.0])),
    ("faults.spike.time", Num(&[BIG])),
    (
        "faults.spike.offset",
        Arr(6, &[&[BIG, 0.0, 0.0, 0.0, 0.0, 0.0]]),
    ),
];

/// The scenario a key is tried on: every array-of-tables entry and optional table the
/// keys above address is present, and the scenario itself runs (checked below).
fn base(kind: Base) -> toml::Table {
    let common = "
        [simulation]
        duration = 0.1
        [optimizer]
        horizon = 10
        state_constraints = [{ g = [0, 1, 0, 0, 0, 0], h = 100.0 }]
        [faults.dropout]
        start = 50.0
        duration = 0.01
        [faults.stuck]
        start = 50.0
        duration = 0.01
        [faults.spike]
        time = 50.0
        offset = [0, 0, 0, 0, 0, 0]
    ";
    let extra = match kind {
        Base::Plain => {
            "
            [reference]
            segments = [{ duration = 10.0, speed = 10.0, steer = 0.0 }]
            start = [0, 0, 0]
            "
        }
        Base::Planned => {
            "
            [road]
            lanes = 2
            lane_width = 3.5
            speed_limit = 27.0
            segments = [{ arc = 500.0, curvature = 0.0 }]
            [host]
            state = [0.0, 1.75, 0.0, 10.0]
            [[actors]]
            name = \"van\"
            s = 200.0
            y = 1.2
            [[actors]]
            name = \"car\"
            trajectory = [[0, 100, 5.25, 0, 10], [10, 200, 5.25, 0, 10]]
            [planner]
            horizon = 3.0
            change_start = { min = 0, max = 1, step = 0.5 }
            change_duration = { min = 3, max = 4, step = 1 }
            return_hold = { min = 1, max = 2, step = 1 }
            "
        }
    };
    toml::from_str(&format!("{common}\n{extra}")).expect("base parses")
}

fn base_of(path: &str) -> Base {
    let planned = ["road.", "host.", "actors[", "planner."];
    if planned.iter().any(|p| path.starts_with(p)) {
        Base::Planned
    } else {
        Base::Plain
    }
}

/// Sets `path` (dotted, with `[i]` for array entries) in `table`, creating tables.
fn set(table: &mut toml::Table, path: &str, value: Value) {
    let parts: Vec<&str> = path.split('.').collect();
    let mut t = table;
    for (i, part) in parts.iter().enumerate() {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (
                n,
                Some(rest.trim_end_matches(']').parse::<usize>().unwrap()),
            ),
            None => (*part, None),
        };
        let last = i + 1 == parts.len();
        if last && index.is_none() {
            t.insert(name.to_string(), value);
            return;
        }
        let entry = t
            .entry(name.to_string())
            .or_insert_with(|| Value::Table(toml::Table::new()));
        let next = match index {
            Some(k) => &mut entry.as_array_mut().expect("an array of tables")[k],
            None => entry,
        };
        t = next.as_table_mut().expect("a table");
    }
}

/// Removes what `path` excludes: a reference CSV replaces the segments.
fn exclusive(table: &mut toml::Table, path: &str) {
    if path == "reference.csv" {
        table["reference"]
            .as_table_mut()
            .unwrap()
            .remove("segments");
    }
}

fn floats(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|x| Value::Float(*x)).collect())
}

/// The values to try for a key, each with a label for the failure message.
fn cases(kind: Kind) -> Vec<(String, Value)> {
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let arrays = |n: usize| {
        let mut out = Vec::new();
        let good = vec![0.5; n];
        for i in 0..n {
            for b in bad {
                let mut a = good.clone();
                a[i] = b;
                out.push((format!("[{i}] = {b}"), floats(&a)));
            }
        }
        out.push((format!("{} entries", n + 1), floats(&vec![0.5; n + 1])));
        out.push((format!("{} entries", n - 1), floats(&vec![0.5; n - 1])));
        out
    };
    match kind {
        Num(range) => bad
            .iter()
            .chain(range)
            .map(|v| (format!("{v}"), Value::Float(*v)))
            .collect(),
        NumOrInf(range) => [f64::NAN, f64::NEG_INFINITY]
            .iter()
            .chain(range)
            .map(|v| (format!("{v}"), Value::Float(*v)))
            .collect(),
        Int(range) => std::iter::once(("nan".to_string(), Value::Float(f64::NAN)))
            .chain(range.iter().map(|v| (format!("{v}"), Value::Integer(*v))))
            .collect(),
        Arr(n, range) => {
            let mut out = arrays(n);
            out.extend(range.iter().map(|a| (format!("{a:?}"), floats(a))));
            out
        }
        Rows(n) => arrays(n)
            .into_iter()
            .map(|(l, v)| (format!("row 0 {l}"), Value::Array(vec![v])))
            .collect(),
        Str(values) => values
            .iter()
            .map(|s| (format!("{s:?}"), Value::String(s.to_string())))
            .collect(),
        Bool => vec![("1".to_string(), Value::Integer(1))],
        Doc => Vec::new(),
    }
}

fn mptrack_run(scenario: &str, dir: &Path) -> Output {
    let file = dir.join("s.toml");
    std::fs::write(&file, scenario).unwrap();
    Command::new(env!("CARGO_BIN_EXE_mptrack"))
        .args(["run", "s.toml", "--out", "out"])
        .current_dir(dir)
        .output()
        .expect("binary runs")
}

/// The key as the message must name it: the path without array-of-tables indices for the
/// parser's messages is not enough; the dotted path is required (`actors[0].speed`).
fn named(stderr: &str, path: &str) -> bool {
    stderr.contains(path)
}

#[test]
fn the_base_scenarios_run() {
    for b in [Base::Plain, Base::Planned] {
        let dir = tempfile::tempdir().unwrap();
        let o = mptrack_run(&toml::to_string(&base(b)).unwrap(), dir.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

#[test]
fn every_key_refuses_nan_infinities_out_of_range_and_wrong_lengths() {
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    let mut tried = 0;
    for (path, kind) in KEYS {
        for (label, value) in cases(*kind) {
            let mut t = base(base_of(path));
            exclusive(&mut t, path);
            set(&mut t, path, value);
            let text = toml::to_string(&t).unwrap();
            let o = mptrack_run(&text, dir.path());
            tried += 1;
            let err = String::from_utf8_lossy(&o.stderr);
            let first = err.lines().find(|l| l.starts_with("error")).unwrap_or("");
            if o.status.success() {
                failures.push(format!("{path} = {label}: accepted"));
            } else if err.contains("panicked") || o.status.code().is_none() {
                failures.push(format!("{path} = {label}: panic or signal: {err}"));
            } else if !named(&err, path) {
                failures.push(format!("{path} = {label}: not named: {first}"));
            }
        }
    }
    assert!(tried > 500, "only {tried} cases");
    assert!(
        failures.is_empty(),
        "{} of {tried} cases:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The keys of docs/scenario.md's tables, as dotted paths: a heading or paragraph that
/// opens with `` `[section]` `` sets the section; a table row's first cell holds one or
/// more backticked keys (and optionally a `` `[sub.section]` ``).
fn documented_table_keys(doc: &str) -> BTreeSet<String> {
    let mut section = String::new();
    let mut keys = BTreeSet::new();
    // Inside a table whose header row is `| key | ...` (other tables hold figures).
    let mut key_table = false;
    for line in doc.lines() {
        if !line.starts_with('|') {
            key_table = false;
        } else if line.starts_with("| key |") {
            key_table = true;
        }
        let opener = line.trim_start_matches("## ");
        if let Some(rest) = opener.strip_prefix("`[") {
            section = rest
                .split(']')
                .next()
                .unwrap()
                .trim_start_matches('[')
                .to_string();
            continue;
        }
        let Some(row) = line.strip_prefix("| `").filter(|_| key_table) else {
            continue;
        };
        let cell = row.split(" |").next().unwrap();
        let mut sub = section.clone();
        for tick in cell.split('`').step_by(2) {
            let tick = tick.trim_matches(|c: char| c == ',' || c == ' ');
            if tick.is_empty() {
                continue;
            }
            if let Some(s) = tick.strip_prefix('[') {
                sub = s.trim_end_matches(']').to_string();
                continue;
            }
            keys.insert(format!("{sub}.{tick}"));
        }
    }
    keys
}

#[test]
fn the_key_list_matches_docs_scenario_md() {
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scenario.md"),
    )
    .unwrap();
    // The list without array-of-tables indices, as the doc writes the keys.
    let listed: BTreeSet<String> = KEYS
        .iter()
        .map(|(p, _)| {
            let mut s = String::new();
            let mut skip = false;
            for c in p.chars() {
                match c {
                    '[' => skip = true,
                    ']' => skip = false,
                    _ if !skip => s.push(c),
                    _ => {}
                }
            }
            s
        })
        .collect();
    let tables = documented_table_keys(&doc);
    let missing: Vec<_> = tables.difference(&listed).collect();
    assert!(
        missing.is_empty(),
        "documented in docs/scenario.md but not in the battery: {missing:?}"
    );
    // Keys documented in prose (inline tables, `[plant.noise]`, `[host]`, `[[actors]]`):
    // each listed key must still be written in the doc.
    for key in &listed {
        let leaf = key.rsplit('.').next().unwrap();
        assert!(
            tables.contains(key)
                || doc.contains(&format!("`{leaf}"))
                || doc.contains(&format!(" {leaf} =")),
            "{key} is in the battery but not in docs/scenario.md"
        );
    }
    assert!(tables.len() > 100, "parsed only {} keys", tables.len());
}
