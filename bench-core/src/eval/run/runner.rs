//! Running episodes: one environment and one policy per worker, episodes in parallel
//! (rayon), each episode a pure function of (protocol, town, episode spec, policy), so
//! results are identical for any number of workers and any sharding. The rules that end
//! an episode are the [`Judge`]'s.

use super::host::{Host, Watch};
use super::limits::PolicyClock;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::judge::{Judge, Verdict};
use super::outcome::{CollisionKind, Outcome};
use super::protocol::{EpisodeSpec, Protocol};
use super::record::EpisodeRecord;
use super::replay::{Attached, CAR_EVERY, Replay, ReplayStep, event};
use crate::contract;
use crate::episode::env::{Env, EnvConfig, EpisodeStart, StartPerturbation};
use crate::episode::monitor::Monitor;
use crate::episode::policy::{Action, Observation, Policy};
use crate::geom::Pose2;
use crate::panic_text;
use crate::world::map::RoadMap;
use crate::world::map::RoutePath;
use crate::world::routes::{RouteCase, free_drive_set, recovery_set, route_set};
use crate::world::scene::Scene;
use crate::world::sim::{Striker, VehicleSpec};

/// A town prepared for a protocol: its scene and route set.
#[derive(Clone)]
pub struct Town {
    /// Its name.
    pub name: String,
    /// Its scene.
    pub scene: Arc<Scene>,
    /// The protocol's routes on it.
    pub routes: Vec<RouteCase>,
    /// The routes as polylines.
    pub paths: Vec<Arc<RoutePath>>,
}

impl Town {
    /// Build the scene and the protocol's route set; an error if the map cannot offer
    /// `routes.per_town` routes of `routes.length_m`.
    pub fn new(name: &str, map: RoadMap, protocol: &Protocol) -> Result<Self, String> {
        let (count, length_m) = (protocol.routes.per_town, protocol.routes.length_m);
        let routes = if protocol.is_free_drive() {
            free_drive_set(&map, count, length_m)
        } else if protocol.recovery().is_some() {
            recovery_set(&map, count, length_m)
        } else {
            route_set(&map, count, length_m)
        };
        if routes.len() < protocol.routes.per_town {
            return Err(format!(
                "{name}: only {} of the {} routes of {} m the protocol asks for exist on this map",
                routes.len(),
                protocol.routes.per_town,
                protocol.routes.length_m
            ));
        }
        let paths = routes
            .iter()
            .map(|c| Arc::new(RoutePath::new(&map, &c.route)))
            .collect();
        Ok(Self {
            name: name.to_string(),
            scene: Arc::new(Scene::new(map)),
            routes,
            paths,
        })
    }
}

/// The episode's own seed: a hash of what identifies it, never of where it runs.
pub fn episode_seed(spec: &EpisodeSpec) -> u64 {
    let (dy, dpsi) = spec.offset.unwrap_or((0.0, 0.0));
    let key = format!(
        "{}|{}|{}|{}|{}",
        spec.town,
        spec.route,
        spec.seed,
        dy.to_bits(),
        dpsi.to_bits()
    );
    crate::seed::fnv1a(key.as_bytes())
}

/// Where an episode starts: the route's first pose, jittered as the paper's route
/// generator does (if the protocol says so), or offset for recovery.
pub fn start_pose(protocol: &Protocol, path: &RoutePath, spec: &EpisodeSpec) -> Pose2 {
    let base = path.pose_at(0.0);
    if let Some((dy, dpsi)) = spec.offset {
        return contract::recovery_start(&base, dy, dpsi);
    }
    if !protocol.perturb.start_jitter {
        return base;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(episode_seed(spec) ^ 0x6a17);
    StartPerturbation::draw(&mut rng).apply(&base)
}

/// The policy's action for `observation`, or why it has none: an error, a panic, the
/// wrong number of actions, or a value that is not finite. A policy's failure ends its
/// episode, never the run.
fn next_action(policy: &mut dyn Policy, observation: &Observation) -> Result<Action, String> {
    let acted =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| policy.act(&[observation])));
    let actions = match acted {
        Ok(result) => result.map_err(|e| e.to_string())?,
        Err(panic) => return Err(format!("the policy panicked: {}", panic_text(&*panic))),
    };
    let [action] = actions[..] else {
        return Err(format!(
            "the policy returned {} actions for a batch of 1",
            actions.len()
        ));
    };
    if !action.is_finite() {
        return Err(format!(
            "the policy returned a non-finite action (throttle {}, brake {}, steer {})",
            action.throttle, action.brake, action.steer
        ));
    }
    Ok(action)
}

/// The environment of one episode, started where the protocol says.
fn episode_env(
    protocol: &Protocol,
    town: &Town,
    spec: &EpisodeSpec,
    policy: &dyn Policy,
    vehicle: &VehicleSpec,
) -> Env {
    let path = town.paths[spec.route].clone();
    let config = EnvConfig {
        inputs: policy.inputs(),
        history_k: policy.history_k(),
        vary_lighting: protocol.perturb.lighting,
        lidar_noise_std_m: protocol.perturb.lidar_noise_std_m,
        debug_waypoints: protocol.perturb.debug_waypoints,
        route_context: protocol.perturb.route_context(),
        route_known: !protocol.is_free_drive(),
        vehicle: vehicle.clone(),
        traffic: protocol
            .traffic
            .as_ref()
            .map(|t| t.config(town.scene.map.driving_length_m())),
        full_camera_image: false,
    };
    let start = EpisodeStart {
        pose: start_pose(protocol, &path, spec),
        route: path,
        speed_mps: protocol.protocol.initial_speed_mps,
        seed: episode_seed(spec),
    };
    Env::new(town.scene.clone(), config, &start)
}

/// Run one episode to its end and record it.
pub fn run_episode(
    protocol: &Protocol,
    town: &Town,
    spec: &EpisodeSpec,
    policy: &mut dyn Policy,
    vehicle: &VehicleSpec,
) -> EpisodeRecord {
    run_episode_watched(protocol, town, spec, policy, vehicle, None).0
}

/// [`run_episode`], with the policy's time in it. A step over the protocol's step limit,
/// or an episode whose policy time passes its episode limit, ends as a policy failure
/// naming the limit. With a `watch`, each policy call leaves the record the episode
/// would have if the call never returned ([`Host`] reads it).
pub fn run_episode_watched(
    protocol: &Protocol,
    town: &Town,
    spec: &EpisodeSpec,
    policy: &mut dyn Policy,
    vehicle: &VehicleSpec,
    watch: Option<&Watch>,
) -> (EpisodeRecord, Duration) {
    drive_episode(protocol, town, spec, policy, vehicle, watch, &mut |_, _| {})
}

/// [`run_episode`], with `tap` shown the environment after every step, beside the step's
/// replay record (what `roadtest replay --video` films). The episode is the one
/// [`run_episode`] drives: the tap sees, it does not touch.
pub fn run_episode_filmed(
    protocol: &Protocol,
    town: &Town,
    spec: &EpisodeSpec,
    policy: &mut dyn Policy,
    vehicle: &VehicleSpec,
    tap: &mut dyn FnMut(&Env, &ReplayStep),
) -> EpisodeRecord {
    drive_episode(protocol, town, spec, policy, vehicle, None, tap).0
}

fn drive_episode(
    protocol: &Protocol,
    town: &Town,
    spec: &EpisodeSpec,
    policy: &mut dyn Policy,
    vehicle: &VehicleSpec,
    watch: Option<&Watch>,
    tap: &mut dyn FnMut(&Env, &ReplayStep),
) -> (EpisodeRecord, Duration) {
    let mut clock = PolicyClock::new(&protocol.limits);
    let mut env = episode_env(protocol, town, spec, policy, vehicle);
    policy.start_episode(episode_seed(spec));
    policy.reset(0);
    let mut rec = EpisodeRecord::new(protocol, spec, env.monitor().path().length_m());
    let mut judge = Judge::new(protocol);
    let mut outcome = None;
    let mut replay = Replay::default();
    for t in 0..protocol.steps() {
        if let Some(w) = watch {
            let mut failed_now = rec.clone();
            failed_now.outcome = Outcome::PolicyFailure;
            record_measurements(&mut failed_now, &judge, env.monitor());
            w.arm(failed_now);
        }
        let (acted, over) = clock.time(|| next_action(policy, env.observation()));
        if let Some(w) = watch {
            w.disarm();
        }
        let action = match acted.and_then(|a| over.map_or(Ok(a), Err)) {
            Ok(a) => a,
            Err(reason) => {
                rec.failure_reason = reason;
                outcome = Some(Outcome::PolicyFailure);
                break;
            }
        };
        if action != action.clipped() {
            rec.clamped_steps += 1;
        }
        let step = env.step(&action);
        for &(_, kind) in &step.collisions {
            *rec.collisions_with(CollisionKind::from(kind)) += 1;
        }
        for c in &step.vehicle_collisions {
            match c.striker {
                Striker::Ego => rec.collisions_vehicle_ego_into += 1,
                Striker::Car => rec.collisions_vehicle_into_ego += 1,
            }
        }
        let verdict = judge.judge(t, &step, env.monitor().route_done());
        let kept = replay_step(t, &env, &step, &action, &verdict);
        tap(&env, &kept);
        replay.steps.push(kept);
        match verdict {
            Verdict::Continue => {}
            Verdict::End(o) => {
                outcome = Some(o);
                break;
            }
            Verdict::Intervene(cause) => {
                if rec.first_intervention.is_none() {
                    // Where a CARLA route would have ended: before the car is put back.
                    rec.first_intervention = Some(cause);
                    rec.progress_unassisted_m = progress_m(&rec, &judge, env.monitor());
                    rec.collisions_unassisted = rec.static_collisions_so_far();
                    rec.collisions_vehicle_unassisted = rec.vehicle_collisions_so_far();
                }
                *rec.interventions_after(cause) += 1;
                if protocol.is_free_drive() {
                    env.intervene_on_lane();
                } else {
                    env.intervene_on_route();
                }
                policy.reset(0);
            }
        }
    }
    rec.outcome = outcome.unwrap_or(judge.at_time_limit());
    record_measurements(&mut rec, &judge, env.monitor());
    rec.replay = Attached(Some(Arc::new(replay)));
    (rec, clock.spent())
}

/// The replay step of a step just simulated: where the ego and the cars are, the action
/// that acted and what the step and the judge's verdict on it say.
fn replay_step(
    t: usize,
    env: &Env,
    step: &crate::episode::monitor::MonitorStep,
    action: &Action,
    verdict: &Verdict,
) -> ReplayStep {
    let state = env.state();
    let mut events = 0;
    for (hit, bit) in [
        (!step.collisions.is_empty(), event::PROP_CONTACT),
        (!step.vehicle_collisions.is_empty(), event::VEHICLE_CONTACT),
        (step.left_road, event::LEFT_ROAD),
        (
            matches!(verdict, Verdict::Intervene(_)),
            event::INTERVENTION,
        ),
    ] {
        if hit {
            events |= bit;
        }
    }
    let cars = env.traffic().map_or(&[][..], |t| t.cars());
    ReplayStep::new(
        state.pose,
        state.speed_mps,
        action.clipped(),
        events,
        cars.iter().map(|c| c.pose),
        t.is_multiple_of(CAR_EVERY),
    )
}

/// Progress so far: the odometer in free drive, else arc length along the route (the
/// whole route once completed: "done" is declared ROUTE_DONE_M before its end).
fn progress_m(rec: &EpisodeRecord, judge: &Judge, m: &Monitor) -> f64 {
    let length_m = m.path().length_m();
    if judge.is_free_drive() {
        m.distance_m
    } else if rec.outcome == Outcome::Completed {
        length_m
    } else {
        m.progress_m.min(length_m)
    }
}

/// Fill in what the monitor and the judge measured over the episode.
fn record_measurements(rec: &mut EpisodeRecord, judge: &Judge, m: &Monitor) {
    if judge.is_free_drive() {
        // No route to complete: the "route" is what the odometer says was driven.
        rec.route_length_m = m.distance_m;
    }
    rec.steps = m.steps;
    rec.progress_m = progress_m(rec, judge, m);
    if rec.first_intervention.is_none() {
        rec.progress_unassisted_m = rec.progress_m;
        rec.collisions_unassisted = rec.static_collisions_so_far();
        rec.collisions_vehicle_unassisted = rec.vehicle_collisions_so_far();
    }
    rec.distance_km = m.distance_m / 1000.0;
    rec.off_road_events = m.off_road_events as u64;
    rec.off_road_m = Some(m.off_road_m);
    rec.recovered = judge
        .is_recovery()
        .then_some(rec.outcome == Outcome::Recovered);
    rec.time_to_recover_s = judge.time_to_recover_s();
    rec.finish();
}

/// One episode for a worker's host thread, owned (the thread outlives any borrow).
struct Job {
    protocol: Arc<Protocol>,
    town: Arc<Town>,
    spec: EpisodeSpec,
    vehicle: Arc<VehicleSpec>,
}

/// How a host drives a [`Job`].
fn drive(job: &Job, policy: &mut dyn Policy, watch: &Watch) -> (EpisodeRecord, Duration) {
    run_episode_watched(
        &job.protocol,
        &job.town,
        &job.spec,
        policy,
        &job.vehicle,
        Some(watch),
    )
}

/// Makes one policy per worker; an error message if it cannot.
pub type PolicyFactory<'a> = dyn Fn() -> Result<Box<dyn Policy>, String> + Sync + 'a;

/// The policy's time over a run: what tells a slow policy from the simulator.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PolicyTime {
    /// Seconds in the policy, all episodes together.
    pub seconds: f64,
    /// Steps it was asked for.
    pub steps: u64,
}

impl PolicyTime {
    /// Mean milliseconds per step (0 with no steps).
    pub fn ms_per_step(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            1e3 * self.seconds / self.steps as f64
        }
    }
}

/// Run `specs` on `jobs` worker threads; `on_done` receives every finished episode (in
/// completion order, from any worker). Stops at the first error `on_done` returns.
///
/// Each worker makes its policy once and keeps it for all its episodes (`reset` starts
/// each one): loading means parsing and optimising the model, which cost as much as a
/// short episode when it was done per episode. A policy that failed an episode (an
/// error, a panic, a non-finite action, a step over the time limit) is dropped and made
/// anew, so no state it was left in reaches another episode. Each worker's episodes run
/// on a thread of its own ([`Host`]), so that a policy call that never returns ends its
/// episode at the protocol's step limit rather than hanging the run.
pub fn run_all(
    protocol: &Protocol,
    towns: &[Town],
    specs: &[EpisodeSpec],
    jobs: usize,
    make_policy: &PolicyFactory,
    vehicle: &VehicleSpec,
    on_done: &(dyn Fn(EpisodeRecord) -> Result<(), String> + Sync),
) -> Result<PolicyTime, String> {
    let jobs = jobs.max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| format!("cannot start {jobs} worker threads: {e}"))?;
    // One policy (on its host thread) per worker thread, kept between its episodes.
    let slots: Vec<Mutex<Option<Host<Job>>>> = (0..jobs).map(|_| Mutex::new(None)).collect();
    let shared_protocol = Arc::new(protocol.clone());
    let shared_vehicle = Arc::new(vehicle.clone());
    let shared_towns: Vec<Arc<Town>> = towns.iter().cloned().map(Arc::new).collect();
    // Episodes left per town: a town's ground texture is let go after its last one
    // (episodes come town by town, so a run holds about one texture per worker).
    let left: Vec<AtomicUsize> = towns
        .iter()
        .map(|t| AtomicUsize::new(specs.iter().filter(|s| s.town == t.name).count()))
        .collect();
    let time = Mutex::new(PolicyTime::default());
    pool.install(|| {
        specs.par_iter().with_max_len(1).try_for_each(|spec| {
            let t = towns
                .iter()
                .position(|t| t.name == spec.town)
                .ok_or_else(|| {
                    format!(
                        "episode {}: town {} was not prepared",
                        spec.index, spec.town
                    )
                })?;
            let town = &towns[t];
            // Taken out for the episode, not held locked: should anything inside an
            // episode wait on this pool, rayon may run another episode on the same thread
            // meanwhile, which then finds the slot empty and makes its own policy.
            let worker = rayon::current_thread_index().unwrap_or(0) % jobs;
            let taken = slots[worker]
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .take();
            let host = match taken {
                Some(h) => h,
                None => Host::new(make_policy()?, drive)
                    .map_err(|e| format!("cannot start an episode thread: {e}"))?,
            };
            let job = Job {
                protocol: shared_protocol.clone(),
                town: shared_towns[t].clone(),
                spec: spec.clone(),
                vehicle: shared_vehicle.clone(),
            };
            let what = format!("episode {} ({})", spec.index, spec.town);
            let hosted = host.run(job, protocol.limits.step(), &what)?;
            let rec = hosted.record;
            {
                let mut t = time.lock().unwrap_or_else(|p| p.into_inner());
                t.seconds += hosted.policy_time.as_secs_f64();
                t.steps += rec.steps;
            }
            // Not after a policy failure (an abandoned host's included): no state the
            // policy was left in reaches another episode.
            if rec.outcome != Outcome::PolicyFailure {
                *slots[worker].lock().unwrap_or_else(|p| p.into_inner()) = Some(host);
            }
            if left[t].fetch_sub(1, Ordering::AcqRel) == 1 {
                town.scene.release_ground();
            }
            on_done(rec)
        })
    })?;
    Ok(time.into_inner().unwrap_or_else(|p| p.into_inner()))
}
