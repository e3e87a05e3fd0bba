//! End-to-end tests of `mptrack sweep`: shards merged equal one sweep, determinism across
//! runs and thread counts, errors on bad `--vary`, and `summary.json` against `runs.csv`.
//!
//! The sweeps are tiny (a few seeds of 2 s closed loop, set with `--vary
//! simulation.duration=2`) so that they stay quick in the test profile.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

/// The column that holds wall-clock time: the only one allowed to differ between runs.
const TIMING_COLUMN: &str = "realtime_factor";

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

/// `mptrack sweep` with the small sweep's flags plus `extra`, into `cwd/out`.
fn small_sweep(cwd: &Path, out: &str, extra: &[&str]) {
    let mut args = vec![
        "sweep",
        "--seeds",
        "1..5",
        "--vary",
        "plant.steer_lag=uniform(3,5)",
        "--vary",
        "simulation.duration=2",
        "--scheme",
        "full",
        "--scheme",
        "feedback",
        "--out",
        out,
    ];
    args.extend_from_slice(extra);
    let o = mptrack(&args, cwd);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The rows of a CSV as header and records of strings.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|rec| rec.unwrap().iter().map(str::to_string).collect())
        .collect();
    (header, rows)
}

/// `runs.csv` without the timing column.
fn runs_without_timing(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let (mut h, mut rows) = read_csv(&dir.join("runs.csv"));
    let t = h.iter().position(|c| c == TIMING_COLUMN).unwrap();
    h.remove(t);
    for r in &mut rows {
        r.remove(t);
    }
    (h, rows)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

/// `summary.json` without the statistics of the timing column.
fn summary_without_timing(dir: &Path) -> serde_json::Value {
    let mut s = json(&dir.join("summary.json"));
    for sc in s["schemes"].as_array_mut().unwrap() {
        sc["metrics"]
            .as_object_mut()
            .unwrap()
            .remove(TIMING_COLUMN)
            .unwrap();
    }
    s
}

/// Nearest-rank percentile, written from its definition: the smallest sample such that
/// at least a fraction `p` of the samples are at most it.
fn nearest_rank(samples: &[f64], p: f64) -> f64 {
    let mut v = samples.to_vec();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = v.len();
    (1..=n)
        .find(|&k| k as f64 >= p * n as f64)
        .map(|k| v[k - 1])
        .unwrap()
}

#[test]
fn two_shards_merged_equal_one_sweep_and_summary_matches_runs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    small_sweep(d, "all", &[]);
    small_sweep(d, "s0", &["--shard", "0/2"]);
    small_sweep(d, "s1", &["--shard", "1/2"]);
    let (_, s0) = read_csv(&d.join("s0/runs.csv"));
    let (_, s1) = read_csv(&d.join("s1/runs.csv"));
    // Seeds 1, 3, 5 and 2, 4, each with both schemes.
    assert_eq!((s0.len(), s1.len()), (6, 4));
    let o = mptrack(&["sweep", "merge", "s1", "s0", "--out", "merged"], d);
    assert!(o.status.success(), "{}", stderr(&o));

    let (h, all) = runs_without_timing(&d.join("all"));
    assert_eq!(
        runs_without_timing(&d.join("merged")),
        (h.clone(), all.clone())
    );
    assert_eq!(
        summary_without_timing(&d.join("merged")),
        summary_without_timing(&d.join("all"))
    );
    assert_eq!(
        json(&d.join("merged/sweep.json")),
        json(&d.join("all/sweep.json"))
    );
    for f in ["distributions.svg", "distributions.png"] {
        assert!(d.join("merged").join(f).exists(), "{f}");
    }

    // Rows: sorted by seed, then in the order of --scheme; every run succeeded.
    assert_eq!(
        &h[..5],
        [
            "seed",
            "scheme",
            "plant.steer_lag",
            "simulation.duration",
            "status"
        ]
    );
    let keys: Vec<(String, String)> = all.iter().map(|r| (r[0].clone(), r[1].clone())).collect();
    let expected: Vec<(String, String)> = (1..=5)
        .flat_map(|s| ["full", "feedback"].map(|sc| (s.to_string(), sc.to_string())))
        .collect();
    assert_eq!(keys, expected);
    for r in &all {
        assert_eq!(r[4], "ok", "{r:?}");
        let lag: f64 = r[2].parse().unwrap();
        assert!((3.0..5.0).contains(&lag), "{lag}");
    }
    // Both schemes of a seed see the same drawn values.
    assert_eq!(all[0][2], all[1][2]);

    // summary.json against percentiles computed here from runs.csv (all columns).
    let (h, rows) = read_csv(&d.join("all/runs.csv"));
    let s = json(&d.join("all/summary.json"));
    for sc in s["schemes"].as_array().unwrap() {
        let name = sc["scheme"].as_str().unwrap();
        let mine: Vec<&Vec<String>> = rows.iter().filter(|r| r[1] == name).collect();
        assert_eq!(sc["runs"], mine.len());
        assert_eq!(sc["errors"], 0);
        let qp_fail = h.iter().position(|c| c == "qp_failures").unwrap();
        let failures = mine.iter().filter(|r| r[qp_fail] != "0").count();
        assert_eq!(sc["failures"], failures);
        let collision = h.iter().position(|c| c == "collision").unwrap();
        let collisions = mine.iter().filter(|r| r[collision] == "1").count();
        assert_eq!(sc["collisions"], collisions);
        for (metric, stats) in sc["metrics"].as_object().unwrap() {
            let c = h.iter().position(|x| x == metric).unwrap();
            let v: Vec<f64> = mine.iter().map(|r| r[c].parse().unwrap()).collect();
            assert_eq!(stats["n"], v.len(), "{name} {metric}");
            for (key, p) in [("p50", 0.5), ("p95", 0.95), ("max", 1.0)] {
                assert_eq!(
                    stats[key].as_f64().unwrap(),
                    nearest_rank(&v, p),
                    "{name} {metric} {key}"
                );
            }
        }
    }
}

#[test]
fn merge_refuses_overlapping_missing_and_inconsistent_shards() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sweep = |out: &str, shard: &str, lag: &str| {
        let o = mptrack(
            &[
                "sweep",
                "--seeds",
                "1..2",
                "--vary",
                lag,
                "--vary",
                "simulation.duration=1",
                "--shard",
                shard,
                "--out",
                out,
            ],
            d,
        );
        assert!(o.status.success(), "{}", stderr(&o));
    };
    sweep("a0", "0/2", "plant.steer_lag=uniform(3,5)");
    sweep("a1", "1/2", "plant.steer_lag=uniform(3,5)");
    sweep("b1", "1/2", "plant.steer_lag=uniform(3,6)");
    let merge = |dirs: &[&str], needle: &str| {
        let mut args = vec!["sweep", "merge"];
        args.extend_from_slice(dirs);
        args.extend(["--out", "m"]);
        let o = mptrack(&args, d);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(err.contains(needle), "missing `{needle}` in: {err}");
    };
    merge(&["a0", "a0"], "overlap");
    // The message names the missing shard, the folders given, and the rerun.
    merge(
        &["a0"],
        "missing shards: 1/2 (the input folders hold 0/2 in a0); run --shard 1/2 and merge again",
    );
    merge(&["a0", "b1"], "differ in vary");
    merge(&["a0", "nowhere"], "sweep.json");
    let o = mptrack(&["sweep", "merge", "a0", "a1", "--out", "m"], d);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn runs_are_deterministic_per_seed_and_independent_of_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = |out: &'static str, jobs: &'static str| {
        [
            "sweep",
            "--seeds",
            "7..9",
            "--vary",
            "plant.noise.delta_std=normal(0.002,0.0005)",
            "--vary",
            "controller.initial_state=choice(nominal,measured)",
            "--vary",
            "simulation.duration=2",
            "--jobs",
            jobs,
            "--out",
            out,
        ]
    };
    for (out, jobs) in [("a", "2"), ("b", "2"), ("c", "1")] {
        let o = mptrack(&args(out, jobs), d);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let a = runs_without_timing(&d.join("a"));
    assert_eq!(a.1.len(), 3);
    assert_eq!(runs_without_timing(&d.join("b")), a);
    assert_eq!(runs_without_timing(&d.join("c")), a);
    assert_eq!(
        summary_without_timing(&d.join("c")),
        summary_without_timing(&d.join("a"))
    );
}

#[test]
fn a_run_whose_draw_is_invalid_is_an_error_row_not_an_abort() {
    // normal(0.6, 1) for a lag that must be positive: the mean passes the check before the
    // sweep, and the seeds whose draw is <= 0 get an error status naming the field.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = mptrack(
        &[
            "sweep",
            "--seeds",
            "1..8",
            "--vary",
            "plant.steer_lag=normal(0.6,1)",
            "--vary",
            "simulation.duration=1",
            "--out",
            "o",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (h, rows) = read_csv(&d.join("o/runs.csv"));
    let status = h.iter().position(|c| c == "status").unwrap();
    let mut errors = 0;
    for r in &rows {
        let lag: f64 = r[2].parse().unwrap();
        if lag > 0.0 {
            assert_eq!(r[status], "ok", "{r:?}");
        } else {
            assert!(r[status].contains("plant.steer_lag"), "{r:?}");
            assert!(r[status + 1..].iter().all(String::is_empty), "{r:?}");
            errors += 1;
        }
    }
    assert!(errors > 0, "seeds 1..8 include a draw <= 0 (seed 6)");
    let s = json(&d.join("o/summary.json"));
    assert_eq!(s["schemes"][0]["errors"], errors);
    assert!(s["schemes"][0]["failures"].as_u64().unwrap() >= errors as u64);
}

#[test]
fn bad_vary_and_scheme_name_the_key_and_the_spec() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (vary, needles) in [
        (
            "plant.stear_lag=uniform(1,2)",
            &["plant.stear_lag", "uniform(1,2)", "unknown field"][..],
        ),
        (
            "plant.steer_lag=uniform(0,2)",
            &["plant.steer_lag", "uniform(0,2)", "positive"],
        ),
        ("plant.steer_lag.x=1", &["plant.steer_lag.x", "not a table"]),
        (
            "controller.initial_state=choice(nominal,guess)",
            &["controller.initial_state", "guess"],
        ),
        ("simulation.seed=3", &["--seeds"]),
        (
            "plant.steer_lag=gauss(0,1)",
            &["plant.steer_lag", "gauss(0,1)", "unknown distribution"],
        ),
        (
            "plant.steer_lag=uniform(2,1)",
            &["plant.steer_lag", "uniform(2,1)", "a <= b"],
        ),
        (
            "plant.steer_lag=normal(1)",
            &["plant.steer_lag", "normal(1)", "2 numbers"],
        ),
        ("plant.steer_lag", &["plant.steer_lag", "KEY=SPEC"]),
    ] {
        let o = mptrack(
            &["sweep", "--seeds", "1..2", "--vary", vary, "--out", "o"],
            d,
        );
        let err = stderr(&o);
        assert!(!o.status.success(), "{vary}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        for n in needles {
            assert!(err.contains(n), "{vary}: missing `{n}` in: {err}");
        }
    }
    let o = mptrack(&["sweep", "--scheme", "fulll", "--out", "o"], d);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--scheme fulll") && err.contains("unknown variant"),
        "{err}"
    );
    assert!(
        !d.join("o").exists(),
        "nothing is written when the flags are wrong"
    );
}
