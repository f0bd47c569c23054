//! The files and tables a run's statistics become: the run's report ([`report`]:
//! `summary.csv`, the terminal table), the recovery charts, the CARLA results JSON
//! ([`carla_json`]), the versioned leaderboard ([`leaderboard`]) and the paired
//! comparison's tables ([`compare_table`]).

pub mod carla_json;
pub mod compare_table;
pub mod html;
pub mod leaderboard;
mod recovery_charts;
pub mod report;
