//! The evaluation engine: protocol files, episodes run closed-loop in parallel, records,
//! metrics with intervals, and the aggregated reports. File layout of a run directory,
//! provenance and progress bars belong to the CLI.

pub mod carla_json;
pub mod metrics;
pub mod protocol;
pub mod record;
pub mod report;
pub mod runner;

#[cfg(test)]
mod tests;

pub use carla_json::carla_json;
pub use protocol::{EpisodeSpec, Kind, OnFailure, Protocol, ProtocolError};
pub use record::{EPISODE_COLUMNS, EpisodeRecord, episodes_csv, parse_episodes_csv};
pub use report::{
    Aggregate, RecoveryCell, recovery_cells, recovery_csv, recovery_svg, summary_csv,
};
pub use runner::{PolicyFactory, Town, run_all, run_episode};
