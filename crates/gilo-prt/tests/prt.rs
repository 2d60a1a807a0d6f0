//! gilo-prt against independent references: closed forms, quadrature, analytic visibility.

use gilo_core::io::{ReferenceSet, Shard, merge_references};
use gilo_core::quadrature::gauss_legendre;
use gilo_image::Image;
use gilo_prt::envsample::EnvSampler;
use gilo_prt::operator::{FitOptions, Method, prepare_env, project, relight};
use gilo_prt::reference::reference_radiance;
use gilo_prt::scene::{PrtScene, SceneOptions, box_mesh};
use gilo_prt::sh::{project_transport, sh_basis, texel_weights};
use gilo_prt::texels::OctGrid;
use gilo_prt::transport::{Transport, TransportOptions, TransportProvenance, bounce_pass, compute_transport};
use gilo_scene::Mesh;
use gilo_scene::directions::equirect_direction;
use glam::Vec3;
use std::f64::consts::PI;

fn none(_: u64) {}

fn options(res: usize, spp: u32, bounces: u32) -> TransportOptions {
    TransportOptions { res, bounces, spp, bounce_rays: 16, seed: 7 }
}

/// The whole transport of a scene, in memory.
fn transport(scene: &PrtScene, opts: &TransportOptions) -> (Transport, TransportProvenance) {
    let run = compute_transport(scene, opts, Shard::WHOLE, "test", None, None, &none).unwrap();
    (Transport::from_set(&run.set).unwrap(), run.set.provenance)
}

/// An equirect map of `f` at pixel centres.
fn env_image(width: u32, f: impl Fn([f64; 3]) -> [f64; 3]) -> Image {
    let height = width / 2;
    let data = (0..height)
        .flat_map(|j| (0..width).map(move |i| (i, j)))
        .flat_map(|(i, j)| f(equirect_direction(i, j, width, height, 0.0)).map(|v| v as f32))
        .collect();
    Image::from_data(width, height, 3, data).unwrap()
}

/// An icosphere of `radius` about `centre`, subdivided `levels` times, normals radial.
fn icosphere(centre: Vec3, radius: f32, levels: u32) -> Mesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut p: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|v| Vec3::from(*v).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::new();
        for tri in &f {
            let m: Vec<u32> = (0..3)
                .map(|k| {
                    let (a, b) = (tri[k].min(tri[(k + 1) % 3]), tri[k].max(tri[(k + 1) % 3]));
                    *mid.entry((a, b)).or_insert_with(|| {
                        p.push(((p[a as usize] + p[b as usize]) / 2.0).normalize());
                        p.len() as u32 - 1
                    })
                })
                .collect();
            next.extend([[tri[0], m[0], m[2]], [tri[1], m[1], m[0]], [tri[2], m[2], m[1]], [m[0], m[1], m[2]]]);
        }
        f = next;
    }
    Mesh {
        positions: p.iter().map(|v| (centre + radius * *v).to_array()).collect(),
        normals: p.iter().map(|v| v.to_array()).collect(),
        triangles: f,
        ..Mesh::default()
    }
}

/// A square of side 2 in y = 0 (`n`×`n` quads), normal +y.
fn plane(n: u32, half: f32) -> Mesh {
    let mut m = Mesh::default();
    for j in 0..=n {
        for i in 0..=n {
            m.positions.push([half * (2.0 * i as f32 / n as f32 - 1.0), 0.0, half * (2.0 * j as f32 / n as f32 - 1.0)]);
            m.normals.push([0.0, 1.0, 0.0]);
        }
    }
    for j in 0..n {
        for i in 0..n {
            let a = j * (n + 1) + i;
            m.triangles.push([a, a + n + 2, a + 1]);
            m.triangles.push([a, a + n + 1, a + n + 2]);
        }
    }
    m
}

/// `(ρ/π) ∫ L max(0, n·ω) dω` by Gauss–Legendre over the hemisphere of n (cos θ, φ).
fn irradiance_quadrature(n: Vec3, l: &dyn Fn([f64; 3]) -> [f64; 3]) -> [f64; 3] {
    let n = n.as_dvec3().normalize();
    let a = if n.x.abs() < 0.9 { glam::DVec3::X } else { glam::DVec3::Y };
    let (t, b) = (n.cross(a).normalize(), n.cross(n.cross(a).normalize()));
    let rule = gauss_legendre(48);
    let mut sum = [0.0; 3];
    for &(x, wx) in &rule {
        let mu = 0.5 * (x + 1.0);
        for &(y, wy) in &rule {
            let phi = PI * (y + 1.0);
            let s = (1.0 - mu * mu).sqrt();
            let d = mu * n + s * phi.cos() * t + s * phi.sin() * b;
            let v = l(d.to_array());
            (0..3).for_each(|c| sum[c] += v[c] * mu * wx * 0.5 * wy * PI);
        }
    }
    sum.map(|v| v / PI)
}

#[test]
fn an_unoccluded_vertex_facing_up_has_unit_transport_mass_and_exit_radiance_rho() {
    let mesh = plane(1, 1.0);
    let rho = 0.6;
    let scene =
        PrtScene::new(mesh, SceneOptions { ground: None, albedo: Some([rho; 3]), allow_non_manifold: false }).unwrap();
    let (t, prov) = transport(&scene, &options(16, 4, 0));
    for v in 0..t.vertices {
        let mass: f64 = t.vertex(v).iter().map(|&x| x as f64).sum::<f64>() / 256.0;
        // Exact up to the midpoint rule on the texels that straddle the horizon.
        assert!((mass - rho as f64).abs() < 1e-4 * rho as f64, "vertex {v}: ∫∫T = {mass}");
    }
    let constant = env_image(64, |_| [1.0; 3]);
    let op = project(t, prov, Method::Exact, FitOptions { iterations: 0, seed: 0 }, &none).unwrap();
    let b = relight(&op, &prepare_env(&op, &constant, 0.0).unwrap()).unwrap();
    for x in b.iter().flatten() {
        assert!((x - rho as f64).abs() < 1e-4 * rho as f64, "B = {x}");
    }
    let env = EnvSampler::new(&constant, 0.0).unwrap();
    let r = reference_radiance(&scene, &env, 256, 0, 1, &none).unwrap();
    for (b, e) in r.radiance.iter().zip(&r.std_error) {
        assert!((b[0] - rho as f64).abs() < 4.0 * e[0] + 1e-9 && e[0] < 0.02, "reference {b:?} ± {e:?}");
    }
}

#[test]
fn an_isolated_sphere_under_a_broad_lobe_matches_quadrature_in_exact_and_reference() {
    let lobe = Vec3::new(0.3, 0.8, 0.5).normalize().as_dvec3();
    let l = move |d: [f64; 3]| {
        let c = (glam::DVec3::from(d).dot(lobe)).max(0.0);
        [1.0 + 4.0 * c * c, 1.0 + 2.0 * c * c, 1.0]
    };
    let image = env_image(256, l);
    let scene = PrtScene::new(
        icosphere(Vec3::ZERO, 1.0, 1),
        SceneOptions { ground: None, albedo: Some([0.5; 3]), allow_non_manifold: false },
    )
    .unwrap();
    let (t, prov) = transport(&scene, &options(32, 1, 0));
    let op = project(t, prov, Method::Exact, FitOptions { iterations: 0, seed: 0 }, &none).unwrap();
    let exact = relight(&op, &prepare_env(&op, &image, 0.0).unwrap()).unwrap();
    let reference = reference_radiance(&scene, &EnvSampler::new(&image, 0.0).unwrap(), 512, 0, 3, &none).unwrap();
    for (v, ex) in exact.iter().enumerate() {
        let q = irradiance_quadrature(Vec3::from(scene.mesh().normals[v]), &l).map(|x| 0.5 * x);
        for c in 0..3 {
            let e = (ex[c] - q[c]).abs() / q[c];
            let r = (reference.radiance[v][c] - q[c]).abs();
            assert!(e < 0.01, "vertex {v} channel {c}: exact {} against {}", ex[c], q[c]);
            assert!(
                r < 4.0 * reference.std_error[v][c] + 0.003 * q[c],
                "vertex {v}: reference {} ± {} against {}",
                reference.radiance[v][c],
                reference.std_error[v][c],
                q[c]
            );
        }
    }
}

#[test]
fn the_shadow_of_a_sphere_under_a_small_sun_matches_analytic_ray_sphere_visibility() {
    let (centre, radius) = (Vec3::new(0.0, 0.45, 0.0), 0.3f32);
    let mut mesh = plane(24, 1.0);
    let sphere = icosphere(centre, radius, 3);
    let offset = mesh.positions.len() as u32;
    mesh.positions.extend(sphere.positions);
    mesh.normals.extend(sphere.normals);
    mesh.triangles.extend(sphere.triangles.iter().map(|t| t.map(|i| i + offset)));
    let sun = Vec3::new(0.35, 1.0, 0.15).normalize().as_dvec3();
    let cone = 2.5f64.to_radians();
    let l = move |d: [f64; 3]| if glam::DVec3::from(d).dot(sun) > cone.cos() { [500.0; 3] } else { [0.0; 3] };
    let image = env_image(1024, l);
    let scene =
        PrtScene::new(mesh, SceneOptions { ground: None, albedo: Some([0.5; 3]), allow_non_manifold: false }).unwrap();
    let r = reference_radiance(&scene, &EnvSampler::new(&image, 0.0).unwrap(), 64, 0, 5, &none).unwrap();
    // The lit value: (ρ/π) Σ L cos ΔΩ over the map's own pixels (the sun is a few pixels).
    let (w, h) = (image.width, image.height);
    let lit: f64 = (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .map(|(i, j)| {
            let d = equirect_direction(i, j, w, h, 0.0);
            image.data[((j * w + i) * 3) as usize] as f64
                * d[1].max(0.0)
                * gilo_scene::directions::equirect_pixel_solid_angle(j, w, h)
        })
        .sum::<f64>()
        * 0.5
        / PI;
    let (mut shadowed, mut lit_count) = (0, 0);
    for v in 0..offset as usize {
        let p = Vec3::from(scene.mesh().positions[v]).as_dvec3();
        // The angle between the sun and the sphere's centre as seen from p, against the
        // sphere's angular radius there: the sun's cone is fully blocked or fully clear with a
        // margin of a degree (the mesh is an inscribed polyhedron).
        let to_centre = centre.as_dvec3() - p;
        let apart = to_centre.normalize().dot(sun).clamp(-1.0, 1.0).acos();
        let size = (radius as f64 / to_centre.length()).asin();
        let b = r.radiance[v][0];
        if apart + cone < size - 1f64.to_radians() {
            shadowed += 1;
            assert!(b < 1e-3 * lit, "vertex {v} at {p:?} should be in shadow: {b} (lit {lit})");
        } else if apart - cone > size + 1f64.to_radians() {
            lit_count += 1;
            let e = r.std_error[v][0];
            assert!(
                (b - lit).abs() < 4.0 * e + 0.01 * lit,
                "vertex {v} at {p:?} should be lit: {b} ± {e} against {lit}"
            );
        }
    }
    assert!(shadowed >= 10 && lit_count >= 300, "{shadowed} shadowed, {lit_count} lit vertices tested");
}

#[test]
fn bounces_in_a_closed_white_box_follow_the_geometric_series() {
    // The box turned inside out, with smooth (corner-diagonal) normals so that every ray
    // origin lies strictly inside it.
    let mut inside = box_mesh(Vec3::ZERO, 1.0);
    inside.triangles.iter_mut().for_each(|t| t.swap(1, 2));
    inside.generate_smooth_normals();
    let rho = 0.7f32;
    let scene = PrtScene::new(inside, SceneOptions { ground: None, albedo: Some([rho; 3]), allow_non_manifold: false })
        .unwrap();
    let own = scene.own_vertices();
    let len = 16;
    // Emitted exit transport 1 everywhere; each pass must give ρ times the previous one
    // (every ray hits the box and the barycentrics sum to 1).
    let mut prev = vec![vec![1.0f32; len]; scene.vertices()];
    let mut total = vec![1.0f64; scene.vertices()];
    for pass in 1..=6 {
        let next = bounce_pass(&scene, &prev, &own, 64, 3, pass, &none);
        for (&v, (values, _)) in own.iter().zip(next) {
            total[v] += values[5] as f64;
            prev[v] = values;
        }
    }
    let series: f64 = (0..=6).map(|b| (rho as f64).powi(b)).sum();
    for v in own {
        assert!((total[v] - series).abs() < 1e-5, "vertex {v}: {} against {series}", total[v]);
    }
    // And an open box loses energy: the top face removed, the floor sees the sky.
    let mut open = box_mesh(Vec3::ZERO, 1.0);
    open.triangles.retain(|t| open.normals[t[0] as usize][1] <= 0.5);
    open.triangles.iter_mut().for_each(|t| t.swap(1, 2));
    open.generate_smooth_normals();
    let scene =
        PrtScene::new(open, SceneOptions { ground: None, albedo: Some([rho; 3]), allow_non_manifold: false }).unwrap();
    let own = scene.own_vertices();
    let prev = vec![vec![1.0f32; len]; scene.vertices()];
    let next = bounce_pass(&scene, &prev, &own, 64, 3, 1, &none);
    assert!(next.iter().any(|(v, _)| v[0] < 0.95 * rho));
}

#[test]
fn shards_one_three_and_seven_merge_to_the_same_bits_with_bounces() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/meshes/BoxTextured.glb");
    let mesh = Mesh::read(std::path::Path::new(path)).unwrap();
    let scene = PrtScene::new(mesh, SceneOptions { ground: Some(3), albedo: None, allow_non_manifold: false }).unwrap();
    let opts = options(4, 2, 1);
    let whole = compute_transport(&scene, &opts, Shard::WHOLE, "box", Some(3), None, &none).unwrap().set;
    let mut bytes = Vec::new();
    whole.write_to(&mut bytes).unwrap();
    for n in [1u32, 3, 7] {
        let parts: Vec<(std::path::PathBuf, ReferenceSet<TransportProvenance>)> = (0..n)
            .map(|k| {
                let s = Shard::new(k, n).unwrap();
                (
                    format!("part{k}").into(),
                    compute_transport(&scene, &opts, s, "box", Some(3), None, &none).unwrap().set,
                )
            })
            .collect();
        let merged =
            if n == 1 { ReferenceSet { shard: None, ..parts[0].1.clone() } } else { merge_references(parts).unwrap() };
        let mut other = Vec::new();
        merged.write_to(&mut other).unwrap();
        assert!(other == bytes, "{n} parts merge to different bytes");
    }
}

#[test]
fn seam_copies_get_the_same_value_and_are_computed_once() {
    // Two triangles of a quad whose shared edge is split (as a chart seam splits it), over a
    // ground: the copies must be bit-identical.
    let mesh = Mesh {
        positions: vec![
            [0.0, 0.2, 0.0],
            [1.0, 0.2, 0.0],
            [1.0, 0.2, 1.0],
            [0.0, 0.2, 0.0],
            [1.0, 0.2, 1.0],
            [0.0, 0.2, 1.0],
        ],
        normals: vec![[0.0, 1.0, 0.0]; 6],
        triangles: vec![[0, 2, 1], [3, 5, 4]],
        ..Mesh::default()
    };
    let mut tilted = mesh.clone();
    tilted.normals = vec![Vec3::new(0.3, 1.0, 0.0).normalize().to_array(); 6];
    let scene =
        PrtScene::new(tilted, SceneOptions { ground: Some(2), albedo: Some([0.5; 3]), allow_non_manifold: false })
            .unwrap();
    let (t, _) = transport(&scene, &options(8, 4, 1));
    assert_eq!(t.vertex(0), t.vertex(3));
    assert_eq!(t.vertex(2), t.vertex(4));
    assert_eq!(scene.own_vertices().len(), scene.vertices() - 2);
}

#[test]
fn sh_of_the_clamped_cosine_matches_ramamoorthi_and_hanrahan() {
    // Orthonormality over the octahedral midpoints (R = 16).
    let order = 5;
    let n2 = order * order;
    let coarse = OctGrid::new(16);
    let mut gram = vec![0.0; n2 * n2];
    let points: Vec<[f64; 3]> = (0..coarse.texels()).flat_map(|k| coarse.sub_directions(k).to_vec()).collect();
    for &d in &points {
        let y = sh_basis(order, d);
        for i in 0..n2 {
            for j in 0..n2 {
                gram[i * n2 + j] += y[i] * y[j] * 4.0 * PI / points.len() as f64;
            }
        }
    }
    for (ij, g) in gram.iter().enumerate() {
        assert!((g - if ij % (n2 + 1) == 0 { 1.0 } else { 0.0 }).abs() < 2e-3, "⟨Y{}, Y{}⟩ = {g}", ij / n2, ij % n2);
    }
    let grid = OctGrid::new(64);
    let weights = texel_weights(&grid, order);
    // T = 4 max(0, z): t_{l0} · π · √(4π/(2l+1)) = Â_l.
    let t: Vec<f32> = (0..grid.texels()).map(|k| (4.0 * grid.clamped_cosine(k, [0.0, 0.0, 1.0])) as f32).collect();
    let coefficients = project_transport(&t, 1, &weights, order);
    let analytic = [PI, 2.0 * PI / 3.0, PI / 4.0, 0.0, -PI / 24.0];
    for (l, a) in analytic.iter().enumerate() {
        for m in -(l as i64)..=l as i64 {
            let c = coefficients[l * l + (l as i64 + m) as usize];
            let got = c * PI * (4.0 * PI / (2 * l + 1) as f64).sqrt();
            let want = if m == 0 { *a } else { 0.0 };
            // The texel-constant transport at R = 64 costs about 0.1%.
            assert!((got - want).abs() < 3e-3, "l = {l}, m = {m}: {got} against {want}");
        }
    }
}

#[test]
fn haar_keeping_every_coefficient_equals_exact_and_fewer_do_not() {
    let scene = PrtScene::new(
        icosphere(Vec3::new(0.0, 0.5, 0.0), 0.4, 1),
        SceneOptions { ground: Some(4), albedo: Some([0.3, 0.5, 0.7]), allow_non_manifold: false },
    )
    .unwrap();
    let (t, prov) = transport(&scene, &options(8, 1, 0));
    assert_eq!(t.channels, 3);
    let image = env_image(64, |d| [1.0 + d[0].max(0.0) * 5.0, 0.5 + d[1].abs(), (3.0 * d[2]).exp()]);
    let fit = FitOptions { iterations: 0, seed: 0 };
    let exact_op = project(t.clone(), prov.clone(), Method::Exact, fit, &none).unwrap();
    let exact = relight(&exact_op, &prepare_env(&exact_op, &image, 30.0).unwrap()).unwrap();
    for (k, exactly) in [(64, true), (6, false)] {
        let op = project(t.clone(), prov.clone(), Method::Haar(k), fit, &none).unwrap();
        let b = relight(&op, &prepare_env(&op, &image, 30.0).unwrap()).unwrap();
        let worst = b
            .iter()
            .flatten()
            .zip(exact.iter().flatten())
            .map(|(x, y)| (x - y).abs() / y.abs().max(1e-3))
            .fold(0.0, f64::max);
        assert_eq!(worst < 1e-10, exactly, "haar:{k}: worst relative difference {worst}");
    }
    let odd = transport(&scene, &options(6, 1, 0));
    assert!(project(odd.0, odd.1, Method::Haar(4), fit, &none).is_err());
}

#[test]
fn gauss2d_fits_one_lobe_to_a_single_gaussian_transport() {
    // A transport that is itself one 2D Gaussian over (s, t): one fitted lobe must relight it
    // like the exact operator.
    let res = 16;
    let mut values = vec![0.0f32; res * res];
    let (mx, my, s) = (0.45, 0.55, 0.08);
    for j in 0..res {
        for i in 0..res {
            let (x, y) = ((i as f64 + 0.5) / res as f64 - mx, (j as f64 + 0.5) / res as f64 - my);
            values[j * res + i] = ((-(x * x + y * y) / (2.0 * s * s)).exp() / (2.0 * PI * s * s)) as f32;
        }
    }
    let (lobes, collapsed) = gilo_prt::gauss2d::fit_vertex(&values, res, 1, 1, 400, 1).unwrap();
    assert_eq!(collapsed, 0);
    let env: Vec<[f64; 3]> = (0..res * res).map(|k| [1.0 + (k % res) as f64 / res as f64, 1.0, 2.0]).collect();
    let b = gilo_prt::gauss2d::relight_vertex(&lobes, 1, &env, res);
    let want: f64 = values.iter().zip(&env).map(|(t, l)| *t as f64 * l[0]).sum::<f64>() / (res * res) as f64;
    assert!((b[0] - want).abs() < 0.03 * want, "{} against {want}", b[0]);
}
