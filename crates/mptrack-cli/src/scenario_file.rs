//! What was loaded: a scenario file (TOML, or CommonRoad XML mapped onto a scenario) or a
//! built-in scenario, with the folder its relative paths are resolved against, and its
//! reference.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use mptrack::reference::Reference;
use mptrack_sim::commonroad::{self, CrVehicle, DEFAULT_VEHICLE, Document, MapOptions};
use mptrack_sim::scenario::{ReferenceSource, Scenario};

use crate::io::{self, InFile};

/// A scenario and the folder its relative paths are resolved against.
pub struct LoadedScenario {
    /// The scenario.
    pub scenario: Scenario,
    /// The folder of the scenario file (or the working directory for a built-in one).
    pub base: PathBuf,
    /// A name for messages: the file path or `built-in <name>`.
    pub origin: String,
    /// The CommonRoad file it was mapped from (docs/commonroad.md), if any.
    pub commonroad: Option<Arc<Document>>,
}

/// Reads and parses a scenario TOML file, or a CommonRoad XML file (text starting with `<`).
/// Errors name the file and the field.
pub fn load_scenario(path: &Path) -> Result<LoadedScenario> {
    load_scenario_with(path, &MapOptions::default())
}

/// [`load_scenario`] with the mapping options of a CommonRoad file.
pub fn load_scenario_with(path: &Path, cr: &MapOptions) -> Result<LoadedScenario> {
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
        return load_commonroad(path, &text, cr);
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

/// The scenario's reference: `override_csv` if given, else the scenario's `[reference]`,
/// else the motion planner's (scenarios with `[road]` and `[host]`).
pub fn load_reference(ls: &LoadedScenario, override_csv: Option<&Path>) -> Result<Reference> {
    if let Some(p) = override_csv {
        return io::read_reference_csv(p);
    }
    match ls.scenario.reference_source() {
        Some(ReferenceSource::Csv(rel)) => {
            let p = ls.base.join(rel);
            io::read_reference_csv(&p).with_context(|| format!("reference.csv of {}", ls.origin))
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

/// The document `doc` of the file `path` mapped onto a scenario for `vehicle` with `map`;
/// the warnings of the reading and the mapping go to stderr.
fn mapped(
    path: &Path,
    doc: Arc<Document>,
    vehicle: &CrVehicle,
    map: &MapOptions,
) -> Result<LoadedScenario> {
    let m = doc
        .to_scenario_with(vehicle, map)
        .map_err(|e| mptrack_sim::Error::Parse(e.into()))
        .context(InFile {
            kind: "scenario",
            path: path.to_path_buf(),
        })?;
    for w in doc.warnings.iter().chain(&m.warnings) {
        eprintln!("warning: {}: {w}", path.display());
    }
    Ok(LoadedScenario {
        scenario: m.scenario,
        base: path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(".")),
        origin: path.display().to_string(),
        commonroad: Some(doc),
    })
}

/// A CommonRoad scenario file's text as a scenario for the default vehicle, mapped with
/// `map`; the warnings go to stderr.
fn load_commonroad(path: &Path, text: &str, map: &MapOptions) -> Result<LoadedScenario> {
    let doc = commonroad::parse(text)
        .map_err(|e| mptrack_sim::Error::Parse(e.into()))
        .context(InFile {
            kind: "scenario",
            path: path.to_path_buf(),
        })?;
    mapped(path, Arc::new(doc), &DEFAULT_VEHICLE, map)
}

/// The scenario mapped again for `vehicle` with `map`, if it is a CommonRoad one and the
/// vehicle differs from the default.
pub fn for_vehicle(
    ls: &LoadedScenario,
    vehicle: &CrVehicle,
    map: &MapOptions,
) -> Result<Option<LoadedScenario>> {
    match &ls.commonroad {
        Some(doc) if vehicle.id != DEFAULT_VEHICLE.id => {
            mapped(Path::new(&ls.origin), doc.clone(), vehicle, map).map(Some)
        }
        _ => Ok(None),
    }
}
