//! # mptrack-c
//!
//! The C API of [`mptrack`]: the streaming feedback-feedforward controller
//! ([`mptrack::control::FeedbackFeedforward`]) behind an opaque handle. The header is
//! `include/mptrack.h`, written by cbindgen from this file (a test checks that it is
//! current); docs/c.md is the guide.
//!
//! It is a thin layer: it checks and converts C values ([`config`] turns TOML text into the
//! settings, naming the field and its line) and calls the library; all control logic stays
//! in Rust.
//!
//! # Conventions
//! * Every fallible function returns an [`MptrackStatus`] (`MPTRACK_OK` = 0, or an
//!   `MPTRACK_ERR_*` code) and takes a last argument `MptrackError *err`, owned by the
//!   caller, which may be `NULL`; it is written only when the call fails, with the code, the
//!   field (or "") and a message, NUL-terminated and truncated to fit.
//! * No panic crosses the boundary: each function runs its body under
//!   [`std::panic::catch_unwind`] and returns `MPTRACK_ERR_PANIC` instead; a controller
//!   whose call panicked is poisoned (later calls return `MPTRACK_ERR_POISONED`) and should
//!   be freed. (A library built with `panic = "abort"` aborts instead.)
//! * A `NULL` pointer where a value is required, or a misaligned one, is `MPTRACK_ERR_NULL`,
//!   never undefined behaviour. Pointers to too little memory, or to memory that is not
//!   initialised, cannot be detected and remain the caller's responsibility.
//! * Units are SI and radians: states `[s, y, theta, delta, v, alpha]`
//!   [m, m, rad, rad, m/s, m/s^2], inputs `[delta_in, alpha_in]` [rad, m/s^2].
//! * A controller may move between threads but must not be used by two at once.
//!
//! # Memory
//! [`mptrack_controller_new`] and [`mptrack_controller_set_reference`] allocate;
//! [`mptrack_controller_step`] allocates nothing (tests/alloc.rs).
#![warn(missing_docs)]
#![warn(clippy::undocumented_unsafe_blocks)]

use std::ffi::{CStr, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

use mptrack::control::{Controller as _, FeedbackFeedforward, Scheme, StepOutput, StepStatus};
use mptrack::model::{Input, NU, NX, State};
use mptrack::qp::SolveStatus;
use mptrack::reference::{MAX_ROWS, Reference};

pub mod config;
mod error;

use error::{Failure, write_error};

/// Bytes of [`MptrackError::field`], with its terminating NUL.
pub const MPTRACK_ERROR_FIELD_CAPACITY: usize = 128;
/// Bytes of [`MptrackError::message`], with its terminating NUL.
pub const MPTRACK_ERROR_MESSAGE_CAPACITY: usize = 512;
/// Entries of a state `[s, y, theta, delta, v, alpha]`.
pub const MPTRACK_NX: usize = 6;
/// Entries of an input `[delta_in, alpha_in]`.
pub const MPTRACK_NU: usize = 2;
const _: () = assert!(MPTRACK_NX == NX && MPTRACK_NU == NU);

/// What a call did: `MPTRACK_OK` or one of the `MPTRACK_ERR_*` codes.
pub type MptrackStatus = i32;
/// The call succeeded.
pub const MPTRACK_OK: MptrackStatus = 0;
/// A required pointer argument was `NULL` or misaligned (the field names it).
pub const MPTRACK_ERR_NULL: MptrackStatus = 1;
/// The TOML text is not valid TOML, names an unknown section or field, has a value of the
/// wrong type, or a setting is out of its domain; the field names it (`optimizer.horizon`)
/// and `line` gives its line in the text when it is written there.
pub const MPTRACK_ERR_SETTINGS: MptrackStatus = 2;
/// The reference is malformed (fewer than 2 rows, times not increasing, a value not
/// finite, ...); `row` is the 1-based row and the field the quantity when known.
pub const MPTRACK_ERR_REFERENCE: MptrackStatus = 3;
/// The library panicked (a bug): the call was abandoned and the controller is poisoned.
pub const MPTRACK_ERR_PANIC: MptrackStatus = 4;
/// The controller panicked in an earlier call; only [`mptrack_controller_free`] is left.
pub const MPTRACK_ERR_POISONED: MptrackStatus = 5;

/// What a control step did: one of the `MPTRACK_STEP_*` codes, mirroring
/// `mptrack::control::StepStatus` (its name: [`mptrack_step_status_name`]).
pub type MptrackStepStatus = i32;
/// No optimizer instant fell in this step: the current nominal is tracked.
pub const MPTRACK_STEP_TRACKING: MptrackStepStatus = 0;
/// The trajectory optimization ran and solved; a new nominal is in force.
pub const MPTRACK_STEP_SOLVED: MptrackStepStatus = 1;
/// The QP did not solve (`solve_status` says how); the previous nominal stays in force.
pub const MPTRACK_STEP_KEPT_NOMINAL: MptrackStepStatus = 2;
/// The QP did not solve and the previous nominal had run out (or there was none): the
/// TVLQR tracks the raw reference (`fallback` is true).
pub const MPTRACK_STEP_REFERENCE_FALLBACK: MptrackStepStatus = 3;
/// The reference ends `short_by` seconds before the horizon does: no QP was built.
pub const MPTRACK_STEP_REFERENCE_TOO_SHORT: MptrackStepStatus = 4;
/// The optimizer rejected its input for another reason.
pub const MPTRACK_STEP_OPTIMIZER_ERROR: MptrackStepStatus = 5;
/// The QP solved later than `controller.solve_deadline_us`: the solution is not used.
pub const MPTRACK_STEP_DEADLINE_MISSED: MptrackStepStatus = 6;
/// A solver failure injected for testing (not reachable through this API).
pub const MPTRACK_STEP_INJECTED_FAILURE: MptrackStepStatus = 7;
/// The feedback-only scheme loaded the raw reference as its nominal.
pub const MPTRACK_STEP_REFERENCE_LOADED: MptrackStepStatus = 8;
/// The measurement (or the given estimate) was not finite: it was ignored and the
/// previous command is held.
pub const MPTRACK_STEP_MEASUREMENT_REJECTED: MptrackStepStatus = 9;
/// `t` was earlier than the previous step's `previous_t` (or not finite): nothing was
/// computed and the previous command is held.
pub const MPTRACK_STEP_TIME_WENT_BACKWARDS: MptrackStepStatus = 10;

/// The outcome of a QP solve: one of the `MPTRACK_SOLVE_*` codes, mirroring
/// `mptrack::qp::SolveStatus` (its name: [`mptrack_solve_status_name`]).
pub type MptrackSolveStatus = i32;
/// The unique optimum was found to the solver's tolerance.
pub const MPTRACK_SOLVE_SOLVED: MptrackSolveStatus = 0;
/// The iteration limit was reached first; the iterate is not optimal.
pub const MPTRACK_SOLVE_MAX_ITERATIONS: MptrackSolveStatus = 1;
/// The constraints admit no point.
pub const MPTRACK_SOLVE_INFEASIBLE: MptrackSolveStatus = 2;
/// Factorization or step failure.
pub const MPTRACK_SOLVE_NUMERICAL_ERROR: MptrackSolveStatus = 3;

/// Why a call failed. Owned by the caller (on the stack is fine; nothing to free); written
/// only by a call that fails.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct MptrackError {
    /// The `MPTRACK_ERR_*` code the call returned.
    pub code: MptrackStatus,
    /// The 1-based line of the TOML text that sets `field`; 0 when unknown or not a TOML
    /// error.
    pub line: u32,
    /// The 1-based row of the reference at fault; 0 when not a row's fault.
    pub row: usize,
    /// The offending field or argument, NUL-terminated: a dotted TOML path
    /// (`feedback.dt`, `optimizer.state_weight[2]`), a reference quantity (`t`, `theta`),
    /// an argument name (`state`); "" when the fault has none.
    pub field: [c_char; MPTRACK_ERROR_FIELD_CAPACITY],
    /// What is wrong, in words, NUL-terminated UTF-8 (truncated at a character boundary).
    /// It starts with the field when there is one: `feedback.dt: must be positive, got -1`.
    pub message: [c_char; MPTRACK_ERROR_MESSAGE_CAPACITY],
}

impl MptrackError {
    /// The field as text (up to its NUL; "" if it is not UTF-8).
    pub fn field_str(&self) -> &str {
        c_chars_str(&self.field)
    }

    /// The message as text (up to its NUL; "" if it is not UTF-8).
    pub fn message_str(&self) -> &str {
        c_chars_str(&self.message)
    }
}

impl std::fmt::Debug for MptrackError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MptrackError")
            .field("code", &self.code)
            .field("line", &self.line)
            .field("row", &self.row)
            .field("field", &self.field_str())
            .field("message", &self.message_str())
            .finish()
    }
}

/// The bytes of `chars` up to the first NUL (all of them without one), as UTF-8.
fn c_chars_str(chars: &[c_char]) -> &str {
    let n = chars.iter().position(|&c| c == 0).unwrap_or(chars.len());
    // SAFETY: `c_char` and `u8` have the same size and alignment, and the first `n`
    // elements are initialised (they are part of the slice).
    let bytes = unsafe { std::slice::from_raw_parts(chars.as_ptr().cast::<u8>(), n) };
    std::str::from_utf8(bytes).unwrap_or("")
}

/// One row of a reference trajectory (world coordinates). Times strictly increase from
/// row to row; every value is finite.
// Units are written `[s]` as in C headers; rustdoc would take them for links.
#[allow(rustdoc::broken_intra_doc_links)]
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MptrackReferenceRow {
    /// Time [s].
    pub t: f64,
    /// Position `s` (the world x) of the rear axle [m].
    pub s: f64,
    /// Position `y` of the rear axle [m].
    pub y: f64,
    /// Heading `theta` [rad] (unwrapped by the library).
    pub theta: f64,
    /// Steering angle `delta` [rad]; 0 (the equilibrium) when the planner has none.
    pub delta: f64,
    /// Speed `v` [m/s].
    pub v: f64,
    /// Acceleration `alpha` [m/s^2]; 0 when the planner has none.
    pub alpha: f64,
}

/// What the controller did in one feedback step. States are `[s, y, theta, delta, v,
/// alpha]` [m, m, rad, rad, m/s, m/s^2] in world coordinates; inputs `[delta_in,
/// alpha_in]` [rad, m/s^2].
// Units are written `[s]` as in C headers; rustdoc would take them for links.
#[allow(rustdoc::broken_intra_doc_links)]
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MptrackStepOutput {
    /// What happened: an `MPTRACK_STEP_*` code.
    pub status: MptrackStepStatus,
    /// Whether the raw reference replaced the nominal in this step (with
    /// `MPTRACK_STEP_REFERENCE_FALLBACK`, `_REFERENCE_TOO_SHORT`, `_OPTIMIZER_ERROR`,
    /// `_DEADLINE_MISSED`, `_INJECTED_FAILURE`); false otherwise.
    pub fallback: bool,
    /// With `MPTRACK_STEP_REFERENCE_TOO_SHORT`: by how much the reference falls short of the
    /// horizon [s]; 0 otherwise.
    pub short_by: f64,
    /// With `MPTRACK_STEP_TIME_WENT_BACKWARDS`: the time of the previous step [s] (NaN
    /// before the first); 0 otherwise.
    pub previous_t: f64,
    /// The command to apply until the next step, saturated to the input limits.
    pub u_cmd: [f64; MPTRACK_NU],
    /// Its feedforward part.
    pub u_ff: [f64; MPTRACK_NU],
    /// Its feedback part, before saturation.
    pub u_fb: [f64; MPTRACK_NU],
    /// Whether the command was clipped to the input limits.
    pub saturated: bool,
    /// Whether the optimizer's initial state was reset to the measured state.
    pub reset: bool,
    /// The filtered state (or the given estimate).
    pub x_est: [f64; MPTRACK_NX],
    /// The nominal state at this step.
    pub x_nom: [f64; MPTRACK_NX],
    /// Whether a QP was solved in this step (`solve_*` are meaningful only then).
    pub has_solve: bool,
    /// The QP's outcome: an `MPTRACK_SOLVE_*` code.
    pub solve_status: MptrackSolveStatus,
    /// The QP solver's iterations.
    pub solve_iterations: usize,
    /// The trajectory optimization's wall time (build + solve) [us].
    pub solve_time_us: f64,
    /// Whether the TVLQR backward pass ran in this step.
    pub has_lqr: bool,
    /// Its wall time [us]; 0 when it did not run.
    pub lqr_time_us: f64,
}

/// A controller: the opaque handle of [`mptrack_controller_new`], freed by
/// [`mptrack_controller_free`].
pub struct MptrackController {
    inner: FeedbackFeedforward,
    /// Set when a call panicked: the controller's state may be half updated.
    poisoned: bool,
}

/// The step status names, indexed by `MPTRACK_STEP_*` code: `StepStatus::as_str` with a NUL.
const STEP_STATUS_NAMES: [&CStr; 11] = [
    c"tracking",
    c"solved",
    c"kept_nominal",
    c"reference_fallback",
    c"reference_too_short",
    c"optimizer_error",
    c"deadline_missed",
    c"injected_failure",
    c"reference_loaded",
    c"measurement_rejected",
    c"time_went_backwards",
];

/// The solve status names, indexed by `MPTRACK_SOLVE_*` code: `SolveStatus::as_str`.
const SOLVE_STATUS_NAMES: [&CStr; 4] = [
    c"solved",
    c"max_iterations",
    c"infeasible",
    c"numerical_error",
];

/// The names of the `MPTRACK_*` call statuses, indexed by code.
const STATUS_NAMES: [&CStr; 6] = [
    c"ok",
    c"null",
    c"settings",
    c"reference",
    c"panic",
    c"poisoned",
];

/// The `MPTRACK_STEP_*` code of a step status.
fn step_status_code(s: &StepStatus) -> MptrackStepStatus {
    match s {
        StepStatus::Tracking => MPTRACK_STEP_TRACKING,
        StepStatus::Solved => MPTRACK_STEP_SOLVED,
        StepStatus::KeptNominal { .. } => MPTRACK_STEP_KEPT_NOMINAL,
        StepStatus::ReferenceFallback { .. } => MPTRACK_STEP_REFERENCE_FALLBACK,
        StepStatus::ReferenceTooShort { .. } => MPTRACK_STEP_REFERENCE_TOO_SHORT,
        StepStatus::OptimizerError { .. } => MPTRACK_STEP_OPTIMIZER_ERROR,
        StepStatus::DeadlineMissed { .. } => MPTRACK_STEP_DEADLINE_MISSED,
        StepStatus::InjectedFailure { .. } => MPTRACK_STEP_INJECTED_FAILURE,
        StepStatus::ReferenceLoaded => MPTRACK_STEP_REFERENCE_LOADED,
        StepStatus::MeasurementRejected => MPTRACK_STEP_MEASUREMENT_REJECTED,
        StepStatus::TimeWentBackwards { .. } => MPTRACK_STEP_TIME_WENT_BACKWARDS,
        // A status newer than this API (`StepStatus` is non-exhaustive; the test
        // `status_names_match_the_rust_names_for_every_variant` fails until it has its own
        // code): the nearest code that is already there.
        s if s.is_optimizer_failure() => MPTRACK_STEP_OPTIMIZER_ERROR,
        _ => MPTRACK_STEP_TRACKING,
    }
}

/// The `MPTRACK_SOLVE_*` code of a solve status.
fn solve_status_code(s: SolveStatus) -> MptrackSolveStatus {
    match s {
        SolveStatus::Solved => MPTRACK_SOLVE_SOLVED,
        SolveStatus::MaxIterations => MPTRACK_SOLVE_MAX_ITERATIONS,
        SolveStatus::Infeasible => MPTRACK_SOLVE_INFEASIBLE,
        SolveStatus::NumericalError => MPTRACK_SOLVE_NUMERICAL_ERROR,
        // A status newer than this API (`SolveStatus` is non-exhaustive): a failed solve
        // without a code of its own.
        _ => MPTRACK_SOLVE_NUMERICAL_ERROR,
    }
}

/// The C view of a step's output. Allocates nothing.
fn step_output(o: &StepOutput) -> MptrackStepOutput {
    let (fallback, short_by, previous_t) = match o.status {
        StepStatus::ReferenceFallback { .. } => (true, 0.0, 0.0),
        StepStatus::ReferenceTooShort { short_by, fallback } => (fallback, short_by, 0.0),
        StepStatus::OptimizerError { fallback }
        | StepStatus::DeadlineMissed { fallback, .. }
        | StepStatus::InjectedFailure { fallback } => (fallback, 0.0, 0.0),
        StepStatus::TimeWentBackwards { previous } => (false, 0.0, previous),
        _ => (false, 0.0, 0.0),
    };
    let input = |u: &Input| [u[0], u[1]];
    let state = |x: &State| {
        let mut a = [0.0; NX];
        a.copy_from_slice(x.as_slice());
        a
    };
    MptrackStepOutput {
        status: step_status_code(&o.status),
        fallback,
        short_by,
        previous_t,
        u_cmd: input(&o.u_cmd),
        u_ff: input(&o.u_ff),
        u_fb: input(&o.u_fb),
        saturated: o.saturated,
        reset: o.reset,
        x_est: state(&o.x_est),
        x_nom: state(&o.x_nom),
        has_solve: o.solve.is_some(),
        solve_status: o
            .solve
            .map_or(MPTRACK_SOLVE_SOLVED, |i| solve_status_code(i.status)),
        solve_iterations: o.solve.map_or(0, |i| i.iterations),
        solve_time_us: o.solve.map_or(0.0, |i| i.solve_time.as_secs_f64() * 1e6),
        has_lqr: o.lqr_time.is_some(),
        lqr_time_us: o.lqr_time.map_or(0.0, |d| d.as_secs_f64() * 1e6),
    }
}

/// Runs `f` under `catch_unwind`: its failure, or a panic, is written to `err` and
/// returned as a code. `on_panic` runs after a panic (to poison a controller).
fn guard(
    err: *mut MptrackError,
    on_panic: impl FnOnce(),
    f: impl FnOnce() -> Result<(), Failure>,
) -> MptrackStatus {
    let failure = match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => return MPTRACK_OK,
        Ok(Err(failure)) => failure,
        Err(payload) => {
            on_panic();
            Failure::panic(payload.as_ref())
        }
    };
    // SAFETY: `err` is NULL or points to a caller-owned `MptrackError` (the documented
    // contract of every function); `write_error` checks NULL and alignment.
    unsafe { write_error(err, &failure) };
    failure.code
}

/// A slice of `n` values at `p`; `p` may be NULL only when `n == 0`. `max` bounds `n`
/// before the slice is formed (so that `n * size_of::<T>()` cannot overflow).
///
/// # Safety
/// A non-NULL `p` points to `n` initialised values of `T` that live for `'a` and are not
/// written meanwhile.
unsafe fn slice_arg<'a, T>(
    p: *const T,
    n: usize,
    max: usize,
    name: &'static str,
    code: MptrackStatus,
) -> Result<&'a [T], Failure> {
    if n > max {
        return Err(Failure::new(
            code,
            name,
            format!("{name}: at most {max} entries, got {n}"),
        ));
    }
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() || !p.is_aligned() {
        return Err(Failure::null(name));
    }
    // SAFETY: `p` is non-NULL and aligned, and (the caller's contract) points to `n`
    // initialised `T`s; `n <= max` keeps the byte length within `isize::MAX` for every
    // `max` passed in this crate.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// A mutable reference to the controller at `ctl`, or the failure of a NULL, misaligned or
/// poisoned handle.
///
/// # Safety
/// A non-NULL `ctl` is a live handle of [`mptrack_controller_new`], used by no other thread.
unsafe fn controller_mut<'a>(
    ctl: *mut MptrackController,
) -> Result<&'a mut MptrackController, Failure> {
    // SAFETY: forwarded contract (checks NULL, alignment and poisoning).
    unsafe { controller_ref(ctl)? };
    // SAFETY: non-NULL and aligned (checked just above); the caller's contract makes it a
    // live handle that nobody else uses during the call.
    Ok(unsafe { &mut *ctl })
}

/// A shared reference to the controller at `ctl`, or the failure of a NULL, misaligned or
/// poisoned handle.
///
/// # Safety
/// A non-NULL `ctl` is a live handle of [`mptrack_controller_new`], not written by another
/// thread.
unsafe fn controller_ref<'a>(
    ctl: *const MptrackController,
) -> Result<&'a MptrackController, Failure> {
    if ctl.is_null() || !ctl.is_aligned() {
        return Err(Failure::null("ctl"));
    }
    // SAFETY: non-NULL and aligned; the caller's contract makes it a live handle.
    let c = unsafe { &*ctl };
    if c.poisoned {
        return Err(Failure::poisoned());
    }
    Ok(c)
}

/// A state of 6 values at `p` (NULL or misaligned is a failure naming `name`).
///
/// # Safety
/// A non-NULL `p` points to 6 initialised doubles.
unsafe fn state_arg(p: *const f64, name: &'static str) -> Result<State, Failure> {
    if p.is_null() || !p.is_aligned() {
        return Err(Failure::null(name));
    }
    // SAFETY: non-NULL and aligned; the caller's contract gives 6 initialised doubles.
    let v = unsafe { std::slice::from_raw_parts(p, NX) };
    Ok(State::from_column_slice(v))
}

/// The reference of `n` rows at `rows`.
///
/// # Safety
/// As [`slice_arg`].
unsafe fn reference_arg(rows: *const MptrackReferenceRow, n: usize) -> Result<Reference, Failure> {
    // SAFETY: forwarded contract.
    let rows = unsafe { slice_arg(rows, n, MAX_ROWS, "rows", MPTRACK_ERR_REFERENCE)? };
    let t = rows.iter().map(|r| r.t).collect();
    let x = rows
        .iter()
        .map(|r| State::new(r.s, r.y, r.theta, r.delta, r.v, r.alpha))
        .collect();
    Reference::new(t, x).map_err(Failure::from)
}

/// The version of the library, e.g. `"0.1.0"` (static, NUL-terminated; never NULL).
#[unsafe(no_mangle)]
pub extern "C" fn mptrack_version() -> *const c_char {
    const VERSION: &CStr =
        match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
            Ok(v) => v,
            Err(_) => c"unknown",
        };
    VERSION.as_ptr()
}

/// The name of a call status: `"ok"`, `"null"`, `"settings"`, `"reference"`, `"panic"`,
/// `"poisoned"`, or `"unknown"` for any other value (static, NUL-terminated; never NULL).
#[unsafe(no_mangle)]
pub extern "C" fn mptrack_status_name(code: MptrackStatus) -> *const c_char {
    name_of(&STATUS_NAMES, code)
}

/// The name of a step status, the same as `StepStatus::as_str` and the Python binding's
/// `StepOutput.status`: `"tracking"`, `"solved"`, `"kept_nominal"`,
/// `"reference_fallback"`, `"reference_too_short"`, `"optimizer_error"`,
/// `"deadline_missed"`, `"injected_failure"`, `"reference_loaded"`,
/// `"measurement_rejected"`, `"time_went_backwards"`; `"unknown"` for any other value
/// (static, NUL-terminated; never NULL).
#[unsafe(no_mangle)]
pub extern "C" fn mptrack_step_status_name(code: MptrackStepStatus) -> *const c_char {
    name_of(&STEP_STATUS_NAMES, code)
}

/// The name of a QP solve status, the same as `SolveStatus::as_str`: `"solved"`,
/// `"max_iterations"`, `"infeasible"`, `"numerical_error"`; `"unknown"` for any other value
/// (static, NUL-terminated; never NULL).
#[unsafe(no_mangle)]
pub extern "C" fn mptrack_solve_status_name(code: MptrackSolveStatus) -> *const c_char {
    name_of(&SOLVE_STATUS_NAMES, code)
}

/// `names[code]`, or `"unknown"`. It cannot panic (no indexing); `catch_unwind` keeps the
/// rule of every exported function all the same.
fn name_of(names: &[&'static CStr], code: i32) -> *const c_char {
    catch_unwind(|| {
        usize::try_from(code)
            .ok()
            .and_then(|i| names.get(i))
            .map_or(c"unknown".as_ptr(), |n| n.as_ptr())
    })
    .unwrap_or(c"unknown".as_ptr())
}

/// Creates a controller from the controller's TOML text and a first reference.
///
/// * `toml`, `toml_len`: the configuration, `toml_len` bytes of UTF-8 (no NUL needed;
///   `toml` may be NULL when `toml_len` is 0: the paper's defaults). The `[vehicle]`,
///   `[optimizer]`, `[feedback]`, `[controller]` and `[filter]` sections are read; the
///   other sections of a scenario file are accepted and ignored, any other section is an
///   error. `controller.scheme` must be `"full"`, `"feedforward"` or `"feedback"`.
/// * `rows`, `n_rows`: the reference (world coordinates), at least 2 rows. It must cover
///   the time the controller runs plus one horizon, or the steps report
///   `MPTRACK_STEP_REFERENCE_TOO_SHORT`.
/// * `previous_inputs`, `n_previous`: `u(t-1), u(t-2), ...` as `n_previous` pairs
///   `[delta_in, alpha_in]` [rad, m/s^2] (`2 n_previous` doubles); NULL when `n_previous`
///   is 0 (zeros).
/// * `out`: receives the new controller (NULL on failure). Free it with
///   [`mptrack_controller_free`].
///
/// Errors: `MPTRACK_ERR_SETTINGS`, `MPTRACK_ERR_REFERENCE`, `MPTRACK_ERR_NULL`,
/// `MPTRACK_ERR_PANIC`.
///
/// # Safety
/// Each non-NULL pointer points to the number of initialised values its length says;
/// `out` points to writable storage for a pointer; `err` is NULL or points to a writable
/// [`MptrackError`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mptrack_controller_new(
    toml: *const c_char,
    toml_len: usize,
    rows: *const MptrackReferenceRow,
    n_rows: usize,
    previous_inputs: *const f64,
    n_previous: usize,
    out: *mut *mut MptrackController,
    err: *mut MptrackError,
) -> MptrackStatus {
    guard(
        err,
        || {},
        || {
            if out.is_null() || !out.is_aligned() {
                return Err(Failure::null("out"));
            }
            // SAFETY: `out` is non-NULL and aligned, and writable (the caller's contract).
            unsafe { out.write(std::ptr::null_mut()) };
            // SAFETY: `toml` points to `toml_len` initialised bytes (the caller's contract).
            let text = unsafe {
                slice_arg(
                    toml.cast::<u8>(),
                    toml_len,
                    isize::MAX as usize,
                    "toml",
                    MPTRACK_ERR_SETTINGS,
                )?
            };
            // SAFETY: `rows` points to `n_rows` initialised rows (the caller's contract).
            let reference = unsafe { reference_arg(rows, n_rows)? };
            // SAFETY: `previous_inputs` points to `2 n_previous` initialised doubles (the
            // caller's contract).
            let previous = unsafe {
                slice_arg(
                    previous_inputs,
                    n_previous.saturating_mul(NU),
                    MAX_ROWS,
                    "previous_inputs",
                    MPTRACK_ERR_SETTINGS,
                )?
            };
            let config = config::from_toml_bytes(text)?;
            if !matches!(
                config.controller.scheme,
                Scheme::Full | Scheme::Feedforward | Scheme::Feedback
            ) {
                return Err(Failure::settings(
                    "controller.scheme",
                    config::line_of(text, "controller.scheme"),
                    format!(
                        "controller.scheme: \"{}\": the C API runs \"full\", \"feedforward\" or \
                     \"feedback\" (the baselines run in the simulator)",
                        config.controller.scheme.as_str()
                    ),
                ));
            }
            let previous: Vec<Input> = previous.chunks(NU).map(Input::from_column_slice).collect();
            let inner = FeedbackFeedforward::new(&config, reference, &previous)
                .map_err(|e| Failure::from(e).with_line_from(text))?;
            let handle = Box::new(MptrackController {
                inner,
                poisoned: false,
            });
            // SAFETY: as above.
            unsafe { out.write(Box::into_raw(handle)) };
            Ok(())
        },
    )
}

/// Replaces the reference (world coordinates), e.g. when the planner publishes. It takes
/// effect at the next optimizer instant. On failure the controller is unchanged.
///
/// Errors: `MPTRACK_ERR_REFERENCE`, `MPTRACK_ERR_NULL`, `MPTRACK_ERR_PANIC`,
/// `MPTRACK_ERR_POISONED`.
///
/// # Memory
/// Allocates (the new reference and its path).
///
/// # Safety
/// `ctl` is NULL or a live controller not used by another thread during the call; `rows`
/// points to `n_rows` initialised rows; `err` is NULL or points to a writable
/// [`MptrackError`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mptrack_controller_set_reference(
    ctl: *mut MptrackController,
    rows: *const MptrackReferenceRow,
    n_rows: usize,
    err: *mut MptrackError,
) -> MptrackStatus {
    let mut panicked = false;
    let code = guard(
        err,
        || panicked = true,
        || {
            // SAFETY: `ctl` is NULL or a live handle not used elsewhere (the caller's contract).
            let c = unsafe { controller_mut(ctl)? };
            // SAFETY: `rows` points to `n_rows` initialised rows (the caller's contract).
            let reference = unsafe { reference_arg(rows, n_rows)? };
            c.inner.set_reference(reference).map_err(Failure::from)
        },
    );
    poison_if(ctl, panicked);
    code
}

/// One feedback step at time `t` [s] with the measured state `state` (6 doubles
/// `[s, y, theta, delta, v, alpha]`, world coordinates), filtered by the built-in
/// `[filter]`; writes what happened to `out`. Call it every `dt` (see
/// [`mptrack_controller_dt`]), and apply `out->u_cmd` until the next call.
///
/// A non-finite measurement, or a `t` that goes backwards, is not an error: the step
/// returns `MPTRACK_OK` with status `MPTRACK_STEP_MEASUREMENT_REJECTED` or
/// `MPTRACK_STEP_TIME_WENT_BACKWARDS` and the previous command held. The command is always
/// finite.
///
/// Errors: `MPTRACK_ERR_NULL`, `MPTRACK_ERR_PANIC`, `MPTRACK_ERR_POISONED`.
///
/// # Memory
/// Allocates nothing.
///
/// # Safety
/// `ctl` is NULL or a live controller not used by another thread during the call; `state`
/// is NULL or points to 6 initialised doubles; `out` is NULL or points to a writable
/// [`MptrackStepOutput`]; `err` is NULL or points to a writable [`MptrackError`].
// Units are written `[s]` as in C headers; rustdoc would take them for links.
#[allow(rustdoc::broken_intra_doc_links)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mptrack_controller_step(
    ctl: *mut MptrackController,
    t: f64,
    state: *const f64,
    out: *mut MptrackStepOutput,
    err: *mut MptrackError,
) -> MptrackStatus {
    // SAFETY: the caller's contract, forwarded.
    unsafe { step_impl(ctl, t, state, "state", out, err, false) }
}

/// Like [`mptrack_controller_step`], with the caller's own state estimate `x_est` (6
/// doubles, world coordinates) instead of the built-in filter: the estimator seam.
///
/// # Safety
/// As [`mptrack_controller_step`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mptrack_controller_step_with_estimate(
    ctl: *mut MptrackController,
    t: f64,
    x_est: *const f64,
    out: *mut MptrackStepOutput,
    err: *mut MptrackError,
) -> MptrackStatus {
    // SAFETY: the caller's contract, forwarded.
    unsafe { step_impl(ctl, t, x_est, "x_est", out, err, true) }
}

/// The two step functions.
///
/// # Safety
/// As [`mptrack_controller_step`].
unsafe fn step_impl(
    ctl: *mut MptrackController,
    t: f64,
    x: *const f64,
    name: &'static str,
    out: *mut MptrackStepOutput,
    err: *mut MptrackError,
    with_estimate: bool,
) -> MptrackStatus {
    let mut panicked = false;
    let code = guard(
        err,
        || panicked = true,
        || {
            if out.is_null() || !out.is_aligned() {
                return Err(Failure::null("out"));
            }
            // SAFETY: `ctl` is NULL or a live handle not used elsewhere (the caller's contract).
            let c = unsafe { controller_mut(ctl)? };
            // SAFETY: `x` is NULL or points to 6 initialised doubles (the caller's contract).
            let x = unsafe { state_arg(x, name)? };
            let o = if with_estimate {
                c.inner.step_with_estimate(t, &x)
            } else {
                c.inner.step(t, &x)
            };
            // SAFETY: `out` is non-NULL, aligned and writable (the caller's contract); `write`
            // does not read the old value.
            unsafe { out.write(step_output(&o)) };
            Ok(())
        },
    );
    poison_if(ctl, panicked);
    code
}

/// The feedback interval `feedback.dt` [s] (call the step this often) and the optimizer
/// interval `optimizer.dt` [s] (the optimizer runs this often). Either output pointer
/// may be NULL (that value is not wanted).
///
/// Errors: `MPTRACK_ERR_NULL` (`ctl` NULL, or an output misaligned), `MPTRACK_ERR_POISONED`.
///
/// # Safety
/// `ctl` is NULL or a live controller; `dt` and `optimizer_dt` are NULL or writable; `err`
/// is NULL or points to a writable [`MptrackError`].
// Units are written `[s]` as in C headers; rustdoc would take them for links.
#[allow(rustdoc::broken_intra_doc_links)]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mptrack_controller_dt(
    ctl: *const MptrackController,
    dt: *mut f64,
    optimizer_dt: *mut f64,
    err: *mut MptrackError,
) -> MptrackStatus {
    guard(
        err,
        || {},
        || {
            // SAFETY: the caller's contract on `ctl`; only read here.
            let c = unsafe { controller_ref(ctl)? };
            for (p, v, name) in [
                (dt, c.inner.dt(), "dt"),
                (
                    optimizer_dt,
                    c.inner.optimizer().settings().dt,
                    "optimizer_dt",
                ),
            ] {
                if !p.is_aligned() {
                    return Err(Failure::null(name));
                }
                if !p.is_null() {
                    // SAFETY: non-NULL, aligned and writable (the caller's contract).
                    unsafe { p.write(v) };
                }
            }
            Ok(())
        },
    )
}

/// The error of the last trajectory optimization that returned one (with
/// `MPTRACK_STEP_REFERENCE_TOO_SHORT` or `MPTRACK_STEP_OPTIMIZER_ERROR`), as a message in
/// `err` (its code `MPTRACK_ERR_SETTINGS` or `MPTRACK_ERR_REFERENCE`). Sets `*has_error` to
/// whether there is one; `err` is written only when there is.
///
/// Errors: `MPTRACK_ERR_NULL`, `MPTRACK_ERR_POISONED` (written to `err` as usual).
///
/// # Safety
/// `ctl` is NULL or a live controller; `has_error` is NULL or writable; `err` is NULL or
/// points to a writable [`MptrackError`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mptrack_controller_last_error(
    ctl: *const MptrackController,
    has_error: *mut bool,
    err: *mut MptrackError,
) -> MptrackStatus {
    guard(
        err,
        || {},
        || {
            if has_error.is_null() || !has_error.is_aligned() {
                return Err(Failure::null("has_error"));
            }
            // SAFETY: the caller's contract on `ctl`; only read here.
            let c = unsafe { controller_ref(ctl)? };
            let last = c.inner.last_error();
            // SAFETY: non-NULL, aligned and writable (the caller's contract).
            unsafe { has_error.write(last.is_some()) };
            if let Some(e) = last {
                // SAFETY: the caller's contract on `err`.
                unsafe { write_error(err, &Failure::from(e.clone())) };
            }
            Ok(())
        },
    )
}

/// Frees a controller. NULL is a no-op. The handle must not be used afterwards (freeing it
/// twice is undefined behaviour).
///
/// # Safety
/// `ctl` is NULL or a live handle of [`mptrack_controller_new`], not used by another
/// thread.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mptrack_controller_free(ctl: *mut MptrackController) {
    if ctl.is_null() {
        return;
    }
    // SAFETY: a live handle comes from `Box::into_raw` in `mptrack_controller_new` and,
    // by the contract, is freed once.
    let handle = unsafe { Box::from_raw(ctl) };
    // A panic in a destructor must not unwind into C; the memory is then leaked.
    let _ = catch_unwind(AssertUnwindSafe(move || drop(handle)));
}

/// Marks the controller at `ctl` poisoned after a panic.
fn poison_if(ctl: *mut MptrackController, panicked: bool) {
    if panicked && !ctl.is_null() && ctl.is_aligned() {
        // SAFETY: the panicking call had checked `ctl` the same way and holds no
        // reference to it any more (the closure has returned); the caller's contract
        // makes it a live handle.
        unsafe { (*ctl).poisoned = true };
    }
}

#[cfg(test)]
mod tests;
