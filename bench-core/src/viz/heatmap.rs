//! A heat map of rates in [0, 1]: one coloured cell per (column, row) with its words in
//! it, named axes, a title, a colour scale and a footnote.

use plotters::coord::Shift;
use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;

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

fn tick(labels: &[String], v: &SegmentValue<usize>) -> String {
    match v {
        SegmentValue::CenterOf(i) => labels.get(*i).cloned().unwrap_or_default(),
        _ => String::new(),
    }
}

impl Chart for Heatmap {
    fn size_px(&self) -> (u32, u32) {
        let w = LEFT + CELL_W * self.columns.len().max(1) as u32 + BAR;
        let h = TOP + CELL_H * self.rows.len().max(1) as u32 + BOTTOM;
        (w.max(720), h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let (w, h) = self.size_px();
        let (plot, bar) = root.split_horizontally(w - BAR);
        let (cols, rows) = (self.columns.len().max(1), self.rows.len().max(1));
        let mut chart = ChartBuilder::on(&plot)
            .caption(&self.title, (FONT, 16))
            .margin(10)
            .margin_bottom(30)
            .x_label_area_size(44)
            .y_label_area_size(LEFT - 10)
            .build_cartesian_2d(
                // plotters' integer ranges are inclusive: 0..n-1 is n cells.
                (0..cols - 1).into_segmented(),
                (0..rows - 1).into_segmented(),
            )?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .x_labels(cols + 1)
            .y_labels(rows + 1)
            .x_label_formatter(&|v| tick(&self.columns, v))
            .y_label_formatter(&|v| tick(&self.rows, v))
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .draw()?;
        let big = (FONT, 15).into_font().color(&BLACK).pos(center());
        let small = (FONT, 11).into_font().color(&BLACK).pos(center());
        for c in &self.cells {
            let [r, g, b] = rate_rgb(c.value);
            chart.draw_series(std::iter::once(Rectangle::new(
                [
                    (SegmentValue::Exact(c.col), SegmentValue::Exact(c.row)),
                    (
                        SegmentValue::Exact(c.col + 1),
                        SegmentValue::Exact(c.row + 1),
                    ),
                ],
                RGBColor(r, g, b).filled(),
            )))?;
            let (x, y) = chart
                .backend_coord(&(SegmentValue::CenterOf(c.col), SegmentValue::CenterOf(c.row)));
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

fn center() -> plotters::style::text_anchor::Pos {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    Pos::new(HPos::Center, VPos::Center)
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
}
