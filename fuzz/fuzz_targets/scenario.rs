//! Scenario TOML -> validation -> the closed loop -> a short run (issue 9;
//! `fuzz_props::check_scenario_text` states the properties and caps the run at
//! `SCENARIO_RUN`).
//!
//! Two modes. An input that does not start with a NUL byte is the TOML text itself (the
//! seed corpus is `scenarios/*.toml`). An input that starts with NUL is a structure-aware
//! edit list read by `arbitrary` (`fuzz_props::edited_scenario`): one of the shipped
//! scenarios (or every key of a full one), then up to 8 edits that replace, remove or
//! insert a key with an extreme, mistyped or mis-sized value.
#![no_main]

use arbitrary::{Arbitrary, Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use toml::Value;

#[path = "../../crates/mptrack-sim/tests/fuzz_props/mod.rs"]
mod props;

use props::{EDGE_FLOATS, EDGE_INTS, Edit, NAMES, NewValue};

fn float(u: &mut Unstructured) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=3)? {
        0 => *u.choose(&EDGE_FLOATS)?,
        1 => f64::arbitrary(u)?,
        _ => u.int_in_range(-100_000i32..=100_000)? as f64 / 1000.0,
    })
}

fn value(u: &mut Unstructured, depth: u8) -> Result<Value> {
    Ok(match u.int_in_range(0u8..=5)? {
        0 | 1 => Value::Float(float(u)?),
        2 => Value::Integer(*u.choose(&EDGE_INTS)?),
        3 => Value::Boolean(bool::arbitrary(u)?),
        4 => Value::String(u.choose(&NAMES)?.to_string()),
        _ if depth < 2 => {
            let k = u.int_in_range(0usize..=8)?;
            let mut a = Vec::with_capacity(k);
            for _ in 0..k {
                a.push(value(u, depth + 1)?);
            }
            Value::Array(a)
        }
        _ => Value::Float(float(u)?),
    })
}

fn new_value(u: &mut Unstructured) -> Result<NewValue> {
    Ok(match u.int_in_range(0u8..=7)? {
        0..=2 => NewValue::Value(value(u, 0)?),
        3 | 4 => NewValue::ScaleOld(float(u)?),
        5 => NewValue::ArrayPop,
        6 => NewValue::ArrayPush(float(u)?),
        _ => NewValue::Default,
    })
}

fn edits(u: &mut Unstructured) -> Result<(usize, Vec<Edit>)> {
    let seed = u.int_in_range(0..=props::SEED_SCENARIOS.len())?;
    let k = u.int_in_range(1u8..=8)?;
    let mut out = Vec::with_capacity(k as usize);
    for _ in 0..k {
        let key = u.int_in_range(0usize..=10_000)?;
        out.push(match u.int_in_range(0u8..=5)? {
            0..=2 => Edit::Replace(key, new_value(u)?),
            3 => Edit::Remove(key),
            _ => Edit::Insert(key, new_value(u)?),
        });
    }
    Ok((seed, out))
}

/// With `FUZZ_PRINT_SCENARIO` set, each TOML text is printed on stderr first (to turn an
/// artifact of the edit mode into a readable scenario file).
fn print_texts() -> bool {
    static PRINT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *PRINT.get_or_init(|| std::env::var_os("FUZZ_PRINT_SCENARIO").is_some())
}

fuzz_target!(|data: &[u8]| {
    if let Some((&0, rest)) = data.split_first() {
        let mut u = Unstructured::new(rest);
        if let Ok((seed, e)) = edits(&mut u) {
            let text = props::edited_scenario(seed, &e);
            if print_texts() {
                eprintln!("----- scenario -----\n{text}----- end -----");
            }
            props::check_scenario_text(&text);
        }
    } else if let Ok(text) = std::str::from_utf8(data) {
        props::check_scenario_text(text);
    }
});
