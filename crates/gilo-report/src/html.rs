//! A self-contained HTML page, built section by section and written atomically.
//!
//! Text is escaped; figures are inline SVG markup; images are files referenced by paths relative
//! to the page. Each heading gets an anchor, and a page with two or more headings opens with a
//! list of links to them, so a report with one section per pipeline reads as a table of contents.

use gilo_core::Result;
use gilo_core::io::write_atomically;
use std::path::Path;

/// The page style: readable text, images at their pixel size (up to a column), light tables.
const STYLE: &str = "body{font-family:sans-serif;margin:24px;max-width:1400px;color:#222}\
h2{border-bottom:1px solid #ccc;padding-bottom:4px;margin-top:32px}h3{margin-top:20px}\
figure{display:inline-block;margin:8px;vertical-align:top}\
figcaption{font-size:13px;max-width:224px}\
img{image-rendering:pixelated;width:224px;border:1px solid #ccc}\
table{border-collapse:collapse;margin:8px 0}\
td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}\
td:first-child,th:first-child{text-align:left}nav li{margin:2px 0}";

/// Escapes `&`, `<`, `>` and both quotes for HTML text and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A self-contained HTML report built section by section, written atomically.
#[derive(Debug, Clone)]
pub struct HtmlPage {
    title: String,
    /// Anchor and text of each section heading, in order.
    sections: Vec<(String, String)>,
    body: String,
}

impl HtmlPage {
    /// An empty page with a title (shown as the top heading).
    pub fn new(title: &str) -> Self {
        Self { title: title.to_string(), sections: Vec::new(), body: String::new() }
    }

    /// A section heading, listed in the page's contents.
    pub fn heading(&mut self, text: &str) -> &mut Self {
        let id = format!("s{}", self.sections.len() + 1);
        self.body += &format!("<h2 id='{id}'>{}</h2>", escape(text));
        self.sections.push((id, text.to_string()));
        self
    }

    /// A heading inside a section (not listed in the contents).
    pub fn subheading(&mut self, text: &str) -> &mut Self {
        self.body += &format!("<h3>{}</h3>", escape(text));
        self
    }

    /// A paragraph of text.
    pub fn paragraph(&mut self, text: &str) -> &mut Self {
        self.body += &format!("<p>{}</p>", escape(text));
        self
    }

    /// A two-column table of `(name, value)` rows.
    pub fn key_values(&mut self, rows: &[(String, String)]) -> &mut Self {
        let rows: Vec<Vec<String>> = rows.iter().map(|(k, v)| vec![k.clone(), v.clone()]).collect();
        self.table(&[], &rows)
    }

    /// A table with a header row (omitted when empty).
    pub fn table(&mut self, header: &[&str], rows: &[Vec<String>]) -> &mut Self {
        self.body += "<table>";
        if !header.is_empty() {
            self.body += &row("th", header.iter().copied());
        }
        for r in rows {
            self.body += &row("td", r.iter().map(String::as_str));
        }
        self.body += "</table>";
        self
    }

    /// A row of figures (SVG markup, inserted as is).
    pub fn figures(&mut self, figures: &[String]) -> &mut Self {
        self.body += "<div>";
        for fig in figures {
            self.body += &format!("<figure>{fig}</figure>");
        }
        self.body += "</div>";
        self
    }

    /// A row of captioned images, `(caption, path relative to the page)`.
    pub fn images(&mut self, images: &[(&str, &str)]) -> &mut Self {
        self.body += "<div>";
        for (caption, src) in images {
            let caption = escape(caption);
            self.body += &format!(
                "<figure><img src='{}' alt='{caption}'><figcaption>{caption}</figcaption></figure>",
                escape(src)
            );
        }
        self.body += "</div>";
        self
    }

    /// The whole document.
    pub fn html(&self) -> String {
        let title = escape(&self.title);
        let mut s = format!(
            "<!doctype html>\n<html><head><meta charset='utf-8'><title>{title}</title><style>{STYLE}</style></head>\
             <body><h1>{title}</h1>"
        );
        if self.sections.len() >= 2 {
            s += "<nav><ul>";
            for (id, text) in &self.sections {
                s += &format!("<li><a href='#{id}'>{}</a></li>", escape(text));
            }
            s += "</ul></nav>";
        }
        s + &self.body + "</body></html>\n"
    }

    /// Writes the page atomically; errors name `path`.
    pub fn write(&self, path: &Path) -> Result<()> {
        write_atomically(path, self.html().as_bytes())
    }
}

/// One table row of `tag` cells.
fn row<'a>(tag: &str, cells: impl Iterator<Item = &'a str>) -> String {
    let cells: String = cells.map(|c| format!("<{tag}>{}</{tag}>", escape(c))).collect();
    format!("<tr>{cells}</tr>")
}

/// Writes a one-section page (atomically): a title, `(name, value)` rows, figures (SVG markup)
/// and images (paths relative to the page).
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_text_and_lists_sections() {
        let mut page = HtmlPage::new("a < b");
        page.heading("one & two").paragraph("x > y").images(&[("it's", "d/i.png")]);
        let one = page.html();
        assert!(one.contains("<h1>a &lt; b</h1>") && one.contains("x &gt; y") && !one.contains("<nav>"));
        assert!(one.contains("src='d/i.png' alt='it&#39;s'"));
        page.heading("three").table(&["h"], &[vec!["<v>".into()]]);
        let two = page.html();
        assert!(two.contains("<a href='#s1'>one &amp; two</a>") && two.contains("<a href='#s2'>three</a>"));
        assert!(two.contains("<td>&lt;v&gt;</td>") && two.trim_end().ends_with("</html>"));
    }
}
