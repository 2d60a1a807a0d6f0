//! Mesh loading: OBJ, OBJ with materials inside a zstd stream, GLB; generated normals; bad input.

mod common;

use gilo_scene::Mesh;
use std::path::Path;

fn temp(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gilo-scene-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn obj_without_normals_gets_unit_smooth_normals() {
    if let Some(p) = common::shared_mesh("bunny_small.obj") {
        let m = Mesh::read(&p).unwrap();
        assert_eq!((m.positions.len(), m.triangles.len()), (1839, 3674));
        assert!(m.normals.iter().all(|n| (n[0] * n[0] + n[1] * n[1] + n[2] * n[2] - 1.0).abs() < 1e-5));
        assert!(m.albedo.is_none(), "the bunny has no materials");
    }
}

#[test]
fn zstd_obj_reads_materials_and_glb_reads_its_scene() {
    if let Some(p) = common::kitchen() {
        let m = Mesh::read(&p).unwrap();
        assert!(m.triangles.len() > 50_000, "{}", m.triangles.len());
        let albedo = m.albedo.as_ref().expect("the kitchen's MTL gives diffuse colours");
        assert!(albedo.iter().any(|a| a != &albedo[0]), "several materials");
    }
    if let Some(p) = common::shared_mesh("BoxTextured.glb") {
        let m = Mesh::read(&p).unwrap();
        assert_eq!(m.triangles.len(), 12);
        assert!(m.uvs.is_some());
        let (lo, hi) = m.bounds();
        assert!((0..3).all(|k| (hi[k] - lo[k] - 1.0).abs() < 1e-5), "a unit cube: {lo:?} {hi:?}");
    }
}

#[test]
fn bad_meshes_are_clean_errors_naming_the_file() {
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n".to_vec()),
        ("range.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec()),
        ("empty.obj", b"v 0 0 0\nv 1 0 0\n".to_vec()),
        ("garbage.obj.zst", b"not zstd at all".to_vec()),
        ("notglb.glb", b"glTF\x02\x00\x00\x00".to_vec()),
        // Inputs on which the gltf crate itself panics (found by tests/mutation.rs).
        (
            "missing_accessor.gltf",
            br#"{"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
                "meshes": [{"primitives": [{"attributes": {"POSITION": 2}}]}]}"#
                .to_vec(),
        ),
        (
            "float_indices.gltf",
            br#"{"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
                "buffers": [{"byteLength": 48, "uri": "float_indices.bin"}],
                "bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 12}],
                "accessors": [
                  {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
                  {"bufferView": 1, "componentType": 5126, "count": 3, "type": "SCALAR"}],
                "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}]}"#
                .to_vec(),
        ),
        // An index past the vertices of a mesh without normals (smooth normals are generated).
        (
            "index_range.gltf",
            br#"{"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
                "buffers": [{"byteLength": 48, "uri": "triangle.bin"}],
                "bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
                "accessors": [
                  {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
                  {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}],
                "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}]}"#
                .to_vec(),
        ),
        // A node that is its own child (refused on the second visit, not after a million).
        (
            "cycle.gltf",
            br#"{"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "children": [0]}],
                "buffers": [{"byteLength": 48, "uri": "triangle.bin"}],
                "bufferViews": [{"buffer": 0, "byteLength": 36}],
                "accessors": [
                  {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}],
                "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}]}"#
                .to_vec(),
        ),
    ];
    let corners: [f32; 12] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 2.0];
    temp("float_indices.bin", &corners.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>());
    let indices = [0u16, 1, 7, 0, 0, 0];
    let triangle: Vec<u8> =
        corners[..9].iter().flat_map(|v| v.to_le_bytes()).chain(indices.iter().flat_map(|i| i.to_le_bytes())).collect();
    temp("triangle.bin", &triangle);
    for (name, bytes) in cases {
        let p = temp(name, &bytes);
        let err = Mesh::read(&p).expect_err(name).to_string();
        assert!(err.contains(name), "{name}: {err}");
    }
    if let Some(glb) = common::shared_mesh("BoxTextured.glb") {
        let bytes = std::fs::read(&glb).unwrap();
        for cut in [12, 100, bytes.len() / 2, bytes.len() - 1] {
            let p = temp("truncated.glb", &bytes[..cut]);
            assert!(Mesh::read(&p).is_err(), "a GLB cut at {cut} bytes was accepted");
        }
    }
    assert!(Mesh::read(Path::new("missing.obj")).unwrap_err().to_string().contains("missing.obj"));
}
