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

/// A margin or gap >= 0: 0, or `10^e` with e in [-12, 1].
fn margin(u: &mut Unstructured) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=5)? {
        0 => 0.0,
        _ => 10f64.powf(u.int_in_range(-1200i32..=100)? as f64 / 100.0),
    })
}

fn side(u: &mut Unstructured) -> Result<Side> {
    Ok(match u.int_in_range(0u8..=9)? {
        0 | 1 => Side::Free,
        2 => Side::Lower(margin(u)?),
        3 => Side::Upper(margin(u)?),
        4..=6 => Side::Both(margin(u)?, margin(u)?),
        7 | 8 => Side::Equality,
        _ => Side::Crossed(margin(u)?.max(1e-12)),
    })
}

fn exp(u: &mut Unstructured, lo: i8, hi: i8) -> Result<i8> {
    // Mostly 0, so that well-scaled problems (compared) are common.
    if u.ratio(1u8, 2u8)? {
        return Ok(0);
    }
    u.int_in_range(lo..=hi)
}

fn factor(u: &mut Unstructured) -> Result<f64> {
    Ok(10f64.powf(u.int_in_range(-300i32..=300)? as f64 / 100.0))
}

fn spec(u: &mut Unstructured) -> Result<QpSpec> {
    let n = u.int_in_range(1..=QP_MAX_N)?;
    let m = u.int_in_range(0..=QP_MAX_M)?;
    let mut g = Vec::with_capacity(n * n);
    for _ in 0..n * n {
        g.push(unit(u)?);
    }
    let mu_exp = u.int_in_range(-8i8..=2)?;
    let mut d_exp = Vec::with_capacity(n);
    let mut q_raw = Vec::with_capacity(n);
    let mut xs = Vec::with_capacity(n);
    let mut bounds = Vec::with_capacity(n);
    for _ in 0..n {
        d_exp.push(exp(u, -8, 8)?);
        q_raw.push(unit(u)?);
        xs.push(unit(u)?);
        bounds.push(side(u)?);
    }
    let q_exp = exp(u, -8, 8)?;
    let mut a = Vec::with_capacity(m * n);
    for _ in 0..m * n {
        a.push(unit(u)?);
    }
    let mut rows = Vec::with_capacity(m);
    for _ in 0..m {
        let of = u.int_in_range(0usize..=QP_MAX_M)?;
        let kind = match u.int_in_range(0u8..=9)? {
            0..=4 => RowKind::Fresh,
            5 => RowKind::Duplicate {
                of,
                factor: factor(u)?,
            },
            6 => RowKind::Inconsistent {
                of,
                factor: factor(u)?,
                gap: margin(u)?.max(1e-12),
            },
            7 | 8 => RowKind::NearDependent {
                of,
                eps_exp: u.int_in_range(-14i8..=-1)?,
            },
            _ => RowKind::Zero,
        };
        rows.push(RowSpec {
            kind,
            scale_exp: exp(u, -8, 8)?,
            side: side(u)?,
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

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    if let Ok(s) = spec(&mut u) {
        props::check_qp(&s);
    }
});
