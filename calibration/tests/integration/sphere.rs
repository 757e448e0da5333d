//! The sphere-target variant on synthetic runs: X and the sphere's centre are recovered from
//! noisy centres, from the linear estimate or from a nominal X well off the truth, and sets
//! that cannot determine them are refused.

use crate::common;

use common::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use orl_calibration::sphere::linear_estimate;
use orl_calibration::{CalibrationError, SphereOptions, SphereSample, SphereSeed, solve_sphere};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Met by 15 viewpoints with 1 mm of noise (per axis) on each centre: about 1.5 times the
/// largest error over the 100 runs of `examples/accuracy.rs` (0.88°, 5.8 mm, sphere 2.7 mm
/// when this was written). The camera's rotation is seen only through the centres' spread
/// (±8 cm) in the image, so it is the weak part, and 0.4° of it is 3 mm at the sphere.
const ROTATION_TOLERANCE_DEG: f64 = 1.5;
const TRANSLATION_TOLERANCE_MM: f64 = 8.0;
const SPHERE_TOLERANCE_MM: f64 = 4.0;

#[test]
fn exact_centres_give_x_and_the_sphere_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let samples = sphere_run(&mut rng, 8, EXACT);
    let (x, p) = linear_estimate(&samples).unwrap();
    let (rot, trans) = pose_error(&x, &true_hand_t_camera());
    assert!(rot < 1e-7 && trans < 1e-6, "linear: {rot} deg {trans} mm");
    assert!((p - sphere_in_base()).norm() < 1e-9);
    let s = solve_sphere(&samples, SphereSeed::Linear, &SphereOptions::default()).unwrap();
    let (rot, trans) = pose_error(&s.hand_t_camera, &true_hand_t_camera());
    assert!(rot < 1e-7 && trans < 1e-6, "refined: {rot} deg {trans} mm");
    assert!(s.residuals.rms_mm < 1e-6);
    assert!(s.quality.warnings.is_empty(), "{:?}", s.quality.warnings);
}

#[test]
fn noisy_centres_give_x_and_the_sphere_within_tolerance() {
    let (mut worst_rot, mut worst_trans, mut worst_sphere) = (0.0_f64, 0.0_f64, 0.0_f64);
    for seed in 0..8 {
        let mut rng = ChaCha8Rng::seed_from_u64(200 + seed);
        let samples = sphere_run(&mut rng, 15, SPHERE_NOISE);
        let (x_lin, _) = linear_estimate(&samples).unwrap();
        let s = solve_sphere(&samples, SphereSeed::Linear, &SphereOptions::default()).unwrap();
        let (rot_lin, trans_lin) = pose_error(&x_lin, &true_hand_t_camera());
        let (rot, trans) = pose_error(&s.hand_t_camera, &true_hand_t_camera());
        let sphere = (s.sphere_in_base - sphere_in_base()).norm() * 1e3;
        println!(
            "set {seed}: linear {rot_lin:.3} deg {trans_lin:.3} mm; refined {rot:.3} deg \
             {trans:.3} mm, sphere {sphere:.3} mm, residual RMS {:.3} mm",
            s.residuals.rms_mm
        );
        // 1 mm per axis is 1.7 mm in 3D; the fit absorbs 9 of the 45 degrees of freedom.
        assert!(
            s.residuals.rms_mm > 0.8 && s.residuals.rms_mm < 2.5,
            "{}",
            s.residuals.rms_mm
        );
        worst_rot = worst_rot.max(rot);
        worst_trans = worst_trans.max(trans);
        worst_sphere = worst_sphere.max(sphere);
    }
    println!("worst: {worst_rot:.3} deg, {worst_trans:.3} mm, sphere {worst_sphere:.3} mm");
    assert!(worst_rot < ROTATION_TOLERANCE_DEG, "{worst_rot} deg");
    assert!(worst_trans < TRANSLATION_TOLERANCE_MM, "{worst_trans} mm");
    assert!(worst_sphere < SPHERE_TOLERANCE_MM, "{worst_sphere} mm");
}

#[test]
fn a_nominal_x_far_off_converges_to_the_same_answer() {
    let mut rng = ChaCha8Rng::seed_from_u64(300);
    let samples = sphere_run(&mut rng, 15, SPHERE_NOISE);
    let from_linear =
        solve_sphere(&samples, SphereSeed::Linear, &SphereOptions::default()).unwrap();
    let truth = true_hand_t_camera();
    // 0.1 m off in translation, and turned by 10° for good measure.
    let offsets = [
        (Vector3::new(0.1, 0.0, 0.0), 0.0),
        (Vector3::new(0.0, -0.06, 0.08), 0.0),
        (Vector3::new(-0.0577, 0.0577, 0.0577), 10.0),
    ];
    for (offset, turn_deg) in offsets {
        let turn = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), f64::to_radians(turn_deg));
        let nominal = Isometry3::from_parts(
            Translation3::from(truth.translation.vector + offset),
            turn * truth.rotation,
        );
        let (rot0, trans0) = pose_error(&nominal, &truth);
        let s = solve_sphere(
            &samples,
            SphereSeed::Nominal(nominal),
            &SphereOptions::default(),
        )
        .unwrap();
        let (rot, trans) = pose_error(&s.hand_t_camera, &truth);
        println!("nominal off by {rot0:.1} deg {trans0:.1} mm: refined {rot:.3} deg {trans:.3} mm");
        assert!(rot < ROTATION_TOLERANCE_DEG && trans < TRANSLATION_TOLERANCE_MM);
        // The same minimum as from the linear estimate.
        let (d_rot, d_trans) = pose_error(&s.hand_t_camera, &from_linear.hand_t_camera);
        assert!(
            d_rot < 1e-4 && d_trans < 1e-3,
            "{d_rot} deg {d_trans} mm from the linear seed"
        );
        assert!((s.sphere_in_base - from_linear.sphere_in_base).norm() < 1e-6);
    }
}

/// Viewpoints that all turn about the vertical through the sphere.
fn one_axis_run() -> Vec<SphereSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let aim = sphere_in_base() + Vector3::new(0.05, 0.03, 0.0);
    let first = camera_looking_at(&aim, 0.4, 0.5, 0.0, 0.3);
    (0..10)
        .map(|k| {
            let about_vertical = Isometry3::rotation_wrt_point(
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3 * k as f64),
                sphere_in_base(),
            );
            sphere_sample(&mut rng, &(about_vertical * first), SPHERE_NOISE)
        })
        .collect()
}

#[test]
fn rotations_about_one_axis_are_refused() {
    match solve_sphere(
        &one_axis_run(),
        SphereSeed::Linear,
        &SphereOptions::default(),
    ) {
        Err(CalibrationError::ParallelRotationAxes {
            pairs: 45,
            spread_deg,
            ..
        }) => {
            assert!(spread_deg < 1e-3, "{spread_deg}")
        }
        other => panic!("expected ParallelRotationAxes, got {other:?}"),
    }
}

#[test]
fn a_sphere_always_on_the_optical_axis_is_refused() {
    // Aimed at the centre every time: the centres lie on the camera's z axis.
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let samples: Vec<SphereSample> = (0..10)
        .map(|k| {
            let k = k as f64;
            let camera = camera_looking_at(
                &sphere_in_base(),
                0.35 + 0.02 * k,
                0.1 + 0.05 * k,
                k,
                0.3 * k,
            );
            sphere_sample(&mut rng, &camera, EXACT)
        })
        .collect();
    match solve_sphere(&samples, SphereSeed::Linear, &SphereOptions::default()) {
        Err(CalibrationError::CentresNotSpread { spread_mm, .. }) => assert!(spread_mm < 1e-6),
        other => panic!("expected CentresNotSpread, got {other:?}"),
    }
}

#[test]
fn too_few_samples_are_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let samples = sphere_run(&mut rng, 4, EXACT);
    let err = solve_sphere(&samples, SphereSeed::Linear, &SphereOptions::default()).unwrap_err();
    assert_eq!(err, CalibrationError::TooFewSamples { got: 4, need: 5 });
    // A nominal seed needs no linear estimate: four viewpoints (12 equations, 9 unknowns) do.
    let s = solve_sphere(
        &samples,
        SphereSeed::Nominal(true_hand_t_camera()),
        &SphereOptions::default(),
    )
    .unwrap();
    assert!(pose_error(&s.hand_t_camera, &true_hand_t_camera()).1 < 1e-6);
    let point = Point3::origin();
    let bad = [SphereSample {
        base_t_hand: Isometry3::identity(),
        centre_in_camera: point,
    }; 3];
    assert_eq!(
        solve_sphere(
            &bad,
            SphereSeed::Nominal(true_hand_t_camera()),
            &SphereOptions::default()
        )
        .unwrap_err(),
        CalibrationError::TooFewSamples { got: 3, need: 4 }
    );
}

#[test]
fn a_narrow_centre_spread_is_reported() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let samples = sphere_run(&mut rng, 10, SPHERE_NOISE);
    let plain = solve_sphere(&samples, SphereSeed::Linear, &SphereOptions::default()).unwrap();
    let spread = plain.centre_spread_mm;
    assert!(
        spread > 20.0 && plain.quality.warnings.is_empty(),
        "{spread}"
    );
    let options = SphereOptions {
        warn_centre_spread_mm: spread + 1.0,
        ..SphereOptions::default()
    };
    let warned = solve_sphere(&samples, SphereSeed::Linear, &options).unwrap();
    assert_eq!(
        warned.quality.warnings,
        [orl_calibration::Warning::NarrowCentreSpread {
            spread_mm: spread,
            below_mm: spread + 1.0
        }]
    );
    let options = SphereOptions {
        min_centre_spread_mm: spread + 1.0,
        ..SphereOptions::default()
    };
    assert_eq!(
        solve_sphere(&samples, SphereSeed::Linear, &options).unwrap_err(),
        CalibrationError::CentresNotSpread {
            spread_mm: spread,
            limit_mm: spread + 1.0
        }
    );
}
