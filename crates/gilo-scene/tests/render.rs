//! The pinhole camera and the CPU rasteriser: projection against the pixel rays, coverage and
//! depth of a known quad, near-plane clipping from inside a box, bit-identical output on any
//! thread count, and a lightmap baked from vertex colours rendering like the vertex colours.

mod common;

use gilo_image::Image;
use gilo_scene::Mesh;
use gilo_scene::atlas::{ATLAS_PADDING, Atlas};
use gilo_scene::camera::Camera;
use gilo_scene::render::{Lightmap, Shading, headlight_colours, render};
use gilo_scene::uv_raster::{UvRaster, dilate};
use glam::Vec3;

#[test]
fn pixel_rays_and_projection_agree() {
    let cam = Camera::look_at([1.0, 2.0, 5.0], [0.0, 0.5, 0.0], 50.0).unwrap();
    let (w, h) = (64, 48);
    let centre = cam.project(cam.to_camera(cam.target), w, h);
    assert!((centre[0] - 32.0).abs() < 1e-4 && (centre[1] - 24.0).abs() < 1e-4, "{centre:?}");
    for (i, j) in [(0, 0), (63, 0), (10, 40), (63, 47)] {
        let d = Vec3::from(cam.ray_direction(i, j, w, h));
        let p = Vec3::from(cam.eye) + 3.0 * d;
        let px = cam.project(cam.to_camera(p.to_array()), w, h);
        assert!((px[0] - (i as f32 + 0.5)).abs() < 1e-3 && (px[1] - (j as f32 + 0.5)).abs() < 1e-3, "{px:?}");
    }
    // y up: a point above the target is above the centre (smaller row).
    assert!(cam.project(cam.to_camera([0.0, 1.0, 0.0]), w, h)[1] < 24.0);
    assert!(Camera::look_at([0.0; 3], [0.0; 3], 45.0).is_err());
    assert!(Camera::look_at([0.0, 5.0, 0.0], [0.0; 3], 45.0).is_err(), "straight down has no right vector");
    assert!(Camera::look_at([f32::NAN, 0.0, 1.0], [0.0; 3], 45.0).is_err());
    assert!(Camera::look_at([0.0, 0.0, 1.0], [0.0; 3], 180.0).is_err());
}

/// The square [−1, 1]² at z = 0, facing +z, with UVs over [0, 1]².
fn square() -> Mesh {
    let p = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]];
    Mesh {
        positions: p.to_vec(),
        normals: vec![[0.0, 0.0, 1.0]; 4],
        uvs: Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        albedo: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

#[test]
fn a_square_covers_its_projected_pixels_at_its_depth() {
    // At distance 2 with a 90° field of view the square fills exactly the middle half.
    let cam = Camera::look_at([0.0, 0.0, 4.0], [0.0; 3], 90.0).unwrap();
    let colours = vec![[0.25, 0.5, 1.0]; 4];
    let img = render(&square(), &cam, 32, 32, Shading::VertexColours(&colours), [0.0; 3]).unwrap();
    for j in 0..32 {
        for i in 0..32 {
            let inside = (12..20).contains(&i) && (12..20).contains(&j);
            let k = j * 32 + i;
            assert_eq!(img.depth[k].is_finite(), inside, "pixel ({i}, {j})");
            if inside {
                assert!((img.depth[k] - 4.0).abs() < 1e-5);
                assert_eq!(&img.image.data[3 * k..3 * k + 3], &[0.25, 0.5, 1.0]);
            } else {
                assert_eq!(&img.image.data[3 * k..3 * k + 3], &[0.0; 3]);
            }
        }
    }
    let bad = vec![[0.0; 3]; 3];
    assert!(render(&square(), &cam, 32, 32, Shading::VertexColours(&bad), [0.0; 3]).is_err());
    let grey = Image::from_data(2, 1, 1, vec![0.5, f32::NAN]).unwrap();
    assert!(Lightmap::new(&grey).is_err(), "a NaN texel");
    let two = Image::from_data(2, 1, 2, vec![0.5; 4]).unwrap();
    assert!(Lightmap::new(&two).is_err(), "two channels");
    let nan = vec![[f32::NAN; 3]; 4];
    assert!(render(&square(), &cam, 32, 32, Shading::VertexColours(&nan), [0.0; 3]).is_err());
}

#[test]
fn a_camera_inside_a_box_sees_walls_everywhere() {
    // A closed cube around the eye: near-plane clipping must keep every wall.
    let corners: Vec<[f32; 3]> = (0..8)
        .map(|k| [(k & 1) as f32 * 2.0 - 1.0, (k >> 1 & 1) as f32 * 2.0 - 1.0, (k >> 2 & 1) as f32 * 2.0 - 1.0])
        .collect();
    let faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
    let triangles = faces.iter().flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]]).collect();
    let mut mesh = Mesh { positions: corners, normals: vec![], uvs: None, albedo: None, triangles };
    mesh.generate_smooth_normals();
    let cam = Camera::look_at([0.3, 0.2, 0.1], [1.0, 0.5, -1.0], 100.0).unwrap();
    let colours = headlight_colours(&mesh, cam.eye);
    let img = render(&mesh, &cam, 40, 30, Shading::VertexColours(&colours), [0.0; 3]).unwrap();
    assert!(img.depth.iter().all(|d| d.is_finite() && *d > 0.0), "a pixel saw through a wall");
    assert!(img.image.data.iter().all(|c| c.is_finite() && *c > 0.0));
}

#[test]
fn renders_are_bit_identical_on_any_thread_count_and_lightmaps_match_vertex_colours() {
    let Some(p) = common::shared_mesh("bunny_small.obj") else { return };
    let atlas = Atlas::new(&Mesh::read(&p).unwrap(), 512).unwrap();
    let mesh = &atlas.mesh;
    let (w, h) = (160, 120);
    let cam = Camera::framing(mesh.bounds(), w, h).unwrap();
    // Colours that vary smoothly: the normal mapped to [0, 1].
    let colours: Vec<[f32; 3]> = mesh.normals.iter().map(|n| n.map(|x| 0.5 + 0.5 * x)).collect();
    let draw = |threads: usize, shading: Shading<'_>| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| render(mesh, &cam, w, h, shading, [0.0; 3]).unwrap())
    };
    let (one, two) = (draw(1, Shading::VertexColours(&colours)), draw(2, Shading::VertexColours(&colours)));
    assert!(one.image.data.iter().zip(&two.image.data).all(|(a, b)| a.to_bits() == b.to_bits()));
    let seen = one.depth.iter().filter(|d| d.is_finite()).count();
    assert!(seen > (w * h) as usize / 10, "the default camera frames the mesh: {seen} pixels");
    // Bake the colours into the atlas, dilate, and render through the lightmap.
    let r = UvRaster::new(atlas.uvs(), &mesh.triangles, 512, 512).unwrap();
    let mut baked = r.lightmap(&mesh.triangles, &colours).unwrap();
    let mut mask = r.chart_mask(&atlas.charts).unwrap();
    dilate(&mut baked, &mut mask, ATLAS_PADDING).unwrap();
    let map = Lightmap::new(&baked).unwrap();
    let lit = draw(2, Shading::Lightmap(map));
    assert_eq!(lit.depth, one.depth);
    let diff: f64 =
        lit.image.data.iter().zip(&one.image.data).map(|(a, b)| (a - b).abs() as f64).sum::<f64>() / (3 * seen) as f64;
    assert!(diff < 0.01, "mean |lightmap − vertex colours| = {diff}");
}
