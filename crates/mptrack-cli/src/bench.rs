//! `mptrack bench`: build+solve times of the paper test for each backend, cold and warm;
//! the TVLQR pass, the control step, the closed loop's trajectory optimizations and its
//! realtime factor; the scaling of the cold solve in the horizon `N` and the order `M`.
//!
//! Speed is measured here (and in `cargo bench`), never asserted in tests.

use std::time::Instant;

use anyhow::Result;
use mptrack::lqr::Tvlqr;
use mptrack::model::Input;
use mptrack::optimizer::TrajectoryOptimizer;
use mptrack::qp::{SolveStatus, SolverKind};
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{ClosedLoop, Tick, TimeStats, percentile};
use serde_json::json;

/// One measured case.
pub struct Case {
    /// Backend name.
    pub backend: &'static str,
    /// `cold` or `warm`.
    pub start: &'static str,
    /// Median build+solve time \[us\].
    pub median_us: f64,
    /// 99th percentile \[us\].
    pub p99_us: f64,
    /// Number of solves.
    pub solves: usize,
}

/// Times `solves` build+solve calls of the paper test.
pub fn measure(kind: SolverKind, warm: bool, solves: usize) -> Result<Case> {
    let sc = Scenario::paper_trajectory_optimization();
    let reference = sc.segment_reference().expect("paper test has segments")?;
    let x0 = sc.initial_state(&reference, 0.0);
    let up = sc.previous_inputs();
    let mut settings = sc.optimizer.clone();
    settings.solver = kind;
    let mut opt = TrajectoryOptimizer::new(settings, sc.vehicle)?;
    // One untimed solve: warms caches and, for `warm`, provides the active set.
    let info = opt.solve(&reference, 0.0, &x0, &up)?;
    anyhow::ensure!(
        info.status == SolveStatus::Solved,
        "paper test did not solve: {:?}",
        info.status
    );
    let mut samples = Vec::with_capacity(solves);
    for _ in 0..solves {
        if !warm {
            opt.reset_warm_start();
        }
        let t = Instant::now();
        let info = opt.solve(&reference, 0.0, &x0, &up)?;
        samples.push(t.elapsed().as_secs_f64() * 1e6);
        anyhow::ensure!(
            info.status == SolveStatus::Solved,
            "solve failed: {:?}",
            info.status
        );
    }
    samples.sort_by(f64::total_cmp);
    Ok(Case {
        backend: kind.as_str(),
        start: if warm { "warm" } else { "cold" },
        median_us: percentile(&samples, 0.5),
        p99_us: percentile(&samples, 0.99),
        solves,
    })
}

/// Timing statistics \[us\] of a sample.
fn stats(v: Vec<f64>) -> serde_json::Value {
    let t = TimeStats::of(&v);
    json!({"samples": v.len(), "mean_us": t.mean, "median_us": t.p50,
           "p99_us": t.p99, "max_us": t.max})
}

/// The TVLQR backward pass (default horizon: 250 steps, 12 states) about the evasive
/// scenario's planned reference, `passes` times.
fn measure_tvlqr(passes: usize) -> Result<serde_json::Value> {
    let sc = Scenario::evasive_lane_change();
    let plan = sc.plan().expect("built-in has a road")?;
    let settings = &sc.feedback;
    let h = settings.horizon_steps(sc.optimizer.horizon_time());
    let mut lqr = Tvlqr::new(settings, sc.vehicle, h)?;
    let x: Vec<_> = (0..=h)
        .map(|k| plan.reference.sample(2.0 + k as f64 * settings.dt))
        .collect();
    let u = vec![Input::zeros(); h];
    let mut samples = Vec::with_capacity(passes);
    for _ in 0..passes {
        let t = Instant::now();
        let status = lqr.update(&x, &u);
        samples.push(t.elapsed().as_secs_f64() * 1e6);
        anyhow::ensure!(status.is_updated(), "TVLQR pass failed: {status:?}");
    }
    let mut v = stats(samples);
    v["horizon_steps"] = json!(h);
    Ok(v)
}

/// Every control step of the evasive lane change, timed one by one, over `runs` runs; and
/// the realtime factor of each whole run (controller, sensor and plant at 1 ms).
fn measure_closed_loop(
    runs: usize,
) -> Result<(serde_json::Value, serde_json::Value, serde_json::Value)> {
    let sc = Scenario::evasive_lane_change();
    let plan = sc.plan().expect("built-in has a road")?;
    let settings = sc.closed_loop_settings();
    let mut plain = Vec::new();
    let mut replan = Vec::new();
    let mut qp = Vec::new();
    let mut lqr = Vec::new();
    let mut factors = Vec::new();
    for _ in 0..runs {
        let mut cl = ClosedLoop::new(&settings, &plan.reference)?;
        let start = Instant::now();
        for k in 0..cl.steps() {
            let Tick {
                out,
                controller_time,
                ..
            } = cl.step(k);
            let us = controller_time.as_secs_f64() * 1e6;
            if let Some(info) = out.solve {
                replan.push(us);
                qp.push(info.solve_time.as_secs_f64() * 1e6);
                if let Some(l) = out.lqr_time {
                    lqr.push(l.as_secs_f64() * 1e6);
                }
            } else {
                plain.push(us);
            }
        }
        factors.push(cl.duration / start.elapsed().as_secs_f64());
    }
    factors.sort_by(f64::total_cmp);
    let (q, l, st) = (
        TimeStats::of(&qp),
        TimeStats::of(&lqr),
        TimeStats::of(&replan),
    );
    let rf = json!({"runs": runs, "duration_s": settings.simulation.duration,
        "realtime_factor_median": percentile(&factors, 0.5), "realtime_factor_min": factors[0],
        "realtime_factor": percentile(&factors, 0.5),
        "qp_p50_us": q.p50, "qp_p99_us": q.p99, "lqr_median_us": l.p50,
        "step_median_us": st.p50, "replans": qp.len()});
    Ok((stats(plain), stats(replan), rf))
}

/// Horizons `N` of the scaling table.
pub const SCALING_HORIZONS: [usize; 4] = [25, 50, 100, 200];
/// Difference orders `M` of the scaling table.
pub const SCALING_ORDERS: [usize; 4] = [0, 1, 2, 3];

/// Cold build+solve of the paper test with horizon `N` and `M` difference weights
/// `[1, 1]` (the paper's `R_1`), backend `kind`: median over `solves` calls \[us\]. The
/// reference is held at its end speed and heading past its last sample.
fn measure_scaling(kind: SolverKind, horizon: usize, order: usize, solves: usize) -> Result<f64> {
    let sc = Scenario::paper_trajectory_optimization();
    let mut settings = sc.optimizer.clone();
    settings.solver = kind;
    settings.horizon = horizon;
    settings.difference_weights = vec![[1.0, 1.0]; order];
    let reference = sc.segment_reference().expect("paper test has segments")?;
    let reference = reference.extended_to(
        reference.t_start() + settings.horizon_time() + settings.dt,
        settings.dt,
    )?;
    let x0 = sc.initial_state(&reference, 0.0);
    let up = vec![Input::zeros(); order.max(1)];
    let mut opt = TrajectoryOptimizer::new(settings, sc.vehicle)?;
    let t = reference.t_start();
    let info = opt.solve(&reference, t, &x0, &up)?;
    anyhow::ensure!(
        info.status == SolveStatus::Solved,
        "scaling case N = {horizon}, M = {order} did not solve: {:?}",
        info.status
    );
    let mut samples = Vec::with_capacity(solves);
    for _ in 0..solves {
        opt.reset_warm_start();
        let t0 = Instant::now();
        let info = opt.solve(&reference, t, &x0, &up)?;
        samples.push(t0.elapsed().as_secs_f64() * 1e6);
        anyhow::ensure!(info.status == SolveStatus::Solved, "solve failed");
    }
    samples.sort_by(f64::total_cmp);
    Ok(percentile(&samples, 0.5))
}

/// Runs the benchmark and prints a table or JSON.
pub fn run(solves: usize, as_json: bool) -> Result<()> {
    let solves = solves.max(1);
    let mut cases = Vec::new();
    // `riccati` last: `ratio_to_other` of own and clarabel stays the ratio between them,
    // and riccati's is its ratio to own.
    for kind in [SolverKind::Own, SolverKind::Clarabel, SolverKind::Riccati] {
        for warm in [false, true] {
            if !as_json {
                let start = if warm { "warm" } else { "cold" };
                eprintln!("measuring {} {start} ({solves} solves)...", kind.as_str());
            }
            cases.push(measure(kind, warm, solves)?);
        }
    }
    if !as_json {
        eprintln!("measuring the TVLQR pass and the closed loop...");
    }
    let tvlqr = measure_tvlqr(solves)?;
    let (step_plain, step_replan, closed_loop) = measure_closed_loop(20)?;
    if !as_json {
        eprintln!("measuring the scaling in N and M...");
    }
    let mut scaling = Vec::new();
    for &horizon in &SCALING_HORIZONS {
        for &order in &SCALING_ORDERS {
            // Fewer calls for the long horizons: the factorisation grows as N^3.
            let calls = (solves * 2500 / (horizon * horizon)).clamp(5, solves);
            let own = measure_scaling(SolverKind::Own, horizon, order, calls)?;
            let ric = measure_scaling(SolverKind::Riccati, horizon, order, calls)?;
            scaling.push((horizon, order, own, ric));
        }
    }
    let other = |c: &Case| {
        cases
            .iter()
            .find(|o| o.start == c.start && o.backend != c.backend)
            .map(|o| c.median_us / o.median_us)
            .unwrap_or(f64::NAN)
    };
    if as_json {
        let v: Vec<_> = cases
            .iter()
            .map(|c| {
                json!({"backend": c.backend, "start": c.start, "median_us": c.median_us,
                       "p99_us": c.p99_us, "solves": c.solves, "ratio_to_other": other(c)})
            })
            .collect();
        let doc = json!({
            "simd_level": mptrack::kernels::level().name(),
            "problem": "paper trajectory optimization (N = 50, 100 variables, 200 inequalities)",
            "cases": v,
            "tvlqr_pass": tvlqr,
            "control_step": {"feedback_only": step_plain, "with_optimization": step_replan},
            "closed_loop": closed_loop,
            "scaling": scaling.iter().map(|&(h, o, t, r)| json!({"horizon": h, "order": o,
                "median_us": t, "riccati_median_us": r})).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(());
    }
    println!(
        "SIMD level: {} (detected: {}; MPTRACK_SIMD=avx512|avx2|portable forces one)",
        mptrack::kernels::level(),
        mptrack::kernels::detected()
    );
    println!("paper test (N = 50: 100 variables, 200 inequalities), build+solve per call");
    println!(
        "{:<10} {:<6} {:>12} {:>12} {:>16}",
        "backend", "start", "median [us]", "p99 [us]", "median / other"
    );
    for c in &cases {
        println!(
            "{:<10} {:<6} {:>12.1} {:>12.1} {:>16.4}",
            c.backend,
            c.start,
            c.median_us,
            c.p99_us,
            other(c)
        );
    }
    println!(
        "(Clarabel has no warm start: its 'warm' rows repeat the cold solve; riccati's ratio \
         is to own.)"
    );
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    println!();
    println!(
        "{:<44} {:>12} {:>12} {:>12}",
        "evasive lane change", "median [us]", "p99 [us]", "max [us]"
    );
    let rows = [
        (
            format!(
                "TVLQR backward pass ({} steps, 12 states)",
                tvlqr["horizon_steps"]
            ),
            &tvlqr,
        ),
        (
            "control step, feedback only (4 of 5)".to_string(),
            &step_plain,
        ),
        (
            "control step with optimization + TVLQR".to_string(),
            &step_replan,
        ),
    ];
    for (name, v) in rows {
        println!(
            "{name:<44} {:>12.1} {:>12.1} {:>12.1}",
            f(v, "median_us"),
            f(v, "p99_us"),
            f(v, "max_us")
        );
    }
    println!(
        "closed loop ({} s, plant at 1 ms): realtime factor median {:.0}, min {:.0} over {} runs",
        closed_loop["duration_s"],
        f(&closed_loop, "realtime_factor_median"),
        f(&closed_loop, "realtime_factor_min"),
        closed_loop["runs"]
    );
    println!(
        "closed-loop trajectory optimizations (build + warm-started solve): p50 {:.1} us, \
         p99 {:.1} us; TVLQR in the loop: median {:.1} us",
        f(&closed_loop, "qp_p50_us"),
        f(&closed_loop, "qp_p99_us"),
        f(&closed_loop, "lqr_median_us")
    );
    for (title, riccati) in [("our solver (own)", false), ("riccati", true)] {
        println!();
        println!("scaling: cold build+solve median [us] of the paper test, {title}");
        print!("{:<8}", "N \\ M");
        for o in SCALING_ORDERS {
            print!(" {o:>10}");
        }
        println!();
        for h in SCALING_HORIZONS {
            print!("{h:<8}");
            for &(_, _, t, r) in scaling.iter().filter(|c| c.0 == h) {
                print!(" {:>10.1}", if riccati { r } else { t });
            }
            println!();
        }
    }
    Ok(())
}
