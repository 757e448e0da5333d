//! Fault injection by displacement: an object moved as by a person's nudge, and what is refused.

use crate::support::*;
use nalgebra::{UnitQuaternion, Vector3};
use orl_sim_world::{DISPLACE_MAX_LIFT, GraspOutcome, SimError, SimWorld};

fn truth(w: &SimWorld, name: &str) -> orl_sim_world::BodyTruth {
    w.ground_truth()
        .bodies
        .into_iter()
        .find(|b| b.name == name)
        .unwrap_or_else(|| panic!("no `{name}` in the ground truth"))
}

#[test]
fn a_displaced_cup_settles_at_its_offset_with_its_orientation_kept() {
    // pick-place: the cup, a 4 x 4 x 6 cm box, stands at (0.55, 0.1) on the low table.
    let mut w = world("pick-place");
    settle(&mut w, 0.3);
    let before = w.body_pose("cup").unwrap();
    let moved = w
        .displace_object("cup", Vector3::new(0.05, 0.0, 0.0), 0.0)
        .unwrap();
    // Resting on the table it dips a fraction of a mm into it: one lift step clears that.
    assert!(moved.lift > 0.0 && moved.lift <= 0.001, "{moved:?}");
    assert!((moved.from.translation.vector - before.translation.vector).norm() < 1e-9);
    settle(&mut w, 0.3);
    let cup = truth(&w, "cup");
    let shift = Vector3::from(cup.position) - before.translation.vector;
    assert!(
        (shift - Vector3::new(0.05, 0.0, 0.0)).norm() < 0.003,
        "cup moved by {shift:?}"
    );
    let [x, y, z, qw] = cup.orientation;
    let turn = before
        .rotation
        .angle_to(&UnitQuaternion::from_quaternion([x, y, z, qw].into()));
    assert!(turn < 0.01, "cup turned {turn} rad");
    assert!(Vector3::from(cup.linear_velocity).norm() < 1e-3, "{cup:?}");
    assert!(Vector3::from(cup.angular_velocity).norm() < 1e-2, "{cup:?}");

    // Turned as well: about the vertical through its centre.
    let before = w.body_pose("cup").unwrap();
    w.displace_object("cup", Vector3::new(0.0, -0.05, 0.0), 0.3)
        .unwrap();
    settle(&mut w, 0.3);
    let after = w.body_pose("cup").unwrap();
    let shift = after.translation.vector - before.translation.vector;
    assert!(
        (shift - Vector3::new(0.0, -0.05, 0.0)).norm() < 0.003,
        "{shift:?}"
    );
    let turn = (after.rotation * before.rotation.inverse()).scaled_axis();
    assert!((turn.z - 0.3).abs() < 0.01, "turned by {turn:?}");
    assert!(turn.xy().norm() < 0.01, "tilted by {turn:?}");
}

#[test]
fn unknown_names_overlaps_and_nonsense_are_refused_and_nothing_moves() {
    let mut w = world("pick-place");
    settle(&mut w, 0.1);
    let before = w.body_pose("cup").unwrap();
    let err = w
        .displace_object("mug", Vector3::x() * 0.05, 0.0)
        .unwrap_err();
    assert!(matches!(err, SimError::UnknownObject { .. }), "{err}");
    assert_eq!(
        err.to_string(),
        "no object named `mug` in the scene (its objects: cup)"
    );
    // A table is a body but not an object one may displace.
    let err = w.displace_object("low_table", Vector3::x() * 0.05, 0.0);
    assert!(
        matches!(err, Err(SimError::UnknownObject { .. })),
        "{err:?}"
    );
    let err = w.displace_object("cup", Vector3::new(f64::NAN, 0.0, 0.0), 0.0);
    assert!(
        matches!(err, Err(SimError::DisplacementNotFinite { .. })),
        "{err:?}"
    );
    // 3 cm into the low table: more than the few mm of lift allowed would clear.
    let err = w
        .displace_object("cup", Vector3::new(0.0, 0.0, -0.03), 0.0)
        .unwrap_err();
    assert!(
        matches!(&err, SimError::DisplacedIntoBody { other, .. } if other == "low_table"),
        "{err}"
    );
    let most = format!("even lifted {:.0} mm", DISPLACE_MAX_LIFT * 1e3);
    assert!(err.to_string().contains(&most), "{err}");
    assert_eq!(w.body_pose("cup").unwrap(), before);
}

#[test]
fn a_cup_held_in_the_hand_is_refused() {
    let mut w = world("pick-place");
    grasp_cup(&mut w);
    assert!(
        matches!(w.grasp_outcome(), Some(GraspOutcome::Holding { body, .. }) if body == "cup"),
        "{:?}",
        w.grasp_outcome()
    );
    let err = w
        .displace_object("cup", Vector3::x() * 0.05, 0.0)
        .unwrap_err();
    assert!(
        matches!(err, SimError::ObjectHeld(ref n) if n == "cup"),
        "{err}"
    );
    assert_eq!(w.held_body(), Some("cup"));
}
