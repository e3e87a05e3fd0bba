//! Every level the CPU has against the portable reference, with the level passed
//! explicitly (no process-wide [`super::force`], so the tests can run on parallel threads).

use super::portable;
use super::*;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// A random SPD matrix `G G' + n I` with a marker in the strict upper triangle.
fn spd(n: usize, seed: &mut u64) -> Vec<f64> {
    let g: Vec<f64> = (0..n * n).map(|_| lcg(seed)).collect();
    let mut m = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..n {
            let mut s = 0.0;
            for k in 0..n {
                s += g[k * n + i] * g[k * n + j];
            }
            m[j * n + i] = if i >= j {
                s + if i == j { n as f64 } else { 0.0 }
            } else {
                -7.0
            };
        }
    }
    m
}

fn bitwise(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// `true` for the levels whose Cholesky does the reference's operations in its order.
fn cholesky_is_exact(level: SimdLevel) -> bool {
    #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
    if level == SimdLevel::Avx512 {
        return false;
    }
    let _ = level;
    true
}

/// The fused kernel sums each entry's at most n products in another order with one
/// rounding fewer per product: a relative difference of at most about `n eps` times the
/// growth `max |L| / min diag L`, which is below 10 for these `G G' + n I` (n <= 101:
/// 1e-13); 10× margin.
const FUSED_TOL: f64 = 1e-12;

const SIZES: [usize; 15] = [1, 2, 3, 4, 5, 7, 8, 9, 12, 13, 20, 31, 50, 100, 101];

#[test]
fn cholesky_at_every_level_is_the_reference_factor_and_keeps_the_upper_triangle() {
    let mut seed = 3;
    for n in SIZES {
        let m = spd(n, &mut seed);
        let mut reference = m.clone();
        portable::cholesky_lower_reference(&mut reference, n, 1e-13).expect("SPD");
        let scale = reference.iter().fold(0.0f64, |s, x| s.max(x.abs()));
        for level in available() {
            let mut b = m.clone();
            cholesky_lower(level, &mut b, n, 1e-13).expect("SPD");
            if cholesky_is_exact(level) {
                assert!(bitwise(&reference, &b), "{level}, n = {n}");
            }
            for j in 0..n {
                for i in j..n {
                    let (x, y) = (reference[j * n + i], b[j * n + i]);
                    assert!(
                        (x - y).abs() <= FUSED_TOL * scale,
                        "{level}, n = {n}, ({i}, {j})"
                    );
                }
                for i in 0..j {
                    assert_eq!(
                        b[j * n + i],
                        -7.0,
                        "{level}: upper ({i}, {j}) of n = {n} changed"
                    );
                }
            }
        }
    }
}

#[test]
fn cholesky_at_every_level_reports_the_failing_pivot() {
    let n = 9;
    for level in available() {
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            m[i * n + i] = if i == 6 { -1.0 } else { 1.0 };
        }
        let e = cholesky_lower(level, &mut m, n, 1e-13).unwrap_err();
        assert_eq!((e.index, e.value), (6, -1.0), "{level}");
    }
}

/// A factor of `spd(n)` with `inv_diag`, and a random right-hand side.
fn factor(n: usize, seed: &mut u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut l = spd(n, seed);
    portable::cholesky_lower(&mut l, n, 1e-13).expect("SPD");
    let inv_diag = (0..n).map(|i| 1.0 / l[i * n + i]).collect();
    let b = (0..n).map(|_| lcg(seed)).collect();
    (l, inv_diag, b)
}

#[test]
fn forward_solve_and_mat_vec_are_bitwise_the_portable_ones_at_every_level() {
    let mut seed = 11;
    for n in SIZES {
        let (l, inv_diag, b) = factor(n, &mut seed);
        for start in [0, n / 2] {
            let mut rhs = b.clone();
            rhs[..start].fill(0.0);
            let mut y_ref = rhs.clone();
            portable::forward_solve(&l, n, &inv_diag, &mut y_ref, start);
            for level in available() {
                let mut y = rhs.clone();
                forward_solve(level, &l, n, &inv_diag, &mut y, start);
                assert!(
                    bitwise(&y_ref, &y),
                    "forward, {level}, n = {n}, start = {start}"
                );
            }
        }
        let mut out_ref = vec![0.0; n];
        portable::mat_vec(&l, n, &b, &mut out_ref);
        for level in available() {
            let mut out = vec![1.0; n];
            mat_vec(level, &l, n, &b, &mut out);
            assert!(bitwise(&out_ref, &out), "mat_vec, {level}, n = {n}");
        }
    }
}

#[test]
fn backward_solve_agrees_with_the_portable_one_to_its_error_bound_at_every_level() {
    // A computed solution of the triangular `T x = y` (`T = L'`, n×n) satisfies
    // `(T + dT) x^ = y` with `|dT| <= gamma_n |T|`, `gamma_n = n eps / (1 - n eps)`, for
    // any order of the sums and with or without fused multiply-add (Higham, Accuracy and
    // Stability of Numerical Algorithms, Thm. 8.5), so `|x^ - x| <= gamma_n |T^-1| |T| |x|`
    // to first order. Two levels' solutions differ by at most twice that; a factor 2 more
    // covers the second-order terms and `x^` in place of `x`.
    let mut seed = 17;
    let eps = f64::EPSILON;
    for n in SIZES {
        let (l, inv_diag, y) = factor(n, &mut seed);
        let mut x_ref = y.clone();
        portable::backward_solve(&l, n, &inv_diag, &mut x_ref);
        // |T^-1| |T| |x| with T = L' (upper): column j of T^-1 solves T c = e_j.
        let t = nalgebra::DMatrix::from_fn(n, n, |i, j| if j >= i { l[i * n + j] } else { 0.0 });
        let t_inv = t.clone().try_inverse().expect("nonsingular");
        let x_abs = nalgebra::DVector::from_iterator(n, x_ref.iter().map(|v| v.abs()));
        let bound = t_inv.abs() * (t.abs() * x_abs);
        let gamma = n as f64 * eps / (1.0 - n as f64 * eps);
        for level in available() {
            let mut x = y.clone();
            backward_solve(level, &l, n, &inv_diag, &mut x);
            for i in 0..n {
                let tol = 4.0 * gamma * bound[i];
                assert!(
                    (x[i] - x_ref[i]).abs() <= tol,
                    "{level}, n = {n}, x[{i}]: {} vs {} (tol {tol:e})",
                    x[i],
                    x_ref[i]
                );
            }
        }
    }
}

/// The `(r, c, v)` nonzeros of one matrix per stage.
type Nonzeros = Vec<Vec<(usize, usize, f64)>>;

/// Random sparse stage matrices: `A_k` NX×NX, `B_k` NX×NU.
fn sparse_stages<const NX: usize, const NU: usize>(
    nn: usize,
    seed: &mut u64,
) -> (Nonzeros, Nonzeros) {
    let mut a_nz = vec![Vec::new(); nn];
    let mut b_nz = vec![Vec::new(); nn];
    for k in 0..nn {
        for cc in 0..NX {
            for r in 0..NX {
                if r == cc || lcg(seed) > 0.3 {
                    a_nz[k].push((r, cc, lcg(seed)));
                }
            }
            for u in 0..NU {
                if lcg(seed) > 0.0 {
                    b_nz[k].push((cc, u, lcg(seed)));
                }
            }
        }
    }
    (a_nz, b_nz)
}

fn tracking_case<const NX: usize, const NU: usize>(nn: usize, seed: &mut u64) {
    let n = NU * nn;
    let (a_nz, b_nz) = sparse_stages::<NX, NU>(nn, seed);
    let tc0: Vec<f64> = (0..NX * n).map(|_| lcg(seed)).collect();
    let (mut tc_ref, mut pd_ref) = (tc0.clone(), vec![0.5; n * n]);
    let (mut t_next, mut h_col) = (vec![0.0; NX * n], vec![0.0; n]);
    portable::tracking_columns::<NX, NU>(
        nn,
        &mut tc_ref,
        &mut pd_ref,
        &a_nz,
        &b_nz,
        &mut t_next,
        &mut h_col,
    );
    for level in available() {
        let (mut tc, mut pd) = (tc0.clone(), vec![0.5; n * n]);
        tracking_columns::<NX, NU>(
            level,
            nn,
            &mut tc,
            &mut pd,
            &a_nz,
            &b_nz,
            &mut t_next,
            &mut h_col,
        );
        assert!(bitwise(&tc_ref, &tc), "T, {level}, NX = {NX}, N = {nn}");
        assert!(bitwise(&pd_ref, &pd), "H, {level}, NX = {NX}, N = {nn}");
    }
}

#[test]
fn condensed_hessian_columns_are_bitwise_the_portable_ones_at_every_level() {
    let mut seed = 5;
    for nn in [1, 2, 3, 5, 8, 50] {
        tracking_case::<6, 2>(nn, &mut seed);
        tracking_case::<3, 2>(nn, &mut seed);
        tracking_case::<4, 1>(nn, &mut seed);
    }
}

/// A random Riccati stage: `P_{k+1}` symmetric positive definite with O(1) entries
/// (`P12 = P21'` exactly, as the step keeps it), rows `s, y, theta` of `A` equal to those of
/// `I + 0.1 noise` in the columns 0-4 but for the structural zeros and `A[y, y] = 1` (the
/// column `alpha` zero), lags in (0.9, 1.1) and
/// `a45` O(0.1), `b` O(0.1), `C` a 0/1 mask, `Qbar >= 0`, `Rbar >= 1`.
fn riccati_case(seed: &mut u64) -> (RiccatiWork, RiccatiFixed, StageRows) {
    let g = nalgebra::SMatrix::<f64, 12, 12>::from_fn(|_, _| lcg(seed));
    let p = g * g.transpose() + nalgebra::SMatrix::<f64, 12, 12>::identity();
    let mut ws = RiccatiWork::new();
    for j in 0..NX {
        for i in 0..NX {
            ws.p11[j][i] = p[(i, j)];
            ws.p12[j][i] = p[(NX + j, i)];
            ws.p21[j][i] = p[(NX + i, j)];
            ws.p22[j][i] = p[(NX + i, NX + j)];
        }
    }
    let mut q = [0.0; 2 * NX];
    for v in &mut q {
        *v = lcg(seed).abs();
    }
    let mut f = RiccatiFixed {
        b: [0.1 * lcg(seed), 0.1 * lcg(seed)],
        c: ZERO_COL,
        q_x: diagonal(&q[..NX]),
        q_v: diagonal(&q[NX..]),
        r: [1.0 + lcg(seed).abs(), 2.0],
        lags: [
            1.0 + 0.1 * lcg(seed),
            0.1 * lcg(seed),
            1.0 + 0.1 * lcg(seed),
        ],
    };
    for i in 0..NX {
        f.c[i] = if lcg(seed) > 0.0 { 1.0 } else { 0.0 };
    }
    let mut st = [ZERO_COL; 3];
    for (r, row) in st.iter_mut().enumerate() {
        for (j, v) in row[..5].iter_mut().enumerate() {
            *v = f64::from(u8::from(r == j)) + 0.1 * lcg(seed);
        }
    }
    // The kinematic rows' zeros and unit entry (`riccati.rs`).
    st[1][0] = 0.0;
    st[1][1] = 1.0;
    st[0][3] = 0.0;
    st[1][3] = 0.0;
    (ws, f, st)
}

fn p_blocks(ws: &RiccatiWork) -> Vec<f64> {
    [&ws.p11, &ws.p12, &ws.p21, &ws.p22]
        .iter()
        .flat_map(|b| b.iter().flat_map(|c| c.iter().copied()))
        .collect()
}

/// The 12×12 `Az` and 12×2 `Bz` of a case, dense.
fn dense_stage(
    f: &RiccatiFixed,
    st: &StageRows,
) -> (
    nalgebra::SMatrix<f64, 12, 12>,
    nalgebra::SMatrix<f64, 12, 2>,
) {
    let mut az = nalgebra::SMatrix::<f64, 12, 12>::zeros();
    for r in 0..3 {
        for j in 0..NX {
            az[(r, j)] = st[r][j];
        }
    }
    az[(3, 3)] = f.lags[0];
    az[(4, 4)] = 1.0;
    az[(4, 5)] = f.lags[1];
    az[(5, 5)] = f.lags[2];
    for i in 0..NX {
        az[(NX + i, i)] = f.c[i];
        az[(NX + i, NX + i)] = 1.0;
    }
    let mut bz = nalgebra::SMatrix::<f64, 12, 2>::zeros();
    bz[(3, 0)] = f.b[0];
    bz[(5, 1)] = f.b[1];
    (az, bz)
}

/// `P` of the work storage, 12×12 dense.
fn dense_p(ws: &RiccatiWork) -> nalgebra::SMatrix<f64, 12, 12> {
    nalgebra::SMatrix::<f64, 12, 12>::from_fn(|i, j| match (i < NX, j < NX) {
        (true, true) => ws.p11[j][i],
        (true, false) => ws.p12[j - NX][i],
        (false, true) => ws.p21[j][i - NX],
        (false, false) => ws.p22[j - NX][i - NX],
    })
}

/// Each entry of K_k and P_k passes through at most four rounded sums of at most 12
/// products (W = P Az or G = Bz' P Az, then X = Az' W, then K = S^{-1} G, then
/// P_k = Qbar + X - G' K) and the 2×2 inverse of S. A rounded sum of m terms, in any
/// order, fused or not, is within gamma_m ~ m eps of the exact sum relative to the sum
/// of the absolute terms; the inverse multiplies a relative error in S by at most
/// cond(S), below 3 here (Rbar >= 1, |B' P11 B| < 1). So each computation is within
/// (12 + 12 + 2 + 4) eps cond(S) M of the exact step, M the largest entry of the
/// absolute-value computation (below 50 here: |P| <= 13 I + 1, |A| <= 1.1), and two
/// computations differ by at most twice that: 60 eps * 3 * 50 = 2e-12. (Measured: 1e-14
/// between the structured step and the dense one; a relative change of 1e-10 in one
/// product of S fails.)
const STEP_TOL: f64 = 60.0 * f64::EPSILON * 3.0 * 50.0;

#[test]
fn riccati_step_equals_the_dense_step() {
    let mut seed = 31;
    let mut worst: f64 = 0.0;
    for case in 0..200 {
        let (mut ws, f, st) = riccati_case(&mut seed);
        let p = dense_p(&ws);
        let (az, bz) = dense_stage(&f, &st);
        let q = nalgebra::SMatrix::<f64, 12, 12>::from_fn(|i, j| {
            if i != j {
                0.0
            } else if i < NX {
                f.q_x[i][i]
            } else {
                f.q_v[i - NX][i - NX]
            }
        });
        let r = nalgebra::Matrix2::new(f.r[0], 0.0, 0.0, f.r[1]);
        let s = r + bz.transpose() * p * bz;
        let k = s.try_inverse().unwrap() * bz.transpose() * p * az;
        let p_next = q + az.transpose() * p * az - az.transpose() * p * bz * k;
        let mut g = [[0.0; NU]; 2 * NX];
        assert!(riccati::step::<portable::Lanes<{ portable::FMA }>>(
            &mut ws, &f, &st, &mut g
        ));
        for c in 0..2 * NX {
            for u in 0..NU {
                let e = (g[c][u] - k[(u, c)]).abs();
                worst = worst.max(e);
                assert!(
                    e <= STEP_TOL,
                    "K[{u},{c}], case {case}: {} vs {}",
                    g[c][u],
                    k[(u, c)]
                );
            }
        }
        let e = (dense_p(&ws) - p_next).amax();
        worst = worst.max(e);
        assert!(e <= STEP_TOL, "P_k, case {case}: {e}");
    }
    assert!(worst > 0.0, "the comparison saw no rounding at all");
}

#[test]
fn riccati_step_agrees_with_the_portable_one_at_every_level() {
    let mut seed = 29;
    for case in 0..200 {
        let (ws0, f, st) = riccati_case(&mut seed);
        let (mut ws_ref, mut g_ref) = (ws0.clone(), [[0.0; NU]; 2 * NX]);
        let ok =
            riccati::step::<portable::Lanes<{ portable::FMA }>>(&mut ws_ref, &f, &st, &mut g_ref);
        assert!(ok, "case {case}");
        // The fused portable step: what the x86 levels (AVX2 registers) must equal bitwise.
        let (mut ws_fused, mut g_fused) = (ws0.clone(), [[0.0; NU]; 2 * NX]);
        assert!(riccati::step::<portable::Lanes<true>>(
            &mut ws_fused,
            &f,
            &st,
            &mut g_fused
        ));
        for level in available() {
            let (mut ws, mut g) = (ws0.clone(), [[0.0; NU]; 2 * NX]);
            assert!(
                riccati_step(level, &mut ws, &f, &st, &mut g),
                "{level}, case {case}"
            );
            let (gf, gr) = (g.as_flattened(), g_ref.as_flattened());
            let (pf, pr) = (p_blocks(&ws), p_blocks(&ws_ref));
            #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
            if level != SimdLevel::Portable {
                assert!(
                    bitwise(gf, g_fused.as_flattened()),
                    "K, {level}, case {case}"
                );
                assert!(
                    bitwise(&pf, &p_blocks(&ws_fused)),
                    "P, {level}, case {case}"
                );
            }
            for (x, y) in gf.iter().zip(gr).chain(pf.iter().zip(&pr)) {
                assert!(
                    (x - y).abs() <= STEP_TOL,
                    "{level}, case {case}: {x} vs {y}"
                );
            }
        }
    }
}

/// The pipelined sweep does each stage's operations in another program order only: at
/// every level it equals the step applied stage by stage, bitwise.
#[test]
fn riccati_sweep_is_bitwise_the_step_stage_by_stage_at_every_level() {
    let mut seed = 37;
    for n in [1, 2, 7, 50] {
        let (ws0, f, _) = riccati_case(&mut seed);
        let stages: Vec<StageRows> = (0..n).map(|_| riccati_case(&mut seed).2).collect();
        for level in available() {
            let (mut ws_step, mut ws_sweep) = (ws0.clone(), ws0.clone());
            let mut g_step = vec![GainMatrix::zeros(); n];
            let mut g_sweep = vec![GainMatrix::zeros(); n];
            for k in (0..n).rev() {
                assert!(riccati_step(
                    level,
                    &mut ws_step,
                    &f,
                    &stages[k],
                    &mut g_step[k].data.0
                ));
            }
            assert_eq!(
                riccati_sweep(level, &mut ws_sweep, &f, &stages, &mut g_sweep),
                Ok(())
            );
            for k in 0..n {
                assert!(
                    bitwise(g_step[k].as_slice(), g_sweep[k].as_slice()),
                    "{level}, N = {n}, K_{k}"
                );
            }
            assert!(
                bitwise(&p_blocks(&ws_step), &p_blocks(&ws_sweep)),
                "{level}, N = {n}, P_0"
            );
        }
    }
}

#[test]
fn riccati_step_refuses_an_indefinite_s_and_a_non_finite_gain() {
    let mut seed = 3;
    let (ws0, mut f, st) = riccati_case(&mut seed);
    for level in available() {
        let mut g = [[0.0; NU]; 2 * NX];
        let mut bad = f.clone();
        bad.r = [-10.0, 1.0];
        assert!(
            !riccati_step(level, &mut ws0.clone(), &bad, &st, &mut g),
            "{level}"
        );
        let mut ws = ws0.clone();
        ws.p21[3][0] = f64::INFINITY;
        assert!(!riccati_step(level, &mut ws, &f, &st, &mut g), "{level}");
    }
    f.b = [0.0, 0.0];
    assert!(riccati_step(
        SimdLevel::Portable,
        &mut ws0.clone(),
        &f,
        &st,
        &mut [[0.0; NU]; 2 * NX]
    ));
}

/// The polynomial sine and cosine against the library's: the reduction is exact to about
/// 2^-119 relative, the series' truncation below 0.3 eps and Horner's rounding about 1 ulp
/// for each, so within 4 ulp of the library's (itself within 1 ulp) relative to
/// max(|value|, 2^-30): near the zeros of sin and cos the error is absolute, ~eps |r|.
#[test]
fn sin_cos_agrees_with_the_library_and_is_bitwise_the_same_at_every_level() {
    let mut seed = 41;
    let mut x: Vec<f64> = (0..4000)
        .map(|i| {
            let scale = [1.0, 4.0, 100.0, 1e4][i % 4];
            scale * lcg(&mut seed)
        })
        .collect();
    // Quadrant boundaries, zeros, and the library's domain beyond the polynomial's.
    for k in -8..=8 {
        let b = f64::from(k) * std::f64::consts::FRAC_PI_4;
        x.extend([b, b.next_up(), b.next_down()]);
    }
    x.extend([0.0, -0.0, 1e-300, 2e5, -3e7, f64::NAN, f64::INFINITY]);
    let (mut s_ref, mut c_ref) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    portable::sin_cos_into::<true>(&x, &mut s_ref, &mut c_ref);
    let ulp = |v: f64| v.abs().max(2f64.powi(-30)) * f64::EPSILON;
    for (i, xi) in x.iter().enumerate() {
        let (s, c) = xi.sin_cos();
        if xi.is_finite() {
            assert!(
                (s_ref[i] - s).abs() <= 4.0 * ulp(s),
                "sin({xi}): {} vs {s}",
                s_ref[i]
            );
            assert!(
                (c_ref[i] - c).abs() <= 4.0 * ulp(c),
                "cos({xi}): {} vs {c}",
                c_ref[i]
            );
        } else {
            assert!(s_ref[i].is_nan() && c_ref[i].is_nan(), "{xi}");
        }
    }
    for level in available() {
        let (mut s, mut c) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        sin_cos(level, &x, &mut s, &mut c);
        if level == SimdLevel::Portable && !portable::FMA {
            // Unfused: the same accuracy, other bits.
            for i in 0..x.len() {
                if x[i].is_finite() {
                    assert!(
                        (s[i] - s_ref[i]).abs() <= 8.0 * ulp(s_ref[i]),
                        "{level}, sin({})",
                        x[i]
                    );
                    assert!(
                        (c[i] - c_ref[i]).abs() <= 8.0 * ulp(c_ref[i]),
                        "{level}, cos({})",
                        x[i]
                    );
                }
            }
        } else {
            assert!(bitwise(&s, &s_ref) && bitwise(&c, &c_ref), "{level}");
        }
    }
}

#[test]
fn levels_have_names_detection_and_a_refusal() {
    assert_eq!(SimdLevel::ALL.last(), Some(&SimdLevel::Portable));
    for &level in SimdLevel::ALL {
        assert_eq!(SimdLevel::from_name(level.name()), Ok(level));
        assert_eq!(level.name().parse::<SimdLevel>(), Ok(level));
    }
    let e = SimdLevel::from_name("sse2").unwrap_err();
    assert!(
        e.to_string().contains("sse2") && e.to_string().contains("portable"),
        "{e}"
    );
    let avail = available();
    assert_eq!(avail.first(), Some(&detected()));
    assert_eq!(avail.last(), Some(&SimdLevel::Portable));
    for &level in SimdLevel::ALL {
        // Forcing the detected level changes nothing that parallel tests could see; a
        // level the CPU lacks must be refused.
        if !level.is_supported() {
            assert_eq!(force(level), Err(SimdError::Unsupported { level }));
        }
    }
    #[cfg(any(not(target_arch = "x86_64"), mptrack_portable))]
    assert_eq!(SimdLevel::ALL, &[SimdLevel::Portable]);
}

/// The paths of [`force_from_env`] that leave the level alone (the forcing path is in
/// `tests/simd_force.rs`, its own process): unset, empty, an unknown name, bad Unicode.
#[test]
fn env_values_that_force_nothing() {
    use std::ffi::OsString;
    assert_eq!(force_from_env(|_| None), Ok(None));
    assert_eq!(force_from_env(|_| Some(OsString::new())), Ok(None));
    let mut asked = String::new();
    let e = force_from_env(|name| {
        asked = name.to_string();
        Some("sse2".into())
    })
    .unwrap_err();
    assert_eq!(asked, SIMD_ENV_VAR);
    assert_eq!(
        e.to_string(),
        format!(
            "environment variable MPTRACK_SIMD=sse2: {}",
            SimdLevel::from_name("sse2").unwrap_err()
        )
    );
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStringExt;
        let e = force_from_env(|_| Some(OsString::from_vec(vec![b'a', 0xff]))).unwrap_err();
        assert!(matches!(e, SimdEnvError::NotUnicode { .. }), "{e}");
        assert!(e.to_string().contains("MPTRACK_SIMD"), "{e}");
    }
    assert_eq!(level(), detected());
}
