//! ONNX policies: the PyTorch-exported models in policies/examples/ (see
//! export_tiny.py; no Python runs here) through both engines, contract checks on shapes
//! and names, manifests, and failures that must read clearly.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use bench_core::contract::Command;
use bench_core::contract::encode::FrameRing;
use bench_core::episode::policy::{Observation, Policy, PolicyError, Privileged};
use bench_core::geom::Pose2;
use bench_core::world::map::RoutePath;
use policies::onnx::{EngineChoice, EngineKind, Manifest, ModelError, OnnxPolicy};

fn example(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A deterministic observation whose waypoints lie ahead and `right_m` to the right.
fn observation(right_m: f32, speed_mps: f32) -> Observation {
    let k = 5;
    let mut waypoints = Vec::new();
    for _ in 0..k {
        for i in 0..25 {
            let (x, y) = (2.0 * (i + 1) as f32, right_m);
            let d = (x * x + y * y).sqrt();
            waypoints.extend([x / d, y / d, d.min(50.0) / 50.0]);
        }
    }
    let t = (speed_mps / 20.0).tanh();
    let telemetry: Vec<f32> = (0..k).flat_map(|_| [t, t, 0.0, t, 0.0]).collect();
    let map = bench_core::world::map::RoadMap::from_file(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/towns/town-b.xodr"),
    )
    .unwrap();
    let route = map
        .plan_route(map.spawn_points(&Default::default())[0].at, &[], 50.0)
        .unwrap();
    let ring = |v: Vec<f32>| FrameRing::from_window(k, v);
    Observation {
        k,
        rgb: ring(
            (0..k * 96 * 96 * 3)
                .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
                .collect(),
        ),
        lidar: ring(
            (0..k * 64 * 64)
                .map(|i| ((i * 104_729) % 97) as f32 / 97.0)
                .collect(),
        ),
        telemetry: ring(telemetry),
        route: ring(waypoints.clone()),
        waypoints: ring(waypoints),
        command: ring((0..k).flat_map(|_| Command::FollowLane.one_hot()).collect()),
        privileged: Privileged {
            pose: Pose2::new(0.0, 0.0, 0.0),
            velocity_mps: Default::default(),
            speed_mps: speed_mps as f64,
            yaw_rate_rad_s: 0.0,
            route: Arc::new(RoutePath::new(&map, &route)),
            route_s_m: 0.0,
            traffic: Default::default(),
        },
        frames: Default::default(),
    }
}

fn tract_policy(manifest: &Manifest) -> Result<OnnxPolicy, ModelError> {
    OnnxPolicy::new(
        manifest,
        policies::onnx::load_engine(manifest, EngineKind::Tract)?,
    )
}

#[test]
fn the_pytorch_export_runs_and_follows_its_waypoints() {
    let m = Manifest::for_model(&example("tiny.onnx"));
    let mut p = tract_policy(&m).unwrap();
    let i = p.inputs();
    assert!(i.rgb && i.lidar && i.telemetry && i.waypoints);
    let right = p.act(&[&observation(2.0, 5.0)]).unwrap()[0];
    let left = p.act(&[&observation(-2.0, 5.0)]).unwrap()[0];
    assert!(
        right.steer > 0.1 && left.steer < -0.1,
        "steer positive = right: {right:?} {left:?}"
    );
    assert!(
        right.throttle > 0.3 && right.brake == 0.0,
        "below 8 m/s it accelerates: {right:?}"
    );
    let fast = p.act(&[&observation(0.0, 12.0)]).unwrap()[0];
    assert!(fast.throttle == 0.0 && fast.brake > 0.5, "{fast:?}");
}

#[test]
fn a_nan_model_is_a_policy_error_not_a_number() {
    let m = Manifest::for_model(&example("tiny_nan.onnx"));
    let mut p = tract_policy(&m).unwrap();
    match p.act(&[&observation(0.0, 5.0)]) {
        Err(PolicyError::NonFinite(a)) => assert!(a.iter().all(|v| v.is_nan())),
        other => panic!("{other:?}"),
    }
}

#[test]
fn shape_and_name_mismatches_name_the_input_expected_and_actual() {
    let mut m = Manifest::for_model(&example("tiny.onnx"));
    m.history_k = 4;
    let e = tract_policy(&m).err().unwrap();
    assert!(matches!(e, ModelError::Contract { .. }), "{e}");
    let e = e.to_string();
    assert!(
        e.contains("\"rgb\"") && e.contains("[B, 4, 96, 96, 3]") && e.contains("[?, 5, 96, 96, 3]"),
        "{e}"
    );
    let mut m = Manifest::for_model(&example("tiny.onnx"));
    m.inputs.remove("lidar");
    let e = tract_policy(&m).err().unwrap().to_string();
    assert!(
        e.contains("\"lidar\"") && e.contains("maps to no contract input"),
        "{e}"
    );
    let dir = scratch("onnx-garbage");
    let bad = dir.join("bad.onnx");
    std::fs::write(&bad, b"not a model").unwrap();
    let e = tract_policy(&Manifest::for_model(&bad)).err().unwrap();
    assert!(matches!(e, ModelError::Load { .. }), "{e}");
    let e = e.to_string();
    assert!(
        e.contains("bad.onnx") && e.contains("not a loadable ONNX model"),
        "{e}"
    );
}

#[test]
fn manifests_map_names_and_reject_unknown_keys() {
    let dir = scratch("onnx-manifest");
    std::fs::copy(example("tiny.onnx"), dir.join("m.onnx")).unwrap();
    let write = |text: &str| {
        let p = dir.join("policy.toml");
        std::fs::write(&p, text).unwrap();
        p
    };
    let good = write(
        "[policy]\nname = \"mine\"\nmodel = \"m.onnx\"\ncontract = \"roadtest.obs.v1\"\nhistory_k = 5\n[outputs]\naction = \"action\"\n",
    );
    let loaded = policies::load(
        good.to_str().unwrap(),
        &Default::default(),
        EngineChoice::Tract,
    )
    .unwrap();
    assert_eq!(
        (loaded.name.as_str(), loaded.engine.as_str()),
        ("mine", "tract")
    );
    assert_eq!(loaded.sha256.len(), 64);
    let mut p = (loaded.factory)().unwrap();
    assert_eq!(p.act(&[&observation(1.0, 5.0)]).unwrap().len(), 1);
    for (text, needle) in [
        (
            "[policy]\nname = \"x\"\nmodel = \"m.onnx\"\ncontract = \"roadtest.obs.v1\"\nlayers = 3\n",
            "unknown field `layers`",
        ),
        (
            "[policy]\nname = \"x\"\nmodel = \"m.onnx\"\ncontract = \"obs.v0\"\n",
            "policy.contract",
        ),
        (
            "[policy]\nname = \"x\"\nmodel = \"m.onnx\"\ncontract = \"roadtest.obs.v1\"\n[inputs]\nsonar = \"s\"\n",
            "inputs.sonar",
        ),
        (
            "[policy]\nname = \"x\"\nmodel = \"missing.onnx\"\ncontract = \"roadtest.obs.v1\"\n",
            "missing.onnx",
        ),
        (
            "[policy]\nname = \"x\"\nmodel = \"m.onnx\"\ncontract = \"roadtest.obs.v1\"\n[inputs]\nroute = \"r\"\n",
            "`route` is an input of \"roadtest.obs.v2\"",
        ),
    ] {
        let path = write(text);
        let e = policies::load(
            path.to_str().unwrap(),
            &Default::default(),
            EngineChoice::Tract,
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains(needle), "{needle:?} missing from {e}");
    }
    let e = policies::load("nonesuch.onnx", &Default::default(), EngineChoice::Auto)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nonesuch.onnx") && e.contains("built-in"), "{e}");
}

#[test]
fn tract_and_onnxruntime_agree_within_1e4() {
    let Some(lib) = policies::onnx::onnxruntime_library() else {
        eprintln!(
            "SKIPPED: no ONNX Runtime library (set ORT_DYLIB_PATH; .ci/run fetches it from the onnxruntime wheel)"
        );
        return;
    };
    // The PyTorch export and the bundled policy (written by roadtest's own exporter).
    for m in [
        Manifest::for_model(&example("tiny.onnx")),
        Manifest::from_file(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/bundled/policy.toml"
        )))
        .unwrap(),
    ] {
        let mut ort = OnnxPolicy::new(
            &m,
            policies::onnx::load_engine(&m, EngineKind::OnnxRuntime).unwrap(),
        )
        .unwrap();
        let mut tract = tract_policy(&m).unwrap();
        let mut worst = 0.0f32;
        for (right, speed) in [(0.0, 0.0), (1.5, 4.0), (-3.0, 7.5), (0.3, 11.0)] {
            let o = observation(right, speed);
            let (a, b) = (ort.act(&[&o]).unwrap()[0], tract.act(&[&o]).unwrap()[0]);
            for (x, y) in [
                (a.throttle, b.throttle),
                (a.brake, b.brake),
                (a.steer, b.steer),
            ] {
                worst = worst.max((x - y).abs());
            }
        }
        eprintln!(
            "{}: tract vs onnxruntime ({}): max abs difference {worst:e}",
            m.name,
            Path::new(&lib).display()
        );
        assert!(worst < 1e-4, "{}: {worst}", m.name);
    }
}

#[test]
fn the_bundled_policy_meets_the_contract_and_steers_toward_its_route() {
    let m = Manifest::from_file(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/bundled/policy.toml"
    )))
    .unwrap();
    let mut p = tract_policy(&m).unwrap();
    let i = p.inputs();
    assert!(i.rgb && i.lidar && i.telemetry && i.route && i.command && !i.waypoints);
    assert!(p.knows_route());
    let right = p.act(&[&observation(2.0, 8.0)]).unwrap()[0];
    let left = p.act(&[&observation(-2.0, 8.0)]).unwrap()[0];
    assert!(
        right.steer > left.steer,
        "route to the right steers further right: {right:?} {left:?}"
    );
}

#[test]
fn the_v1_policy_still_runs_unchanged_and_steers_toward_its_waypoints() {
    let m = Manifest::from_file(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/bundled-v1/policy.toml"
    )))
    .unwrap();
    let mut p = tract_policy(&m).unwrap();
    let i = p.inputs();
    assert!(i.rgb && i.lidar && i.telemetry && i.waypoints);
    assert!(!i.route && !i.command && !p.knows_route());
    let right = p.act(&[&observation(2.0, 8.0)]).unwrap()[0];
    let left = p.act(&[&observation(-2.0, 8.0)]).unwrap()[0];
    assert!(
        right.steer > left.steer,
        "lane to the right steers further right: {right:?} {left:?}"
    );
}
