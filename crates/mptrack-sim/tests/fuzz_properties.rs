//! The four fuzz properties of issue 9 (`fuzz/`, docs/reliability.md "Fuzzing") on stable
//! Rust in bounded time: the same `check_*` functions (`tests/fuzz_props`), fed by
//! proptest strategies that mirror the fuzz targets' `arbitrary` generators, with a fixed
//! seed and case counts that keep this file at a few seconds in the dev profile.
//! `PROPTEST_CASES=<n>` and `PROPTEST_RNG_SEED=<u64>` explore further.

mod fuzz_props;

use fuzz_props::{
    ControllerCase, EDGE_FLOATS, EDGE_INTS, Edit, Measure, NAMES, NewValue, QP_MAX_M, QP_MAX_N,
    QpSpec, RowKind, RowSpec, SEED_SCENARIOS, Side, TimeStep,
};
use mptrack::model::NX;
use proptest::collection::vec;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

/// Seed of these properties when `PROPTEST_RNG_SEED` is not set (fixed before any result
/// was seen), so that CI runs the same cases every time.
const SEED: u64 = 0x6675_7a7a_0009;

fn config(cases: u32) -> ProptestConfig {
    let mut c = ProptestConfig {
        // Failures print the case; nothing is written into the checkout.
        failure_persistence: None,
        ..ProptestConfig::default()
    };
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = RngSeed::Fixed(SEED);
    }
    c.cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    c
}

// ---------------------------------------------------------------------------------------
// Strategies (mirroring fuzz/fuzz_targets/*.rs)
// ---------------------------------------------------------------------------------------

fn edge_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        proptest::sample::select(EDGE_FLOATS.to_vec()),
        any::<f64>(),
        -100.0..100.0f64,
    ]
}

fn toml_value() -> impl Strategy<Value = toml::Value> {
    let leaf = prop_oneof![
        edge_float().prop_map(toml::Value::Float),
        proptest::sample::select(EDGE_INTS.to_vec()).prop_map(toml::Value::Integer),
        any::<bool>().prop_map(toml::Value::Boolean),
        proptest::sample::select(NAMES.to_vec()).prop_map(|s| toml::Value::String(s.into())),
    ];
    leaf.prop_recursive(2, 16, 8, |inner| {
        vec(inner, 0..8).prop_map(toml::Value::Array)
    })
}

fn new_value() -> impl Strategy<Value = NewValue> {
    prop_oneof![
        3 => toml_value().prop_map(NewValue::Value),
        2 => edge_float().prop_map(NewValue::ScaleOld),
        1 => Just(NewValue::ArrayPop),
        1 => edge_float().prop_map(NewValue::ArrayPush),
        1 => Just(NewValue::Default),
    ]
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        3 => (0usize..10_000, new_value()).prop_map(|(k, v)| Edit::Replace(k, v)),
        1 => (0usize..10_000).prop_map(Edit::Remove),
        2 => (0usize..10_000, new_value()).prop_map(|(k, v)| Edit::Insert(k, v)),
    ]
}

/// A CSV field: a number, an edge token, or junk.
fn csv_field() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (-1e3..1e3f64).prop_map(|v| v.to_string()),
        1 => edge_float().prop_map(|v| v.to_string()),
        1 => proptest::sample::select(vec![
            "", "nan", "NaN", "inf", "-inf", "1e309", "-0", "x", "\"1\"", " 2 ", "1,5", "#",
        ])
        .prop_map(String::from),
    ]
}

/// CSV text: a header of known and unknown columns (possibly one missing or repeated),
/// rows of fields (possibly too few or too many), comment and blank lines in between.
fn csv_text() -> impl Strategy<Value = String> {
    let header = vec(
        proptest::sample::select(vec![
            "t", "s", "y", "theta", "v", "delta", "alpha", "kappa", "T",
        ]),
        0..9,
    );
    let base = proptest::sample::select(vec![
        "t,s,y,theta,v",
        "t,s,y,theta,delta,v,alpha",
        "v,theta,y,s,t",
    ]);
    (
        prop_oneof![
            base.prop_map(String::from),
            header.prop_map(|h| h.join(","))
        ],
        vec(
            prop_oneof![
                8 => vec(csv_field(), 4..9).prop_map(|f| f.join(",")),
                1 => Just("# a comment".to_string()),
                1 => Just(String::new()),
            ],
            0..12,
        ),
        any::<bool>(),
    )
        .prop_map(|(h, rows, increasing)| {
            let mut out = h;
            for (k, r) in rows.iter().enumerate() {
                out.push('\n');
                // Mostly rows whose first field is an increasing time, so that the parser
                // gets past its time check.
                if increasing && !r.is_empty() && !r.starts_with('#') {
                    let rest = r.split_once(',').map_or("", |(_, b)| b);
                    out.push_str(&format!("{},{rest}", k as f64 * 0.1));
                } else {
                    out.push_str(r);
                }
            }
            out
        })
}

/// Exponents of margins and gaps: `10^e`, e in `lo..1`.
fn pow10(lo: f64) -> impl Strategy<Value = f64> {
    (lo..1.0f64).prop_map(|e| 10f64.powf(e))
}

/// Sides; a tame problem's margins are 0 or at least `GAP_MIN`, and so are its gaps.
fn side(tame: bool) -> impl Strategy<Value = Side> {
    let lo = if tame { -3.0 } else { -12.0 };
    let margin = prop_oneof![Just(0.0), pow10(lo)];
    prop_oneof![
        12 => Just(Side::Free),
        6 => margin.clone().prop_map(Side::Lower),
        6 => margin.clone().prop_map(Side::Upper),
        18 => (margin.clone(), margin).prop_map(|(a, b)| Side::Both(a, b)),
        17 => Just(Side::Equality),
        // Rare (1 in 60 sides), so that many problems stay feasible.
        1 => pow10(lo).prop_map(Side::Crossed),
    ]
}

fn row_kind(tame: bool) -> impl Strategy<Value = RowKind> {
    let (f, gap, eps) = if tame {
        (2.0, -3.0, -3i8)
    } else {
        (3.0, -12.0, -14i8)
    };
    let factor = (-f..f).prop_map(|e| 10f64.powf(e));
    let of = 0usize..=QP_MAX_M;
    prop_oneof![
        10 => Just(RowKind::Fresh),
        3 => (of.clone(), factor.clone()).prop_map(|(of, factor)| RowKind::Duplicate { of, factor }),
        // Rare, as crossed sides are.
        1 => (of.clone(), factor, pow10(gap))
            .prop_map(|(of, factor, gap)| RowKind::Inconsistent { of, factor, gap }),
        4 => (of, eps..=-1).prop_map(|(of, eps_exp)| RowKind::NearDependent { of, eps_exp }),
        2 => Just(RowKind::Zero),
    ]
}

/// Half of the problems are tame (every scale, gap and near-dependence inside what
/// `QpSpec::well_scaled` accepts, so that the comparisons apply when `cond(P)` allows),
/// half span the whole range: scale factors 1e-8..1e8, gaps down to 1e-12, rows
/// dependent to 1e-14.
fn qp_spec() -> impl Strategy<Value = QpSpec> {
    (1usize..=QP_MAX_N, 0usize..=QP_MAX_M, any::<bool>()).prop_flat_map(|(n, m, tame)| {
        let e = if tame { 1i8 } else { 8 };
        let mu = if tame { -2i8 } else { -8 };
        (
            vec(-1.0..=1.0f64, n * n),
            mu..=2,
            vec(-e..=e, n),
            vec(-1.0..=1.0f64, n),
            -e..=e,
            vec(-1.0..=1.0f64, n),
            vec(side(tame), n),
            vec(-1.0..=1.0f64, m * n),
            vec(
                (row_kind(tame), -e..=e, side(tame)).prop_map(|(kind, scale_exp, side)| RowSpec {
                    kind,
                    scale_exp,
                    side,
                }),
                m,
            ),
        )
            .prop_map(
                move |(g, mu_exp, d_exp, q_raw, q_exp, xs, bounds, a, rows)| QpSpec {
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
                },
            )
    })
}

fn extreme(moderate: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        12 => -moderate..=moderate,
        1 => proptest::sample::select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
        ]),
        1 => any::<f64>(),
    ]
}

fn state_values(moderate: f64) -> impl Strategy<Value = [f64; NX]> {
    vec(prop_oneof![2 => Just(0.0), 1 => extreme(moderate)], NX).prop_map(|v| {
        let mut x = [0.0; NX];
        x.copy_from_slice(&v);
        x
    })
}

fn controller_case() -> impl Strategy<Value = ControllerCase> {
    let time_step = prop_oneof![
        10 => Just(TimeStep::Forward(1)),
        1 => (0u8..=3).prop_map(TimeStep::Forward),
        1 => (0u8..=3).prop_map(TimeStep::Back),
        1 => extreme(100.0).prop_map(TimeStep::Jump),
        3 => extreme(30.0).prop_map(TimeStep::Raw),
    ];
    let measure = prop_oneof![
        4 => Just(Measure::Exact),
        3 => state_values(5.0).prop_map(Measure::Offset),
        1 => state_values(50.0).prop_map(Measure::Raw),
    ];
    (
        1usize..=12,
        0u8..=2,
        any::<bool>(),
        (0u8..=20, 0u8..=20),
        (-1.0..=1.0f64, -10.0..=10.0f64),
        prop_oneof![Just(0.0), Just(-5.0), Just(1e9), 0.0..20.0f64],
        vec((time_step, measure), 0..40),
    )
        .prop_map(
            |(horizon, scheme, path_frame, (d0, d1), (p0, p1), t_start, steps)| ControllerCase {
                horizon,
                scheme,
                path_frame,
                delay: [d0 as f64 * 0.01, d1 as f64 * 0.01],
                previous_input: [p0, p1],
                t_start,
                steps,
            },
        )
}

// ---------------------------------------------------------------------------------------
// The properties
// ---------------------------------------------------------------------------------------

/// Every shipped scenario, as it is, passes property 1 (the fuzz target's seed corpus).
#[test]
fn shipped_scenarios_pass_the_scenario_property() {
    for text in SEED_SCENARIOS {
        fuzz_props::check_scenario_text(text);
    }
}

proptest! {
    // A closed-loop set-up and run per case (the planner's included): 24 cases.
    #![proptest_config(config(24))]
    #[test]
    fn edited_scenarios_run_or_fail_with_an_error(
        seed in 0..=SEED_SCENARIOS.len(),
        edits in vec(edit(), 1..6),
    ) {
        fuzz_props::check_scenario_text(&fuzz_props::edited_scenario(seed, &edits));
    }
}

proptest! {
    #![proptest_config(config(256))]
    #[test]
    fn reference_csv_parses_to_a_sound_reference_or_fails(
        text in csv_text(),
        probes in vec(extreme(100.0), 0..4),
    ) {
        fuzz_props::check_reference_csv(&text, &probes);
    }
}

proptest! {
    // Two solves (ours and Clarabel's) of up to 20 x 30 per case.
    #![proptest_config(config(160))]
    #[test]
    fn random_qps_keep_the_solvers_sound_and_in_agreement(spec in qp_spec()) {
        fuzz_props::check_qp(&spec);
    }
}

proptest! {
    #![proptest_config(config(48))]
    #[test]
    fn controller_steps_stay_finite_in_limits_and_report_rejections(case in controller_case()) {
        fuzz_props::check_controller(&case);
    }
}

/// The QP property is not vacuous: among the generated problems, the well-posed ones that
/// are compared include problems both solvers solve and problems both find infeasible.
#[test]
fn qp_comparisons_cover_solved_and_infeasible_problems() {
    use mptrack::qp::SolveStatus;
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::new(config(0));
    let (mut compared, mut both_solved, mut both_infeasible) = (0, 0, 0);
    const PROBLEMS: usize = 120;
    for _ in 0..PROBLEMS {
        let spec = qp_spec().new_tree(&mut runner).expect("tree").current();
        let o = fuzz_props::check_qp(&spec);
        if o.compared {
            compared += 1;
            both_solved +=
                (o.own == SolveStatus::Solved && o.clarabel == SolveStatus::Solved) as usize;
            both_infeasible += (o.own == SolveStatus::Infeasible
                && o.clarabel == SolveStatus::Infeasible) as usize;
        }
    }
    eprintln!(
        "{compared} of {PROBLEMS} compared: {both_solved} solved, {both_infeasible} infeasible by both"
    );
    assert!(compared >= PROBLEMS / 10, "{compared} compared");
    assert!(both_solved > 0 && both_infeasible > 0);
}
