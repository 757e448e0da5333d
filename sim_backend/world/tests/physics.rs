//! Physical behaviour of the simulated cell: pushing, resting, grasping, reflexes, and
//! bit-identical repetition; and objects displaced as by a person's nudge (`displace`).

// In this binary (one link per crate), not a test target of its own.
#[path = "physics/displace.rs"]
mod displace;
mod support;

use nalgebra::Vector3;
use orl_sim_world::{ArmCommand, GraspOutcome, GripperCommand, LimitKind, SimError};
use support::*;

#[test]
fn pushed_box_moves_with_the_hand_and_stops_when_contact_ends() {
    // pick-place: the cup, a 4 x 4 x 6 cm box, stands at (0.55, 0.1) on the low table.
    let mut w = world("pick-place");
    w.command_gripper(GripperCommand::Move {
        width: 0.0,
        speed: 0.2,
    })
    .unwrap();
    move_tcp(&mut w, &down(0.42, 0.1, 0.30));
    line_tcp(&mut w, &down(0.42, 0.1, 0.185), 1.0);
    let start = w.body_position("cup").unwrap();
    line_tcp(&mut w, &down(0.60, 0.1, 0.185), 2.0);
    let pushed = w.body_position("cup").unwrap();
    let touching = w.robot_contacts(5e-4);
    assert!(
        touching
            .iter()
            .any(|(robot, other, _)| robot.contains("finger") && other == "cup"),
        "pushing fingers must be reported touching the cup: {touching:?}"
    );
    assert!(
        !touching.iter().any(|(_, other, _)| other == "low_table"),
        "{touching:?}"
    );
    let moved = pushed - start;
    // The fingers' leading face started 0.1 m short of the cup's face: 0.08 m of push remain.
    assert!(moved.x > 0.05, "cup moved {moved:?}");
    assert!(moved.y.abs() < 0.02, "cup drifted sideways {moved:?}");
    // The cup keeps up with the hand: in front of the fingers, not left behind.
    let tcp = w.tcp_pose().translation.vector;
    assert!(
        (pushed.x - tcp.x) > 0.0 && (pushed.x - tcp.x) < 0.04,
        "cup {pushed:?} hand {tcp:?}"
    );
    // Hand backs off: the cup stays where the push left it.
    line_tcp(&mut w, &down(0.50, 0.1, 0.185), 0.5);
    settle(&mut w, 0.5);
    let rest = w.body_position("cup").unwrap();
    assert!(
        (rest - pushed).norm() < 0.005,
        "cup slid on by {:?}",
        rest - pushed
    );
    assert!(w.body_velocity("cup").unwrap().norm() < 1e-3);
}

#[test]
fn cylinder_at_rest_stays_at_rest_for_ten_seconds() {
    let mut w = world("edge-push");
    settle(&mut w, 0.2);
    let start = w.body_pose("plate").unwrap();
    settle(&mut w, 10.0);
    let end = w.body_pose("plate").unwrap();
    let drift = (end.translation.vector - start.translation.vector).norm();
    let turn = start.rotation.angle_to(&end.rotation);
    assert!(drift < 1e-4, "plate drifted {drift} m");
    assert!(turn < 1e-3, "plate turned {turn} rad");
    // And it rests on the table: centre half its height above the top (0.15 m).
    assert!(
        (end.translation.z - (0.15 + 0.015)).abs() < 1e-3,
        "plate at z {}",
        end.translation.z
    );
}

#[test]
fn grasped_cup_follows_the_hand_and_is_released_on_opening() {
    let mut w = world("pick-place");
    grasp_cup(&mut w);
    match w.grasp_outcome() {
        Some(GraspOutcome::Holding { body, width }) => {
            assert_eq!(body, "cup");
            assert!((width - 0.04).abs() < 0.003, "held at width {width}");
        }
        other => panic!("no grasp: {other:?}"),
    }
    let offset = w.body_position("cup").unwrap() - w.tcp_pose().translation.vector;
    line_tcp(&mut w, &down(0.55, 0.1, 0.40), 1.0);
    line_tcp(&mut w, &down(0.45, -0.05, 0.40), 1.0);
    let carried = w.body_position("cup").unwrap() - w.tcp_pose().translation.vector;
    assert!(
        (carried - offset).norm() < 0.003,
        "cup slipped by {:?}",
        carried - offset
    );
    assert!(w.body_position("cup").unwrap().z > 0.35);
    assert_eq!(w.held_body(), Some("cup"));

    w.command_gripper(GripperCommand::Move {
        width: 0.08,
        speed: 0.2,
    })
    .unwrap();
    settle(&mut w, 1.0);
    assert_eq!(w.held_body(), None);
    assert!(matches!(w.grasp_outcome(), Some(GraspOutcome::Released { body }) if body == "cup"));
    // It fell back onto the low table and stands there.
    let cup = w.body_pose("cup").unwrap();
    assert!(
        (cup.translation.z - 0.18).abs() < 0.01,
        "cup at {:?}",
        cup.translation
    );
}

/// pick-place's cup grasped from above with the hand `dy` off its centre line (+y), in a
/// scene with `wall` added: returns the world after closing and settling.
fn off_centre_grasp(dy: f64, wall: Option<orl_scenario::Table>) -> orl_sim_world::SimWorld {
    let mut scene = scene("pick-place");
    scene.tables.extend(wall);
    let mut w = orl_sim_world::SimWorld::new(&scene, orl_sim_world::SimConfig::default()).unwrap();
    grasp_cup_from(&mut w, dy);
    // The off-centre grasp pushes the cup first, or waits on it: longer than a centred one.
    settle(&mut w, 0.4);
    w
}

#[test]
fn a_finger_that_reaches_the_cup_first_pushes_it_over_and_the_grasp_holds_it_at_its_width() {
    // The -y pad is 5 mm from the cup, the +y pad 35 mm: the first pushes the cup 15 mm along
    // the table before the second arrives.
    let w = off_centre_grasp(0.015, None);
    match w.grasp_outcome() {
        Some(GraspOutcome::Holding { body, width }) => {
            assert_eq!(body, "cup");
            assert!((width - 0.04).abs() < 0.003, "held at width {width}");
        }
        other => panic!("no grasp: {other:?}"),
    }
}

#[test]
fn a_finger_pressing_the_cup_against_a_wall_stops_the_hand_instead_of_driving_into_it() {
    // A wall along the cup's +y face (y 0.12 to 0.135): the -y pad, first to arrive, pushes
    // the cup against it. The hand stops there holding nothing, as the Franka Hand stops at its
    // force; a kinematic pad would drive on into the cup, and the +y pad's arrival would then
    // count as a hold 2 cm narrower than the cup.
    let wall = orl_scenario::Table {
        name: "wall".into(),
        pose: nalgebra::Isometry3::translation(0.55, 0.1275, 0.20),
        half_extents: Vector3::new(0.05, 0.0075, 0.05),
        friction: 0.5,
    };
    let start = world("pick-place").body_position("cup").unwrap();
    let mut w = off_centre_grasp(0.015, Some(wall));
    match w.grasp_outcome() {
        Some(GraspOutcome::Blocked { body, width }) => {
            assert_eq!(body, "cup");
            // The -y pad stopped within a few millimetres of the cup's face (5 mm away at the
            // start; the hand closes both fingers alike).
            assert!(*width > 0.06, "stopped at width {width}");
        }
        other => panic!("expected the hand to stop on the blocked cup: {other:?}"),
    }
    assert_eq!(w.held_body(), None);
    // Reopened, the hand leaves the cup where it stood: no impulse from a pad deep inside it.
    w.command_gripper(GripperCommand::Move {
        width: 0.08,
        speed: 0.2,
    })
    .unwrap();
    settle(&mut w, 1.0);
    let cup = w.body_position("cup").unwrap();
    assert!((cup - start).norm() < 0.005, "cup moved {:?}", cup - start);
    assert!(w.body_velocity("cup").unwrap().norm() < 1e-3);
}

#[test]
fn hand_lowered_into_the_table_is_reported_as_a_contact() {
    let mut w = world("pick-place");
    move_tcp(&mut w, &down(0.45, -0.1, 0.25));
    assert!(
        w.robot_contacts(5e-4).is_empty(),
        "{:?}",
        w.robot_contacts(5e-4)
    );
    // Fingertips reach 8 mm below the TCP: a TCP 5 mm above the top puts them in the table.
    line_tcp(&mut w, &down(0.45, -0.1, 0.155), 1.0);
    let contacts = w.robot_contacts(0.0);
    assert!(
        contacts
            .iter()
            .any(|(robot, other, d)| robot.contains("finger") && other == "low_table" && *d <= 0.0),
        "{contacts:?}"
    );
}

#[test]
fn grasp_on_nothing_is_reported() {
    let mut w = world("pick-place");
    w.command_gripper(GripperCommand::Move {
        width: 0.08,
        speed: 0.2,
    })
    .unwrap();
    settle(&mut w, 0.3);
    w.command_gripper(GripperCommand::Grasp {
        width: 0.0,
        speed: 0.2,
        force: 20.0,
    })
    .unwrap();
    settle(&mut w, 0.6);
    assert!(
        matches!(w.grasp_outcome(), Some(GraspOutcome::ClosedOnNothing { width }) if *width < 1e-9),
        "{:?}",
        w.grasp_outcome()
    );
    assert_eq!(w.held_body(), None);
}

#[test]
fn a_command_that_breaks_a_limit_stops_the_arm() {
    let mut w = world("pick-place");
    let home = w.arm().q;
    let mut jump = home;
    jump[0] += 0.01; // 10 rad/s over one cycle
    w.command_arm(ArmCommand::Position(jump)).unwrap();
    w.step();
    let fault = w.arm().fault.expect("reflex");
    assert_eq!(fault.joint, 0);
    assert_eq!(fault.kind, LimitKind::Velocity);
    assert_eq!(
        w.arm().q,
        home,
        "the arm must not move on a refused command"
    );
    assert!(matches!(
        w.command_arm(ArmCommand::Position(home)),
        Err(SimError::ArmStopped(_))
    ));
    let mut nan = home;
    nan[3] = f64::NAN;
    w.recover_arm();
    assert!(matches!(
        w.command_arm(ArmCommand::Position(nan)),
        Err(SimError::NotFinite { joint: 3, .. })
    ));
    // A gentle velocity command is taken after recovery.
    w.command_arm(ArmCommand::Velocity([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.001]))
        .unwrap();
    w.step();
    assert!(w.arm().fault.is_none());
    assert!((w.arm().q[6] - home[6] - 1e-6).abs() < 1e-12);
}

fn scripted_run() -> Vec<orl_sim_world::GroundTruth> {
    let mut w = world("pick-place");
    let mut states = Vec::new();
    move_tcp(&mut w, &down(0.42, 0.1, 0.30));
    states.push(w.ground_truth());
    line_tcp(&mut w, &down(0.42, 0.1, 0.185), 0.5);
    line_tcp(&mut w, &down(0.60, 0.12, 0.185), 1.0);
    states.push(w.ground_truth());
    settle(&mut w, 0.3);
    states.push(w.ground_truth());
    states
}

#[test]
fn same_scene_and_commands_give_bit_identical_states() {
    let a = scripted_run();
    let b = scripted_run();
    assert_eq!(a, b);
    // And the run did something worth comparing: the cup was pushed.
    let cup = |s: &orl_sim_world::GroundTruth| {
        s.bodies.iter().find(|b| b.name == "cup").unwrap().position
    };
    let moved = Vector3::from(cup(&a[2])) - Vector3::from(cup(&a[0]));
    assert!(moved.norm() > 0.03, "cup moved {moved:?}");
}
