//! A 3x5 bitmap font for the digits that number spawn points; tiny-skia draws no text.

use tiny_skia::{Paint, Pixmap, Rect, Transform};

const GLYPHS: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b111, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b010, 0b010, 0b010],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

/// Draw `n` with its top-left corner at (x, y), each font pixel `px` image pixels,
/// white on a dark backing so it reads on any lane colour.
pub fn draw_number(pix: &mut Pixmap, n: usize, x: f32, y: f32, px: u32) {
    let text = n.to_string();
    let px = px as f32;
    let (w, h) = (text.len() as f32 * 4.0 * px + px, 7.0 * px);
    let mut back = Paint::default();
    back.set_color_rgba8(0, 0, 0, 170);
    if let Some(r) = Rect::from_xywh(x - px, y - px, w, h) {
        pix.fill_rect(r, &back, Transform::identity(), None);
    }
    let mut ink = Paint::default();
    ink.set_color_rgba8(255, 255, 255, 255);
    for (k, ch) in text.bytes().enumerate() {
        let glyph = GLYPHS[(ch - b'0') as usize];
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..3 {
                if bits & (0b100 >> col) != 0 {
                    let gx = x + (k as f32 * 4.0 + col as f32) * px;
                    let gy = y + row as f32 * px;
                    if let Some(r) = Rect::from_xywh(gx, gy, px, px) {
                        pix.fill_rect(r, &ink, Transform::identity(), None);
                    }
                }
            }
        }
    }
}
