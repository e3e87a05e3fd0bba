//! Unit tests of the binding, calling the C functions as C does (raw pointers).

use std::ffi::CStr;
use std::ptr;

use mptrack::control::{Controller as _, ControllerConfig, FeedbackFeedforward};
use mptrack::model::idx;
use mptrack::qp::SolveStatus;

use super::*;

/// Speed of the test references \[m/s\].
const V: f64 = 10.0;

/// A straight reference at `V` along `s`, `duration` seconds long, sampled every 0.1 s.
fn straight(duration: f64) -> Vec<MptrackReferenceRow> {
    let n = (duration / 0.1).round() as usize;
    (0..=n)
        .map(|k| {
            let t = 0.1 * k as f64;
            MptrackReferenceRow {
                t,
                s: V * t,
                v: V,
                ..Default::default()
            }
        })
        .collect()
}

fn empty_error() -> MptrackError {
    MptrackError {
        code: -1,
        line: 0,
        row: 0,
        field: [0; MPTRACK_ERROR_FIELD_CAPACITY],
        message: [0; MPTRACK_ERROR_MESSAGE_CAPACITY],
    }
}

fn field(e: &MptrackError) -> String {
    e.field_str().to_string()
}

fn message(e: &MptrackError) -> String {
    e.message_str().to_string()
}

fn name(p: *const c_char) -> &'static str {
    // SAFETY: the name functions return static NUL-terminated strings.
    unsafe { CStr::from_ptr(p) }.to_str().unwrap()
}

/// `mptrack_controller_new` on `toml` and `rows`: the handle, or the error as C sees it.
#[allow(clippy::result_large_err)]
fn new(toml: &str, rows: &[MptrackReferenceRow]) -> Result<*mut MptrackController, MptrackError> {
    let mut ctl = ptr::null_mut();
    let mut err = empty_error();
    // SAFETY: every pointer is valid for its length; `ctl` and `err` are writable.
    let code = unsafe {
        mptrack_controller_new(
            toml.as_ptr().cast(),
            toml.len(),
            rows.as_ptr(),
            rows.len(),
            ptr::null(),
            0,
            &mut ctl,
            &mut err,
        )
    };
    if code == MPTRACK_OK {
        assert!(!ctl.is_null());
        Ok(ctl)
    } else {
        assert!(ctl.is_null(), "no handle on failure");
        assert_eq!(err.code, code, "the error carries the returned code");
        Err(err)
    }
}

fn settings_error(toml: &str) -> MptrackError {
    let e = new(toml, &straight(10.0)).expect_err("bad settings accepted");
    assert_eq!(e.code, MPTRACK_ERR_SETTINGS, "{}", message(&e));
    e
}

fn step(ctl: *mut MptrackController, t: f64, x: &[f64; 6]) -> MptrackStepOutput {
    let mut out = std::mem::MaybeUninit::<MptrackStepOutput>::uninit();
    // SAFETY: `ctl` is live, `x` holds 6 doubles, `out` is writable; `err` may be NULL.
    let code =
        unsafe { mptrack_controller_step(ctl, t, x.as_ptr(), out.as_mut_ptr(), ptr::null_mut()) };
    assert_eq!(code, MPTRACK_OK);
    // SAFETY: a successful step wrote `out`.
    unsafe { out.assume_init() }
}

fn free(ctl: *mut MptrackController) {
    // SAFETY: `ctl` is a live handle, freed once.
    unsafe { mptrack_controller_free(ctl) };
}

#[test]
fn null_pointers_are_errors_that_name_the_argument() {
    let rows = straight(10.0);
    let mut err = empty_error();
    // SAFETY: `out` NULL is what is tested; the other pointers are valid.
    let code = unsafe {
        mptrack_controller_new(
            ptr::null(),
            0,
            rows.as_ptr(),
            rows.len(),
            ptr::null(),
            0,
            ptr::null_mut(),
            &mut err,
        )
    };
    assert_eq!((code, err.code), (MPTRACK_ERR_NULL, MPTRACK_ERR_NULL));
    assert_eq!(field(&err), "out");

    // NULL text with a length, NULL rows with a count, NULL previous inputs with a count.
    let mut ctl = ptr::null_mut();
    for (toml_len, rows_p, n_prev, expect) in [
        (5, rows.as_ptr(), 0, "toml"),
        (0, ptr::null(), 3, "rows"),
        (0, rows.as_ptr(), 1, "previous_inputs"),
    ] {
        let n_rows = if rows_p.is_null() { 3 } else { rows.len() };
        // SAFETY: the NULL pointers are what is tested; the others are valid.
        let code = unsafe {
            mptrack_controller_new(
                ptr::null(),
                toml_len,
                rows_p,
                n_rows,
                ptr::null(),
                n_prev,
                &mut ctl,
                &mut err,
            )
        };
        assert_eq!(code, MPTRACK_ERR_NULL, "{expect}");
        assert_eq!(field(&err), expect);
        assert!(ctl.is_null());
    }

    let ctl = new("", &rows).unwrap();
    let x = [0.0, 0.0, 0.0, 0.0, V, 0.0];
    let mut out = std::mem::MaybeUninit::<MptrackStepOutput>::uninit();
    // SAFETY: in each call one pointer is NULL (or misaligned) on purpose, the others valid.
    unsafe {
        let c =
            mptrack_controller_step(ptr::null_mut(), 0.0, x.as_ptr(), out.as_mut_ptr(), &mut err);
        assert_eq!((c, field(&err).as_str()), (MPTRACK_ERR_NULL, "ctl"));
        let c = mptrack_controller_step(ctl, 0.0, ptr::null(), out.as_mut_ptr(), &mut err);
        assert_eq!((c, field(&err).as_str()), (MPTRACK_ERR_NULL, "state"));
        let c = mptrack_controller_step(ctl, 0.0, x.as_ptr(), ptr::null_mut(), &mut err);
        assert_eq!((c, field(&err).as_str()), (MPTRACK_ERR_NULL, "out"));
        let c = mptrack_controller_step_with_estimate(
            ctl,
            0.0,
            ptr::null(),
            out.as_mut_ptr(),
            ptr::null_mut(),
        );
        assert_eq!(c, MPTRACK_ERR_NULL, "err may be NULL");
        let c =
            mptrack_controller_set_reference(ptr::null_mut(), rows.as_ptr(), rows.len(), &mut err);
        assert_eq!(c, MPTRACK_ERR_NULL);
        let c = mptrack_controller_set_reference(ctl, ptr::null(), 5, &mut err);
        assert_eq!((c, field(&err).as_str()), (MPTRACK_ERR_NULL, "rows"));
        let c = mptrack_controller_dt(ptr::null(), ptr::null_mut(), ptr::null_mut(), &mut err);
        assert_eq!(c, MPTRACK_ERR_NULL);
        let c = mptrack_controller_last_error(ctl, ptr::null_mut(), &mut err);
        assert_eq!((c, field(&err).as_str()), (MPTRACK_ERR_NULL, "has_error"));
        // A misaligned state pointer is refused, not read.
        let bytes = [0u8; 64];
        let c = mptrack_controller_step(
            ctl,
            0.0,
            bytes.as_ptr().add(1).cast(),
            out.as_mut_ptr(),
            &mut err,
        );
        assert_eq!(c, MPTRACK_ERR_NULL);
        mptrack_controller_free(ptr::null_mut());
    }
    free(ctl);
}

#[test]
fn bad_settings_name_the_field_and_its_line() {
    // A value out of its domain (validate()).
    let e = settings_error("[optimizer]\nhorizon = 30\n[feedback]\ndt = -1.0\n");
    assert_eq!(field(&e), "feedback.dt");
    assert_eq!(e.line, 4);
    assert!(message(&e).starts_with("feedback.dt: "), "{}", message(&e));
    // An unknown field.
    let e = settings_error("[optimizer]\nhorizn = 30\n");
    assert_eq!(field(&e), "optimizer.horizn", "{}", message(&e));
    assert_eq!(e.line, 2);
    // A value of the wrong type.
    let e = settings_error("[feedback]\ninput_weight = [1, 5]\ndt = \"fast\"\n");
    assert_eq!(field(&e), "feedback.dt", "{}", message(&e));
    assert_eq!(e.line, 3);
    // An entry of an array.
    let e = settings_error("[optimizer]\nstate_weight = [10, 10, -1, 0, 10, 0]\n");
    assert!(
        field(&e).starts_with("optimizer.state_weight"),
        "{}",
        field(&e)
    );
    assert_eq!(e.line, 2);
    // An unknown section (a typo would otherwise be ignored).
    let e = settings_error("[optimiser]\nhorizon = 30\n");
    assert_eq!(field(&e), "optimiser");
    assert_eq!(e.line, 1);
    // Not TOML at all.
    let e = settings_error("[optimizer\nhorizon = 30\n");
    assert_eq!(e.line, 1, "{}", message(&e));
    // Not UTF-8.
    let e = new("", &straight(10.0)).map(free);
    assert!(e.is_ok(), "empty text: the defaults");
    let bad = [b'a', 0xff, b'='];
    let mut ctl = ptr::null_mut();
    let mut err = empty_error();
    let rows = straight(10.0);
    // SAFETY: all pointers valid for their lengths.
    let code = unsafe {
        mptrack_controller_new(
            bad.as_ptr().cast(),
            3,
            rows.as_ptr(),
            rows.len(),
            ptr::null(),
            0,
            &mut ctl,
            &mut err,
        )
    };
    assert_eq!(code, MPTRACK_ERR_SETTINGS);
    assert!(message(&err).contains("UTF-8"), "{}", message(&err));
    // A check across sections in the controller's constructor.
    let e = settings_error("[optimizer]\ndt = 0.1\n[feedback]\ndt = 0.03\n");
    assert_eq!(field(&e), "feedback.dt");
    assert_eq!(e.line, 4);
    // A baseline scheme is the simulator's, not the controller's.
    let e = settings_error("[controller]\nscheme = \"stanley\"\n");
    assert_eq!((field(&e).as_str(), e.line), ("controller.scheme", 2));
}

#[test]
fn a_scenario_file_is_a_controller_configuration() {
    let text = include_str!("../../../scenarios/lane_change.toml");
    let ctl = new(text, &straight(30.0)).expect("scenario accepted");
    let (mut dt, mut dt_opt) = (0.0, 0.0);
    // SAFETY: `ctl` is live; the outputs are writable.
    let code = unsafe { mptrack_controller_dt(ctl, &mut dt, &mut dt_opt, ptr::null_mut()) };
    assert_eq!((code, dt, dt_opt), (MPTRACK_OK, 0.02, 0.1));
    free(ctl);
}

#[test]
fn bad_references_are_reference_errors_with_the_row() {
    let mut rows = straight(10.0);
    let e = new("", &rows[..1]).unwrap_err();
    assert_eq!(e.code, MPTRACK_ERR_REFERENCE);
    rows[3].t = rows[2].t;
    let e = new("", &rows).unwrap_err();
    assert_eq!(
        (e.code, e.row, field(&e).as_str()),
        (MPTRACK_ERR_REFERENCE, 4, "t")
    );
    let mut rows = straight(10.0);
    rows[5].theta = f64::NAN;
    let e = new("", &rows).unwrap_err();
    assert_eq!((e.row, field(&e).as_str()), (6, "theta"));
    assert!(message(&e).contains("row 6"), "{}", message(&e));

    // set_reference refuses the same and keeps the controller as it was.
    let ctl = new("", &straight(10.0)).unwrap();
    let mut err = empty_error();
    // SAFETY: `ctl` live, `rows` valid for its length.
    let code =
        unsafe { mptrack_controller_set_reference(ctl, rows.as_ptr(), rows.len(), &mut err) };
    assert_eq!((code, err.row), (MPTRACK_ERR_REFERENCE, 6));
    let good = straight(12.0);
    // SAFETY: as above.
    let code =
        unsafe { mptrack_controller_set_reference(ctl, good.as_ptr(), good.len(), &mut err) };
    assert_eq!(code, MPTRACK_OK);
    free(ctl);
}

#[test]
fn steps_equal_the_rust_controllers_bit_for_bit() {
    let rows = straight(10.0);
    let ctl = new("", &rows).unwrap();
    let reference = Reference::new(
        rows.iter().map(|r| r.t).collect(),
        rows.iter()
            .map(|r| State::new(r.s, r.y, r.theta, r.delta, r.v, r.alpha))
            .collect(),
    )
    .unwrap();
    let mut rust = FeedbackFeedforward::new(&ControllerConfig::default(), reference, &[]).unwrap();
    for k in 0..50 {
        let t = 0.02 * k as f64;
        // Slightly off the reference, so that the feedback acts.
        let x = [V * t, 0.1, 0.01, 0.0, V, 0.0];
        let c = step(ctl, t, &x);
        let r = rust.step(t, &State::from(x));
        assert_eq!(c.status, step_status_code(&r.status));
        assert_eq!(c.u_cmd, [r.u_cmd[0], r.u_cmd[1]], "step {k}");
        assert_eq!(c.x_nom[idx::Y], r.x_nom[idx::Y]);
        assert!(c.u_cmd.iter().all(|u| u.is_finite()));
        assert_eq!(c.has_solve, k % 5 == 0, "a solve every optimizer dt");
        if c.has_solve {
            assert_eq!(name(mptrack_solve_status_name(c.solve_status)), "solved");
            assert_eq!(name(mptrack_step_status_name(c.status)), "solved");
            assert!(c.solve_time_us > 0.0 && c.solve_iterations > 0 || c.solve_iterations == 0);
        } else {
            assert_eq!(c.status, MPTRACK_STEP_TRACKING);
        }
    }
    // A measurement that is not finite, and a time that goes backwards, are statuses.
    let held = step(ctl, 1.0, &[f64::NAN; 6]);
    assert_eq!(held.status, MPTRACK_STEP_MEASUREMENT_REJECTED);
    assert!(held.u_cmd.iter().all(|u| u.is_finite()));
    let back = step(ctl, 0.5, &[5.0, 0.0, 0.0, 0.0, V, 0.0]);
    assert_eq!(back.status, MPTRACK_STEP_TIME_WENT_BACKWARDS);
    assert_eq!(back.previous_t, 0.98);
    free(ctl);
}

#[test]
fn a_reference_too_short_says_by_how_much_and_why() {
    // 6 s of reference and the 5 s default horizon: at t = 1.2 s it lacks 0.2 s.
    let ctl = new("", &straight(6.0)).unwrap();
    let mut last = None;
    for k in 0..=60 {
        let t = 0.02 * k as f64;
        last = Some(step(ctl, t, &[V * t, 0.0, 0.0, 0.0, V, 0.0]));
    }
    let out = last.unwrap();
    assert_eq!(out.status, MPTRACK_STEP_REFERENCE_TOO_SHORT);
    assert!((out.short_by - 0.2).abs() < 1e-9, "{}", out.short_by);
    let mut has = false;
    let mut err = empty_error();
    // SAFETY: `ctl` live, outputs writable.
    let code = unsafe { mptrack_controller_last_error(ctl, &mut has, &mut err) };
    assert_eq!(
        (code, has, err.code),
        (MPTRACK_OK, true, MPTRACK_ERR_REFERENCE)
    );
    assert!(message(&err).contains("horizon needs"), "{}", message(&err));
    free(ctl);
}

#[test]
fn status_names_match_the_rust_names_for_every_variant() {
    let solve = SolveStatus::MaxIterations;
    let variants = [
        StepStatus::Tracking,
        StepStatus::Solved,
        StepStatus::KeptNominal { solve },
        StepStatus::ReferenceFallback { solve },
        StepStatus::ReferenceTooShort {
            short_by: 1.0,
            fallback: false,
        },
        StepStatus::OptimizerError { fallback: true },
        StepStatus::DeadlineMissed {
            solve_us: 1.0,
            fallback: false,
        },
        StepStatus::InjectedFailure { fallback: false },
        StepStatus::ReferenceLoaded,
        StepStatus::MeasurementRejected,
        StepStatus::TimeWentBackwards { previous: 0.0 },
    ];
    assert_eq!(variants.len(), STEP_STATUS_NAMES.len());
    // Every status of the controller (its `StepStatus::NAMES`, checked against every variant
    // in the controller crate) has its own code here, in the same order.
    let c_names: Vec<&str> = STEP_STATUS_NAMES
        .iter()
        .map(|n| n.to_str().expect("ASCII"))
        .collect();
    assert_eq!(c_names, StepStatus::NAMES);
    let mut codes: Vec<_> = variants.iter().map(step_status_code).collect();
    for (v, code) in variants.iter().zip(&codes) {
        assert_eq!(name(mptrack_step_status_name(*code)), v.as_str());
    }
    codes.dedup();
    assert_eq!(codes.len(), variants.len(), "distinct codes");
    for s in [
        SolveStatus::Solved,
        SolveStatus::MaxIterations,
        SolveStatus::Infeasible,
        SolveStatus::NumericalError,
    ] {
        assert_eq!(
            name(mptrack_solve_status_name(solve_status_code(s))),
            s.as_str()
        );
    }
    for bad in [-1, 11, i32::MAX, i32::MIN] {
        assert_eq!(name(mptrack_step_status_name(bad)), "unknown");
        assert_eq!(name(mptrack_solve_status_name(bad)), "unknown");
        assert_eq!(name(mptrack_status_name(bad)), "unknown");
    }
    assert_eq!(name(mptrack_status_name(MPTRACK_ERR_SETTINGS)), "settings");
    assert_eq!(name(mptrack_version()), env!("CARGO_PKG_VERSION"));
}

#[test]
fn a_panic_is_a_code_and_poisons_the_controller() {
    let mut err = empty_error();
    let mut poisoned = false;
    let code = guard(
        &mut err,
        || poisoned = true,
        || panic!("deliberate test panic"),
    );
    assert_eq!(
        (code, err.code, poisoned),
        (MPTRACK_ERR_PANIC, MPTRACK_ERR_PANIC, true)
    );
    assert!(
        message(&err).contains("deliberate test panic"),
        "{}",
        message(&err)
    );

    let ctl = new("", &straight(10.0)).unwrap();
    poison_if(ctl, true);
    let x = [0.0, 0.0, 0.0, 0.0, V, 0.0];
    let mut out = std::mem::MaybeUninit::<MptrackStepOutput>::uninit();
    // SAFETY: valid pointers.
    let code = unsafe { mptrack_controller_step(ctl, 0.0, x.as_ptr(), out.as_mut_ptr(), &mut err) };
    assert_eq!(
        (code, err.code),
        (MPTRACK_ERR_POISONED, MPTRACK_ERR_POISONED)
    );
    free(ctl);
}

#[test]
fn header_is_what_cbindgen_writes() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen generates the header");
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let generated = String::from_utf8(generated).unwrap();
    let path = dir.join("include/mptrack.h");
    if std::env::var_os("MPTRACK_BLESS_HEADER").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/mptrack.h is not what cbindgen writes from src/lib.rs: regenerate it with \
         MPTRACK_BLESS_HEADER=1 cargo test -p mptrack-c header_is_what_cbindgen_writes"
    );
}

#[test]
fn the_clarabel_solver_setting_is_accepted_and_solves() {
    let ctl = new("[optimizer]\nsolver = \"clarabel\"\n", &straight(10.0)).unwrap();
    let out = step(ctl, 0.0, &[0.0, 0.0, 0.0, 0.0, V, 0.0]);
    assert_eq!((out.status, out.has_solve), (MPTRACK_STEP_SOLVED, true));
    free(ctl);
}

#[test]
fn scenario_sections_are_the_simulators_list() {
    // The C library keeps its own copy so that it links no simulator; this is the one list.
    assert_eq!(
        crate::config::SCENARIO_SECTIONS,
        mptrack_sim::scenario::SCENARIO_SECTIONS
    );
}
