//! Running episodes: one environment and one policy per worker, episodes in parallel
//! (rayon), each episode a pure function of (protocol, town, episode spec, policy), so
//! results are identical for any number of workers and any sharding.
//!
//! Recovery success (the seed's protocol): within `window_s` of the start and without a
//! collision, the vehicle reaches |e_y| < `e_y_tol_m` and |e_psi| < `e_psi_tol_deg`
//! relative to the route's lane and holds both for `hold_s`; time-to-recover is when that
//! held stretch began. Errors are measured against the lane the car was offset from.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::protocol::{EpisodeSpec, Kind, OnFailure, Protocol};
use super::record::EpisodeRecord;
use crate::contract;
use crate::env::{Env, EnvConfig, EpisodeStart};
use crate::geom::Pose2;
use crate::map::RoadMap;
use crate::monitor::RoutePath;
use crate::policy::Policy;
use crate::routes::{RouteCase, route_set};
use crate::sim::{PropKind, STEP_S, Scene, VehicleSpec};

/// Below this speed, a car on an unfinished route counts towards "stuck".
const STUCK_MPS: f64 = 0.5;

/// A town prepared for a protocol: its scene and route set.
pub struct Town {
    pub name: String,
    pub scene: Arc<Scene>,
    pub routes: Vec<RouteCase>,
    pub paths: Vec<Arc<RoutePath>>,
}

impl Town {
    /// Build the scene and the protocol's route set; an error if the map cannot offer
    /// `routes.per_town` routes of `routes.length_m`.
    pub fn new(name: &str, map: RoadMap, protocol: &Protocol) -> Result<Self, String> {
        let routes = route_set(&map, protocol.routes.per_town, protocol.routes.length_m);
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

/// Where an episode starts: the route's first pose, jittered as the seed's route
/// generator does (if the protocol says so), or offset for recovery.
pub fn start_pose(protocol: &Protocol, path: &RoutePath, spec: &EpisodeSpec) -> Pose2 {
    let base = path.pose_at(0.0);
    if let Some((dy, dpsi)) = spec.offset {
        return contract::recovery_start(&base, dy, dpsi);
    }
    if !protocol.perturb.start_jitter {
        return base;
    }
    use super::protocol::{JITTER_HEADING_DEG, JITTER_LATERAL_M, JITTER_LONGITUDINAL_M};
    let mut rng = ChaCha8Rng::seed_from_u64(episode_seed(spec) ^ 0x6a17);
    let dpsi = rng
        .random_range(-JITTER_HEADING_DEG..=JITTER_HEADING_DEG)
        .to_radians();
    let lateral = rng.random_range(-JITTER_LATERAL_M..=JITTER_LATERAL_M);
    let longitudinal = rng.random_range(-JITTER_LONGITUDINAL_M..=JITTER_LONGITUDINAL_M);
    Pose2 {
        position_m: base.from_local(longitudinal, lateral),
        heading_rad: base.heading_rad + dpsi,
    }
}

/// Run one episode to its end and record it.
pub fn run_episode(
    protocol: &Protocol,
    town: &Town,
    spec: &EpisodeSpec,
    policy: &mut dyn Policy,
    vehicle: &VehicleSpec,
) -> EpisodeRecord {
    let path = town.paths[spec.route].clone();
    let config = EnvConfig {
        inputs: policy.inputs(),
        history_k: policy.history_k(),
        vary_lighting: protocol.perturb.lighting,
        lidar_noise_std_m: protocol.perturb.lidar_noise_std_m,
        debug_waypoints: protocol.perturb.debug_waypoints,
        vehicle: vehicle.clone(),
    };
    let start = EpisodeStart {
        route: path.clone(),
        pose: start_pose(protocol, &path, spec),
        speed_mps: protocol.protocol.initial_speed_mps,
        seed: episode_seed(spec),
    };
    let mut env = Env::new(town.scene.clone(), config, &start);
    policy.reset(0);
    let mut rec = EpisodeRecord::new(protocol, spec, path.length_m());
    let steps = protocol.steps();
    let per_s = 1.0 / STEP_S;
    let fail = &protocol.failure;
    let (mut off_road_run, mut stuck_run) = (0usize, 0usize);
    let mut hold = 0usize;
    let mut hold_start_s = 0.0;
    let recovery = protocol
        .recovery
        .as_ref()
        .filter(|_| protocol.protocol.kind == Kind::Recovery);
    let mut outcome: Option<&'static str> = None;
    let mut collisions_by_kind = [0u64; 4];
    for t in 0..steps {
        let actions = match policy.act(&[env.observation()]) {
            Ok(a) => a,
            Err(e) => {
                rec.failure_reason = e.to_string();
                outcome = Some("policy-failure");
                break;
            }
        };
        let Some(action) = actions.first().copied().filter(|_| actions.len() == 1) else {
            rec.failure_reason = format!(
                "the policy returned {} actions for a batch of 1",
                actions.len()
            );
            outcome = Some("policy-failure");
            break;
        };
        if !action.is_finite() {
            rec.failure_reason = format!(
                "the policy returned a non-finite action (throttle {}, brake {}, steer {})",
                action.throttle, action.brake, action.steer
            );
            outcome = Some("policy-failure");
            break;
        }
        let step = env.step(&action);
        for &(_, kind) in &step.collisions {
            collisions_by_kind[kind_slot(kind)] += 1;
        }
        let elapsed_s = (t + 1) as f64 * STEP_S;
        if let Some(r) = recovery {
            if !step.collisions.is_empty() {
                outcome = Some("collision");
                break;
            }
            let ok = step.route_e_y_m.abs() < r.e_y_tol_m
                && step.route_e_psi_rad.abs() < r.e_psi_tol_deg.to_radians();
            if ok {
                if hold == 0 {
                    hold_start_s = t as f64 * STEP_S;
                    if hold_start_s > r.window_s + 1e-9 {
                        outcome = Some("not-recovered");
                        break;
                    }
                }
                hold += 1;
                if hold as f64 >= r.hold_s * per_s - 1e-9 {
                    rec.recovered = Some(true);
                    rec.time_to_recover_s = Some(hold_start_s);
                    outcome = Some("recovered");
                    break;
                }
            } else {
                hold = 0;
                if elapsed_s > r.window_s + 1e-9 {
                    outcome = Some("not-recovered");
                    break;
                }
            }
            continue;
        }
        if env.monitor().route_done() {
            outcome = Some("completed");
            break;
        }
        off_road_run = if step.on_driving_lane {
            0
        } else {
            off_road_run + 1
        };
        stuck_run = if step.speed_mps < STUCK_MPS {
            stuck_run + 1
        } else {
            0
        };
        let failure = if !step.collisions.is_empty() {
            Some("collision")
        } else if off_road_run as f64 > fail.off_road_s * per_s {
            Some("off-road")
        } else if stuck_run as f64 > fail.stuck_s * per_s {
            Some("stuck")
        } else if step.route_e_y_m.abs() > fail.deviation_m {
            Some("deviation")
        } else {
            None
        };
        if let Some(kind) = failure {
            match protocol.protocol.on_failure {
                OnFailure::Terminate => {
                    outcome = Some(kind);
                    break;
                }
                OnFailure::Intervene => {
                    rec.interventions += 1;
                    let cause = ["collision", "off-road", "stuck", "deviation"]
                        .iter()
                        .position(|c| *c == kind)
                        .expect("a failure kind");
                    rec.interventions_by_cause[cause] += 1;
                    let back = path.pose_at(env.monitor().progress_m);
                    env.intervene(&back, 0.0);
                    policy.reset(0);
                    off_road_run = 0;
                    stuck_run = 0;
                }
            }
        }
    }
    if recovery.is_some() && rec.recovered.is_none() {
        rec.recovered = Some(false);
    }
    let m = env.monitor();
    rec.outcome = outcome
        .unwrap_or(if recovery.is_some() {
            "not-recovered"
        } else {
            "timeout"
        })
        .to_string();
    rec.steps = m.steps;
    // A completed route counts whole: "done" is declared ROUTE_DONE_M before its end.
    rec.progress_m = if rec.outcome == "completed" {
        path.length_m()
    } else {
        m.progress_m.min(path.length_m())
    };
    rec.distance_m = m.distance_m;
    rec.collisions = collisions_by_kind;
    rec.off_road_events = m.off_road_events as u64;
    rec
}

fn kind_slot(kind: PropKind) -> usize {
    match kind {
        PropKind::Building => 0,
        PropKind::Wall => 1,
        PropKind::Pole => 2,
        PropKind::Tree => 3,
    }
}

/// Makes one policy per worker; an error message if it cannot.
pub type PolicyFactory<'a> = dyn Fn() -> Result<Box<dyn Policy>, String> + Sync + 'a;

/// Run `specs` on `jobs` worker threads; `on_done` receives every finished episode (in
/// completion order, from any worker). Stops at the first error `on_done` returns.
pub fn run_all(
    protocol: &Protocol,
    towns: &[Town],
    specs: &[EpisodeSpec],
    jobs: usize,
    make_policy: &PolicyFactory,
    vehicle: &VehicleSpec,
    on_done: &(dyn Fn(EpisodeRecord) -> Result<(), String> + Sync),
) -> Result<(), String> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| format!("cannot start {jobs} worker threads: {e}"))?;
    pool.install(|| {
        specs
            .par_iter()
            .with_max_len(1)
            .try_for_each_init(make_policy, |policy, spec| {
                let policy = policy.as_mut().map_err(|e| e.clone())?;
                let town = towns.iter().find(|t| t.name == spec.town).ok_or_else(|| {
                    format!(
                        "episode {}: town {} was not prepared",
                        spec.index, spec.town
                    )
                })?;
                on_done(run_episode(protocol, town, spec, policy.as_mut(), vehicle))
            })
    })
}
