//! Stability margins of the TVLQR's steering loop at one stage (docs/robustness.md).
//!
//! The feedback of Sec. III.B is `u_fb = -K z` on the augmented error model
//! `z(k+1) = Az z(k) + Bz u_fb(k)` (eq. 10). Frozen at one stage, the loop broken at the
//! steering input `u_1` with the acceleration loop closed is
//!
//! ```text
//! L(z) = K_1 (z I - (Az - Bz_2 K_2))^{-1} Bz_1,      z = e^{j w dt}
//! ```
//!
//! (`K_i` the rows of `K`, `Bz_i` the columns of `Bz`), and the closed loop is `1 + L`. With
//! `w_c` the lowest frequency of `|L| = 1`, the phase margin is `PM = pi + arg L(e^{j w_c
//! dt})`, the delay margin `PM / w_c` (the dead time at the steering input that the loop
//! tolerates, to the resolution of the sampled loop), and the gain margin `1 / |L|` at the
//! lowest frequency where `arg L = -pi`. Frozen-stage margins are the usual engineering
//! proxy for a slowly varying loop; they are computed on the design model, which does not
//! hold a plant's unmodelled dynamics (tyres, yaw inertia), so a real car's are smaller.
//!
//! # Memory
//! [`steering_margins`] allocates nothing (fixed-size 12×12 complex work matrices); it costs
//! a few hundred 12×12 complex LU solves, about a millisecond: an analysis, not a control
//! step.

use nalgebra::{Complex, SMatrix, SVector};

use crate::lqr::{AugInputMatrix, AugMatrix, Gain, NZ, Tvlqr, augmented};

/// Points of the logarithmic frequency grid between `W_MIN` and the Nyquist frequency.
const GRID: usize = 300;
/// Lowest frequency of the grid \[rad/s\].
const W_MIN: f64 = 1e-2;
/// Bisection steps refining a crossing: the grid's ratio `(pi/dt / W_MIN)^(1/GRID)` shrinks
/// by `2^-40`.
const BISECTIONS: usize = 40;

/// The margins of one stage's steering loop (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// Gain crossover `w_c` \[rad/s\], `None` if `|L| < 1` at every frequency.
    pub crossover: Option<f64>,
    /// Phase margin \[rad\] at `w_c` (`inf` without a crossover).
    pub phase_margin: f64,
    /// Delay margin `PM / w_c` \[s\] (`inf` without a crossover).
    pub delay_margin: f64,
    /// Gain margin `1 / |L|` at the phase crossover (`inf` without one) \[-\].
    pub gain_margin: f64,
}

type CMatrix = SMatrix<Complex<f64>, NZ, NZ>;
type CVector = SVector<Complex<f64>, NZ>;

/// The loop transfer `L(e^{j w dt})` of the module doc.
fn loop_at(a: &CMatrix, b1: &CVector, k1: &CVector, w: f64, dt: f64) -> Complex<f64> {
    let z = Complex::from_polar(1.0, w * dt);
    let m = CMatrix::from_diagonal_element(z) - a;
    match m.lu().solve(b1) {
        // `dot` does not conjugate: sum_i k_i x_i.
        Some(x) => k1.dot(&x),
        None => Complex::new(f64::INFINITY, 0.0),
    }
}

/// Bisection on `[lo, hi]` (geometric) for a sign change of `f`.
fn refine(mut lo: f64, mut hi: f64, f: &dyn Fn(f64) -> f64) -> f64 {
    let f_lo = f(lo) > 0.0;
    for _ in 0..BISECTIONS {
        let mid = (lo * hi).sqrt();
        if (f(mid) > 0.0) == f_lo {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo * hi).sqrt()
}

/// The margins of the steering loop of gain `k` on the stage `(az, bz)` sampled at `dt`
/// \[s\] (module doc).
pub fn steering_margins(az: &AugMatrix, bz: &AugInputMatrix, k: &Gain, dt: f64) -> Margins {
    let c = |v: f64| Complex::new(v, 0.0);
    // Az - Bz_2 K_2: the acceleration loop closed.
    let a = CMatrix::from_fn(|i, j| c(az[(i, j)] - bz[(i, 1)] * k[(1, j)]));
    let b1 = CVector::from_fn(|i, _| c(bz[(i, 0)]));
    let k1 = CVector::from_fn(|j, _| c(k[(0, j)]));
    let l = |w: f64| loop_at(&a, &b1, &k1, w, dt);
    let w_max = std::f64::consts::PI / dt;
    let ratio = (w_max / W_MIN).powf(1.0 / GRID as f64);
    let mag = |w: f64| l(w).norm() - 1.0;
    // arg L = -pi where the imaginary part changes sign with a negative real part.
    let imag = |w: f64| l(w).im;
    let mut crossover = None;
    let mut phase_cross = None;
    let mut w = W_MIN;
    let mut lw = l(w);
    for _ in 0..GRID {
        if crossover.is_some() && phase_cross.is_some() {
            break;
        }
        let w2 = (w * ratio).min(w_max);
        let lw2 = l(w2);
        if crossover.is_none() && (lw.norm() > 1.0) != (lw2.norm() > 1.0) {
            crossover = Some(refine(w, w2, &mag));
        }
        if phase_cross.is_none() && (lw.im > 0.0) != (lw2.im > 0.0) {
            let wp = refine(w, w2, &imag);
            if l(wp).re < 0.0 {
                phase_cross = Some(wp);
            }
        }
        (w, lw) = (w2, lw2);
    }
    let (phase_margin, delay_margin) = match crossover {
        Some(wc) => {
            let pm = std::f64::consts::PI + l(wc).arg();
            let pm = if pm > std::f64::consts::PI {
                pm - 2.0 * std::f64::consts::PI
            } else {
                pm
            };
            (pm, pm / wc)
        }
        None => (f64::INFINITY, f64::INFINITY),
    };
    let gain_margin = phase_cross.map_or(f64::INFINITY, |wp| 1.0 / l(wp).norm());
    Margins {
        crossover,
        phase_margin,
        delay_margin,
        gain_margin,
    }
}

/// The margins of `lqr`'s first stage after its last successful update (the design model,
/// `[feedback] design_lag_factor` included), or `None` before one.
pub(crate) fn first_stage(lqr: &Tvlqr) -> Option<Margins> {
    if !lqr.has_gains() {
        return None;
    }
    let (az, bz) = augmented(lqr.first_stage_a(), lqr.b(), &lqr.settings().integrate);
    Some(steering_margins(&az, &bz, lqr.gain(0), lqr.dt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One integrator under proportional feedback, `x(k+1) = x(k) + b u`, `u = -g x`:
    /// `L(z) = g b / (z - 1)`. `|e^{j w dt} - 1| = 2 sin(w dt / 2)`, so `w_c = (2 / dt)
    /// asin(g b / 2)`, and `arg L = -(pi/2 + w dt / 2)`, so `PM = pi/2 - w_c dt / 2`; the
    /// phase reaches `-pi` only at Nyquist, where `|L| = g b / 2`.
    #[test]
    fn one_integrator_matches_the_closed_form() {
        let dt = 0.02;
        for gb in [0.05, 0.3, 1.0] {
            let mut az = AugMatrix::identity();
            az[(0, 0)] = 1.0;
            let mut bz = AugInputMatrix::zeros();
            bz[(0, 0)] = gb;
            // The acceleration channel acts on a decoupled state it does not feed back.
            bz[(1, 1)] = 1.0;
            let mut k = Gain::zeros();
            k[(0, 0)] = 1.0;
            let m = steering_margins(&az, &bz, &k, dt);
            let wc = 2.0 / dt * (gb / 2.0f64).asin();
            let pm = std::f64::consts::FRAC_PI_2 - wc * dt / 2.0;
            let got = m.crossover.unwrap();
            assert!((got - wc).abs() < 1e-9 * wc, "{gb}: w_c {got} vs {wc}");
            assert!(
                (m.phase_margin - pm).abs() < 1e-9,
                "{gb}: PM {} vs {pm}",
                m.phase_margin
            );
            assert!((m.delay_margin - pm / wc).abs() < 1e-9 * pm / wc);
            // No phase crossover below Nyquist on the open grid.
            assert!(
                m.gain_margin >= 2.0 / gb * (1.0 - 1e-6),
                "{gb}: GM {}",
                m.gain_margin
            );
        }
    }

    #[test]
    fn no_crossover_means_infinite_margins() {
        let az = AugMatrix::identity() * 0.5;
        let mut bz = AugInputMatrix::zeros();
        bz[(0, 0)] = 0.01;
        let mut k = Gain::zeros();
        k[(0, 0)] = 1.0;
        let m = steering_margins(&az, &bz, &k, 0.02);
        assert_eq!(m.crossover, None);
        assert!(m.delay_margin.is_infinite() && m.phase_margin.is_infinite());
    }
}
