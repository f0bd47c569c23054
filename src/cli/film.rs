//! Filming an episode of a run: the episode is made again here from the run's identity
//! (as `replay --check` makes it) with the video's own camera beside the policy's, and
//! each step's replay record is compared with the kept one, so a video says whether it
//! shows exactly the recorded drive. Used by `replay --video` and `report`.

use std::ops::Range;
use std::time::Instant;

use anyhow::{Result, bail};
use bench_core::eval::EpisodeRecord;
use bench_core::eval::run::replay::{Replay, ReplayStep};
use bench_core::viz::film::{self, Filmer, Scenery, Shot};
use bench_core::viz::video::{VideoKind, VideoWriter};
use bench_core::world::sensors::{Camera, Lidar};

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

/// The words heading each frame of episode `rec` of `run`.
pub(super) fn title(run: &std::path::Path, rec: &EpisodeRecord, plan: &Plan) -> String {
    let name = run.file_name().map_or_else(
        || run.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    format!(
        "{name} · episode {} · {} · {} · {}",
        rec.index, rec.town, plan.id.policy_name, rec.outcome
    )
}

/// The steps a report films of an episode of `steps` steps: all of a minute or less; else
/// the minute around the first event the kept record shows (45 s before it, 15 s after),
/// or the last minute.
pub(super) fn report_window(steps: usize, recorded: Option<&Replay>) -> Range<usize> {
    let minute = (60.0 / bench_core::world::sim::STEP_S) as usize;
    if steps <= minute {
        return 0..steps;
    }
    let first_event = recorded.and_then(|r| r.steps.iter().position(|s| s.events != 0));
    let end = first_event.map_or(steps, |t| (t + minute / 4).min(steps));
    let start = end.saturating_sub(minute);
    start..(start + minute).min(steps)
}

/// Film the steps `window` of episode `index` of the run `plan` re-makes, as `kind`
/// (the path and the events of every step drawn, frames only inside the window); `title`
/// heads each frame.
pub(super) fn film(
    plan: &Plan,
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
    let town = plan.town(&spec.town)?;
    let mut policy = plan.make_policy().map_err(BadInput)?;
    let props: Vec<_> = town
        .scene
        .props
        .iter()
        .map(|p| p.boxes[0].corners())
        .collect();
    let steps_hint = recorded.map_or(plan.protocol.steps(), |r| r.steps.len());
    let mut filmer = Filmer::new(&Scenery {
        map: &town.scene.map,
        route: &town.paths[spec.route].points,
        props,
        title,
        total_steps: steps_hint,
        ego_half_m: (0.5 * plan.vehicle.length_m, 0.5 * plan.vehicle.width_m),
    })?;
    let mut writer =
        VideoWriter::new(kind, film::WIDTH_PX as usize, film::HEIGHT_PX as usize, FPS)?;
    let (mut camera, mut lidar) = (
        Camera::new(bench_core::contract::CAMERA_RENDER_PX),
        Lidar::new(0.0, 0),
    );
    let every = (1.0 / (FPS as f64 * bench_core::world::sim::STEP_S))
        .round()
        .max(1.0) as usize;
    let mut made: Vec<ReplayStep> = Vec::new();
    let mut frames = 0;
    let mut failed = None;
    let mut tap = |env: &bench_core::episode::env::Env, step: &ReplayStep| {
        let t = made.len();
        made.push(step.clone());
        filmer.remember(t, &step.pose, step.events);
        if failed.is_some() || !window.contains(&t) || !(t + 1).is_multiple_of(every) {
            return;
        }
        let (rgb, bev) = env.film(&mut camera, &mut lidar);
        let cars: Vec<_> = env
            .traffic()
            .map(|t| t.boxes().iter().map(|b| b.corners()).collect())
            .unwrap_or_default();
        let frame = filmer.frame(&Shot {
            step: t,
            time_s: (t + 1) as f64 * bench_core::world::sim::STEP_S,
            rgb_224: &rgb,
            bev: &bev,
            pose: step.pose,
            speed_mps: step.speed_mps,
            action: step.action,
            cars: &cars,
        });
        match writer.push(&frame) {
            Ok(()) => frames += 1,
            Err(e) => failed = Some(e),
        }
    };
    bench_core::eval::run::runner::run_episode_filmed(
        &plan.protocol,
        &town,
        spec,
        policy.as_mut(),
        &plan.vehicle,
        &mut tap,
    );
    if let Some(e) = failed {
        return Err(e.into());
    }
    let bytes = writer.finish()?;
    let again = Replay { steps: made };
    let steps = again.steps.len();
    Ok(Filmed {
        bytes,
        frames,
        steps,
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
