use std::sync::Arc;
use bench_core::env::{Env, EnvConfig, EpisodeStart};
use bench_core::expert::{Expert, ExpertConfig};
use bench_core::map::RoadMap;
use bench_core::monitor::RoutePath;
use bench_core::policy::{Inputs, Policy};
use bench_core::routes::route_set;
use bench_core::sim::{Scene, VehicleSpec};

fn drive(path: &str, n: usize) {
    let t0 = std::time::Instant::now();
    let map = RoadMap::from_file(path).unwrap();
    let scene = Arc::new(Scene::new(map));
    let set = route_set(&scene.map, n, 600.0);
    eprintln!("{path}: scene {:?} props {:?} routes {}", t0.elapsed(), scene.prop_counts(), set.len());
    let mut tot_steps = 0; let mut tot_in = 0;
    for case in &set {
        let path = Arc::new(RoutePath::new(&scene.map, &case.route));
        let start = EpisodeStart { route: path, pose: case.spawn.pose, speed_mps: 0.0, seed: 1 };
        let cfg = EnvConfig { inputs: Inputs::NONE, ..Default::default() };
        let mut env = Env::new(scene.clone(), cfg, &start);
        let mut ex = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
        let (mut inside, mut worst, mut coll, mut offr) = (0, 0.0f64, 0, 0);
        for _ in 0..1200 {
            let a = ex.act(&[env.observation()]).unwrap()[0];
            let r = env.step(&a);
            if r.route_e_y_m.abs() < 0.5 { inside += 1; }
            worst = worst.max(r.route_e_y_m.abs());
            coll += r.collisions.len(); if r.left_road { offr += 1; }
        }
        tot_steps += 1200; tot_in += inside;
        let m = env.monitor();
        eprintln!("  route {} spawn {} {:?}: dist {:.0} prog {:.0} in {:.3} worst {:.2} coll {} off {} offsteps {}", case.index, case.spawn.index, case.maneuvers, m.distance_m, m.progress_m, inside as f64/1200.0, worst, coll, offr, m.off_road_steps);
    }
    eprintln!("  total within 0.5: {:.4}, {:?}", tot_in as f64 / tot_steps as f64, t0.elapsed());
}

#[test]
#[ignore]
fn scratch() {
    for p in ["../scenarios/towns/town-a.xodr", "../scenarios/towns/town-b.xodr", "../../shared/carla-maps/Town01.xodr", "../../shared/carla-maps/Town02.xodr"] {
        drive(p, 20);
    }
}
