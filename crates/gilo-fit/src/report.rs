//! `report.json` and `report.html` of a fit: the loss curve (inline SVG), the fitted image, the
//! reference and the error image side by side, and every figure with its units.

use gilo_core::io::AtomicFile;
use gilo_core::{GiloError, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// One logged point of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistoryPoint {
    /// Iteration.
    pub iteration: usize,
    /// Training loss of that iteration's slice.
    pub loss: f64,
    /// PSNR (dB) over all slices, of the tone-mapped values, when evaluated.
    pub psnr: Option<f64>,
    /// Relative L2 of the linear values over all slices, when evaluated.
    pub rel_l2: Option<f64>,
    /// Lobes at that iteration.
    pub lobes: usize,
}

/// Renders an SVG polyline plot of `(x, y)` series, with axes labels.
pub fn svg_plot(title: &str, x_label: &str, y_label: &str, series: &[(&str, Vec<(f64, f64)>)], log_y: bool) -> String {
    let (w, h, pad) = (560.0, 300.0, 48.0);
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|(_, s)| s.iter().copied())
        .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_y || *y > 0.0))
        .collect();
    let ty = |y: f64| if log_y { y.log10() } else { y };
    let (x0, x1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(ty(p.1)), b.max(ty(p.1))));
    let span = |a: f64, b: f64| if b > a { b - a } else { 1.0 };
    let sx = |x: f64| pad + (x - x0) / span(x0, x1) * (w - 2.0 * pad);
    let sy = |y: f64| h - pad - (ty(y) - y0) / span(y0, y1) * (h - 2.0 * pad);
    let colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"];
    let mut s = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='11'>\
         <rect width='100%' height='100%' fill='white'/><text x='{}' y='16' text-anchor='middle' font-size='13'>{title}</text>\
         <line x1='{pad}' y1='{}' x2='{}' y2='{}' stroke='black'/><line x1='{pad}' y1='{pad}' x2='{pad}' y2='{}' stroke='black'/>\
         <text x='{}' y='{}' text-anchor='middle'>{x_label}</text>\
         <text x='12' y='{}' transform='rotate(-90 12 {})' text-anchor='middle'>{y_label}{}</text>",
        w / 2.0,
        h - pad,
        w - pad,
        h - pad,
        h - pad,
        w / 2.0,
        h - 10.0,
        h / 2.0,
        h / 2.0,
        if log_y { " (log)" } else { "" }
    );
    if pts.is_empty() {
        return s + "</svg>";
    }
    for (k, v) in [(x0, sx(x0)), (x1, sx(x1))] {
        s += &format!("<text x='{v}' y='{}' text-anchor='middle'>{k:.3}</text>", h - pad + 14.0);
    }
    for yv in [y0, y1] {
        let shown = if log_y { 10f64.powf(yv) } else { yv };
        let py = h - pad - (yv - y0) / span(y0, y1) * (h - 2.0 * pad);
        s += &format!("<text x='{}' y='{py}' text-anchor='end'>{shown:.3e}</text>", pad - 4.0);
    }
    for (i, (name, data)) in series.iter().enumerate() {
        let c = colours[i % colours.len()];
        let path: Vec<String> = data
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_y || *y > 0.0))
            .map(|&(x, y)| format!("{:.1},{:.1}", sx(x), sy(y)))
            .collect();
        s += &format!("<polyline fill='none' stroke='{c}' stroke-width='1.5' points='{}'/>", path.join(" "));
        if data.len() <= 12 {
            for p in &path {
                let (px, py) = p.split_once(',').unwrap_or(("0", "0"));
                s += &format!("<circle cx='{px}' cy='{py}' r='3' fill='{c}'/>");
            }
        }
        s += &format!("<text x='{}' y='{}' fill='{c}'>{name}</text>", w - pad - 120.0, pad + 14.0 * i as f64);
    }
    s + "</svg>"
}

/// Writes `report.json` (atomically) from a serialisable report.
pub fn write_json(path: &Path, report: &impl Serialize) -> Result<()> {
    let located = |e: std::io::Error| GiloError::Io(e).in_file(path);
    let mut f = AtomicFile::create(path).map_err(located)?;
    serde_json::to_writer_pretty(&mut f, report).map_err(|e| located(e.into()))?;
    f.commit().map_err(located)
}

/// Writes an HTML page (atomically) with a title, figures (SVG markup), images (paths relative
/// to the page) and a table of `(name, value)` rows.
pub fn write_html(
    path: &Path,
    title: &str,
    figures: &[String],
    images: &[(&str, &str)],
    rows: &[(String, String)],
) -> Result<()> {
    let mut page = HtmlPage::new(title);
    page.key_values(rows).figures(figures).images(images);
    page.write(path)
}

/// A self-contained HTML report built section by section, written atomically.
#[derive(Debug, Clone)]
pub struct HtmlPage {
    html: String,
}

/// Escapes `&`, `<` and `>` for HTML text.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

impl HtmlPage {
    /// A page with a title and the report style.
    pub fn new(title: &str) -> Self {
        let title = escape(title);
        Self {
            html: format!(
                "<!doctype html><html><head><meta charset='utf-8'><title>{title}</title><style>\
                 body{{font-family:sans-serif;margin:24px}}figure{{display:inline-block;margin:8px;vertical-align:top}}\
                 img{{image-rendering:pixelated;max-width:520px;border:1px solid #ccc}}table{{border-collapse:collapse;margin:8px 0}}\
                 td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}</style></head><body><h1>{title}</h1>"
            ),
        }
    }

    /// A section heading.
    pub fn heading(&mut self, text: &str) -> &mut Self {
        self.html += &format!("<h2>{}</h2>", escape(text));
        self
    }

    /// A paragraph of text.
    pub fn paragraph(&mut self, text: &str) -> &mut Self {
        self.html += &format!("<p>{}</p>", escape(text));
        self
    }

    /// A two-column table of `(name, value)` rows.
    pub fn key_values(&mut self, rows: &[(String, String)]) -> &mut Self {
        let rows: Vec<Vec<String>> = rows.iter().map(|(k, v)| vec![k.clone(), v.clone()]).collect();
        self.table(&[], &rows)
    }

    /// A table with a header row (omitted when empty).
    pub fn table(&mut self, header: &[&str], rows: &[Vec<String>]) -> &mut Self {
        self.html += "<table>";
        if !header.is_empty() {
            self.html +=
                &format!("<tr>{}</tr>", header.iter().map(|h| format!("<th>{}</th>", escape(h))).collect::<String>());
        }
        for row in rows {
            self.html +=
                &format!("<tr>{}</tr>", row.iter().map(|c| format!("<td>{}</td>", escape(c))).collect::<String>());
        }
        self.html += "</table>";
        self
    }

    /// A row of figures (SVG markup, inserted as is).
    pub fn figures(&mut self, figures: &[String]) -> &mut Self {
        self.html += "<div>";
        for fig in figures {
            self.html += &format!("<figure>{fig}</figure>");
        }
        self.html += "</div>";
        self
    }

    /// A row of captioned images (paths relative to the page).
    pub fn images(&mut self, images: &[(&str, &str)]) -> &mut Self {
        self.html += "<div>";
        for (caption, src) in images {
            self.html += &format!("<figure><img src='{src}'><figcaption>{}</figcaption></figure>", escape(caption));
        }
        self.html += "</div>";
        self
    }

    /// Writes the page atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let located = |e: std::io::Error| GiloError::Io(e).in_file(path);
        let mut f = AtomicFile::create(path).map_err(located)?;
        f.write_all(self.html.as_bytes()).map_err(located)?;
        f.write_all(b"</body></html>\n").map_err(located)?;
        f.commit().map_err(located)
    }
}
