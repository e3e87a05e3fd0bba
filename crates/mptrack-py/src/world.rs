//! Every item this crate takes from the simulation world (`mptrack-sim`: plant, sensor,
//! closed loop, scenarios, safety, the reference CSV parser), in one place.

pub use mptrack_sim::plant::{Plant, PlantParams, Sensor};
pub use mptrack_sim::scenario::{ReferenceSource, SCENARIO_SECTIONS, Scenario};
pub use mptrack_sim::sim::{
    ClosedLoop, ClosedLoopSettings, LOG_COLUMNS, SimResult, SimulationSettings,
};
pub use mptrack_sim::summary::RunSummary;

/// A reference CSV text (`t, s, y, theta, v` + optional `delta, alpha`, by column name).
pub fn reference_from_csv(text: &str) -> Result<mptrack::reference::Reference, mptrack_sim::Error> {
    mptrack_sim::reference_csv::from_csv_str(text)
}
