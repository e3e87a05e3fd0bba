//! Dense condensed Hessian vs its Riccati factorisation (`qp::riccati`, issue 10) on the
//! paper test's stages (eq. 3, world frame, the paper's Q and R0; `R_1..R_M` = the paper's
//! R1 then 0.5/2, 0.3/0.7) at N = 25, 50, 100, 200 and difference orders M = 0..3:
//! building and factorising P, one solve `P^{-1} b` (a full `b`, and a unit vector
//! `e_{n/2}`, where both sides skip work), and one product `P x`. Fastest of 200 batches,
//! beside the flop counts of both (a multiply-add counts 2; the dense Hessian's column
//! loop is counted over the nonzeros of `A_k`, `B_k`, as `condense` runs it).
//!
//! `cargo run --release -p mptrack --example profile_riccati`
use mptrack::linearize::Frame;
use mptrack::model::{KinematicParams, NU, NX};
use mptrack::optimizer::{OptimizerSettings, TrajectoryOptimizer};
use mptrack::qp::condense::{CondenseSpec, Condenser};
use mptrack::qp::hessian::{DenseCholesky, HessianOperator};
use mptrack::qp::riccati::RiccatiHessian;
use mptrack::reference::{Reference, Segment};
use nalgebra::{SMatrix, SVector};
use std::hint::black_box;
use std::time::Instant;

/// Fastest time per call [us] of `batches` batches of `calls` calls.
fn best_us(batches: usize, calls: usize, mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..batches {
        let t = Instant::now();
        for _ in 0..calls {
            f();
        }
        best = best.min(t.elapsed().as_secs_f64() / calls as f64 * 1e6);
    }
    best
}

type Stages = (Vec<SMatrix<f64, NX, NX>>, Vec<SMatrix<f64, NX, NU>>);

/// The paper test's stages at horizon `nn` (its five 1 s segments, repeated).
fn paper_stages(nn: usize) -> Stages {
    let p = KinematicParams::default();
    let five = [
        (20.0, 0.0),
        (22.0, 0.02),
        (22.0, -0.02),
        (20.0, 0.0),
        (18.0, 0.01),
    ];
    let settings = OptimizerSettings {
        frame: Frame::World,
        horizon: nn,
        ..Default::default()
    };
    let reps = (nn as f64 * settings.dt / 5.0).ceil() as usize + 1;
    let segs: Vec<Segment> = (0..reps)
        .flat_map(|_| five.iter())
        .map(|&(speed, steer)| Segment {
            duration: 1.0,
            speed,
            steer,
        })
        .collect();
    let r = Reference::from_segments([0.0; 3], &segs, settings.dt, p.wheelbase).expect("segments");
    let mut opt = TrajectoryOptimizer::new(settings, p).expect("settings");
    let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 20.0, 0.0]);
    opt.build(&r, 0.0, &x0, &[]).expect("build");
    let (a, b, _) = opt.stages();
    (a.to_vec(), b.to_vec())
}

fn spec(nn: usize, order: usize) -> CondenseSpec<NX, NU> {
    let d = OptimizerSettings::default();
    let diffs = [[1.0, 1.0], [0.5, 2.0], [0.3, 0.7]];
    CondenseSpec {
        horizon: nn,
        q: SVector::from(d.state_weight),
        r0: SVector::from(d.input_weight),
        r_diff: diffs[..order].iter().map(|r| SVector::from(*r)).collect(),
        u_min: SVector::from_element(-1.0),
        u_max: SVector::from_element(1.0),
        du: None,
        state_rows: Vec::new(),
        mixed_rows: Vec::new(),
    }
}

/// Flops of `Condenser::condense`'s Hessian: the cost-to-go `P_k = Q + A'P A` (two dense
/// NX products per stage), `T_i = 2 B_i'P_{i+1}` and `H_ii`, the column loop over the
/// nonzeros of `A_{j+1}` and `B_j` for the rows below block j, and the band of
/// `R0 + sum E'R E`.
fn dense_hessian_flops(stages: &Stages, order: usize) -> f64 {
    let (a, b) = stages;
    let nn = a.len();
    let n = NU * nn;
    let (nx, nu) = (NX as f64, NU as f64);
    let nnz_a = |k: usize| a[k].iter().filter(|v| **v != 0.0).count() as f64;
    let nnz_b = |k: usize| b[k].iter().filter(|v| **v != 0.0).count() as f64;
    let mut f = nn as f64 * (4.0 * nx * nx * nx + 2.0 * nx * nx * nu + 2.0 * nx * nu * nu);
    for j in 0..nn.saturating_sub(1) {
        let rows = (n - NU * (j + 1)) as f64;
        f += 2.0 * (nnz_a(j + 1) + nnz_b(j)) * rows;
    }
    f + n as f64 * (2 * order + 1) as f64
}

/// Flops of `RiccatiHessian::factor` per stage `k >= 1` (dense small products; stage 0
/// skips the update of `P_0`), nz = NX + NU M.
fn riccati_factor_flops(nn: usize, order: usize) -> f64 {
    let (nx, nu, m) = (NX as f64, NU as f64, order as f64);
    let nz = nx + nu * m;
    let g = 2.0 * nx * nx * nu * (1.0 + m.max(1.0)) // Pxx B, A'(.) for the M+1 blocks
        + 2.0 * nx * nu * nu * (1.0 + m)             // B'T0, Pxs_0'B, B'Pxs_j
        + nu * nu * (m + 1.0) * (m + 2.0)            // + Pss, + W
        + nu * nu * nu / 3.0 + nu * nu * nz; //          L_k, Shat_k
    let update = 4.0 * nx * nx * nx // A'Pxx A
        + 2.0 * nu * nz * (nz + 1.0) / 2.0; //            Shat'Shat, upper half
    nn as f64 * g + (nn.saturating_sub(1)) as f64 * update
}

/// Flops of one `RiccatiHessian::solve_in_place` over all stages.
fn riccati_solve_flops(nn: usize, order: usize) -> f64 {
    let (nx, nu, m) = (NX as f64, NU as f64, order as f64);
    let back = 2.0 * nx * nu + nu * nu + 2.0 * nx * nx + 2.0 * nx * nu + 2.0 * nu * nu * m;
    let fwd = 2.0 * nu * nx + 2.0 * nu * nu * m + nu * nu + 2.0 * nx * nx + 2.0 * nx * nu;
    nn as f64 * (back + fwd)
}

/// Flops of one `RiccatiHessian::mul`.
fn riccati_mul_flops(nn: usize, order: usize) -> f64 {
    let (nx, nu, m) = (NX as f64, NU as f64, order as f64);
    nn as f64
        * (2.0 * nx * nx + 2.0 * nx * nu   // forward simulation
        + 2.0 * nx * nu + 2.0 * nx * nx + 2.0 * nx // adjoint
        + 2.0 * nu * (m + 1.0) * (m + 1.0)) // W
}

fn main() {
    // `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level.
    if let Err(e) = mptrack::kernels::force_from_env(std::env::var_os) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    let batches: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    println!(
        "fastest of {batches} batches, us (kflop); dense = condense's Hessian + Cholesky \
         of P, Riccati = RiccatiHessian::factor"
    );
    println!(
        "{:>4} {:>2} | {:>16} {:>16} | {:>14} {:>14} | {:>8} {:>8} | {:>14} {:>14}",
        "N",
        "M",
        "dense build+chol",
        "riccati factor",
        "dense solve",
        "riccati solve",
        "dense ei",
        "ricc. ei",
        "dense mul",
        "riccati mul"
    );
    for nn in [25, 50, 100, 200] {
        let stages = paper_stages(nn);
        let (a, b) = &stages;
        let n = NU * nn;
        let calls = (20 * 50 / nn).max(2);
        for order in 0..=3 {
            let sp = spec(nn, order);
            let mut cd = Condenser::new(sp.clone());
            let mut qp = cd.new_qp();
            let c = vec![SVector::zeros(); nn];
            let tau = vec![SVector::zeros(); nn + 1];
            let x0 = SVector::zeros();
            let mut chol = DenseCholesky::new(n);
            let t_dense = best_us(batches, calls, || {
                cd.condense(a, b, &c, &x0, &tau, &[], &mut qp);
                chol.factor(&qp.p).expect("positive definite");
            });
            let mut rh = RiccatiHessian::new(&sp);
            let t_ric = best_us(batches, calls, || {
                rh.factor(a, b).expect("positive definite");
            });
            let rhs: Vec<f64> = (0..n).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
            let mut z = rhs.clone();
            let t_dsolve = best_us(batches, 20 * calls, || {
                z.copy_from_slice(&rhs);
                chol.solve_in_place(black_box(&mut z), 0);
            });
            let t_rsolve = best_us(batches, 20 * calls, || {
                z.copy_from_slice(&rhs);
                rh.solve_in_place(black_box(&mut z));
            });
            let mid = n / 2;
            let t_dei = best_us(batches, 20 * calls, || {
                z.fill(0.0);
                z[mid] = 1.0;
                chol.solve_in_place(black_box(&mut z), mid);
            });
            let t_rei = best_us(batches, 20 * calls, || {
                z.fill(0.0);
                z[mid] = 1.0;
                rh.solve_in_place(black_box(&mut z));
            });
            let mut out = vec![0.0; n];
            let t_dmul = best_us(batches, 20 * calls, || {
                HessianOperator::mul(&mut chol, &qp, black_box(&rhs), &mut out);
            });
            let t_rmul = best_us(batches, 20 * calls, || {
                rh.mul(black_box(&rhs), &mut out);
            });
            let nf = n as f64;
            let k = 1e-3;
            let f_dense = dense_hessian_flops(&stages, order) + nf * nf * nf / 3.0;
            println!(
                "{nn:>4} {order:>2} | {t_dense:>7.1} ({:>6.0}) {t_ric:>7.1} ({:>6.0}) | \
                 {t_dsolve:>5.2} ({:>5.0}) {t_rsolve:>5.2} ({:>5.0}) | {t_dei:>8.2} {t_rei:>8.2} | \
                 {t_dmul:>5.2} ({:>5.0}) {t_rmul:>5.2} ({:>5.0})",
                k * f_dense,
                k * riccati_factor_flops(nn, order),
                k * 2.0 * nf * nf,
                k * riccati_solve_flops(nn, order),
                k * 2.0 * nf * nf,
                k * riccati_mul_flops(nn, order),
            );
        }
    }
}
