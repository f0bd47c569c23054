//! What a run's episodes say: the metric vocabulary ([`statistic`]), every reported
//! metric declared once and the aggregate of a group ([`summary`]), the classical
//! intervals ([`metrics`]), the cluster bootstrap over routes ([`bootstrap`]) and the
//! choice of interval per group ([`interval`]), the recovery grid ([`recovery`]), the
//! paired comparison of two runs ([`compare`]), the gates ([`gate`]) and the choice of
//! a lane's episodes ([`lane`]).

pub mod bootstrap;
pub mod compare;
pub mod gate;
pub mod interval;
pub mod lane;
pub mod metrics;
pub mod recovery;
pub mod statistic;
pub mod summary;
