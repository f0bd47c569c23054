//! Protocol validation and the runner's episode logic on the hand-computable grid town.

use super::*;
use crate::episode::policy::{Action, Inputs, Observation, Policy, PolicyError};
use crate::world::sim::VehicleSpec;

pub(super) const ROUTES: &str = r#"
[protocol]
name = "t"
kind = "routes"
towns = ["t"]
seeds = [0, 1]
episode_s = 20.0
initial_speed_mps = 0.0
on_failure = "intervene"
[routes]
per_town = 2
length_m = 100.0
"#;

pub(super) const RECOVERY: &str = r#"
[protocol]
name = "r"
kind = "recovery"
towns = ["t"]
seeds = [0]
episode_s = 6.0
initial_speed_mps = 8.05
on_failure = "terminate"
[routes]
per_town = 1
length_m = 80.0
[recovery]
dy_m = [-2.0, 3.0]
dpsi_deg = [0.0, 30.0]
window_s = 5.0
hold_s = 1.0
e_y_tol_m = 0.5
e_psi_tol_deg = 5.0
"#;

fn err(text: &str) -> String {
    Protocol::from_toml("p.toml", text).unwrap_err().to_string()
}

#[test]
fn protocol_errors_name_the_file_and_the_key() {
    assert!(Protocol::from_toml("p.toml", ROUTES).is_ok());
    let e = err(&ROUTES.replace("[routes]", "colour = 1\n[routes]"));
    assert!(
        e.starts_with("p.toml") && e.contains("unknown field `colour`"),
        "{e}"
    );
    let e = err(&ROUTES.replace("seeds = [0, 1]", "seeds = [3, 3]"));
    assert!(e.contains("protocol.seeds") && e.contains("twice"), "{e}");
    let e = err(&ROUTES.replace("episode_s = 20.0", "episode_s = -1.0"));
    assert!(e.contains("protocol.episode_s"), "{e}");
    let e = err(&ROUTES.replace("per_town = 2", "per_town = 0"));
    assert!(e.contains("routes.per_town"), "{e}");
    let e = err(&format!(
        "{ROUTES}\n[recovery]\ndy_m=[1.0]\ndpsi_deg=[0.0]\nwindow_s=5.0\nhold_s=1.0\ne_y_tol_m=0.5\ne_psi_tol_deg=5.0\n"
    ));
    assert!(e.contains("key `recovery`"), "{e}");
    let e = err(&RECOVERY.replace("episode_s = 6.0", "episode_s = 5.5"));
    assert!(e.contains("shorter than recovery.window_s"), "{e}");
    // Offsets one condition name would hold twice are refused, however they are written.
    for (key, line) in [
        ("recovery.dy_m", "dy_m = [1.0, 1.0]"),
        ("recovery.dy_m", "dy_m = [1.0, 1.04]"),
        ("recovery.dy_m", "dy_m = [0.0, -0.0]"),
        ("recovery.dpsi_deg", "dpsi_deg = [5.0, 5.2]"),
    ] {
        let what = line.split_once(" = ").unwrap().0;
        let original = RECOVERY
            .lines()
            .find(|l| l.starts_with(&format!("{what} = ")))
            .unwrap();
        let e = err(&RECOVERY.replace(original, line));
        assert!(
            e.contains(key) && e.contains("give each offset once"),
            "{line}: {e}"
        );
    }
    let zero = Protocol::from_toml(
        "p.toml",
        &RECOVERY.replace("dy_m = [-2.0, 3.0]", "dy_m = [-0.0, 3.0]"),
    )
    .unwrap();
    let dy = zero.recovery().unwrap().dy_m[0];
    assert!(dy == 0.0 && dy.is_sign_positive(), "-0.0 is read as 0.0");
    let e = err(&ROUTES.replace("on_failure = \"intervene\"", "on_failure = \"pray\""));
    assert!(e.contains("pray"), "{e}");
    let e = err(&ROUTES.replace("initial_speed_mps = 0.0\n", ""));
    assert!(e.contains("initial_speed_mps"), "{e}");
}

#[test]
fn route_context_perturbations_are_validated() {
    // ROUTES has no [perturb] table: add one.
    let perturbed = |keys: &str| format!("{ROUTES}\n[perturb]\n{keys}\n");
    let p = Protocol::from_toml(
        "p.toml",
        &perturbed("route_noise_m = 0.5\nroute_lag_frames = 3\nwithhold = [\"command\"]"),
    )
    .unwrap();
    let rc = p.perturb.route_context();
    assert_eq!((rc.noise_std_m, rc.lag_frames), (0.5, 3));
    assert!(rc.withhold_command && !rc.withhold_route && !rc.withhold_waypoints);
    assert!(
        Protocol::from_toml("p.toml", ROUTES)
            .unwrap()
            .perturb
            .route_context()
            .is_none()
    );
    let e = err(&perturbed("route_noise_m = -1.0"));
    assert!(
        e.starts_with("p.toml") && e.contains("perturb.route_noise_m"),
        "{e}"
    );
    let e = err(&perturbed("route_lag_frames = 41"));
    assert!(
        e.contains("perturb.route_lag_frames") && e.contains("0..=40"),
        "{e}"
    );
    let e = err(&perturbed("withhold = [\"rgb\"]"));
    assert!(
        e.contains("perturb.withhold") && e.contains("\"rgb\""),
        "{e}"
    );
    let e = err(&perturbed("withhold = [\"route\", \"route\"]"));
    assert!(e.contains("twice"), "{e}");
}

#[test]
fn episodes_nest_town_route_condition_seed() {
    let p = Protocol::from_toml("r.toml", RECOVERY).unwrap();
    let eps = p.episodes(&["a".into(), "b".into()]);
    assert_eq!(eps.len(), 2 * 4);
    assert_eq!(eps[1].offset, Some((-2.0, 30.0)));
    assert_eq!(eps[4].town, "b");
    assert!(eps.iter().enumerate().all(|(i, e)| e.index == i));
    assert_eq!(eps[3].condition(), "dy=+3.0m dpsi=+30deg");
    assert_eq!(p.steps(), 120);
}

#[test]
fn a_select_table_keeps_the_named_episodes_numbered_anew() {
    // The recovery design: 1 town x 1 base point x 4 offsets x 1 seed.
    let p = Protocol::from_toml(
        "r.toml",
        &format!("{RECOVERY}[select]\nepisodes = [1, 3]\n"),
    )
    .unwrap();
    let full = Protocol::from_toml("r.toml", RECOVERY)
        .unwrap()
        .episodes(&["t".into()]);
    let kept = p.episodes(&["t".into()]);
    assert_eq!(kept.len(), 2);
    assert_eq!((kept[0].index, kept[0].offset), (0, full[1].offset));
    assert_eq!((kept[1].index, kept[1].offset), (1, full[3].offset));
    for (list, says) in [
        ("[]", "names no episode"),
        ("[2, 1]", "ascending"),
        ("[1, 1]", "ascending"),
        ("[0, 4]", "index 4 is past the design's 4 episodes"),
    ] {
        let e = err(&format!("{RECOVERY}[select]\nepisodes = {list}\n"));
        assert!(
            e.contains("select.episodes") && e.contains(says),
            "{list}: {e}"
        );
    }
    let open = RECOVERY.replace("towns = [\"t\"]", "towns_from_maps_dir = true");
    let e = err(&format!("{open}[select]\nepisodes = [0]\n"));
    assert!(
        e.contains("select") && e.contains("towns_from_maps_dir"),
        "{e}"
    );
}

pub(super) fn town(protocol: &Protocol) -> Town {
    Town::new("t", crate::testutil::grid_town().0, protocol).unwrap()
}

fn expert() -> crate::episode::expert::Expert {
    crate::episode::expert::Expert::new(
        crate::episode::expert::ExpertConfig::default(),
        &VehicleSpec::default(),
    )
}

/// Drives straight on, then returns NaN (or an error) from step `bad_from`.
struct Faulty {
    steps: usize,
    bad_from: usize,
    error: bool,
}

impl Policy for Faulty {
    fn name(&self) -> String {
        "faulty".into()
    }
    fn inputs(&self) -> Inputs {
        Inputs {
            telemetry: true,
            ..Inputs::NONE
        }
    }
    fn reset(&mut self, _slot: usize) {
        self.steps = 0;
    }
    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        self.steps += 1;
        if self.steps > self.bad_from {
            if self.error {
                return Err(PolicyError::Failed("model crashed".into()));
            }
            return Ok(vec![
                Action {
                    throttle: f32::NAN,
                    brake: 0.0,
                    steer: 0.0
                };
                batch.len()
            ]);
        }
        Ok(vec![
            Action {
                throttle: 0.3,
                brake: 0.0,
                steer: 0.0
            };
            batch.len()
        ])
    }
}

#[test]
fn the_expert_completes_routes_and_faulty_policies_fail_with_a_reason() {
    let p = Protocol::from_toml("t.toml", ROUTES).unwrap();
    let t = town(&p);
    let specs = p.episodes(&["t".into()]);
    let rec = run_episode(&p, &t, &specs[0], &mut expert(), &VehicleSpec::default());
    assert_eq!(rec.outcome, Outcome::Completed);
    assert_eq!(rec.route_completion, 1.0);
    assert_eq!(
        (rec.collisions, rec.off_road_events, rec.interventions),
        (0, 0, 0)
    );
    // Done 2 m before the end of the 100 m route (ROUTE_DONE_M).
    assert!(
        rec.distance_km > 0.097 && rec.distance_km < 0.101,
        "{}",
        rec.distance_km
    );
    let mut nan = Faulty {
        steps: 0,
        bad_from: 30,
        error: false,
    };
    let rec = run_episode(&p, &t, &specs[1], &mut nan, &VehicleSpec::default());
    assert_eq!(rec.outcome, Outcome::PolicyFailure);
    assert!(
        rec.failure_reason.contains("non-finite"),
        "{}",
        rec.failure_reason
    );
    assert_eq!(
        rec.steps, 30,
        "the episode ends at the bad action, with what was driven"
    );
    let mut crash = Faulty {
        steps: 0,
        bad_from: 5,
        error: true,
    };
    let rec = run_episode(&p, &t, &specs[1], &mut crash, &VehicleSpec::default());
    assert!(rec.outcome == Outcome::PolicyFailure && rec.failure_reason.contains("model crashed"));
    // The parallel runner records failures and goes on with the other episodes.
    let done = std::sync::Mutex::new(Vec::new());
    let make = || {
        Ok(Box::new(Faulty {
            steps: 0,
            bad_from: 10,
            error: false,
        }) as Box<dyn Policy>)
    };
    run_all(&p, &[t], &specs, 2, &make, &VehicleSpec::default(), &|r| {
        done.lock().unwrap().push(r);
        Ok(())
    })
    .unwrap();
    let done = done.into_inner().unwrap();
    assert_eq!(done.len(), specs.len());
    assert!(done.iter().all(|r| r.policy_failed()));
}

#[test]
fn a_worker_keeps_its_policy_between_episodes_and_replaces_one_that_failed() {
    let p = Protocol::from_toml("t.toml", ROUTES).unwrap();
    let t = town(&p);
    let specs = p.episodes(&["t".into()]);
    assert!(specs.len() > 2, "{} episodes", specs.len());
    let made = std::sync::atomic::AtomicUsize::new(0);
    let run = |bad_from: usize| {
        made.store(0, std::sync::atomic::Ordering::SeqCst);
        let make = || {
            made.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            Ok(Box::new(Faulty {
                steps: 0,
                bad_from,
                error: true,
            }) as Box<dyn Policy>)
        };
        let failed = std::sync::atomic::AtomicUsize::new(0);
        run_all(
            &p,
            &[town(&p)],
            &specs,
            2,
            &make,
            &VehicleSpec::default(),
            &|r| {
                failed.fetch_add(
                    r.policy_failed() as usize,
                    std::sync::atomic::Ordering::SeqCst,
                );
                Ok(())
            },
        )
        .unwrap();
        (
            made.load(std::sync::atomic::Ordering::SeqCst),
            failed.into_inner(),
        )
    };
    let (made_ok, failed_ok) = run(usize::MAX);
    assert_eq!(failed_ok, 0);
    assert!(
        made_ok <= 2,
        "one policy per worker, not per episode: {made_ok}"
    );
    let (made_bad, failed_bad) = run(3);
    assert_eq!(failed_bad, specs.len());
    assert_eq!(made_bad, specs.len(), "a policy that failed is made anew");
    // The scene's texture is let go after the town's last episode, not before.
    t.scene.ground();
    let seen = std::sync::Mutex::new(Vec::new());
    run_all(
        &p,
        std::slice::from_ref(&t),
        &specs[..2],
        1,
        &|| Ok(Box::new(expert()) as Box<dyn Policy>),
        &VehicleSpec::default(),
        &|_| {
            seen.lock().unwrap().push(t.scene.holds_ground());
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(seen.into_inner().unwrap(), [true, false]);
    assert!(!t.scene.holds_ground());
}

/// Holds the wheel hard left: never settles on the lane.
struct Circler;

impl Policy for Circler {
    fn name(&self) -> String {
        "circler".into()
    }
    fn inputs(&self) -> Inputs {
        Inputs::NONE
    }
    fn reset(&mut self, _slot: usize) {}
    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        Ok(vec![
            Action {
                throttle: 0.2,
                brake: 0.0,
                steer: -1.0
            };
            batch.len()
        ])
    }
}

#[test]
fn recovery_success_needs_reaching_the_lane_in_time_and_holding() {
    let p = Protocol::from_toml("r.toml", RECOVERY).unwrap();
    let t = town(&p);
    for spec in p.episodes(&["t".into()]) {
        let rec = run_episode(&p, &t, &spec, &mut expert(), &VehicleSpec::default());
        assert_eq!(
            rec.recovered,
            Some(true),
            "{:?}: {}",
            spec.offset,
            rec.outcome
        );
        let ttr = rec.time_to_recover_s.unwrap();
        assert!(ttr > 0.0 && ttr <= 5.0, "{ttr}");
        // Success ends the episode as soon as the 1 s hold is complete.
        assert!(
            (rec.duration_s - (ttr + 1.0)).abs() < 0.051,
            "{} vs {ttr}",
            rec.duration_s
        );
        let fail = run_episode(&p, &t, &spec, &mut Circler, &VehicleSpec::default());
        assert_eq!(fail.recovered, Some(false));
        assert!(fail.time_to_recover_s.is_none());
    }
}

/// Panics on its third call, or returns out-of-range actions.
struct Wild {
    calls: usize,
    panic: bool,
}

impl Policy for Wild {
    fn name(&self) -> String {
        "wild".into()
    }
    fn inputs(&self) -> Inputs {
        Inputs::NONE
    }
    fn reset(&mut self, _slot: usize) {}
    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        self.calls += 1;
        if self.panic && self.calls == 3 {
            panic!("index out of bounds: the len is 3 but the index is 7");
        }
        Ok(vec![
            Action {
                throttle: 5.0,
                brake: 0.0,
                steer: -9.0
            };
            batch.len()
        ])
    }
}

#[test]
fn a_panicking_policy_fails_its_episode_and_clamped_actions_are_counted() {
    let p = Protocol::from_toml("t.toml", ROUTES).unwrap();
    let t = town(&p);
    let specs = p.episodes(&["t".into()]);
    let mut panicky = Wild {
        calls: 0,
        panic: true,
    };
    let rec = run_episode(&p, &t, &specs[0], &mut panicky, &VehicleSpec::default());
    assert_eq!(rec.outcome, Outcome::PolicyFailure);
    assert!(
        rec.failure_reason.contains("panicked")
            && rec.failure_reason.contains("index out of bounds"),
        "{}",
        rec.failure_reason
    );
    assert_eq!(rec.steps, 2, "what was driven before the panic is kept");
    let mut wild = Wild {
        calls: 0,
        panic: false,
    };
    let rec = run_episode(&p, &t, &specs[0], &mut wild, &VehicleSpec::default());
    assert!(rec.steps > 0);
    assert_eq!(
        rec.clamped_steps, rec.steps,
        "every action was out of range"
    );
    let rec = run_episode(&p, &t, &specs[0], &mut expert(), &VehicleSpec::default());
    assert_eq!(rec.clamped_steps, 0, "the expert stays in range");
}

const FREE_DRIVE: &str = r#"
[protocol]
name = "f"
kind = "free-drive"
towns = ["t"]
seeds = [0]
episode_s = 40.0
initial_speed_mps = 0.0
on_failure = "intervene"
[routes]
per_town = 2
length_m = 600.0
"#;

/// The expert driving a path of its own: the LAST branch at every fork, where a free
/// drive's path takes the first.
struct Contrarian {
    expert: crate::episode::expert::Expert,
    scene: std::sync::Arc<crate::world::scene::Scene>,
    path: Option<std::sync::Arc<crate::world::map::RoutePath>>,
    s_m: Option<f64>,
}

impl Policy for Contrarian {
    fn name(&self) -> String {
        "contrarian".into()
    }
    fn inputs(&self) -> Inputs {
        Inputs::NONE
    }
    fn reset(&mut self, _slot: usize) {
        self.s_m = None;
    }
    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        let map = &self.scene.map;
        let o = batch[0];
        let path = self.path.get_or_insert_with(|| {
            let r = &o.privileged.route.route;
            let start = crate::world::map::LanePoint {
                lane: r.lanes[0],
                s_m: r.start_s_m,
            };
            let own = map
                .plan_route_with(start, 600.0, |_, b| Ok(b[b.len() - 1].0))
                .unwrap();
            std::sync::Arc::new(crate::world::map::RoutePath::new(map, &own))
        });
        let s = path.project(&o.privileged.pose.position_m, self.s_m).s_m;
        self.s_m = Some(s);
        let mut own = o.clone();
        own.privileged.route = path.clone();
        own.privileged.route_s_m = s;
        self.expert.act(&[&own])
    }
}

#[test]
fn free_drive_never_records_a_deviation() {
    let free = Protocol::from_toml("f.toml", FREE_DRIVE).unwrap();
    let t = town(&free);
    assert_eq!(t.routes.len(), 2);
    // The same starts and paths judged as routes: leaving the path is a deviation there.
    let routes = Protocol::from_toml(
        "r.toml",
        &FREE_DRIVE.replace("kind = \"free-drive\"", "kind = \"routes\""),
    )
    .unwrap();
    let mut deviations_as_routes = 0;
    for spec in free.episodes(&["t".into()]) {
        let contrarian = || Contrarian {
            expert: expert(),
            scene: t.scene.clone(),
            path: None,
            s_m: None,
        };
        let rec = run_episode(&free, &t, &spec, &mut contrarian(), &VehicleSpec::default());
        assert_eq!(rec.interventions_deviation, 0, "{rec:?}");
        assert_eq!(rec.outcome, Outcome::Completed, "it drove its 40 s");
        assert!(rec.distance_km > 0.2, "{}", rec.distance_km);
        assert!(
            (rec.progress_m - 1000.0 * rec.distance_km).abs() < 1e-6,
            "a free drive's progress is its odometer"
        );
        let as_route = run_episode(
            &routes,
            &t,
            &spec,
            &mut contrarian(),
            &VehicleSpec::default(),
        );
        deviations_as_routes += as_route.interventions_deviation;
    }
    assert!(
        deviations_as_routes > 0,
        "the contrarian does leave the path"
    );
}
