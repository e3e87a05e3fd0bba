//! End-to-end tests of the `mptrack` binary: files, columns, and errors on bad input.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

fn mptrack(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mptrack"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn csv_header_and_rows(path: &Path) -> (Vec<String>, usize) {
    let text = fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    (header, lines.count())
}

/// Every value of `DIR/feedforward.csv` but the time column, row by row.
fn feedforward(dir: &std::path::Path) -> Vec<f64> {
    fs::read_to_string(dir.join("feedforward.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .flat_map(|l| {
            l.split(',')
                .skip(1)
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Expects failure with exit code 1, no panic, and every needle in stderr.
fn expect_error(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "missing `{n}` in: {err}");
    }
}

#[test]
fn optimize_writes_the_paper_test_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let o = mptrack(&["optimize", "--out", "o", "--dump-qp"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("o");
    for (f, rows) in [("reference.csv", 51), ("nominal.csv", 51)] {
        let (h, n) = csv_header_and_rows(&out.join(f));
        assert_eq!(h, ["t", "s", "y", "theta", "delta", "v", "alpha"]);
        assert_eq!(n, rows);
    }
    let (h, n) = csv_header_and_rows(&out.join("feedforward.csv"));
    assert_eq!(h, ["t", "delta_in", "alpha_in"]);
    assert_eq!(n, 50);
    let s: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "solved");
    assert_eq!(s["variables"], 100);
    assert_eq!(s["inequalities"], 200);
    for key in [
        "solver",
        "iterations",
        "solve_time_us",
        "objective",
        "kkt_residual",
        "max_constraint_violation",
    ] {
        assert!(!s[key].is_null(), "{key}");
    }
    let qp: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("qp.json")).unwrap()).unwrap();
    assert_eq!(qp["P"].as_array().unwrap().len(), 100);
    assert_eq!(qp["A"].as_array().unwrap().len(), 100);
    for f in [
        "trajectory.svg",
        "trajectory.png",
        "inputs.svg",
        "inputs.png",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
}

#[test]
fn scenario_file_equals_builtin_and_clarabel_agrees() {
    let dir = tempfile::tempdir().unwrap();
    let scen = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/paper_trajectory_optimization.toml");
    let scen = scen.to_str().unwrap();
    let a = mptrack(&["optimize", scen, "--out", "a"], dir.path());
    let b = mptrack(
        &["optimize", "--out", "b", "--solver", "clarabel"],
        dir.path(),
    );
    assert!(
        a.status.success() && b.status.success(),
        "{} {}",
        stderr(&a),
        stderr(&b)
    );
    let read = |d: &str| feedforward(&dir.path().join(d));
    let (ua, ub) = (read("a"), read("b"));
    let scale = 1.0 + ub.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // The issue's solver-invariance tolerance: 1e-6 relative in U*.
    let diff = ua
        .iter()
        .zip(&ub)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(diff / scale < 1e-6, "{diff}");
}

/// `optimizer.solver = "riccati"` in a scenario file (and `--solver riccati`): the same
/// U* as our dense solver to the solver-invariance tolerance, and `--dump-qp` writes the
/// same dense P although the backend never formed it while solving.
#[test]
fn riccati_backend_from_toml_and_cli_agrees_and_dumps_p() {
    let dir = tempfile::tempdir().unwrap();
    let scen = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/paper_trajectory_optimization.toml");
    let text = fs::read_to_string(&scen).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("solver = "))
        .expect("the paper scenario names its solver");
    let riccati = text.replace(line, "solver = \"riccati\"");
    let path = dir.path().join("riccati.toml");
    fs::write(&path, riccati).unwrap();
    let a = mptrack(&["optimize", "--out", "own", "--dump-qp"], dir.path());
    let b = mptrack(
        &[
            "optimize",
            path.to_str().unwrap(),
            "--out",
            "toml",
            "--dump-qp",
        ],
        dir.path(),
    );
    let c = mptrack(
        &["optimize", "--out", "cli", "--solver", "riccati"],
        dir.path(),
    );
    for o in [&a, &b, &c] {
        assert!(o.status.success(), "{}", stderr(o));
    }
    let json = |f: &str| -> serde_json::Value {
        serde_json::from_str(&fs::read_to_string(dir.path().join(f)).unwrap()).unwrap()
    };
    assert_eq!(json("toml/summary.json")["solver"], "riccati");
    assert_eq!(json("cli/summary.json")["solver"], "riccati");
    // The dense P is formed by the same condensing code for the dump: identical.
    assert_eq!(json("own/qp.json")["P"], json("toml/qp.json")["P"]);
    let read = |d: &str| feedforward(&dir.path().join(d));
    let own = read("own");
    let scale = 1.0 + own.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for d in ["toml", "cli"] {
        // The issue's solver-invariance tolerance: 1e-6 relative in U*.
        let diff = read(d)
            .iter()
            .zip(&own)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(diff / scale < 1e-6, "{d}: {diff}");
    }
}

#[test]
fn model_check_writes_51_rows_of_three_trajectories() {
    let dir = tempfile::tempdir().unwrap();
    let o = mptrack(&["model-check", "--out", "m"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let (h, n) = csv_header_and_rows(&dir.path().join("m/model_check.csv"));
    assert_eq!(n, 51);
    assert_eq!(h.len(), 19);
    assert_eq!(h[1], "baseline_s");
    assert_eq!(h[7], "euler_s");
    assert_eq!(h[18], "ltv_alpha");
    assert!(String::from_utf8_lossy(&o.stdout).contains("position"));
}

#[test]
fn model_check_writes_the_curve_case() {
    let dir = tempfile::tempdir().unwrap();
    let o = mptrack(&["model-check", "--out", "m"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    // 10 s at dt = 0.1 s; t, delta_in, kappa, then six trajectories of six states.
    let (h, n) = csv_header_and_rows(&dir.path().join("m/model_check_curve.csv"));
    assert_eq!(n, 101);
    assert_eq!(h.len(), 3 + 6 * 6);
    assert_eq!(h[1], "delta_in");
    assert_eq!(h[3], "baseline_s");
    assert!(h.contains(&"ltv_world_y".to_string()), "{h:?}");
    assert!(h.contains(&"ltv_path_y".to_string()), "{h:?}");
    assert_eq!(h[38], "jacobian_path_alpha");
    for ext in ["svg", "png"] {
        assert!(
            dir.path()
                .join(format!("m/model_check_curve.{ext}"))
                .exists()
        );
    }
    assert!(String::from_utf8_lossy(&o.stdout).contains("path frame"));
}

#[test]
fn bad_inputs_name_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let seg = "[reference]\nsegments = [{ duration = 5.0, speed = 20.0, steer = 0.0 }]\n";
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "malformed.toml",
            "[optimizer\n".into(),
            vec!["malformed.toml", "TOML parse error"],
        ),
        (
            "misspelled.toml",
            format!("[optimizer]\nhorizn = 5\n{seg}"),
            vec!["misspelled.toml", "horizn"],
        ),
        (
            "beta.toml",
            format!("[optimizer]\nbeta = 2.0\n{seg}"),
            vec!["beta.toml", "optimizer.beta"],
        ),
        (
            "short.toml",
            format!("[optimizer]\nhorizon = 80\n{seg}"),
            vec!["short.toml", "horizon"],
        ),
        (
            "npd.toml",
            format!("[optimizer]\ninput_weight = [0.0, 0.1]\ndifference_weights = []\n{seg}"),
            vec!["not strictly convex", "input_weight"],
        ),
        (
            "infeasible.toml",
            format!(
                "[optimizer]\nstate_constraints = [{{ g = [0, 1, 0, 0, 0, 0], h = -1.0 }}]\n{seg}"
            ),
            vec!["infeasible", "state_constraints"],
        ),
        (
            "nocsv.toml",
            "[reference]\ncsv = \"missing.csv\"\n".into(),
            vec!["missing.csv"],
        ),
        (
            "nan.toml",
            "[reference]\ncsv = \"nan.csv\"\n".into(),
            vec!["nan.csv", "column `y`"],
        ),
        (
            "time.toml",
            "[reference]\ncsv = \"time.csv\"\n".into(),
            vec!["time.csv", "does not increase"],
        ),
    ];
    fs::write(
        d.join("nan.csv"),
        "t,s,y,theta,v\n0,0,0,0,20\n0.1,2,NaN,0,20\n",
    )
    .unwrap();
    fs::write(
        d.join("time.csv"),
        "t,s,y,theta,v\n0,0,0,0,20\n0.1,2,0,0,20\n0.1,4,0,0,20\n",
    )
    .unwrap();
    for (name, text, needles) in cases {
        fs::write(d.join(name), text).unwrap();
        let o = mptrack(&["optimize", name, "--out", "o"], d);
        expect_error(&o, &needles);
    }
    let o = mptrack(&["optimize", "does_not_exist.toml"], d);
    expect_error(&o, &["does_not_exist.toml"]);
}

#[test]
fn run_writes_log_metrics_plots_report_and_comparison() {
    let dir = tempfile::tempdir().unwrap();
    let o = mptrack(&["run", "--out", "r", "--compare"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("r");
    let (h, n) = csv_header_and_rows(&out.join("log.csv"));
    // 15 s at 0.02 s.
    assert_eq!(n, 750);
    let mut want = vec!["t".to_string()];
    for pre in ["", "est_", "nom_", "ref_"] {
        for s in ["s", "y", "theta", "delta", "v", "alpha"] {
            want.push(format!("{pre}{s}"));
        }
    }
    for c in [
        "delta_ff",
        "alpha_ff",
        "delta_fb",
        "alpha_fb",
        "delta_cmd",
        "alpha_cmd",
        "e_lon",
        "e_lat",
        "e_heading",
        "e_speed",
    ] {
        want.push(c.to_string());
    }
    assert_eq!(h, want);
    let m: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    for k in ["lon", "lat", "heading", "speed"] {
        assert!(m["rms"][k].is_number() && m["max"][k].is_number(), "{k}");
    }
    for k in ["solves", "failures", "iterations_max"] {
        assert!(m["qp"][k].is_number(), "qp.{k}");
    }
    for k in ["mean", "p50", "p99", "max"] {
        assert!(m["qp"]["solve_time_us"][k].is_number() && m["lqr"]["time_us"][k].is_number());
    }
    for k in [
        "max_abs_lateral_accel",
        "max_abs_jerk",
        "max_abs_steer_rate",
        "input_limit_violations",
        "realtime_factor",
    ] {
        assert!(m[k].is_number(), "{k}");
    }
    assert_eq!(m["safety"]["overlap"], false);
    assert!(m["safety"]["min_distance"]["van"].as_f64().unwrap() > 0.5);
    let (h, n) = csv_header_and_rows(&out.join("reference_plan.csv"));
    assert_eq!(h, ["t", "s", "y", "theta", "v"]);
    assert!(n > 150);
    let report = fs::read_to_string(out.join("report.html")).unwrap();
    assert!(report.contains("<svg") && !report.contains("src=\"http"));
    let (h, n) = csv_header_and_rows(&out.join("compare.csv"));
    assert_eq!(h[0], "scheme");
    assert_eq!(n, 6);
    for f in [
        "tracking.svg",
        "tracking.png",
        "inputs.png",
        "errors.png",
        "compare.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    assert!(String::from_utf8_lossy(&o.stdout).contains("report"));
}

#[test]
fn a_scene_the_planner_cannot_solve_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let scene = "[road]\nlanes = 2\n[host]\nstate = [0.0, 1.75, 0.0, 25.0]\n\
                 [[actors]]\nname = \"a\"\ns = 120.0\ny = 1.75\n\
                 [[actors]]\nname = \"b\"\ns = 120.0\ny = 5.25\n";
    fs::write(dir.path().join("blocked.toml"), scene).unwrap();
    let o = mptrack(&["run", "blocked.toml", "--out", "r"], dir.path());
    expect_error(&o, &["blocked.toml", "no feasible candidate"]);
}

#[test]
fn compare_writes_one_table_over_every_scheme() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/lane_change.toml");
    let o = mptrack(
        &[
            "compare",
            scenario.to_str().unwrap(),
            "--out",
            "c",
            "--seed",
            "3",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // The printout says which plant ran and points to the full comparison (issue 20).
    let printed = String::from_utf8_lossy(&o.stdout);
    assert!(
        printed.contains("(kinematic plant (plant.model = \"kinematic\""),
        "{printed}"
    );
    assert!(printed.contains("docs/comparison.md"), "{printed}");
    let out = dir.path().join("c");
    let md = fs::read_to_string(out.join("compare.md")).unwrap();
    assert!(md.contains("kinematic plant") && md.contains("docs/comparison.md"));
    let schemes = [
        "feedforward",
        "full",
        "feedback",
        "pure_pursuit",
        "stanley",
        "lateral_mpc",
    ];
    let (h, n) = csv_header_and_rows(&out.join("compare.csv"));
    // The columns of earlier versions first, unchanged, then the new ones.
    let want = [
        "scheme",
        "rms_lat",
        "max_lat",
        "rms_lon",
        "max_lon",
        "rms_heading",
        "rms_speed",
        "max_speed",
        "qp_failures",
        "resets",
        "rms_lat_to_nominal",
        "max_abs_lateral_accel",
        "max_abs_jerk",
        "max_abs_steer_rate",
        "saturated_steps",
        "qp_solves",
        "solve_time_p50_us",
        "solve_time_p99_us",
    ];
    assert_eq!(h, want);
    assert_eq!(n, schemes.len());
    let text = fs::read_to_string(out.join("compare.csv")).unwrap();
    assert!(!text.to_lowercase().contains("nan"), "{text}");
    let j: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert_eq!(j["seed"], 3);
    let rows = j["rows"].as_array().unwrap();
    for (row, scheme) in rows.iter().zip(schemes) {
        assert_eq!(row["scheme"], scheme);
        for c in &want[1..16] {
            assert!(row[*c].is_number(), "{scheme}.{c}");
        }
        let qp = ["feedforward", "full", "lateral_mpc"].contains(&scheme);
        for c in ["solve_time_p50_us", "solve_time_p99_us"] {
            assert_eq!(row[c].is_number(), qp, "{scheme}.{c}");
            assert_eq!(row[c].is_null(), !qp, "{scheme}.{c}");
        }
        assert!(row["metrics"]["rms"]["lat"].is_number());
    }
    assert_eq!(j["units"]["rms_lat"], "m");
    let md = fs::read_to_string(out.join("compare.md")).unwrap();
    for scheme in schemes {
        assert!(md.contains(&format!("| {scheme} |")), "{md}");
    }
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("lateral MPC"), "{stdout}");
}

/// A straight two-lane CommonRoad scenario (lanelets 1 | 2 beside each other, 0..300 m), the
/// host at 20 m/s in the right lane, a parked car ahead in it, the goal the left lane within
/// `end` time steps of 0.1 s.
fn commonroad_xml(end: u32) -> String {
    let bound = |y: f64| {
        (0..=6)
            .map(|k| format!("<point><x>{}</x><y>{y}</y></point>", 50 * k))
            .collect::<String>()
    };
    let lanelet = |id: u32, lo: f64, adj: &str| {
        format!(
            "<lanelet id=\"{id}\"><leftBound>{}</leftBound><rightBound>{}</rightBound>{adj}</lanelet>\n",
            bound(lo + 3.5),
            bound(lo)
        )
    };
    format!(
        "<?xml version=\"1.0\"?>\n<commonRoad timeStepSize=\"0.1\" commonRoadVersion=\"2020a\" benchmarkID=\"ZAM_Cli-1_1_T-1\">\n{}{}\
         <staticObstacle id=\"10\"><type>parkedVehicle</type><shape><rectangle><length>4.5</length><width>1.8</width></rectangle></shape>\
         <initialState><time><exact>0</exact></time><position><point><x>120</x><y>1.5</y></point></position>\
         <orientation><exact>0</exact></orientation></initialState></staticObstacle>\n\
         <planningProblem id=\"3\"><initialState><time><exact>0</exact></time><position><point><x>11.42</x><y>1.75</y></point></position>\
         <orientation><exact>0</exact></orientation><velocity><exact>20</exact></velocity></initialState>\
         <goalState><time><intervalStart>1</intervalStart><intervalEnd>{end}</intervalEnd></time><position><lanelet ref=\"2\"/></position></goalState>\
         </planningProblem>\n</commonRoad>\n",
        lanelet(1, 0.0, "<adjacentLeft ref=\"2\" drivingDir=\"same\"/>"),
        lanelet(
            2,
            3.5,
            "<adjacentRight ref=\"1\" drivingDir=\"same\"/><trafficSignRef ref=\"40\"/>"
        ),
    )
}

#[test]
fn a_commonroad_run_writes_a_solution_on_the_time_grid() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("cr.xml"), commonroad_xml(30)).unwrap();
    let o = mptrack(&["run", "cr.xml", "--out", "o"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let xml = fs::read_to_string(d.join("o").join("solution.xml")).unwrap();
    assert!(
        xml.contains("benchmark_id=\"KS2:SM1:ZAM_Cli-1_1_T-1:2020a\""),
        "{xml}"
    );
    assert!(xml.contains("<ksTrajectory planningProblem=\"3\">"));
    // The goal's interval ends at step 30, the run one step (0.1 s) later: time steps
    // 0..=30, each once (the log's last row is at the start of the last feedback step,
    // before the end of the run).
    for k in 0..=30 {
        assert_eq!(
            xml.matches(&format!("<time>{k}</time>")).count(),
            1,
            "step {k}"
        );
    }
    assert!(!xml.contains("<time>31</time>"));
    // The first state is the planning problem's initial state (at the CoG).
    assert!(xml.contains("<x>11.42</x>"), "{xml}");
    // The unknown traffic sign reference is reported, not silently dropped.
    assert!(stderr(&o).contains("warning:"), "{}", stderr(&o));

    let o = mptrack(
        &[
            "run",
            "cr.xml",
            "--out",
            "st",
            "--commonroad-model",
            "st",
            "--commonroad-vehicle",
            "3",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let xml = fs::read_to_string(d.join("st").join("solution.xml")).unwrap();
    assert!(xml.contains("benchmark_id=\"ST3:SM1:") && xml.contains("<yawRate>"));
    let o = mptrack(
        &["run", "cr.xml", "--out", "v9", "--commonroad-vehicle", "9"],
        d,
    );
    expect_error(&o, &["--commonroad-vehicle 9"]);
    // The CommonRoad flags with a TOML scenario (or the built-in one) are a usage error,
    // not silently ignored.
    let o = mptrack(&["run", "--out", "toml", "--commonroad-model", "st"], d);
    expect_error(
        &o,
        &[
            "--commonroad-model",
            "CommonRoad XML scenarios only",
            "built-in",
        ],
    );
    assert!(!d.join("toml").exists());
}

/// The goal of a CommonRoad run gets a verdict in metrics.json; a missed goal is its own
/// exit status (5) with the missed part on stderr, never a silent success.
#[test]
fn a_commonroad_goal_is_reached_or_its_miss_is_the_exit_status() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The goal: a circle of radius 3 m on the host's lane within steps 1..=30 (3 s), at
    // x = 50 m (the host passes it after about 1.9 s at 20 m/s) or at x = 280 m (60 m
    // of driving cannot reach it).
    let at = |x: f64| {
        commonroad_xml(30).replace(
            "<position><lanelet ref=\"2\"/></position>",
            &format!(
                "<position><circle><radius>3</radius><center><x>{x}</x><y>1.75</y></center></circle></position>\
                 <velocity><intervalStart>15</intervalStart><intervalEnd>25</intervalEnd></velocity>"
            ),
        )
    };
    let metrics = |out: &str| -> serde_json::Value {
        serde_json::from_str(&fs::read_to_string(d.join(out).join("metrics.json")).unwrap())
            .unwrap()
    };
    fs::write(d.join("near.xml"), at(50.0)).unwrap();
    let o = mptrack(&["run", "near.xml", "--out", "near"], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let g = &metrics("near")["goal"];
    assert_eq!(g["reached"], true, "{g}");
    assert_eq!(g["position"]["distance"], 0.0, "{g}");
    assert_eq!(g["velocity"]["interval"], serde_json::json!([15.0, 25.0]));
    assert_eq!(g["time"]["interval"], serde_json::json!([1.0, 30.0]));
    assert!(g.get("orientation").is_none(), "{g}");

    fs::write(d.join("far.xml"), at(280.0)).unwrap();
    let o = mptrack(&["run", "far.xml", "--out", "far"], d);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(5), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("missed the goal") && err.contains("from the goal region"),
        "{err}"
    );
    // Every output is written, the solution included.
    assert!(d.join("far").join("solution.xml").is_file());
    let g = &metrics("far")["goal"];
    assert_eq!(g["reached"], false, "{g}");
    // The host is judged at its last state, at most 3.1 s (the run) x 25 m/s (the goal's
    // top speed, above the desired 20 m/s) past its start.
    let dist = g["position"]["distance"].as_f64().unwrap();
    assert!(dist > 280.0 - 3.0 - (11.42 + 3.1 * 25.0), "{g}");
    let o = mptrack(
        &["--error-format", "json", "run", "far.xml", "--out", "far2"],
        d,
    );
    assert_eq!(o.status.code(), Some(5));
    let v: serde_json::Value = serde_json::from_str(stderr(&o).lines().last().unwrap()).unwrap();
    assert_eq!(v["kind"], "goal_missed");
}

#[test]
fn a_commonroad_file_mptrack_cannot_express_names_element_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Lanelet 1 names a successor that does not exist (branching is no error: the road is
    // then the route's corridor).
    let text = commonroad_xml(30).replacen(
        "<adjacentLeft ref=\"2\"",
        "<successor ref=\"99\"/><adjacentLeft ref=\"2\"",
        1,
    );
    fs::write(d.join("branch.xml"), text).unwrap();
    let o = mptrack(&["run", "branch.xml", "--out", "o"], d);
    expect_error(
        &o,
        &[
            "branch.xml",
            "line 3, <lanelet>",
            "lanelet 99",
            "does not exist",
        ],
    );
    let o = mptrack(&["--error-format", "json", "optimize", "branch.xml"], d);
    let v: serde_json::Value = serde_json::from_str(stderr(&o).trim()).unwrap();
    assert_eq!(
        (v["kind"].as_str(), v["line"].as_u64()),
        (Some("parse"), Some(3))
    );
    assert!(v["file"].as_str().unwrap().ends_with("branch.xml"));
    assert!(!d.join("o").exists());
}

/// Degenerate requests are errors that name what is wrong, never a panic or an empty
/// success: a run shorter than one feedback step (it used to exit 0 with an empty
/// `log.csv`) and a benchmark of zero solves (it used to panic).
#[test]
fn a_run_without_a_step_and_a_bench_without_solves_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(
        d.join("blink.toml"),
        "[reference]\nsegments = [{ duration = 8.0, speed = 20.0, steer = 0.0 }]\n\
         [simulation]\nduration = 0.01\n",
    )
    .unwrap();
    let o = mptrack(&["run", "blink.toml", "--out", "o"], d);
    expect_error(
        &o,
        &[
            "blink.toml",
            "simulation.duration",
            "shorter than one feedback step",
        ],
    );
    assert!(!d.join("o").join("log.csv").exists());
    let o = mptrack(&["bench", "--solves", "0"], d);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        !err.contains("panicked") && err.contains("--solves"),
        "{err}"
    );
    assert!(err.contains("must be at least 1"), "{err}");
}
