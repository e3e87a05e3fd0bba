//! Speed of the trajectory optimization of the paper test (Sec. IV.A): N = 50, 100
//! variables, 200 bound sides.
//!
//! - `paper/own/cold`: `TrajectoryOptimizer::solve` (build + our solver), warm start
//!   forgotten before each call (`reset_warm_start`).
//! - `paper/own/warm`: the same call repeated at the same `t`, warm-started from the
//!   previous active set.
//! - `paper/clarabel/cold`: build + the Clarabel backend (which ignores warm starts).
//! - `paper/build_only`: `TrajectoryOptimizer::build` (reference window, eq. 3 stages,
//!   condensing), no solve.
//! - `cholesky_100`: `qp::hessian::cholesky_in_place` on a copy of the paper Hessian (100×100),
//!   copy included.
//!
//! `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level.
//!
//! Sample sizes and times are set so that the whole run takes about a minute:
//! `cargo bench -p mptrack --bench qp`. Quick check: `cargo bench -p mptrack --bench qp --
//! --test`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use mptrack::model::{Input, State};
use mptrack::optimizer::TrajectoryOptimizer;
use mptrack::qp::SolverKind;
use mptrack::qp::hessian::cholesky_in_place;
use mptrack::reference::Reference;
use mptrack_sim::scenario::Scenario;

/// Relative pivot tolerance of the factorisation (the solver's own value, `1e-13`).
const CHOL_REL_TOL: f64 = 1e-13;

struct Paper {
    scenario: Scenario,
    reference: Reference,
    x0: State,
    u_prev: Vec<Input>,
}

/// The paper problem, after `MPTRACK_SIMD=avx512|avx2|portable` has forced the kernels'
/// SIMD level (every benchmark starts here).
fn paper() -> Paper {
    // `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level.
    if let Err(e) = mptrack::kernels::force_from_env(std::env::var_os) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    let scenario = Scenario::paper_trajectory_optimization();
    let reference = scenario
        .segment_reference()
        .expect("the paper scenario has segments")
        .expect("valid segments");
    let x0 = scenario.initial_state(&reference, 0.0);
    let u_prev = scenario.previous_inputs();
    Paper {
        scenario,
        reference,
        x0,
        u_prev,
    }
}

fn optimizer(p: &Paper, kind: SolverKind) -> TrajectoryOptimizer {
    let mut s = p.scenario.optimizer.clone();
    s.solver = kind;
    TrajectoryOptimizer::new(s, p.scenario.vehicle).expect("paper settings are valid")
}

fn bench_paper(c: &mut Criterion) {
    let p = paper();
    let mut g = c.benchmark_group("paper");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8))
        .sample_size(60);

    let mut own = optimizer(&p, SolverKind::Own);
    g.bench_function("own/cold", |b| {
        b.iter(|| {
            own.reset_warm_start();
            black_box(
                own.solve(&p.reference, 0.0, &p.x0, &p.u_prev)
                    .expect("covered reference"),
            )
        })
    });

    let mut own = optimizer(&p, SolverKind::Own);
    own.solve(&p.reference, 0.0, &p.x0, &p.u_prev)
        .expect("covered reference");
    g.bench_function("own/warm", |b| {
        b.iter(|| {
            black_box(
                own.solve(&p.reference, 0.0, &p.x0, &p.u_prev)
                    .expect("covered reference"),
            )
        })
    });

    // ~5 ms per call: fewer samples, so that 8 s suffice.
    let mut cl = optimizer(&p, SolverKind::Clarabel);
    g.sample_size(30);
    g.bench_function("clarabel/cold", |b| {
        b.iter(|| {
            cl.reset_warm_start();
            black_box(
                cl.solve(&p.reference, 0.0, &p.x0, &p.u_prev)
                    .expect("covered reference"),
            )
        })
    });

    let mut own = optimizer(&p, SolverKind::Own);
    g.sample_size(60);
    g.bench_function("build_only", |b| {
        b.iter(|| {
            own.build(&p.reference, 0.0, &p.x0, &p.u_prev)
                .expect("covered reference");
            black_box(own.qp().q[0])
        })
    });
    g.finish();
}

fn bench_cholesky(c: &mut Criterion) {
    let p = paper();
    let mut own = optimizer(&p, SolverKind::Own);
    own.build(&p.reference, 0.0, &p.x0, &p.u_prev)
        .expect("covered reference");
    let hessian = own.qp().p.clone();
    assert_eq!(hessian.nrows(), 100);
    let mut work = hessian.clone();
    c.bench_function("cholesky_100", |b| {
        b.iter(|| {
            work.copy_from(&hessian);
            cholesky_in_place(black_box(&mut work), CHOL_REL_TOL).expect("positive definite");
            black_box(work[(99, 99)])
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5))
        .sample_size(100);
    targets = bench_paper, bench_cholesky
}
criterion_main!(benches);
