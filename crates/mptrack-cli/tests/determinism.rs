//! Determinism of `run` (issue 9): the same seed gives byte-identical `log.csv` and
//! `metrics.json` (timing fields aside) across runs and across thread counts, and the two QP
//! backends give logs that agree to `BACKEND_LOG_TOL`.

use std::fs;
use std::path::Path;
use std::process::Command;

/// Agreement of the logs of `--solver own` and `--solver clarabel`. Both stop at a relative
/// KKT residual far below this (ours 1e-9; Clarabel's default gap tolerance 1e-8), and the
/// TVLQR loop around the nominal is contracting, so the difference stays of the order of
/// the solvers' tolerances times the closed loop's gain; 1e-6 is the bound.
const BACKEND_LOG_TOL: f64 = 1e-6;

/// A short copy of the lane change at 25 m/s (4 s, 40 solves) in `dir`.
fn short_scenario(dir: &Path) -> std::path::PathBuf {
    let scenarios = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let text = fs::read_to_string(scenarios.join("lane_change.toml")).unwrap();
    let short = text.replace("duration = 15.0", "duration = 4.0");
    assert_ne!(
        short, text,
        "lane_change.toml sets simulation.duration = 15.0"
    );
    fs::copy(
        scenarios.join("lane_change_25mps.csv"),
        dir.join("lane_change_25mps.csv"),
    )
    .unwrap();
    let path = dir.join("short.toml");
    fs::write(&path, short).unwrap();
    path
}

/// `mptrack run SCENARIO --out OUT ARGS...` with `RAYON_NUM_THREADS = threads`.
fn run(scenario: &Path, out: &Path, threads: &str, args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_mptrack"))
        .arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .args(args)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .expect("binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A JSON file without its timing fields (`*time_us*`, `*_us`, `realtime_factor`), at any depth.
fn json_without_timing(path: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        if let Some(map) = v.as_object_mut() {
            map.retain(|k, _| {
                !(k.contains("time_us") || k.ends_with("_us") || k == "realtime_factor")
            });
            map.values_mut().for_each(strip);
        } else if let Some(items) = v.as_array_mut() {
            items.iter_mut().for_each(strip);
        }
    }
    let text = fs::read_to_string(path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    strip(&mut v);
    v
}

#[test]
fn same_seed_gives_byte_identical_outputs_across_runs_and_thread_counts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scenario = short_scenario(d);
    // `--compare` runs the other schemes on rayon's pool: one thread and two.
    run(&scenario, &d.join("a"), "1", &["--compare"]);
    run(&scenario, &d.join("b"), "2", &["--compare"]);
    run(&scenario, &d.join("c"), "2", &[]);
    let log = |x: &str| fs::read(d.join(x).join("log.csv")).unwrap();
    assert_eq!(log("a"), log("b"), "log.csv differs across thread counts");
    assert_eq!(log("a"), log("c"), "log.csv differs between runs");
    let metrics = |x: &str| json_without_timing(&d.join(x).join("metrics.json"));
    assert_eq!(metrics("a"), metrics("b"));
    assert_eq!(metrics("a"), metrics("c"));
    let table = |x: &str| json_without_timing(&d.join(x).join("compare.json"));
    assert!(table("a")["rows"].as_array().is_some_and(|r| r.len() >= 3));
    assert_eq!(
        table("a"),
        table("b"),
        "compare.json differs across thread counts"
    );
    // A different seed changes the log: the comparison above can fail.
    run(&scenario, &d.join("seed2"), "2", &["--seed", "2"]);
    assert_ne!(log("a"), log("seed2"));
}

#[test]
fn own_and_clarabel_backends_give_logs_that_agree() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scenario = short_scenario(d);
    run(&scenario, &d.join("own"), "1", &["--solver", "own"]);
    run(
        &scenario,
        &d.join("clarabel"),
        "1",
        &["--solver", "clarabel"],
    );
    let read = |x: &str| {
        let mut r = csv::Reader::from_path(d.join(x).join("log.csv")).unwrap();
        let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        let rows: Vec<Vec<f64>> = r
            .records()
            .map(|rec| rec.unwrap().iter().map(|f| f.parse().unwrap()).collect())
            .collect();
        (header, rows)
    };
    let (ha, a) = read("own");
    let (hb, b) = read("clarabel");
    assert_eq!(ha, hb);
    assert_eq!(a.len(), b.len());
    assert!(a.len() > 100, "{} rows", a.len());
    let mut worst = (0.0_f64, String::new());
    for (ra, rb) in a.iter().zip(&b) {
        for (j, (x, y)) in ra.iter().zip(rb).enumerate() {
            let diff = (x - y).abs();
            if diff > worst.0 {
                worst = (diff, format!("{} at t = {}", ha[j], ra[0]));
            }
        }
    }
    assert!(
        worst.0 <= BACKEND_LOG_TOL,
        "largest difference {:e} ({})",
        worst.0,
        worst.1
    );
}
