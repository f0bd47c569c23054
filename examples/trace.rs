// Debug: trace one episode of a protocol with a policy (not part of the suite).
use bench_core::episode::env::{Env, EnvConfig, EpisodeStart};
use bench_core::eval::runner::{episode_seed, start_pose};
use bench_core::eval::{Protocol, Town};
use bench_core::world::map::RoadMap;
use std::sync::Arc;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let (pfile, policy, town, route, seed) = (
        &a[1],
        &a[2],
        &a[3],
        a[4].parse::<usize>().unwrap(),
        a[5].parse::<u64>().unwrap(),
    );
    let p = Protocol::from_toml(pfile, &std::fs::read_to_string(pfile).unwrap()).unwrap();
    let map = RoadMap::from_file(format!("scenarios/towns/{town}.xodr")).unwrap();
    let t = Town::new(town, map, &p).unwrap();
    let spec = p
        .episodes(&[town.to_string()])
        .into_iter()
        .find(|s| s.route == route && s.seed == seed)
        .unwrap();
    let loaded = policies::load(
        policy,
        &Default::default(),
        policies::onnx::EngineChoice::Tract,
    )
    .unwrap();
    let mut pol = (loaded.factory)().unwrap();
    let path = t.paths[route].clone();
    let config = EnvConfig {
        inputs: pol.inputs(),
        history_k: pol.history_k(),
        vary_lighting: p.perturb.lighting,
        lidar_noise_std_m: p.perturb.lidar_noise_std_m,
        debug_waypoints: false,
        route_known: true,
        vehicle: Default::default(),
    };
    let start = EpisodeStart {
        pose: start_pose(&p, &path, &spec),
        route: path.clone(),
        speed_mps: 0.0,
        seed: episode_seed(&spec),
    };
    let mut env = Env::new(t.scene.clone(), config, &start);
    println!("route maneuvers {:?}", t.routes[route].maneuvers);
    if let Ok(v) = std::env::var("DUMP") {
        let (a, b): (f64, f64) = {
            let mut it = v.split(',').map(|x| x.parse().unwrap());
            (it.next().unwrap(), it.next().unwrap())
        };
        let mut s = a;
        while s <= b {
            let q = path.pose_at(s);
            println!(
                "route s={s:6.1} ({:.1},{:.1}) h={:.1}",
                q.position_m.x,
                q.position_m.y,
                q.heading_rad.to_degrees()
            );
            s += 2.0;
        }
    }
    for step in 0..p.steps() {
        let act = pol.act(&[env.observation()]).unwrap()[0];
        let m = env.step(&act);
        let st = env.state();
        if step % 10 == 0 || m.route_e_y_m.abs() > 3.0 {
            println!(
                "{step:5} s={:7.1} ey={:6.2} v={:5.2} cmd={:?} thr={:.2} brk={:.2} steer={:+.3} pos=({:.1},{:.1}) lane={:?}",
                m.progress_m,
                m.route_e_y_m,
                st.speed_mps,
                env.command(),
                act.throttle,
                act.brake,
                act.steer,
                st.pose.position_m.x,
                st.pose.position_m.y,
                env.route_world().first().map(|p| (p.x as i32, p.y as i32))
            );
        }
        if m.route_e_y_m.abs() > 30.0 {
            println!("DEVIATION at step {step}");
            break;
        }
        if env.monitor().route_done() {
            println!("done at {step}");
            break;
        }
    }
}
#[allow(dead_code)]
fn unused() {}
