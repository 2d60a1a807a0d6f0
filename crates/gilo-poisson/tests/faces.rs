//! The face cut across slits (`gilo_poisson::faces`): which lobes and pixels get which bits, the
//! fit's rule against the solve's, and a solve that carries a jump across the slit only when
//! the kernel was fitted with the cut.

use gilo_core::Mixture;
use gilo_poisson::Domain;
use gilo_poisson::faces::{ALL_BITS, FACE_BAND_KEY, FaceBands, PLAIN_LOBE, split_by_face};
use gilo_poisson::solve::{SolveSettings, Solver};
use gilo_raster::ANY_BIT;
use gilo_raster::render::Backend;
use serde_json::json;

const BAND: f64 = 0.06;

fn open_curve() -> Domain {
    Domain::builtin("open-curve").unwrap()
}

/// The slit's middle is (0, −0.1), where its upper face (walked first) is on the left.
const MIDDLE: [f64; 2] = [0.0, -0.1];

#[test]
fn only_slits_have_faces_and_the_band_must_be_positive() {
    for name in ["disk", "square", "occluder", "star", "octopus"] {
        assert!(FaceBands::new(&Domain::builtin(name).unwrap(), BAND).unwrap().is_none(), "{name}");
    }
    let d = open_curve();
    assert!(FaceBands::new(&d, BAND).unwrap().is_some());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(FaceBands::new(&d, bad).is_err(), "band {bad}");
    }
    // A band longer than half the slit leaves no face beyond the tips.
    assert!(FaceBands::new(&d, 1.0).unwrap().is_none());
}

#[test]
fn lobes_take_their_face_and_pixels_lose_the_far_face() {
    let d = open_curve();
    let faces = FaceBands::new(&d, BAND).unwrap().unwrap();
    let above = d.closest_point([MIDDLE[0], MIDDLE[1] + 0.01]);
    let below = d.closest_point([MIDDLE[0], MIDDLE[1] - 0.01]);
    assert_eq!(faces.lobe_id(above.z), ANY_BIT | 2, "upper face z {}", above.z);
    assert_eq!(faces.lobe_id(below.z), ANY_BIT | 4, "lower face z {}", below.z);
    // The outer square, and the slit within the band of a tip, are plain.
    let tip = d.closest_point([0.6, 0.2 + 0.01]);
    assert_eq!(faces.lobe_id(tip.z), PLAIN_LOBE);
    assert_eq!(faces.lobe_id(d.closest_point([0.0, -0.99]).z), PLAIN_LOBE);
    // The rule the fit uses is the solve's, everywhere in z.
    let pixels = vec![0; 4];
    let lm = faces.lobe_mask(pixels);
    for k in 0..10_000 {
        let z = k as f64 / 10_000.0;
        assert_eq!(lm.id_of(z), faces.lobe_id(z), "z {z}");
        assert_eq!(lm.id_of(z + 1.0), faces.lobe_id(z), "z {z} + 1");
    }

    let (w, h) = (128, 128);
    let frame = d.grid(w, h).unwrap();
    let interior = d.interior(&frame);
    let ids = faces.pixel_ids(&d, &frame, &interior);
    let id_at = |p: [f64; 2]| {
        let i = ((p[0] - frame.x0) / frame.hx) as usize;
        let j = ((p[1] - frame.y0) / frame.hy) as usize;
        ids[j * w as usize + i]
    };
    assert_eq!(id_at([MIDDLE[0], MIDDLE[1] + 0.03]), ALL_BITS & !4, "above the slit");
    assert_eq!(id_at([MIDDLE[0], MIDDLE[1] - 0.03]), ALL_BITS & !2, "below the slit");
    assert_eq!(id_at([MIDDLE[0], MIDDLE[1] + 0.2]), ALL_BITS, "beyond the band");
    assert_eq!(id_at([0.62, 0.21]), ALL_BITS, "by the tip");
    assert!(ids.iter().zip(&interior).all(|(&id, &inside)| (id == 0) != inside));
}

/// One wide lobe centred on the slit's middle, with z on its upper face.
fn straddling_kernel(face_band: Option<f64>) -> Mixture {
    let d = open_curve();
    let z = d.closest_point([MIDDLE[0], MIDDLE[1] + 0.01]).z;
    let mut k = Mixture::new(3, 1).unwrap();
    k.set_out_dim(Some(2)).unwrap();
    k.push(&[1.0], &[MIDDLE[0], MIDDLE[1], z], &[0.04, 0.0, 0.0, 0.0, 0.04, 0.0, 0.0, 0.0, 1e-4]).unwrap();
    if let Some(b) = face_band {
        k.meta.insert(FACE_BAND_KEY.into(), json!(b));
    }
    k
}

#[test]
fn a_solve_cuts_a_face_lobe_at_the_slit_only_with_the_kernel_band() {
    let d = open_curve();
    let settings = SolveSettings { normalise: false, ..SolveSettings::exact(Backend::Cpu) };
    let mut g = Mixture::new(1, 1).unwrap();
    let z = d.closest_point([MIDDLE[0], MIDDLE[1] + 0.01]).z;
    g.push(&[1.0], &[z], &[1e-4]).unwrap();
    let (w, h) = (128u32, 128u32);
    let frame = d.grid(w, h).unwrap();
    let value_at = |img: &gilo_image::Image, p: [f64; 2]| {
        let i = ((p[0] - frame.x0) / frame.hx) as usize;
        let j = ((p[1] - frame.y0) / frame.hy) as usize;
        img.data[j * w as usize + i]
    };
    let cut = Solver::new(&straddling_kernel(Some(BAND)), &d, (w, h), &settings).unwrap().solve(&g).unwrap();
    let plain = Solver::new(&straddling_kernel(None), &d, (w, h), &settings).unwrap().solve(&g).unwrap();
    let (above, below, far_below) =
        ([MIDDLE[0], MIDDLE[1] + 0.02], [MIDDLE[0], MIDDLE[1] - 0.02], [MIDDLE[0], MIDDLE[1] - 0.1]);
    assert!(value_at(&cut.image, above) > 0.1);
    assert_eq!(value_at(&cut.image, below), 0.0, "the far face's band");
    assert!(value_at(&cut.image, far_below) > 0.01, "beyond the band the lobe adds again");
    assert_eq!(value_at(&cut.image, above), value_at(&plain.image, above));
    assert!(value_at(&plain.image, below) > 0.1, "without the band the lobe spills across");
    // A kernel without slits, or without the key, is one plain group.
    let plain_kernel = straddling_kernel(None);
    let groups = split_by_face(&plain_kernel, None, 2).unwrap();
    assert_eq!(groups.len(), 1);
    assert_eq!(groups[0].0, PLAIN_LOBE);
    for value in [json!("wide"), json!(-1.0), json!(0.0)] {
        let mut bad = straddling_kernel(None);
        bad.meta.insert(FACE_BAND_KEY.into(), value.clone());
        assert!(Solver::new(&bad, &d, (w, h), &settings).is_err(), "{value}");
        // The kernel's own metadata check refuses it too, so the CLI names the file.
        bad.meta.insert("domain".into(), json!(d.to_json()));
        let err = gilo_poisson::kernel::kernel_domain(&bad).unwrap_err().to_string();
        assert!(err.contains(FACE_BAND_KEY), "{value}: {err}");
    }
}

/// The fit renders through the cut on a domain with a slit, and the kernel it makes carries the
/// band (two reference pixels) for the solve; a domain without slits gets neither.
#[test]
fn a_kernel_fit_on_a_slit_renders_through_the_cut_and_records_its_band() {
    use gilo_fit::fit::{Budget, Fitter};
    use gilo_fit::slicer::Slicer;
    use gilo_poisson::kernel::{finish_kernel, fit_config, kernel_slicer};
    for (name, cut) in [("open-curve", true), ("occluder", false)] {
        let d = Domain::builtin(name).unwrap();
        let reference = gilo_poisson::reference::harmonic_measure(&d, 16, 16, 8, 20, 1).unwrap();
        let slicer = kernel_slicer(&d, &reference).unwrap();
        let slice = slicer.slice(3).unwrap();
        assert_eq!(slice.lobe_mask.is_some(), cut, "{name}");
        let fitter = Fitter::new(&slicer, fit_config(Budget::Lobes(20), 2, 1, reference.z_bins), Backend::Cpu).unwrap();
        let (kernel, _) = finish_kernel(&fitter, &d, &reference).unwrap();
        let band = kernel.meta.get(FACE_BAND_KEY).and_then(|v| v.as_f64());
        assert_eq!(band.is_some(), cut, "{name}");
        if let Some(b) = band {
            assert!((b - 2.0 * 2.0 / 16.0).abs() < 1e-12, "band {b}");
            let faces = FaceBands::of_kernel(&kernel, &d).unwrap().unwrap();
            let frame = d.grid(16, 16).unwrap();
            let ids = faces.pixel_ids(&d, &frame, &d.interior(&frame));
            assert_eq!(slice.lobe_mask.unwrap().pixels, ids, "the fit's pixels are the solve's");
        }
    }
}

/// A JSON domain with two slits gets four faces with four bits, each slit's pixels clearing only
/// its own opposite face.
#[test]
fn two_slits_get_their_own_faces() {
    let d = Domain::from_json_str(
        r#"{"curves": [{"points": [[-1,-1],[1,-1],[1,1],[-1,1]], "closed": true},
                       {"points": [[-0.6,-0.4],[0.6,-0.4]]}, {"points": [[-0.6,0.4],[0.6,0.4]]}]}"#,
    )
    .unwrap();
    let faces = FaceBands::new(&d, BAND).unwrap().unwrap();
    let ids: Vec<u32> = [[0.0, -0.39], [0.0, -0.41], [0.0, 0.41], [0.0, 0.39]]
        .iter()
        .map(|&p| faces.lobe_id(d.closest_point(p).z))
        .collect();
    assert_eq!(ids, vec![ANY_BIT | 2, ANY_BIT | 4, ANY_BIT | 8, ANY_BIT | 16]);
    let frame = d.grid(100, 100).unwrap();
    let interior = d.interior(&frame);
    let pixels = faces.pixel_ids(&d, &frame, &interior);
    let at = |x: f64, y: f64| pixels[((y + 1.0) / 0.02) as usize * 100 + ((x + 1.0) / 0.02) as usize];
    // Just above the lower slit (its left face, walked left to right) and just below the upper.
    assert_eq!(at(0.01, -0.37), ALL_BITS & !4);
    assert_eq!(at(0.01, -0.43), ALL_BITS & !2);
    assert_eq!(at(0.01, 0.43), ALL_BITS & !16);
    assert_eq!(at(0.01, 0.37), ALL_BITS & !8);
    assert_eq!(at(0.01, 0.0), ALL_BITS);
}
