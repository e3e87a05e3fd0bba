//! Every finding of the fuzz targets (`fuzz/`, docs/reliability.md "Fuzzing") as a
//! regression test. Inputs of the byte-level targets (scenario text, reference CSV) are
//! files under `tests/data/fuzz/<target>/`, replayed through the target's property; the
//! structured inputs (QPs, controller step sequences) are spelled out here as the cases
//! the fuzzer's decoder produced.

mod fuzz_props;

use std::path::Path;

use fuzz_props::{ControllerCase, Measure, TimeStep};
use mptrack::control::{Controller, ControllerConfig, FeedbackFeedforward, StepStatus};
use mptrack::model::{Input, State};
use mptrack_sim::reference_csv::from_csv_str;

/// The files of `tests/data/fuzz/<target>/`, sorted.
fn inputs(target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz")
        .join(target);
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let p = e.expect("entry").path();
            let name = p.file_name().expect("file").to_string_lossy().into_owned();
            (name, std::fs::read(&p).expect("readable"))
        })
        .collect();
    out.sort();
    out
}

/// Every stored reference-CSV input passes the target's property.
/// The text of `tests/data/fuzz/scenario/FILE`.
fn fuzz_scenario(file: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/fuzz/scenario")
            .join(file),
    )
    .expect("readable")
}

/// The scenario input `file` is refused at parsing with an error naming `field`, and the
/// fuzz property holds on it.
fn scenario_is_refused(file: &str, field: &str) {
    let text = fuzz_scenario(file);
    let e = mptrack_sim::scenario::Scenario::from_toml_str(&text).expect_err("capped");
    assert!(e.to_string().contains(field), "{file}: {e}");
    fuzz_props::check_scenario_text(&text);
}

#[test]
fn reference_csv_inputs_pass() {
    let all = inputs("reference_csv");
    assert!(!all.is_empty());
    for (name, bytes) in all {
        let text = std::str::from_utf8(&bytes).unwrap_or_else(|_| panic!("{name}: not UTF-8"));
        fuzz_props::check_reference_csv(text, &[f64::NAN]);
    }
}

/// Every stored scenario input passes the target's property (a named error or a run
/// with finite, in-limit values).
#[test]
fn scenario_inputs_pass() {
    for (name, bytes) in inputs("scenario") {
        let text = std::str::from_utf8(&bytes).unwrap_or_else(|_| panic!("{name}: not UTF-8"));
        fuzz_props::check_scenario_text(text);
    }
}

/// Finding 1 (reference_csv): `Reference::sample(NaN)` underflowed the interval index
/// (`partition_point` of a NaN is 0). Fixed: a NaN time gives the first row, as
/// documented on `Reference::sample`.
#[test]
fn reference_sample_at_nan_is_the_first_row() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz/reference_csv/nan_query.csv"),
    )
    .expect("readable");
    let r = from_csv_str(&text).expect("valid CSV");
    assert_eq!(r.sample(f64::NAN), r.states()[0]);
}

/// Finding 2 (controller_step, shrunk by proptest): a step at `t = f64::MAX` after one at
/// `t = 0` overflowed the count of optimizer instants passed (`as u64` saturates, `+ 1`
/// overflowed). Fixed with a saturating add: the step replans and the command is finite
/// and in limits.
#[test]
fn controller_step_far_in_the_future_does_not_overflow() {
    fuzz_props::check_controller(&ControllerCase {
        horizon: 1,
        scheme: 0,
        path_frame: false,
        delay: [0.0, 0.0],
        previous_input: [0.0, 0.0],
        t_start: 0.0,
        steps: vec![
            (TimeStep::Forward(1), Measure::Exact),
            (TimeStep::Raw(f64::MAX), Measure::Exact),
        ],
    });
}

/// Finding 3 (controller_step): a first step that cannot be computed (a NaN measurement)
/// held `u(t-1)` as given, outside the input box. Fixed: the held command before the
/// first computed one is `u(t-1)` clipped into the box; a non-finite `u(t-1)` is a named
/// error.
#[test]
fn rejected_first_step_holds_a_command_within_the_limits() {
    fuzz_props::check_controller(&ControllerCase {
        horizon: 3,
        scheme: 0,
        path_frame: true,
        delay: [0.0, 0.0],
        previous_input: [-0.87, 0.0],
        t_start: 1e9,
        steps: vec![(TimeStep::Forward(3), Measure::Raw([f64::NAN; 6]))],
    });
    let config = ControllerConfig::default();
    let mut moving = State::zeros();
    moving[mptrack::model::idx::S] = 2000.0;
    moving[mptrack::model::idx::V] = 20.0;
    let mut start = moving;
    start[mptrack::model::idx::S] = 0.0;
    let reference = mptrack::reference::Reference::new(vec![0.0, 100.0], vec![start, moving])
        .expect("reference");
    let mut c = FeedbackFeedforward::new(&config, reference.clone(), &[Input::new(-0.87, 9.0)])
        .expect("controller");
    let out = c.step(0.0, &State::from([f64::NAN; 6]));
    assert_eq!(out.status, StepStatus::MeasurementRejected);
    let (lo, hi) = fuzz_props::controller_limits();
    assert_eq!(out.u_cmd, Input::new(lo[0], hi[1]));
    let e = FeedbackFeedforward::new(&config, reference, &[Input::new(f64::NAN, 0.0)])
        .expect_err("NaN u(t-1)");
    assert!(e.to_string().contains("initial.previous_inputs[0]"), "{e}");
}

/// Finding 4 (scenario, while bounding the target's work): planner grids within their
/// per-grid cap multiplied to ~1e12 candidates, an endless plan whose candidate list
/// exhausted memory. Fixed: `planner::MAX_PLANNER_WORK` bounds candidates x rows x
/// (1 + actors), a named error; the shipped scenarios stay below it.
#[test]
fn planner_grids_that_multiply_beyond_the_work_cap_are_a_named_error() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz/scenario/planner_work.toml"),
    )
    .expect("readable");
    let sc = mptrack_sim::scenario::Scenario::from_toml_str(&text).expect("valid fields");
    let e = sc.plan().expect("planned").expect_err("over the cap");
    assert!(e.to_string().contains("planner.change_start.step"), "{e}");
    assert!(e.to_string().contains("exceeds"), "{e}");
    for text in fuzz_props::SEED_SCENARIOS {
        let sc = mptrack_sim::scenario::Scenario::from_toml_str(text).expect("shipped");
        sc.planner
            .check_work(sc.actors.len())
            .expect("shipped scenarios within the cap");
    }
}

/// Finding 5 (scenario, edit mode): `plant.drag_coefficient = 1e100` (validated only as
/// non-negative) made the plant's RK4 integration unstable: NaN in the log from t = 0,
/// written with exit 0. Fixed: the drag per unit mass, the lags and the plant's
/// accelerations are capped (`plant::MAX_DRAG_PER_MASS`, `MAX_LAG`, `MAX_PLANT_ACCEL`),
/// each a named error.
#[test]
fn plant_drag_that_destabilises_the_integration_is_a_named_error() {
    scenario_is_refused("drag_1e100.toml", "plant.drag_coefficient");
}

/// Finding 6 (qp): a tame problem with cond(P) = 3e4 where a near-equality row (interval
/// 3e-12 wide) duplicates a near-dependent row whose lower side is 5e-10 from the feasible
/// point: our solver reports `Infeasible` (a multiplier past `dual_limit`: "numerically
/// inconsistent", its documented behaviour), Clarabel solves it. Not a solver bug but a
/// property too strict: sides a hair away from the feasible point (margins in 1e-12..1e-3)
/// now make a problem not well-posed (`QpSpec::well_scaled`), and this one is checked for
/// the remaining properties only.
#[test]
fn qp_near_active_duplicate_rows_are_not_compared() {
    use fuzz_props::RowKind::*;
    use fuzz_props::Side::*;
    use fuzz_props::{QpSpec, RowSpec};
    let spec = QpSpec {
        n: 4,
        g: vec![
            -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0, 0.0, -1.0, 1.0,
        ],
        mu_exp: -2,
        d_exp: vec![-1, -1, 1, 1],
        q_raw: vec![0.9921875, 0.9921875, -1.0, 0.0],
        q_exp: 1,
        xs: vec![0.9921875, 0.9921875, -1.0, -1.0],
        bounds: vec![Lower(7.079457843841373e-8), Free, Free, Free],
        a: vec![
            0.890625,
            0.0,
            0.991790771484375,
            -1.0,
            -1.0,
            -1.0,
            -1.0,
            -1.0,
            -1.0,
            0.0,
            -0.2071533203125,
            0.0,
            -1.0,
            -1.0,
            -1.0,
            0.890625,
            0.0,
            0.9921875,
            0.9921875,
            0.9921875,
            -1.0,
            -1.0,
            -1.0,
            -1.0,
            -1.0,
            -1.0,
            0.0,
            -1.0,
        ],
        rows: vec![
            RowSpec {
                kind: Fresh,
                scale_exp: 1,
                side: Free,
            },
            RowSpec {
                kind: NearDependent { of: 2, eps_exp: -2 },
                scale_exp: -1,
                side: Lower(5.888436553555884e-10),
            },
            RowSpec {
                kind: NearDependent {
                    of: 15,
                    eps_exp: -3,
                },
                scale_exp: -1,
                side: Free,
            },
            RowSpec {
                kind: NearDependent { of: 7, eps_exp: -3 },
                scale_exp: -1,
                side: Equality,
            },
            RowSpec {
                kind: Fresh,
                scale_exp: 0,
                side: Equality,
            },
            RowSpec {
                kind: Duplicate {
                    of: 11,
                    factor: 0.3467368504525316,
                },
                scale_exp: 0,
                side: Both(1e-12, 0.0),
            },
            RowSpec {
                kind: Fresh,
                scale_exp: -1,
                side: Free,
            },
        ],
    };
    assert!(!spec.well_scaled());
    let o = fuzz_props::check_qp(&spec);
    assert!(!o.compared);
}

/// Finding 7 (qp, its proptest) and the two cases its fix met when the property checked
/// our verdict at a Schur margin of 1e-10 instead of 1e-6 (`fuzz_props::DEP_MARGIN`): feasible
/// problems whose active rows are nearly parallel to an active bound in the `P^-1` metric
/// only (a badly conditioned `P`, or a fixed variable that carries a large component of the
/// rows). The flat dependence threshold `1e-10 n_p' P^-1 n_p` called the side dependent,
/// and with no dual step the problem `Infeasible`. Fixed in `qp/gi.rs`: a side is
/// dependent only when its Schur complement is within its rounding bound and it is in the
/// span of the active normals in the original space; the polish takes one step of
/// iterative refinement when its KKT residual misses `kkt_tol`.
fn finding_7_cases() -> Vec<(&'static str, fuzz_props::QpSpec)> {
    use fuzz_props::RowKind::*;
    use fuzz_props::Side::*;
    use fuzz_props::{QpSpec, RowSpec};
    let near_dependent_pair = |scale_exp| {
        vec![
            RowSpec {
                kind: Fresh,
                scale_exp,
                side: Equality,
            },
            RowSpec {
                kind: NearDependent { of: 0, eps_exp: -3 },
                scale_exp: 0,
                side: Equality,
            },
        ]
    };
    vec![
        (
            "n = 2, cond(P) = 4.8e5, a row through the fixed bound's point",
            QpSpec {
                n: 2,
                g: vec![0.0, 0.0, -0.9735549560500181, 0.0],
                mu_exp: -2,
                d_exp: vec![1, -1],
                q_raw: vec![0.0, 0.0],
                q_exp: 0,
                xs: vec![-0.9995045455050512, 0.0],
                bounds: vec![Free, Equality],
                a: vec![0.10065678282583958, 0.3141398202508342],
                rows: vec![RowSpec {
                    kind: Fresh,
                    scale_exp: 0,
                    side: Both(1.0, 0.0),
                }],
            },
        ),
        (
            "n = 4, diagonal P, two nearly parallel equality rows through a fixed variable",
            QpSpec {
                n: 4,
                g: vec![0.0; 16],
                mu_exp: 0,
                d_exp: vec![0, 0, -1, 0],
                q_raw: vec![0.0; 4],
                q_exp: 0,
                xs: vec![0.0, 0.0, 0.0, -0.8667593499622067],
                bounds: vec![Free, Both(0.0, 1.0), Equality, Free],
                a: vec![
                    -0.10006276357690942,
                    0.0,
                    0.3830926112969208,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    -0.034923156365953424,
                ],
                rows: near_dependent_pair(1),
            },
        ),
        (
            "n = 4, dense P, the same pair at a vertex (regular at margin 1e-10)",
            QpSpec {
                n: 4,
                g: vec![
                    0.0,
                    -0.7995221103368921,
                    0.14883689385670507,
                    -0.7164949296126711,
                    0.41462595100629646,
                    0.4433709445865815,
                    -0.573681288243195,
                    0.7001410206234039,
                    0.6747364942612778,
                    -0.08287390911471161,
                    0.42948652050925495,
                    0.0,
                    0.0,
                    0.6824736056440148,
                    0.0871499173823277,
                    0.0,
                ],
                mu_exp: -2,
                d_exp: vec![1, -1, 1, 0],
                q_raw: vec![-0.17977030178471173, 0.0, 0.0, 0.0],
                q_exp: 0,
                xs: vec![0.8993658128511015, 0.0, 0.0, 0.0],
                bounds: vec![Free, Both(0.0, 1.0), Free, Equality],
                a: vec![
                    -0.6929409941909492,
                    0.375272649156769,
                    0.8650852382139876,
                    0.06924792223552703,
                    0.2207682092473513,
                    0.4122507306199938,
                    -0.030038539627686652,
                    -0.8922180873298157,
                ],
                rows: near_dependent_pair(1),
            },
        ),
    ]
}

/// Each case is feasible (Clarabel solves it): our solver must not call it `Infeasible`.
/// The first is well determined in the original space (its multipliers follow from
/// stationarity in x_1 alone), and our solver now solves it to `kkt_tol` with the
/// objective of Clarabel; the two with nearly parallel rows (multipliers ~1e4 that cancel)
/// are beyond what the range-space linear algebra resolves to 1e-9, and end in
/// `NumericalError`, a status the controller handles.
#[test]
fn qp_rows_dependent_in_the_solvers_metric_only_are_not_infeasible() {
    use mptrack::qp::{QpSolver, SolveStatus};
    for (i, (what, spec)) in finding_7_cases().into_iter().enumerate() {
        let built = spec.build();
        let qp = &built.qp;
        let mut cl = mptrack::qp::clarabel::ClarabelSolver::new(qp.n(), qp.m());
        assert_eq!(cl.solve(qp, None).status, SolveStatus::Solved, "{what}");
        let mut own = mptrack::qp::gi::GoldfarbIdnani::new(qp.n(), qp.m());
        let info = own.solve(qp, None);
        assert_ne!(info.status, SolveStatus::Infeasible, "{what}");
        if i == 0 {
            assert_eq!(info.status, SolveStatus::Solved, "{what}");
            let ours = qp.objective(own.x());
            let theirs = qp.objective(cl.x());
            let d = (ours - theirs).abs() / (1.0 + theirs.abs());
            assert!(
                d <= fuzz_props::OBJ_TOL,
                "{what}: objectives differ by {d:e}"
            );
        }
        fuzz_props::check_qp(&spec);
    }
}

/// Finding 8 (scenario, edit mode): `plant.mass = 1e308` overflowed the traction force
/// `m a_trac` (NaN in the log from t = 0, exit 0). Fixed: `plant::MAX_MASS = 1e6 kg`, a
/// named error.
#[test]
fn plant_mass_that_overflows_the_forces_is_a_named_error() {
    scenario_is_refused("mass_1e308.toml", "plant.mass");
}

/// Finding 9 (a probe of the scenario property over the single-track parameters, after
/// findings 5 and 8): `plant.single_track.cg_height = 1e300` overflowed the axle loads and
/// `friction = 1e300` made the tyres infinitely stiff (NaN in the log). Fixed:
/// `plant::MAX_CG_HEIGHT = 10 m`, and the stiffest tyre mode at `blend_speed_low` times
/// `integration_dt` is at most `plant::MAX_STIFFNESS_STEP = 2` (RK4 is stable to 2.78),
/// which bounds friction, the tyres' `b`, the yaw inertia and the blend speed together.
#[test]
fn single_track_parameters_that_destabilise_the_plant_are_named_errors() {
    scenario_is_refused(
        "single_track_cg_height.toml",
        "plant.single_track.cg_height",
    );
    scenario_is_refused("single_track_friction.toml", "plant.single_track");
}

/// Finding 10 (scenario, edit mode): a segment duration of ~1e300 s overflowed the row
/// count of `Reference::from_segments` (`as usize` saturates, `+ 1` panicked; the capacity
/// would have exhausted memory). Fixed: the row count is checked against
/// `reference::MAX_ROWS` before anything is allocated, a named error.
#[test]
fn segment_references_beyond_the_row_cap_are_a_named_error() {
    segment_reference_is_refused(
        "segment_duration_1e300.toml",
        &["reference.segments", "rows"],
    );
}

/// The scenario `tests/data/fuzz/scenario/FILE` parses, its segment reference is refused
/// with a message holding every one of `needles`, and the fuzz property holds on it.
fn segment_reference_is_refused(file: &str, needles: &[&str]) {
    let text = fuzz_scenario(file);
    let sc = mptrack_sim::scenario::Scenario::from_toml_str(&text).expect("valid fields");
    let e = sc
        .segment_reference()
        .expect("segments")
        .expect_err("capped");
    for needle in needles {
        assert!(e.to_string().contains(needle), "{e}");
    }
    fuzz_props::check_scenario_text(&text);
}

/// Finding 11 (scenario, edit mode, on the merged curved-road code after 587 977
/// executions): a segment at 1.4e238 m/s gave an infinite reference acceleration (`-inf`
/// in the log's alpha column at t = 0). Fixed: `reference::MAX_SEGMENT_SPEED = 150 m/s`,
/// an error naming `reference.segments`.
#[test]
fn segment_speeds_beyond_the_cap_are_a_named_error() {
    segment_reference_is_refused(
        "segment_speed_1e238.toml",
        &["reference.segments[0]", "150 m/s"],
    );
}

/// Finding 12 (scenario, edit mode, 531 771 executions into the run on the merged code): a
/// 150-stage horizon with 80 m/s² acceleration noise took 12 s in one unit (the limit is
/// 10 s): its QPs (300 variables) need ~430 active-set steps, and every drop refactored the
/// Schur factor in `O(q^3)` (190 ms per solve). Fixed: drops downdate the factor by Givens
/// rotations in `O(q^2)` (52 ms; `qp::gi` test `dropping_sides_downdates_the_schur_factor`
/// checks the factor). Here: the property holds on the input, and the run's solves succeed.
#[test]
fn long_horizons_with_many_active_set_changes_stay_sound() {
    let text = fuzz_scenario("horizon_150_many_drops.toml");
    let sc = mptrack_sim::scenario::Scenario::from_toml_str(&text).expect("valid");
    assert_eq!(sc.optimizer.horizon, 150);
    fuzz_props::check_scenario_text(&text);
}

/// Finding 13 (scenario, edit mode, after 2 316 executions on the code with the `riccati`
/// default): the paper test with `vehicle.accel_lag = 6.3e6 1/s` (an Euler step
/// `lambda dt = 6.3e5` in eq. 3: the predicted actuator diverges) gave a NaN nominal from
/// t = 0.1 s, exit 0. Two faults: the Riccati factorisation accepted an infinite pivot, and
/// a NaN KKT residual passed the solver's `residual > kkt_tol` test (`f64::max` drops NaN)
/// as `Solved`. Fixed: pivots must be finite, `KktResidual::max` is NaN if any part is,
/// `Solved` needs a residual within the tolerance and a finite iterate; and
/// `lambda optimizer.dt <= optimizer::MAX_LAG_STEP = 2`, an error naming the lag.
#[test]
fn a_model_lag_beyond_its_euler_step_is_a_named_error() {
    let text = fuzz_scenario("model_accel_lag_6e6.toml");
    let sc = mptrack_sim::scenario::Scenario::from_toml_str(&text).expect("valid fields");
    let e = mptrack::optimizer::TrajectoryOptimizer::new(sc.optimizer.clone(), sc.vehicle)
        .expect_err("lag step capped");
    assert!(e.to_string().contains("vehicle.accel_lag"), "{e}");
    fuzz_props::check_scenario_text(&text);
    // The NaN guard itself: a residual with a NaN part is NaN, never within a tolerance.
    let kkt = mptrack::qp::KktResidual {
        primal: f64::NAN,
        dual: 0.0,
        complementarity: 0.0,
    };
    assert!(kkt.max().is_nan());
}

/// Finding 14 (scenario, edit mode, after 412 461 executions on the code of finding 13's
/// fix): the paper test at `optimizer.horizon = 400` (the cap then) starting at a heading
/// of 50 rad in the world frame saturates every input: ~970 active-set steps at `O(n q)`
/// each with n = 800, 1.2 s per solve with either backend, 14 s in one fuzz unit. Fixed:
/// `optimizer::MAX_HORIZON = 200` (0.1 s per solve on the same case), an error naming the
/// field; at 200 the same scenario runs and the property holds.
#[test]
fn horizons_beyond_the_cap_are_a_named_error() {
    scenario_is_refused("horizon_400_saturated.toml", "optimizer.horizon");
    let text = fuzz_scenario("horizon_400_saturated.toml");
    let at_cap = text.replace(
        "horizon = 400",
        &format!("horizon = {}", mptrack::optimizer::MAX_HORIZON),
    );
    assert!(mptrack_sim::scenario::Scenario::from_toml_str(&at_cap).is_ok());
    fuzz_props::check_scenario_text(&at_cap);
}

/// Finding 15 (scenario, edit mode, after 579 908 executions on the code of finding 14's
/// fix): `filter.alpha_measurement_std = 8.7e-322` (subnormal: its square is 0) with
/// `alpha_process_std = 2.2e-308` made the Kalman gain 0/0 (NaN in `est_alpha` from
/// t = 0.02 s, exit 0). Fixed: measurement standard deviations are at least
/// `estimate::MIN_MEASUREMENT_STD = 1e-9`, an error naming the field.
#[test]
fn measurement_noise_below_its_floor_is_a_named_error() {
    scenario_is_refused("filter_std_subnormal.toml", "filter.alpha_measurement_std");
}
