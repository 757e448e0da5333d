//! Loading URDF descriptions: a lab's franka_description-style file, fallbacks, a
//! non-Panda arm, and every kind of error.

use orl_robot_model::{IkOptions, JointVector, ModelError, Panda};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write;

/// (xyz, rpy) of joints 1..7 as franka_description writes them (rounded pi/2 included).
const FRANKA_JOINTS: [(&str, &str); 7] = [
    ("0 0 0.333", "0 0 0"),
    ("0 0 0", "-1.570796326794897 0 0"),
    ("0 -0.316 0", "1.570796326794897 0 0"),
    ("0.0825 0 0", "1.570796326794897 0 0"),
    ("-0.0825 0.384 0", "-1.570796326794897 0 0"),
    ("0 0 0", "1.570796326794897 0 0"),
    ("0.088 0 0", "1.570796326794897 0 0"),
];
const LIMITS: [(f64, f64); 7] = [
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
];

struct Arm {
    joints: Vec<(String, String)>,
    limits: Vec<(f64, f64)>,
    world: bool,
    link8: bool,
    tcp: bool,
    hand: bool,
}

impl Arm {
    fn franka() -> Self {
        Self {
            joints: FRANKA_JOINTS
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect(),
            limits: LIMITS.to_vec(),
            world: true,
            link8: true,
            tcp: true,
            hand: true,
        }
    }

    fn xml(&self) -> String {
        let mut s = String::from("<robot name=\"lab_panda\">\n");
        if self.world {
            s.push_str("<link name=\"world\"/>\n<joint name=\"virtual_joint\" type=\"fixed\"><parent link=\"world\"/><child link=\"panda_link0\"/><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/></joint>\n");
        }
        for i in 0..=self.joints.len() {
            let _ = writeln!(s, "<link name=\"panda_link{i}\"/>");
        }
        let datasheet = orl_robot_model::JointLimits::panda();
        for (i, ((xyz, rpy), (lo, hi))) in self.joints.iter().zip(&self.limits).enumerate() {
            let _ = writeln!(
                s,
                "<joint name=\"panda_joint{n}\" type=\"revolute\"><origin xyz=\"{xyz}\" rpy=\"{rpy}\"/><parent link=\"panda_link{i}\"/><child link=\"panda_link{n}\"/><axis xyz=\"0 0 1\"/><limit lower=\"{lo}\" upper=\"{hi}\" effort=\"{}\" velocity=\"{}\"/></joint>",
                datasheet.torque[i],
                datasheet.velocity[i],
                n = i + 1
            );
        }
        let last = self.joints.len();
        let hand_parent = if self.link8 {
            let _ = writeln!(
                s,
                "<link name=\"panda_link8\"/><joint name=\"panda_joint8\" type=\"fixed\"><origin xyz=\"0 0 0.107\" rpy=\"0 0 0\"/><parent link=\"panda_link{last}\"/><child link=\"panda_link8\"/></joint>"
            );
            ("panda_link8".to_string(), "0 0 0")
        } else {
            (format!("panda_link{last}"), "0 0 0.107")
        };
        if self.hand {
            let _ = writeln!(
                s,
                "<link name=\"panda_hand\"/><joint name=\"panda_hand_joint\" type=\"fixed\"><origin xyz=\"{}\" rpy=\"0 0 -0.7853981633974483\"/><parent link=\"{}\"/><child link=\"panda_hand\"/></joint>",
                hand_parent.1, hand_parent.0
            );
            // Older franka_description: the right finger slides along -y without a turn.
            s.push_str("<link name=\"panda_leftfinger\"/><link name=\"panda_rightfinger\"/>\n");
            s.push_str("<joint name=\"panda_finger_joint1\" type=\"prismatic\"><origin xyz=\"0 0 0.0584\" rpy=\"0 0 0\"/><parent link=\"panda_hand\"/><child link=\"panda_leftfinger\"/><axis xyz=\"0 1 0\"/><limit lower=\"0\" upper=\"0.04\" effort=\"20\" velocity=\"0.2\"/></joint>\n");
            s.push_str("<joint name=\"panda_finger_joint2\" type=\"prismatic\"><origin xyz=\"0 0 0.0584\" rpy=\"0 0 0\"/><parent link=\"panda_hand\"/><child link=\"panda_rightfinger\"/><axis xyz=\"0 -1 0\"/><limit lower=\"0\" upper=\"0.04\" effort=\"20\" velocity=\"0.2\"/><mimic joint=\"panda_finger_joint1\"/></joint>\n");
            if self.tcp {
                s.push_str("<link name=\"panda_hand_tcp\"/><joint name=\"panda_hand_tcp_joint\" type=\"fixed\"><origin xyz=\"0 0 0.1034\" rpy=\"0 0 0\"/><parent link=\"panda_hand\"/><child link=\"panda_hand_tcp\"/></joint>\n");
            }
        }
        s.push_str("</robot>\n");
        s
    }
}

fn random_q(panda: &Panda, rng: &mut ChaCha8Rng) -> JointVector {
    let j = &panda.limits().joints;
    std::array::from_fn(|i| rng.random_range(j.position_min[i]..=j.position_max[i]))
}

fn assert_same_kinematics(a: &Panda, b: &Panda, tolerance: f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for _ in 0..500 {
        let q = random_q(a, &mut rng);
        let (pa, pb) = (a.link_poses(&q), b.link_poses(&q));
        for (x, y) in pa
            .links
            .iter()
            .chain([&pa.tcp])
            .zip(pb.links.iter().chain([&pb.tcp]))
        {
            assert!(
                (x.translation.vector - y.translation.vector).norm() < tolerance,
                "at {q:?}"
            );
            assert!(x.rotation.angle_to(&y.rotation) < tolerance, "at {q:?}");
        }
        for (x, y) in a
            .finger_poses(pa.hand(), 0.025)
            .iter()
            .zip(&b.finger_poses(pb.hand(), 0.025))
        {
            assert!((x.translation.vector - y.translation.vector).norm() < tolerance);
            assert!(x.rotation.angle_to(&y.rotation) < tolerance);
        }
    }
}

#[test]
fn franka_description_style_urdf_matches_the_dh_model() {
    let lab = Panda::from_urdf_str(&Arm::franka().xml()).expect("loads");
    assert!(lab.is_panda_shaped());
    assert_same_kinematics(&Panda::new(), &lab, 1e-9);
    assert_eq!(lab.limits(), Panda::new().limits());
}

#[test]
fn without_tcp_or_flange_links_the_default_offsets_apply() {
    let arm = Arm {
        link8: false,
        tcp: false,
        world: false,
        ..Arm::franka()
    };
    let lab = Panda::from_urdf_str(&arm.xml()).expect("loads");
    assert_same_kinematics(&Panda::new(), &lab, 1e-9);
    let bare = Arm { hand: false, ..arm };
    let lab = Panda::from_urdf_str(&bare.xml()).expect("loads");
    assert_same_kinematics(&Panda::new(), &lab, 1e-9);
}

#[test]
fn joint_limits_are_read_from_the_urdf_and_respected_by_ik() {
    let mut arm = Arm::franka();
    arm.limits[0] = (-1.0, 1.0);
    arm.limits[6] = (-0.5, 0.5);
    let lab = Panda::from_urdf_str(&arm.xml()).unwrap();
    assert_eq!(lab.limits().joints.position_min[0], -1.0);
    assert_eq!(lab.limits().joints.position_max[6], 0.5);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let opts = IkOptions {
        max_solutions: 4,
        ..IkOptions::default()
    };
    for _ in 0..300 {
        let q = random_q(&lab, &mut rng);
        let solutions = lab
            .inverse_kinematics(&lab.tcp_pose(&q), &opts)
            .expect("reachable");
        for s in &solutions {
            assert!(lab.limits().joints.contains(s), "{s:?}");
        }
    }
}

#[test]
fn a_non_panda_arm_falls_back_to_damped_least_squares() {
    // Upper arm and forearm 10 % longer: not the Panda's geometry.
    let mut arm = Arm::franka();
    arm.joints[2].0 = "0 -0.3476 0".into();
    arm.joints[4].0 = "-0.0825 0.4224 0".into();
    let lab = Panda::from_urdf_str(&arm.xml()).unwrap();
    assert!(!lab.is_panda_shaped());
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let opts = IkOptions {
        max_restarts: 20,
        ..IkOptions::default()
    };
    let trials = 300;
    let mut solved = 0;
    for _ in 0..trials {
        let q = random_q(&lab, &mut rng);
        let target = lab.tcp_pose(&q);
        if let Ok(solutions) = lab.inverse_kinematics(&target, &opts) {
            let pose = lab.tcp_pose(&solutions[0]);
            assert!((pose.translation.vector - target.translation.vector).norm() <= 1e-5);
            assert!(pose.rotation.angle_to(&target.rotation) <= 1e-4);
            assert!(lab.limits().joints.contains(&solutions[0]));
            solved += 1;
        }
    }
    assert!(
        solved as f64 >= 0.95 * trials as f64,
        "solved {solved}/{trials}"
    );
}

fn error_of(xml: &str) -> ModelError {
    Panda::from_urdf_str(xml).expect_err("must be refused")
}

#[test]
fn errors_name_the_file_and_the_joint_or_link() {
    let good = Arm::franka().xml();

    let missing = good.replace("<link name=\"panda_link3\"/>", "");
    let err = error_of(&missing);
    assert!(
        matches!(&err, ModelError::UnknownLink { joint, link, .. } if joint == "panda_joint3" && link == "panda_link3"),
        "{err}"
    );
    assert!(err.to_string().starts_with("<string>:"), "{err}");

    let six = Arm {
        joints: Arm::franka().joints[..6].to_vec(),
        limits: LIMITS[..6].to_vec(),
        ..Arm::franka()
    };
    let err = error_of(&six.xml());
    assert!(
        matches!(&err, ModelError::WrongJointCount { found: 6, last_link, .. } if last_link == "panda_link6"),
        "{err}"
    );

    let prismatic = good.replacen(
        "name=\"panda_joint4\" type=\"revolute\"",
        "name=\"panda_joint4\" type=\"prismatic\"",
        1,
    );
    let err = error_of(&prismatic);
    assert!(
        matches!(&err, ModelError::UnsupportedJoint { joint, .. } if joint == "panda_joint4"),
        "{err}"
    );

    let inverted = good.replacen(
        "lower=\"-1.7628\" upper=\"1.7628\"",
        "lower=\"1.7628\" upper=\"-1.7628\"",
        1,
    );
    let err = error_of(&inverted);
    assert!(
        matches!(&err, ModelError::InvalidJoint { joint, field: "limit", .. } if joint == "panda_joint2"),
        "{err}"
    );

    let zero_axis = good.replacen("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0 0 0\"/>", 1);
    let err = error_of(&zero_axis);
    assert!(
        matches!(&err, ModelError::InvalidJoint { joint, field: "axis", .. } if joint == "panda_joint1"),
        "{err}"
    );

    let two_roots = good.replace("</robot>", "<link name=\"stray\"/></robot>");
    let err = error_of(&two_roots);
    assert!(
        matches!(&err, ModelError::Roots { roots, .. } if roots.contains(&"stray".to_string())),
        "{err}"
    );

    let branch = good.replace(
        "</robot>",
        "<link name=\"side\"/><joint name=\"side_joint\" type=\"revolute\"><parent link=\"panda_link2\"/><child link=\"side\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>",
    );
    let err = error_of(&branch);
    assert!(
        matches!(&err, ModelError::BranchingArm { link, .. } if link == "panda_link2"),
        "{err}"
    );

    let stray_tcp = Arm { tcp: false, ..Arm::franka() }.xml().replace(
        "</robot>",
        "<link name=\"tool_tcp\"/><joint name=\"tool_joint\" type=\"fixed\"><parent link=\"panda_link3\"/><child link=\"tool_tcp\"/></joint></robot>",
    );
    let err = error_of(&stray_tcp);
    assert!(
        matches!(&err, ModelError::TcpNotOnArm { link, .. } if link == "tool_tcp"),
        "{err}"
    );

    let err = error_of("<robot name=\"x\"><link name=\"a\"></robot>");
    assert!(matches!(err, ModelError::Read { .. }), "{err}");

    let path = std::path::Path::new("/nonexistent/lab_panda.urdf");
    let err = Panda::from_urdf_file(path).unwrap_err();
    assert!(
        err.to_string().contains("/nonexistent/lab_panda.urdf"),
        "{err}"
    );
}

#[test]
fn a_mounted_base_moves_every_pose_and_keeps_the_analytic_ik() {
    let xml = Arm::franka().xml().replace(
        "<child link=\"panda_link0\"/><origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>",
        "<child link=\"panda_link0\"/><origin xyz=\"0.5 -0.2 0.1\" rpy=\"0 0 1\"/>",
    );
    let lab = Panda::from_urdf_str(&xml).unwrap();
    assert!(lab.is_panda_shaped());
    let mount = nalgebra::Isometry3::new(
        nalgebra::Vector3::new(0.5, -0.2, 0.1),
        nalgebra::Vector3::z() * 1.0,
    );
    let dh = Panda::new();
    let mut rng = ChaCha8Rng::seed_from_u64(30);
    for _ in 0..300 {
        let q = random_q(&lab, &mut rng);
        let expected = mount * dh.tcp_pose(&q);
        let actual = lab.tcp_pose(&q);
        assert!((expected.translation.vector - actual.translation.vector).norm() < 1e-9);
        assert!(expected.rotation.angle_to(&actual.rotation) < 1e-9);
        let solutions = lab
            .inverse_kinematics(&actual, &IkOptions::default())
            .expect("reachable");
        let pose = lab.tcp_pose(&solutions[0]);
        assert!((pose.translation.vector - actual.translation.vector).norm() <= 1e-5);
    }
    assert!(
        (lab.link_poses(&[0.0; 7]).links[0].translation.vector - mount.translation.vector).norm()
            < 1e-12
    );
}
