//! The files and tables a run's statistics become: the run's report ([`report`]:
//! `summary.csv`, the terminal table), the recovery charts, the CARLA results JSON
//! ([`carla_json`]) and the versioned leaderboard ([`leaderboard`]).

pub mod carla_json;
pub mod leaderboard;
mod recovery_charts;
pub mod report;
