//! Filming an episode of a run: the episode is made again here from the run's identity
//! (as `replay --check` makes it) with the video's own camera beside the policy's, and
//! each step's replay record is compared with the kept one, so a video says whether it
//! shows exactly the recorded drive. Used by `replay --video` and `report`.

use std::ops::Range;
use std::time::Instant;

use anyhow::{Result, bail};
use bench_core::episode::env::Env;
use bench_core::eval::EpisodeRecord;
use bench_core::eval::Town;
use bench_core::eval::run::replay::{Replay, ReplayStep};
use bench_core::viz::film::{self, Filmer, Scenery, Shot};
use bench_core::viz::video::{VideoKind, VideoWriter};
use bench_core::world::sensors::{Camera, Lidar};
use bench_core::world::sim::STEP_S;

use super::BadInput;
use super::evaluate::Plan;

/// Frames a second: every other 50 ms step, so a video plays in real time.
pub(super) const FPS: u32 = 10;

/// A filmed episode.
pub(super) struct Filmed {
    /// The video file's bytes.
    pub(super) bytes: Vec<u8>,
    pub(super) frames: usize,
    pub(super) steps: usize,
    /// Seconds to drive, draw and encode it.
    pub(super) secs: f64,
    /// Against the kept record: `None` without one, else the first differing step or
    /// `Some(None)` when every step is exact.
    pub(super) against_record: Option<Option<usize>>,
}

impl Filmed {
    /// One line about how the film compares with the kept record.
    pub(super) fn record_words(&self) -> String {
        match self.against_record {
            None => "no replay was kept to compare with".into(),
            Some(None) => format!("all {} steps exactly as the kept replay", self.steps),
            Some(Some(t)) => format!("differs from the kept replay from step {t}"),
        }
    }
}

/// A run's name: its folder's.
pub(super) fn run_name(run: &std::path::Path) -> String {
    run.file_name().map_or_else(
        || run.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// The words heading each frame of episode `rec` of `run`.
pub(super) fn title(run: &std::path::Path, rec: &EpisodeRecord, plan: &Plan) -> String {
    format!(
        "{} · episode {} · {} · {} · {}",
        run_name(run),
        rec.index,
        rec.town,
        plan.id.policy_name,
        rec.outcome
    )
}

/// The steps a report films of an episode of `steps` steps: all of a minute or less; else
/// the minute around the first event the kept record shows (45 s before it, 15 s after),
/// or the last minute.
pub(super) fn report_window(steps: usize, recorded: Option<&Replay>) -> Range<usize> {
    let minute = (60.0 / STEP_S) as usize;
    if steps <= minute {
        return 0..steps;
    }
    let first_event = recorded.and_then(|r| r.steps.iter().position(|s| s.events != 0));
    let end = first_event.map_or(steps, |t| (t + minute / 4).min(steps));
    let start = end.saturating_sub(minute);
    start..(start + minute).min(steps)
}

/// The frames of one episode as they are made, into one video: the map and the path of
/// every step, a frame every other step inside the window (`replay --video`, `report`,
/// `bench video`).
pub(super) struct Reel {
    filmer: Filmer,
    /// None: frames are drawn and dropped (what `bench video` measures drawing with).
    writer: Option<VideoWriter>,
    camera: Camera,
    lidar: Lidar,
    frames: usize,
    failed: Option<bench_core::viz::video::VideoError>,
}

impl Reel {
    /// A reel of `scenery`, encoded as `kind` (None: not encoded).
    pub(super) fn new(scenery: &Scenery, kind: Option<VideoKind>) -> Result<Self> {
        let (w, h) = (film::WIDTH_PX as usize, film::HEIGHT_PX as usize);
        Ok(Self {
            filmer: Filmer::new(scenery)?,
            writer: kind.map(|k| VideoWriter::new(k, w, h, FPS)).transpose()?,
            camera: Camera::new(bench_core::contract::CAMERA_RENDER_PX),
            lidar: Lidar::new(0.0, 0),
            frames: 0,
            failed: None,
        })
    }

    /// Step `t` (0-based) of the episode has just been simulated into `env`, as `step`
    /// says; a frame of it is made when `t` is inside `window` and on a frame's step.
    pub(super) fn step(&mut self, env: &Env, t: usize, step: &ReplayStep, window: &Range<usize>) {
        self.filmer.remember(t, &step.pose, step.events);
        let every = (1.0 / (FPS as f64 * STEP_S)).round().max(1.0) as usize;
        if self.failed.is_some() || !window.contains(&t) || !(t + 1).is_multiple_of(every) {
            return;
        }
        let (rgb, bev) = env.film(&mut self.camera, &mut self.lidar);
        let cars: Vec<_> = env
            .traffic()
            .map(|t| t.boxes().iter().map(|b| b.corners()).collect())
            .unwrap_or_default();
        let frame = self.filmer.frame(&Shot {
            step: t,
            time_s: (t + 1) as f64 * STEP_S,
            rgb_224: &rgb,
            bev: &bev,
            pose: step.pose,
            speed_mps: step.speed_mps,
            action: step.action,
            cars: &cars,
        });
        match self.writer.as_mut().map(|w| w.push(&frame)) {
            Some(Err(e)) => self.failed = Some(e),
            _ => self.frames += 1,
        }
    }

    /// The video's bytes (empty when not encoded) and its frames.
    pub(super) fn finish(self) -> Result<(Vec<u8>, usize)> {
        if let Some(e) = self.failed {
            return Err(e.into());
        }
        let bytes = match self.writer {
            Some(w) => w.finish()?,
            None => Vec::new(),
        };
        Ok((bytes, self.frames))
    }
}

/// Film the steps `window` of episode `index` of the run `plan` re-makes, in `town` (one
/// of the run's, built by [`Plan::town`]), as `kind` (the path and the events of every
/// step drawn, frames only inside the window); `title` heads each frame.
pub(super) fn film(
    plan: &Plan,
    town: &Town,
    index: usize,
    kind: VideoKind,
    title: String,
    recorded: Option<&Replay>,
    window: Range<usize>,
) -> Result<Filmed> {
    let started = Instant::now();
    let Some(spec) = plan.all_specs.iter().find(|s| s.index == index) else {
        bail!(BadInput(format!(
            "the run has no episode {index} (it has {})",
            plan.all_specs.len()
        )));
    };
    let mut policy = plan.make_policy().map_err(BadInput)?;
    let props: Vec<_> = town
        .scene
        .props
        .iter()
        .map(|p| p.boxes[0].corners())
        .collect();
    let mut reel = Reel::new(
        &Scenery {
            map: &town.scene.map,
            route: &town.paths[spec.route].points,
            props,
            title,
            total_steps: recorded.map_or(plan.protocol.steps(), |r| r.steps.len()),
            ego_half_m: (0.5 * plan.vehicle.length_m, 0.5 * plan.vehicle.width_m),
        },
        Some(kind),
    )?;
    let mut t = 0;
    let rec = bench_core::eval::run::runner::run_episode_filmed(
        &plan.protocol,
        town,
        spec,
        policy.as_mut(),
        &plan.vehicle,
        &mut |env, step| {
            reel.step(env, t, step, &window);
            t += 1;
        },
    );
    let (bytes, frames) = reel.finish()?;
    // The runner keeps the episode's replay record itself: the one to compare.
    let again = rec
        .replay
        .0
        .expect("the runner keeps every episode's replay");
    Ok(Filmed {
        bytes,
        frames,
        steps: again.steps.len(),
        secs: started.elapsed().as_secs_f64(),
        against_record: recorded.map(|r| r.first_difference(&again)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bench_core::episode::policy::Action;
    use bench_core::geom::Pose2;

    fn record(steps: usize, event_at: Option<usize>) -> Replay {
        let step = |t: usize| {
            let events = u8::from(Some(t) == event_at);
            ReplayStep::new(
                Pose2::new(0.0, 0.0, 0.0),
                0.0,
                Action::default(),
                events,
                std::iter::empty(),
                false,
            )
        };
        Replay {
            steps: (0..steps).map(step).collect(),
        }
    }

    #[test]
    fn a_report_films_the_minute_around_the_first_event() {
        assert_eq!(report_window(800, None), 0..800);
        assert_eq!(report_window(6000, None), 4800..6000);
        let r = record(6000, Some(3000));
        assert_eq!(report_window(6000, Some(&r)), 2100..3300);
        let early = record(6000, Some(100));
        assert_eq!(report_window(6000, Some(&early)), 0..1200);
        let late = record(6000, Some(5990));
        assert_eq!(report_window(6000, Some(&late)), 4800..6000);
    }
}
