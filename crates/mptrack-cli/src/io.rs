//! File input and output: reference CSV files in, CSV and JSON out, and the file an error is
//! about ([`InFile`]). Scenario files are loaded by [`crate::scenario_file`].

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mptrack::model::State;
use mptrack::reference::Reference;

/// The file an error is about: an error context that `--error-format json` can find in the
/// chain (its `Display` is what the text format prints).
#[derive(Debug, Clone)]
pub struct InFile {
    /// `"scenario"` or `"reference"`.
    pub kind: &'static str,
    /// The file.
    pub path: PathBuf,
}

impl InFile {
    /// The file `path`, of the kind `kind`.
    pub fn new(kind: &'static str, path: &Path) -> Self {
        Self {
            kind,
            path: path.to_path_buf(),
        }
    }
}

impl std::fmt::Display for InFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "in {} file {}", self.kind, self.path.display())
    }
}

/// Reads a reference CSV file.
pub fn read_reference_csv(path: &Path) -> Result<Reference> {
    let text = fs::read_to_string(path)
        .with_context(|| format!("cannot read reference file {}", path.display()))?;
    mptrack_sim::reference_csv::from_csv_str(&text).context(InFile::new("reference", path))
}

/// Creates the output folder.
pub fn ensure_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))
}

/// Writes a CSV with a header row and one row per record.
pub fn write_csv(
    path: &Path,
    header: &[&str],
    rows: impl IntoIterator<Item = Vec<f64>>,
) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("cannot write {}", path.display()))?;
    w.write_record(header)?;
    for (i, r) in rows.into_iter().enumerate() {
        // No NaN or infinity in an output file: a reader would take it for data.
        if let Some(c) = r.iter().position(|v| !v.is_finite()) {
            anyhow::bail!(
                "{}: row {} column `{}` is {} (not finite): not written",
                path.display(),
                i + 1,
                header.get(c).copied().unwrap_or("?"),
                r[c]
            );
        }
        w.write_record(r.iter().map(|v| format_num(*v)))?;
    }
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Shortest round-trip representation of a number.
pub fn format_num(v: f64) -> String {
    if v == 0.0 { "0".into() } else { format!("{v}") }
}

/// Writes states with their times as `t, s, y, theta, delta, v, alpha`.
pub fn write_states_csv(path: &Path, t: &[f64], x: &[State]) -> Result<()> {
    let mut header = vec!["t"];
    header.extend(mptrack::model::idx::NAMES);
    write_csv(
        path,
        &header,
        t.iter().zip(x).map(|(tk, xk)| {
            let mut r = vec![*tk];
            r.extend(xk.iter());
            r
        }),
    )
}

/// Writes pretty JSON.
/// The dotted path of the first `null` of `v`, if any: in an output whose optional values
/// are left out when absent (`metrics.json`), a `null` is a NaN or an infinity that
/// `serde_json` could not write as a number.
pub fn first_null(v: &serde_json::Value, path: &str) -> Option<String> {
    match v {
        serde_json::Value::Null => Some(path.to_string()),
        serde_json::Value::Object(m) => m.iter().find_map(|(k, v)| {
            let p = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            first_null(v, &p)
        }),
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, v)| first_null(v, &format!("{path}[{i}]"))),
        _ => None,
    }
}

pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    let mut f =
        fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    serde_json::to_writer_pretty(&mut f, value)?;
    writeln!(f)?;
    Ok(())
}
