//! `mptrack compare` (and `mptrack run --compare`): every scheme on the same scenario,
//! plant, reference and seed, in one table (`compare.csv`, `compare.json`, `compare.md`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mptrack::control::Scheme;
use mptrack::qp::SolverKind;
use mptrack_sim::sim::Metrics;
use rayon::prelude::*;
use serde_json::{Value, json};

use crate::io;
use crate::pipeline::{Overrides, Prepared, prepare, simulate, write_plan};
use crate::scenario_file::LoadedScenario;

/// Every scheme, in table order, with its label.
pub const SCHEMES: [(Scheme, &str); 6] = [
    (Scheme::Feedforward, "(a) feedforward only"),
    (Scheme::Full, "(b) full scheme"),
    (Scheme::Feedback, "(c) TVLQR on the raw reference"),
    (Scheme::PurePursuit, "(d) pure pursuit + PI"),
    (Scheme::Stanley, "(e) Stanley + PI"),
    (Scheme::LateralMpc, "(f) lateral MPC + PID"),
];

/// The columns of `compare.csv` (and the flat keys of each `compare.json` row), with units.
/// The first eleven are those of earlier versions, in their order.
pub const COLUMNS: [(&str, &str); 18] = [
    ("scheme", ""),
    ("rms_lat", "m"),
    ("max_lat", "m"),
    ("rms_lon", "m"),
    ("max_lon", "m"),
    ("rms_heading", "rad"),
    ("rms_speed", "m/s"),
    ("max_speed", "m/s"),
    ("qp_failures", ""),
    ("resets", ""),
    ("rms_lat_to_nominal", "m"),
    ("max_abs_lateral_accel", "m/s^2"),
    ("max_abs_jerk", "m/s^3"),
    ("max_abs_steer_rate", "rad/s"),
    ("saturated_steps", ""),
    ("qp_solves", ""),
    ("solve_time_p50_us", "us"),
    ("solve_time_p99_us", "us"),
];

/// Options of `compare`.
pub struct CompareOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Seed override.
    pub seed: Option<u64>,
    /// Backend override (the optimizer of the paper's schemes).
    pub solver: Option<SolverKind>,
    /// Reference CSV overriding the scenario's.
    pub reference: Option<PathBuf>,
}

/// One scheme's result.
pub struct Row {
    /// The scheme.
    pub scheme: Scheme,
    /// Its label.
    pub label: &'static str,
    /// Its metrics.
    pub metrics: Metrics,
}

impl Row {
    /// The row's values in [`COLUMNS`] order; `None` for the solve times of a scheme that
    /// solves no QP.
    fn values(&self) -> Vec<Value> {
        let m = &self.metrics;
        let (p50, p99) = if m.qp.solves > 0 {
            (json!(m.qp.solve_time_us.p50), json!(m.qp.solve_time_us.p99))
        } else {
            (Value::Null, Value::Null)
        };
        vec![
            json!(self.scheme.as_str()),
            json!(m.rms.lat),
            json!(m.max.lat),
            json!(m.rms.lon),
            json!(m.max.lon),
            json!(m.rms.heading),
            json!(m.rms.speed),
            json!(m.max.speed),
            json!(m.qp.failures),
            json!(m.resets),
            json!(m.rms_to_nominal.lat),
            json!(m.max_abs_lateral_accel),
            json!(m.max_abs_jerk),
            json!(m.max_abs_steer_rate),
            json!(m.input_limit_violations),
            json!(m.qp.solves),
            p50,
            p99,
        ]
    }
}

/// Runs every scheme of [`SCHEMES`] on `p` (in parallel) and returns the rows in order.
pub fn run_all(ls: &LoadedScenario, p: &Prepared) -> Result<Vec<Row>> {
    SCHEMES
        .par_iter()
        .map(|(scheme, label)| {
            let mut settings = p.settings.clone();
            settings.controller.scheme = *scheme;
            let q = Prepared {
                settings,
                reference: p.reference.clone(),
                plan: None,
            };
            let (_, res) = simulate(&q, &ls.origin, false)
                .with_context(|| format!("scheme {}", scheme.as_str()))?;
            Ok(Row {
                scheme: *scheme,
                label,
                metrics: res.metrics,
            })
        })
        .collect()
}

/// Runs every scheme, prints the table and writes `compare.csv`, `compare.json` and
/// `compare.md` into `out` (shared by `compare` and `run --compare`).
pub fn table(ls: &LoadedScenario, p: &Prepared, out: &Path) -> Result<Vec<Row>> {
    let rows = run_all(ls, p)?;
    let seed = p.settings.simulation.seed;
    println!();
    let plant = plant_name(p.settings.plant.model);
    print!("{}", console_table(&ls.origin, plant, seed, &rows));
    println!("{}", reading_note(plant));
    write_csv(&out.join("compare.csv"), &rows)?;
    let json_rows: Vec<Value> = rows
        .iter()
        .map(|r| {
            let mut o = serde_json::Map::new();
            for ((name, _), v) in COLUMNS.iter().zip(r.values()) {
                o.insert((*name).into(), v);
            }
            o.insert("label".into(), json!(r.label));
            o.insert("metrics".into(), metrics_json(&r.metrics));
            Value::Object(o)
        })
        .collect();
    let units: serde_json::Map<String, Value> = COLUMNS
        .iter()
        .filter(|(_, u)| !u.is_empty())
        .map(|(n, u)| ((*n).to_string(), json!(u)))
        .collect();
    io::write_json(
        &out.join("compare.json"),
        &json!({"scenario": ls.origin, "seed": seed, "units": units, "rows": json_rows}),
    )?;
    let md = markdown(&ls.origin, plant, seed, &rows);
    std::fs::write(out.join("compare.md"), md)
        .with_context(|| format!("cannot write {}", out.join("compare.md").display()))?;
    Ok(rows)
}

/// The metrics of one scheme as JSON (the `metrics` of `compare.json`).
fn metrics_json(m: &Metrics) -> serde_json::Value {
    serde_json::to_value(m).expect("metrics serialize")
}

/// `compare.csv`: [`COLUMNS`], empty cells where a value does not apply.
fn write_csv(path: &Path, rows: &[Row]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("cannot write {}", path.display()))?;
    w.write_record(COLUMNS.iter().map(|c| c.0))?;
    for r in rows {
        w.write_record(r.values().iter().map(|v| match v {
            Value::Null => String::new(),
            Value::String(s) => s.clone(),
            Value::Number(n) => match n.as_f64() {
                Some(f) if n.is_f64() => io::format_num(f),
                _ => n.to_string(),
            },
            other => other.to_string(),
        }))?;
    }
    w.flush()?;
    Ok(())
}

/// The printed columns: header, unit, and the row's text.
type Cell = (&'static str, &'static str, fn(&Row) -> String);

fn cells() -> [Cell; 12] {
    fn qp_time(r: &Row, p99: bool) -> String {
        let t = &r.metrics.qp.solve_time_us;
        if r.metrics.qp.solves == 0 {
            "-".into()
        } else {
            format!("{:.0}", if p99 { t.p99 } else { t.p50 })
        }
    }
    [
        ("lat RMS", "[m]", |r| format!("{:.4}", r.metrics.rms.lat)),
        ("lat max", "[m]", |r| format!("{:.4}", r.metrics.max.lat)),
        ("head RMS", "[rad]", |r| {
            format!("{:.5}", r.metrics.rms.heading)
        }),
        ("spd RMS", "[m/s]", |r| {
            format!("{:.4}", r.metrics.rms.speed)
        }),
        ("lat acc", "[m/s^2]", |r| {
            format!("{:.3}", r.metrics.max_abs_lateral_accel)
        }),
        ("jerk", "[m/s^3]", |r| {
            format!("{:.3}", r.metrics.max_abs_jerk)
        }),
        ("steer rate", "[rad/s]", |r| {
            format!("{:.4}", r.metrics.max_abs_steer_rate)
        }),
        ("sat", "[steps]", |r| {
            r.metrics.input_limit_violations.to_string()
        }),
        ("QP fail", "", |r| r.metrics.qp.failures.to_string()),
        ("resets", "", |r| r.metrics.resets.to_string()),
        ("solve p50", "[us]", |r| qp_time(r, false)),
        ("solve p99", "[us]", |r| qp_time(r, true)),
    ]
}

/// The plant's name as `plant.model` spells it, with what it is.
fn plant_name(model: mptrack_sim::plant::PlantModel) -> &'static str {
    match model {
        mptrack_sim::plant::PlantModel::Kinematic => {
            "kinematic plant (plant.model = \"kinematic\", the controller's own model)"
        }
        mptrack_sim::plant::PlantModel::SingleTrack => {
            "single-track plant (plant.model = \"single_track\", tyres)"
        }
    }
}

/// How to read the table: which plant it is, and where the schemes are compared properly.
fn reading_note(plant: &str) -> String {
    format!(
        "All schemes ran on the {plant}. The ranking depends on the plant: \
         docs/comparison.md has this table for every shipped scenario on both plants \
         (on the kinematic plant, the default and the controller's own model, the baselines \
         can track closer than the full scheme)."
    )
}

fn console_table(origin: &str, plant: &str, seed: u64, rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "comparison on {origin} ({plant}, seed {seed}):");
    let cs = cells();
    let _ = write!(s, "{:<32}", "scheme");
    for (h, _, _) in &cs {
        let _ = write!(s, " {h:>10}");
    }
    let _ = write!(s, "\n{:<32}", "");
    for (_, u, _) in &cs {
        let _ = write!(s, " {u:>10}");
    }
    s.push('\n');
    for r in rows {
        let _ = write!(s, "{:<32}", r.label);
        for (_, _, f) in &cs {
            let _ = write!(s, " {:>10}", f(r));
        }
        s.push('\n');
    }
    s
}

/// `compare.md`: the same table in Markdown.
fn markdown(origin: &str, plant: &str, seed: u64, rows: &[Row]) -> String {
    let cs = cells();
    let mut s = format!(
        "Comparison on {origin} ({plant}, seed {seed}); docs/comparison.md compares the \
         schemes on every shipped scenario on both plants.\n\n| scheme |"
    );
    for (h, u, _) in &cs {
        let _ = if u.is_empty() {
            write!(s, " {h} |")
        } else {
            write!(s, " {h} {u} |")
        };
    }
    s.push_str("\n|---|");
    for _ in &cs {
        s.push_str("---:|");
    }
    s.push('\n');
    for r in rows {
        let _ = write!(s, "| {} |", r.scheme.as_str());
        for (_, _, f) in &cs {
            let _ = write!(s, " {} |", f(r));
        }
        s.push('\n');
    }
    s
}

/// Runs the command.
pub fn run(ls: &LoadedScenario, o: &CompareOptions) -> Result<()> {
    let p = prepare(
        ls,
        &Overrides {
            seed: o.seed,
            solver: o.solver,
            reference: o.reference.clone(),
        },
    )?;
    io::ensure_dir(&o.out)?;
    if let Some(plan) = &p.plan {
        write_plan(&o.out.join("reference_plan.csv"), plan)?;
    }
    table(ls, &p, &o.out)?;
    println!("wrote {}", o.out.display());
    Ok(())
}
