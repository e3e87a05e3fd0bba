//! Issue 10: would faer's dense Cholesky beat ours? Times, on the condensed Hessian `P` of
//! the paper test (Sec. IV.A) at horizons N = 25, 50, 100, 200 (n = 2N = 50 ... 400):
//!
//! - ours: `mptrack::qp::hessian::cholesky_in_place` (the solver's factorisation);
//! - faer: `faer::linalg::cholesky::llt::factor::cholesky_in_place`, single thread
//!   (`Par::Seq`), scratch allocated once before the loop, on the same column-major buffer;
//! - nalgebra: `Cholesky::new` (the matrix is moved in and recycled, so no allocation);
//!
//! each on a fresh copy of `P` per call (the copy is in every figure, as in the solver). Then
//! one solve pair (forward + backward) per library. Ours is private to the solver, so its
//! figure is an unconstrained Goldfarb-Idnani solve (factor, solve pair, KKT residual, a
//! little bookkeeping) less our factorisation and the KKT residual (both timed alone): an
//! upper bound on our solve pair.
//!
//! Each figure is per call, from `BATCHES` timed batches: the fastest batch and the median.
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{MatMut, MatRef, Par};
use mptrack::optimizer::TrajectoryOptimizer;
use mptrack::qp::gi::{GoldfarbIdnani, cholesky_in_place};
use mptrack::qp::{DenseQp, QpSolver};
use mptrack_sim::scenario::Scenario;
use nalgebra::{Cholesky, DMatrix, DVector, SymmetricEigen};
use std::hint::black_box;
use std::time::Instant;

/// Optimizer horizons N [steps]; the condensed QP has n = 2N variables.
const HORIZONS: [usize; 4] = [25, 50, 100, 200];
/// Timed batches per figure.
const BATCHES: usize = 200;
/// Calls per batch at n <= 100; above, `CALLS_AT_100 (100 / n)^2` (at least 5) keeps a run
/// of all four sizes to about two minutes on this machine.
const CALLS_AT_100: usize = 100;
/// Relative pivot tolerance of our factorisation: the solver's value.
const OUR_REL_TOL: f64 = 1e-13;
/// Safety factor on the rounding bounds below (`n eps` is the first-order constant of
/// Cholesky's backward error, Higham, Accuracy and Stability, Thm. 10.3).
const ROUNDING_FACTOR: f64 = 1e3;

/// Per-call time of the fastest and of the median batch [us].
struct Timing {
    best: f64,
    median: f64,
}

fn time_us(calls: usize, mut f: impl FnMut()) -> Timing {
    let mut per_call: Vec<f64> = (0..BATCHES)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..calls {
                f();
            }
            t.elapsed().as_secs_f64() * 1e6 / calls as f64
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    Timing {
        best: per_call[0],
        median: per_call[BATCHES / 2],
    }
}

/// The paper test's condensed QP at horizon `horizon`.
fn paper_qp(horizon: usize) -> Result<DenseQp, mptrack::Error> {
    let mut sc = Scenario::paper_trajectory_optimization();
    sc.optimizer.horizon = horizon;
    // Past the paper's 5 s (N > 50), hold the last segment (straight, 18 m/s) for as long
    // as the horizon needs; N <= 50 gives the paper test's QP unchanged.
    let segments = sc
        .reference
        .as_mut()
        .and_then(|r| r.segments.as_mut())
        .expect("the paper test has segments");
    let total: f64 = segments.iter().map(|s| s.duration).sum();
    let needed = sc.optimizer.horizon_time() + 1.0;
    if needed > total {
        segments.last_mut().expect("five segments").duration += needed - total;
    }
    let reference = sc
        .segment_reference()
        .expect("the paper test has segments")?;
    let x0 = sc.initial_state(&reference, 0.0);
    let mut opt = TrajectoryOptimizer::new(sc.optimizer.clone(), sc.vehicle)?;
    opt.build(&reference, 0.0, &x0, &sc.previous_inputs())?;
    Ok(opt.qp().clone())
}

/// Largest absolute entry of a lower triangle difference, `max_{i >= j} |a_ij - b_ij|`.
fn lower_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let n = a.nrows();
    let mut d: f64 = 0.0;
    for j in 0..n {
        for i in j..n {
            d = d.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    d
}

/// `L` from the lower triangle of a factored buffer (upper set to zero).
fn lower(m: &DMatrix<f64>) -> DMatrix<f64> {
    let mut l = m.clone();
    l.fill_upper_triangle(0.0, 1);
    l
}

fn main() -> Result<(), mptrack::Error> {
    let eps = f64::EPSILON;
    println!(
        "| n | ours best / median [us] | faer best / median | nalgebra best / median | \
         solve pair: ours (<=) / faer / nalgebra [us] | max |L - L_ours|: faer, nalgebra (tol; max |L|) |"
    );
    println!("|---|---|---|---|---|---|");
    for horizon in HORIZONS {
        let qp = paper_qp(horizon)?;
        let p = qp.p.clone();
        let n = p.nrows();
        let calls = (CALLS_AT_100 * 100 * 100 / (n * n)).clamp(5, CALLS_AT_100);
        let p_max = p.amax();

        // Ours.
        let mut ours = p.clone();
        let t_ours = time_us(calls, || {
            ours.copy_from(&p);
            cholesky_in_place(black_box(&mut ours), OUR_REL_TOL).expect("P is SPD");
        });

        // faer: the scratch is sized and allocated here, outside the timed loop.
        let par = Par::Seq;
        let mut buf = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(
            n,
            par,
            Default::default(),
        ));
        let stack = MemStack::new(&mut buf);
        let mut fa = p.clone();
        let t_faer = time_us(calls, || {
            fa.copy_from(&p);
            let a = MatMut::from_column_major_slice_mut(black_box(fa.as_mut_slice()), n, n);
            llt::factor::cholesky_in_place(a, Default::default(), par, stack, Default::default())
                .expect("P is SPD");
        });

        // nalgebra: the work matrix is moved in and taken back, so no allocation.
        let mut work = Some(p.clone());
        let t_nalg = time_us(calls, || {
            let mut m = work.take().expect("returned by the previous call");
            m.copy_from(&p);
            let c = Cholesky::new(black_box(m)).expect("P is SPD");
            work = Some(c.unpack_dirty());
        });
        let chol_nalg = Cholesky::new(p.clone()).expect("P is SPD");

        // The same computation: each factor's backward error, and their difference.
        let l_ours = lower(&ours);
        let backward = (&l_ours * l_ours.transpose() - &p).amax();
        let backward_tol = ROUNDING_FACTOR * n as f64 * eps * p_max;
        assert!(
            backward <= backward_tol,
            "n = {n}: |L L' - P| = {backward:e} > {backward_tol:e}"
        );
        // Two backward-stable factors differ by at most kappa(P) times the backward error
        // (first order), relative to |L|.
        let eig = SymmetricEigen::new(p.clone()).eigenvalues;
        let kappa = eig.max() / eig.min();
        let factor_tol = ROUNDING_FACTOR * n as f64 * eps * kappa * l_ours.amax();
        let d_faer = lower_diff(&ours, &fa);
        let d_nalg = lower_diff(&ours, &chol_nalg.l());
        assert!(
            d_faer <= factor_tol && d_nalg <= factor_tol,
            "n = {n}: factors differ"
        );

        // Solve pairs, x = -P^-1 q. faer's and nalgebra's on their own factors.
        let mut xf = vec![0.0; n];
        let t_faer_solve = time_us(calls * 10, || {
            for (x, q) in xf.iter_mut().zip(qp.q.iter()) {
                *x = -q;
            }
            let b = MatMut::from_column_major_slice_mut(black_box(&mut xf[..]), n, 1);
            llt::solve::solve_in_place(
                MatRef::from_column_major_slice(fa.as_slice(), n, n),
                b,
                par,
                stack,
            );
        });
        let mut xn = DVector::zeros(n);
        let t_nalg_solve = time_us(calls * 10, || {
            xn.copy_from(&qp.q);
            xn.neg_mut();
            chol_nalg.solve_mut(black_box(&mut xn));
        });
        // Ours: an unconstrained GI solve (factor + solve pair + KKT residual).
        let mut unc = DenseQp::zeros(n, 0);
        unc.p.copy_from(&p);
        unc.q.copy_from(&qp.q);
        let mut gi = GoldfarbIdnani::new(n, 0);
        let t_gi = time_us(calls, || {
            black_box(gi.solve(black_box(&unc), None));
        });
        let (mut res_n, mut res_m) = (vec![0.0; n], vec![0.0; 0]);
        let zeros = vec![0.0; n];
        let t_kkt = time_us(calls * 10, || {
            black_box(unc.kkt_residual_into(gi.x(), &zeros, &[], &mut res_n, &mut res_m));
        });
        let ours_solve = t_gi.best - t_ours.best - t_kkt.best;
        let solve_tol = |x: &[f64]| {
            let x = DVector::from_column_slice(x);
            let r = (&p * &x + &qp.q).amax();
            let tol =
                ROUNDING_FACTOR * n as f64 * eps * (p_max * x.amax() * n as f64 + qp.q.amax());
            assert!(r <= tol, "n = {n}: |P x + q| = {r:e} > {tol:e}");
        };
        solve_tol(&xf);
        solve_tol(xn.as_slice());
        solve_tol(gi.x());

        println!(
            "| {n} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.2} / {:.2} / {:.2} | \
             {d_faer:.1e}, {d_nalg:.1e} ({factor_tol:.1e}; {:.1e}); kappa(P) = {kappa:.1e} |",
            t_ours.best,
            t_ours.median,
            t_faer.best,
            t_faer.median,
            t_nalg.best,
            t_nalg.median,
            ours_solve,
            t_faer_solve.best,
            t_nalg_solve.best,
            l_ours.amax(),
        );
    }
    println!(
        "(calls per batch: {CALLS_AT_100} at n <= 100, {CALLS_AT_100} (100 / n)^2 above; {BATCHES} batches)"
    );
    Ok(())
}
