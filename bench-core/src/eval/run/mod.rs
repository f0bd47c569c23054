//! Running a protocol: the protocol file and its episode list ([`protocol`], with the
//! subset a `[select]` table keeps, [`select`]), the
//! parallel runner ([`runner`]) and its judge ([`judge`], the rules that end an episode
//! or call the safety driver, typed in [`outcome`]), the episode record ([`record`]: the
//! `episodes.csv` row), the run directory ([`rundir`]: atomic episode files,
//! provenance, resume, merge), a protocol's towns ([`towns`]), the time a policy may
//! take ([`limits`]) and the thread a worker's episodes run on ([`host`]) and what
//! an episode did step by step ([`replay`]).

pub mod host;
pub mod judge;
pub mod limits;
pub mod outcome;
pub mod protocol;
pub mod record;
pub mod replay;
pub mod rundir;
pub mod runner;
pub mod select;
pub mod towns;
