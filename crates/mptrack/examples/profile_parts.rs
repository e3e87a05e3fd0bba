//! Times the parts of one build+solve of the paper test (development aid).
//!
//! `cargo run --release -p mptrack --example profile_parts`
use mptrack::optimizer::TrajectoryOptimizer;
use mptrack::qp::gi::cholesky_in_place;
use mptrack::scenario::Scenario;
use std::time::Instant;

fn main() -> Result<(), mptrack::Error> {
    let sc = Scenario::paper_trajectory_optimization();
    let reference = sc.segment_reference().expect("segments")?;
    let x0 = sc.initial_state(&reference, 0.0);
    let mut opt = TrajectoryOptimizer::new(sc.optimizer.clone(), sc.vehicle)?;
    let up = sc.previous_inputs();
    let reps = 2000;
    let t0 = Instant::now();
    for _ in 0..reps {
        opt.build(&reference, 0.0, &x0, &up)?;
    }
    println!(
        "build: {:.1} us",
        t0.elapsed().as_secs_f64() / reps as f64 * 1e6
    );
    let mut m = opt.qp().p.clone();
    let t0 = Instant::now();
    for _ in 0..reps {
        m.copy_from(&opt.qp().p);
        cholesky_in_place(&mut m, 1e-13).unwrap();
    }
    println!(
        "cholesky: {:.1} us",
        t0.elapsed().as_secs_f64() / reps as f64 * 1e6
    );
    let t0 = Instant::now();
    for _ in 0..reps {
        opt.reset_warm_start();
        opt.solve(&reference, 0.0, &x0, &up)?;
    }
    println!(
        "build+solve cold: {:.1} us",
        t0.elapsed().as_secs_f64() / reps as f64 * 1e6
    );
    let t0 = Instant::now();
    for _ in 0..reps {
        opt.solve(&reference, 0.0, &x0, &up)?;
    }
    println!(
        "build+solve warm: {:.1} us",
        t0.elapsed().as_secs_f64() / reps as f64 * 1e6
    );
    Ok(())
}
