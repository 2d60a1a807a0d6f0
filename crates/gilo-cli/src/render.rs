//! `gilo mix render`: splats a 2D mixture into an image, EXR (linear) or PNG (preview), on the
//! GPU or the CPU path (gilo-raster), optionally through a patch mask.

use crate::args::{load, load_json, parse_list};
use clap::Args;
use gilo_core::GiloError;
use gilo_image::Filter;
use gilo_image::read_mask_png;
use gilo_raster::cutoff::DEFAULT_TOLERANCE;
use gilo_raster::{Backend, PatchMask, RenderOptions, render_mixture_report};
use std::path::{Path, PathBuf};

/// Options of `gilo mix render`.
#[derive(Args)]
pub struct RenderArgs {
    /// 2D mixture file (.json or .safetensors); every channel (1..=4) is rendered.
    pub mix: PathBuf,
    /// Image size, WxH.
    #[arg(long)]
    pub size: String,
    /// World domain x0,y0,x1,y1; pixel (i, j) samples x0 + (i+½)(x1−x0)/W, y0 + (j+½)(y1−y0)/H,
    /// row 0 being the first row of the file.
    #[arg(long, allow_hyphen_values = true)]
    pub domain: String,
    /// Output image: .exr (linear; Y, R,G or R,G,B(,A)) or .png (tone- or colour-mapped preview).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Where the rasteriser runs.
    #[arg(long, value_enum, default_value_t = Backend::default())]
    pub backend: Backend,
    /// How a lobe is sampled at a pixel.
    #[arg(long, value_enum, default_value_t = Filter::default())]
    pub filter: Filter,
    /// Relative mass each lobe may lose to its cutoff (L1 error ≤ tolerance · Σ|w|).
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// A global L1 budget instead: the whole image may lose at most `budget · Σ|w|`, shared out
    /// by weight and footprint, so light, wide lobes are cut hardest or dropped.
    #[arg(long, conflicts_with = "tolerance")]
    pub budget: Option<f64>,
    /// Patch-id mask: a greyscale or indexed PNG of the output size.
    #[arg(long, requires = "patch_ids")]
    pub mask: Option<PathBuf>,
    /// JSON array (or {"patch_ids": [...]}) of one u32 patch id per lobe: a lobe adds where the
    /// mask equals its id; an id with the top bit (2^31) set adds where it shares any other bit
    /// with the mask value.
    #[arg(long, requires = "mask")]
    pub patch_ids: Option<PathBuf>,
}

/// Parses `WxH`.
/// Reads the patch ids file: a JSON array of non-negative integers < 2^32.
fn read_patch_ids(path: &Path) -> Result<Vec<u32>, GiloError> {
    let v = load_json(path)?;
    let list = match &v {
        serde_json::Value::Array(a) => a,
        serde_json::Value::Object(o) => match o.get("patch_ids") {
            Some(serde_json::Value::Array(a)) => a,
            _ => return Err(GiloError::Format("expected an array or {\"patch_ids\": [...]}".into()).in_file(path)),
        },
        _ => return Err(GiloError::Format("expected an array of patch ids".into()).in_file(path)),
    };
    list.iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_u64()
                .and_then(|u| u32::try_from(u).ok())
                .ok_or_else(|| GiloError::Format(format!("patch id {i} is not a u32: {x}")).in_file(path))
        })
        .collect()
}

/// Runs `gilo mix render`.
pub fn run(a: RenderArgs) -> Result<(), GiloError> {
    let ext = a.output.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("exr" | "png")) {
        return Err(GiloError::InvalidArgument(format!(
            "-o {}: the output must end in .exr or .png",
            a.output.display()
        )));
    }
    let mixture = load(&a.mix)?;
    let (width, height) = crate::args::parse_size(&a.size)?;
    let d: Vec<f64> = parse_list(&a.domain, "--domain")?;
    let domain: [f64; 4] =
        d.try_into().map_err(|_| GiloError::InvalidArgument("--domain needs four numbers x0,y0,x1,y1".into()))?;
    let mut opts = RenderOptions::new(width, height, domain);
    opts.backend = a.backend;
    opts.filter = a.filter;
    opts.tolerance = a.tolerance;
    opts.budget = a.budget;
    if let (Some(mask), Some(ids)) = (&a.mask, &a.patch_ids) {
        let mask_img = read_mask_png(mask)?;
        let patch_ids = read_patch_ids(ids)?;
        if patch_ids.len() != mixture.len() {
            return Err(GiloError::Dimension(format!(
                "{} patch ids for {} lobes in {}",
                patch_ids.len(),
                mixture.len(),
                a.mix.display()
            ))
            .in_file(ids));
        }
        if (mask_img.width, mask_img.height) != (width, height) {
            return Err(GiloError::Dimension(format!(
                "mask is {}x{}, the image is {width}x{height}",
                mask_img.width, mask_img.height
            ))
            .in_file(mask));
        }
        opts.mask = Some(PatchMask { mask: mask_img, patch_ids });
    }
    let (image, report) = render_mixture_report(&mixture, &opts).map_err(|e| e.in_file(&a.mix))?;
    image.write(&a.output)?;
    println!(
        "rendered {} lobes into {}x{}x{} on {} ({}) in {:.3} s: {} tile pairs, {:.3e} evaluations; max |value| {:.4e} -> {}",
        mixture.len(),
        width,
        height,
        image.channels,
        report.backend,
        report.device,
        report.seconds,
        report.stats.pairs,
        report.stats.evaluations as f64,
        image.max_abs(),
        a.output.display()
    );
    Ok(())
}
