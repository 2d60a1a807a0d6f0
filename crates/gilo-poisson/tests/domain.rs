//! Domains: built-ins, JSON errors, closest point against brute force, z parameterisation,
//! interior test against the mask.

use gilo_core::synthetic::Rng;
use gilo_poisson::Domain;
use std::path::Path;

#[test]
fn builtin_disk_and_square_have_the_unit_bbox() {
    for name in ["disk", "square"] {
        let d = Domain::builtin(name).unwrap();
        assert_eq!(d.bbox(), [-1.0, -1.0, 1.0, 1.0], "{name}");
    }
    let disk = Domain::builtin("disk").unwrap();
    assert!((disk.total_length() - std::f64::consts::TAU).abs() < 1e-4);
    assert!(Domain::builtin("nope").is_err());
    for name in Domain::BUILTINS {
        let d = Domain::load(name).unwrap();
        assert!(d.contains([0.0, 0.5]) || d.contains([0.0, -0.5]) || d.contains([0.5, 0.0]), "{name}");
    }
}

#[test]
fn disk_z_is_the_polar_angle_over_two_pi() {
    let d = Domain::builtin("disk").unwrap();
    for &z in &[0.0, 0.1, 0.25, 0.5, 0.77, 0.999] {
        let phi = std::f64::consts::TAU * z;
        let p = d.point_at(z);
        assert!((p[0] - phi.cos()).abs() < 1e-5 && (p[1] - phi.sin()).abs() < 1e-5, "z={z}: {p:?}");
        // A point just inside maps back to about the same z (the polygon projection moves it by
        // at most (1 − r)·(π/1024)/2π along the boundary).
        let (dist, zc) = d.closest([0.999 * phi.cos(), 0.999 * phi.sin()]);
        assert!((dist - 1e-3).abs() < 1e-5);
        let dz = (zc - z + 0.5).rem_euclid(1.0) - 0.5;
        assert!(dz.abs() < 1e-6, "z={z}: {zc}");
    }
}

#[test]
fn z_wraps_on_closed_curves() {
    for name in ["disk", "square", "star"] {
        let d = Domain::builtin(name).unwrap();
        let (a, b) = (d.point_at(1e-7), d.point_at(1.0 - 1e-7));
        let gap = (a[0] - b[0]).hypot(a[1] - b[1]);
        assert!(gap < 2e-7 * d.total_length(), "{name}: {a:?} vs {b:?}");
        assert_eq!(d.point_at(1.0), d.point_at(0.0));
        assert_eq!(d.point_at(-0.25), d.point_at(0.75));
        // The start vertex itself reports z = 0, not 1.
        let p0 = d.point_at(0.0);
        let (dist, z) = d.closest(p0);
        assert!(dist < 1e-12 && z < 1e-9, "{name}: z = {z}");
    }
    // On a closed curve that is not the last one, its end maps to its own start.
    let d = Domain::builtin("occluder").unwrap();
    let outer = 8.0 / d.total_length();
    let (_, z) = d.closest([-1.0, -1.0]);
    assert!(z < 1e-12);
    let inner_start = d.curves()[1].points[0];
    let (_, z) = d.closest(inner_start);
    assert!((z - outer).abs() < 1e-12, "{z} vs {outer}");
}

#[test]
fn closest_matches_brute_force() {
    let mut rng = Rng::new(7);
    for name in Domain::BUILTINS {
        let d = Domain::builtin(name).unwrap();
        for _ in 0..2000 {
            let p = [rng.uniform(-1.3, 1.3), rng.uniform(-1.3, 1.3)];
            let fast = d.closest_point(p);
            let slow = d.closest_brute_force(p);
            assert!((fast.distance - slow.distance).abs() < 1e-12, "{name} {p:?}");
            // Ties between segments may pick a different (equally close) point.
            if (fast.z - slow.z).abs() > 1e-9 {
                let q = d.point_at(fast.z);
                assert!(((q[0] - p[0]).hypot(q[1] - p[1]) - slow.distance).abs() < 1e-9, "{name} {p:?}");
            }
            let hinted = d.closest_point_within(p, 2.0 * slow.distance + 1e-9);
            assert_eq!(hinted.distance, fast.distance);
            // Relaxed bounds bracket the distance, with the promised gap.
            let slack = |b: f64| 1e-3 + 0.1 * b * b;
            let (lo, hi) = d.distance_bounds(p, f64::INFINITY, slack);
            assert!(lo <= slow.distance + 1e-12 && slow.distance <= hi + 1e-12, "{name} {p:?}: {lo} {hi}");
            assert!((hi - slack(hi) - lo).abs() < 1e-12 || lo == 0.0);
            let (lo2, hi2) = d.distance_bounds(p, 3.0 * slow.distance + 1e-9, slack);
            assert!(lo2 <= slow.distance + 1e-12 && slow.distance <= hi2 + 1e-12);
        }
    }
}

#[test]
fn interior_follows_even_odd_rules() {
    let occ = Domain::builtin("occluder").unwrap();
    assert!(occ.contains([-0.7, 0.0]));
    assert!(!occ.contains([0.15, 0.0]), "the wall is a hole");
    assert!(!occ.contains([1.5, 0.0]));
    let slit = Domain::builtin("open-curve").unwrap();
    assert!(slit.contains([0.0, -0.1 + 1e-3]) && slit.contains([0.0, -0.1 - 1e-3]), "slits do not cut the interior");
    let star = Domain::builtin("star").unwrap();
    assert!(star.contains([0.9, 0.0]) && !star.contains([0.6, 0.6 * (0.2f64).tan()]));
    // The mask uses the same crossing rule as contains().
    for name in Domain::BUILTINS {
        let d = Domain::builtin(name).unwrap();
        let grid = d.grid(37, 29).unwrap();
        let mask = d.mask_image(37, 29).unwrap();
        for p in 0..grid.pixels() {
            assert_eq!(mask.data[p] == 1.0, d.contains(grid.centre_of(p)), "{name} pixel {p}");
        }
    }
}

fn err_of(text: &str) -> String {
    Domain::from_json_str(text).unwrap_err().to_string()
}

#[test]
fn json_round_trip_and_errors() {
    let d = Domain::from_json_str(r#"{"curves": [{"points": [[0,0],[1,0],[1,1],[0,0]], "closed": true}]}"#).unwrap();
    assert_eq!(d.curves()[0].points.len(), 3, "the closing duplicate is dropped");
    let again = Domain::from_json_str(&d.to_json()).unwrap();
    assert_eq!(again.curves(), d.curves());

    assert!(
        err_of(
            r#"{"curves": [{"points": [[0,0]], "closed": false}, {"points": [[0,0],[1,0],[0,1]], "closed": true}]}"#
        )
        .contains("curve 0: a open curve needs at least 2 points")
    );
    assert!(err_of(r#"{"curves": [{"points": [[0,0],[1,0]], "closed": true}]}"#).contains("at least 3 points"));
    assert!(
        err_of(r#"{"curves": [{"points": [[0,0],[1,0],[1,0],[0,1]], "closed": true}]}"#)
            .contains("zero-length segment from point 1 to point 2")
    );
    assert!(err_of(r#"{"curves": [{"points": [[0,0],[1,0]]}]}"#).contains("at least one closed curve"));
    assert!(err_of(r#"{"curves": []}"#).contains("at least one curve"));
    assert!(
        err_of(r#"{"curves": [{"points": [[0,0],[1e999,0],[0,1]], "closed": true}]}"#).contains("invalid domain JSON")
    );
    assert!(err_of(r#"{"curves": [{"points": [[0,0],[1,0],[0,1]], "closd": true}]}"#).contains("unknown field"));
    assert!(err_of("{").contains("invalid domain JSON"));
    let nan = gilo_poisson::Curve { points: vec![[0.0, 0.0], [f64::NAN, 0.0], [0.0, 1.0]], closed: true };
    assert!(Domain::new(vec![nan]).unwrap_err().to_string().contains("curve 0, point 1: coordinates must be finite"));

    let dir = std::env::temp_dir().join(format!("gilo-poisson-domain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"{"curves": [{"points": [[0,0],[1,0]], "closed": true}]}"#).unwrap();
    let msg = Domain::load(bad.to_str().unwrap()).unwrap_err().to_string();
    assert!(msg.starts_with(bad.to_str().unwrap()) && msg.contains("at least 3 points"), "{msg}");
    let missing = Domain::from_file(Path::new("/nonexistent/domain.json")).unwrap_err().to_string();
    assert!(missing.contains("/nonexistent/domain.json"), "{missing}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A slit has two faces: a point above the open curve (to the left of the direction of its
/// points) meets the way out, a point below meets the way back, and the two parameters name the
/// same point of the plane, mirrored within the slit's span.
#[test]
fn a_slit_has_two_faces() {
    let d = Domain::builtin("open-curve").unwrap();
    let slit = d.z_spans()[1];
    let mid = slit.lo + 0.5 * slit.period();
    for x in [-0.5, -0.2, 0.0, 0.3, 0.55] {
        let y = -0.1 + 0.3 * (std::f64::consts::PI * x / 1.2).sin();
        let above = d.closest_point([x, y + 0.01]);
        let below = d.closest_point([x, y - 0.01]);
        assert_eq!((above.curve, below.curve), (1, 1), "x = {x}");
        assert!(above.z >= slit.lo && above.z < mid, "x = {x}: above at z {}", above.z);
        assert!(below.z > mid && below.z < slit.hi, "x = {x}: below at z {}", below.z);
        // Nearly the same point of the curve (offsets along y land apart by at most their
        // length where the curve slopes), at mirrored parameters; point_at agrees with both.
        assert!((above.point[0] - below.point[0]).abs() < 0.02, "x = {x}");
        let arc = |z: f64| z * d.total_length();
        assert!((arc(above.z - slit.lo) - arc(slit.hi - below.z)).abs() < 0.02, "x = {x}");
        for b in [above, below] {
            let p = d.point_at(b.z);
            assert!((p[0] - b.point[0]).hypot(p[1] - b.point[1]) < 1e-9, "x = {x}: {p:?} vs {:?}", b.point);
        }
        // The brute-force search picks the same face.
        assert_eq!(d.closest_brute_force([x, y - 0.01]).z, below.z);
    }
    // The far tip joins the faces: just beyond it, both searches meet the middle of the span.
    let tip = d.closest_point([0.7, -0.1 + 0.3 * (std::f64::consts::PI * 0.6 / 1.2).sin()]);
    assert!((tip.z - mid).abs() < 1e-9, "{} vs {mid}", tip.z);
}

/// At a sharp bend of a slit (135°), points all round the vertex get the face they are on: the
/// left face is the angular sector swept counter-clockwise from the way out to the way in.
#[test]
fn a_bent_slit_gets_the_right_face_at_its_vertex() {
    use gilo_poisson::Curve;
    let square = Curve { points: vec![[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]], closed: true };
    let bend = 0.75 * std::f64::consts::PI;
    let (a, v, b) = ([-0.5, 0.0], [0.0, 0.0], [0.5 * bend.cos(), 0.5 * bend.sin()]);
    let d = Domain::new(vec![square, Curve { points: vec![a, v, b], closed: false }]).unwrap();
    let slit = d.z_spans()[1];
    let mid = slit.lo + 0.5 * slit.period();
    let angle = |p: [f64; 2]| p[1].atan2(p[0]).rem_euclid(std::f64::consts::TAU);
    let (out_dir, back_dir) = (angle([b[0] - v[0], b[1] - v[1]]), angle([a[0] - v[0], a[1] - v[1]]));
    for k in 0..72 {
        let theta = std::f64::consts::TAU * (k as f64 + 0.5) / 72.0;
        let p = [0.02 * theta.cos(), 0.02 * theta.sin()];
        // Left of the way a → v → b: between the outgoing direction and the incoming one, CCW.
        let left = (theta - out_dir).rem_euclid(std::f64::consts::TAU)
            < (back_dir - out_dir).rem_euclid(std::f64::consts::TAU);
        for hit in [d.closest_point(p), d.closest_brute_force(p)] {
            assert_eq!(hit.curve, 1);
            let on_left = hit.z < mid;
            assert_eq!(on_left, left, "θ = {theta:.3}: z {} (faces split at {mid})", hit.z);
        }
    }
}

/// The built-in outlines are simple: no two segments of a closed curve cross (the curled arms of
/// the octopus included), so the even–odd interior is the shape drawn.
#[test]
fn builtin_closed_outlines_do_not_cross_themselves() {
    let cross = |a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]| {
        let side =
            |p: [f64; 2], q: [f64; 2], r: [f64; 2]| (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
        side(a, b, c) * side(a, b, d) < 0.0 && side(c, d, a) * side(c, d, b) < 0.0
    };
    for name in ["star", "octopus", "disk"] {
        let d = Domain::builtin(name).unwrap();
        let pts = &d.curves()[0].points;
        let n = pts.len();
        for i in 0..n {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            for j in i + 2..n {
                if (j + 1) % n == i {
                    continue;
                }
                assert!(!cross(a, b, pts[j], pts[(j + 1) % n]), "{name}: segments {i} and {j} cross");
            }
        }
    }
}
