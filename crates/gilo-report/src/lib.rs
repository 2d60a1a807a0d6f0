//! gilo-report: the one home of what every gilo report is made of, so the pipelines (Poisson,
//! fitting, spectral, and the PRT work to come) write their pages the same way.
//!
//! * [`html`]: [`HtmlPage`], a self-contained page built section by section (headings, tables,
//!   inline SVG figures, captioned images relative to the page), written atomically.
//! * [`plot`]: SVG line and scatter plots with linear or logarithmic axes, among them the
//!   log-log speed-against-error plot ([`plot::speed_against_error`]).
//! * [`json`]: pretty JSON files written atomically ([`write_json`]).
//! * [`timing`]: the median wall time of repeated runs ([`median_seconds`]).
//!
//! Image metrics (masked relative L2, MSE, PSNR) live with the image type, in
//! `gilo_image::metrics`. Every file goes through `gilo_core::io::write_atomically` (temporary
//! sibling, fsync, rename), and errors name the file.

pub mod html;
pub mod json;
pub mod plot;
pub mod timing;

pub use html::HtmlPage;
pub use json::write_json;
pub use plot::{Axes, Scale, Series, svg_plot};
pub use timing::median_seconds;
