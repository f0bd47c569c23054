//! Sensor arrays as pictures: RGB images and the LiDAR BEV as the policy gets them (no
//! words: they are the observation), and the waypoint encoding as a chart, for
//! `roadtest render` and for people checking what a policy sees.

use tiny_skia::Pixmap;

use super::VizError;
use super::lines::{Legend, LineChart, Series};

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
/// decoded back to metres, as seen from above: lateral offset across, distance ahead up,
/// the vehicle at the origin.
pub fn waypoints_chart(encoded: &[[f32; 3]], title: &str) -> LineChart {
    let points: Vec<(f64, f64)> = encoded
        .iter()
        .map(|w| {
            let d = 50.0 * w[2] as f64;
            (w[1] as f64 * d, w[0] as f64 * d)
        })
        .collect();
    let vehicle = Series {
        name: "vehicle (origin)".into(),
        points: vec![(0.0, 0.0)],
        markers: true,
        ..Series::default()
    };
    let waypoints = Series {
        name: format!("lane waypoints ({}, 2 m apart)", points.len()),
        points,
        markers: true,
        ..Series::default()
    };
    LineChart {
        title: title.into(),
        x_label: "lateral offset, right positive (m)".into(),
        y_label: "distance ahead (m)".into(),
        x_range: -30.0..30.0,
        y_range: -5.0..55.0,
        series: vec![waypoints, vehicle],
        legend: Legend::LowerRight,
        note: "the newest frame's `waypoints` input decoded from (x/d, y/d, min(d, 50)/50)".into(),
        size_px: Some((560, 600)),
        ..LineChart::default()
    }
}
