//! `mptrack optimize`: one trajectory optimization (Sec. III.A), its files and plots.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use mptrack::model::{State, idx};
use mptrack::optimizer::TrajectoryOptimizer;
use mptrack::optimizer::WorkingFrame;
use mptrack::qp::{DenseQp, INF_BOUND, SolveStatus, SolverKind};
use serde_json::json;

use crate::io;
use crate::plot::{Figure, LineStyle, Panel, Series};
use crate::scenario_file::{self, LoadedScenario};

/// Options of `optimize`.
pub struct OptimizeOptions {
    /// Reference CSV overriding the scenario's.
    pub reference: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Backend override.
    pub solver: Option<SolverKind>,
    /// Write `qp.json`.
    pub dump_qp: bool,
}

/// Runs the command; returns an error (non-zero exit) on bad input or a failed solve.
pub fn run(ls: &LoadedScenario, o: &OptimizeOptions) -> Result<()> {
    use anyhow::Context as _;
    run_inner(ls, o).with_context(|| format!("optimizing {}", ls.origin))
}

fn run_inner(ls: &LoadedScenario, o: &OptimizeOptions) -> Result<()> {
    let sc = &ls.scenario;
    let reference = scenario_file::load_reference(ls, o.reference.as_deref())?;
    let mut settings = sc.optimizer.clone();
    if let Some(s) = o.solver {
        settings.solver = s;
    }
    let t0 = reference.t_start();
    let x0_world = sc.initial_state(&reference, t0);
    let u_prev = sc.previous_inputs();
    // In the path frame the optimizer works on the reference in path coordinates; what is
    // written out is converted back to world coordinates.
    let frame = WorkingFrame::new(settings.frame, &reference)?;
    let x0 = frame.to_local(&x0_world);
    let reference = frame.reference();
    let to_world = |xs: &[State]| -> Vec<State> { xs.iter().map(|x| frame.to_world(x)).collect() };
    let mut opt = TrajectoryOptimizer::new(settings.clone(), sc.vehicle)?;
    opt.build(reference, t0, &x0, &u_prev).map_err(|e| {
        anyhow::anyhow!(
            "{e} (reference of {}; optimizer.horizon = {}, optimizer.dt = {})",
            ls.origin,
            settings.horizon,
            settings.dt
        )
    })?;
    opt.check_strict_convexity()?;
    let start = Instant::now();
    let info = opt.solve(reference, t0, &x0, &u_prev)?;
    let build_solve = start.elapsed();
    io::ensure_dir(&o.out)?;
    // `riccati` does not form P while solving: form it for the dump.
    if o.dump_qp {
        opt.form_hessian();
    }
    let qp = opt.qp();
    let x = opt.solution();
    let summary = json!({
        "scenario": ls.origin,
        "solver": opt.solver_name(),
        "status": info.status.as_str(),
        "iterations": info.iterations,
        "solve_time_us": info.solve_time.as_secs_f64() * 1e6,
        "build_solve_time_us": build_solve.as_secs_f64() * 1e6,
        "objective": opt.objective(),
        "kkt_residual": info.kkt.max(),
        "max_constraint_violation": qp.max_violation(x),
        "variables": qp.n(),
        "inequalities": qp.inequalities(),
        "horizon": settings.horizon,
        "dt": settings.dt,
    });
    io::write_json(&o.out.join("summary.json"), &summary)?;
    if o.dump_qp {
        io::write_json(&o.out.join("qp.json"), &qp_json(qp, x))?;
    }
    match info.status {
        SolveStatus::Solved => {}
        SolveStatus::Infeasible => bail!(
            "the QP is infeasible: no input sequence satisfies optimizer.steer_input_limits, \
             optimizer.accel_input_limits, the rate limits and optimizer.state_constraints \
             from the initial state (summary written to {})",
            o.out.join("summary.json").display()
        ),
        s => bail!(
            "the QP solver ({}) stopped with status {} after {} iterations",
            opt.solver_name(),
            s.as_str(),
            info.iterations
        ),
    }
    let dt = settings.dt;
    let times: Vec<f64> = (0..=settings.horizon).map(|k| t0 + k as f64 * dt).collect();
    let reference_window = to_world(opt.reference_window());
    let nominal = to_world(opt.nominal());
    io::write_states_csv(&o.out.join("reference.csv"), &times, &reference_window)?;
    io::write_states_csv(&o.out.join("nominal.csv"), &times, &nominal)?;
    io::write_csv(
        &o.out.join("feedforward.csv"),
        &["t", "delta_in", "alpha_in"],
        opt.feedforward()
            .iter()
            .enumerate()
            .map(|(k, u)| vec![times[k], u[0], u[1]]),
    )?;
    plot(
        &o.out,
        &times,
        &reference_window,
        &nominal,
        opt.feedforward(),
        &settings,
    )?;
    println!(
        "{}: {} in {} iterations, J = {:.6}, KKT residual {:.1e}, {} variables, {} inequalities",
        opt.solver_name(),
        info.status.as_str(),
        info.iterations,
        opt.objective(),
        info.kkt.max(),
        qp.n(),
        qp.inequalities()
    );
    println!(
        "solve {:.1} us, build+solve {:.1} us; wrote {}",
        info.solve_time.as_secs_f64() * 1e6,
        build_solve.as_secs_f64() * 1e6,
        o.out.display()
    );
    Ok(())
}

/// `qp.json`: `min 1/2 x'Px + q'x` s.t. `l <= A x <= u`, bounds as identity rows first.
pub fn qp_json(qp: &DenseQp, x: &[f64]) -> serde_json::Value {
    let n = qp.n();
    let clip = |v: f64| v.clamp(-INF_BOUND, INF_BOUND);
    let p: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| qp.p[(i, j)]).collect())
        .collect();
    let mut a: Vec<Vec<f64>> = Vec::with_capacity(n + qp.m());
    let mut l = Vec::new();
    let mut u = Vec::new();
    for i in 0..n {
        a.push((0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect());
        l.push(clip(qp.lb[i]));
        u.push(clip(qp.ub[i]));
    }
    for r in 0..qp.m() {
        a.push((0..n).map(|j| qp.a[(r, j)]).collect());
        l.push(clip(qp.l[r]));
        u.push(clip(qp.u[r]));
    }
    json!({"P": p, "q": qp.q.as_slice(), "A": a, "l": l, "u": u, "x": x})
}

fn col(x: &[State], i: usize) -> Vec<f64> {
    x.iter().map(|s| s[i]).collect()
}

fn plot(
    out: &Path,
    t: &[f64],
    reference: &[State],
    nominal: &[State],
    ff: &[mptrack::model::Input],
    settings: &mptrack::optimizer::OptimizerSettings,
) -> Result<()> {
    let mut sy = Panel::new("Reference and optimized trajectory", "s [m]", "y [m]");
    sy.series.push(
        Series::new("reference", col(reference, idx::S), col(reference, idx::Y))
            .with_style(LineStyle::Points)
            .with_color(0),
    );
    sy.series.push(
        Series::new(
            "optimized (nominal)",
            col(nominal, idx::S),
            col(nominal, idx::Y),
        )
        .with_color(2),
    );
    let mut vt = Panel::new("Speed", "t [s]", "v [m/s]");
    vt.series.push(
        Series::new("reference", t.to_vec(), col(reference, idx::V))
            .with_style(LineStyle::Dashed)
            .with_color(0),
    );
    vt.series
        .push(Series::new("optimized (nominal)", t.to_vec(), col(nominal, idx::V)).with_color(2));
    let tu: Vec<f64> = t[..ff.len()].to_vec();
    let mut steer = Panel::new("Steering input", "t [s]", "delta_in [rad]");
    steer.legend_room = true;
    steer.series.push(
        Series::new(
            "feedforward delta_in",
            tu.clone(),
            ff.iter().map(|u| u[0]).collect(),
        )
        .with_color(1),
    );
    steer.series.push(
        Series::new(
            "steering angle delta (nominal)",
            t.to_vec(),
            col(nominal, idx::DELTA),
        )
        .with_style(LineStyle::Dashed)
        .with_color(3),
    );
    for lim in settings.steer_input_limits {
        steer.hlines.push((lim, LineStyle::Dashed));
    }
    let mut accel = Panel::new("Acceleration input", "t [s]", "alpha_in [m/s^2]");
    accel.legend_room = true;
    accel.series.push(
        Series::new(
            "feedforward alpha_in",
            tu,
            ff.iter().map(|u| u[1]).collect(),
        )
        .with_color(1),
    );
    accel.series.push(
        Series::new(
            "acceleration alpha (nominal)",
            t.to_vec(),
            col(nominal, idx::ALPHA),
        )
        .with_style(LineStyle::Dashed)
        .with_color(3),
    );
    for lim in settings.accel_input_limits {
        accel.hlines.push((lim, LineStyle::Dashed));
    }
    crate::plot::write_figure(&Figure::new(vec![sy, vt]), &out.join("trajectory"))?;
    crate::plot::write_figure(&Figure::new(vec![steer, accel]), &out.join("inputs"))?;
    Ok(())
}
