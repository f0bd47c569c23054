//! The evaluation engine, from a protocol file to the files of a run, in three stages:
//!
//! 1. [`run`] — protocols and their episode lists, the parallel runner and its judge,
//!    episode records, the run directory (atomic episode files, provenance, resume, merge).
//! 2. [`statistics`] — the metric vocabulary, metrics declared once, intervals that
//!    resample routes, the recovery grid, the paired comparison of two runs, gates.
//! 3. [`outputs`] — the run's report (`summary.csv`, the terminal table), the recovery
//!    charts, the CARLA results JSON and the versioned leaderboard.
//!
//! Statistics across trained models are a study's (`crate::study::across_models`).
//! Progress bars and exit codes belong to the CLI.

pub mod outputs;
pub mod run;
pub mod statistics;

#[cfg(test)]
mod limits_tests;
#[cfg(test)]
mod record_tests;
#[cfg(test)]
mod tests;

pub use outputs::carla_json::carla_json;
pub use outputs::report::RunReport;
pub use run::judge::{Judge, Verdict};
pub use run::limits;
pub use run::outcome::{CollisionKind, FailureCause, Outcome};
pub use run::protocol::{Design, EpisodeSpec, Kind, OnFailure, Protocol};
pub use run::record::{EpisodeRecord, episodes_csv, parse_episodes_csv};
pub use run::rundir::{RunError, RunIdentity};
pub use run::runner::{PolicyFactory, PolicyTime, Town, run_all, run_episode};
pub use statistics::recovery::{RecoveryCell, RecoveryGrid};
pub use statistics::summary::{Aggregate, IntervalMethod, METRICS, Metric};
