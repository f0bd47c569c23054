//! A heat map of rates in [0, 1]: one coloured cell per (column, row) with its words in
//! it, named axes, a title, a colour scale and a footnote.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::chart::{Chart, DrawResult, FONT, rate_rgb};

/// One cell: its place, its rate (NaN: no data) and up to two lines of text.
#[derive(Debug, Clone, PartialEq)]
pub struct HeatCell {
    /// Column, 0 = left.
    pub col: usize,
    /// Row, 0 = bottom.
    pub row: usize,
    /// The rate that colours it.
    pub value: f64,
    /// The large line (e.g. "97 %").
    pub label: String,
    /// The small line beneath it (e.g. "29/30").
    pub detail: String,
}

/// A titled heat map with named axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmap {
    /// Title above the plot.
    pub title: String,
    /// Names of the axes, with units.
    pub x_label: String,
    /// See `x_label`.
    pub y_label: String,
    /// Tick label of each column, left to right.
    pub columns: Vec<String>,
    /// Tick label of each row, bottom to top.
    pub rows: Vec<String>,
    /// Name of the colour scale.
    pub scale_label: String,
    /// The cells (a missing cell is left blank).
    pub cells: Vec<HeatCell>,
    /// A line of small print under the plot: what the rate is.
    pub note: String,
}

const CELL_W: u32 = 92;
const CELL_H: u32 = 58;
const LEFT: u32 = 90;
const BAR: u32 = 110;
const TOP: u32 = 50;
const BOTTOM: u32 = 80;
/// Width of one character of a row's tick label, roughly, at the labels' 13 px.
const TICK_CHAR_PX: u32 = 8;

impl Heatmap {
    /// The left margin: the y axis's title and its widest tick label.
    fn left_px(&self) -> u32 {
        let widest = self
            .rows
            .iter()
            .map(|r| r.chars().count())
            .max()
            .unwrap_or(0) as u32;
        LEFT.max(40 + TICK_CHAR_PX * widest)
    }
}

impl Chart for Heatmap {
    fn size_px(&self) -> (u32, u32) {
        let w = self.left_px() + CELL_W * self.columns.len().max(1) as u32 + BAR;
        let h = TOP + CELL_H * self.rows.len().max(1) as u32 + BOTTOM;
        (w.max(720), h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let (w, h) = self.size_px();
        let (plot, bar) = root.split_horizontally(w - BAR);
        let (cols, rows) = (self.columns.len().max(1), self.rows.len().max(1));
        // Continuous coordinates, cell k spanning [k, k + 1]: plotters' segmented integer
        // axes put a one-entry axis at the image's edge (a one-value range maps to a
        // relative, not absolute, pixel), and a study may well have one setting.
        let mut chart = ChartBuilder::on(&plot)
            .caption(&self.title, (FONT, 16))
            .margin(10)
            .margin_bottom(30)
            .x_label_area_size(44)
            .y_label_area_size(self.left_px() - 10)
            .build_cartesian_2d(0.0..cols as f64, 0.0..rows as f64)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .x_labels(0)
            .y_labels(0)
            .axis_desc_style((FONT, 14))
            .draw()?;
        let ticks = (FONT, 13).into_font().color(&BLACK);
        for (k, name) in self.columns.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(k as f64 + 0.5, 0.0));
            plot.draw(&PathElement::new(vec![(x, y), (x, y + 4)], BLACK))?;
            plot.draw(&Text::new(
                name.as_str(),
                (x, y + 7),
                ticks.pos(top_center()),
            ))?;
        }
        for (k, name) in self.rows.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(0.0, k as f64 + 0.5));
            plot.draw(&PathElement::new(vec![(x - 4, y), (x, y)], BLACK))?;
            plot.draw(&Text::new(
                name.as_str(),
                (x - 7, y),
                ticks.pos(right_center()),
            ))?;
        }
        let big = (FONT, 15).into_font().color(&BLACK).pos(center());
        let small = (FONT, 11).into_font().color(&BLACK).pos(center());
        for c in &self.cells {
            let [r, g, b] = rate_rgb(c.value);
            let (x0, y0) = (c.col as f64, c.row as f64);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, y0), (x0 + 1.0, y0 + 1.0)],
                RGBColor(r, g, b).filled(),
            )))?;
            let (x, y) = chart.backend_coord(&(x0 + 0.5, y0 + 0.5));
            plot.draw(&Text::new(c.label.as_str(), (x, y - 7), big.clone()))?;
            plot.draw(&Text::new(c.detail.as_str(), (x, y + 11), small.clone()))?;
        }
        let note = (FONT, 11).into_font().color(&BLACK);
        root.draw(&Text::new(self.note.as_str(), (12, h as i32 - 18), note))?;
        draw_scale(
            &bar,
            &self.scale_label,
            TOP as i32 + 10,
            (h - BOTTOM) as i32,
        )
    }
}

fn center() -> Pos {
    Pos::new(HPos::Center, VPos::Center)
}

fn top_center() -> Pos {
    Pos::new(HPos::Center, VPos::Top)
}

fn right_center() -> Pos {
    Pos::new(HPos::Right, VPos::Center)
}

/// The colour scale: a vertical bar from 0 % (bottom) to 100 % (top), ticked every 25 %.
fn draw_scale<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    label: &str,
    top: i32,
    bottom: i32,
) -> DrawResult<DB> {
    let (x0, x1) = (14, 32);
    let steps = 50;
    for k in 0..steps {
        let t = (k as f64 + 0.5) / steps as f64;
        let y_hi = bottom - ((bottom - top) * (k + 1)) / steps;
        let y_lo = bottom - ((bottom - top) * k) / steps;
        let [r, g, b] = rate_rgb(t);
        area.draw(&Rectangle::new(
            [(x0, y_hi), (x1, y_lo)],
            RGBColor(r, g, b).filled(),
        ))?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.stroke_width(1),
    ))?;
    let style = (FONT, 12).into_font().color(&BLACK);
    for pct in [0, 25, 50, 75, 100] {
        let y = bottom - (bottom - top) * pct / 100;
        area.draw(&PathElement::new(vec![(x1, y), (x1 + 4, y)], BLACK))?;
        area.draw(&Text::new(
            format!("{pct} %"),
            (x1 + 7, y - 6),
            style.clone(),
        ))?;
    }
    area.draw(&Text::new(label, (x0 - 4, top - 22), style))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::viz::chart;

    fn two_by_one() -> Heatmap {
        Heatmap {
            title: "rates".into(),
            x_label: "dy (m)".into(),
            y_label: "dpsi (deg)".into(),
            columns: vec!["-1".into(), "+1".into()],
            rows: vec!["0".into()],
            scale_label: "rate".into(),
            cells: vec![HeatCell {
                col: 1,
                row: 0,
                value: 0.5,
                label: "50 %".into(),
                detail: "1/2".into(),
            }],
            note: "a note".into(),
        }
    }

    #[test]
    fn the_svg_carries_title_axes_ticks_cell_words_and_scale() {
        let svg = chart::svg(&two_by_one()).unwrap();
        for words in [
            "rates",
            "dy (m)",
            "dpsi (deg)",
            "-1",
            "+1",
            "50 %",
            "1/2",
            "100 %",
            "a note",
        ] {
            assert!(
                svg.contains(&format!(">\n{words}\n<")),
                "{words} missing in {svg}"
            );
        }
    }

    #[test]
    fn the_png_has_the_chart_size_and_text_pixels() {
        let chart = two_by_one();
        let png = chart::png(&chart).unwrap();
        let pix = tiny_skia::Pixmap::decode_png(&png).unwrap();
        assert_eq!((pix.width(), pix.height()), chart.size_px());
        // The title is drawn in black somewhere in the top 40 px: words, not just cells.
        let dark_in_title = (0..40 * pix.width())
            .filter(|&i| pix.data()[i as usize * 4] < 80)
            .count();
        assert!(
            dark_in_title > 30,
            "{dark_in_title} dark pixels in the title band"
        );
    }

    #[test]
    fn a_single_row_is_drawn_as_a_full_cell() {
        // The one cell (rate 0.5) fills about a cell's area in its colour; a one-entry
        // axis once collapsed it to a line at the image's edge.
        let chart = two_by_one();
        let pix = tiny_skia::Pixmap::decode_png(&chart::png(&chart).unwrap()).unwrap();
        let [r, g, b] = rate_rgb(0.5);
        let filled = pix
            .data()
            .chunks(4)
            .filter(|p| p[0] == r && p[1] == g && p[2] == b)
            .count() as u32;
        assert!(
            filled > CELL_W * CELL_H / 2,
            "{filled} pixels of the cell's colour"
        );
    }
}
