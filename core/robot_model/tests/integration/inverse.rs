//! Inverse kinematics: round trips over random reachable poses, seeds, several solutions,
//! unreachable targets and bad options.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use orl_robot_model::{DISTINCT_SOLUTION_GAP, IkError, IkOptions, JointVector, Panda};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_q(panda: &Panda, rng: &mut ChaCha8Rng) -> JointVector {
    let j = &panda.limits().joints;
    std::array::from_fn(|i| rng.random_range(j.position_min[i]..=j.position_max[i]))
}

fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn round_trip_over_ten_thousand_random_reachable_poses() {
    let panda = Panda::new();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let opts = IkOptions::default();
    let trials = 10_000;
    let mut solved = 0;
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..trials {
        let q = random_q(&panda, &mut rng);
        let target = panda.tcp_pose(&q);
        let Ok(solutions) = panda.inverse_kinematics(&target, &opts) else {
            continue;
        };
        assert_eq!(solutions.len(), 1);
        let s = &solutions[0];
        assert!(
            panda.limits().joints.contains(s),
            "solution {s:?} outside the limits"
        );
        let (ep, eo) = errors(&panda.tcp_pose(s), &target);
        worst = (worst.0.max(ep), worst.1.max(eo));
        solved += 1;
    }
    let rate = solved as f64 / trials as f64;
    println!(
        "solved {solved}/{trials}, worst error {:.2e} m {:.2e} rad",
        worst.0, worst.1
    );
    assert!(rate >= 0.999, "solved only {rate}");
    assert!(worst.0 < 1e-4 && worst.1 < 1e-3, "worst error {worst:?}");
    // The default tolerances are much tighter than the bar above.
    assert!(worst.0 <= 1e-5 && worst.1 <= 1e-4, "worst error {worst:?}");
}

#[test]
fn seeded_ik_returns_the_seed_configuration() {
    let panda = Panda::new();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..500 {
        let q = random_q(&panda, &mut rng);
        let target = panda.tcp_pose(&q);
        let opts = IkOptions {
            seed: Some(q),
            ..IkOptions::default()
        };
        let solutions = panda.inverse_kinematics(&target, &opts).expect("reachable");
        let gap = solutions[0]
            .iter()
            .zip(&q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(gap < 1e-6, "seed {q:?} gave {:?}", solutions[0]);
    }
}

#[test]
fn several_solutions_are_distinct_valid_and_sorted_by_seed_distance() {
    let panda = Panda::new();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut with_several = 0;
    for _ in 0..200 {
        let q = random_q(&panda, &mut rng);
        let target = panda.tcp_pose(&q);
        let seed = random_q(&panda, &mut rng);
        let opts = IkOptions {
            seed: Some(seed),
            max_solutions: 8,
            ..IkOptions::default()
        };
        let solutions = panda.inverse_kinematics(&target, &opts).expect("reachable");
        assert!(solutions.len() <= 8);
        with_several += usize::from(solutions.len() > 1);
        let distance = |s: &JointVector| {
            s.iter()
                .zip(&seed)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
        };
        for (i, s) in solutions.iter().enumerate() {
            assert!(panda.limits().joints.contains(s));
            let (ep, eo) = errors(&panda.tcp_pose(s), &target);
            assert!(ep <= 1e-5 && eo <= 1e-4);
            for t in &solutions[i + 1..] {
                let gap = s
                    .iter()
                    .zip(t)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    gap > DISTINCT_SOLUTION_GAP,
                    "{s:?} and {t:?} are the same solution"
                );
                assert!(
                    distance(s) <= distance(t),
                    "not sorted by distance to the seed"
                );
            }
        }
    }
    assert!(
        with_several > 150,
        "only {with_several} of 200 targets gave several solutions"
    );
}

#[test]
fn targets_beyond_reach_are_unreachable() {
    let panda = Panda::new();
    for direction in [Vector3::x(), Vector3::y(), -Vector3::x(), Vector3::z()] {
        let target = Isometry3::from_parts(
            Translation3::from(direction * 2.0),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        match panda.inverse_kinematics(&target, &IkOptions::default()) {
            Err(IkError::Unreachable { position_error, .. }) => assert!(position_error > 0.5),
            other => panic!("2 m away gave {other:?}"),
        }
    }
}

#[test]
fn reachable_position_with_impossible_orientation_is_unreachable() {
    // Right at the base, pointing up into link 0: within the arm's sphere of reach but no
    // configuration within the limits gets there.
    let panda = Panda::new();
    let target = Isometry3::translation(0.0, 0.0, 0.05);
    assert!(matches!(
        panda.inverse_kinematics(&target, &IkOptions::default()),
        Err(IkError::Unreachable { .. })
    ));
}

#[test]
fn bad_options_and_targets_are_reported() {
    let panda = Panda::new();
    let target = panda.tcp_pose(&orl_robot_model::HOME);
    let zero = IkOptions {
        max_solutions: 0,
        ..IkOptions::default()
    };
    assert!(matches!(
        panda.inverse_kinematics(&target, &zero),
        Err(IkError::InvalidOption {
            field: "max_solutions",
            ..
        })
    ));
    let negative = IkOptions {
        position_tolerance: -1.0,
        ..IkOptions::default()
    };
    let err = panda.inverse_kinematics(&target, &negative).unwrap_err();
    assert!(err.to_string().contains("position_tolerance"), "{err}");
    let nan = Isometry3::translation(f64::NAN, 0.0, 0.5);
    assert!(matches!(
        panda.inverse_kinematics(&nan, &IkOptions::default()),
        Err(IkError::NonFiniteTarget(_))
    ));
}
