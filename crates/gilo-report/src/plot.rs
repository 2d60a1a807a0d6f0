//! SVG plots: line and point series over linear or logarithmic axes, with ticks and a legend
//! beside the plot area.
//!
//! Non-finite points, and non-positive ones on a logarithmic axis, are left out. Log axes tick
//! at powers of ten (or at their ends when the data spans less than a decade); linear axes tick
//! at steps of 1, 2 or 5 times a power of ten.

use crate::html::escape;

/// How an axis maps values to positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// Proportional to the value.
    Linear,
    /// Proportional to log₁₀ of the value.
    Log,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// A polyline through the points (with a dot at each when there are at most 12).
    Line,
    /// Large dots only: single measurements beside a curve.
    Points,
}

/// One named series of `(x, y)` points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// The points, drawn in the given order.
    pub points: Vec<(f64, f64)>,
    /// Line or points.
    pub mark: Mark,
    /// Index into the palette (series with the same index share a colour).
    pub colour: usize,
}

impl Series {
    /// A polyline series coloured by `colour` (an index into the palette).
    pub fn line(name: &str, points: Vec<(f64, f64)>, colour: usize) -> Self {
        Self { name: name.to_string(), points, mark: Mark::Line, colour }
    }

    /// A point series coloured by `colour`.
    pub fn points(name: &str, points: Vec<(f64, f64)>, colour: usize) -> Self {
        Self { name: name.to_string(), points, mark: Mark::Points, colour }
    }
}

/// Axis labels and scales of a plot.
#[derive(Debug, Clone, Copy)]
pub struct Axes<'a> {
    /// Label under the x axis.
    pub x_label: &'a str,
    /// Label beside the y axis.
    pub y_label: &'a str,
    /// Scale of the x axis.
    pub x: Scale,
    /// Scale of the y axis.
    pub y: Scale,
}

const PALETTE: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];
const WIDTH: f64 = 620.0;
const HEIGHT: f64 = 330.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 190.0;
const TOP: f64 = 30.0;
const BOTTOM: f64 = 46.0;

/// One axis: its scale and the range of transformed values it shows.
struct Range {
    scale: Scale,
    lo: f64,
    hi: f64,
}

impl Range {
    fn of(scale: Scale, values: impl Iterator<Item = f64>) -> Self {
        let t = |v: f64| if scale == Scale::Log { v.log10() } else { v };
        let (lo, hi) = values.map(t).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let (lo, hi) = match (lo.is_finite(), hi > lo) {
            (false, _) => (0.0, 1.0),
            (true, true) => (lo, hi),
            (true, false) => (lo - 0.5, lo + 0.5),
        };
        let margin = 0.05 * (hi - lo);
        Self { scale, lo: lo - margin, hi: hi + margin }
    }

    fn shows(&self, v: f64) -> bool {
        shown(self.scale, v)
    }

    /// The fraction of the axis at value `v`.
    fn fraction(&self, v: f64) -> f64 {
        let t = if self.scale == Scale::Log { v.log10() } else { v };
        (t - self.lo) / (self.hi - self.lo)
    }

    /// Tick values and their labels.
    fn ticks(&self) -> Vec<(f64, String)> {
        match self.scale {
            Scale::Log => {
                let decades: Vec<i32> = (self.lo.ceil() as i32..=self.hi.floor() as i32).collect();
                if decades.len() >= 2 {
                    let stride = decades.len().div_ceil(6);
                    decades.iter().step_by(stride).map(|&k| (10f64.powi(k), format!("1e{k}"))).collect()
                } else {
                    [self.lo, self.hi].map(|t| (10f64.powf(t), format!("{:.2e}", 10f64.powf(t)))).to_vec()
                }
            }
            Scale::Linear => {
                let raw = (self.hi - self.lo) / 6.0;
                let base = 10f64.powf(raw.log10().floor());
                let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * base).find(|s| *s >= raw).unwrap_or(10.0 * base);
                let digits = (-step.log10().floor()).max(0.0) as usize;
                let first = (self.lo / step).ceil() as i64;
                let last = (self.hi / step).floor() as i64;
                (first..=last).map(|k| k as f64 * step).map(|v| (v, format!("{v:.digits$}"))).collect()
            }
        }
    }
}

/// Renders an SVG plot of `series` with a title, axis labels and scales.
pub fn svg_plot(title: &str, axes: Axes, series: &[Series]) -> String {
    let (x_range, y_range) = (
        Range::of(axes.x, series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).filter(|v| shown(axes.x, *v))),
        Range::of(axes.y, series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).filter(|v| shown(axes.y, *v))),
    );
    let (pw, ph) = (WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM);
    let px = |x: f64| LEFT + x_range.fraction(x) * pw;
    let py = |y: f64| TOP + (1.0 - y_range.fraction(y)) * ph;
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{WIDTH}' height='{HEIGHT}' viewBox='0 0 {WIDTH} {HEIGHT}' \
         font-family='sans-serif' font-size='11'><rect width='100%' height='100%' fill='white'/>\
         <text x='{}' y='18' text-anchor='middle' font-size='14'>{}</text>\
         <rect x='{LEFT}' y='{TOP}' width='{pw}' height='{ph}' fill='none' stroke='#444'/>\
         <text x='{}' y='{}' text-anchor='middle'>{}</text>\
         <text x='14' y='{}' transform='rotate(-90 14 {})' text-anchor='middle'>{}</text>",
        LEFT + pw / 2.0,
        escape(title),
        LEFT + pw / 2.0,
        HEIGHT - 8.0,
        escape(&label(axes.x_label, axes.x)),
        TOP + ph / 2.0,
        TOP + ph / 2.0,
        escape(&label(axes.y_label, axes.y)),
    );
    let has_points = series.iter().any(|se| se.points.iter().any(|p| x_range.shows(p.0) && y_range.shows(p.1)));
    if has_points {
        for (v, text) in x_range.ticks() {
            let x = px(v);
            s += &format!(
                "<line x1='{x:.1}' y1='{TOP}' x2='{x:.1}' y2='{}' stroke='#e4e4e4'/>\
                 <text x='{x:.1}' y='{}' text-anchor='middle'>{text}</text>",
                TOP + ph,
                TOP + ph + 15.0
            );
        }
        for (v, text) in y_range.ticks() {
            let y = py(v);
            s += &format!(
                "<line x1='{LEFT}' y1='{y:.1}' x2='{}' y2='{y:.1}' stroke='#e4e4e4'/>\
                 <text x='{}' y='{:.1}' text-anchor='end'>{text}</text>",
                LEFT + pw,
                LEFT - 5.0,
                y + 4.0
            );
        }
    }
    for (i, se) in series.iter().enumerate() {
        let c = PALETTE[se.colour % PALETTE.len()];
        let pts: Vec<(f64, f64)> = se
            .points
            .iter()
            .filter(|p| x_range.shows(p.0) && y_range.shows(p.1))
            .map(|&(x, y)| (px(x), py(y)))
            .collect();
        let radius = match se.mark {
            Mark::Line => {
                let path: Vec<String> = pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                s += &format!("<polyline fill='none' stroke='{c}' stroke-width='1.5' points='{}'/>", path.join(" "));
                if pts.len() <= 12 { 2.5 } else { 0.0 }
            }
            Mark::Points => 5.0,
        };
        if radius > 0.0 {
            for (x, y) in &pts {
                s += &format!("<circle cx='{x:.1}' cy='{y:.1}' r='{radius}' fill='{c}' stroke='white'/>");
            }
        }
        let ly = TOP + 8.0 + 16.0 * i as f64;
        let lx = LEFT + pw + 12.0;
        s += &match se.mark {
            Mark::Line => {
                format!("<line x1='{lx}' y1='{ly}' x2='{}' y2='{ly}' stroke='{c}' stroke-width='2'/>", lx + 16.0)
            }
            Mark::Points => format!("<circle cx='{}' cy='{ly}' r='5' fill='{c}'/>", lx + 8.0),
        };
        s += &format!("<text x='{}' y='{}'>{}</text>", lx + 22.0, ly + 4.0, escape(&se.name));
    }
    s + "</svg>"
}

/// Whether `v` can be placed on an axis of `scale`.
fn shown(scale: Scale, v: f64) -> bool {
    v.is_finite() && (scale == Scale::Linear || v > 0.0)
}

fn label(text: &str, scale: Scale) -> String {
    if scale == Scale::Log { format!("{text} (log)") } else { text.to_string() }
}

/// The log-log speed-against-error plot: wall seconds on x, relative L2 on y.
pub fn speed_against_error(title: &str, series: &[Series]) -> String {
    let axes = Axes { x_label: "seconds", y_label: "relative L2", x: Scale::Log, y: Scale::Log };
    svg_plot(title, axes, series)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plots_are_closed_svg_and_skip_unshowable_points() {
        let series = [
            Series::line("WoS", vec![(0.01, 0.5), (0.1, 0.15), (1.0, 0.05), (f64::NAN, 1.0)], 0),
            Series::points("ours <fast>", vec![(0.002, 0.01), (-1.0, 0.1)], 0),
        ];
        let svg = speed_against_error("Speed & error", &series);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(svg.contains("Speed &amp; error") && svg.contains("ours &lt;fast&gt;"));
        assert!(svg.contains(">1e-2<") && !svg.contains("NaN"));
        assert_eq!(svg.matches("<circle").count(), 3 + 1 + 1, "3 line dots, 1 point, 1 legend mark");
        let empty = svg_plot("none", Axes { x_label: "x", y_label: "y", x: Scale::Linear, y: Scale::Log }, &[]);
        assert!(empty.ends_with("</svg>") && !empty.contains("NaN") && !empty.contains("inf"));
    }

    #[test]
    fn linear_ticks_are_round() {
        let r = Range::of(Scale::Linear, [0.0, 9.3].into_iter());
        let ticks: Vec<String> = r.ticks().into_iter().map(|t| t.1).collect();
        assert_eq!(ticks, ["0", "2", "4", "6", "8"]);
    }
}
