//! Degenerate runs (issue 20): their exit statuses, the `outcome` of `metrics.json`, and no
//! NaN, infinity or `null` in `metrics.json`, `log.csv` or `report.html`.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

/// A 10 m/s straight reference, 10 s long, and a short run.
const PLAIN: &str = "
[reference]
segments = [{ duration = 10.0, speed = 10.0, steer = 0.0 }]
[optimizer]
horizon = 10
[simulation]
duration = 1.0
";

/// A road, a host and a car 50 m behind it (no actor ever leads: no time headway).
const NO_LEADER: &str = "
[road]
lanes = 2
[host]
state = [0.0, 1.75, 0.0, 10.0]
[[actors]]
name = \"behind\"
s = -50.0
y = 1.75
speed = 10.0
[planner]
horizon = 4.0
change_start = { min = 0, max = 1, step = 0.5 }
change_duration = { min = 3, max = 4, step = 1 }
[optimizer]
horizon = 10
[simulation]
duration = 1.0
";

fn run(scenario: &str, dir: &Path, extra: &[&str]) -> Output {
    fs::write(dir.join("s.toml"), scenario).unwrap();
    let mut args = vec!["run", "s.toml", "--out", "out"];
    args.extend(extra);
    Command::new(env!("CARGO_BIN_EXE_mptrack"))
        .args(&args)
        .current_dir(dir)
        .output()
        .expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every output of a finished run is free of NaN, infinities and `null`; returns
/// metrics.json.
fn outputs_are_finite(dir: &Path) -> serde_json::Value {
    outputs_are_finite_with(dir, false)
}

/// As [`outputs_are_finite`]; `animated`: the report has the animated top view (a road),
/// whose data is checked too.
fn outputs_are_finite_with(dir: &Path, animated: bool) -> serde_json::Value {
    let out = dir.join("out");
    let text = fs::read_to_string(out.join("metrics.json")).unwrap();
    assert!(!text.contains("null"), "metrics.json: {text}");
    let metrics: serde_json::Value = serde_json::from_str(&text).unwrap();
    let log = fs::read_to_string(out.join("log.csv")).unwrap();
    let mut rows = 0;
    for (i, line) in log.lines().enumerate().skip(1) {
        for v in line.split(',') {
            let x: f64 = v.parse().unwrap_or_else(|_| panic!("log.csv row {i}: {v}"));
            assert!(x.is_finite(), "log.csv row {i}: {line}");
        }
        rows += 1;
    }
    assert!(rows >= 1, "log.csv has no rows");
    let html = fs::read_to_string(out.join("report.html")).unwrap();
    // What the report shows and the data its scripts draw (`MPT_ANIM = {...}`), without
    // the scripts' code (`isNaN`, `last = null`).
    let mut shown = String::new();
    for (i, part) in html.split("<script>").enumerate() {
        let (code, rest) = part.split_once("</script>").unwrap_or(("", part));
        if i > 0 {
            for line in code.lines() {
                if let Some((_, data)) = line.split_once("MPT_ANIM = ") {
                    shown.push_str(data);
                }
            }
        }
        shown.push_str(rest);
    }
    assert_eq!(
        shown.contains("\"t\":["),
        animated,
        "the animation's data (found or not)"
    );
    for bad in ["NaN", ">inf<", ">-inf<", "null", "Infinity"] {
        assert!(!shown.contains(bad), "report.html shows {bad}");
    }
    metrics
}

#[test]
fn a_tracked_run_exits_0_with_outcome_tracked() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(PLAIN, dir.path(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = outputs_are_finite(dir.path());
    assert_eq!(m["outcome"], "tracked");
    let d = m["final_distance"].as_f64().unwrap();
    assert!((0.0..1.0).contains(&d), "{d}");
    assert!(
        m["verdict"]
            .as_str()
            .unwrap()
            .contains("m from the reference")
    );
}

#[test]
fn one_feedback_step_has_finite_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(
        &PLAIN.replace("duration = 1.0", "duration = 0.02"),
        dir.path(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let m = outputs_are_finite(dir.path());
    assert_eq!(m["outcome"], "tracked");
}

#[test]
fn a_plant_started_1e6_m_away_exits_4_diverged() {
    let dir = tempfile::tempdir().unwrap();
    let far = format!("{PLAIN}initial_state = [0.0, 1e6, 0.0, 0.0, 10.0, 0.0]\n");
    let o = run(&far, dir.path(), &[]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("diverged") && err.contains("s.toml"), "{err}");
    let m = outputs_are_finite(dir.path());
    assert_eq!(m["outcome"], "diverged");
    assert!(m["final_distance"].as_f64().unwrap() > 1e5);
    assert!(m["verdict"].as_str().unwrap().contains("more than 10 m"));
    // As JSON: the outcome is the error's kind.
    let o = run(&far, dir.path(), &["--error-format", "json"]);
    assert_eq!(o.status.code(), Some(4));
    let e: serde_json::Value = serde_json::from_str(stderr(&o).trim()).unwrap();
    assert_eq!(e["kind"], "diverged");
}

#[test]
fn a_run_whose_every_solve_failed_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    let failing = format!("{PLAIN}[faults]\nsolver_failure_every = 1\n");
    let o = run(&failing, dir.path(), &[]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("optimizer_never_succeeded"));
    let m = outputs_are_finite(dir.path());
    assert_eq!(m["outcome"], "optimizer_never_succeeded");
    let solves = m["qp"]["solves"].as_u64().unwrap();
    assert!(solves >= 10, "{solves}");
    assert_eq!(m["faults"]["solver_failures"].as_u64(), Some(solves));
    assert!(
        m["verdict"]
            .as_str()
            .unwrap()
            .contains(&format!("{solves} of {solves}"))
    );
}

#[test]
fn no_leader_leaves_the_headways_out_not_null() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(NO_LEADER, dir.path(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = outputs_are_finite_with(dir.path(), true);
    let safety = m["safety"].as_object().unwrap();
    assert!(!safety.contains_key("min_time_headway"), "{safety:?}");
    assert!(
        !safety.contains_key("min_time_headway_settled"),
        "{safety:?}"
    );
    assert!(safety["min_distance"]["behind"].as_f64().unwrap() > 30.0);
}

#[test]
fn a_run_whose_every_qp_is_infeasible_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    // `y <= -100 m` at every stage, the reference at y = 0: no solve can succeed.
    let infeasible = PLAIN.replace(
        "horizon = 10",
        "horizon = 10\nstate_constraints = [{ g = [0, 1, 0, 0, 0, 0], h = -100.0 }]",
    );
    let o = run(&infeasible, dir.path(), &[]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let m = outputs_are_finite(dir.path());
    assert_eq!(m["outcome"], "optimizer_never_succeeded");
    let solves = m["qp"]["solves"].as_u64().unwrap();
    assert!(solves >= 10, "{solves}");
    assert_eq!(m["qp"]["failures"].as_u64(), Some(solves));
}
