//! CommonRoad runs: the flags (`--commonroad-*`), the goal verdict and `solution.xml` out.
//! Scenarios in are loaded by [`crate::scenario_file`] (`mptrack_sim::commonroad` parses them).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use mptrack_sim::commonroad::{
    AfterTrajectory, CrModel, CrVehicle, DEFAULT_VEHICLE, GoalVerdict, MapOptions,
};
use mptrack_sim::sim::SimResult;

use crate::scenario_file::LoadedScenario;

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
