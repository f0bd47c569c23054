//! Sensor arrays as pictures: RGB images, the LiDAR BEV and the waypoint encoding, as
//! PNG bytes for `roadtest render` and for people checking what a policy sees.

use tiny_skia::{Paint, PathBuilder, Pixmap, Stroke, Transform};

use super::VizError;

fn png(pix: &Pixmap) -> Result<Vec<u8>, VizError> {
    pix.encode_png()
        .map_err(|e| VizError::Encode(e.to_string()))
}

fn pixmap(width: u32, height: u32) -> Result<Pixmap, VizError> {
    Pixmap::new(width, height).ok_or(VizError::Size { width, height })
}

fn byte(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// An interleaved RGB image with values in [0, 1], `px` square, scaled up by `zoom`
/// (nearest neighbour, so the policy's pixels stay visible).
pub fn rgb_png(rgb: &[f32], px: usize, zoom: usize) -> Result<Vec<u8>, VizError> {
    let side = (px * zoom.max(1)) as u32;
    let mut pix = pixmap(side, side)?;
    let z = zoom.max(1);
    for (i, out) in pix.pixels_mut().iter_mut().enumerate() {
        let (r, c) = (i / (px * z) / z, i % (px * z) / z);
        let at = (r * px + c) * 3;
        *out = tiny_skia::PremultipliedColorU8::from_rgba(
            byte(rgb[at]),
            byte(rgb[at + 1]),
            byte(rgb[at + 2]),
            255,
        )
        .expect("opaque colour");
    }
    png(&pix)
}

/// The LiDAR BEV (row 0 nearest, column 0 at y = -10 m) as a picture seen from above
/// with the vehicle at the bottom: far rows at the top, left (y < 0) on the left.
pub fn bev_png(bev: &[f32], cells: usize, zoom: usize) -> Result<Vec<u8>, VizError> {
    let z = zoom.max(1);
    let side = (cells * z) as u32;
    let mut pix = pixmap(side, side)?;
    for (i, out) in pix.pixels_mut().iter_mut().enumerate() {
        let (r, c) = (i / (cells * z) / z, i % (cells * z) / z);
        let v = bev[(cells - 1 - r) * cells + c].sqrt();
        let b = byte(v);
        *out = tiny_skia::PremultipliedColorU8::from_rgba(b, b, byte(0.15 + 0.85 * v), 255)
            .expect("opaque colour");
    }
    png(&pix)
}

/// The encoded waypoints (x/d, y/d, d/50 in the contract frame: x forward, y right)
/// decoded back to metres and drawn from above, vehicle at the bottom centre.
pub fn waypoints_png(encoded: &[[f32; 3]], px: u32) -> Result<Vec<u8>, VizError> {
    let mut pix = pixmap(px, px)?;
    pix.fill(tiny_skia::Color::from_rgba8(250, 250, 248, 255));
    let scale = px as f32 / 60.0; // 60 m across
    let to_px = |fwd: f32, right: f32| {
        (
            0.5 * px as f32 + right * scale,
            px as f32 - 5.0 - fwd * scale,
        )
    };
    let mut grid = Paint::default();
    grid.set_color_rgba8(215, 215, 215, 255);
    for k in 0..=6 {
        let mut pb = PathBuilder::new();
        let (x0, y0) = to_px(10.0 * k as f32, -30.0);
        let (x1, y1) = to_px(10.0 * k as f32, 30.0);
        pb.move_to(x0, y0);
        pb.line_to(x1, y1);
        if let Some(path) = pb.finish() {
            pix.stroke_path(
                &path,
                &grid,
                &Stroke::default(),
                Transform::identity(),
                None,
            );
        }
    }
    let mut dot = Paint::default();
    dot.set_color_rgba8(30, 110, 200, 255);
    dot.anti_alias = true;
    for w in encoded {
        let d = 50.0 * w[2];
        let (x, y) = to_px(w[0] * d, w[1] * d);
        if let Some(path) = PathBuilder::from_circle(x, y, 3.0) {
            pix.fill_path(
                &path,
                &dot,
                tiny_skia::FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
    }
    let mut ego = Paint::default();
    ego.set_color_rgba8(200, 40, 40, 255);
    let (x, y) = to_px(0.0, 0.0);
    if let Some(rect) = tiny_skia::Rect::from_xywh(
        x - 0.925 * scale,
        y - 2.35 * scale,
        1.85 * scale,
        4.7 * scale,
    ) {
        pix.fill_rect(rect, &ego, Transform::identity(), None);
    }
    png(&pix)
}
