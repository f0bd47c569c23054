//! Pictures: top-down maps (lanes coloured by type, lane markings, junction lanes,
//! numbered spawn points, an optional route; drawn with tiny-skia), sensor images, and
//! the charts of results (heat maps and line charts through plotters, [`chart`]), each
//! chart written as PNG and SVG from one drawing.

pub mod chart;
mod heatmap;
mod image;
mod lines;

pub use chart::{Chart, rate_rgb};
pub use heatmap::{HeatCell, Heatmap};
pub use image::{bev_png, rgb_png, waypoints_png};
pub use lines::{Legend, LineChart, Series};

use tiny_skia::{FillRule, PathBuilder, Pixmap, Stroke, Transform};

use crate::geom::Point2;
use crate::world::map::{LanePoint, RoadMap, SpawnPoint};
use crate::world::scene::ground::{fill_polygon, paint};

/// What to draw on top of the road network.
#[derive(Debug, Default, Clone)]
pub struct Overlay<'a> {
    /// Spawn points to mark.
    pub spawn_points: &'a [SpawnPoint],
    /// A route or trajectory, as points in the world frame.
    pub route: Vec<Point2>,
    /// Extra trajectories (e.g. driven paths), drawn thinner, on top of the route.
    pub paths: Vec<Vec<Point2>>,
    /// Footprints (e.g. props) drawn as filled quadrilaterals under everything else.
    pub boxes: Vec<[Point2; 4]>,
}

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// The picture would be empty or too large for tiny-skia.
    #[error("picture of {width}x{height} px is too large or empty")]
    Size {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
    },
    /// The PNG encoder failed.
    #[error("PNG encoding failed: {0}")]
    Encode(String),
    /// plotters could not draw the chart.
    #[error("drawing the chart failed: {0}")]
    Draw(String),
}

fn lane_color(kind: xodr::LaneType, junction: bool) -> [u8; 3] {
    use xodr::LaneType as T;
    match kind {
        T::Driving if junction => [84, 84, 96],
        T::Driving => [64, 64, 68],
        T::Sidewalk => [178, 174, 166],
        T::Shoulder | T::Border | T::Curb => [150, 132, 104],
        T::Parking => [98, 92, 110],
        T::None => [110, 110, 110],
        _ => [126, 120, 100],
    }
}

/// Draw the map with `overlay`; `max_px` bounds the longer side.
pub fn draw_map(map: &RoadMap, overlay: &Overlay, max_px: u32) -> Result<Vec<u8>, VizError> {
    let (lo, hi) = map.bounds();
    let margin = 12.0;
    let (w_m, h_m) = (hi.x - lo.x + 2.0 * margin, hi.y - lo.y + 2.0 * margin);
    let scale = (max_px as f64 / w_m.max(h_m)).min(6.0);
    let (width, height) = ((w_m * scale).ceil() as u32, (h_m * scale).ceil() as u32);
    let mut pix = Pixmap::new(width, height).ok_or(VizError::Size { width, height })?;
    pix.fill(tiny_skia::Color::from_rgba8(92, 122, 76, 255));
    let to_px = |x: f64, y: f64| -> (f32, f32) {
        (
            ((x - lo.x + margin) * scale) as f32,
            ((hi.y + margin - y) * scale) as f32,
        )
    };
    crate::world::scene::paint_road(&mut pix, map, &to_px, &lane_color, &|yellow| {
        if yellow {
            [236, 200, 40]
        } else {
            [240, 240, 240]
        }
    });
    let polyline = |pix: &mut Pixmap, pts: &[Point2], rgb: [u8; 3], width: f32| {
        let mut pb = PathBuilder::new();
        for (k, p) in pts.iter().enumerate() {
            let (x, y) = to_px(p.x, p.y);
            if k == 0 {
                pb.move_to(x, y)
            } else {
                pb.line_to(x, y)
            }
        }
        if let Some(path) = pb.finish() {
            let stroke = Stroke {
                width,
                ..Stroke::default()
            };
            pix.stroke_path(
                &path,
                &paint(rgb, 220),
                &stroke,
                Transform::identity(),
                None,
            );
        }
    };
    for quad in &overlay.boxes {
        let corners = quad.iter().map(|c| to_px(c.x, c.y));
        fill_polygon(&mut pix, corners, &paint([70, 62, 58], 255));
    }
    if overlay.route.len() > 1 {
        polyline(
            &mut pix,
            &overlay.route,
            [40, 140, 255],
            (1.2 * scale).max(2.0) as f32,
        );
        for (p, rgb) in [
            (overlay.route[0], [40, 220, 80]),
            (*overlay.route.last().unwrap(), [230, 40, 40]),
        ] {
            let (x, y) = to_px(p.x, p.y);
            if let Some(c) = PathBuilder::from_circle(x, y, (2.5 * scale).max(4.0) as f32) {
                pix.fill_path(
                    &c,
                    &paint(rgb, 255),
                    FillRule::Winding,
                    Transform::identity(),
                    None,
                );
            }
        }
    }
    for path in &overlay.paths {
        polyline(
            &mut pix,
            path,
            [255, 150, 30],
            (0.6 * scale).max(1.5) as f32,
        );
    }
    let dot = (0.9 * scale).max(2.5) as f32;
    let label_px = (9.0 + 2.0 * (0.35 * scale).round().clamp(1.0, 3.0)) as f64;
    let mut labels = Vec::with_capacity(overlay.spawn_points.len());
    for sp in overlay.spawn_points {
        let (x, y) = to_px(sp.pose.position_m.x, sp.pose.position_m.y);
        let tip = sp.pose.from_local(3.0, 0.0);
        polyline(
            &mut pix,
            &[sp.pose.position_m, tip],
            [230, 60, 60],
            (0.4 * scale).max(1.0) as f32,
        );
        if let Some(c) = PathBuilder::from_circle(x, y, dot) {
            pix.fill_path(
                &c,
                &paint([230, 60, 60], 255),
                FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
        labels.push((
            x + dot + 1.0,
            y - dot - label_px as f32,
            sp.index.to_string(),
        ));
    }
    chart::label_pixmap(&mut pix, &labels, label_px);
    pix.encode_png()
        .map_err(|e| VizError::Encode(e.to_string()))
}

/// World points of a lane-point list (e.g. a sampled route).
pub fn lane_points_to_world(map: &RoadMap, points: &[LanePoint]) -> Vec<Point2> {
    points.iter().map(|&p| map.pose_at(p).position_m).collect()
}
