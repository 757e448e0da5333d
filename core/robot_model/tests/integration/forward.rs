//! Forward kinematics against poses computed by hand, the Jacobian against finite
//! differences, and our URDF against the DH model.

use nalgebra::{Isometry3, Vector3};
use orl_robot_model::{DOF, HOME, JointVector, LinkId, PANDA_URDF, Panda, panda_urdf};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn assert_vec(actual: &Vector3<f64>, expected: [f64; 3], tolerance: f64, what: &str) {
    let e = Vector3::from(expected);
    assert!(
        (actual - e).norm() < tolerance,
        "{what}: {actual:?} != {e:?}"
    );
}

fn random_q(panda: &Panda, rng: &mut ChaCha8Rng) -> JointVector {
    let j = &panda.limits().joints;
    std::array::from_fn(|i| rng.random_range(j.position_min[i]..=j.position_max[i]))
}

/// At q = 0 the arm stands straight up: O2 at z = 0.333, O3 = (0, 0, 0.649), the elbow O4 =
/// (0.0825, 0, 0.649), the wrist O5 = O6 = (0, 0, 0.649 + 0.384 = 1.033), O7 = (0.088, 0,
/// 1.033) with R7 = Rx(pi), so the flange points down: flange at z = 1.033 - 0.107 = 0.926,
/// TCP at z = 0.926 - 0.1034 = 0.8226. The hand is Rx(pi) Rz(-pi/4): x = (1, 1, 0)/sqrt 2,
/// y = (1, -1, 0)/sqrt 2, z = (0, 0, -1).
#[test]
fn all_zero_configuration_matches_hand_computation() {
    let panda = Panda::new();
    let poses = panda.link_poses(&[0.0; DOF]);
    let origin = |id: LinkId| poses.get(id).unwrap().translation.vector;
    assert_vec(&origin(LinkId::Link0), [0.0, 0.0, 0.0], 1e-12, "link0");
    assert_vec(&origin(LinkId::Link2), [0.0, 0.0, 0.333], 1e-12, "link2");
    assert_vec(&origin(LinkId::Link3), [0.0, 0.0, 0.649], 1e-12, "link3");
    assert_vec(&origin(LinkId::Link4), [0.0825, 0.0, 0.649], 1e-12, "link4");
    assert_vec(&origin(LinkId::Link5), [0.0, 0.0, 1.033], 1e-12, "link5");
    assert_vec(&origin(LinkId::Link7), [0.088, 0.0, 1.033], 1e-12, "link7");
    assert_vec(&origin(LinkId::Hand), [0.088, 0.0, 0.926], 1e-12, "hand");
    let tcp = panda.tcp_pose(&[0.0; DOF]);
    assert_eq!(tcp, poses.tcp);
    assert_vec(&tcp.translation.vector, [0.088, 0.0, 0.8226], 1e-12, "tcp");
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let r = tcp.rotation;
    assert_vec(&(r * Vector3::x()), [h, h, 0.0], 1e-12, "tcp x");
    assert_vec(&(r * Vector3::y()), [h, -h, 0.0], 1e-12, "tcp y");
    assert_vec(&(r * Vector3::z()), [0.0, 0.0, -1.0], 1e-12, "tcp z");
}

/// Home [0, 0, 0, -1.5, 0, 1.5, 0]: O4 = (0.0825, 0, 0.649); the forearm vector in frame 4 is
/// Rz(-1.5) (-0.0825, 0.384) = (-0.0825 c + 0.384 s, 0.0825 s + 0.384 c) with c = cos 1.5,
/// s = sin 1.5, i.e. (0.377202, 0.109456), laid in the base xz plane by Rx(pi/2): wrist at
/// (0.459702, 0, 0.758456). R6 turns link 7's offset 0.088 into +x and R7 = Rx(pi), so
/// O7 = (0.547702, 0, 0.758456) and the TCP lies 0.107 + 0.1034 below it at z = 0.548056,
/// pointing straight down with the same hand axes as at q = 0.
#[test]
fn home_configuration_matches_hand_computation() {
    let panda = Panda::new();
    let (c, s) = (1.5f64.cos(), 1.5f64.sin());
    let wrist = [
        0.0825 - 0.0825 * c + 0.384 * s,
        0.0,
        0.649 + 0.0825 * s + 0.384 * c,
    ];
    let poses = panda.link_poses(&HOME);
    assert_vec(&poses.links[5].translation.vector, wrist, 1e-12, "wrist");
    assert_vec(
        &poses.links[5].translation.vector,
        [0.459702, 0.0, 0.758456],
        1e-6,
        "wrist digits",
    );
    let tcp = panda.tcp_pose(&HOME);
    assert_vec(
        &tcp.translation.vector,
        [wrist[0] + 0.088, 0.0, wrist[2] - 0.2104],
        1e-12,
        "tcp",
    );
    assert_vec(
        &tcp.translation.vector,
        [0.547702, 0.0, 0.548056],
        1e-6,
        "tcp digits",
    );
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert_vec(&(tcp.rotation * Vector3::x()), [h, h, 0.0], 1e-12, "tcp x");
    assert_vec(
        &(tcp.rotation * Vector3::z()),
        [0.0, 0.0, -1.0],
        1e-12,
        "tcp z",
    );
}

#[test]
fn joint_one_turns_the_whole_arm_about_the_base_z_axis() {
    let panda = Panda::new();
    let mut q = HOME;
    let at_home = panda.tcp_pose(&q);
    q[0] = 0.7;
    let turned = panda.tcp_pose(&q);
    let expected = Isometry3::rotation(Vector3::z() * 0.7) * at_home;
    assert!((turned.translation.vector - expected.translation.vector).norm() < 1e-12);
    assert!(turned.rotation.angle_to(&expected.rotation) < 1e-12);
}

#[test]
fn fingers_sit_on_the_hand_and_open_along_its_y_axis() {
    let panda = Panda::new();
    let poses = panda.link_poses(&HOME);
    let hand = poses.hand();
    for finger in [0.0, 0.02, 0.04] {
        let [left, right] = panda.finger_poses(hand, finger);
        let l = hand.inverse() * left;
        let r = hand.inverse() * right;
        assert_vec(
            &l.translation.vector,
            [0.0, finger, 0.0584],
            1e-12,
            "left finger",
        );
        assert_vec(
            &r.translation.vector,
            [0.0, -finger, 0.0584],
            1e-12,
            "right finger",
        );
        // Each finger's +y points away from the centre.
        assert_vec(
            &(l.rotation * Vector3::y()),
            [0.0, 1.0, 0.0],
            1e-12,
            "left y",
        );
        assert_vec(
            &(r.rotation * Vector3::y()),
            [0.0, -1.0, 0.0],
            1e-12,
            "right y",
        );
    }
    assert!(poses.get(LinkId::LeftFinger).is_none());
}

#[test]
fn jacobian_matches_finite_differences() {
    let panda = Panda::new();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let h = 1e-6;
    for _ in 0..300 {
        let q = random_q(&panda, &mut rng);
        let jacobian = panda.jacobian(&q);
        for i in 0..DOF {
            let mut plus = q;
            let mut minus = q;
            plus[i] += h;
            minus[i] -= h;
            let (a, b) = (panda.tcp_pose(&plus), panda.tcp_pose(&minus));
            let linear = (a.translation.vector - b.translation.vector) / (2.0 * h);
            // Angular velocity from the rotation between the two neighbours, in the base frame.
            let angular = (a.rotation * b.rotation.inverse()).scaled_axis() / (2.0 * h);
            let column = jacobian.column(i);
            let lin_err = (column.fixed_rows::<3>(0) - linear).norm();
            let ang_err = (column.fixed_rows::<3>(3) - angular).norm();
            assert!(
                lin_err < 1e-7 && ang_err < 1e-7,
                "joint {i} at {q:?}: {lin_err} {ang_err}"
            );
        }
        // The angular rows are unit joint axes.
        for i in 0..DOF {
            assert!((jacobian.fixed_view::<3, 1>(3, i).norm() - 1.0).abs() < 1e-12);
        }
    }
}

#[test]
fn shipped_urdf_is_the_generated_one() {
    assert_eq!(
        PANDA_URDF,
        panda_urdf(),
        "urdf/panda.urdf is stale: run the write_panda_urdf example"
    );
}

#[test]
fn shipped_urdf_loads_into_the_dh_model() {
    let dh = Panda::new();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf/panda.urdf");
    let urdf = Panda::from_urdf_file(&path).expect("our URDF loads");
    assert!(urdf.is_panda_shaped());
    assert_eq!(urdf.limits(), dh.limits());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..1000 {
        let q = random_q(&dh, &mut rng);
        let (a, b) = (dh.link_poses(&q), urdf.link_poses(&q));
        for (pa, pb) in a
            .links
            .iter()
            .chain([&a.tcp])
            .zip(b.links.iter().chain([&b.tcp]))
        {
            assert!((pa.translation.vector - pb.translation.vector).norm() < 1e-12);
            assert!(pa.rotation.angle_to(&pb.rotation) < 1e-12);
        }
        for (fa, fb) in dh
            .finger_poses(a.hand(), 0.03)
            .iter()
            .zip(&urdf.finger_poses(b.hand(), 0.03))
        {
            assert!((fa.translation.vector - fb.translation.vector).norm() < 1e-12);
            assert!(fa.rotation.angle_to(&fb.rotation) < 1e-12);
        }
    }
}

#[test]
fn shipped_urdf_collision_spheres_are_the_sphere_model() {
    let robot = urdf_rs::read_from_string(PANDA_URDF).unwrap();
    let model = Panda::new();
    let total: usize = robot.links.iter().map(|l| l.collision.len()).sum();
    assert_eq!(total, model.sphere_model().spheres.len());
    for sphere in &model.sphere_model().spheres {
        let link = robot
            .links
            .iter()
            .find(|l| l.name == sphere.link.urdf_name())
            .unwrap();
        let found = link.collision.iter().any(|c| {
            matches!(c.geometry, urdf_rs::Geometry::Sphere { radius } if radius == sphere.radius)
                && c.origin.xyz.0 == [sphere.center.x, sphere.center.y, sphere.center.z]
        });
        assert!(found, "{sphere:?} missing from the URDF");
    }
}
