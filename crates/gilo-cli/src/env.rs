//! `gilo env convert`: environment maps between the equirectangular and the equal-area
//! octahedral layouts, conserving `∫L dω` (see `gilo_scene::envmap`).

use clap::{Args, Subcommand, ValueEnum};
use gilo_core::GiloError;
use gilo_image::Image;
use gilo_scene::{EnvMap, Layout};
use serde_json::json;
use std::path::PathBuf;

/// Environment-map commands.
#[derive(Subcommand)]
pub enum EnvCommand {
    /// Resamples a map into the other layout: each output texel is the solid-angle-weighted
    /// mean of the input over its footprint, so ∫L dω is kept.
    Convert(ConvertArgs),
}

/// A layout on the command line.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LayoutArg {
    /// Latitude–longitude, W×H with W = 2H, row 0 at the zenith (+y).
    Equirect,
    /// The equal-area octahedral square (Clarberg 2008, pbrt-v4's convention), N×N.
    Octahedral,
}

impl From<LayoutArg> for Layout {
    fn from(a: LayoutArg) -> Layout {
        match a {
            LayoutArg::Equirect => Layout::Equirect,
            LayoutArg::Octahedral => Layout::Octahedral,
        }
    }
}

/// Options of `gilo env convert`.
#[derive(Args)]
pub struct ConvertArgs {
    /// The input map (.exr, .hdr or .png).
    input: PathBuf,
    /// The output layout.
    #[arg(long)]
    to: LayoutArg,
    /// The input layout [default: octahedral for a square map, equirect otherwise].
    #[arg(long)]
    from: Option<LayoutArg>,
    /// Output size: N×N for octahedral, 2N×N for equirect.
    #[arg(long)]
    size: u32,
    /// Degrees added to φ of the input map (a turn about +y).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    env_rotate: f64,
    /// The output image (.exr linear, or .png preview).
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs an env command.
pub fn run(cmd: EnvCommand) -> Result<(), GiloError> {
    match cmd {
        EnvCommand::Convert(a) => convert(a),
    }
}

fn convert(a: ConvertArgs) -> Result<(), GiloError> {
    if !a.env_rotate.is_finite() {
        return Err(GiloError::InvalidArgument(format!("--env-rotate {} is not a finite angle", a.env_rotate)));
    }
    let image = Image::read(&a.input)?;
    let from = a.from.map(Layout::from).unwrap_or(if image.width == image.height {
        Layout::Octahedral
    } else {
        Layout::Equirect
    });
    let source = EnvMap::new(image, from).map_err(|e| e.in_file(&a.input))?.with_rotation(a.env_rotate);
    let to = Layout::from(a.to);
    let (width, height) = match to {
        Layout::Octahedral => (a.size, a.size),
        Layout::Equirect => (a.size.saturating_mul(2), a.size),
    };
    let out = source.resample(to, width, height)?;
    let (before, after) = (source.integral(), out.integral());
    out.into_image().write(&a.output)?;
    let row = json!({
        "input": a.input.display().to_string(),
        "output": a.output.display().to_string(),
        "from": from.to_string(),
        "to": to.to_string(),
        "size": [width, height],
        "integral_in": before,
        "integral_out": after,
        "integral_ratio": after.iter().zip(&before).map(|(y, x)| y / x).collect::<Vec<_>>(),
    });
    println!("{row}");
    Ok(())
}
