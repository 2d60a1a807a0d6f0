//! Relighting operators: the transport itself (`exact`) and its projections (`sh:n`, `haar:K`,
//! `gauss2d:K`), computed once by [`project`], applied to any environment by [`relight`].
//!
//! **Floats per vertex** (issue 11's memory measure): exact R²·C, SH n²·C, Haar 2·K·C (index
//! and value), 2D Gaussians K·(5 + C).
//!
//! **Operator file** (an interface): a safetensors file with `__metadata__.format =
//! "gilo-prt-operator"`, `method` (e.g. `sh:4`), `res`, `channels`, `vertices`, `scene_hash`,
//! `provenance` (the transport's, JSON) and `stats` (JSON), and the tensors, F64 unless noted:
//! SH `coefficients [V, n², C]`; Haar `index` (U32) and `value`, both `[V, C, K]`; 2D Gaussians
//! `weight [V, K, C]`, `mean [V, K, 2]` (s, t), `cov [V, K, 3]` (σ_ss, σ_st, σ_tt). The `exact`
//! operator is the transport file itself.

use crate::envfit::texel_means;
use crate::envsample::check_env_image;
use crate::gauss2d::{Lobes, fit_vertex, relight_vertex};
use crate::haar::{check_res, haar_2d, top_k};
use crate::sh::{project_env, project_transport, texel_weights};
use crate::texels::OctGrid;
use crate::transport::{Transport, TransportProvenance};
use gilo_core::io::write_atomically;
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::Image;
use gilo_scene::{EnvMap, Layout};
use rayon::prelude::*;
use safetensors::tensor::{Dtype, TensorView};
use serde_json::{Value, json};
use std::collections::HashMap;
use std::path::Path;
use std::str::FromStr;

/// The format tag of operator files.
pub const OPERATOR_TAG: &str = "gilo-prt-operator";

/// A relighting method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The full texel dot product.
    Exact,
    /// Spherical harmonics of order n (n² coefficients).
    Sh(usize),
    /// The K largest 2D Haar coefficients per vertex and channel.
    Haar(usize),
    /// K 2D Gaussians per vertex.
    Gauss2d(usize),
}

impl FromStr for Method {
    type Err = GiloError;
    fn from_str(text: &str) -> Result<Self> {
        let bad = || {
            GiloError::InvalidArgument(format!(
                "method \"{text}\": expected exact, sh:n (1 ≤ n ≤ 16), haar:K or gauss2d:K (K ≥ 1)"
            ))
        };
        if text == "exact" {
            return Ok(Method::Exact);
        }
        let (name, n) = text.split_once(':').ok_or_else(bad)?;
        let n: usize = n.parse().map_err(|_| bad())?;
        match name {
            "sh" if (1..=16).contains(&n) => Ok(Method::Sh(n)),
            "haar" if n >= 1 => Ok(Method::Haar(n)),
            "gauss2d" if n >= 1 => Ok(Method::Gauss2d(n)),
            _ => Err(bad()),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Method::Exact => write!(f, "exact"),
            Method::Sh(n) => write!(f, "sh:{n}"),
            Method::Haar(k) => write!(f, "haar:{k}"),
            Method::Gauss2d(k) => write!(f, "gauss2d:{k}"),
        }
    }
}

impl Method {
    /// Floats per vertex at resolution R and C channels (module docs).
    pub fn floats_per_vertex(&self, res: usize, channels: usize) -> usize {
        match *self {
            Method::Exact => res * res * channels,
            Method::Sh(n) => n * n * channels,
            Method::Haar(k) => 2 * k * channels,
            Method::Gauss2d(k) => k * (5 + channels),
        }
    }
}

/// The per-vertex data of an operator.
#[derive(Debug, Clone, PartialEq)]
pub enum OperatorData {
    /// The transport.
    Exact(Transport),
    /// `coefficients[(v·n² + i)·C + c]`.
    Sh {
        /// Order n.
        order: usize,
        /// `V·n²·C` coefficients.
        coefficients: Vec<f64>,
    },
    /// `index`, `value` at `(v·C + c)·K + j`.
    Haar {
        /// K.
        keep: usize,
        /// Texel indices of the kept coefficients.
        index: Vec<u32>,
        /// Their values.
        value: Vec<f64>,
    },
    /// One [`Lobes`] per vertex.
    Gauss2d {
        /// K.
        lobes: usize,
        /// Per vertex.
        vertices: Vec<Lobes>,
    },
}

/// An operator: data, resolution, channels, vertices, and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Operator {
    /// The data.
    pub data: OperatorData,
    /// Octahedral resolution R of the transport it came from.
    pub res: usize,
    /// Channels C.
    pub channels: usize,
    /// Vertices V.
    pub vertices: usize,
    /// The scene hash of the transport.
    pub scene_hash: String,
    /// The transport's provenance.
    pub provenance: TransportProvenance,
    /// Projection statistics (e.g. the 2D-Gaussian collapse rate).
    pub stats: Value,
}

impl Operator {
    /// The method.
    pub fn method(&self) -> Method {
        match &self.data {
            OperatorData::Exact(_) => Method::Exact,
            OperatorData::Sh { order, .. } => Method::Sh(*order),
            OperatorData::Haar { keep, .. } => Method::Haar(*keep),
            OperatorData::Gauss2d { lobes, .. } => Method::Gauss2d(*lobes),
        }
    }
}

/// Options of the 2D-Gaussian fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Adam iterations per vertex.
    pub iterations: usize,
    /// Seed.
    pub seed: u64,
}

/// Projects a transport onto `method` (the exact operator keeps it whole). `progress` is
/// called with vertices done.
pub fn project(
    transport: Transport,
    provenance: TransportProvenance,
    method: Method,
    fit: FitOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Operator> {
    let (res, c, v) = (transport.res, transport.channels, transport.vertices);
    let mut stats = json!({});
    let data = match method {
        Method::Exact => OperatorData::Exact(transport),
        Method::Sh(order) => {
            let weights = texel_weights(&OctGrid::new(res), order);
            let per: Vec<Vec<f64>> = (0..v)
                .into_par_iter()
                .map(|u| {
                    progress(1);
                    project_transport(transport.vertex(u), c, &weights, order)
                })
                .collect();
            OperatorData::Sh { order, coefficients: per.concat() }
        }
        Method::Haar(keep) => {
            check_res(res)?;
            let keep = keep.min(res * res);
            let per: Vec<Vec<(u32, f64)>> = (0..v)
                .into_par_iter()
                .map(|u| {
                    progress(1);
                    let values = transport.vertex(u);
                    (0..c)
                        .flat_map(|ch| {
                            let mut plane: Vec<f64> = values.iter().skip(ch).step_by(c).map(|&x| x as f64).collect();
                            haar_2d(&mut plane, res);
                            top_k(&plane, keep)
                        })
                        .collect()
                })
                .collect();
            let flat: Vec<(u32, f64)> = per.concat();
            OperatorData::Haar {
                keep,
                index: flat.iter().map(|p| p.0).collect(),
                value: flat.iter().map(|p| p.1).collect(),
            }
        }
        Method::Gauss2d(k) => {
            let fits: Vec<(Lobes, usize)> = (0..v)
                .into_par_iter()
                .map(|u| {
                    let r = fit_vertex(transport.vertex(u), res, c, k, fit.iterations, fit.seed ^ u as u64);
                    progress(1);
                    r
                })
                .collect::<Result<_>>()?;
            let collapsed: usize = fits.iter().map(|f| f.1).sum();
            let vertices_with: usize = fits.iter().filter(|f| f.1 > 0).count();
            stats = json!({
                "collapsed_lobes": collapsed,
                "collapse_rate": collapsed as f64 / (k * v).max(1) as f64,
                "vertices_with_a_collapsed_lobe": vertices_with,
                "iterations": fit.iterations,
            });
            OperatorData::Gauss2d { lobes: k, vertices: fits.into_iter().map(|f| f.0).collect() }
        }
    };
    Ok(Operator { data, res, channels: c, vertices: v, scene_hash: provenance.scene_hash.clone(), provenance, stats })
}

/// An environment prepared for one operator: the R×R octahedral texel means (exact, Haar,
/// 2D Gaussians; Haar also transformed) or the SH coefficients.
pub enum PreparedEnv {
    /// Octahedral texel means, RGB.
    Texels(Vec<[f64; 3]>),
    /// Haar-transformed texel means, per channel planes `[c][k]`.
    Haar(Vec<Vec<f64>>),
    /// SH coefficients, RGB.
    Sh(Vec<[f64; 3]>),
}

/// The RGB octahedral texel means of an equirect map turned by `rotation_deg`, at R×R, in world
/// directions (solid-angle-weighted means over each texel, [`EnvMap::resample_in_world`]).
pub fn octahedral_env(image: &Image, rotation_deg: f64, res: usize) -> Result<Vec<[f64; 3]>> {
    check_env_image(image)?;
    let rgb: Vec<f32> = image.data.chunks_exact(image.channels).flat_map(|p| [p[0], p[1], p[2]]).collect();
    let env = EnvMap::new(Image::from_data(image.width, image.height, 3, rgb)?, Layout::Equirect)?
        .with_rotation(rotation_deg)
        .resample_in_world(Layout::Octahedral, res as u32, res as u32)?;
    Ok(env.image().data.chunks_exact(3).map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect())
}

/// Prepares an equirect environment (RGB or RGBA) for `op`.
pub fn prepare_env(op: &Operator, image: &Image, rotation_deg: f64) -> Result<PreparedEnv> {
    check_env_image(image)?;
    Ok(match op.method() {
        Method::Sh(order) => PreparedEnv::Sh(project_env(image, rotation_deg, order)),
        _ => from_texels(op, octahedral_env(image, rotation_deg, op.res)?),
    })
}

/// Octahedral grid on which an environment mixture is projected onto SH (the operator's own
/// grid may be as coarse as 8×8, where a sun's place within its texel, 25° wide, would be lost).
pub const SH_MIXTURE_RES: usize = 64;

/// Prepares an environment mixture over the octahedral square (`gilo prt env`, radiance RGB,
/// [`crate::envfit`]) for `op`: its exact R×R texel means ([`texel_means`]); for SH, the
/// projection `l_i = 4π Σ_k L_k Ȳ_{k,i} / R²` ([`texel_weights`]) of its texel means at
/// [`SH_MIXTURE_RES`].
pub fn prepare_env_mixture(op: &Operator, env: &Mixture) -> Result<PreparedEnv> {
    Ok(match op.method() {
        Method::Sh(order) => {
            let n2 = order * order;
            let texels = texel_means(env, SH_MIXTURE_RES)?;
            let weights = texel_weights(&OctGrid::new(SH_MIXTURE_RES), order);
            let mut l = vec![[0.0; 3]; n2];
            for (k, t) in texels.iter().enumerate() {
                for (li, w) in l.iter_mut().zip(&weights[k * n2..(k + 1) * n2]) {
                    (0..3).for_each(|c| li[c] += 4.0 * std::f64::consts::PI * t[c] * w);
                }
            }
            PreparedEnv::Sh(l)
        }
        _ => from_texels(op, texel_means(env, op.res)?),
    })
}

/// The texel-based preparations: the texel means themselves, or their Haar transform.
fn from_texels(op: &Operator, texels: Vec<[f64; 3]>) -> PreparedEnv {
    match op.method() {
        Method::Haar(_) => PreparedEnv::Haar(
            (0..3)
                .map(|c| {
                    let mut plane: Vec<f64> = texels.iter().map(|t| t[c]).collect();
                    haar_2d(&mut plane, op.res);
                    plane
                })
                .collect(),
        ),
        _ => PreparedEnv::Texels(texels),
    }
}

/// The RGB exit radiance of every vertex under a prepared environment.
pub fn relight(op: &Operator, env: &PreparedEnv) -> Result<Vec<[f64; 3]>> {
    let c = op.channels;
    let pick = |ch: usize| if c == 1 { 0 } else { ch };
    let texels = (op.res * op.res) as f64;
    let out = match (&op.data, env) {
        (OperatorData::Exact(t), PreparedEnv::Texels(l)) => (0..op.vertices)
            .into_par_iter()
            .map(|v| {
                let mut b = [0.0; 3];
                for (texel, lk) in t.vertex(v).chunks_exact(c).zip(l) {
                    (0..3).for_each(|ch| b[ch] += texel[pick(ch)] as f64 * lk[ch]);
                }
                b.map(|x| x / texels)
            })
            .collect(),
        (OperatorData::Sh { order, coefficients }, PreparedEnv::Sh(l)) => {
            let n2 = order * order;
            (0..op.vertices)
                .into_par_iter()
                .map(|v| {
                    let t = &coefficients[v * n2 * c..(v + 1) * n2 * c];
                    let mut b = [0.0; 3];
                    for (i, li) in l.iter().enumerate() {
                        (0..3).for_each(|ch| b[ch] += t[i * c + pick(ch)] * li[ch]);
                    }
                    b
                })
                .collect()
        }
        (OperatorData::Haar { keep, index, value }, PreparedEnv::Haar(planes)) => (0..op.vertices)
            .into_par_iter()
            .map(|v| {
                let mut b = [0.0; 3];
                for ch in 0..3 {
                    let base = (v * c + pick(ch)) * keep;
                    let plane = &planes[ch];
                    b[ch] = (base..base + keep).map(|j| value[j] * plane[index[j] as usize]).sum::<f64>() / texels;
                }
                b
            })
            .collect(),
        (OperatorData::Gauss2d { vertices, .. }, PreparedEnv::Texels(l)) => {
            vertices.par_iter().map(|lobes| relight_vertex(lobes, c, l, op.res)).collect()
        }
        _ => return Err(GiloError::InvalidArgument("the environment was prepared for another method".into())),
    };
    Ok(out)
}

/// The errors of per-vertex RGB radiance `x` against `reference`, over vertices and channels:
/// `(MSE, relative MSE = Σ(x − r)² / Σr²)`.
pub fn vertex_errors(x: &[[f64; 3]], reference: &[[f64; 3]]) -> (f64, f64) {
    let (mut se, mut sr) = (0.0, 0.0);
    for (a, b) in x.iter().zip(reference) {
        for c in 0..3 {
            se += (a[c] - b[c]).powi(2);
            sr += b[c] * b[c];
        }
    }
    let n = (3 * x.len()).max(1) as f64;
    (se / n, se / sr.max(f64::MIN_POSITIVE))
}

/// Writes a projected operator (not `exact`: that is the transport file) atomically.
pub fn write_operator(op: &Operator, path: &Path) -> Result<()> {
    let (v, c) = (op.vertices, op.channels);
    let f64_bytes = |x: &[f64]| x.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>();
    let mut tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
    match &op.data {
        OperatorData::Exact(_) => {
            return Err(GiloError::InvalidArgument("the exact operator is the transport file itself".into()));
        }
        OperatorData::Sh { order, coefficients } => {
            tensors.push(("coefficients".into(), Dtype::F64, vec![v, order * order, c], f64_bytes(coefficients)));
        }
        OperatorData::Haar { keep, index, value } => {
            let idx: Vec<u8> = index.iter().flat_map(|i| i.to_le_bytes()).collect();
            tensors.push(("index".into(), Dtype::U32, vec![v, c, *keep], idx));
            tensors.push(("value".into(), Dtype::F64, vec![v, c, *keep], f64_bytes(value)));
        }
        OperatorData::Gauss2d { lobes, vertices } => {
            let cat =
                |f: fn(&Lobes) -> &Vec<f64>| vertices.iter().flat_map(|l| f(l).iter().copied()).collect::<Vec<_>>();
            tensors.push(("weight".into(), Dtype::F64, vec![v, *lobes, c], f64_bytes(&cat(|l| &l.weight))));
            tensors.push(("mean".into(), Dtype::F64, vec![v, *lobes, 2], f64_bytes(&cat(|l| &l.mean))));
            tensors.push(("cov".into(), Dtype::F64, vec![v, *lobes, 3], f64_bytes(&cat(|l| &l.cov))));
        }
    }
    let views = tensors
        .iter()
        .map(|(name, dtype, shape, bytes)| {
            TensorView::new(*dtype, shape.clone(), bytes)
                .map(|t| (name.clone(), t))
                .map_err(|e| GiloError::Format(format!("tensor {name}: {e}")))
        })
        .collect::<Result<Vec<_>>>()?;
    let meta: HashMap<String, String> = [
        ("format", OPERATOR_TAG.to_string()),
        ("method", op.method().to_string()),
        ("res", op.res.to_string()),
        ("channels", c.to_string()),
        ("vertices", v.to_string()),
        ("scene_hash", op.scene_hash.clone()),
        ("provenance", serde_json::to_string(&op.provenance).map_err(|e| GiloError::Format(e.to_string()))?),
        ("stats", op.stats.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let bytes = safetensors::tensor::serialize(views, &Some(meta))
        .map_err(|e| GiloError::Format(format!("cannot encode the operator: {e}")).in_file(path))?;
    write_atomically(path, &bytes)
}

/// Reads an operator file: a projection ([`write_operator`]) or a transport (the `exact`
/// operator); errors name the file.
pub fn read_operator(path: &Path) -> Result<Operator> {
    let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
    parse_operator(&bytes, path).map_err(|e| e.in_file(path))
}

fn parse_operator(bytes: &[u8], path: &Path) -> Result<Operator> {
    let bad = |m: String| GiloError::Format(m);
    let (_, header) =
        safetensors::SafeTensors::read_metadata(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
    let meta = header.metadata().clone().unwrap_or_default();
    if meta.get("format").map(String::as_str) == Some(gilo_core::io::REFERENCE_TAG) {
        let set = gilo_core::io::ReferenceSet::<TransportProvenance>::parse(bytes)?;
        let t = Transport::from_set(&set)?;
        let p = set.provenance;
        return Ok(Operator {
            res: t.res,
            channels: t.channels,
            vertices: t.vertices,
            scene_hash: p.scene_hash.clone(),
            data: OperatorData::Exact(t),
            provenance: p,
            stats: json!({}),
        });
    }
    if meta.get("format").map(String::as_str) != Some(OPERATOR_TAG) {
        return Err(bad(format!("neither a {OPERATOR_TAG} nor a transport file ({})", path.display())));
    }
    let text = |k: &str| meta.get(k).cloned().ok_or_else(|| bad(format!("metadata lacks \"{k}\"")));
    let int = |k: &str| text(k)?.parse::<usize>().map_err(|_| bad(format!("metadata \"{k}\" is not an integer")));
    let method: Method = text("method")?.parse()?;
    let (res, c, v) = (int("res")?, int("channels")?, int("vertices")?);
    if !matches!(c, 1 | 3) || res == 0 {
        return Err(bad(format!("res {res} and channels {c} (expected 1 or 3)")));
    }
    let provenance: TransportProvenance =
        serde_json::from_str(&text("provenance")?).map_err(|e| bad(format!("metadata \"provenance\": {e}")))?;
    let stats: Value = serde_json::from_str(&text("stats")?).map_err(|e| bad(format!("metadata \"stats\": {e}")))?;
    let file = safetensors::SafeTensors::deserialize(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
    let tensor = |name: &str, dtype: Dtype, shape: &[usize]| -> Result<Vec<u8>> {
        let t = file.tensor(name).map_err(|_| bad(format!("missing tensor \"{name}\"")))?;
        if t.dtype() != dtype || t.shape() != shape {
            return Err(bad(format!(
                "tensor \"{name}\" is {:?} {:?}, expected {dtype:?} {shape:?}",
                t.dtype(),
                t.shape()
            )));
        }
        Ok(t.data().to_vec())
    };
    let f64s = |b: Vec<u8>| -> Result<Vec<f64>> {
        let x: Vec<f64> = b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
        if x.iter().any(|v| !v.is_finite()) {
            return Err(GiloError::NonFinite("an operator value".into()));
        }
        Ok(x)
    };
    let data = match method {
        Method::Exact => return Err(bad("an exact operator is stored as its transport file".into())),
        Method::Sh(order) => {
            OperatorData::Sh { order, coefficients: f64s(tensor("coefficients", Dtype::F64, &[v, order * order, c])?)? }
        }
        Method::Haar(keep) => {
            let index: Vec<u32> = tensor("index", Dtype::U32, &[v, c, keep])?
                .chunks_exact(4)
                .map(|b| u32::from_le_bytes(b.try_into().unwrap_or([0; 4])))
                .collect();
            if index.iter().any(|&i| i as usize >= res * res) {
                return Err(bad(format!("a Haar index is not below R² = {}", res * res)));
            }
            OperatorData::Haar { keep, index, value: f64s(tensor("value", Dtype::F64, &[v, c, keep])?)? }
        }
        Method::Gauss2d(k) => {
            let weight = f64s(tensor("weight", Dtype::F64, &[v, k, c])?)?;
            let mean = f64s(tensor("mean", Dtype::F64, &[v, k, 2])?)?;
            let cov = f64s(tensor("cov", Dtype::F64, &[v, k, 3])?)?;
            let vertices = (0..v)
                .map(|u| Lobes {
                    weight: weight[u * k * c..(u + 1) * k * c].to_vec(),
                    mean: mean[u * k * 2..(u + 1) * k * 2].to_vec(),
                    cov: cov[u * k * 3..(u + 1) * k * 3].to_vec(),
                })
                .collect();
            OperatorData::Gauss2d { lobes: k, vertices }
        }
    };
    Ok(Operator { data, res, channels: c, vertices: v, scene_hash: text("scene_hash")?, provenance, stats })
}
