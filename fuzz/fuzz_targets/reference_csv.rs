//! Reference CSV parsing (issue 9): bytes -> `reference_csv::from_csv_str` -> the
//! reference's invariants. An input with a NUL byte is split there: the text before it is
//! the CSV, the bytes after it are extra query times (8 bytes each, any f64).
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "../../crates/mptrack-sim/tests/fuzz_props/mod.rs"]
mod props;

fuzz_target!(|data: &[u8]| {
    let (text, tail) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let Ok(text) = std::str::from_utf8(text) else {
        return;
    };
    let probes: Vec<f64> = tail
        .chunks_exact(8)
        .take(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    props::check_reference_csv(text, &probes);
});
