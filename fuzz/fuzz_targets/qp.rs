//! The QP solvers on random dense QPs (issue 9): a `QpSpec` built by `arbitrary` (n <= 20,
//! m <= 30; duplicated, inconsistent, near-dependent and zero rows; crossed sides; scale
//! factors 1e-8..1e8), solved by our Goldfarb-Idnani solver and by Clarabel
//! (`fuzz_props::check_qp` states the properties).
#![no_main]

use arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;

#[path = "../../crates/mptrack-sim/tests/fuzz_props/mod.rs"]
mod props;

use props::{QP_MAX_M, QP_MAX_N, QpSpec, RowKind, RowSpec, Side};

/// A value in [-1, 1] on a grid of 2^16 steps, with the ends and 0 likely.
fn unit(u: &mut Unstructured) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=15)? {
        0 => 0.0,
        1 => 1.0,
        2 => -1.0,
        _ => u.int_in_range(-32768i32..=32768)? as f64 / 32768.0,
    })
}

/// `10^e` with e in [lo, 1] on a grid of 0.01.
fn pow10(u: &mut Unstructured, lo: i32) -> Result<f64> {
    Ok(10f64.powf(u.int_in_range(lo * 100..=100)? as f64 / 100.0))
}

/// A margin >= 0: 0, or `10^e` with e in [lo, 1].
fn margin(u: &mut Unstructured, lo: i32) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=5)? {
        0 => 0.0,
        _ => pow10(u, lo)?,
    })
}

/// The ranges of one problem: a tame problem keeps every scale, margin, gap and
/// near-dependence
/// inside what `QpSpec::well_scaled` accepts (so that the comparisons apply when
/// `cond(P)` allows); the others span scale factors 1e-8..1e8, gaps down to 1e-12 and
/// rows dependent to 1e-14.
struct Ranges {
    exp: i8,
    mu: i8,
    gap: i32,
    factor: i32,
    eps: i8,
}

fn side(u: &mut Unstructured, r: &Ranges) -> Result<Side> {
    // Crossed sides are rare (1 in 60), so that many problems stay feasible.
    Ok(match u.int_in_range(0u8..=59)? {
        0..=11 => Side::Free,
        12..=17 => Side::Lower(margin(u, r.gap)?),
        18..=23 => Side::Upper(margin(u, r.gap)?),
        24..=41 => Side::Both(margin(u, r.gap)?, margin(u, r.gap)?),
        42..=58 => Side::Equality,
        _ => Side::Crossed(pow10(u, r.gap)?),
    })
}

fn spec(u: &mut Unstructured) -> Result<QpSpec> {
    let r = if u.ratio(1u8, 2u8)? {
        Ranges {
            exp: 1,
            mu: -2,
            gap: -3,
            factor: 2,
            eps: -3,
        }
    } else {
        Ranges {
            exp: 8,
            mu: -8,
            gap: -12,
            factor: 3,
            eps: -14,
        }
    };
    let n = u.int_in_range(1..=QP_MAX_N)?;
    let m = u.int_in_range(0..=QP_MAX_M)?;
    let mut g = Vec::with_capacity(n * n);
    for _ in 0..n * n {
        g.push(unit(u)?);
    }
    let mu_exp = u.int_in_range(r.mu..=2)?;
    let mut d_exp = Vec::with_capacity(n);
    let mut q_raw = Vec::with_capacity(n);
    let mut xs = Vec::with_capacity(n);
    let mut bounds = Vec::with_capacity(n);
    for _ in 0..n {
        d_exp.push(u.int_in_range(-r.exp..=r.exp)?);
        q_raw.push(unit(u)?);
        xs.push(unit(u)?);
        bounds.push(side(u, &r)?);
    }
    let q_exp = u.int_in_range(-r.exp..=r.exp)?;
    let mut a = Vec::with_capacity(m * n);
    for _ in 0..m * n {
        a.push(unit(u)?);
    }
    let mut rows = Vec::with_capacity(m);
    for _ in 0..m {
        let of = u.int_in_range(0usize..=QP_MAX_M)?;
        let factor = 10f64.powf(u.int_in_range(-r.factor * 100..=r.factor * 100)? as f64 / 100.0);
        let kind = match u.int_in_range(0u8..=19)? {
            0..=9 => RowKind::Fresh,
            10..=12 => RowKind::Duplicate { of, factor },
            13 => RowKind::Inconsistent {
                of,
                factor,
                gap: pow10(u, r.gap)?,
            },
            14..=17 => RowKind::NearDependent {
                of,
                eps_exp: u.int_in_range(r.eps..=-1)?,
            },
            _ => RowKind::Zero,
        };
        rows.push(RowSpec {
            kind,
            scale_exp: u.int_in_range(-r.exp..=r.exp)?,
            side: side(u, &r)?,
        });
    }
    Ok(QpSpec {
        n,
        g,
        mu_exp,
        d_exp,
        q_raw,
        q_exp,
        xs,
        bounds,
        a,
        rows,
    })
}

/// With `FUZZ_PRINT_QP` set, each spec is printed on stderr first (to turn an artifact into
/// a regression test).
fn print_specs() -> bool {
    static PRINT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *PRINT.get_or_init(|| std::env::var_os("FUZZ_PRINT_QP").is_some())
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    if let Ok(s) = spec(&mut u) {
        if print_specs() {
            eprintln!("{s:?}");
        }
        props::check_qp(&s);
    }
});
