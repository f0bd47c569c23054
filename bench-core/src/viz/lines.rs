//! A line chart: named series of (x, y) points, optionally drawn as steps, each with an
//! optional shaded interval band; linear or logarithmic y; a legend when there is more
//! than one series.

use std::cell::RefCell;
use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use super::chart::{Chart, DrawResult, FONT, PALETTE};

/// One line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Points, in x order.
    pub points: Vec<(f64, f64)>,
    /// (x, lo, hi) of an interval band around the line, shaded; empty: none.
    pub band: Vec<(f64, f64, f64)>,
    /// Draw as a right-continuous step function (a distribution function).
    pub steps: bool,
    /// Mark each point with a dot.
    pub markers: bool,
}

/// Where the legend sits inside the plot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Legend {
    /// Upper right corner.
    #[default]
    UpperRight,
    /// Lower right corner.
    LowerRight,
    /// Lower middle.
    LowerMiddle,
}

/// A titled line chart with named axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// Names of the axes, with units.
    pub x_label: String,
    /// See `x_label`.
    pub y_label: String,
    /// Axis ranges.
    pub x_range: Range<f64>,
    /// See `x_range`; must be positive when `y_log`.
    pub y_range: Range<f64>,
    /// Logarithmic y axis.
    pub y_log: bool,
    /// Logarithmic x axis (`x_range` must then be positive).
    pub x_log: bool,
    /// The lines, coloured in order.
    pub series: Vec<Series>,
    /// Where the legend goes.
    pub legend: Legend,
    /// A line of small print under the plot.
    pub note: String,
    /// Width and height, px (None: 760 x 460).
    pub size_px: Option<(u32, u32)>,
}

impl LineChart {
    /// The y range spanning every finite point and band of `series`, padded by 5 % of
    /// its width each side (for a log axis: the whole decades around the positive values).
    pub fn fit_y(series: &[Series], log: bool) -> Range<f64> {
        let ys = series.iter().flat_map(|s| {
            s.points
                .iter()
                .map(|p| p.1)
                .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
        });
        let ys: Vec<f64> = ys.filter(|y| y.is_finite() && (!log || *y > 0.0)).collect();
        let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() {
            return if log { 0.1..1.0 } else { 0.0..1.0 };
        }
        if log {
            let (lo, hi) = (lo.log10().floor(), hi.log10().ceil());
            10f64.powf(lo)..10f64.powf(hi.max(lo + 1.0))
        } else {
            let pad = 0.05 * (hi - lo).max(1e-9);
            (lo - pad)..(hi + pad)
        }
    }
}

const WIDTH: u32 = 760;
const HEIGHT: u32 = 460;

impl Chart for LineChart {
    fn size_px(&self) -> (u32, u32) {
        self.size_px.unwrap_or((WIDTH, HEIGHT))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let (plot, foot) = root.split_vertically(self.size_px().1 - 26);
        let note = (FONT, 11).into_font().color(&BLACK);
        foot.draw(&Text::new(self.note.as_str(), (12, 4), note))?;
        let (x, y) = (self.x_range.clone(), self.y_range.clone());
        match (self.x_log, self.y_log) {
            (false, false) => draw_lines(self, &plot, x, y),
            (false, true) => draw_lines(self, &plot, x, y.log_scale()),
            (true, false) => draw_lines(self, &plot, x.log_scale(), y),
            (true, true) => draw_lines(self, &plot, x.log_scale(), y.log_scale()),
        }
    }
}

/// Everything but the axes' kinds, generic over them.
fn draw_lines<DB, X, Y>(c: &LineChart, area: &DrawingArea<DB, Shift>, x: X, y: Y) -> DrawResult<DB>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(&c.title, (FONT, 18))
        .margin(12)
        .x_label_area_size(46)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)?;
    // plotters hands a log axis some key points twice (100 as the last of one decade and
    // the first of the next); a label already written is not written again on top.
    let (x_seen, y_seen) = (RefCell::new(Vec::new()), RefCell::new(Vec::new()));
    let (x_text, y_text) = (
        |v: &f64| once(&x_seen, tick_text_on(*v, c.x_log)),
        |v: &f64| once(&y_seen, tick_text_on(*v, c.y_log)),
    );
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(&c.x_label)
        .y_desc(&c.y_label)
        .x_label_formatter(&x_text)
        .y_label_formatter(&y_text)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210));
    // A log axis gets a grid line at every 1..9 x 10^k; its light lines between them
    // piled up near each decade, so there are none (and labels only at 1, 2, 5 x 10^k:
    // 90 and 100 ran into each other).
    if c.x_log {
        mesh.x_labels(16).x_max_light_lines(0);
    }
    if c.y_log {
        mesh.y_labels(16).y_max_light_lines(0);
    }
    mesh.draw()?;
    for (k, s) in c.series.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        if s.band.len() > 1 {
            let outline: Vec<(f64, f64)> = s
                .band
                .iter()
                .map(|b| (b.0, b.2))
                .chain(s.band.iter().rev().map(|b| (b.0, b.1)))
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(outline, color.mix(0.08))))?;
        }
        let line = if s.steps {
            steps(&s.points)
        } else {
            s.points.clone()
        };
        let drawn = chart.draw_series(LineSeries::new(line, color.stroke_width(2)))?;
        if !s.name.is_empty() {
            drawn.label(s.name.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(2))
            });
        }
        if s.markers {
            chart.draw_series(s.points.iter().map(|p| Circle::new(*p, 3, color.filled())))?;
        }
    }
    if c.series.iter().filter(|s| !s.name.is_empty()).count() > 1 {
        draw_legend(&mut chart, c.legend)?;
    }
    Ok(())
}

/// The legend box of the named series, at `legend`.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    legend: Legend,
) -> DrawResult<DB> {
    let position = match legend {
        Legend::UpperRight => SeriesLabelPosition::UpperRight,
        Legend::LowerRight => SeriesLabelPosition::LowerRight,
        Legend::LowerMiddle => SeriesLabelPosition::LowerMiddle,
    };
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .draw()?;
    Ok(())
}

/// `text`, or nothing if `seen` already holds it (and then it does).
fn once(seen: &RefCell<Vec<String>>, text: String) -> String {
    let mut seen = seen.borrow_mut();
    if text.is_empty() || seen.contains(&text) {
        return String::new();
    }
    seen.push(text.clone());
    text
}

/// [`tick_text`], or nothing on a log axis unless `v` is 1, 2 or 5 x 10^k.
fn tick_text_on(v: f64, log: bool) -> String {
    if log && v > 0.0 {
        let mantissa = v / 10f64.powf(v.log10().floor());
        if ![1.0, 2.0, 5.0, 10.0]
            .iter()
            .any(|m| (mantissa - m).abs() < 1e-6)
        {
            return String::new();
        }
    }
    tick_text(v)
}

/// A tick value as people write it: `100`, `0.25`, `0.001` (no `100.0`, no float noise).
fn tick_text(v: f64) -> String {
    let text = format!("{v:.6}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" {
        "0".into()
    } else {
        text.into()
    }
}

/// A right-continuous step function through `points`: flat until the next x, then up.
fn steps(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(points.len() * 2);
    for (k, p) in points.iter().enumerate() {
        if k > 0 {
            out.push((p.0, points[k - 1].1));
        }
        out.push(*p);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::viz::chart;

    fn two_series(log: bool) -> LineChart {
        let a = Series {
            name: "train".into(),
            points: vec![(0.0, 0.5), (10.0, 0.05)],
            ..Series::default()
        };
        let b = Series {
            name: "validation".into(),
            points: vec![(0.0, 0.6), (10.0, 0.08)],
            band: vec![(0.0, 0.55, 0.65), (10.0, 0.07, 0.09)],
            ..Series::default()
        };
        let series = vec![a, b];
        LineChart {
            title: "loss".into(),
            x_label: "step".into(),
            y_label: "loss (log)".into(),
            x_range: 0.0..10.0,
            y_range: LineChart::fit_y(&series, log),
            y_log: log,
            x_log: false,
            series,
            ..LineChart::default()
        }
    }

    #[test]
    fn a_log_axis_labels_only_1_2_5_per_decade() {
        let shown: Vec<String> = [7.0, 10.0, 20.0, 30.0, 50.0, 90.0, 100.0, 200.0, 0.5]
            .iter()
            .map(|&v| tick_text_on(v, true))
            .collect();
        assert_eq!(shown, ["", "10", "20", "", "50", "", "100", "200", "0.5"]);
        assert_eq!(tick_text_on(30.0, false), "30");
    }

    #[test]
    fn a_log_range_spans_whole_decades_and_a_linear_one_is_padded() {
        let c = two_series(true);
        assert_eq!(c.y_range, 0.01..1.0);
        let lin = LineChart::fit_y(&c.series, false);
        assert!((lin.start - (0.05 - 0.03)).abs() < 1e-12, "{lin:?}");
        assert!((lin.end - (0.65 + 0.03)).abs() < 1e-12, "{lin:?}");
        assert_eq!(LineChart::fit_y(&[], true), 0.1..1.0);
    }

    #[test]
    fn ticks_are_written_without_trailing_zeros() {
        assert_eq!(tick_text(100.0), "100");
        assert_eq!(tick_text(0.25), "0.25");
        assert_eq!(tick_text(0.1 + 0.2), "0.3");
        assert_eq!(tick_text(-0.0), "0");
        assert_eq!(tick_text(-3.0), "-3");
    }

    #[test]
    fn steps_hold_each_value_until_the_next_x() {
        let s = steps(&[(0.0, 0.0), (1.0, 0.5), (3.0, 1.0)]);
        assert_eq!(
            s,
            vec![(0.0, 0.0), (1.0, 0.0), (1.0, 0.5), (3.0, 0.5), (3.0, 1.0)]
        );
    }

    #[test]
    fn the_svg_has_title_axis_names_tick_values_and_a_legend() {
        let svg = chart::svg(&two_series(true)).unwrap();
        for words in ["loss", "step", "loss (log)", "train", "validation"] {
            assert!(
                svg.contains(&format!(">\n{words}\n<")),
                "{words} missing in {svg}"
            );
        }
        // Tick values on both axes: numbers, not just lines.
        let ticks = tick_labels(&svg);
        assert!(ticks.contains(&"10"), "x ticks: {ticks:?}");
        assert!(ticks.contains(&"0.1"), "log y ticks: {ticks:?}");
    }

    /// The numeric text elements of an SVG chart: its tick labels.
    fn tick_labels(svg: &str) -> Vec<&str> {
        svg.split("</text>")
            .filter_map(|t| t.rsplit('>').next())
            .map(str::trim)
            .filter(|t| t.parse::<f64>().is_ok())
            .collect()
    }

    #[test]
    fn a_log_axis_writes_each_label_once() {
        // A study's minutes axis: plotters gives 100 as a key point of two decades.
        let points = vec![(7.0, 0.8), (30.0, 0.99), (60.0, 0.99), (200.0, 0.99)];
        let chart = LineChart {
            x_range: 5.0..300.0,
            x_log: true,
            y_range: 0.0..1.0,
            series: vec![Series {
                points,
                ..Series::default()
            }],
            ..LineChart::default()
        };
        let svg = chart::svg(&chart).unwrap();
        let ticks = tick_labels(&svg);
        for label in ["10", "20", "50", "100", "200"] {
            let n = ticks.iter().filter(|t| **t == label).count();
            assert_eq!(n, 1, "{label} written {n} times: {ticks:?}");
        }
    }
}
