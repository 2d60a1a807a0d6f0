//! The runtime solve (the paper's Fig. 8): boundary values as a 1D mixture, the kernel applied in
//! closed form with culling (MATH.md §2), the output mixture splatted with the interior mask and
//! each slit's faces cut apart ([`crate::faces`]) under the rasteriser's error budget, the
//! image divided by the kernel's unit response ([`Solver`]), and its boundary layer
//! interpolated along the normal ([`crate::layer`]). On the CPU the same sum is splatted by
//! kernel lobe, without forming the pairs ([`SolveMethod::Conditional`], [`crate::conditional`]).

use crate::boundary::{SpanValues, fit_samples_adaptive, split_by_span};
use crate::conditional::ConditionalSplat;
use crate::domain::Domain;
use crate::faces::{FaceBands, pixel_ids, split_by_face};
use crate::layer::BoundaryLayer;
use gilo_core::{CullPolicy, CullStats, GiloError, Mixture, Result, ops};
use gilo_image::{Image, MaskImage};
use gilo_raster::render::{Backend, PatchMask, RenderOptions, render_mixture, runs_on_cpu};
use std::time::Instant;

/// A solve's image and its measurements.
#[derive(Debug, Clone)]
pub struct Solution {
    /// u over the domain's bounding box (0 outside the domain), normalised and with the boundary
    /// layer as the settings ask.
    pub image: Image,
    /// The 2D output mixture `K[g]` (neither normalised nor layered: both act on the image);
    /// empty for [`SolveMethod::Conditional`], which forms no output lobes.
    pub output: Mixture,
    /// The splat id of each output lobe (its kernel lobe's face of a slit, [`crate::faces`]):
    /// a re-render of `output` must use them, with the solve's pixel ids, to keep the cut.
    pub patch_ids: Vec<u32>,
    /// Culling statistics of the apply (for [`SolveMethod::Conditional`], only the pair count:
    /// none is dropped).
    pub stats: CullStats,
    /// Seconds spent in apply (for [`SolveMethod::Conditional`], tabulating each kernel lobe's
    /// blurred boundary values), and in splatting (with the normalisation and the boundary
    /// layer, when the solve has them).
    pub seconds: (f64, f64),
}

/// The CLI's default rasteriser budget for a solve: `∫|K[g] − K_ε[g]| ≤ 10⁻⁴ Σ|w|` over the
/// output lobes, before the division by the unit response (≈ 1 inside, at least 0.05). That is
/// the bound of the uniform default τ = 10⁻⁴ ([`gilo_raster::cutoff::DEFAULT_TOLERANCE`]), met
/// with less work. Looser budgets are faster but measurable: on the disk's 500-source case,
/// against the closed form, ε = 10⁻³ raised the MSE by 22% and 10⁻² by 485% (the demo's
/// culling table).
pub const DEFAULT_BUDGET: f64 = 1e-4;

/// How a solve evaluates `K[g]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum SolveMethod {
    /// Where the splat runs on the CPU path ([`runs_on_cpu`]), `conditional` for boundary values
    /// of at least [`AUTO_CONDITIONAL_LOBES`] lobes and, for fewer, whichever the cost model of
    /// [`SplatWork`](crate::conditional::SplatWork) finds cheaper; `pairs` on a GPU.
    #[default]
    Auto,
    /// The closed-form apply to output lobes, culled, then splatted (the paper's Fig. 8) on the
    /// settings' backend.
    Pairs,
    /// Each kernel lobe's x-marginal splatted with its z-conditional read from a table of the
    /// blurred boundary values ([`crate::conditional`]): no output lobes, no culling, no budget;
    /// the CPU only (also when the settings' backend is a GPU).
    Conditional,
}

/// [`SolveMethod::Auto`] on the CPU takes the conditional solve from this many input lobes
/// without weighing the two methods' work, which costs `O(I·J)` to count
/// ([`SplatWork`](crate::conditional::SplatWork)). In the cost model's calibration (the shipped
/// star and octopus, 3000 lobes each, CPU) the conditional solve was faster for 31 random input
/// lobes at 128², 256² and 512²: 4.6–23× than unculled pairs, 1.2–2.3× than pairs culled at mass
/// 1e-6. The demo's timing table had it 3–11× faster than culled pairs for 100 and 500.
pub const AUTO_CONDITIONAL_LOBES: usize = 32;

impl SolveMethod {
    /// Whether a solve by `self` on `backend` may use the conditional solve (always for
    /// [`SolveMethod::Conditional`]; for [`SolveMethod::Auto`] on the CPU path).
    fn may_condition(self, backend: Backend) -> bool {
        match self {
            Self::Auto => runs_on_cpu(backend),
            Self::Pairs => false,
            Self::Conditional => true,
        }
    }

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Pairs => "pairs",
            Self::Conditional => "conditional",
        }
    }
}

/// How a solve trades accuracy for speed, and where it splats.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveSettings {
    /// How `K[g]` is evaluated.
    pub method: SolveMethod,
    /// Which (kernel lobe, input lobe) pairs the apply drops ([`CullPolicy`]); pairs only.
    pub cull: CullPolicy,
    /// The rasteriser's global relative L1 budget ε for the output lobes
    /// ([`gilo_raster::budget`]); `None` keeps every lobe's full footprint (τ = 1e-4 each); pairs
    /// only.
    pub budget: Option<f64>,
    /// Where the rasteriser runs.
    pub backend: Backend,
    /// Divide by the kernel's unit response so constants are reproduced exactly ([`Solver`]).
    pub normalise: bool,
    /// Interpolate u along the normal within a reference pixel of the boundary, between its
    /// boundary value and the kernel's solution further in ([`crate::layer`]); only when
    /// normalising, since the layer reads the solution.
    pub boundary_layer: bool,
}

impl Default for SolveSettings {
    /// No culling, no budget, normalised with the boundary layer, the default backend.
    fn default() -> Self {
        Self::exact(Backend::default())
    }
}

impl SolveSettings {
    /// No culling and no budget, normalised, with the boundary layer: the most accurate solve
    /// of the kernel.
    pub fn exact(backend: Backend) -> Self {
        Self {
            method: SolveMethod::Auto,
            cull: CullPolicy::NONE,
            budget: None,
            backend,
            normalise: true,
            boundary_layer: true,
        }
    }

    /// Rejects bad culling thresholds and budgets outside (0, 1).
    pub fn check(&self) -> Result<()> {
        self.cull.check()?;
        self.budget.map_or(Ok(()), gilo_raster::budget::check_budget)
    }
}

/// The render options of a solve of `kernel`: the bounding box, the pixel ids of the interior
/// and of the kernel's face bands ([`FaceBands::of_kernel`]), and the settings' backend and
/// budget. The patch ids are left empty: one per output lobe, by [`FaceBands::lobe_id`] of its
/// kernel lobe's z mean (or [`PLAIN_LOBE`](crate::faces::PLAIN_LOBE)), is the caller's to set.
pub fn solve_options(
    kernel: &Mixture,
    domain: &Domain,
    width: u32,
    height: u32,
    settings: &SolveSettings,
) -> Result<RenderOptions> {
    let frame = domain.grid(width, height)?;
    let interior = domain.interior(&frame);
    let faces = FaceBands::of_kernel(kernel, domain)?;
    let ids = pixel_ids(faces.as_ref(), domain, &frame, &interior);
    Ok(options_with_ids(domain, ids, (width, height), Vec::new(), settings))
}

/// The render options of a solve with its pixel and lobe ids.
fn options_with_ids(
    domain: &Domain,
    ids: Vec<u32>,
    (width, height): (u32, u32),
    patch_ids: Vec<u32>,
    settings: &SolveSettings,
) -> RenderOptions {
    let mut o = RenderOptions::new(width, height, domain.bbox());
    o.backend = settings.backend;
    o.budget = settings.budget;
    o.mask = Some(PatchMask { mask: MaskImage { width, height, ids }, patch_ids });
    o
}

/// Boundary samples of the unit function behind [`Solver`]'s normaliser.
const UNIT_SAMPLES: usize = 1024;

/// Below this the unit response is taken as this (pixels the kernel barely covers).
pub const MIN_UNIT_RESPONSE: f32 = 0.05;

/// A kernel ready to solve on one domain at one size: the render options and, when
/// normalising, the kernel's unit response `m(x) = K[1](x)`, computed once.
///
/// **Normalisation.** The harmonic measure is a probability measure: `∫ P(x, z) dz = 1` at every
/// interior point, so constants are reproduced exactly. A fitted kernel breaks this next to the
/// boundary, where `P(x, ·)` tends to a delta its lobes cannot follow, and a mass error there
/// becomes an error in u of the size of g itself (up to 0.74 of max |f| on the shipped star).
/// Dividing by the kernel's own unit response, `u = K[g] / max(K[1], MIN_UNIT_RESPONSE)`, makes
/// the operator reproduce constants again (a Shepard correction); it stays linear in g. `K[1]`
/// is the solve of unit boundary values fitted as a CSV is ([`unit_values`]).
pub struct Solver<'a> {
    kernel: &'a Mixture,
    domain: &'a Domain,
    size: (u32, u32),
    settings: SolveSettings,
    /// The unit response and the seconds it took, when normalising.
    unit: Option<(Image, f64)>,
    interior: Vec<bool>,
    /// The kernel's face cut on the domain, if it has one ([`crate::faces`]).
    faces: Option<FaceBands>,
    /// The splat's pixel ids: the interior and the faces' bands.
    pixel_ids: Vec<u32>,
    /// The boundary layer, when the settings ask for it and the kernel records its reference.
    layer: Option<BoundaryLayer>,
    /// The kernel prepared for [`SolveMethod::Conditional`].
    conditional: Option<ConditionalSplat>,
}

impl<'a> Solver<'a> {
    /// Checks the kernel (one channel) and the settings and, when they normalise, solves unit
    /// boundary values once.
    pub fn new(kernel: &'a Mixture, domain: &'a Domain, size: (u32, u32), settings: &SolveSettings) -> Result<Self> {
        settings.check()?;
        kernel.kernel_split("the Poisson kernel")?;
        if kernel.channels() != 1 {
            return Err(GiloError::Dimension(format!("a Poisson kernel has one channel, not {}", kernel.channels())));
        }
        let frame = domain.grid(size.0, size.1)?;
        let interior = domain.interior(&frame);
        let faces = FaceBands::of_kernel(kernel, domain)?;
        let pixel_ids = pixel_ids(faces.as_ref(), domain, &frame, &interior);
        let layer = if settings.normalise && settings.boundary_layer {
            let layer = BoundaryLayer::of_kernel(kernel, domain, &frame, &interior);
            if layer.is_none() {
                tracing::warn!("the kernel records no reference grid (provenance.reference): no boundary layer");
            }
            layer
        } else {
            None
        };
        let conditional = if settings.method.may_condition(settings.backend) {
            Some(ConditionalSplat::new(kernel, domain, &frame, faces.as_ref(), pixel_ids.clone())?)
        } else {
            None
        };
        let mut solver = Self {
            kernel,
            domain,
            size,
            settings: *settings,
            unit: None,
            interior,
            faces,
            pixel_ids,
            layer,
            conditional,
        };
        if settings.normalise {
            let start = Instant::now();
            let unit = solver.splat(&unit_values(domain)?)?.image;
            solver.unit = Some((unit, start.elapsed().as_secs_f64()));
        }
        Ok(solver)
    }

    /// The unit response `K[1]` (when normalising) and the seconds it took, once per solver.
    pub fn unit_response(&self) -> Option<(&Image, f64)> {
        self.unit.as_ref().map(|(u, t)| (u, *t))
    }

    /// The kernel.
    pub fn kernel(&self) -> &Mixture {
        self.kernel
    }

    /// The domain.
    pub fn domain(&self) -> &Domain {
        self.domain
    }

    /// The output size `(W, H)`.
    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// The settings.
    pub fn settings(&self) -> &SolveSettings {
        &self.settings
    }

    /// How this solver evaluates `K[g]` for boundary values `g` (the settings' method, resolved
    /// for the backend and, for [`SolveMethod::Auto`], for `g`: from [`AUTO_CONDITIONAL_LOBES`]
    /// lobes the conditional solve, below it the cheaper by the cost model of
    /// [`SplatWork`](crate::conditional::SplatWork)).
    pub fn method_for(&self, g: &Mixture) -> Result<SolveMethod> {
        self.method_for_values(g.len(), &SpanValues::new(g, &self.domain.z_spans())?)
    }

    /// [`Solver::method_for`] for boundary values of `lobes` lobes, split by span as `values`.
    fn method_for_values(&self, lobes: usize, values: &SpanValues) -> Result<SolveMethod> {
        Ok(match (&self.conditional, self.settings.method) {
            (None, _) => SolveMethod::Pairs,
            (Some(c), SolveMethod::Auto) if lobes < AUTO_CONDITIONAL_LOBES => {
                if c.work(values, &self.settings.cull)?.conditional_is_cheaper() {
                    SolveMethod::Conditional
                } else {
                    SolveMethod::Pairs
                }
            }
            (Some(_), _) => SolveMethod::Conditional,
        })
    }

    /// Solves for boundary values `g`: `u = Σ_c K_c[g_c]`, span by span (one per boundary curve):
    /// the kernel lobes of span `c` (by their z mean, [`split_by_span`]) meet only the lobes of
    /// `g` on that span, with their copies at `z ± p_c` on a closed span
    /// ([`SpanValues::input_for`]); then splatted and, when normalising, divided by the unit
    /// response. The output holds every span's lobes (unnormalised), and the culling statistics
    /// summed over the spans (also in its `meta.cull`). Last, the boundary layer's pixels are
    /// interpolated along the normal ([`crate::layer`]).
    pub fn solve(&self, g: &Mixture) -> Result<Solution> {
        let mut s = self.splat(g)?;
        let start = Instant::now();
        if let Some((unit, _)) = &self.unit {
            normalise(&mut s.image, unit, &self.interior);
        }
        if let Some(layer) = &self.layer {
            let values = SpanValues::new(g, &self.domain.z_spans())?.binned();
            layer.apply(&mut s.image, &|z| values.eval(z));
        }
        s.seconds.1 += start.elapsed().as_secs_f64();
        Ok(s)
    }

    /// The boundary layer this solver corrects, if any ([`crate::layer`]).
    pub fn boundary_layer(&self) -> Option<&BoundaryLayer> {
        self.layer.as_ref()
    }

    /// [`Solver::solve`] without the normalisation: `K[g]` splatted.
    fn splat(&self, g: &Mixture) -> Result<Solution> {
        let policy = &self.settings.cull;
        let spans = self.domain.z_spans();
        let values = SpanValues::new(g, &spans)?;
        let (nx, _) = self.kernel.kernel_split("the Poisson kernel")?;
        let t0 = Instant::now();
        if let (Some(conditional), SolveMethod::Conditional) =
            (&self.conditional, self.method_for_values(g.len(), &values)?)
        {
            let (image, seconds) = conditional.render(&values)?;
            let pairs_total = (self.kernel.len() * g.len()) as u64;
            let stats = CullStats {
                pairs_total,
                pairs_evaluated: 0,
                pairs_kept: 0,
                dropped_mass_exact: vec![0.0],
                dropped_mass_bound: vec![0.0],
            };
            let output = Mixture::new(nx, 1)?;
            return Ok(Solution { image, output, patch_ids: Vec::new(), stats, seconds });
        }
        let mut output = Mixture::new(nx, self.kernel.channels().max(g.channels()))?;
        let mut stats: Option<CullStats> = None;
        let mut patch_ids = Vec::new();
        for (c, part) in split_by_span(self.kernel, &spans, nx)?.iter().enumerate() {
            let input = values.input_for(c, part)?;
            for (id, group) in split_by_face(part, self.faces.as_ref(), nx)? {
                let (out, more) = ops::apply(&group, &input, policy)?;
                patch_ids.resize(patch_ids.len() + out.len(), id);
                output.extend_from(&out)?;
                match stats.as_mut() {
                    Some(total) => add_stats(total, &more),
                    None => stats = Some(more),
                }
            }
        }
        let stats = stats.ok_or_else(|| GiloError::InvalidArgument("the domain has no curve".into()))?;
        output.meta.insert("cull".into(), stats.to_json(policy));
        let t1 = Instant::now();
        let (width, height) = self.size;
        let options =
            options_with_ids(self.domain, self.pixel_ids.clone(), (width, height), patch_ids.clone(), &self.settings);
        let image = render_mixture(&output, &options)?;
        let seconds = (t1.duration_since(t0).as_secs_f64(), t1.elapsed().as_secs_f64());
        Ok(Solution { image, output, patch_ids, stats, seconds })
    }
}

/// The kernel's unit response `K[1]` on `domain` at `size` under `settings` (culling, budget,
/// backend; never normalised): the divisor of a normalised solve ([`Solver`]).
pub fn unit_response(kernel: &Mixture, domain: &Domain, size: (u32, u32), settings: &SolveSettings) -> Result<Image> {
    let raw = SolveSettings { normalise: false, boundary_layer: false, ..*settings };
    Ok(Solver::new(kernel, domain, size, &raw)?.splat(&unit_values(domain)?)?.image)
}

/// Divides every channel of `image` by `max(unit, MIN_UNIT_RESPONSE)` (one channel) at the
/// `interior` pixels (the rest of `image` is 0).
pub(crate) fn normalise(image: &mut Image, unit: &Image, interior: &[bool]) {
    let c = image.channels;
    for ((px, &m), &inside) in image.data.chunks_mut(c).zip(&unit.data).zip(interior) {
        if inside {
            let scale = 1.0 / m.max(MIN_UNIT_RESPONSE);
            px.iter_mut().for_each(|v| *v *= scale);
        }
    }
}

/// Unit boundary values, `g ≡ 1` on every curve, as the 1D mixture `gilo poisson solve` would
/// fit from a CSV of ones ([`fit_samples_adaptive`]), sampled on each curve's span on its own
/// (in proportion to its length, at least 16 samples), so a short curve is not missed.
pub fn unit_values(domain: &Domain) -> Result<Mixture> {
    let spans = domain.z_spans();
    let mut samples = Vec::with_capacity(UNIT_SAMPLES + 16 * spans.len());
    for span in &spans {
        let n = ((UNIT_SAMPLES as f64 * span.period()).round() as usize).max(16);
        samples.extend((0..n).map(|k| (span.lo + (k as f64 + 0.5) / n as f64 * span.period(), 1.0)));
    }
    fit_samples_adaptive(&samples, &spans)
}

/// One solve of `g` ([`Solver::solve`]); repeated solves at one size should build one [`Solver`],
/// which computes the unit response once.
pub fn solve(
    kernel: &Mixture,
    g: &Mixture,
    domain: &Domain,
    size: (u32, u32),
    settings: &SolveSettings,
) -> Result<Solution> {
    Solver::new(kernel, domain, size, settings)?.solve(g)
}

/// Adds the counts and dropped masses of `more` to `total`.
fn add_stats(total: &mut CullStats, more: &CullStats) {
    total.pairs_total += more.pairs_total;
    total.pairs_evaluated += more.pairs_evaluated;
    total.pairs_kept += more.pairs_kept;
    for (a, b) in total.dropped_mass_exact.iter_mut().zip(&more.dropped_mass_exact) {
        *a += b;
    }
    for (a, b) in total.dropped_mass_bound.iter_mut().zip(&more.dropped_mass_bound) {
        *a += b;
    }
}
