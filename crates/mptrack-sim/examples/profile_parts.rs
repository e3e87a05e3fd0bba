//! Times the parts of one build+solve of the paper test (development aid): the fastest of
//! 200 batches of 20 calls each, which is robust to a busy machine.
//!
//! `cargo run --release -p mptrack --example profile_parts`
use mptrack::optimizer::TrajectoryOptimizer;
use mptrack::qp::QpSolver;
use mptrack::qp::gi::GoldfarbIdnani;
use mptrack::qp::hessian::cholesky_in_place;
use mptrack_sim::scenario::Scenario;
use std::time::Instant;

fn best_us(mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..200 {
        let t = Instant::now();
        for _ in 0..20 {
            f();
        }
        best = best.min(t.elapsed().as_secs_f64() / 20.0 * 1e6);
    }
    best
}

fn main() -> Result<(), mptrack::Error> {
    // `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level.
    if let Err(e) = mptrack::kernels::force_from_env(std::env::var_os) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    let sc = Scenario::paper_trajectory_optimization();
    let reference = sc.segment_reference().expect("segments")?;
    let x0 = sc.initial_state(&reference, 0.0);
    // The dense path's parts (its build forms P, which the riccati default does not).
    let mut settings = sc.optimizer.clone();
    settings.solver = mptrack::qp::SolverKind::Own;
    let mut opt = TrajectoryOptimizer::new(settings, sc.vehicle)?;
    let up = sc.previous_inputs();
    opt.build(&reference, 0.0, &x0, &up)?;
    let qp = opt.qp().clone();
    let build = best_us(|| opt.build(&reference, 0.0, &x0, &up).unwrap());
    let mut m = qp.p.clone();
    let chol = best_us(|| {
        m.copy_from(&qp.p);
        cholesky_in_place(&mut m, 1e-13).unwrap();
    });
    let mut gi = GoldfarbIdnani::new(qp.n(), qp.m());
    let info = gi.solve(&qp, None);
    println!(
        "paper test: n = {}, m = {}, cold GI: {} iterations, {} active sides, {:?}",
        qp.n(),
        qp.m(),
        info.iterations,
        gi.n_active(),
        info.status
    );
    let solve = best_us(|| {
        gi.solve(&qp, None);
    });
    let cold = best_us(|| {
        opt.reset_warm_start();
        opt.solve(&reference, 0.0, &x0, &up).unwrap();
    });
    let warm = best_us(|| {
        opt.solve(&reference, 0.0, &x0, &up).unwrap();
    });
    // The TVLQR pass of `mptrack bench`: 250 steps about the evasive plan.
    let ev = Scenario::evasive_lane_change();
    let plan = ev.plan().expect("built-in has a road").expect("plans");
    let h = ev.feedback.horizon_steps(ev.optimizer.horizon_time());
    let mut lqr = mptrack::lqr::Tvlqr::new(&ev.feedback, ev.vehicle, h)?;
    let xs: Vec<_> = (0..=h)
        .map(|k| plan.reference.sample(2.0 + k as f64 * ev.feedback.dt))
        .collect();
    let us = vec![mptrack::model::Input::zeros(); h];
    let tvlqr = best_us(|| assert!(lqr.update(&xs, &us).is_updated()));
    println!(
        "fastest per call [us]: build {build:.1}, cholesky {chol:.1}, GI solve {solve:.1}, build+solve cold {cold:.1}, warm {warm:.1}, TVLQR pass {tvlqr:.1}"
    );
    Ok(())
}
