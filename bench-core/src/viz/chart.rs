//! One chart, two files: a [`Chart`] draws itself once on any plotters backend, and
//! [`png`] and [`svg`] pick the backend, so the picture a README shows and the vector one
//! a paper takes cannot drift apart. Text is DejaVu Sans, embedded and registered with
//! plotters' pure-Rust glyph rasteriser on first use, so a PNG has the same words on a
//! machine without fonts.

use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use tiny_skia::{IntSize, Pixmap};

use super::VizError;

/// Font family every chart names; [`png`] registers the embedded font under it.
pub const FONT: &str = "sans-serif";

/// The error a drawing call on backend `DB` returns.
pub type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Something that draws itself at a fixed size.
pub trait Chart {
    /// Width and height, px.
    fn size_px(&self) -> (u32, u32);
    /// Draw on `root`, which is `size_px` large and not yet filled.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a known-good TrueType file compiled in; failing to parse them is a
        // build defect, and the charts would come out without words: fail loudly.
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .unwrap_or_else(|_| panic!("embedded DejaVu Sans does not parse"));
    });
}

fn draw_error(e: impl std::fmt::Display) -> VizError {
    VizError::Draw(e.to_string())
}

/// The chart as PNG.
pub fn png(chart: &impl Chart) -> Result<Vec<u8>, VizError> {
    register_font();
    let (width, height) = chart.size_px();
    let mut rgb = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        chart.draw(&root).map_err(draw_error)?;
        root.present().map_err(draw_error)?;
    }
    rgb_png(&rgb, width, height)
}

/// The chart as SVG.
pub fn svg(chart: &impl Chart) -> Result<String, VizError> {
    register_font();
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, chart.size_px()).into_drawing_area();
        chart.draw(&root).map_err(draw_error)?;
        root.present().map_err(draw_error)?;
    }
    out.push('\n');
    Ok(out)
}

/// Encode packed RGB as PNG (through tiny-skia, which the map pictures use anyway).
pub fn rgb_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, VizError> {
    let size = IntSize::from_wh(width, height).ok_or(VizError::Size { width, height })?;
    let rgba: Vec<u8> = rgb
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    let pix = Pixmap::from_vec(rgba, size).ok_or(VizError::Size { width, height })?;
    pix.encode_png()
        .map_err(|e| VizError::Encode(e.to_string()))
}

/// Text to put on a picture: top-left corner (px), words, size (px), colour, and
/// whether it sits on a dark backing (to read on any colour beneath).
pub struct Label {
    /// Left edge, px.
    pub x: f32,
    /// Top edge, px.
    pub y: f32,
    /// The words.
    pub text: String,
    /// Font size, px.
    pub size_px: f64,
    /// Text colour.
    pub rgb: [u8; 3],
    /// Draw a dark backing under it.
    pub backing: bool,
}

/// Write `labels` onto an opaque pixmap: the map pictures' title, legend, scale and
/// spawn-point numbers.
pub fn label_pixmap(pix: &mut Pixmap, labels: &[Label]) {
    register_font();
    let (width, height) = (pix.width(), pix.height());
    // Premultiplied RGBA of an opaque picture is plain RGBA: drop alpha, draw, put back.
    let mut rgb: Vec<u8> = pix
        .data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        for l in labels {
            let [r, g, b] = l.rgb;
            let style = (FONT, l.size_px).into_font().color(&RGBColor(r, g, b));
            let (x, y) = (l.x as i32, l.y as i32);
            // Drawing past the edge is clipped by the backend; nothing here can fail but
            // a font lookup, which register_font has made certain.
            if l.backing {
                let (w, h) = root.estimate_text_size(&l.text, &style).unwrap_or((0, 0));
                let backing = Rectangle::new(
                    [(x - 1, y - 1), (x + w as i32 + 1, y + h as i32 + 1)],
                    RGBColor(20, 20, 20).mix(0.75).filled(),
                );
                let _ = root.draw(&backing);
            }
            let _ = root.draw(&Text::new(l.text.as_str(), (x, y), style));
        }
        let _ = root.present();
    }
    for (dst, src) in pix.data_mut().chunks_exact_mut(4).zip(rgb.chunks_exact(3)) {
        dst[..3].copy_from_slice(src);
        dst[3] = 255;
    }
}

/// Ten distinguishable colours (matplotlib's tab10), series by series.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Red (0) through yellow to green (1); grey for no data.
pub fn rate_rgb(rate: f64) -> [u8; 3] {
    if !rate.is_finite() {
        return [200, 200, 200];
    }
    let r = rate.clamp(0.0, 1.0);
    let (lo, mid, hi) = (
        [215.0, 70.0, 60.0],
        [240.0, 210.0, 90.0],
        [70.0, 170.0, 90.0],
    );
    let (a, b, t) = if r < 0.5 {
        (lo, mid, r / 0.5)
    } else {
        (mid, hi, (r - 0.5) / 0.5)
    };
    std::array::from_fn(|i| (a[i] + (b[i] - a[i]) * t).round() as u8)
}
