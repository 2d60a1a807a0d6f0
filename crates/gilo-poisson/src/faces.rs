//! Face-aware splatting across slits.
//!
//! A harmonic function jumps across a slit: next to one face `u` follows that face's values, next
//! to the other face the other's. A Gaussian lobe is smooth, so a kernel lobe that carries a face's
//! values right up to the slit spills the same values onto the far side, and the solve blurs the
//! jump over the lobes' width (opposite values on the two faces of the built-in `open-curve` read
//! 12% relative L2 against Walk on Spheres, nearly all of it along the slit).
//!
//! The cure is in the splat, not the lobes. Each face of each slit, away from its tips, gets a bit
//! ([`FaceBands`]):
//! - a kernel lobe whose z mean lies on the face carries that bit; every other lobe carries a
//!   plain bit;
//! - a pixel of the interior admits every bit, except in the **band** of a face: the pixels within
//!   `band` of the slit whose closest boundary point is on that face. They do not admit the
//!   opposite face's bit.
//!
//! The masked splat ([`gilo_raster::ANY_BIT`]) then cuts each face's lobes at the slit, and the
//! fit sees the same cut ([`gilo_fit::slicer::LobeMask`]), so it is free to let those lobes spill.
//! What the band gives up is the far face's own harmonic measure inside the band, which vanishes
//! linearly at the slit. Within `band` of a tip the faces meet and nothing is cut, since `u` is
//! continuous there. The band is `FACE_BAND_PIXELS` reference pixels wide. It is a property of the
//! kernel, kept in its metadata as [`FACE_BAND_KEY`], so every solve cuts where the fit did.

use crate::domain::Domain;
use gilo_core::{GiloError, Mixture, Result};
use gilo_fit::slicer::LobeMask;
use gilo_image::Frame;
use gilo_raster::ANY_BIT;
use std::borrow::Cow;

/// The band's width in the kernel's reference pixels: wide enough to hide lobes of about a
/// pixel's σ that straddle the slit.
pub const FACE_BAND_PIXELS: f64 = 2.0;

/// The kernel metadata key of the band's width in world units (absent: no faces are cut).
pub const FACE_BAND_KEY: &str = "face_band";

/// A pixel id that admits every lobe (the interior away from any face band).
pub const ALL_BITS: u32 = !ANY_BIT;

/// The id of a lobe on no face (and of every lobe of a domain without slits).
pub const PLAIN_LOBE: u32 = ANY_BIT | 1;

/// Faces that get their own bit, at most (two per slit; bit 0 is the plain lobes').
pub const MAX_FACES: usize = 30;

/// The faces of a domain's slits and the band that cuts them (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct FaceBands {
    band: f64,
    /// The z interval `[lo, hi)` of each face, away from its tips; face `k`'s opposite is `k ^ 1`.
    faces: Vec<(f64, f64)>,
}

impl FaceBands {
    /// The faces of `domain`'s open curves with a band `band` wide (world units), or `None`
    /// when the domain has no slit long enough to have a face beyond `band` of its tips. Past
    /// [`MAX_FACES`] faces the remaining slits are left uncut (with a warning).
    pub fn new(domain: &Domain, band: f64) -> Result<Option<Self>> {
        if !(band.is_finite() && band > 0.0) {
            return Err(GiloError::InvalidArgument(format!("the face band must be positive and finite, got {band}")));
        }
        let margin = band / domain.total_length();
        let mut faces = Vec::new();
        for (curve, span) in domain.curves().iter().zip(domain.z_spans()) {
            if curve.closed {
                continue;
            }
            let mid = 0.5 * (span.lo + span.hi);
            if mid - span.lo <= 2.0 * margin {
                continue;
            }
            faces.push((span.lo + margin, mid - margin));
            faces.push((mid + margin, span.hi - margin));
        }
        if faces.len() > MAX_FACES {
            tracing::warn!(
                slits = faces.len() / 2,
                cut = MAX_FACES / 2,
                "more slits than face bits: the first ones are cut, the rest are solved uncut"
            );
            faces.truncate(MAX_FACES);
        }
        Ok((!faces.is_empty()).then_some(Self { band, faces }))
    }

    /// The faces a kernel was fitted with: its [`FACE_BAND_KEY`] on `domain`, or `None` when it
    /// has none (a kernel fitted before faces were cut, or a domain without slits).
    pub fn of_kernel(kernel: &Mixture, domain: &Domain) -> Result<Option<Self>> {
        match kernel.meta.get(FACE_BAND_KEY) {
            None => Ok(None),
            Some(v) => {
                let bad =
                    || GiloError::Format(format!("the kernel's \"{FACE_BAND_KEY}\" is not a positive number: {v}"));
                let band = v.as_f64().filter(|b| b.is_finite() && *b > 0.0).ok_or_else(bad)?;
                Self::new(domain, band)
            }
        }
    }

    /// The band's width, world units.
    pub fn band(&self) -> f64 {
        self.band
    }

    /// The face holding boundary parameter `z`, if any.
    fn face_of(&self, z: f64) -> Option<usize> {
        let z = z.rem_euclid(1.0);
        self.faces.iter().position(|&(lo, hi)| lo <= z && z < hi)
    }

    /// The id of a kernel lobe whose z mean is `z`: its face's bit, or [`PLAIN_LOBE`].
    pub fn lobe_id(&self, z: f64) -> u32 {
        self.face_of(z).map_or(PLAIN_LOBE, |k| ANY_BIT | (2 << k))
    }

    /// The pixel ids over `frame`: 0 outside the interior, [`ALL_BITS`] inside except in a
    /// face's band, where the opposite face's bit is cleared.
    pub fn pixel_ids(&self, domain: &Domain, frame: &Frame, interior: &[bool]) -> Vec<u32> {
        (0..frame.pixels())
            .map(|p| {
                if !interior[p] {
                    return 0;
                }
                let (i, j) = ((p % frame.width as usize) as u32, (p / frame.width as usize) as u32);
                let face =
                    domain.closest_point_if_within(frame.pixel_centre(i, j), self.band).and_then(|h| self.face_of(h.z));
                match face {
                    Some(k) => ALL_BITS & !(2 << (k ^ 1)),
                    None => ALL_BITS,
                }
            })
            .collect()
    }

    /// The fit's view of the same cut: `pixels` (from [`FaceBands::pixel_ids`]) and each lobe's
    /// id from its z mean (axis 2).
    pub fn lobe_mask(&self, pixels: Vec<u32>) -> LobeMask {
        let intervals = self.faces.iter().enumerate().map(|(k, &(lo, hi))| (lo, hi, ANY_BIT | (2 << k))).collect();
        LobeMask { pixels, axis: 2, intervals, other: PLAIN_LOBE }
    }
}

/// The pixel ids of a solve on `domain` over `frame`: [`FaceBands::pixel_ids`] with faces, else
/// [`ALL_BITS`] inside and 0 outside.
pub fn pixel_ids(faces: Option<&FaceBands>, domain: &Domain, frame: &Frame, interior: &[bool]) -> Vec<u32> {
    match faces {
        Some(f) => f.pixel_ids(domain, frame, interior),
        None => interior.iter().map(|&inside| if inside { ALL_BITS } else { 0 }).collect(),
    }
}

/// The lobes of kernel `m` grouped by [`FaceBands::lobe_id`] of their mean on `axis` (z), in
/// increasing id order, empty groups left out; all of them as one [`PLAIN_LOBE`] group without
/// faces (borrowed, not copied).
pub fn split_by_face<'m>(
    m: &'m Mixture,
    faces: Option<&FaceBands>,
    axis: usize,
) -> Result<Vec<(u32, Cow<'m, Mixture>)>> {
    let Some(faces) = faces else {
        return Ok(vec![(PLAIN_LOBE, Cow::Borrowed(m))]);
    };
    let mut groups = std::collections::BTreeMap::new();
    for lobe in m.lobes() {
        let id = faces.lobe_id(lobe.mean[axis]);
        let group = match groups.entry(id) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let mut g = Mixture::new(m.dim(), m.channels())?;
                g.set_out_dim(m.out_dim())?;
                e.insert(g)
            }
        };
        group.push(lobe.weight, lobe.mean, lobe.cov)?;
    }
    Ok(groups.into_iter().map(|(id, g)| (id, Cow::Owned(g))).collect())
}
