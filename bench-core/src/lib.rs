//! bench-core: roadtest's simulator and evaluation engine, as a pipeline.
//!
//! 1. [`world`] — what a policy drives in, built once per town: the map (OpenDRIVE through
//!    `xodr`), the built-in towns, route sets, the static scene (props, ground texture),
//!    the rapier3d vehicle, other vehicles (traffic) and the sensor rig.
//! 2. [`contract`] — what a policy sees and returns: the observation contract's inputs,
//!    frames and encoders (the one boundary between the internal and the CARLA frame).
//! 3. [`episode`] — one episode in the loop: the environment, the monitor, the policy
//!    interface and the privileged expert.
//! 4. [`eval`] — protocols, the parallel runner and its judge, records, metrics with
//!    intervals that resample routes, the run's report and every file a run writes; gates,
//!    paired comparisons and the leaderboard over finished runs; replay records and the
//!    self-contained HTML report's markup.
//! 5. [`study`] — a grid of train-and-evaluate cells: the study file, its cells, and one
//!    results value over the finished cells with its sinks (CSV, charts, `report.md`,
//!    `report.html`).
//!
//! Beside them: the measurement kernels of `roadtest bench` ([`mod@bench`]), planar
//! geometry in the internal frame ([`geom`]), stable hashes and random streams
//! ([`seed`]), atomic files ([`fsutil`]) and pictures ([`viz`]: maps, charts, the frames
//! of an episode's video and their encoders, GIF in Rust and MP4/WebP through an ffmpeg
//! child process, the one program this crate runs).
//!
//! Must not touch: ONNX engines and policy files (the `policies` crate), training and
//! burn (the `training` crate), command-line parsing, progress bars and exit codes (the
//! `roadtest` binary). Nothing here prints.

#![deny(missing_docs)]

pub mod world;

pub mod contract;

pub mod episode;

pub mod eval;

pub mod study;

pub mod bench;

pub mod config;
pub mod fsutil;
pub mod geom;
pub mod seed;
pub mod viz;

/// The message of a caught panic (what `panic!` was given, where it was text): a policy
/// or an importer that panics fails its episode or its file, never the run.
pub fn panic_text(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".into())
}

#[cfg(test)]
mod testutil;

#[cfg(test)]
mod panic_tests {
    #[test]
    fn a_caught_panic_reads_as_its_message() {
        let text = std::panic::catch_unwind(|| panic!("by {}", "format")).unwrap_err();
        assert_eq!(super::panic_text(&*text), "by format");
        let text = std::panic::catch_unwind(|| std::panic::panic_any("literal")).unwrap_err();
        assert_eq!(super::panic_text(&*text), "literal");
        let text = std::panic::catch_unwind(|| std::panic::panic_any(7_u8)).unwrap_err();
        assert_eq!(super::panic_text(&*text), "no message");
    }
}
