//! The evaluation engine, from a protocol file to the files of a run: protocols, the
//! parallel runner and its judge, episode records, metrics, their intervals (the cluster
//! bootstrap over routes in `bootstrap`, the choice per group in `interval`), the run's
//! report with its sinks (`summary.csv`, the recovery grid, the terminal table, the
//! leaderboard row, the CARLA results JSON), the run directory (atomic episode files,
//! resume, merge), and what reads finished runs: gates (`gate`), the paired comparison of
//! two runs (`compare`), and the versioned leaderboard. Statistics across
//! trained models are a study's (`crate::study::across_models`). Progress bars and exit
//! codes belong to the CLI.

pub mod bootstrap;
pub mod carla_json;
pub mod compare;
pub mod gate;
pub mod interval;
pub mod judge;
pub mod leaderboard;
pub mod metrics;
pub mod outcome;
pub mod protocol;
pub mod record;
pub mod recovery;
mod recovery_charts;
pub mod report;
pub mod rundir;
pub mod runner;
pub mod statistic;
pub mod summary;

#[cfg(test)]
mod record_tests;
#[cfg(test)]
mod tests;

pub use carla_json::carla_json;
pub use judge::{Judge, Verdict};
pub use outcome::{CollisionKind, FailureCause, Outcome};
pub use protocol::{Design, EpisodeSpec, Kind, OnFailure, Protocol};
pub use record::{EpisodeRecord, episodes_csv, parse_episodes_csv};
pub use recovery::{RecoveryCell, RecoveryGrid};
pub use report::RunReport;
pub use rundir::{RunError, RunIdentity};
pub use runner::{PolicyFactory, Town, run_all, run_episode};
pub use summary::{Aggregate, IntervalMethod, METRICS, Metric};
