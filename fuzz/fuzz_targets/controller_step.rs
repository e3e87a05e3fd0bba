//! `FeedbackFeedforward::step` fed arbitrary measurement sequences (issue 9): NaN, inf,
//! jumps, huge values; times that repeat, go backwards, jump or are not finite
//! (`fuzz_props::check_controller` states the properties).
#![no_main]

use arbitrary::{Arbitrary, Result, Unstructured};
use libfuzzer_sys::fuzz_target;

#[path = "../../crates/mptrack-sim/tests/fuzz_props/mod.rs"]
mod props;

use mptrack::model::NX;
use props::{ControllerCase, Measure, TimeStep};

/// Longest step sequence of one input: a few optimizer steps (5 feedback steps each).
const MAX_STEPS: usize = 40;

/// A value that is usually moderate and sometimes extreme.
fn value(u: &mut Unstructured, moderate: f64) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=19)? {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 1e300,
        4 => -1e300,
        5 => f64::MAX,
        6 => f64::MIN_POSITIVE,
        7 => f64::arbitrary(u)?,
        _ => moderate * u.int_in_range(-1000i32..=1000)? as f64 / 1000.0,
    })
}

fn state(u: &mut Unstructured, moderate: f64) -> Result<[f64; NX]> {
    let mut x = [0.0; NX];
    for v in x.iter_mut() {
        *v = if u.ratio(1u8, 3u8)? {
            value(u, moderate)?
        } else {
            0.0
        };
    }
    Ok(x)
}

fn case(u: &mut Unstructured) -> Result<ControllerCase> {
    let horizon = u.int_in_range(1usize..=12)?;
    let scheme = u.int_in_range(0u8..=2)?;
    let path_frame = bool::arbitrary(u)?;
    let delay = [
        u.int_in_range(0u8..=20)? as f64 * 0.01,
        u.int_in_range(0u8..=20)? as f64 * 0.01,
    ];
    let previous_input = [
        u.int_in_range(-1000i32..=1000)? as f64 * 1e-3,
        u.int_in_range(-1000i32..=1000)? as f64 * 1e-2,
    ];
    let t_start = match u.int_in_range(0u8..=3)? {
        0 => 0.0,
        1 => -5.0,
        2 => 1e9,
        _ => u.int_in_range(0i32..=2000)? as f64 * 0.01,
    };
    let mut steps = Vec::new();
    while steps.len() < MAX_STEPS && !u.is_empty() {
        let ts = match u.int_in_range(0u8..=15)? {
            0..=9 => TimeStep::Forward(1),
            10 => TimeStep::Forward(u.int_in_range(0u8..=3)?),
            11 => TimeStep::Back(u.int_in_range(0u8..=3)?),
            12 => TimeStep::Jump(value(u, 100.0)?),
            _ => TimeStep::Raw(value(u, 30.0)?),
        };
        let m = match u.int_in_range(0u8..=7)? {
            0..=3 => Measure::Exact,
            4..=6 => Measure::Offset(state(u, 5.0)?),
            _ => Measure::Raw(state(u, 50.0)?),
        };
        steps.push((ts, m));
    }
    Ok(ControllerCase {
        horizon,
        scheme,
        path_frame,
        delay,
        previous_input,
        t_start,
        steps,
    })
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    if let Ok(c) = case(&mut u) {
        props::check_controller(&c);
    }
});
