//! The 4D transport kernel: its fit against the exact transport, relighting against the
//! closed-form apply evaluated pointwise, the culling bound, the file, and resuming a fit.

use gilo_core::cull::CullPolicy;
use gilo_core::io::Shard;
use gilo_core::synthetic::Rng;
use gilo_core::{Mixture, ops};
use gilo_fit::fit::Outcome;
use gilo_prt::charts::ChartAtlas;
use gilo_prt::envfit::{IMAGE_MASS, mass_in_square, octahedral_folding, texel_means};
use gilo_prt::kernel::{TransportKernel, glued_environment, is_kernel_file, read_kernel, write_kernel};
use gilo_prt::kernel_fit::{ChartKernels, ChartSlicer, Checkpointing, KernelFitOptions, KernelSize, fit_kernel};
use gilo_prt::scene::PrtScene;
use gilo_prt::transport::{Transport, TransportOptions, compute_transport};
use gilo_raster::render::Backend;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, OnceLock};

const ATLAS_RES: u32 = 64;

/// The plane under three boxes at a 12×12 ground, its transport at R = 8, and its atlas.
fn setup() -> &'static (PrtScene, Transport, ChartAtlas) {
    static SETUP: OnceLock<(PrtScene, Transport, ChartAtlas)> = OnceLock::new();
    SETUP.get_or_init(|| {
        let scene = PrtScene::plane_occluders(12, None).unwrap();
        let opts = TransportOptions { res: 8, bounces: 0, spp: 2, bounce_rays: 1, seed: 3 };
        let run = compute_transport(&scene, &opts, Shard::WHOLE, "test", None, None, &|_| {}).unwrap();
        let transport = Transport::from_set(&run.set).unwrap();
        let atlas = ChartAtlas::new(&scene, ATLAS_RES).unwrap();
        (scene, transport, atlas)
    })
}

fn options(floats: f64, iterations: usize) -> KernelFitOptions {
    KernelFitOptions { size: KernelSize::FloatsPerVertex(floats), iterations, seed: 5 }
}

/// The kernel fitted once at F = 12 for the tests that only read it.
fn fitted() -> &'static TransportKernel {
    static KERNEL: OnceLock<TransportKernel> = OnceLock::new();
    KERNEL.get_or_init(|| {
        let (_, transport, atlas) = setup();
        let stop = AtomicBool::new(false);
        let (outcome, fit) =
            fit_kernel(transport, atlas, &options(12.0, 400), Backend::Cpu, None, &stop, &|_| {}).unwrap();
        assert_eq!(outcome, Outcome::Finished);
        let (kernels, _) = fit.unwrap();
        TransportKernel::new(kernels, atlas, transport.res, "hash", serde_json::json!({})).unwrap()
    })
}

/// An RGB sky over the octahedral square as `gilo prt env` writes one: lobes centred in the
/// square (one at the ground's zenith, +y, the midpoint of the square's top edge) and only those
/// of their images under the edge gluing that bring at least `IMAGE_MASS` of their mass into it.
fn sky() -> Mixture {
    let mut rng = Rng::new(9);
    let mut m = Mixture::new(2, 3).unwrap();
    for mean in [[0.5, 0.93], [0.3, 0.7], [0.75, 0.6], [0.5, 0.3]] {
        let s = rng.uniform(0.06, 0.12);
        let w: Vec<f64> = (0..3).map(|_| rng.uniform(0.5, 1.5)).collect();
        let cov = [s * s, 0.0, 0.0, s * s];
        m.push(&w, &mean, &cov).unwrap();
        for map in &octahedral_folding().maps {
            let image = [map.sign * mean[0] + map.offset[0], map.sign * mean[1] + map.offset[1]];
            let mut one = Mixture::new(2, 1).unwrap();
            one.push(&[1.0], &image, &cov).unwrap();
            if mass_in_square(&one).unwrap()[0] >= IMAGE_MASS {
                m.push(&w, &image, &cov).unwrap();
            }
        }
    }
    m
}

/// Relative MSE over vertices and channels.
fn rel_mse(x: &[[f64; 3]], reference: &[[f64; 3]]) -> f64 {
    gilo_prt::operator::vertex_errors(x, reference).1
}

#[test]
fn lobes_are_shared_with_a_floor_per_chart() {
    use gilo_prt::kernel_fit::share_lobes;
    assert_eq!(share_lobes(100, &[90, 5, 5]), vec![4 + 79, 4 + 5, 4 + 4]);
    assert_eq!(share_lobes(100, &[90, 5, 5]).iter().sum::<usize>(), 100);
    assert_eq!(share_lobes(5, &[10, 1, 1, 1]), vec![2, 1, 1, 1]);
    assert_eq!(share_lobes(2, &[10, 1, 1, 1]), vec![1, 1, 1, 1], "at least one lobe a chart");
}

#[test]
fn slices_are_the_vertex_transports_and_the_interpolated_lightmaps() {
    let (_, transport, atlas) = setup();
    let chart = (0..atlas.charts.len()).max_by_key(|&c| atlas.charts[c].vertices.len()).unwrap();
    let slicer = ChartSlicer::new(transport, atlas, chart).unwrap();
    use gilo_fit::slicer::Slicer;
    let r2 = transport.res * transport.res;
    assert_eq!(slicer.count(), r2 + atlas.charts[chart].vertices.len());
    assert_eq!((slicer.kind(0), slicer.kind(r2)), (0, 1));
    assert!(!slicer.keep_prepared());
    let v = atlas.charts[chart].vertices[0];
    let vertex = slicer.slice(r2).unwrap();
    assert_eq!(vertex.reference.data, transport.vertex(v.scene as usize));
    assert_eq!(vertex.spec.values, v.uv.to_vec());
    // A direction slice at a texel covering a vertex's UV reads that vertex's transport there,
    // up to the barycentric blend over one texel.
    let k = 4 * 8 + 4;
    let direction = slicer.slice(k).unwrap();
    let [i0, j0, _, _] = atlas.charts[chart].rect;
    let w = direction.reference.width;
    let mask = direction.mask.as_ref().unwrap();
    let covered = mask.iter().filter(|&&m| m > 0.0).count();
    assert_eq!(covered, atlas.charts[chart].texels.len());
    let t = &atlas.charts[chart].texels[covered / 2];
    let p = ((t.texel[1] - j0) * w + (t.texel[0] - i0)) as usize;
    let blend: f32 = t.vertices.iter().zip(&t.barycentric).map(|(&v, &b)| b * transport.vertex(v as usize)[k]).sum();
    assert!((direction.reference.data[p] - blend).abs() < 1e-6);
    assert!(ChartSlicer::new(transport, atlas, atlas.charts.len()).is_err());
}

#[test]
fn the_fitted_kernel_relights_close_to_the_exact_transport() {
    let (_, transport, _) = setup();
    let kernel = fitted();
    assert!((kernel.floats_per_vertex() - 12.0).abs() < 1.5, "F = {}", kernel.floats_per_vertex());
    let env = sky();
    // Exact: the texel dot product of the transport with the sky's exact texel means.
    let texels = texel_means(&env, transport.res).unwrap();
    let exact: Vec<[f64; 3]> = (0..transport.vertices)
        .map(|v| {
            let t = transport.vertex(v);
            let mut b = [0.0; 3];
            for (k, l) in texels.iter().enumerate() {
                (0..3).for_each(|c| b[c] += t[k] as f64 * l[c] / texels.len() as f64);
            }
            b
        })
        .collect();
    let lit = kernel.apply(&env, &CullPolicy::default()).unwrap();
    let relit = kernel.vertex_radiance(&lit).unwrap();
    // The ground's chart shares its lobes over 169 vertices; the boxes' faces, of 4 vertices
    // each, get the floor of 4 lobes and fit far worse (the note has the figures).
    let (_, _, atlas) = setup();
    let ground = (0..atlas.charts.len()).max_by_key(|&c| atlas.charts[c].vertices.len()).unwrap() as u32;
    let on_ground: Vec<usize> =
        (0..transport.vertices).filter(|&v| kernel.vertex_charts[v].unwrap().0 == ground).collect();
    let pick = |x: &[[f64; 3]]| on_ground.iter().map(|&v| x[v]).collect::<Vec<_>>();
    let e = rel_mse(&pick(&relit), &pick(&exact));
    let all = rel_mse(&relit, &exact);
    assert!(e < 0.03 && all < 0.05, "relative MSE against the exact transport: ground {e}, all {all}");
}

#[test]
fn relighting_matches_the_closed_form_apply_evaluated_pointwise() {
    let (_, _, atlas) = setup();
    let kernel = fitted();
    let env = sky();
    let lit = kernel.apply(&env, &CullPolicy::default()).unwrap();
    let relit = kernel.vertex_radiance(&lit).unwrap();
    let mut checked = 0;
    for (v, chart) in kernel.vertex_charts.iter().enumerate().step_by(3) {
        let (c, uv) = chart.unwrap();
        let (u, _) = ops::apply(
            &kernel.kernels.chart(c as usize).unwrap(),
            &glued_environment(&env).unwrap(),
            &CullPolicy::default(),
        )
        .unwrap();
        let direct = u.eval(&uv).unwrap();
        for ch in 0..3 {
            let scale = direct[ch].abs().max(1e-3);
            assert!((relit[v][ch] - direct[ch]).abs() < 1e-9 * scale.max(1.0), "vertex {v}: {relit:?} vs {direct:?}");
        }
        checked += 1;
    }
    assert!(checked > 20);
    // The merged masked splat reads each chart's own lobes at texel centres.
    let image = kernel.splat_lightmap(atlas, &lit, Backend::Cpu, None).unwrap();
    let n = atlas.res as usize;
    for (p, chart) in atlas.texel_charts.iter().enumerate().step_by(11) {
        let Some(c) = chart else {
            assert!(image.data[p * 3..p * 3 + 3].iter().all(|x| x.is_finite()));
            continue;
        };
        let glued = glued_environment(&env).unwrap();
        let (u, _) = ops::apply(&kernel.kernels.chart(*c as usize).unwrap(), &glued, &CullPolicy::default()).unwrap();
        let centre = [((p % n) as f64 + 0.5) / n as f64, ((p / n) as f64 + 0.5) / n as f64];
        let direct = u.eval(&centre).unwrap();
        let peak = u.weights().iter().map(|w| w.abs()).fold(0.0, f64::max);
        for (&splat, &d) in image.data[p * 3..p * 3 + 3].iter().zip(&direct) {
            assert!((splat as f64 - d).abs() < 1e-3 * d.abs().max(peak * 1e-2), "texel {p}: {splat} vs {d}");
        }
    }
}

#[test]
fn culling_keeps_its_bound() {
    let kernel = fitted();
    let env = sky();
    let full = kernel.apply(&env, &CullPolicy::default()).unwrap();
    let full_mass = full.lobes.total_mass();
    let mut masses: Vec<f64> = full.lobes.weights().chunks(3).map(|w| w[0].abs()).collect();
    masses.sort_by(f64::total_cmp);
    let median = masses[masses.len() / 2];
    for policy in
        [CullPolicy { mass_eps: Some(median), sigma_k: None }, CullPolicy { mass_eps: None, sigma_k: Some(3.0) }]
    {
        let culled = kernel.apply(&env, &policy).unwrap();
        assert!(culled.stats.pairs_kept < full.stats.pairs_kept, "{policy:?} dropped nothing");
        assert_eq!(culled.stats.pairs_total, full.stats.pairs_total);
        let mass = culled.lobes.total_mass();
        for c in 0..3 {
            let bound = culled.stats.dropped_mass_bound[c];
            assert!((full_mass[c] - mass[c]).abs() <= bound * (1.0 + 1e-9) + 1e-15, "{policy:?} channel {c}");
            assert!(culled.stats.dropped_mass_exact[c] <= bound * (1.0 + 1e-12));
        }
    }
}

#[test]
fn kernel_files_round_trip_and_are_recognised() {
    let kernel = fitted();
    let dir = std::env::temp_dir().join(format!("gilo-prt-kernel-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("k.safetensors");
    write_kernel(&path, kernel).unwrap();
    assert!(is_kernel_file(&path));
    let back = read_kernel(&path).unwrap();
    assert_eq!(back.kernels.mixture.weights(), kernel.kernels.mixture.weights());
    assert_eq!(back.kernels.chart_lobes, kernel.kernels.chart_lobes);
    assert_eq!(back.vertex_charts, kernel.vertex_charts);
    assert_eq!((back.atlas_res, back.res, back.vertices), (kernel.atlas_res, kernel.res, kernel.vertices));
    let plain = dir.join("m.safetensors");
    gilo_core::io::write_mixture(&plain, &kernel.kernels.mixture).unwrap();
    assert!(!is_kernel_file(&plain));
    let err = read_kernel(&plain).unwrap_err().to_string();
    assert!(err.contains("m.safetensors") && err.contains("gilo-prt-kernel"), "{err}");
}

#[test]
fn an_interrupted_fit_resumes_to_the_same_kernel() {
    let (_, transport, atlas) = setup();
    let opts = options(6.0, 60);
    let dir = std::env::temp_dir().join(format!("gilo-prt-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("k.checkpoint.safetensors");
    let whole = {
        let stop = AtomicBool::new(false);
        fit_kernel(transport, atlas, &opts, Backend::Cpu, None, &stop, &|_| {}).unwrap().1.unwrap().0
    };
    let stop = AtomicBool::new(false);
    let seen = Mutex::new(0);
    let (outcome, part) = fit_kernel(
        transport,
        atlas,
        &opts,
        Backend::Cpu,
        Some(Checkpointing { path: &path, resume: false }),
        &stop,
        &|done| {
            *seen.lock().unwrap() = done;
            if done >= 3 {
                stop.store(true, Ordering::SeqCst);
            }
        },
    )
    .unwrap();
    assert_eq!(outcome, Outcome::Interrupted);
    assert!(part.is_none() && path.exists());
    let resumed = fit_kernel(
        transport,
        atlas,
        &opts,
        Backend::Cpu,
        Some(Checkpointing { path: &path, resume: true }),
        &AtomicBool::new(false),
        &|_| {},
    )
    .unwrap();
    assert_eq!(resumed.0, Outcome::Finished);
    let ChartKernels { mixture, chart_lobes } = resumed.1.unwrap().0;
    assert_eq!(chart_lobes, whole.chart_lobes);
    assert_eq!(mixture, whole.mixture, "resumed bits equal the uninterrupted fit");
    let other = options(7.0, 60);
    let refused = fit_kernel(
        transport,
        atlas,
        &other,
        Backend::Cpu,
        Some(Checkpointing { path: &path, resume: true }),
        &stop,
        &|_| {},
    );
    assert!(refused.unwrap_err().to_string().contains("another fit"));
    // A checkpoint of another transport (one texel changed) is refused too.
    let mut changed = transport.clone();
    changed.values[0] += 1.0;
    let refused = fit_kernel(
        &changed,
        atlas,
        &opts,
        Backend::Cpu,
        Some(Checkpointing { path: &path, resume: true }),
        &stop,
        &|_| {},
    );
    assert!(refused.unwrap_err().to_string().contains("another fit"));
}

#[test]
fn lobes_folded_into_the_square_are_the_same_function_on_it() {
    use gilo_fit::slice::{SliceSpec, slice_forward};
    use gilo_prt::kernel_fit::fold_lobes_into_square;
    let mut rng = Rng::new(4);
    let mut m = Mixture::new_kernel(4, 2, 1).unwrap();
    for mean in [[0.4, 0.5, 1.2, 0.3], [0.5, 0.4, -0.15, 1.1], [0.6, 0.6, 0.5, 0.5]] {
        let l = gilo_core::synthetic::random_mixture(&mut rng, 1, 4, 1, 0.03, 0.08).unwrap();
        m.push(&[1.0], &mean, l.lobe(0).cov).unwrap();
    }
    let mut folded = m.clone();
    fold_lobes_into_square(&mut folded);
    assert!(folded.means().chunks(4).all(|p| (0.0..=1.0).contains(&p[2]) && (0.0..=1.0).contains(&p[3])));
    assert_eq!(folded.means()[8..], m.means()[8..], "a lobe inside stays");
    for uv in [[0.45, 0.5], [0.55, 0.42]] {
        let spec = SliceSpec::condition(4, &[0, 1], &uv).unwrap().folded(octahedral_folding()).unwrap();
        let (a, _) = slice_forward(&m, &spec).unwrap();
        let (b, _) = slice_forward(&folded, &spec).unwrap();
        for p in [[0.1, 0.2], [0.9, 0.35], [0.95, 0.95], [0.05, 0.9], [0.5, 0.02]] {
            let (x, y) = (a.eval(&p).unwrap()[0], b.eval(&p).unwrap()[0]);
            // Equal up to the images beyond the first ring, which neither image set holds.
            assert!((x - y).abs() <= 2e-3 * x.abs().max(1e-3), "at {uv:?}, {p:?}: {x} vs {y}");
        }
    }
}

#[test]
fn the_glued_environment_is_the_written_one_on_the_square_and_continues_past_its_edges() {
    let written = sky();
    let glued = glued_environment(&written).unwrap();
    let inside = |m: &Mixture| {
        m.means().chunks(2).filter(|p| (0.0..=1.0).contains(&p[0]) && (0.0..=1.0).contains(&p[1])).count()
    };
    assert_eq!(inside(&glued), 4, "the fitted lobes once each");
    assert!(glued.len() > written.len(), "images the file left out are back");
    let (a, b) = (texel_means(&written, 16).unwrap(), texel_means(&glued, 16).unwrap());
    let peak = a.iter().flat_map(|t| t.iter().copied()).fold(0.0, f64::max);
    for (x, y) in a.iter().zip(&b) {
        for c in 0..3 {
            assert!((x[c] - y[c]).abs() < 1e-3 * peak, "{x:?} vs {y:?}");
        }
    }
    // Past the top edge the glued sky is the folded continuation: L(1 − s, 2 − t) at (s, t).
    for p in [[0.4, 1.05], [0.55, 1.1]] {
        let (outside, folded) = (glued.eval(&p).unwrap(), glued.eval(&[1.0 - p[0], 2.0 - p[1]]).unwrap());
        for c in 0..3 {
            assert!(
                (outside[c] - folded[c]).abs() < 1e-2 * folded[c].abs().max(1e-3),
                "{p:?}: {outside:?} vs {folded:?}"
            );
        }
    }
    let mut two = Mixture::new(2, 2).unwrap();
    two.push(&[1.0, 1.0], &[0.5, 0.5], &[0.01, 0.0, 0.0, 0.01]).unwrap();
    assert!(fitted().apply(&two, &CullPolicy::default()).is_err(), "a 2-channel environment is refused");
}

#[test]
fn seam_copies_of_a_vertex_share_a_chart() {
    // Two quads in two UV islands: the loader splits the shared edge's vertices by UV.
    let dir = std::env::temp_dir().join(format!("gilo-prt-seam-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let obj = dir.join("seam.obj");
    std::fs::write(
        &obj,
        "v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nv 2 0 0\nv 2 0 1\nvn 0 1 0\n\
         vt 0 0\nvt 0.4 0\nvt 0.4 0.4\nvt 0 0.4\nvt 0.6 0.6\nvt 1 0.6\nvt 1 1\nvt 0.6 1\n\
         f 1/1/1 3/3/1 2/2/1\nf 1/1/1 4/4/1 3/3/1\nf 2/5/1 6/7/1 5/6/1\nf 2/5/1 3/8/1 6/7/1\n",
    )
    .unwrap();
    let options = gilo_prt::scene::SceneOptions { ground: None, albedo: None, allow_non_manifold: false };
    let scene = PrtScene::read(&obj, options).unwrap();
    assert!(scene.mesh().positions.len() > 6, "the seam split vertices");
    let atlas = ChartAtlas::new(&scene, 32).unwrap();
    assert!(atlas.scene_vertices.iter().all(Option::is_some), "{:?}", atlas.scene_vertices);
}
