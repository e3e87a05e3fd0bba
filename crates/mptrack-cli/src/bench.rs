//! `mptrack bench`: build+solve times of the paper test for each backend, cold and warm.
//!
//! Speed is measured here (and in `cargo bench`), never asserted in tests.

use std::time::Instant;

use anyhow::Result;
use mptrack::optimizer::TrajectoryOptimizer;
use mptrack::qp::{SolveStatus, SolverKind};
use mptrack::scenario::Scenario;
use serde_json::json;

/// One measured case.
pub struct Case {
    /// Backend name.
    pub backend: &'static str,
    /// `cold` or `warm`.
    pub start: &'static str,
    /// Median build+solve time [us].
    pub median_us: f64,
    /// 99th percentile [us].
    pub p99_us: f64,
    /// Number of solves.
    pub solves: usize,
}

/// Percentile `p` in [0, 1] of sorted samples (nearest rank).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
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

/// Runs the benchmark and prints a table or JSON.
pub fn run(solves: usize, as_json: bool) -> Result<()> {
    let solves = solves.max(1);
    let mut cases = Vec::new();
    for kind in [SolverKind::Own, SolverKind::Clarabel] {
        for warm in [false, true] {
            if !as_json {
                eprintln!(
                    "measuring {} {} ({} solves)...",
                    kind.as_str(),
                    if warm { "warm" } else { "cold" },
                    solves
                );
            }
            cases.push(measure(kind, warm, solves)?);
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
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"problem": "paper trajectory optimization (N = 50, 100 variables, 200 inequalities)", "cases": v})
            )?
        );
    } else {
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
        println!("(Clarabel has no warm start: its 'warm' rows repeat the cold solve.)");
    }
    Ok(())
}
