//! A X = X B on synthetic runs: every method recovers a known mount, and sets that cannot
//! determine it are refused with errors that name the samples.

use crate::common;

use common::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use orl_calibration::{
    CalibrationError, ClosedForm, HandEyeOptions, Method, Pairing, PoseSample, Warning,
    solve_hand_eye,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The tolerance every method meets on 12 stations with 0.1° and 0.5 mm of noise (per axis)
/// on the board pose: about twice the largest error over the 100 runs of
/// `examples/accuracy.rs` (0.24° and 2.3 mm when this was written).
const ROTATION_TOLERANCE_DEG: f64 = 0.5;
const TRANSLATION_TOLERANCE_MM: f64 = 4.0;

fn all_methods() -> Vec<Method> {
    let mut methods = Method::ALL.to_vec();
    methods.extend(ClosedForm::ALL.map(|seed| Method::Refined { seed }));
    methods
}

#[test]
fn every_method_recovers_x_exactly_from_exact_data() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let samples = board_run(&mut rng, 12, EXACT);
    for method in all_methods() {
        let s = solve_hand_eye(&samples, method, &HandEyeOptions::default()).unwrap();
        let (rot, trans) = pose_error(&s.hand_t_camera, &true_hand_t_camera());
        println!("{method:>22}: {rot:.2e} deg, {trans:.2e} mm");
        assert!(rot < 1e-7 && trans < 1e-6, "{method}: {rot} deg {trans} mm");
        assert!(s.residuals.rotation_rms_deg < 1e-7 && s.residuals.translation_rms_mm < 1e-6);
        let (rot, trans) = pose_error(&s.base_t_target, &board_in_base());
        assert!(rot < 1e-7 && trans < 1e-6, "target {rot} deg {trans} mm");
        assert_eq!(s.quality.pairs_used, 66);
        assert!(s.quality.warnings.is_empty(), "{:?}", s.quality.warnings);
    }
}

#[test]
fn every_method_recovers_x_within_tolerance_from_noisy_data() {
    let mut worst = vec![(0.0_f64, 0.0_f64); all_methods().len()];
    for seed in 0..8 {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        let samples = board_run(&mut rng, 12, BOARD_NOISE);
        for (k, method) in all_methods().into_iter().enumerate() {
            let s = solve_hand_eye(&samples, method, &HandEyeOptions::default()).unwrap();
            let (rot, trans) = pose_error(&s.hand_t_camera, &true_hand_t_camera());
            println!(
                "set {seed} {method:>22}: rotation error {rot:.3} deg, translation error \
                 {trans:.3} mm; residual RMS {:.3} deg {:.3} mm",
                s.residuals.rotation_rms_deg, s.residuals.translation_rms_mm
            );
            worst[k] = (worst[k].0.max(rot), worst[k].1.max(trans));
            // The residuals are of the size of the noise, not zero and not wild.
            assert!(s.residuals.rotation_rms_deg > 0.01 && s.residuals.rotation_rms_deg < 1.0);
            assert!(s.residuals.translation_rms_mm > 0.1 && s.residuals.translation_rms_mm < 10.0);
        }
    }
    for (method, (rot, trans)) in all_methods().into_iter().zip(worst) {
        println!("worst {method:>22}: {rot:.3} deg, {trans:.3} mm");
        assert!(rot < ROTATION_TOLERANCE_DEG, "{method}: {rot} deg");
        assert!(trans < TRANSLATION_TOLERANCE_MM, "{method}: {trans} mm");
    }
}

#[test]
fn consecutive_pairing_recovers_x_too() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let samples = board_run(&mut rng, 15, BOARD_NOISE);
    let options = HandEyeOptions {
        pairing: Pairing::Consecutive,
        ..HandEyeOptions::default()
    };
    for method in Method::ALL {
        let s = solve_hand_eye(&samples, method, &options).unwrap();
        assert_eq!(s.quality.pairs_formed, 14);
        let (rot, trans) = pose_error(&s.hand_t_camera, &true_hand_t_camera());
        println!("consecutive {method:>12}: {rot:.3} deg, {trans:.3} mm");
        assert!(rot < 2.0 * ROTATION_TOLERANCE_DEG, "{method}: {rot} deg");
        assert!(
            trans < 2.0 * TRANSLATION_TOLERANCE_MM,
            "{method}: {trans} mm"
        );
    }
}

/// Stations that turn the camera only about the vertical through the board: every hand
/// motion rotates about the same axis.
fn one_axis_run(n: usize) -> Vec<PoseSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let target = Point3::from(board_in_base().translation.vector);
    let first = camera_looking_at(&target, 0.45, 0.5, 0.0, 0.2);
    (0..n)
        .map(|k| {
            let about_vertical = Isometry3::rotation_wrt_point(
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3 * k as f64),
                target,
            );
            board_sample(&mut rng, &(about_vertical * first), EXACT)
        })
        .collect()
}

#[test]
fn rotations_about_one_axis_are_refused() {
    let samples = one_axis_run(10);
    for method in Method::ALL {
        match solve_hand_eye(&samples, method, &HandEyeOptions::default()) {
            Err(CalibrationError::ParallelRotationAxes {
                pairs,
                spread_deg,
                axis,
                ..
            }) => {
                assert_eq!(pairs, 45);
                assert!(spread_deg < 1e-3, "{spread_deg}");
                // The common axis is the base's vertical, seen from the hand.
                let vertical = samples[0].base_t_hand.rotation.inverse() * Vector3::z();
                assert!(
                    Vector3::from(axis).cross(&vertical).norm() < 1e-6,
                    "{axis:?}"
                );
            }
            other => panic!("{method}: expected ParallelRotationAxes, got {other:?}"),
        }
    }
    let message = solve_hand_eye(&samples, Method::TsaiLenz, &HandEyeOptions::default())
        .unwrap_err()
        .to_string();
    assert!(message.contains("all 45 usable pairs"), "{message}");
}

#[test]
fn two_poses_are_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let samples = board_run(&mut rng, 2, EXACT);
    let err = solve_hand_eye(&samples, Method::ParkMartin, &HandEyeOptions::default()).unwrap_err();
    assert_eq!(err, CalibrationError::TooFewSamples { got: 2, need: 3 });
}

#[test]
fn stations_that_barely_rotate_are_refused_with_their_angles() {
    // Three stations within a degree of each other.
    let target = Point3::from(board_in_base().translation.vector);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let samples: Vec<PoseSample> = [0.0, 0.5, 1.0]
        .iter()
        .map(|deg: &f64| {
            let camera = camera_looking_at(&target, 0.4, 0.3, deg.to_radians(), 0.0);
            board_sample(&mut rng, &camera, EXACT)
        })
        .collect();
    match solve_hand_eye(&samples, Method::Daniilidis, &HandEyeOptions::default()) {
        Err(CalibrationError::TooFewUsablePairs {
            usable: 0,
            formed: 3,
            left_out: too_small,
            ..
        }) => {
            let pairs: Vec<(usize, usize)> =
                too_small.0.iter().map(|p| (p.first, p.second)).collect();
            assert_eq!(pairs, [(0, 1), (0, 2), (1, 2)]);
            assert!(
                too_small
                    .0
                    .iter()
                    .all(|p| p.angle_deg > 0.1 && p.angle_deg < 2.0)
            );
        }
        other => panic!("expected TooFewUsablePairs, got {other:?}"),
    }
}

#[test]
fn a_repeated_station_is_left_out_and_reported() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut samples = board_run(&mut rng, 10, EXACT);
    // Station 10 repeats station 4 turned by half a degree: the pair (4, 10) says nothing.
    let nudge = Isometry3::rotation(Vector3::new(0.0, 0.0, 0.5_f64.to_radians()));
    let camera = samples[4].base_t_hand * true_hand_t_camera() * nudge;
    samples.push(board_sample(&mut rng, &camera, EXACT));
    let s = solve_hand_eye(&samples, Method::ParkMartin, &HandEyeOptions::default()).unwrap();
    assert_eq!(s.quality.pairs_used, 54);
    match &s.quality.warnings[..] {
        [Warning::SmallRotationPairsDropped { pairs, .. }] => {
            assert_eq!(pairs.0.len(), 1);
            assert_eq!((pairs.0[0].first, pairs.0[0].second), (4, 10));
            assert!((pairs.0[0].angle_deg - 0.5).abs() < 1e-6);
        }
        other => panic!("expected one SmallRotationPairsDropped, got {other:?}"),
    }
    assert!(pose_error(&s.hand_t_camera, &true_hand_t_camera()).0 < 1e-7);
}

#[test]
fn a_half_turn_pair_is_left_out_and_reported() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut samples = board_run(&mut rng, 10, BOARD_NOISE);
    // Station 10 is station 3's camera rolled by half a turn about its optical axis.
    let roll = Isometry3::rotation(Vector3::new(0.0, 0.0, std::f64::consts::PI));
    let camera = samples[3].base_t_hand * true_hand_t_camera() * roll;
    samples.push(board_sample(&mut rng, &camera, BOARD_NOISE));
    for method in Method::ALL {
        let s = solve_hand_eye(&samples, method, &HandEyeOptions::default()).unwrap();
        let dropped = s.quality.warnings.iter().find_map(|w| match w {
            Warning::HalfTurnPairsDropped { pairs, .. } => Some(pairs.0.clone()),
            _ => None,
        });
        let dropped = dropped.expect("a HalfTurnPairsDropped warning");
        assert!(
            dropped.iter().any(|p| (p.first, p.second) == (3, 10)),
            "{dropped:?}"
        );
        assert!(dropped.iter().all(|p| p.angle_deg > 170.0));
        let (rot, trans) = pose_error(&s.hand_t_camera, &true_hand_t_camera());
        assert!(rot < ROTATION_TOLERANCE_DEG, "{method}: {rot} deg");
        assert!(trans < TRANSLATION_TOLERANCE_MM, "{method}: {trans} mm");
    }
}

#[test]
fn a_misdetected_board_is_named_as_the_suspect() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut samples = board_run(&mut rng, 10, BOARD_NOISE);
    // Station 6's board pose is 5° off: every pair with station 6 rotates hand and camera by
    // different angles.
    let bad = &mut samples[6].camera_t_target;
    bad.rotation = UnitQuaternion::from_euler_angles(5_f64.to_radians(), 0.0, 0.0) * bad.rotation;
    let s = solve_hand_eye(&samples, Method::TsaiLenz, &HandEyeOptions::default()).unwrap();
    let warning = s
        .quality
        .warnings
        .iter()
        .find_map(|w| match w {
            Warning::AngleMismatch {
                suspects, pairs, ..
            } => Some((suspects.clone(), pairs.0.clone())),
            _ => None,
        })
        .expect("an AngleMismatch warning");
    assert_eq!(warning.0, [6]);
    assert!(
        warning.1.iter().all(|m| m.first == 6 || m.second == 6),
        "{:?}",
        warning.1
    );
    // And its pairs carry the largest residuals.
    let worst = s
        .residuals
        .pairs
        .iter()
        .max_by(|a, b| a.rotation_deg.total_cmp(&b.rotation_deg))
        .unwrap();
    assert!(worst.first == 6 || worst.second == 6);
}

#[test]
fn a_non_finite_sample_is_named() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut samples = board_run(&mut rng, 6, EXACT);
    samples[3].camera_t_target.translation = Translation3::new(0.1, f64::NAN, 0.4);
    match solve_hand_eye(&samples, Method::ParkMartin, &HandEyeOptions::default()) {
        Err(CalibrationError::NonFiniteSample {
            index: 3,
            field: "camera_t_target",
            ..
        }) => {}
        other => panic!("expected NonFiniteSample at 3, got {other:?}"),
    }
}

#[test]
fn methods_are_picked_by_name_and_options_read_from_toml() {
    for method in all_methods() {
        assert_eq!(method.to_string().parse::<Method>().unwrap(), method);
    }
    assert_eq!(
        "refined".parse::<Method>().unwrap(),
        Method::Refined {
            seed: Method::DEFAULT_SEED
        }
    );
    assert_eq!(
        "refined:tsai-lenz".parse::<Method>().unwrap(),
        Method::Refined {
            seed: ClosedForm::TsaiLenz
        }
    );
    let err = "tsai".parse::<Method>().unwrap_err();
    assert!(
        matches!(&err, CalibrationError::UnknownMethod(name, _) if name == "tsai"),
        "{err}"
    );

    #[derive(serde::Deserialize)]
    struct Config {
        method: Method,
        options: HandEyeOptions,
    }
    let config: Config = toml::from_str(
        r#"
        method = "refined:daniilidis"
        [options]
        pairing = "consecutive"
        [options.limits]
        min_pair_rotation_deg = 5.0
        [options.refine]
        translation_sigma_mm = 0.5
        "#,
    )
    .unwrap();
    assert_eq!(
        config.method,
        Method::Refined {
            seed: ClosedForm::Daniilidis
        }
    );
    assert_eq!(config.options.pairing, Pairing::Consecutive);
    assert_eq!(config.options.limits.min_pair_rotation_deg, 5.0);
    assert_eq!(
        config.options.limits.min_samples, 3,
        "unset fields keep their defaults"
    );
    assert_eq!(config.options.refine.translation_sigma_mm, 0.5);
    assert!(toml::from_str::<Config>("method = \"least-squares\"\n[options]\n").is_err());
}

#[test]
fn invalid_options_are_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let samples = board_run(&mut rng, 6, EXACT);
    let mut options = HandEyeOptions::default();
    options.refine.rotation_sigma_deg = 0.0;
    match solve_hand_eye(
        &samples,
        Method::Refined {
            seed: ClosedForm::TsaiLenz,
        },
        &options,
    ) {
        Err(CalibrationError::InvalidOption {
            field: "rotation_sigma_deg",
            ..
        }) => {}
        other => panic!("expected InvalidOption, got {other:?}"),
    }
}

#[test]
fn thresholds_turn_a_narrow_spread_into_warnings_or_a_refusal() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let samples = board_run(&mut rng, 8, BOARD_NOISE);
    let plain = solve_hand_eye(&samples, Method::ParkMartin, &HandEyeOptions::default()).unwrap();
    let (spread, largest) = (
        plain.quality.axis_spread_deg,
        plain.quality.largest_rotation_deg,
    );
    assert!(spread > 20.0 && largest > 15.0 && plain.quality.warnings.is_empty());

    // Stricter advice than this set meets: two warnings carrying its figures.
    let mut options = HandEyeOptions::default();
    options.limits.warn_axis_spread_deg = spread + 1.0;
    options.limits.warn_largest_rotation_deg = largest + 1.0;
    let warned = solve_hand_eye(&samples, Method::ParkMartin, &options).unwrap();
    assert_eq!(warned.hand_t_camera, plain.hand_t_camera);
    assert_eq!(
        warned.quality.warnings,
        [
            Warning::NarrowAxisSpread {
                spread_deg: spread,
                below_deg: spread + 1.0
            },
            Warning::SmallRotations {
                largest_deg: largest,
                below_deg: largest + 1.0
            },
        ]
    );

    // A stricter floor than this set meets: refused with its spread.
    options.limits.min_axis_spread_deg = spread + 1.0;
    match solve_hand_eye(&samples, Method::ParkMartin, &options) {
        Err(CalibrationError::ParallelRotationAxes {
            spread_deg, pairs, ..
        }) => {
            assert_eq!((spread_deg, pairs), (spread, 28));
        }
        other => panic!("expected ParallelRotationAxes, got {other:?}"),
    }
}

#[test]
fn two_motions_suffice_for_every_method() {
    // Three stations paired consecutively: two motions, the fewest that determine X (Park-
    // Martin's correlation matrix then has rank 2, which its SVD form handles).
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let samples = board_run(&mut rng, 3, EXACT);
    let options = HandEyeOptions {
        pairing: Pairing::Consecutive,
        ..HandEyeOptions::default()
    };
    for method in all_methods() {
        let s = solve_hand_eye(&samples, method, &options).unwrap();
        assert_eq!(s.quality.pairs_used, 2);
        let (rot, trans) = pose_error(&s.hand_t_camera, &true_hand_t_camera());
        assert!(rot < 1e-6 && trans < 1e-5, "{method}: {rot} deg {trans} mm");
    }
}
