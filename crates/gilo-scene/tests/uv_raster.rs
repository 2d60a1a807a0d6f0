//! UV-space rasterisation: coverage of a known quad, exact interpolation of linear functions,
//! and dilation that fills the padding without touching covered texels or bleeding across
//! charts under bilinear lookups.

mod common;

use gilo_core::synthetic::Rng;
use gilo_image::Image;
use gilo_scene::Mesh;
use gilo_scene::atlas::{ATLAS_PADDING, Atlas};
use gilo_scene::render::Lightmap;
use gilo_scene::uv_raster::{UvRaster, dilate, texel_centre};

/// A quad over UV `[x0, x1]²` as two triangles, position = (u, v, 0).
fn quad(x0: f32, x1: f32) -> Mesh {
    let uvs = vec![[x0, x0], [x1, x0], [x1, x1], [x0, x1]];
    Mesh {
        positions: uvs.iter().map(|uv| [uv[0], uv[1], 0.0]).collect(),
        normals: vec![[0.0, 0.0, 1.0]; 4],
        uvs: Some(uvs),
        albedo: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

#[test]
fn a_quad_covers_exactly_the_texels_whose_centres_it_contains() {
    // [0.25, 0.75]² at 8×8: centres (i + ½)/8 inside for i = 2..=5.
    let m = quad(0.25, 0.75);
    let r = UvRaster::new(m.uvs.as_ref().unwrap(), &m.triangles, 8, 8).unwrap();
    for j in 0..8 {
        for i in 0..8 {
            let inside = (2..=5).contains(&i) && (2..=5).contains(&j);
            assert_eq!(r.triangle[j * 8 + i].is_some(), inside, "texel ({i}, {j})");
        }
    }
    // The diagonal runs through texel centres: each goes to exactly one triangle.
    let whole = quad(0.0, 1.0);
    let one = |t: usize| UvRaster::new(whole.uvs.as_ref().unwrap(), &whole.triangles[t..=t], 8, 8).unwrap();
    let (a, b) = (one(0), one(1));
    for k in 0..64 {
        assert_eq!(a.triangle[k].is_some() as u32 + b.triangle[k].is_some() as u32, 1, "texel {k}");
    }
    // Positions interpolate to the texel centres (position = (u, v, 0)).
    let r = UvRaster::new(whole.uvs.as_ref().unwrap(), &whole.triangles, 8, 8).unwrap();
    let p = r.positions(&whole).unwrap();
    for j in 0..8u32 {
        for i in 0..8u32 {
            let c = texel_centre(i, j, 8, 8);
            let q = p[(j * 8 + i) as usize];
            assert!((q[0] as f64 - c[0]).abs() < 1e-6 && (q[1] as f64 - c[1]).abs() < 1e-6, "{q:?} vs {c:?}");
        }
    }
    assert!(r.normals(&whole).unwrap().iter().all(|n| *n == [0.0, 0.0, 1.0]));
    assert_eq!(r.chart_mask(&[7, 7]).unwrap(), vec![Some(7); 64]);
}

fn bunny_atlas() -> Option<Atlas> {
    let p = common::shared_mesh("bunny_small.obj")?;
    Some(Atlas::new(&Mesh::read(&p).unwrap(), 256).unwrap())
}

#[test]
fn interpolation_is_exact_for_a_function_linear_in_uv() {
    let Some(atlas) = bunny_atlas() else { return };
    let f = |uv: [f64; 2]| 2.0 * uv[0] - 3.0 * uv[1] + 0.5;
    let values: Vec<[f32; 1]> = atlas.uvs().iter().map(|uv| [f([uv[0] as f64, uv[1] as f64]) as f32]).collect();
    let r = UvRaster::new(atlas.uvs(), &atlas.mesh.triangles, 256, 256).unwrap();
    let lightmap = r.interpolate(&atlas.mesh.triangles, &values).unwrap();
    let mut covered = 0;
    for (k, t) in r.triangle.iter().enumerate() {
        if t.is_some() {
            let c = texel_centre(k as u32 % 256, k as u32 / 256, 256, 256);
            assert!((lightmap[k][0] as f64 - f(c)).abs() < 2e-5, "texel {k}: {} vs {}", lightmap[k][0], f(c));
            covered += 1;
        } else {
            assert_eq!(lightmap[k], [0.0]);
        }
    }
    assert!(covered > 256 * 256 / 10, "{covered}");
}

#[test]
fn dilation_fills_the_padding_never_overwrites_and_does_not_bleed() {
    let Some(atlas) = bunny_atlas() else { return };
    let n = 256u32;
    let r = UvRaster::new(atlas.uvs(), &atlas.mesh.triangles, n, n).unwrap();
    let covered = r.chart_mask(&atlas.charts).unwrap();
    // Each texel carries its chart's id as its value, so any bleeding shows as a wrong value.
    let ids: Vec<[f32; 3]> = covered.iter().map(|c| [c.map_or(-1.0, |c| c as f32); 3]).collect();
    let mut image = Image::from_data(n, n, 3, ids.as_flattened().to_vec()).unwrap();
    let mut mask = covered.clone();
    dilate(&mut image, &mut mask, ATLAS_PADDING).unwrap();
    let value = |k: usize| &image.data[3 * k..3 * k + 3];
    let mut filled = 0;
    for k in 0..covered.len() {
        if let Some(c) = covered[k] {
            assert_eq!((mask[k], value(k)), (Some(c), &[c as f32; 3][..]), "texel {k} was overwritten");
        } else if let Some(c) = mask[k] {
            assert_eq!(value(k), &[c as f32; 3], "dilated texel {k} mixes charts");
            filled += 1;
        }
    }
    // Every empty texel next to a covered one was filled.
    for (k, filled) in mask.iter().enumerate() {
        let (i, j) = ((k as u32 % n) as i64, (k as u32 / n) as i64);
        let near_covered = (-1..=1i64).any(|dj| {
            (-1..=1i64).any(|di| {
                let (x, y) = (i + di, j + dj);
                (0..n as i64).contains(&x)
                    && (0..n as i64).contains(&y)
                    && covered[(y * n as i64 + x) as usize].is_some()
            })
        });
        assert!(!near_covered || filled.is_some(), "texel {k} beside a chart stayed empty");
    }
    assert!(filled > 0);
    assert!(dilate(&mut image, &mut mask[1..], 1).is_err());
    // Bilinear lookups at random points of random triangles read only their own chart.
    let map = Lightmap::new(&image).unwrap();
    let mut rng = Rng::new(5);
    for _ in 0..20_000 {
        let t = rng.below(atlas.mesh.triangles.len());
        let (a, b) = (rng.uniform(0.0, 1.0) as f32, rng.uniform(0.0, 1.0) as f32);
        let (a, b) = if a + b > 1.0 { (1.0 - a, 1.0 - b) } else { (a, b) };
        let [p, q, s] = atlas.mesh.triangles[t].map(|v| atlas.uvs()[v as usize]);
        let uv = [0, 1].map(|k| p[k] + a * (q[k] - p[k]) + b * (s[k] - p[k]));
        let got = map.bilinear(uv)[0];
        assert!(
            (got - atlas.charts[t] as f32).abs() < 1e-4,
            "triangle {t} at {uv:?}: chart {} read {got}",
            atlas.charts[t]
        );
    }
}
