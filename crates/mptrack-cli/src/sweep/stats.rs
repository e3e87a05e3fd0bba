//! What a sweep writes: the rows of `runs.csv` with their metric columns, the manifest
//! `sweep.json`, the per-scheme statistics of `summary.json` (nearest-rank percentiles)
//! and the strip plots of `distributions.svg`/`.png`. One function writes all of them from
//! the rows, for a sweep and for a merge alike.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use mptrack_sim::safety::SafetyMetrics;
use mptrack_sim::sim::{Metrics, percentile};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::io;
use crate::plot::{Figure, LegendPosition, LineStyle, Panel, Polygon, Series};

/// The metric columns of `runs.csv`, in order, with their units (docs/sweep.md).
pub const METRICS: [(&str, &str); 15] = [
    ("rms_lat", "m"),
    ("max_lat", "m"),
    ("rms_lon", "m"),
    ("rms_heading", "rad"),
    ("rms_speed", "m/s"),
    ("max_lateral_accel", "m/s^2"),
    ("max_jerk", "m/s^3"),
    ("max_steer_rate", "rad/s"),
    ("saturated_steps", "-"),
    ("qp_solves", "-"),
    ("qp_failures", "-"),
    ("resets", "-"),
    ("min_clearance", "m"),
    ("collision", "0/1"),
    ("realtime_factor", "-"),
];
pub(super) const NM: usize = METRICS.len();
const QP_FAILURES: usize = 10;
const COLLISION: usize = 13;

pub(super) fn metric_values(m: &Metrics, s: Option<&SafetyMetrics>) -> [Option<f64>; NM] {
    let count = |n: usize| Some(n as f64);
    [
        Some(m.rms.lat),
        Some(m.max.lat),
        Some(m.rms.lon),
        Some(m.rms.heading),
        Some(m.rms.speed),
        Some(m.max_abs_lateral_accel),
        Some(m.max_abs_jerk),
        Some(m.max_abs_steer_rate),
        count(m.input_limit_violations),
        count(m.qp.solves),
        count(m.qp.failures),
        count(m.resets),
        s.and_then(|s| s.min_distance.values().copied().reduce(f64::min)),
        s.map(|s| f64::from(u8::from(s.overlap))),
        Some(m.realtime_factor),
    ]
}

/// One row of `runs.csv`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Row {
    pub(super) seed: u64,
    pub(super) scheme: String,
    /// The varied keys' values as written.
    pub(super) params: Vec<String>,
    /// `ok` or `error: ...`.
    pub(super) status: String,
    pub(super) metrics: [Option<f64>; NM],
}

impl Row {
    pub(super) fn ok(&self) -> bool {
        self.status == "ok"
    }
}

/// The manifest `sweep.json`: what `merge` checks for consistency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct Manifest {
    /// Version of this file's layout.
    pub(super) format: u32,
    /// mptrack version that wrote it.
    pub(super) mptrack_version: String,
    /// Where the scenario came from (for people; not compared).
    pub(super) scenario: String,
    /// The scenario as TOML, as parsed (compared by `merge`).
    pub(super) scenario_toml: String,
    /// `A..B`.
    pub(super) seeds: String,
    /// `KEY=SPEC`, in order.
    pub(super) vary: Vec<String>,
    /// Schemes, in order.
    pub(super) schemes: Vec<String>,
    /// `i/n`.
    pub(super) shard: String,
    /// Whether all runs shared one reference (plan).
    pub(super) reference_shared: bool,
    /// The header of `runs.csv`.
    pub(super) columns: Vec<String>,
}

pub(super) const MANIFEST_FORMAT: u32 = 1;

pub(super) fn columns(vary_keys: &[&str]) -> Vec<String> {
    let mut c = vec!["seed".to_string(), "scheme".to_string()];
    c.extend(vary_keys.iter().map(|k| k.to_string()));
    c.push("status".into());
    c.extend(METRICS.iter().map(|(n, _)| n.to_string()));
    c
}

/// Sorts the rows and writes every output; returns the summary.
pub(super) fn write_outputs(
    out: &Path,
    m: &Manifest,
    mut rows: Vec<Row>,
) -> Result<serde_json::Value> {
    let order: BTreeMap<&str, usize> = m
        .schemes
        .iter()
        .enumerate()
        .map(|(i, s)| (s.as_str(), i))
        .collect();
    rows.sort_by_key(|r| (r.seed, order.get(r.scheme.as_str()).copied()));
    io::ensure_dir(out)?;
    let path = out.join("runs.csv");
    let mut w = csv::Writer::from_path(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    w.write_record(&m.columns)?;
    for r in &rows {
        let mut rec = vec![r.seed.to_string(), r.scheme.clone()];
        rec.extend(r.params.iter().cloned());
        rec.push(r.status.clone());
        rec.extend(
            r.metrics
                .iter()
                .map(|v| v.map(io::format_num).unwrap_or_default()),
        );
        w.write_record(&rec)?;
    }
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))?;
    let summary = summary(m, &rows);
    io::write_json(&out.join("summary.json"), &summary)?;
    io::write_json(&out.join("sweep.json"), &serde_json::to_value(m)?)?;
    if let Some(fig) = distributions(m, &rows) {
        crate::plot::write_figure(&fig, &out.join("distributions"))?;
    }
    Ok(summary)
}

/// Sorted finite values of metric `i` over the successful rows of `scheme`.
fn sample(rows: &[Row], scheme: &str, i: usize) -> Vec<f64> {
    let mut v: Vec<f64> = rows
        .iter()
        .filter(|r| r.scheme == scheme && r.ok())
        .filter_map(|r| r.metrics[i])
        .filter(|x| x.is_finite())
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// `summary.json`.
fn summary(m: &Manifest, rows: &[Row]) -> serde_json::Value {
    let schemes: Vec<serde_json::Value> = m
        .schemes
        .iter()
        .map(|s| {
            let mine: Vec<&Row> = rows.iter().filter(|r| &r.scheme == s).collect();
            let errors = mine.iter().filter(|r| !r.ok()).count();
            let failures = mine
                .iter()
                .filter(|r| !r.ok() || r.metrics[QP_FAILURES].is_some_and(|f| f > 0.0))
                .count();
            let collisions = mine
                .iter()
                .filter(|r| r.metrics[COLLISION].is_some_and(|c| c > 0.0))
                .count();
            let metrics: serde_json::Map<String, serde_json::Value> = METRICS
                .iter()
                .enumerate()
                .map(|(i, (name, unit))| {
                    let v = sample(rows, s, i);
                    let stat = |p: f64| {
                        if v.is_empty() {
                            serde_json::Value::Null
                        } else {
                            json!(percentile(&v, p))
                        }
                    };
                    (
                        name.to_string(),
                        json!({"unit": unit, "n": v.len(), "p50": stat(0.5), "p95": stat(0.95), "max": stat(1.0)}),
                    )
                })
                .collect();
            json!({
                "scheme": s,
                "runs": mine.len(),
                "errors": errors,
                "failures": failures,
                "collisions": collisions,
                "metrics": metrics,
            })
        })
        .collect();
    json!({
        "scenario": m.scenario,
        "seeds": m.seeds,
        "vary": m.vary,
        "percentile": "nearest rank",
        "schemes": schemes,
    })
}

pub(super) fn print_summary(s: &serde_json::Value) {
    let Some(schemes) = s["schemes"].as_array() else {
        return;
    };
    println!(
        "{:<14} {:>6} {:>8} {:>10} {:>11} {:>11} {:>11} {:>11}",
        "scheme",
        "runs",
        "failed",
        "collisions",
        "lat RMS p50",
        "lat RMS p95",
        "lat RMS max",
        "jerk p95"
    );
    println!(
        "{:<14} {:>6} {:>8} {:>10} {:>11} {:>11} {:>11} {:>11}",
        "", "", "", "", "[m]", "[m]", "[m]", "[m/s^3]"
    );
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".into(), |x| format!("{x:.4}"));
    for sc in schemes {
        let lat = &sc["metrics"]["rms_lat"];
        println!(
            "{:<14} {:>6} {:>8} {:>10} {:>11} {:>11} {:>11} {:>11}",
            sc["scheme"].as_str().unwrap_or(""),
            sc["runs"].as_u64().unwrap_or(0),
            sc["failures"].as_u64().unwrap_or(0),
            sc["collisions"].as_u64().unwrap_or(0),
            f(&lat["p50"]),
            f(&lat["p95"]),
            f(&lat["max"]),
            f(&sc["metrics"]["max_jerk"]["p95"]),
        );
    }
}

/// The metrics drawn in `distributions.svg`, with their axis labels.
const PLOTTED: [(&str, &str); 7] = [
    ("rms_lat", "lateral RMS [m]"),
    ("max_lat", "max |lateral error| [m]"),
    ("rms_heading", "heading RMS [rad]"),
    ("rms_speed", "speed RMS [m/s]"),
    ("max_jerk", "max |jerk| [m/s^3]"),
    ("max_steer_rate", "max |steer rate| [rad/s]"),
    ("min_clearance", "min clearance [m]"),
];
/// Half width of a scheme's box, in scheme slots.
const BOX_HALF_WIDTH: f64 = 0.3;
/// Half width of the points' horizontal scatter, in scheme slots.
const JITTER_HALF_WIDTH: f64 = 0.22;
/// Height of one distribution panel, px.
const PANEL_HEIGHT_PX: u32 = 280;

/// Strip plots with boxes (quartiles by nearest rank, median line) per metric, the
/// schemes side by side; `None` when no run succeeded.
fn distributions(m: &Manifest, rows: &[Row]) -> Option<Figure> {
    let names = m
        .schemes
        .iter()
        .enumerate()
        .map(|(i, s)| format!("{i} = {s}"))
        .collect::<Vec<_>>()
        .join(", ");
    let mut panels = Vec::new();
    for (name, label) in PLOTTED {
        let i = METRICS.iter().position(|(n, _)| *n == name)?;
        let samples: Vec<Vec<f64>> = m.schemes.iter().map(|s| sample(rows, s, i)).collect();
        if samples.iter().all(Vec::is_empty) {
            continue;
        }
        let mut p = Panel::new(
            format!("{label} over {} seeds", m.seeds),
            format!("scheme ({names})"),
            label,
        );
        for (j, v) in samples.iter().enumerate() {
            if v.is_empty() {
                continue;
            }
            let x0 = j as f64;
            // Golden-ratio spread: deterministic, even, and independent of the values.
            let jitter = |k: usize| ((k as f64 * 0.618_033_988_75).fract() - 0.5) * 2.0;
            let xs = (0..v.len())
                .map(|k| x0 + JITTER_HALF_WIDTH * jitter(k))
                .collect();
            let lbl = if panels.is_empty() {
                m.schemes[j].clone()
            } else {
                String::new()
            };
            p.series.push(
                Series::new(lbl, xs, v.clone())
                    .with_style(LineStyle::Points)
                    .with_color(j),
            );
            let (q1, q2, q3) = (percentile(v, 0.25), percentile(v, 0.5), percentile(v, 0.75));
            let (l, r) = (x0 - BOX_HALF_WIDTH, x0 + BOX_HALF_WIDTH);
            p.polygons.push(Polygon {
                points: vec![(l, q1), (r, q1), (r, q3), (l, q3)],
                color: Some(j),
                filled: true,
                label: None,
            });
            p.series
                .push(Series::new("", vec![l, r], vec![q2, q2]).with_color(7));
        }
        p.x_range = Some((-0.5, m.schemes.len() as f64 - 0.5));
        p.legend = LegendPosition::UpperRight;
        panels.push(p);
    }
    if panels.is_empty() {
        return None;
    }
    let mut fig = Figure::new(panels);
    fig.height = PANEL_HEIGHT_PX * fig.panels.len() as u32;
    Some(fig)
}
