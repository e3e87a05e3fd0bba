//! CommonRoad files: scenarios in (`mptrack_sim::commonroad` parses them), `solution.xml` out.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use mptrack_sim::commonroad::{
    self, AfterTrajectory, CrModel, CrVehicle, DEFAULT_VEHICLE, Document, GoalVerdict, MapOptions,
};
use mptrack_sim::sim::SimResult;

use crate::io::{InFile, LoadedScenario};

/// `--commonroad-model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum ModelArg {
    /// Kinematic single track (`ksState`).
    #[default]
    Ks,
    /// Single track (`stState`, with yaw rate and slip angle).
    St,
}

/// `--commonroad-after-trajectory`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum AfterTrajectoryArg {
    /// On at the last speed along the last heading.
    #[default]
    Drive,
    /// Hold the last pose.
    Hold,
}

/// The mapping options of the flags.
pub fn map_options(after: AfterTrajectoryArg, drop_overlapping: bool) -> MapOptions {
    MapOptions {
        after_trajectory: match after {
            AfterTrajectoryArg::Drive => AfterTrajectory::Drive,
            AfterTrajectoryArg::Hold => AfterTrajectory::Hold,
        },
        drop_overlapping,
    }
}

/// The CommonRoad options of `run`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommonRoadOptions {
    /// The solution's vehicle model.
    pub model: CrModel,
    /// The vehicle (type 1, 2 or 3).
    pub vehicle: &'static CrVehicle,
    /// How the document is mapped onto a scenario.
    pub map: MapOptions,
}

impl Default for CommonRoadOptions {
    fn default() -> Self {
        Self {
            model: CrModel::Ks,
            vehicle: CrVehicle::by_id(DEFAULT_VEHICLE.id).expect("vehicle 2"),
            map: MapOptions::default(),
        }
    }
}

impl CommonRoadOptions {
    /// From the flags; the vehicle id must be 1, 2 or 3.
    pub fn new(model: ModelArg, vehicle: u8, map: MapOptions) -> Result<Self> {
        let Some(v) = CrVehicle::by_id(vehicle) else {
            bail!(
                "--commonroad-vehicle {vehicle}: CommonRoad's passenger cars are 1 (Ford Escort), \
                 2 (BMW 320i) and 3 (VW Vanagon)"
            );
        };
        Ok(Self {
            model: match model {
                ModelArg::Ks => CrModel::Ks,
                ModelArg::St => CrModel::St,
            },
            vehicle: v,
            map,
        })
    }
}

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
pub fn load(path: &Path, text: &str, map: &MapOptions) -> Result<LoadedScenario> {
    let doc = commonroad::parse(text)
        .map_err(|e| mptrack_sim::Error::Parse(e.into()))
        .context(InFile {
            kind: "scenario",
            path: path.to_path_buf(),
        })?;
    mapped(path, Arc::new(doc), &DEFAULT_VEHICLE, map)
}

/// The scenario mapped again for another vehicle than the default, if it is a CommonRoad
/// one and the vehicle differs.
pub fn for_vehicle(ls: &LoadedScenario, o: &CommonRoadOptions) -> Result<Option<LoadedScenario>> {
    match &ls.commonroad {
        Some(doc) if o.vehicle.id != DEFAULT_VEHICLE.id => {
            mapped(Path::new(&ls.origin), doc.clone(), o.vehicle, &o.map).map(Some)
        }
        _ => Ok(None),
    }
}

/// Writes `out/solution.xml` for a run of a CommonRoad scenario; returns its path (`None`
/// for other scenarios).
pub fn write_solution(
    ls: &LoadedScenario,
    res: &SimResult,
    o: &CommonRoadOptions,
    out: &Path,
) -> Result<Option<PathBuf>> {
    let Some(doc) = &ls.commonroad else {
        return Ok(None);
    };
    let xml = doc
        .solution_xml(&ls.scenario, &res.log, o.model, o.vehicle)
        .context("the CommonRoad solution")?;
    let path = out.join("solution.xml");
    std::fs::write(&path, xml).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(Some(path))
}

/// How a run of a CommonRoad scenario met its goal, on the solution's time grid (`None`
/// for other scenarios).
pub fn goal_verdict(
    ls: &LoadedScenario,
    res: &SimResult,
    o: &CommonRoadOptions,
) -> Option<GoalVerdict> {
    let doc = ls.commonroad.as_ref()?;
    doc.goal_verdict_of_log(&ls.scenario, &res.log, o.vehicle)
}
