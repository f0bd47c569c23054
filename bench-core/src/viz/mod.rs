//! Pictures: top-down maps (lanes coloured by type, lane markings, junction lanes,
//! numbered spawn points, an optional route; drawn with tiny-skia), sensor images, and
//! the charts of results (heat maps and line charts through plotters, [`chart`]), each
//! chart written as PNG and SVG from one drawing.

pub mod chart;
pub mod film;
mod heatmap;
mod image;
mod lines;
pub mod video;

pub use chart::{Chart, rate_rgb};
pub use heatmap::{HeatCell, Heatmap};
pub use image::{bev_png, rgb_png, waypoints_chart};
pub use lines::{Legend, LineChart, Series};

use tiny_skia::{FillRule, PathBuilder, Pixmap, Stroke, Transform};

use crate::geom::Point2;
use crate::world::map::{LanePoint, RoadMap, SpawnPoint};
use crate::world::scene::ground::{fill_polygon, paint};

/// What to draw on top of the road network.
#[derive(Debug, Default, Clone)]
pub struct Overlay<'a> {
    /// The picture's title, in the header above the map.
    pub title: String,
    /// Spawn points to mark.
    pub spawn_points: &'a [SpawnPoint],
    /// A route or trajectory, as points in the world frame.
    pub route: Vec<Point2>,
    /// Extra trajectories (e.g. driven paths), drawn thinner, on top of the route.
    pub paths: Vec<Vec<Point2>>,
    /// Footprints (e.g. props) drawn as filled quadrilaterals under everything else.
    pub boxes: Vec<[Point2; 4]>,
    /// Other vehicles' footprints, drawn on top in their own colour.
    pub vehicles: Vec<[Point2; 4]>,
}

/// Colour of other vehicles in map pictures.
const VEHICLE_RGB: [u8; 3] = [200, 30, 160];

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

/// Where the map's metres land in the picture: below the header strip, north up.
struct Frame {
    lo: Point2,
    hi: Point2,
    margin: f64,
    scale: f64,
    header_px: u32,
}

impl Frame {
    fn to_px(&self, x: f64, y: f64) -> (f32, f32) {
        (
            ((x - self.lo.x + self.margin) * self.scale) as f32,
            ((self.hi.y + self.margin - y) * self.scale) as f32 + self.header_px as f32,
        )
    }

    fn polyline(&self, pix: &mut Pixmap, pts: &[Point2], rgb: [u8; 3], width: f32) {
        stroke(
            pix,
            pts.iter().map(|p| self.to_px(p.x, p.y)),
            rgb,
            width,
            220,
        );
    }

    fn dot(&self, pix: &mut Pixmap, x: f32, y: f32, radius: f32, rgb: [u8; 3]) {
        if let Some(c) = PathBuilder::from_circle(x, y, radius) {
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

/// A polyline through `pts` (px), `width` px wide.
fn stroke(
    pix: &mut Pixmap,
    pts: impl Iterator<Item = (f32, f32)>,
    rgb: [u8; 3],
    width: f32,
    alpha: u8,
) {
    let mut pb = PathBuilder::new();
    for (k, (x, y)) in pts.enumerate() {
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
            &paint(rgb, alpha),
            &stroke,
            Transform::identity(),
            None,
        );
    }
}

/// Draw the map with `overlay`; `max_px` bounds the longer side.
pub fn draw_map(map: &RoadMap, overlay: &Overlay, max_px: u32) -> Result<Vec<u8>, VizError> {
    let (lo, hi) = map.bounds();
    let margin = 12.0;
    let (w_m, h_m) = (hi.x - lo.x + 2.0 * margin, hi.y - lo.y + 2.0 * margin);
    let scale = (max_px as f64 / w_m.max(h_m)).min(6.0);
    let (width, map_h) = ((w_m * scale).ceil() as u32, (h_m * scale).ceil() as u32);
    // Words scale with the picture, so a 2000 px map reads as a 1000 px one does.
    let k = (width as f32 / 1000.0).max(1.0);
    let header_px = (HEADER_PX as f32 * k).round() as u32;
    let height = map_h + header_px;
    let mut pix = Pixmap::new(width, height).ok_or(VizError::Size { width, height })?;
    pix.fill(tiny_skia::Color::from_rgba8(92, 122, 76, 255));
    if let Some(header) = tiny_skia::Rect::from_xywh(0.0, 0.0, width as f32, header_px as f32) {
        pix.fill_rect(
            header,
            &paint([255, 255, 255], 255),
            Transform::identity(),
            None,
        );
    }
    let frame = Frame {
        lo,
        hi,
        margin,
        scale,
        header_px,
    };
    let to_px = |x: f64, y: f64| frame.to_px(x, y);
    crate::world::scene::paint_road(&mut pix, map, &to_px, &lane_color, &|yellow| {
        if yellow {
            [236, 200, 40]
        } else {
            [240, 240, 240]
        }
    });
    for quad in &overlay.boxes {
        let corners = quad.iter().map(|c| to_px(c.x, c.y));
        fill_polygon(&mut pix, corners, &paint([70, 62, 58], 255));
    }
    if overlay.route.len() > 1 {
        frame.polyline(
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
            frame.dot(&mut pix, x, y, (2.5 * scale).max(4.0) as f32, rgb);
        }
    }
    for path in &overlay.paths {
        frame.polyline(
            &mut pix,
            path,
            [255, 150, 30],
            (0.6 * scale).max(1.5) as f32,
        );
    }
    for quad in &overlay.vehicles {
        let corners = quad.iter().map(|c| to_px(c.x, c.y));
        fill_polygon(&mut pix, corners, &paint(VEHICLE_RGB, 255));
    }
    let mut labels = header(&mut pix, overlay, k);
    labels.extend(scale_bar(&mut pix, scale, k));
    labels.extend(spawn_points(&mut pix, &frame, overlay));
    chart::label_pixmap(&mut pix, &labels);
    pix.encode_png()
        .map_err(|e| VizError::Encode(e.to_string()))
}

/// Each spawn point as a dot with its heading; their numbers, to be labelled.
fn spawn_points(pix: &mut Pixmap, frame: &Frame, overlay: &Overlay) -> Vec<chart::Label> {
    let scale = frame.scale;
    let dot = (0.9 * scale).max(2.5) as f32;
    let label_px = 9.0 + 2.0 * (0.35 * scale).round().clamp(1.0, 3.0);
    let mut labels = Vec::new();
    for sp in overlay.spawn_points {
        let (x, y) = frame.to_px(sp.pose.position_m.x, sp.pose.position_m.y);
        let tip = sp.pose.from_local(3.0, 0.0);
        frame.polyline(
            pix,
            &[sp.pose.position_m, tip],
            [230, 60, 60],
            (0.4 * scale).max(1.0) as f32,
        );
        frame.dot(pix, x, y, dot, [230, 60, 60]);
        labels.push(chart::Label {
            x: x + dot + 1.0,
            y: y - dot - label_px as f32,
            text: sp.index.to_string(),
            size_px: label_px,
            rgb: [255, 255, 255],
            backing: true,
        });
    }
    labels
}

/// Height of the white strip above a 1000 px map: title, then the legend.
const HEADER_PX: u32 = 50;

/// The title and a legend of what the overlay draws, in the header strip; `k` scales
/// every size.
fn header(pix: &mut Pixmap, overlay: &Overlay, k: f32) -> Vec<chart::Label> {
    let text = |x: f32, y: f32, text: &str, size_px: f64| chart::Label {
        x: x * k,
        y: y * k,
        text: text.into(),
        size_px: size_px * k as f64,
        rgb: [0, 0, 0],
        backing: false,
    };
    let mut labels = vec![text(10.0, 6.0, &overlay.title, 17.0)];
    let mut entries: Vec<([u8; 3], &str)> = Vec::new();
    if overlay.route.len() > 1 {
        entries.extend([
            ([40, 140, 255], "planned route"),
            ([40, 220, 80], "start"),
            ([230, 40, 40], "end"),
        ]);
    }
    if !overlay.paths.is_empty() {
        entries.push(([255, 150, 30], "driven path"));
    }
    if !overlay.boxes.is_empty() {
        entries.push(([70, 62, 58], "props"));
    }
    if !overlay.vehicles.is_empty() {
        entries.push((VEHICLE_RGB, "other vehicles"));
    }
    if !overlay.spawn_points.is_empty() {
        entries.push(([230, 60, 60], "spawn point: number, heading"));
    }
    let mut x = 10.0;
    for (rgb, name) in entries {
        if let Some(r) = tiny_skia::Rect::from_xywh(x * k, 33.0 * k, 16.0 * k, 8.0 * k) {
            pix.fill_rect(r, &paint(rgb, 255), Transform::identity(), None);
        }
        labels.push(text(x + 20.0, 30.0, name, 12.0));
        x += 28.0 + 7.0 * name.len() as f32;
    }
    labels
}

/// A scale bar in the bottom-left corner: the first round length of at least 80 px
/// (times `k`), labelled in metres.
fn scale_bar(pix: &mut Pixmap, px_per_m: f64, k: f32) -> Option<chart::Label> {
    let length_m = [5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0]
        .into_iter()
        .find(|m| m * px_per_m >= 80.0 * k as f64)?;
    let (x, y) = (12.0 * k, pix.height() as f32 - 16.0 * k);
    let bar = tiny_skia::Rect::from_xywh(x, y, (length_m * px_per_m) as f32, 5.0 * k)?;
    pix.fill_rect(
        bar,
        &paint([255, 255, 255], 255),
        Transform::identity(),
        None,
    );
    Some(chart::Label {
        x,
        y: y - 18.0 * k,
        text: format!("{length_m} m"),
        size_px: 13.0 * k as f64,
        rgb: [255, 255, 255],
        backing: true,
    })
}

/// World points of a lane-point list (e.g. a sampled route).
pub fn lane_points_to_world(map: &RoadMap, points: &[LanePoint]) -> Vec<Point2> {
    points.iter().map(|&p| map.pose_at(p).position_m).collect()
}
