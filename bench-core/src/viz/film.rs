//! The frames of an episode's video (`roadtest replay --video`): the policy's camera
//! (224 px), the LiDAR's bird's-eye view, a top-down map around the ego (the route, the
//! path driven so far, the other cars, a marker where each event happened) and a strip
//! with the time, speed, the action's three pedals and a timeline of the judge's events.
//! Frames are packed RGB, [`WIDTH_PX`] x [`HEIGHT_PX`]; the encoders are [`super::video`]'s.

use tiny_skia::{FillRule, PathBuilder, Pixmap, PremultipliedColorU8, Rect, Stroke, Transform};

use super::chart::{self, Label};
use super::{VizError, stroke};
use crate::contract::{BEV_CELLS, BEV_X_MAX_M, CAMERA_RENDER_PX};
use crate::episode::policy::Action;
use crate::eval::run::replay::event;
use crate::geom::{Point2, Pose2};
use crate::world::map::RoadMap;
use crate::world::scene::ground::{fill_polygon, paint};

/// Frame width, px (a multiple of 16, as video codecs like).
pub const WIDTH_PX: u32 = 704;
/// Frame height, px.
pub const HEIGHT_PX: u32 = 336;
const PAD_PX: u32 = 8;
const HEADER_PX: u32 = 24;
const PANEL_PX: u32 = CAMERA_RENDER_PX as u32;
/// The map panel's scale: 224 px show 90 m.
const MAP_PX_PER_M: f64 = 2.5;
/// Room around the town's bounds in the map picture, m.
const MAP_MARGIN_M: f64 = 60.0;
const BEV_ZOOM: u32 = 3;
const GRASS: [u8; 3] = [92, 122, 76];
const BACKDROP: [u8; 3] = [28, 28, 32];

/// What each event looks like: its bit, colour and the words for it.
pub const EVENTS: [(u8, [u8; 3], &str); 4] = [
    (event::PROP_CONTACT, [255, 150, 0], "touched a prop"),
    (event::VEHICLE_CONTACT, [235, 45, 45], "touched a car"),
    (event::LEFT_ROAD, [240, 220, 40], "left the driving lanes"),
    (
        event::INTERVENTION,
        [200, 80, 230],
        "safety driver stepped in",
    ),
];

/// What stays the same through the episode.
pub struct Scenery<'a> {
    /// The town.
    pub map: &'a RoadMap,
    /// The planned route (empty in free drive).
    pub route: &'a [Point2],
    /// The props' footprints.
    pub props: Vec<[Point2; 4]>,
    /// Words for the header: run, episode, town, policy, outcome.
    pub title: String,
    /// The episode's length in steps (for the timeline).
    pub total_steps: usize,
    /// The ego's half length and half width, m.
    pub ego_half_m: (f64, f64),
}

/// One moment: what the car sees and does after step `step` (0-based).
pub struct Shot<'a> {
    /// The step just simulated.
    pub step: usize,
    /// Seconds since the start.
    pub time_s: f64,
    /// The camera image, `224 * 224 * 3` values in [0, 1].
    pub rgb_224: &'a [f32],
    /// The LiDAR BEV, `BEV_CELLS^2` values in [0, 1] (row 0 nearest).
    pub bev: &'a [f32],
    /// The ego's pose.
    pub pose: Pose2,
    /// The ego's speed, m/s.
    pub speed_mps: f64,
    /// The action that acted.
    pub action: Action,
    /// The other cars' footprints.
    pub cars: &'a [[Point2; 4]],
}

/// Makes the frames, keeping what accumulates (the driven path, the event markers).
pub struct Filmer {
    town: Pixmap,
    lo: Point2,
    hi: Point2,
    title: String,
    total_steps: usize,
    ego_half_m: (f64, f64),
    last: Option<Point2>,
    /// (step, event bits) of every step with an event so far.
    timeline: Vec<(usize, u8)>,
}

/// Where a world point (m) lands in the picture of the town with bounds `lo`..`hi`.
fn town_px(lo: Point2, hi: Point2, x: f64, y: f64) -> (f32, f32) {
    (
        ((x - lo.x + MAP_MARGIN_M) * MAP_PX_PER_M) as f32,
        ((hi.y + MAP_MARGIN_M - y) * MAP_PX_PER_M) as f32,
    )
}

fn pixel(rgb: [u8; 3]) -> PremultipliedColorU8 {
    PremultipliedColorU8::from_rgba(rgb[0], rgb[1], rgb[2], 255).expect("opaque colour")
}

fn byte(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

fn rect(pix: &mut Pixmap, x: f32, y: f32, w: f32, h: f32, rgb: [u8; 3]) {
    if let Some(r) = Rect::from_xywh(x, y, w.max(0.0), h.max(0.0)) {
        pix.fill_rect(r, &paint(rgb, 255), Transform::identity(), None);
    }
}

fn label(x: u32, y: u32, text: String, size_px: f64, rgb: [u8; 3]) -> Label {
    Label {
        x: x as f32,
        y: y as f32,
        text,
        size_px,
        rgb,
        backing: true,
    }
}

impl Filmer {
    /// The town drawn once (roads, props, the route), ready for the episode's frames.
    pub fn new(scenery: &Scenery) -> Result<Self, VizError> {
        let (lo, hi) = scenery.map.bounds();
        let w = ((hi.x - lo.x + 2.0 * MAP_MARGIN_M) * MAP_PX_PER_M).ceil() as u32;
        let h = ((hi.y - lo.y + 2.0 * MAP_MARGIN_M) * MAP_PX_PER_M).ceil() as u32;
        let mut town = Pixmap::new(w, h).ok_or(VizError::Size {
            width: w,
            height: h,
        })?;
        town.fill(tiny_skia::Color::from_rgba8(
            GRASS[0], GRASS[1], GRASS[2], 255,
        ));
        let to_px = |x: f64, y: f64| town_px(lo, hi, x, y);
        crate::world::scene::paint_road(&mut town, scenery.map, &to_px, &super::lane_color, &|y| {
            if y { [236, 200, 40] } else { [240, 240, 240] }
        });
        for quad in &scenery.props {
            fill_polygon(
                &mut town,
                quad.iter().map(|c| to_px(c.x, c.y)),
                &paint([70, 62, 58], 255),
            );
        }
        stroke(
            &mut town,
            scenery.route.iter().map(|p| to_px(p.x, p.y)),
            [40, 140, 255],
            3.0,
            160,
        );
        Ok(Self {
            town,
            lo,
            hi,
            title: scenery.title.clone(),
            total_steps: scenery.total_steps.max(1),
            ego_half_m: scenery.ego_half_m,
            last: None,
            timeline: Vec::new(),
        })
    }

    fn to_px(&self, x: f64, y: f64) -> (f32, f32) {
        town_px(self.lo, self.hi, x, y)
    }

    /// The frame of `shot`, packed RGB. Every step is [`Self::remember`]ed first, filmed
    /// or not, so the path and the events of the steps between frames are drawn too.
    pub fn frame(&self, shot: &Shot) -> Vec<u8> {
        let mut canvas = Pixmap::new(WIDTH_PX, HEIGHT_PX).expect("frame size");
        canvas.fill(tiny_skia::Color::from_rgba8(
            BACKDROP[0],
            BACKDROP[1],
            BACKDROP[2],
            255,
        ));
        let top = HEADER_PX;
        let (cam_x, bev_x, map_x) = (PAD_PX, 2 * PAD_PX + PANEL_PX, 3 * PAD_PX + 2 * PANEL_PX);
        self.camera(&mut canvas, shot, cam_x, top);
        bev(&mut canvas, shot.bev, bev_x, top);
        let panel = self.map_panel(shot);
        blit(&mut canvas, &panel, map_x, top);
        let mut labels = vec![
            label(PAD_PX, 4, self.title.clone(), 13.0, [240, 240, 240]),
            label(
                cam_x + 3,
                top + 3,
                "camera 224 px".into(),
                11.0,
                [255, 255, 255],
            ),
            label(
                bev_x + 3,
                top + 3,
                format!("LiDAR BEV, {BEV_X_MAX_M:.0} m ahead"),
                11.0,
                [255, 255, 255],
            ),
            label(
                map_x + 3,
                top + 3,
                "map, 90 m across, north up".into(),
                11.0,
                [255, 255, 255],
            ),
        ];
        labels.extend(self.strip(&mut canvas, shot));
        chart::label_pixmap(&mut canvas, &labels);
        canvas
            .data()
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect()
    }

    /// Step `step` (0-based) ended at `pose` with `events`: the path driven and the event
    /// markers are drawn onto the town for good, and the events put on the timeline.
    pub fn remember(&mut self, step: usize, pose: &Pose2, events: u8) {
        let here = pose.position_m;
        if let Some(last) = self.last {
            let seg = [self.to_px(last.x, last.y), self.to_px(here.x, here.y)];
            stroke(&mut self.town, seg.into_iter(), [255, 150, 30], 2.0, 255);
        }
        self.last = Some(here);
        if events != 0 {
            self.timeline.push((step, events));
            let (x, y) = self.to_px(here.x, here.y);
            for (bit, rgb, _) in EVENTS {
                if events & bit != 0 {
                    ring(&mut self.town, x, y, 5.0, rgb);
                }
            }
        }
    }

    fn camera(&self, canvas: &mut Pixmap, shot: &Shot, x0: u32, y0: u32) {
        let px = CAMERA_RENDER_PX;
        if shot.rgb_224.len() != px * px * 3 {
            return;
        }
        let w = canvas.width() as usize;
        let data = canvas.pixels_mut();
        for r in 0..px {
            for c in 0..px {
                let at = (r * px + c) * 3;
                let rgb = [shot.rgb_224[at], shot.rgb_224[at + 1], shot.rgb_224[at + 2]].map(byte);
                data[(y0 as usize + r) * w + x0 as usize + c] = pixel(rgb);
            }
        }
    }

    /// 224 px of the town around the ego, with the cars and the ego on it.
    fn map_panel(&self, shot: &Shot) -> Pixmap {
        let mut panel = Pixmap::new(PANEL_PX, PANEL_PX).expect("panel size");
        let (ex, ey) = self.to_px(shot.pose.position_m.x, shot.pose.position_m.y);
        let (ox, oy) = (
            ex.round() as i64 - PANEL_PX as i64 / 2,
            ey.round() as i64 - PANEL_PX as i64 / 2,
        );
        let (tw, th) = (self.town.width() as i64, self.town.height() as i64);
        let src = self.town.pixels();
        let grass = pixel(GRASS);
        for (i, out) in panel.pixels_mut().iter_mut().enumerate() {
            let (x, y) = (
                ox + (i as i64 % PANEL_PX as i64),
                oy + (i as i64 / PANEL_PX as i64),
            );
            *out = if (0..tw).contains(&x) && (0..th).contains(&y) {
                src[(y * tw + x) as usize]
            } else {
                grass
            };
        }
        let local = |p: &Point2| {
            let (x, y) = self.to_px(p.x, p.y);
            (x - ox as f32, y - oy as f32)
        };
        for quad in shot.cars {
            fill_polygon(
                &mut panel,
                quad.iter().map(local),
                &paint(super::VEHICLE_RGB, 255),
            );
        }
        let (l, w) = self.ego_half_m;
        let p = &shot.pose;
        let ego = [
            p.from_local(-l, -w),
            p.from_local(l, -w),
            p.from_local(l, w),
            p.from_local(-l, w),
        ];
        fill_polygon(
            &mut panel,
            ego.iter().map(local),
            &paint([60, 210, 255], 255),
        );
        let nose = [
            p.from_local(l, 0.0),
            p.from_local(0.2 * l, -w),
            p.from_local(0.2 * l, w),
        ];
        fill_polygon(
            &mut panel,
            nose.iter().map(local),
            &paint([10, 40, 80], 255),
        );
        panel
    }

    /// The strip under the panels: time and speed, the pedals, the timeline.
    fn strip(&self, canvas: &mut Pixmap, shot: &Shot) -> Vec<Label> {
        let y0 = HEADER_PX + PANEL_PX + PAD_PX;
        let text = [240, 240, 240];
        let mut labels = vec![label(
            PAD_PX,
            y0,
            format!(
                "{:6.2} s   step {:5}   {:5.2} m/s",
                shot.time_s, shot.step, shot.speed_mps
            ),
            13.0,
            text,
        )];
        let a = shot.action;
        let bar_w = 120.0;
        for (k, (name, value, rgb, centred)) in [
            ("throttle", a.throttle, [70, 200, 90], false),
            ("brake", a.brake, [230, 60, 50], false),
            ("steer", a.steer, [80, 150, 255], true),
        ]
        .into_iter()
        .enumerate()
        {
            let x = (PAD_PX + 300 + k as u32 * 132) as f32;
            let y = (y0 + 4) as f32;
            rect(canvas, x, y + 14.0, bar_w, 8.0, [70, 70, 76]);
            let v = value.clamp(-1.0, 1.0);
            if centred {
                let mid = x + bar_w / 2.0;
                let len = v * bar_w / 2.0;
                rect(canvas, mid.min(mid + len), y + 14.0, len.abs(), 8.0, rgb);
                rect(canvas, mid - 0.5, y + 12.0, 1.0, 12.0, text);
            } else {
                rect(canvas, x, y + 14.0, v.max(0.0) * bar_w, 8.0, rgb);
            }
            labels.push(label(
                x as u32,
                y0 - 4,
                format!("{name} {value:+.2}"),
                11.0,
                text,
            ));
        }
        // The timeline: the whole episode, how far it is, and each event so far.
        let (tx, ty, tw) = (
            PAD_PX as f32,
            (y0 + 36) as f32,
            (WIDTH_PX - 2 * PAD_PX) as f32,
        );
        rect(canvas, tx, ty, tw, 10.0, [70, 70, 76]);
        let at = |step: usize| tx + tw * (step + 1) as f32 / self.total_steps as f32;
        rect(canvas, tx, ty, at(shot.step) - tx, 10.0, [130, 130, 140]);
        for &(step, bits) in &self.timeline {
            for (bit, rgb, _) in EVENTS {
                if bits & bit != 0 {
                    rect(canvas, at(step) - 1.0, ty - 3.0, 2.0, 16.0, rgb);
                }
            }
        }
        let mut x = PAD_PX;
        for (bit, rgb, words) in EVENTS {
            let n = self.timeline.iter().filter(|(_, b)| b & bit != 0).count();
            labels.push(label(x, y0 + 52, format!("{words}: {n}"), 11.0, rgb));
            x += 172;
        }
        labels
    }
}

fn ring(pix: &mut Pixmap, x: f32, y: f32, radius: f32, rgb: [u8; 3]) {
    if let Some(c) = PathBuilder::from_circle(x, y, radius) {
        let stroke = Stroke {
            width: 2.0,
            ..Stroke::default()
        };
        pix.stroke_path(&c, &paint(rgb, 255), &stroke, Transform::identity(), None);
        if let Some(dot) = PathBuilder::from_circle(x, y, 1.5) {
            pix.fill_path(
                &dot,
                &paint(rgb, 255),
                FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
    }
}

/// The BEV as [`super::bev_png`] draws it (far rows on top), zoomed, centred in its panel.
fn bev(canvas: &mut Pixmap, bev: &[f32], x0: u32, y0: u32) {
    let n = BEV_CELLS;
    rect(
        canvas,
        x0 as f32,
        y0 as f32,
        PANEL_PX as f32,
        PANEL_PX as f32,
        [0, 0, 0],
    );
    if bev.len() != n * n {
        return;
    }
    let side = n * BEV_ZOOM as usize;
    let off = (PANEL_PX as usize - side) / 2;
    let w = canvas.width() as usize;
    let data = canvas.pixels_mut();
    for r in 0..side {
        for c in 0..side {
            let (cr, cc) = (r / BEV_ZOOM as usize, c / BEV_ZOOM as usize);
            let v = bev[(n - 1 - cr) * n + cc].sqrt();
            let b = byte(v);
            data[(y0 as usize + off + r) * w + x0 as usize + off + c] =
                pixel([b, b, byte(0.15 + 0.85 * v)]);
        }
    }
}

fn blit(canvas: &mut Pixmap, src: &Pixmap, x0: u32, y0: u32) {
    let (w, sw) = (canvas.width() as usize, src.width() as usize);
    let from = src.pixels();
    let to = canvas.pixels_mut();
    for r in 0..src.height() as usize {
        let at = (y0 as usize + r) * w + x0 as usize;
        to[at..at + sw].copy_from_slice(&from[r * sw..(r + 1) * sw]);
    }
}
