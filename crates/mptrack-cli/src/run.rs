//! `mptrack run`: the closed loop of Sec. IV.B, its log, metrics, plots and comparison.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mptrack::control::reference_inputs;
use mptrack::model::idx;
use mptrack::qp::SolverKind;
use mptrack_sim::safety::SafetyMetrics;
use mptrack_sim::sim::{ClosedLoop, ClosedLoopSettings, Metrics, SimResult};
use mptrack_sim::summary::{Outcome, RunOutcome, RunSummary};

use crate::io;
use crate::pipeline::{Overrides, Prepared, prepare, simulate, write_plan};
use crate::plot::{Figure, LegendPosition, LineStyle, Panel, Series};
use crate::report::{ReportInput, TopView};
use crate::scenario_file::{self, LoadedScenario};

/// Options of `run`.
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Seed override.
    pub seed: Option<u64>,
    /// Backend override.
    pub solver: Option<SolverKind>,
    /// Run every scheme and write the comparison table.
    pub compare: bool,
    /// Reference CSV overriding the scenario's.
    pub reference: Option<PathBuf>,
    /// Also write the run as MCAP for Foxglove ([`crate::mcap_log`]).
    pub mcap: bool,
    /// The solution's vehicle model and vehicle (CommonRoad scenarios).
    pub commonroad: crate::commonroad::CommonRoadOptions,
}

impl RunOptions {
    /// The overrides of the scenario's run.
    pub fn overrides(&self) -> Overrides {
        Overrides {
            seed: self.seed,
            solver: self.solver,
            reference: self.reference.clone(),
        }
    }
}

/// Runs the command.
pub fn run(ls: &LoadedScenario, o: &RunOptions) -> Result<()> {
    let remapped = scenario_file::for_vehicle(ls, o.commonroad.vehicle, &o.commonroad.map)?;
    let ls = remapped.as_ref().unwrap_or(ls);
    let p = prepare(ls, &o.overrides())?;
    io::ensure_dir(&o.out)?;
    if let Some(plan) = &p.plan {
        write_plan(&o.out.join("reference_plan.csv"), plan)?;
        println!(
            "motion plan: {} (cost {:.1}, {} of {} candidates feasible)",
            plan.maneuver, plan.cost, plan.feasible, plan.candidates
        );
    }
    let (cl, res) = simulate(&p, &ls.origin, true)?;
    write_log(&o.out.join("log.csv"), &res)?;
    if o.mcap {
        let path = o.out.join(crate::mcap_log::FILE_NAME);
        let w = crate::mcap_log::write(&path, &ls.scenario, &p.settings, &res)?;
        println!(
            "wrote {} ({} messages, {:.2} MB, {:.0} ms)",
            path.display(),
            w.messages,
            w.bytes as f64 / 1e6,
            w.elapsed.as_secs_f64() * 1e3
        );
    }
    let mut summary = RunSummary::new(&ls.scenario, &res);
    summary.goal = crate::commonroad::goal_verdict(ls, &res, &o.commonroad);
    let metrics = serde_json::to_value(&summary).context("metrics.json")?;
    if let Some(key) = io::first_null(&metrics, "") {
        anyhow::bail!("metrics.json: `{key}` is not finite (NaN or infinite): not written");
    }
    io::write_json(&o.out.join("metrics.json"), &metrics)?;
    if let Some(path) = crate::commonroad::write_solution(ls, &res, &o.commonroad, &o.out)? {
        println!("CommonRoad solution: {}", path.display());
    }
    let figures = plot_run(&o.out, &cl, &res, &p.settings)?;
    print_summary(&ls.origin, &p, &res.metrics);
    if let Some(sm) = &summary.safety {
        print_safety(sm);
    }
    if o.compare {
        crate::compare::table(ls, &p, &o.out)?;
    }
    let outcome = summary.outcome.clone();
    let goal = summary.goal.clone();
    let report = o.out.join("report.html");
    crate::report::write_report(&report, &report_input(ls, o, &p, &res, summary, figures)?)?;
    println!("wrote {}; report: {}", o.out.display(), report.display());
    if outcome.outcome != Outcome::Tracked {
        return Err(BadOutcome {
            origin: ls.origin.clone(),
            outcome,
        }
        .into());
    }
    if let Some(g) = goal
        && !g.reached
    {
        return Err(GoalMissed {
            origin: ls.origin.clone(),
            verdict: g,
        }
        .into());
    }
    Ok(())
}

/// Exit status of a run of a CommonRoad scenario that did not reach its planning
/// problem's goal (`goal.reached = false` in `metrics.json`).
pub const EXIT_GOAL_MISSED: u8 = 5;

/// A run of a CommonRoad scenario that finished, wrote every output and tracked its
/// reference, but whose solution does not reach the goal: an error with its own exit
/// status, [`EXIT_GOAL_MISSED`].
#[derive(Debug)]
pub struct GoalMissed {
    /// The scenario's file.
    pub origin: String,
    /// The goal's verdict.
    pub verdict: mptrack_sim::commonroad::GoalVerdict,
}

impl std::fmt::Display for GoalMissed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the run of {} missed the goal of its planning problem (`goal` in metrics.json): at \
             time step {}, {}",
            self.origin,
            self.verdict.time_step,
            self.verdict.missed().join(", ")
        )
    }
}

impl std::error::Error for GoalMissed {}

/// Exit status of a run in which every trajectory optimization failed.
pub const EXIT_OPTIMIZER_NEVER_SUCCEEDED: u8 = 3;

/// Exit status of a run whose plant ended farther than
/// [`mptrack_sim::summary::MAX_FINAL_DISTANCE`] from its reference.
pub const EXIT_DIVERGED: u8 = 4;

/// A run that finished and wrote every output, but did not track its reference
/// (`outcome` in `metrics.json`): an error with its own exit status.
#[derive(Debug)]
pub struct BadOutcome {
    /// The scenario's origin (its file, or the built-in name).
    pub origin: String,
    /// What the run came to, and why.
    pub outcome: RunOutcome,
}

impl BadOutcome {
    /// The exit status of `mptrack run` for this outcome.
    pub fn exit_status(&self) -> u8 {
        match self.outcome.outcome {
            Outcome::OptimizerNeverSucceeded => EXIT_OPTIMIZER_NEVER_SUCCEEDED,
            Outcome::Diverged => EXIT_DIVERGED,
            Outcome::Tracked => 0,
        }
    }
}

impl std::fmt::Display for BadOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the run of {} did not track its reference (outcome `{}` in metrics.json): {}",
            self.origin,
            self.outcome.outcome.as_str(),
            self.outcome.verdict
        )
    }
}

impl std::error::Error for BadOutcome {}

fn print_summary(origin: &str, p: &Prepared, m: &Metrics) {
    println!(
        "{origin}: {:.1} s closed loop, seed {}, solver {}",
        p.settings.simulation.duration,
        p.settings.simulation.seed,
        p.settings.optimizer.solver.as_str()
    );
    println!("  tracking error against the reference   RMS        max");
    println!(
        "    longitudinal [m]                  {:>8.4} {:>10.4}",
        m.rms.lon, m.max.lon
    );
    println!(
        "    lateral [m]                       {:>8.4} {:>10.4}",
        m.rms.lat, m.max.lat
    );
    println!(
        "    heading [rad]                     {:>8.4} {:>10.4}",
        m.rms.heading, m.max.heading
    );
    println!(
        "    speed [m/s]                       {:>8.4} {:>10.4}",
        m.rms.speed, m.max.speed
    );
    println!(
        "  QP: {} solves, {} failures, max {} iterations, solve time mean {:.1} us, p99 {:.1} us, max {:.1} us",
        m.qp.solves,
        m.qp.failures,
        m.qp.iterations_max,
        m.qp.solve_time_us.mean,
        m.qp.solve_time_us.p99,
        m.qp.solve_time_us.max
    );
    println!(
        "  TVLQR: {} passes, mean {:.1} us, p99 {:.1} us; resets {}; saturated steps {}",
        m.lqr.updates, m.lqr.time_us.mean, m.lqr.time_us.p99, m.resets, m.input_limit_violations
    );
    println!(
        "  max |lateral accel| {:.3} m/s^2, max |jerk| {:.3} m/s^3, max |steer rate| {:.4} rad/s, realtime factor {:.0}",
        m.max_abs_lateral_accel, m.max_abs_jerk, m.max_abs_steer_rate, m.realtime_factor
    );
}

fn print_safety(sm: &SafetyMetrics) {
    let fmt_h = |h: Option<f64>| {
        h.map(|v| format!("{v:.2} s"))
            .unwrap_or_else(|| "none (no leader)".into())
    };
    println!("  safety (actual trajectory):");
    for (name, d) in &sm.min_distance {
        println!("    min distance to {name:<12} {d:>8.3} m");
    }
    println!(
        "    min time headway {} (in lane: {}), overlap: {}",
        fmt_h(sm.min_time_headway),
        fmt_h(sm.min_time_headway_settled),
        if sm.overlap { "YES" } else { "no" }
    );
}

/// `log.csv`: one row per feedback step ([`mptrack_sim::sim::LOG_COLUMNS`]).
pub fn write_log(path: &Path, res: &SimResult) -> Result<()> {
    io::write_csv(
        path,
        &mptrack_sim::sim::LOG_COLUMNS,
        res.log.iter().map(|r| r.values().to_vec()),
    )
}

fn col(
    rows: &[mptrack_sim::sim::LogRow],
    f: impl Fn(&mptrack_sim::sim::LogRow) -> f64,
) -> Vec<f64> {
    rows.iter().map(f).collect()
}

/// The three figures of a run.
pub fn run_figures(
    cl: &ClosedLoop,
    res: &SimResult,
    s: &ClosedLoopSettings,
) -> [(String, Figure); 3] {
    let log = &res.log;
    let t = col(log, |r| r.t);
    let ref_sel = |i: usize| col(log, move |r| r.reference[i]);
    let mut sy = Panel::new("Tracking profile (s-y)", "s [m]", "y [m]");
    sy.series.push(
        Series::new("reference", ref_sel(idx::S), ref_sel(idx::Y))
            .with_style(LineStyle::Dashed)
            .with_color(7),
    );
    sy.series.push(
        Series::new(
            "nominal",
            col(log, |r| r.nom[idx::S]),
            col(log, |r| r.nom[idx::Y]),
        )
        .with_color(0),
    );
    sy.series.push(
        Series::new(
            "actual",
            col(log, |r| r.plant[idx::S]),
            col(log, |r| r.plant[idx::Y]),
        )
        .with_style(LineStyle::DashDot)
        .with_color(2),
    );
    // Lane changes to the left leave the lower right of these panels empty.
    sy.legend = LegendPosition::LowerRight;
    let mut yt = Panel::new("Lateral position", "t [s]", "y [m]");
    yt.legend = LegendPosition::LowerRight;
    yt.series.push(
        Series::new("reference", t.clone(), ref_sel(idx::Y))
            .with_style(LineStyle::Dashed)
            .with_color(7),
    );
    yt.series
        .push(Series::new("nominal", t.clone(), col(log, |r| r.nom[idx::Y])).with_color(0));
    yt.series.push(
        Series::new("actual", t.clone(), col(log, |r| r.plant[idx::Y]))
            .with_style(LineStyle::DashDot)
            .with_color(2),
    );
    let mut vt = Panel::new("Speed", "t [s]", "v [m/s]");
    vt.series.push(
        Series::new("reference", t.clone(), ref_sel(idx::V))
            .with_style(LineStyle::Dashed)
            .with_color(7),
    );
    vt.series
        .push(Series::new("nominal", t.clone(), col(log, |r| r.nom[idx::V])).with_color(0));
    vt.series.push(
        Series::new("actual", t.clone(), col(log, |r| r.plant[idx::V]))
            .with_style(LineStyle::DashDot)
            .with_color(2),
    );
    // Inputs: the reference-derived input (eq. 3 without the lags), feedforward, applied.
    let dt = s.optimizer.dt;
    let t0 = cl.t0;
    let n = (cl.duration / dt).floor() as usize;
    let ri = reference_inputs(&cl.reference, t0, dt, n, s.vehicle.wheelbase);
    let tr: Vec<f64> = (0..n).map(|k| t0 + k as f64 * dt).collect();
    let mut steer = Panel::new("Steering input", "t [s]", "delta_in [rad]");
    steer.legend_room = true;
    steer.series.push(
        Series::new(
            "derived from the reference",
            tr.clone(),
            ri.iter().map(|u| u[0]).collect(),
        )
        .with_style(LineStyle::Dashed)
        .with_color(7),
    );
    steer
        .series
        .push(Series::new("feedforward", t.clone(), col(log, |r| r.u_ff[0])).with_color(0));
    steer.series.push(
        Series::new("applied", t.clone(), col(log, |r| r.u_cmd[0]))
            .with_style(LineStyle::DashDot)
            .with_color(2),
    );
    let mut accel = Panel::new("Acceleration input", "t [s]", "alpha_in [m/s^2]");
    accel.legend_room = true;
    accel.series.push(
        Series::new(
            "derived from the reference",
            tr,
            ri.iter().map(|u| u[1]).collect(),
        )
        .with_style(LineStyle::Dashed)
        .with_color(7),
    );
    accel
        .series
        .push(Series::new("feedforward", t.clone(), col(log, |r| r.u_ff[1])).with_color(0));
    accel.series.push(
        Series::new("applied", t.clone(), col(log, |r| r.u_cmd[1]))
            .with_style(LineStyle::DashDot)
            .with_color(2),
    );
    let err_panel = |title: &str, unit: &str, f: fn(&mptrack_sim::sim::LogRow) -> f64| {
        let mut p = Panel::new(title, "t [s]", unit);
        p.series
            .push(Series::new("plant - reference", t.clone(), col(log, f)).with_color(3));
        p.hlines.push((0.0, LineStyle::Dashed));
        p
    };
    let errors = Figure::new(vec![
        err_panel("Longitudinal error", "e_lon [m]", |r| r.err.lon),
        err_panel("Lateral error", "e_lat [m]", |r| r.err.lat),
        err_panel("Heading error", "e_heading [rad]", |r| r.err.heading),
        err_panel("Speed error", "e_speed [m/s]", |r| r.err.speed),
    ]);
    [
        ("tracking".to_string(), Figure::new(vec![sy, yt, vt])),
        ("inputs".to_string(), Figure::new(vec![steer, accel])),
        ("errors".to_string(), errors),
    ]
}

/// Writes the figures as SVG and PNG; returns each figure's SVG text and caption.
fn plot_run(
    out: &Path,
    cl: &ClosedLoop,
    res: &SimResult,
    s: &ClosedLoopSettings,
) -> Result<Vec<(String, String)>> {
    let mut svgs = Vec::new();
    for (name, fig) in run_figures(cl, res, s) {
        crate::plot::write_figure(&fig, &out.join(&name))?;
        let caption = match name.as_str() {
            "tracking" => {
                "Tracking profile of the feedback-feedforward scheme: reference, nominal and actual paths in the s-y plane, lateral position and speed over time."
            }
            "inputs" => {
                "Control inputs: the input derived from the reference with eq. 3 without the lags (dashed grey), the feedforward from the trajectory optimization (blue), and the applied input of the closed loop (green dash-dot)."
            }
            _ => {
                "Tracking errors of the plant against the reference in the reference's path frame."
            }
        };
        svgs.push((crate::plot::figure_svg_string(&fig)?, caption.to_string()));
    }
    Ok(svgs)
}

/// The report's input for a finished run.
fn report_input(
    ls: &LoadedScenario,
    o: &RunOptions,
    p: &Prepared,
    res: &SimResult,
    summary: RunSummary,
    figures: Vec<(String, String)>,
) -> Result<ReportInput> {
    let mut scenario = ls.scenario.clone();
    scenario.simulation.seed = p.settings.simulation.seed;
    scenario.optimizer.solver = p.settings.optimizer.solver;
    let scenario_toml = toml::to_string(&scenario).context("scenario as TOML")?;
    let mut plan_summary = Vec::new();
    if let Some(plan) = &p.plan {
        plan_summary.push(("maneuver".into(), plan.maneuver.to_string()));
        plan_summary.push(("plan cost".into(), format!("{:.2}", plan.cost)));
        plan_summary.push((
            "candidates".into(),
            format!("{} feasible of {}", plan.feasible, plan.candidates),
        ));
        for (a, d) in scenario.actors.iter().zip(&plan.min_clearance) {
            plan_summary.push((
                format!("planned clearance to {}", a.name),
                format!("{d:.3} m"),
            ));
        }
        let h = |v: f64| {
            if v.is_finite() {
                format!("{v:.2} s")
            } else {
                "no leader".into()
            }
        };
        plan_summary.push(("planned min time headway".into(), h(plan.min_headway)));
        plan_summary.push((
            "planned min time headway after the merge".into(),
            h(plan.min_headway_after_merge),
        ));
    }
    if o.reference.is_some() {
        plan_summary.push(("reference".into(), "from --reference".into()));
    }
    let top_view = match (&scenario.road, &scenario.host) {
        (Some(road), Some(host)) => Some(TopView {
            road: road.clone(),
            actors: scenario.actors.clone(),
            host: *host,
            t: res.log.iter().map(|r| r.t).collect(),
            actual: res.log.iter().map(|r| r.plant).collect(),
            nominal: res.log.iter().map(|r| r.nom).collect(),
            planned_t: p.reference.times().to_vec(),
            planned: p.reference.states().to_vec(),
        }),
        _ => None,
    };
    Ok(ReportInput {
        title: scenario.name.clone().unwrap_or_else(|| ls.origin.clone()),
        origin: ls.origin.clone(),
        scenario_toml,
        summary,
        plan_summary,
        figures,
        top_view,
    })
}

#[cfg(test)]
mod tests {
    use mptrack_sim::safety::SafetyMetrics;
    use mptrack_sim::sim::Metrics;
    use mptrack_sim::summary::RunSummary;

    /// The top-level keys of `metrics.json`, a public interface (README, output files):
    /// what [`RunSummary`] serialises to.
    const KEYS: [&str; 17] = [
        "faults",
        "final_distance",
        "input_limit_violations",
        "lqr",
        "margins",
        "max",
        "max_abs_jerk",
        "max_abs_lateral_accel",
        "max_abs_steer_rate",
        "max_to_nominal",
        "outcome",
        "qp",
        "realtime_factor",
        "resets",
        "rms",
        "rms_to_nominal",
        "verdict",
    ];

    fn keys(v: &serde_json::Value) -> Vec<String> {
        v.as_object().expect("an object").keys().cloned().collect()
    }

    #[test]
    fn summary_serialises_to_the_metrics_json_keys() {
        let mut s = RunSummary {
            metrics: Metrics::default(),
            safety: None,
            outcome: mptrack_sim::summary::RunOutcome::of(&Metrics::default(), None),
            goal: None,
        };
        let v = serde_json::to_value(&s).expect("serialise");
        assert_eq!(keys(&v), KEYS);
        assert_eq!(
            keys(&v["qp"]),
            ["failures", "iterations_max", "solve_time_us", "solves"]
        );
        assert_eq!(
            keys(&v["margins"]),
            [
                "max_crossover",
                "min_delay_margin",
                "min_phase_margin_deg",
                "samples",
                "without_crossover"
            ]
        );
        assert_eq!(
            keys(&v["qp"]["solve_time_us"]),
            ["max", "mean", "p50", "p99"]
        );
        assert_eq!(keys(&v["lqr"]), ["time_us", "updates"]);
        assert_eq!(keys(&v["rms"]), ["heading", "lat", "lon", "speed"]);
        s.safety = Some(SafetyMetrics {
            min_distance: [("van".to_owned(), 1.5)].into(),
            min_time_headway: None,
            min_time_headway_settled: Some(2.0),
            overlap: false,
        });
        let v = serde_json::to_value(&s).expect("serialise");
        let mut with_safety = KEYS.to_vec();
        with_safety.push("safety");
        with_safety.sort_unstable();
        assert_eq!(keys(&v), with_safety);
        assert_eq!(
            v["safety"],
            serde_json::json!({
                "min_distance": {"van": 1.5},
                "min_time_headway_settled": 2.0,
                "overlap": false
            })
        );
    }
}
