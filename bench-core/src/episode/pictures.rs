//! What a policy sees, as pictures a person can look at: the camera frame (96 px, 4x and
//! its 224 px source), the LiDAR bird's-eye view, the waypoint encoding (PNG and SVG) and
//! the drive so far over the map (`roadtest render`).

use super::env::Env;
use crate::contract::{BEV_CELLS, CAMERA_OBS_PX, CAMERA_RENDER_PX, Input};
use crate::geom::Point2;
use crate::viz::{self, VizError};
use crate::world::map::RoutePath;

/// The pictures of `env` now, with `trajectory` (the drive so far) and the planned `path`
/// over the map: (file name, bytes).
pub fn of(
    env: &Env,
    path: &RoutePath,
    trajectory: Vec<Point2>,
) -> Result<Vec<(&'static str, Vec<u8>)>, VizError> {
    let scene = env.scene();
    let obs = env.observation();
    let rgb96 = obs.newest(Input::Rgb);
    let mut files = vec![
        ("rgb.png", viz::rgb_png(rgb96, CAMERA_OBS_PX, 1)?),
        ("rgb_x4.png", viz::rgb_png(rgb96, CAMERA_OBS_PX, 4)?),
        (
            "rgb_224.png",
            viz::rgb_png(env.rgb_224(), CAMERA_RENDER_PX, 1)?,
        ),
        (
            "lidar_bev.png",
            viz::bev_png(obs.newest(Input::Lidar), BEV_CELLS, 4)?,
        ),
    ];
    let wp: Vec<[f32; 3]> = obs
        .newest(Input::Waypoints)
        .chunks(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let chart = viz::waypoints_chart(
        &wp,
        &format!("{}: the waypoints the policy sees", scene.map.name),
    );
    files.push(("waypoints.png", viz::chart::png(&chart)?));
    files.push(("waypoints.svg", viz::chart::svg(&chart)?.into_bytes()));
    let overlay = viz::Overlay {
        title: format!(
            "{}: the expert's drive ({:.0} s) along its planned route",
            scene.map.name,
            trajectory.len().saturating_sub(1) as f64 * crate::world::sim::STEP_S
        ),
        spawn_points: &[],
        route: path.points.clone(),
        paths: vec![trajectory],
        boxes: scene.props.iter().map(|p| p.boxes[0].corners()).collect(),
        vehicles: env
            .traffic()
            .map(|t| t.boxes().iter().map(|b| b.corners()).collect())
            .unwrap_or_default(),
    };
    files.push(("trajectory.png", viz::draw_map(&scene.map, &overlay, 1200)?));
    Ok(files)
}
