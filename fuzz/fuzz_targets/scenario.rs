//! Scenario TOML -> validation -> the closed loop -> a short run (issue 9;
//! `fuzz_props::check_scenario_text` states the properties and caps the run at
//! `SCENARIO_RUN`).
//!
//! Two modes. An input that does not start with a NUL byte is the TOML text itself (the
//! seed corpus is `scenarios/*.toml`). An input that starts with NUL is a structure-aware
//! edit list read by `arbitrary`: one of the shipped scenarios (or every default key),
//! then up to 8 edits that replace, remove or insert a key with an extreme, mistyped or
//! mis-sized value; the edited table is written back as TOML.
#![no_main]

use arbitrary::{Arbitrary, Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use mptrack_sim::scenario::Scenario;
use toml::{Table, Value};

#[path = "../../crates/mptrack-sim/tests/fuzz_props/mod.rs"]
mod props;

/// Floats that sit on the edges of the checks.
const EDGE_FLOATS: [f64; 18] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e-300,
    1e-9,
    1e-4,
    1e6,
    1e9,
    1e18,
    1e308,
    -1e308,
    f64::MAX,
    f64::MIN_POSITIVE,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
];

/// Strings that are the names of the scenario's enums (and one that is none).
const NAMES: [&str; 16] = [
    "full",
    "feedforward",
    "feedback",
    "pure_pursuit",
    "stanley",
    "lateral_mpc",
    "nominal",
    "measured",
    "kalman",
    "none",
    "path",
    "world",
    "own",
    "clarabel",
    "single_track",
    "?",
];

fn float(u: &mut Unstructured) -> Result<f64> {
    Ok(match u.int_in_range(0u8..=3)? {
        0 => *u.choose(&EDGE_FLOATS)?,
        1 => f64::arbitrary(u)?,
        _ => u.int_in_range(-100_000i32..=100_000)? as f64 / 1000.0,
    })
}

fn value(u: &mut Unstructured, old: Option<&Value>, depth: u8) -> Result<Value> {
    Ok(match u.int_in_range(0u8..=9)? {
        0 | 1 => Value::Float(float(u)?),
        2 => Value::Integer(*u.choose(&[0i64, 1, -1, 2, 3, 50, 400, 401, 2000, 1 << 40, i64::MAX])?),
        3 => Value::Boolean(bool::arbitrary(u)?),
        4 => Value::String(u.choose(&NAMES)?.to_string()),
        5 if depth < 2 => {
            let k = u.int_in_range(0usize..=8)?;
            let mut a = Vec::with_capacity(k);
            for _ in 0..k {
                a.push(value(u, None, depth + 1)?);
            }
            Value::Array(a)
        }
        // The old value scaled, or an array of the old value's length plus or minus one.
        6 | 7 => match old {
            Some(Value::Float(x)) => Value::Float(x * float(u)?),
            Some(Value::Integer(i)) => Value::Integer(i.saturating_mul(u.int_in_range(-3i64..=1000)?)),
            Some(Value::Array(a)) => {
                let mut a = a.clone();
                match u.int_in_range(0u8..=2)? {
                    0 => {
                        a.pop();
                    }
                    1 => a.push(Value::Float(float(u)?)),
                    _ => {
                        if !a.is_empty() {
                            let i = u.choose_index(a.len())?;
                            let v = value(u, Some(&a[i]), depth + 1)?;
                            a[i] = v;
                        }
                    }
                }
                Value::Array(a)
            }
            _ => Value::Float(float(u)?),
        },
        _ => Value::Float(float(u)?),
    })
}

/// `(section path, key)` of every leaf of `t` (one level of nested tables, and the
/// tables of arrays such as `[[actors]]` by index).
fn leaves(t: &Table) -> Vec<(Vec<String>, String)> {
    let mut out = Vec::new();
    fn walk(t: &Table, path: &mut Vec<String>, out: &mut Vec<(Vec<String>, String)>) {
        for (k, v) in t {
            match v {
                Value::Table(s) if path.len() < 3 => {
                    path.push(k.clone());
                    walk(s, path, out);
                    path.pop();
                }
                _ => out.push((path.clone(), k.clone())),
            }
        }
    }
    walk(t, &mut Vec::new(), &mut out);
    out
}

fn table_at<'a>(t: &'a mut Table, path: &[String]) -> Option<&'a mut Table> {
    let mut cur = t;
    for p in path {
        cur = cur.entry(p.clone()).or_insert_with(|| Value::Table(Table::new())).as_table_mut()?;
    }
    Some(cur)
}

fn edited(u: &mut Unstructured) -> Result<String> {
    let all = toml::to_string(&Scenario::evasive_lane_change()).expect("serialisable");
    let all: Table = all.parse().expect("own output");
    let mut pick = u.int_in_range(0..=props::SEED_SCENARIOS.len())?;
    let mut t: Table = if pick == props::SEED_SCENARIOS.len() {
        all.clone()
    } else {
        props::SEED_SCENARIOS[pick].parse().expect("shipped scenario")
    };
    let keys = leaves(&all);
    let edits = u.int_in_range(1u8..=8)?;
    for _ in 0..edits {
        let here = leaves(&t);
        match u.int_in_range(0u8..=5)? {
            // Replace an existing key's value.
            0..=2 if !here.is_empty() => {
                let (path, key) = u.choose(&here)?.clone();
                if let Some(s) = table_at(&mut t, &path) {
                    let old = s.get(&key).cloned();
                    let v = value(u, old.as_ref(), 0)?;
                    s.insert(key, v);
                }
            }
            // Remove one.
            3 if !here.is_empty() => {
                let (path, key) = u.choose(&here)?.clone();
                if let Some(s) = table_at(&mut t, &path) {
                    s.remove(&key);
                }
            }
            // Insert a key that exists somewhere in a full scenario.
            _ => {
                let (path, key) = u.choose(&keys)?.clone();
                let old = table_at(&mut all.clone(), &path).and_then(|s| s.get(&key).cloned());
                let v = if u.ratio(1u8, 4u8)? {
                    old.unwrap_or(Value::Float(0.0))
                } else {
                    value(u, old.as_ref(), 0)?
                };
                if let Some(s) = table_at(&mut t, &path) {
                    s.insert(key, v);
                }
            }
        }
        pick = pick.wrapping_add(1);
    }
    Ok(toml::to_string(&t).unwrap_or_default())
}

fuzz_target!(|data: &[u8]| {
    if let Some((&0, rest)) = data.split_first() {
        let mut u = Unstructured::new(rest);
        if let Ok(text) = edited(&mut u) {
            props::check_scenario_text(&text);
        }
    } else if let Ok(text) = std::str::from_utf8(data) {
        props::check_scenario_text(text);
    }
});
