//! A heatmap of rates as PNG: one coloured cell per (column, row), its percentage in the
//! bitmap digits (tiny-skia draws no text; the SVG twin carries the axis labels).

use tiny_skia::{Paint, Pixmap, Rect, Transform};

use super::{VizError, digits};

/// `values[row * cols + col]` in [0, 1] (NaN: no data), coloured by `rgb`.
pub fn heatmap_png(
    cols: usize,
    rows: usize,
    values: &[f64],
    rgb: &dyn Fn(f64) -> [u8; 3],
) -> Result<Vec<u8>, VizError> {
    let (cell_w, cell_h, pad) = (72u32, 48u32, 8u32);
    let width = pad * 2 + cell_w * cols as u32;
    let height = pad * 2 + cell_h * rows as u32;
    let mut pix = Pixmap::new(width, height).ok_or(VizError::Size { width, height })?;
    pix.fill(tiny_skia::Color::WHITE);
    for r in 0..rows {
        for c in 0..cols {
            let v = values[r * cols + c];
            let [cr, cg, cb] = rgb(v);
            let mut p = Paint::default();
            p.set_color_rgba8(cr, cg, cb, 255);
            let (x, y) = (
                (pad + c as u32 * cell_w) as f32,
                (pad + r as u32 * cell_h) as f32,
            );
            if let Some(rect) =
                Rect::from_xywh(x + 1.0, y + 1.0, cell_w as f32 - 2.0, cell_h as f32 - 2.0)
            {
                pix.fill_rect(rect, &p, Transform::identity(), None);
            }
            if v.is_finite() {
                let n = (100.0 * v).round() as usize;
                let digits_w = n.to_string().len() as f32 * 4.0 * 3.0;
                digits::draw_number(
                    &mut pix,
                    n,
                    x + 0.5 * (cell_w as f32 - digits_w),
                    y + 0.5 * cell_h as f32 - 7.0,
                    3,
                );
            }
        }
    }
    pix.encode_png()
        .map_err(|e| VizError::Encode(e.to_string()))
}
