//! The training curve: train and validation loss against step, log scale, as SVG (with
//! labels) and PNG (tiny-skia draws no text: steps are numbered with bench-core's digit
//! font, the legend is the colours named in the SVG: blue train, orange validation).

use tiny_skia::{Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use crate::train::HistoryRow;

const W: f64 = 720.0;
const H: f64 = 400.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 50.0;
const TRAIN_RGB: [u8; 3] = [31, 119, 180];
const VAL_RGB: [u8; 3] = [255, 127, 14];

struct Scale {
    max_step: f64,
    lo: f64,
    hi: f64,
}

impl Scale {
    fn of(rows: &[HistoryRow]) -> Option<Self> {
        let vals: Vec<f64> = rows
            .iter()
            .flat_map(|r| [r.train_loss, r.val_loss])
            .filter(|v| v.is_finite() && *v > 0.0)
            .collect();
        let lo = vals.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let max_step = rows.last()?.step as f64;
        (lo.is_finite() && hi.is_finite()).then(|| Self {
            max_step,
            lo: lo.log10().floor(),
            hi: hi.log10().ceil().max(lo.log10().floor() + 1.0),
        })
    }
    fn x(&self, step: usize) -> f64 {
        LEFT + (W - LEFT - RIGHT) * step as f64 / self.max_step.max(1.0)
    }
    fn y(&self, v: f64) -> f64 {
        let t = (v.max(1e-12).log10() - self.lo) / (self.hi - self.lo);
        TOP + (H - TOP - BOTTOM) * (1.0 - t)
    }
}

fn points(rows: &[HistoryRow], s: &Scale, val: bool) -> Vec<(f64, f64)> {
    rows.iter()
        .map(|r| {
            (
                s.x(r.step),
                s.y(if val { r.val_loss } else { r.train_loss }),
            )
        })
        .collect()
}

/// The loss curve as SVG, titled, with labelled axes and a legend.
pub fn svg(title: &str, rows: &[HistoryRow]) -> String {
    let Some(s) = Scale::of(rows) else {
        return String::new();
    };
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{LEFT}\" y=\"22\" font-size=\"14\">{title}</text>\n"
    );
    for e in (s.lo as i32)..=(s.hi as i32) {
        let y = s.y(10f64.powi(e));
        out.push_str(&format!(
            "<line x1=\"{LEFT}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">1e{e}</text>\n",
            W - RIGHT,
            LEFT - 6.0,
            y + 4.0
        ));
    }
    out.push_str(&format!(
        "<text x=\"{LEFT}\" y=\"{:.1}\">0</text><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">step {}</text>\n",
        H - BOTTOM + 18.0,
        W - RIGHT,
        H - BOTTOM + 18.0,
        s.max_step
    ));
    for (val, [r, g, b], name) in [
        (false, TRAIN_RGB, "train loss (mean since last evaluation)"),
        (true, VAL_RGB, "validation loss"),
    ] {
        let pts: Vec<String> = points(rows, &s, val)
            .iter()
            .map(|(x, y)| format!("{x:.1},{y:.1}"))
            .collect();
        out.push_str(&format!(
            "<polyline fill=\"none\" stroke=\"rgb({r},{g},{b})\" stroke-width=\"2\" points=\"{}\"/>\n",
            pts.join(" ")
        ));
        let ly = if val { H - 12.0 } else { H - 28.0 };
        out.push_str(&format!(
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"14\" height=\"4\" fill=\"rgb({r},{g},{b})\"/><text x=\"{:.1}\" y=\"{:.1}\">{name}</text>\n",
            LEFT + 120.0,
            ly - 4.0,
            LEFT + 140.0,
            ly
        ));
    }
    out.push_str("</svg>\n");
    out
}

/// The loss curve as PNG.
pub fn png(rows: &[HistoryRow]) -> Result<Vec<u8>, String> {
    let mut pix = Pixmap::new(W as u32, H as u32).ok_or("curve: no pixmap")?;
    pix.fill(tiny_skia::Color::WHITE);
    let Some(s) = Scale::of(rows) else {
        return pix.encode_png().map_err(|e| e.to_string());
    };
    let mut grid = Paint::default();
    grid.set_color_rgba8(220, 220, 220, 255);
    for e in (s.lo as i32)..=(s.hi as i32) {
        let y = s.y(10f64.powi(e)) as f32;
        if let Some(r) = Rect::from_xywh(LEFT as f32, y, (W - LEFT - RIGHT) as f32, 1.0) {
            pix.fill_rect(r, &grid, Transform::identity(), None);
        }
    }
    for (val, [r, g, b]) in [(false, TRAIN_RGB), (true, VAL_RGB)] {
        let pts = points(rows, &s, val);
        let mut pb = PathBuilder::new();
        for (i, (x, y)) in pts.iter().enumerate() {
            if i == 0 {
                pb.move_to(*x as f32, *y as f32);
            } else {
                pb.line_to(*x as f32, *y as f32);
            }
        }
        if pts.len() == 1 {
            pb.line_to(pts[0].0 as f32 + 1.0, pts[0].1 as f32);
        }
        if let Some(path) = pb.finish() {
            let mut paint = Paint::default();
            paint.set_color_rgba8(r, g, b, 255);
            paint.anti_alias = true;
            let stroke = Stroke {
                width: 2.0,
                ..Stroke::default()
            };
            pix.stroke_path(&path, &paint, &stroke, Transform::identity(), None);
        }
    }
    bench_core::viz::digits::draw_number(&mut pix, 0, LEFT as f32, (H - BOTTOM + 10.0) as f32, 2);
    let last = s.max_step as usize;
    let digits = last.to_string().len() as f64 * 8.0;
    bench_core::viz::digits::draw_number(
        &mut pix,
        last,
        (W - RIGHT - digits) as f32,
        (H - BOTTOM + 10.0) as f32,
        2,
    );
    pix.encode_png().map_err(|e| e.to_string())
}
