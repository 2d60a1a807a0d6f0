//! Lightmap atlases: generated ones hold on real meshes (no overlap when rasterised at the
//! atlas resolution, positive UV area, padding met), a mesh's own valid UVs are kept, and the
//! validator rejects each kind of broken atlas.

mod common;

use gilo_scene::Mesh;
use gilo_scene::atlas::{ATLAS_PADDING, Atlas, AtlasSource};
use gilo_scene::atlas_check::check_atlas;

fn triangle_area(m: &Mesh, t: usize) -> f32 {
    let [a, b, c] = m.triangle(t);
    (b - a).cross(c - a).length() / 2.0
}

fn generated_atlas_holds(mesh: Mesh, resolution: u32) -> Atlas {
    let atlas = Atlas::new(&mesh, resolution).unwrap();
    assert_eq!(atlas.source, AtlasSource::Generated);
    assert_eq!(atlas.charts.len(), atlas.mesh.triangles.len());
    assert!(atlas.charts.iter().all(|&c| c < atlas.chart_count));
    let check = atlas.check().unwrap();
    let dropped = mesh.triangles.len() - atlas.mesh.triangles.len();
    eprintln!(
        "{} triangles ({dropped} slivers left out), {} charts, utilisation {:.3}",
        mesh.triangles.len(),
        atlas.chart_count,
        check.utilisation
    );
    // Only slivers are left out: they carry no visible surface.
    let area = |m: &Mesh| (0..m.triangles.len()).map(|t| f64::from(triangle_area(m, t))).sum::<f64>();
    let lost = 1.0 - area(&atlas.mesh) / area(&mesh);
    assert!(lost.abs() < 1e-5, "{dropped} triangles with {lost:e} of the area left out");
    assert!(check.utilisation > 0.1, "{check:?}");
    // Every kept vertex is a copy of an input vertex.
    atlas.mesh.validate().unwrap();
    atlas
}

#[test]
fn bunny_atlas_holds() {
    if let Some(p) = common::shared_mesh("bunny.obj") {
        generated_atlas_holds(Mesh::read(&p).unwrap(), 1024);
    }
}

#[test]
fn elephant_atlas_holds() {
    if let Some(p) = common::shared_mesh("elephant.obj") {
        generated_atlas_holds(Mesh::read(&p).unwrap(), 512);
    }
}

#[test]
fn kitchen_atlas_holds() {
    if let Some(p) = common::kitchen() {
        let mesh = Mesh::read(&p).unwrap();
        let atlas = generated_atlas_holds(mesh, 1024);
        assert!(atlas.mesh.albedo.is_some(), "the albedo follows the split vertices");
    }
}

/// Two unit quads side by side in UV, `gap` apart, each its own island.
fn two_quads(gap: f32) -> Mesh {
    let w = (1.0 - gap) / 2.0 - 0.1;
    let quad = |x0: f32| [[x0, 0.1], [x0 + w, 0.1], [x0 + w, 0.9], [x0, 0.9]];
    let uvs: Vec<[f32; 2]> = quad(0.05).into_iter().chain(quad(0.05 + w + gap)).collect();
    Mesh {
        positions: uvs.iter().map(|uv| [uv[0], uv[1], 0.0]).collect(),
        normals: vec![[0.0, 0.0, 1.0]; 8],
        uvs: Some(uvs),
        albedo: None,
        triangles: vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]],
    }
}

#[test]
fn a_mesh_s_own_valid_uvs_are_kept() {
    let mesh = two_quads(0.1);
    let atlas = Atlas::new(&mesh, 64).unwrap();
    assert_eq!(atlas.source, AtlasSource::MeshUvs);
    assert_eq!((atlas.chart_count, atlas.charts.clone()), (2, vec![0, 0, 1, 1]));
    assert_eq!(atlas.mesh, mesh);
    // At a lower resolution the same gap is under two texels: the UVs are replaced.
    assert!(Atlas::from_mesh_uvs(&mesh, 16).is_err());
    if let Some(p) = common::shared_mesh("BoxTextured.glb") {
        // The textured cube's UVs overlap (faces share texture space): a new atlas is made.
        let atlas = Atlas::new(&Mesh::read(&p).unwrap(), 256).unwrap();
        assert_eq!(atlas.source, AtlasSource::Generated);
        atlas.check().unwrap();
    }
}

#[test]
fn the_validator_rejects_overlap_thin_padding_and_degenerate_uvs() {
    let mesh = two_quads(0.1);
    let uvs = mesh.uvs.clone().unwrap();
    let check = |uvs: &[[f32; 2]], charts: &[u32]| check_atlas(uvs, &mesh.triangles, charts, 64, 64, ATLAS_PADDING);
    let ok = check(&uvs, &[0, 0, 1, 1]).unwrap();
    assert!((ok.utilisation - 2.0 * 0.8 * 0.35).abs() < 1e-6, "{ok:?}");
    // One chart id for a whole quad's neighbour: the quads overlap when moved onto each other.
    let mut moved = uvs.clone();
    for uv in &mut moved[4..] {
        uv[0] -= 0.3;
    }
    assert!(check(&moved, &[0, 0, 1, 1]).unwrap_err().to_string().contains("both cover texel"));
    // A gap of one texel (1/64) is under the padding.
    let near = two_quads(1.5 / 64.0).uvs.unwrap();
    assert!(check(&near, &[0, 0, 1, 1]).unwrap_err().to_string().contains("closer than 2 texels"));
    // A gap of three empty texels passes.
    check(&two_quads(4.0 / 64.0).uvs.unwrap(), &[0, 0, 1, 1]).unwrap();
    let mut flat = uvs.clone();
    flat[2] = flat[1];
    assert!(check(&flat, &[0, 0, 1, 1]).unwrap_err().to_string().contains("zero UV area"));
    let mut outside = uvs.clone();
    outside[0] = [-0.1, 0.5];
    assert!(check(&outside, &[0, 0, 1, 1]).unwrap_err().to_string().contains("outside"));
    assert!(check(&uvs, &[0, 0, 1]).is_err());
}

#[test]
fn an_atlas_written_as_obj_reads_back_bit_for_bit_as_its_own_atlas() {
    let Some(p) = common::shared_mesh("bunny_small.obj") else { return };
    let mut mesh = Mesh::read(&p).unwrap();
    mesh.albedo = Some(mesh.positions.iter().map(|q| q.map(|x| x.abs().fract())).collect());
    let atlas = Atlas::new(&mesh, 256).unwrap();
    let dir = std::env::temp_dir().join(format!("gilo-scene-atlas-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("bunny_atlas.obj");
    gilo_scene::obj_write::write_obj(&atlas.mesh, &out).unwrap();
    let back = Mesh::read(&out).unwrap();
    assert_eq!(back, atlas.mesh, "positions, normals, UVs, albedo and triangles round-trip exactly");
    let again = Atlas::new(&back, 256).unwrap();
    assert_eq!((again.source, again.chart_count), (AtlasSource::MeshUvs, atlas.chart_count));
    let leftovers = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains(".tmp"))
        .count();
    assert_eq!(leftovers, 0);
}
