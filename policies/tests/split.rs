//! The split form of the bundled policies (`encoder.onnx` + `head.onnx`) acts as their
//! single graph on a stream of observations, whichever path it takes: encoding only the
//! newest frame, the same observation twice, a gap in the stream, a restarted history.

use std::path::PathBuf;
use std::sync::Arc;

use bench_core::contract::encode::FrameRing;
use bench_core::contract::{Command, Input};
use bench_core::episode::policy::{FrameIds, Observation, Policy, Privileged};
use bench_core::geom::Pose2;
use bench_core::world::map::RoutePath;
use policies::onnx::{EngineKind, Manifest, OnnxPolicy, SplitPolicy, load_engine};

const K: usize = 5;

/// One frame of every input, different for every `j`.
fn frame(j: usize) -> Vec<Vec<f32>> {
    let noise = |n: usize, salt: usize| -> Vec<f32> {
        (0..n)
            .map(|i| (((i + 31 * j + salt) * 7919) % 1000) as f32 / 1000.0)
            .collect()
    };
    let right_m = (j as f32 - 6.0) * 0.4;
    let waypoints: Vec<f32> = (0..25)
        .flat_map(|i| {
            let (x, y) = (2.0 * (i + 1) as f32, right_m);
            let d = (x * x + y * y).sqrt();
            [x / d, y / d, d.min(50.0) / 50.0]
        })
        .collect();
    let t = ((4.0 + j as f32) / 20.0).tanh();
    Input::ALL
        .iter()
        .map(|i| match i {
            Input::Rgb => noise(96 * 96 * 3, 1),
            Input::Lidar => noise(64 * 64, 2),
            Input::Telemetry => vec![t, t, 0.01 * j as f32, t, 0.0],
            Input::Waypoints | Input::Route => waypoints.clone(),
            Input::Command => Command::FollowLane.one_hot().to_vec(),
        })
        .collect()
}

/// The observation after frame `newest` of a history that started at frame `start`
/// (frames before it are the start frame repeated, as the environment pads them).
fn observation(history: u64, start: usize, newest: usize) -> Observation {
    let frames: Vec<Vec<Vec<f32>>> = (0..K)
        .map(|f| frame((newest + f + 1).saturating_sub(K).max(start)))
        .collect();
    let all = |i: usize| {
        frames
            .iter()
            .flat_map(|f| f[i].clone())
            .collect::<Vec<f32>>()
    };
    let map = bench_core::world::map::RoadMap::from_file(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/towns/town-b.xodr"),
    )
    .unwrap();
    let route = map
        .plan_route(map.spawn_points(&Default::default())[0].at, &[], 50.0)
        .unwrap();
    Observation {
        k: K,
        rgb: FrameRing::from_window(K, all(0)),
        lidar: FrameRing::from_window(K, all(1)),
        telemetry: FrameRing::from_window(K, all(2)),
        waypoints: FrameRing::from_window(K, all(3)),
        route: FrameRing::from_window(K, all(4)),
        command: FrameRing::from_window(K, all(5)),
        privileged: Privileged {
            pose: Pose2::new(0.0, 0.0, 0.0),
            velocity_mps: Default::default(),
            speed_mps: 5.0,
            yaw_rate_rad_s: 0.0,
            route: Arc::new(RoutePath::new(&map, &route)),
            route_s_m: 0.0,
            traffic: Default::default(),
        },
        frames: FrameIds {
            history,
            newest: (newest - start) as u64,
        },
    }
}

fn bundled(name: &str) -> Manifest {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("{name}/policy.toml"));
    Manifest::from_file(&path).unwrap()
}

fn close(a: &[f32; 3], b: &[f32; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-5)
}

fn triple(p: &mut dyn Policy, o: &Observation) -> [f32; 3] {
    let a = p.act(&[o]).unwrap()[0];
    [a.throttle, a.brake, a.steer]
}

#[test]
fn the_split_bundled_policies_act_as_their_single_graphs_on_every_path() {
    for name in ["bundled", "bundled-v1"] {
        let m = bundled(name);
        assert!(m.split.is_some(), "{name} ships its split form");
        let single_m = m.single_graph();
        let mut single = OnnxPolicy::new(
            &single_m,
            load_engine(&single_m, EngineKind::Tract).unwrap(),
        )
        .unwrap();
        let mut split = SplitPolicy::load(&m, EngineKind::Tract).unwrap();
        assert_eq!(split.inputs(), single.inputs(), "{name}");
        // History 1 starts at frame 0; frames 0..8 in order, frame 4 seen twice, frame 6
        // skipped (a gap: every frame re-encoded); then history 2 restarts at frame 9.
        let mut stream: Vec<Observation> = Vec::new();
        for newest in [0, 1, 2, 3, 4, 4, 5, 7, 8] {
            stream.push(observation(1, 0, newest));
        }
        for newest in [9, 10, 11] {
            stream.push(observation(2, 9, newest));
        }
        let mut steered = Vec::new();
        for (i, o) in stream.iter().enumerate() {
            let want = triple(&mut single, o);
            let got = triple(&mut split, o);
            assert!(
                close(&want, &got),
                "{name} observation {i}: {want:?} vs {got:?}"
            );
            steered.push(got[2]);
        }
        // The frames differ, so the kept encodings mattered: the actions are not all one.
        assert!(
            steered.iter().any(|s| (s - steered[0]).abs() > 1e-4),
            "{name}: {steered:?}"
        );
        // Without frame ids (a hand-made observation) every frame is encoded afresh.
        let mut anonymous = observation(1, 0, 8);
        anonymous.frames = FrameIds::default();
        split.reset(0);
        let fresh = triple(&mut split, &anonymous);
        assert!(close(&fresh, &triple(&mut single, &anonymous)), "{name}");
    }
}
