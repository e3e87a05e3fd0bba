//! Every item this crate takes from the simulation world (plant, sensor, closed loop,
//! scenarios, safety, the reference CSV parser): one place to repoint when those modules
//! move to their own crate.

pub use mptrack::plant::{Plant, PlantParams, Sensor};
pub use mptrack::scenario::{ReferenceSource, Scenario};
pub use mptrack::sim::{
    ClosedLoop, ClosedLoopSettings, LOG_COLUMNS, SimResult, SimulationSettings,
};

/// A reference CSV text (`t, s, y, theta, v` + optional `delta, alpha`, by column name).
pub fn reference_from_csv(text: &str) -> Result<mptrack::reference::Reference, mptrack::Error> {
    mptrack::reference::Reference::from_csv_str(text)
}
