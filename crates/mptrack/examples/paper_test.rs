//! Solves the paper's trajectory-optimization test (Sec. IV.A) with both backends and
//! prints the first feedforward inputs, the cost and the time of each.
//!
//! `cargo run --release -p mptrack --example paper_test`
use mptrack::optimizer::TrajectoryOptimizer;
use mptrack::qp::SolverKind;
use mptrack::scenario::Scenario;

fn main() -> Result<(), mptrack::Error> {
    let sc = Scenario::paper_trajectory_optimization();
    let reference = sc.segment_reference().expect("segments")?;
    let x0 = sc.initial_state(&reference, 0.0);
    for kind in [SolverKind::Own, SolverKind::Clarabel] {
        let mut settings = sc.optimizer.clone();
        settings.solver = kind;
        let mut opt = TrajectoryOptimizer::new(settings, sc.vehicle)?;
        let info = opt.solve(&reference, 0.0, &x0, &sc.previous_inputs())?;
        let t0 = std::time::Instant::now();
        let reps = 200;
        for _ in 0..reps {
            opt.reset_warm_start();
            opt.solve(&reference, 0.0, &x0, &sc.previous_inputs())?;
        }
        let per = t0.elapsed().as_secs_f64() / reps as f64 * 1e6;
        println!(
            "{:>8}: {:?} iters {} J = {:.6} kkt {:.2e} build+solve {:.1} us, u0 = {:?}",
            opt.solver_name(),
            info.status,
            info.iterations,
            opt.objective(),
            info.kkt.max(),
            per,
            opt.feedforward()[0].as_slice()
        );
    }
    Ok(())
}
