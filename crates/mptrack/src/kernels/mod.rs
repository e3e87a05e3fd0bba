//! The numeric kernels of the solvers, one implementation per instruction set, chosen at
//! run time.
//!
//! # Levels
//!
//! A [`SimdLevel`] names one set of kernels. It is detected once per process
//! ([`detected`]: the best level the CPU supports) and may be lowered for the whole process
//! with [`force`] (tests, benchmarks; the library reads no environment variable, the `mptrack`
//! binary, the benches and the examples honour `MPTRACK_SIMD=avx512|avx2|portable`).
//! [`level`] is the one the solvers use.
//!
//! | level | kernels | requires |
//! |---|---|---|
//! | [`SimdLevel::Avx512`] | `avx512.rs` (Cholesky panel), else `avx2.rs` | AVX-512F, AVX2, FMA |
//! | [`SimdLevel::Avx2Fma`] | `avx2.rs` | AVX2, FMA |
//! | [`SimdLevel::Portable`] | `portable.rs`, plain Rust | nothing |
//!
//! Only `Portable` exists on targets other than x86-64 and under `--cfg mptrack_portable`
//! (which compiles, on x86-64, exactly the code such a target compiles). The portable
//! kernels fuse multiply-adds (`f64::mul_add`) where the target has FMA
//! (`target_feature = "fma"`, or aarch64), and are the reference of the tests: each level
//! is checked against them, bitwise where it does the same operations in the same order,
//! else to a tolerance derived from the operation count.
//!
//! # Kernels and notation
//!
//! The kernels are crate-internal; this is their contract. Matrices are column-major
//! slices: entry `(i, j)` of an n×n `m` is `m[j n + i]`.
//!
//! - `cholesky_lower`: `P = L L'` in place, left-looking, blocked by panels of four
//!   columns. The update of a panel by the finished columns to its left,
//!   `L[i, j] -= sum_{k < j0} L[j, k] L[i, k]`, `j = j0..j0+3`, `i >= j`, loads each
//!   `L[i, k]` once for the four columns. Portable and AVX2 sum over `k` in groups of four,
//!   `c -= ((l0 c0 + l1 c1) + l2 c2) + l3 c3`, unfused (bitwise equal); AVX-512 goes
//!   sixteen rows at a time with `c -= L[j, k] L[i, k]` fused, one `k` at a time.
//! - `forward_solve`, `backward_solve`: `L y = b` and `L' x = y`, given
//!   `inv_diag[j] = 1 / L[j, j]`, blocked by four columns (rows).
//! - `mat_vec`: `out = M x` by column axpys (`P x` of the KKT residual and of
//!   [`crate::qp::hessian::DenseCholesky`]).
//! - `tracking_columns`: the condensed Hessian's block columns below the diagonal,
//!   `T <- T A_{j+1}`, `H_ij = T_i B_j` over the nonzeros `(r, c, v)` of `A_{j+1}`, `B_j`
//!   (`qp::condense`).
//! - `riccati_step`, `riccati_sweep`: the structured TVLQR step
//!   `K_k = S^{-1} G`, `P_k = Qbar + Az' P Az - G' K` on the 6×6 blocks of
//!   `P = [P11 P12; P21 P22]` with `S = Rbar + B' P11 B`, `G = Bz' P Az` (`crate::lqr`),
//!   over the known zeros of `A`, `B` and `C`; each block column is padded to eight lanes
//!   (`Col`). Written once (`riccati.rs`) over four-lane vectors, which `portable.rs`
//!   implements with arrays and `avx2.rs` with registers.
//! - `sin_cos`: sines and cosines of a slice of angles in one vectorised pass (the
//!   TVLQR's stages).
//!
//! Each kernel takes the level explicitly (the tests run every level side by side, which a
//! process-wide [`force`] could not do on parallel test threads); the solvers pass
//! [`level`]. A level the CPU lacks is never run: the kernels assert it.
//!
//! # Memory
//! Nothing here allocates.

use std::ffi::OsString;
use std::fmt;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU8, Ordering};

use nalgebra::SMatrix;

#[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
mod avx2;
#[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
mod avx512;
mod portable;
mod riccati;

#[cfg(test)]
mod tests;

/// States of a stage of the Riccati kernels (the 6×6 blocks).
pub(crate) const NX: usize = 6;
/// Inputs of a stage of the Riccati kernels.
pub(crate) const NU: usize = 2;

/// One set of kernels (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum SimdLevel {
    /// x86-64 with AVX-512F, AVX2 and FMA: eight-lane kernels where they pay, else AVX2.
    #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
    Avx512,
    /// x86-64 with AVX2 and FMA: four-lane kernels.
    #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
    Avx2Fma,
    /// Plain Rust, every target (fused multiply-add where the target has FMA).
    Portable,
}

impl SimdLevel {
    /// Every level this build has, best first (whether or not the CPU supports it).
    pub const ALL: &'static [SimdLevel] = &[
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512,
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx2Fma,
        SimdLevel::Portable,
    ];

    /// The name used by `MPTRACK_SIMD` and in reports: `avx512`, `avx2`, `portable`.
    pub fn name(self) -> &'static str {
        match self {
            #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
            SimdLevel::Avx512 => "avx512",
            #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
            SimdLevel::Avx2Fma => "avx2",
            SimdLevel::Portable => "portable",
        }
    }

    /// The level of a name ([`SimdLevel::name`]); `Err` names the levels this build knows.
    pub fn from_name(name: &str) -> Result<Self, SimdError> {
        Self::ALL
            .iter()
            .copied()
            .find(|l| l.name() == name)
            .ok_or_else(|| SimdError::Unknown {
                name: name.to_string(),
            })
    }

    /// `true` if this CPU can run the level.
    pub fn is_supported(self) -> bool {
        match self {
            #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
            SimdLevel::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
            SimdLevel::Avx2Fma => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            SimdLevel::Portable => true,
        }
    }

    /// The index in [`SimdLevel::ALL`] (the declaration order; a lower index needs a
    /// superset of the instructions of a higher one).
    fn index(self) -> u8 {
        self as u8
    }
}

impl fmt::Display for SimdLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SimdLevel {
    type Err = SimdError;
    fn from_str(s: &str) -> Result<Self, SimdError> {
        Self::from_name(s)
    }
}

/// A level that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimdError {
    /// No level of this build has the name.
    #[error(
        "unknown SIMD level `{name}` (this build has: {})",
        names(SimdLevel::ALL)
    )]
    Unknown {
        /// The name given.
        name: String,
    },
    /// The CPU lacks the level's instructions.
    #[error("this CPU does not support the SIMD level `{level}` (it supports: {})", names(&available()))]
    Unsupported {
        /// The level asked for.
        level: SimdLevel,
    },
}

fn names(levels: &[SimdLevel]) -> String {
    levels
        .iter()
        .map(|l| l.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The best level this CPU supports, detected on the first call.
pub fn detected() -> SimdLevel {
    static DETECTED: OnceLock<SimdLevel> = OnceLock::new();
    *DETECTED.get_or_init(|| {
        SimdLevel::ALL
            .iter()
            .copied()
            .find(|l| l.is_supported())
            .unwrap_or(SimdLevel::Portable)
    })
}

/// The levels this CPU supports, best first (always ends with [`SimdLevel::Portable`]).
pub fn available() -> Vec<SimdLevel> {
    SimdLevel::ALL
        .iter()
        .copied()
        .filter(|l| l.is_supported())
        .collect()
}

/// `u8::MAX` for none, else the index in [`SimdLevel::ALL`].
static FORCED: AtomicU8 = AtomicU8::new(u8::MAX);

/// The level the solvers use: the one [`force`]d, else [`detected`].
#[inline]
pub fn level() -> SimdLevel {
    match FORCED.load(Ordering::Relaxed) {
        u8::MAX => detected(),
        i => SimdLevel::ALL[i as usize],
    }
}

/// Makes every later solve in the process use `level` (for tests and benchmarks); refuses
/// a level the CPU lacks. Results may differ from the detected level's in rounding.
pub fn force(level: SimdLevel) -> Result<(), SimdError> {
    if !level.is_supported() {
        return Err(SimdError::Unsupported { level });
    }
    FORCED.store(level.index(), Ordering::Relaxed);
    Ok(())
}

/// [`force`] by name ([`SimdLevel::from_name`]): what the binary, the benches and the
/// examples do with the value of `MPTRACK_SIMD` (the library reads no environment).
pub fn force_named(name: &str) -> Result<SimdLevel, SimdError> {
    let level = SimdLevel::from_name(name)?;
    force(level)?;
    Ok(level)
}

/// The environment variable with which the binary, the benches and the examples force a
/// level, `avx512|avx2|portable`. The library reads no environment: a program hands its
/// reader to [`force_from_env`].
pub const SIMD_ENV_VAR: &str = "MPTRACK_SIMD";

/// [`force_named`] with the value of [`SIMD_ENV_VAR`] that `read` returns (a program
/// passes `std::env::var_os`; the library reads no environment itself): unset or empty
/// keeps the level and returns `Ok(None)`; a name forces its level and returns it. The
/// error names the variable and the value.
pub fn force_from_env(
    read: impl FnOnce(&'static str) -> Option<OsString>,
) -> Result<Option<SimdLevel>, SimdEnvError> {
    let Some(value) = read(SIMD_ENV_VAR).filter(|v| !v.is_empty()) else {
        return Ok(None);
    };
    let name = value.to_str().ok_or_else(|| SimdEnvError::NotUnicode {
        value: value.to_string_lossy().into_owned(),
    })?;
    force_named(name)
        .map(Some)
        .map_err(|error| SimdEnvError::Level {
            value: name.to_string(),
            error,
        })
}

/// A value of [`SIMD_ENV_VAR`] that cannot be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SimdEnvError {
    /// The value names no level, or one this CPU lacks.
    #[error("environment variable {SIMD_ENV_VAR}={value}: {error}")]
    Level {
        /// The value.
        value: String,
        /// Why its level cannot be used.
        error: SimdError,
    },
    /// The value is not valid Unicode.
    #[error("environment variable {SIMD_ENV_VAR}={value:?} is not valid Unicode")]
    NotUnicode {
        /// The value, with its invalid bytes replaced.
        value: String,
    },
}

/// Undoes [`force`]: back to the [`detected`] level.
pub fn unforce() {
    FORCED.store(u8::MAX, Ordering::Relaxed);
}

/// The level to run, asserted supported (a kernel never runs instructions the CPU lacks):
/// every level needs a subset of the instructions of the levels before it in
/// [`SimdLevel::ALL`], so a level at or after the detected one is supported (one load of
/// the cached detection, not a feature test per call).
#[inline]
fn checked(level: SimdLevel) -> SimdLevel {
    assert!(
        level.index() >= detected().index(),
        "SIMD level {level} is not supported by this CPU"
    );
    level
}

/// Factorisation failure at the given pivot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pivot {
    /// Index of the failing pivot.
    pub index: usize,
    /// Its value.
    pub value: f64,
}

/// In-place lower Cholesky factor of the n×n column-major `data` (lower triangle read and
/// overwritten, strict upper triangle untouched), failing on a pivot that is NaN, infinite
/// or `<= tol`. Portable and AVX2 are bitwise the plain column-by-column form; AVX-512 fuses
/// (module doc).
pub(crate) fn cholesky_lower(
    level: SimdLevel,
    data: &mut [f64],
    n: usize,
    tol: f64,
) -> Result<(), Pivot> {
    assert_eq!(data.len(), n * n);
    match checked(level) {
        // SAFETY: `checked` asserted that the CPU has AVX-512F, AVX2 and FMA.
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512 => unsafe { avx512::cholesky_lower(data, n, tol) },
        // SAFETY: `checked` asserted that the CPU has AVX2 and FMA.
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx2Fma => unsafe { avx2::cholesky_lower(data, n, tol) },
        SimdLevel::Portable => portable::cholesky_lower(data, n, tol),
    }
}

/// Solves `L y = b` in place (`l` the n×n column-major lower factor, `inv_diag[j] = 1 /
/// L[j, j]`), skipping the leading zeros of `b` below `start`. Blocked by four columns: the
/// 4×4 diagonal block is solved, then the rows below take the four columns in one pass
/// (`b_i -= ((L_ij y_j + L_ij+1 y_j+1) + L_ij+2 y_j+2) + L_ij+3 y_j+3`), which vectorises
/// and leaves a dependency chain of one block instead of one column. Every level does the
/// same operations (bitwise equal).
pub(crate) fn forward_solve(
    level: SimdLevel,
    l: &[f64],
    n: usize,
    inv_diag: &[f64],
    b: &mut [f64],
    start: usize,
) {
    match checked(level) {
        // SAFETY: `checked` asserted AVX2 (both levels have it).
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512 | SimdLevel::Avx2Fma => unsafe {
            avx2::forward_solve(l, n, inv_diag, b, start)
        },
        SimdLevel::Portable => portable::forward_solve(l, n, inv_diag, b, start),
    }
}

/// Solves `L' x = y` in place (as [`forward_solve`]). Blocked by four rows from the bottom:
/// the four dot products with the solved tail are independent (they overlap in the CPU),
/// then the 4×4 block is solved. The AVX2 dot products fuse and sum in another order than
/// the portable ones.
pub(crate) fn backward_solve(
    level: SimdLevel,
    l: &[f64],
    n: usize,
    inv_diag: &[f64],
    b: &mut [f64],
) {
    match checked(level) {
        // SAFETY: `checked` asserted AVX2 and FMA (both levels have them).
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512 | SimdLevel::Avx2Fma => unsafe {
            avx2::backward_solve(l, n, inv_diag, b)
        },
        SimdLevel::Portable => portable::backward_solve(l, n, inv_diag, b),
    }
}

/// `out = M x` for the column-major n×n `m` (column axpys; the same operations at every
/// level).
pub(crate) fn mat_vec(level: SimdLevel, m: &[f64], n: usize, x: &[f64], out: &mut [f64]) {
    match checked(level) {
        // SAFETY: `checked` asserted AVX2 (both levels have it).
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512 | SimdLevel::Avx2Fma => unsafe { avx2::mat_vec(m, n, x, out) },
        SimdLevel::Portable => portable::mat_vec(m, n, x, out),
    }
}

/// The block columns of the condensed tracking Hessian below its block diagonal, for a
/// horizon of `nn` stages of `NX` states and `NU` inputs (`n = NU nn` variables;
/// `qp::condense`): `tc` holds the stacked
/// rows `T_i = 2 B_i' P_{i+1} Phi(i+1, j+1)` by columns (`tc[r n + NU i + u] = T_i[u,
/// r]`, `NX n`), updated in place by `T <- T A_{j+1}` over the nonzeros `(r, c, v)` of
/// `a_nz[j + 1]`; then `H_ij = T_i B_j` over those of `b_nz[j]` is written into column
/// `NU j + c` of the column-major n×n `pd` below the block diagonal and mirrored into its
/// row. `t_next` (`NX n`) and `h_col` (`n`) are work for the portable level. Every level
/// does the same operations (bitwise equal).
#[allow(clippy::too_many_arguments)]
pub(crate) fn tracking_columns<const NX: usize, const NU: usize>(
    level: SimdLevel,
    nn: usize,
    tc: &mut [f64],
    pd: &mut [f64],
    a_nz: &[Vec<(usize, usize, f64)>],
    b_nz: &[Vec<(usize, usize, f64)>],
    t_next: &mut [f64],
    h_col: &mut [f64],
) {
    match checked(level) {
        // SAFETY: `checked` asserted AVX2 (both levels have it).
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512 | SimdLevel::Avx2Fma => {
            let _ = (t_next, h_col);
            unsafe { avx2::tracking_columns::<NX, NU>(nn, tc, pd, a_nz, b_nz) }
        }
        SimdLevel::Portable => {
            portable::tracking_columns::<NX, NU>(nn, tc, pd, a_nz, b_nz, t_next, h_col)
        }
    }
}

/// A column of a 6-row block, padded to eight lanes (lanes 6 and 7 stay zero): one AVX-512
/// register or two AVX2 registers, so that every column operation is whole vectors.
pub(crate) type Col = [f64; 8];
/// A 6×6 block stored as six padded columns: `m[c][r]` is entry `(r, c)`.
pub(crate) type Block = [Col; NX];
/// The zero column.
pub(crate) const ZERO_COL: Col = [0.0; 8];
/// `K_k`, 2×12.
pub(crate) type GainMatrix = SMatrix<f64, NU, { 2 * NX }>;

pub(crate) use riccati::{RiccatiFixed, RiccatiWork, StageRows};

/// A diagonal block `diag(d)`.
pub(crate) fn diagonal(d: &[f64]) -> Block {
    let mut m = [ZERO_COL; NX];
    for (i, c) in m.iter_mut().enumerate() {
        c[i] = d[i];
    }
    m
}

/// One structured Riccati step (`riccati.rs` states it and the structure of `A`, `B`, `C`
/// it uses; `crate::lqr` the recursion): reads `P_{k+1}` from `ws` and the stage's rows
/// `s, y, theta` of `A = A_fb(k)`, writes `K_k` into `gain` (column-major 2×12,
/// `gain[c][u]`) and `P_k` into `ws`. Returns `false` (with `ws` and `gain` unspecified) if
/// `S` is not positive definite or `K_k` is not finite. The portable step fuses where the
/// target has FMA; AVX2 (also the AVX-512 level's) fuses and is bitwise the fused portable
/// step.
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) fn riccati_step(
    level: SimdLevel,
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    st: &StageRows,
    gain: &mut [[f64; NU]; 2 * NX],
) -> bool {
    match checked(level) {
        // SAFETY: `checked` asserted AVX2 and FMA (both levels have them).
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512 | SimdLevel::Avx2Fma => unsafe { avx2::riccati_step(ws, f, st, gain) },
        SimdLevel::Portable => riccati::step::<portable::Lanes<{ portable::FMA }>>(ws, f, st, gain),
    }
}

/// The backward sweep: for `k = N-1..0` (`N = gains.len() = stages.len()`),
/// [`riccati_step`] with `stages[k]` into `gains[k]`, from `P_N` in `ws` to `P_0`; `Err(k)`
/// if stage `k` fails. The whole loop is compiled for the level's instructions.
pub(crate) fn riccati_sweep(
    level: SimdLevel,
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    stages: &[StageRows],
    gains: &mut [GainMatrix],
) -> Result<(), usize> {
    match checked(level) {
        // SAFETY: `checked` asserted AVX2 and FMA (both levels have them).
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512 | SimdLevel::Avx2Fma => unsafe {
            avx2::riccati_sweep(ws, f, stages, gains)
        },
        SimdLevel::Portable => {
            riccati::sweep::<portable::Lanes<{ portable::FMA }>>(ws, f, stages, gains)
        }
    }
}

/// `s[i] = sin x[i]`, `c[i] = cos x[i]` for all `i` (the slices of equal length): a
/// polynomial within a few ulp of the library's `sin_cos` (`portable::sin_cos_one`), in
/// one vectorised pass; the library's for `|x| > 1e5` and non-finite `x`. Every level does
/// the same operations (bitwise equal where the target fuses; the AVX2 level always does).
pub(crate) fn sin_cos(level: SimdLevel, x: &[f64], s: &mut [f64], c: &mut [f64]) {
    match checked(level) {
        // SAFETY: `checked` asserted AVX2 and FMA (both levels have them).
        #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
        SimdLevel::Avx512 | SimdLevel::Avx2Fma => unsafe { avx2::sin_cos(x, s, c) },
        SimdLevel::Portable => portable::sin_cos_into::<{ portable::FMA }>(x, s, c),
    }
}
