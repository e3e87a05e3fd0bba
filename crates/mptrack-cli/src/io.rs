//! File input and output: scenario and reference files in, CSV and JSON out.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use mptrack::model::State;
use mptrack::reference::Reference;
use mptrack_sim::scenario::{ReferenceSource, Scenario};

/// A scenario and the folder its relative paths are resolved against.
pub struct LoadedScenario {
    /// The scenario.
    pub scenario: Scenario,
    /// The folder of the scenario file (or the working directory for a built-in one).
    pub base: PathBuf,
    /// A name for messages: the file path or `built-in <name>`.
    pub origin: String,
    /// The CommonRoad file it was mapped from (docs/commonroad.md), if any.
    pub commonroad: Option<std::sync::Arc<mptrack_sim::commonroad::Document>>,
}

/// Reads and parses a scenario TOML file, or a CommonRoad XML file (text starting with `<`).
/// Errors name the file and the field.
pub fn load_scenario(path: &Path) -> Result<LoadedScenario> {
    load_scenario_with(path, &mptrack_sim::commonroad::MapOptions::default())
}

/// [`load_scenario`] with the mapping options of a CommonRoad file.
pub fn load_scenario_with(
    path: &Path,
    cr: &mptrack_sim::commonroad::MapOptions,
) -> Result<LoadedScenario> {
    if path.is_dir() {
        anyhow::bail!(
            "cannot read scenario file {}: it is a folder; pass a scenario .toml file (or a \
             CommonRoad .xml) in it, e.g. `mptrack run {}/SCENARIO.toml`",
            path.display(),
            path.display()
        );
    }
    let text = fs::read_to_string(path)
        .with_context(|| format!("cannot read scenario file {}", path.display()))?;
    if text.trim_start().starts_with('<') {
        return crate::commonroad::load(path, &text, cr);
    }
    let scenario = Scenario::from_toml_str(&text)
        .map_err(|e| match csv_hint(path, &text) {
            Some(hint) => anyhow::Error::new(e).context(hint),
            None => anyhow::Error::new(e),
        })
        .context(InFile::new("scenario", path))?;
    let base = path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    Ok(LoadedScenario {
        scenario,
        base,
        origin: path.display().to_string(),
        commonroad: None,
    })
}

/// A hint when the text that failed to parse as a scenario looks like a reference CSV (a
/// `.csv` name, or a first line of comma-separated names with `t` among them).
fn csv_hint(path: &Path, text: &str) -> Option<String> {
    let by_name = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let header = text
        .lines()
        .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .unwrap_or_default();
    let by_header =
        header.contains(',') && !header.contains('=') && header.split(',').any(|c| c.trim() == "t");
    (by_name || by_header).then(|| {
        format!(
            "{} looks like a CSV reference; pass a scenario .toml file, and the reference \
             with `--reference {}` (or `[reference] csv = \"...\"` in the scenario)",
            path.display(),
            path.display()
        )
    })
}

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
    fn new(kind: &'static str, path: &Path) -> Self {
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

/// The scenario file at `path`, or the built-in scenario `default` without one.
pub fn scenario_or(path: Option<&Path>, default: fn() -> Scenario) -> Result<LoadedScenario> {
    match path {
        Some(p) => load_scenario(p),
        None => Ok(builtin(default())),
    }
}

/// A built-in scenario.
pub fn builtin(scenario: Scenario) -> LoadedScenario {
    let origin = format!(
        "built-in scenario '{}'",
        scenario.name.clone().unwrap_or_default()
    );
    LoadedScenario {
        scenario,
        base: PathBuf::from("."),
        origin,
        commonroad: None,
    }
}

/// Reads a reference CSV file.
pub fn read_reference_csv(path: &Path) -> Result<Reference> {
    let text = fs::read_to_string(path)
        .with_context(|| format!("cannot read reference file {}", path.display()))?;
    mptrack_sim::reference_csv::from_csv_str(&text).context(InFile::new("reference", path))
}

/// The scenario's reference: `override_csv` if given, else the scenario's `[reference]`,
/// else the motion planner's (scenarios with `[road]` and `[host]`).
pub fn load_reference(ls: &LoadedScenario, override_csv: Option<&Path>) -> Result<Reference> {
    if let Some(p) = override_csv {
        return read_reference_csv(p);
    }
    match ls.scenario.reference_source() {
        Some(ReferenceSource::Csv(rel)) => {
            let p = ls.base.join(rel);
            read_reference_csv(&p).with_context(|| format!("reference.csv of {}", ls.origin))
        }
        Some(ReferenceSource::Segments(..)) => ls
            .scenario
            .segment_reference()
            .expect("segments source")
            .with_context(|| format!("reference.segments of {}", ls.origin)),
        None => match ls.scenario.plan() {
            Some(plan) => Ok(plan
                .with_context(|| format!("motion planner on {}", ls.origin))?
                .reference),
            None => bail!(
                "{} has no [reference] section (nor [road] and [host] for the planner) and no \
                 --reference file was given",
                ls.origin
            ),
        },
    }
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
