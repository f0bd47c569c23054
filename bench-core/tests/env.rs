//! The closed-loop environment: observation shapes of `roadtest.obs.v2`, history padding
//! after a reset, and determinism (the same episode twice, on different threads, gives
//! identical observation bytes and poses).

use std::path::PathBuf;
use std::sync::Arc;

use bench_core::episode::env::{Env, EnvConfig, EpisodeStart};
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::{Inputs, Observation, Policy};
use bench_core::world::map::RoadMap;
use bench_core::world::map::RoutePath;
use bench_core::world::routes::route_set;
use bench_core::world::scene::Scene;
use bench_core::world::sim::VehicleSpec;

fn town_a() -> Arc<Scene> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/towns/town-a.xodr");
    Arc::new(Scene::new(RoadMap::from_file(path).unwrap()))
}

fn start(scene: &Scene, route: usize, seed: u64) -> EpisodeStart {
    let case = route_set(&scene.map, 4, 400.0).swap_remove(route);
    EpisodeStart {
        route: Arc::new(RoutePath::new(&scene.map, &case.route)),
        pose: case.spawn.pose,
        speed_mps: 6.0,
        seed,
    }
}

fn noisy_config() -> EnvConfig {
    EnvConfig {
        inputs: Inputs::ALL,
        vary_lighting: true,
        lidar_noise_std_m: 0.02,
        debug_waypoints: true,
        ..EnvConfig::default()
    }
}

fn bytes(o: &Observation) -> Vec<u8> {
    let mut out = Vec::new();
    for v in [&o.rgb, &o.lidar, &o.telemetry, &o.waypoints] {
        out.extend(v.iter().flat_map(|x| x.to_le_bytes()));
    }
    out
}

/// Observation bytes and (x, y, heading) bits after every step of a 40-step episode.
fn episode(scene: Arc<Scene>, seed: u64) -> Vec<(Vec<u8>, [u64; 3])> {
    let mut env = Env::new(scene.clone(), noisy_config(), &start(&scene, 1, seed));
    let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
    (0..40)
        .map(|_| {
            let a = expert.act(&[env.observation()]).unwrap()[0];
            env.step(&a);
            let p = env.state().pose;
            (
                bytes(env.observation()),
                [
                    p.position_m.x.to_bits(),
                    p.position_m.y.to_bits(),
                    p.heading_rad.to_bits(),
                ],
            )
        })
        .collect()
}

#[test]
fn the_same_episode_gives_identical_observation_bytes_and_poses() {
    let scene = town_a();
    let a = episode(scene.clone(), 7);
    let other = scene.clone();
    let b = std::thread::spawn(move || episode(other, 7))
        .join()
        .unwrap();
    assert!(a == b, "two runs of one episode differ");
    let c = episode(scene, 8);
    assert!(
        a.iter().zip(&c).any(|(x, y)| x.0 != y.0),
        "another seed changes noise and lighting"
    );
}

#[test]
fn observations_have_the_contract_shapes_and_pad_history_after_reset() {
    let scene = town_a();
    let mut env = Env::new(scene.clone(), noisy_config(), &start(&scene, 0, 1));
    let o = env.observation().clone();
    assert_eq!(o.k, 5);
    assert_eq!(o.rgb.len(), 5 * 96 * 96 * 3);
    assert_eq!(o.lidar.len(), 5 * 64 * 64);
    assert_eq!(o.telemetry.len(), 5 * 5);
    assert_eq!(o.waypoints.len(), 5 * 25 * 3);
    assert_eq!(o.route.len(), 5 * 25 * 3);
    assert_eq!(o.command.len(), 5 * 4);
    assert!(
        o.command
            .chunks(4)
            .all(|c| bench_core::contract::Command::from_one_hot(c).is_some()),
        "one-hot commands: {:?}",
        o.command
    );
    let frame = 96 * 96 * 3;
    for k in 1..5 {
        assert_eq!(
            o.rgb[..frame],
            o.rgb[k * frame..(k + 1) * frame],
            "frame {k} repeats frame 0"
        );
        assert_eq!(o.telemetry[..5], o.telemetry[5 * k..5 * k + 5]);
    }
    assert!(o.rgb.iter().all(|v| (0.0..=1.0).contains(v)));
    let bev_max = o.lidar[..64 * 64].iter().copied().fold(0.0f32, f32::max);
    assert!(
        bev_max > 0.99 && bev_max <= 1.0,
        "max-normalised: {bev_max}"
    );
    // Moving at 6 m/s straight ahead: telemetry speed terms tanh(6/20).
    assert!(
        (o.telemetry[0] - (6.0f32 / 20.0).tanh()).abs() < 0.02,
        "{:?}",
        &o.telemetry[..5]
    );
    env.step(&bench_core::episode::policy::Action {
        throttle: 0.3,
        brake: 0.0,
        steer: 0.0,
    });
    let o2 = env.observation();
    assert_eq!(
        o2.rgb[..4 * frame],
        o.rgb[frame..],
        "history shifts by one frame"
    );
    assert_ne!(o2.rgb[4 * frame..], o.rgb[4 * frame..]);
    // An environment asked for nothing renders nothing.
    let bare = Env::new(
        scene.clone(),
        EnvConfig {
            inputs: Inputs::NONE,
            ..EnvConfig::default()
        },
        &start(&scene, 0, 1),
    );
    assert!(bare.observation().rgb.is_empty() && bare.observation().lidar.is_empty());
}

#[test]
fn contract_steer_positive_turns_right_and_telemetry_sees_it() {
    let scene = town_a();
    let config = EnvConfig {
        inputs: Inputs {
            telemetry: true,
            ..Inputs::NONE
        },
        ..EnvConfig::default()
    };
    let mut env = Env::new(scene.clone(), config, &start(&scene, 0, 1));
    let h0 = env.state().pose.heading_rad;
    for _ in 0..10 {
        env.step(&bench_core::episode::policy::Action {
            throttle: 0.2,
            brake: 0.0,
            steer: 0.5,
        });
    }
    let s = env.state();
    assert!(
        s.yaw_rate_rad_s < -0.2,
        "a right turn is clockwise: {}",
        s.yaw_rate_rad_s
    );
    assert!(bench_core::geom::wrap_angle_rad(s.pose.heading_rad - h0) < -0.1);
    // At low lateral acceleration the rear axle barely slips, so the centre (ahead of it)
    // moves towards the inside of the turn: to the right, positive in the contract frame.
    let t = &env.observation().telemetry;
    let v_lat = s.yaw_rate_rad_s.abs() * 0.5 * VehicleSpec::default().wheelbase_m;
    assert!(
        t[4 * 5 + 4] > 0.0,
        "lateral speed positive to the right: {:?}",
        &t[20..]
    );
    assert!(
        ((t[24] as f64).atanh() * 20.0 - v_lat).abs() < 0.3 * v_lat,
        "{} vs kinematic {v_lat}",
        t[24]
    );
}

#[test]
fn the_route_input_is_the_route_while_the_expert_drives_it() {
    // At a junction's entrance the lanes of every branch overlap and the lane tracker may
    // hold one the route does not take; `route` must show the route's branch regardless.
    let scene = town_a();
    let config = EnvConfig {
        inputs: Inputs {
            route: true,
            command: true,
            ..Inputs::NONE
        },
        ..EnvConfig::default()
    };
    let mut turns_announced = 0;
    for case in route_set(&scene.map, 4, 400.0) {
        let path = Arc::new(RoutePath::new(&scene.map, &case.route));
        let start = EpisodeStart {
            route: path.clone(),
            pose: case.spawn.pose,
            speed_mps: 6.0,
            seed: 0,
        };
        let mut env = Env::new(scene.clone(), config.clone(), &start);
        let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
        for step in 0..1200 {
            if env.monitor().route_done() {
                break;
            }
            let s_car = env.monitor().route_s_m();
            for (k, p) in env.route_world().iter().enumerate() {
                let s = s_car + 2.0 * k as f64;
                if s > path.length_m() - 3.0 {
                    break;
                }
                let off = path.project(p, Some(s)).e_y_m;
                assert!(
                    off.abs() < 0.6,
                    "route {} step {step}: route point {k} lies {off:.2} m off the route",
                    case.index
                );
            }
            if matches!(
                env.command(),
                bench_core::contract::Command::Left | bench_core::contract::Command::Right
            ) {
                turns_announced += 1;
            }
            let a = expert.act(&[env.observation()]).unwrap()[0];
            env.step(&a);
        }
    }
    assert!(turns_announced > 0, "the routes turn somewhere");
}

#[test]
fn route_context_perturbations_lag_withhold_and_noise_what_the_policy_reads() {
    use bench_core::episode::route_context::RouteContextPerturb;
    let scene = town_a();
    let inputs = Inputs {
        waypoints: true,
        route: true,
        command: true,
        ..Inputs::NONE
    };
    let env_with = |perturb: RouteContextPerturb| {
        let config = EnvConfig {
            inputs,
            route_context: perturb,
            ..EnvConfig::default()
        };
        Env::new(scene.clone(), config, &start(&scene, 1, 3))
    };
    let mut plain = env_with(RouteContextPerturb::default());
    let mut lagged = env_with(RouteContextPerturb {
        lag_frames: 3,
        ..Default::default()
    });
    let mut withheld = env_with(RouteContextPerturb {
        withhold_route: true,
        withhold_command: true,
        ..Default::default()
    });
    let mut noisy = env_with(RouteContextPerturb {
        noise_std_m: 1.0,
        ..Default::default()
    });
    let newest = |ring: &[f32], k: usize| ring[ring.len() / k * (k - 1)..].to_vec();
    let k = plain.observation().k;
    let action = bench_core::episode::policy::Action {
        throttle: 0.5,
        brake: 0.0,
        steer: 0.05,
    };
    let mut plain_route = Vec::new();
    for t in 0..12 {
        plain_route.push(newest(&plain.observation().route, k));
        if t >= 3 {
            // The lagged environment reads, now, what the plain one read 3 frames ago.
            assert_eq!(
                newest(&lagged.observation().route, k),
                plain_route[t - 3],
                "t {t}"
            );
        }
        let w = withheld.observation();
        assert!(w.route.iter().all(|&v| v == 0.0) && w.command.iter().all(|&v| v == 0.0));
        assert_eq!(
            w.waypoints[..],
            plain.observation().waypoints[..],
            "not withheld"
        );
        let n = noisy.observation();
        assert_ne!(n.route[..], plain.observation().route[..]);
        assert_eq!(
            n.command[..],
            plain.observation().command[..],
            "commands are not noised"
        );
        for env in [&mut plain, &mut lagged, &mut withheld, &mut noisy] {
            env.step(&action);
        }
    }
    // Perturbing what the policy reads does not change how the car moves.
    assert_eq!(plain.state().pose, lagged.state().pose);
    assert_ne!(plain_route[0], plain_route[11], "the route moved");
}
