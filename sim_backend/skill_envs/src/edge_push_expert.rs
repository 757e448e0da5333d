//! A scripted EdgePush demonstrator: it pushes the object straight out towards the table
//! edge that needs the shortest push to make an edge grasp free, and stops it there with
//! its centre of mass well inside the table. It seeds SAC's replay buffer (random pushes
//! rarely leave a plate overhanging just enough and not falling) and is the reference the
//! learned policy is measured against; it is never the skill itself.
//!
//! It reads the privileged state of the running episode (the object's pose and shape, the
//! support table's pose and half-extents, the grasp check against every table), not the
//! label image. Each step is planned afresh from where the object lies, so a push that
//! fell short (the object slid less than planned, or the push was capped at the longest
//! push) is followed by another.

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry3, Translation3, Vector2, Vector3};
use orl_scenario::{Shape, Table};

/// Step of the search for the shortest displacement that frees an edge grasp, m.
const SEARCH_STEP: f64 = 0.002;
/// Displacement pushed beyond the shortest one, m: the grasp stays free when the object
/// slides a little less or turns a little while pushed.
const OVERSHOOT: f64 = 0.015;
/// Distance the centre of mass keeps from the edge, m: the object must not tip over, also
/// after sliding on a little once the pusher stops (a few mm at friction 0.1). The smallest
/// plates need their centre within 2 cm of the edge for the lower finger to pass under.
const COM_MARGIN: f64 = 0.012;

/// A push in the table plane: the direction the object is to move (unit) and by how much.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PlannedPush {
    /// Unit direction of the push, world frame.
    pub direction: Vector2<f64>,
    /// Wanted displacement of the object's centre, m.
    pub displacement: f64,
}

/// Distance from the centre of `shape` at `pose` at which a pusher face `2 half_width`
/// wide, square to the unit direction `n` and moving along `n` through the centre, first
/// touches it: the farthest boundary point behind the centre (along `-n`) over the face's
/// width. Less than its support half-width for a turned box, whose far corner is off the line.
pub(crate) fn contact_distance(
    shape: &Shape,
    pose: &Isometry3<f64>,
    n: Vector2<f64>,
    half_width: f64,
) -> f64 {
    match *shape {
        Shape::Cylinder { radius, .. } => radius,
        Shape::Cuboid { half_extents } => {
            let inv = pose.rotation.inverse();
            let back = inv * Vector3::new(-n.x, -n.y, 0.0);
            let side = inv * Vector3::new(-n.y, n.x, 0.0);
            let half = [half_extents.x, half_extents.y];
            // Exit distance along `back` of the ray from `w side` (slab method); the
            // function is concave in `w`, so a fine sampling of the face finds its maximum.
            let exit = |w: f64| {
                let mut t_max = f64::INFINITY;
                for k in 0..2 {
                    let (o, d) = (w * side[k], back[k]);
                    if d.abs() > 1e-12 {
                        t_max = t_max.min((half[k] * d.signum() - o) / d);
                    } else if o.abs() > half[k] {
                        return 0.0;
                    }
                }
                t_max.max(0.0)
            };
            (0..=20)
                .map(|i| exit(half_width * (f64::from(i) / 10.0 - 1.0)))
                .fold(0.0, f64::max)
        }
    }
}

/// `pose` moved by `d` in the table plane.
pub(crate) fn shifted(pose: &Isometry3<f64>, d: Vector2<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(d.x, d.y, 0.0)),
        pose.rotation,
    )
}

/// The push towards the best edge of `table` for an object at `pose`: of the table's four
/// edges, the one whose shortest freeing displacement `s*` (searched in `SEARCH_STEP`s,
/// `graspable_after(direction, s)` telling whether the object moved by `s` along the edge's
/// outward normal is graspable) is least, among those where `s*` leaves the centre
/// `COM_MARGIN` inside the edge. The displacement asked for is `s* + OVERSHOOT`, capped at
/// that margin. With no such edge (a grasp blocked on every side), the nearest edge, up to
/// the margin.
pub(crate) fn plan_push(
    pose: &Isometry3<f64>,
    table: &Table,
    mut graspable_after: impl FnMut(Vector2<f64>, f64) -> bool,
) -> PlannedPush {
    let local = table
        .pose
        .inverse_transform_point(&pose.translation.vector.into());
    let (hx, hy) = (table.half_extents.x, table.half_extents.y);
    // (outward normal in the table frame, distance of the centre from that edge)
    let edges = [
        (Vector3::x(), hx - local.x),
        (-Vector3::x(), hx + local.x),
        (Vector3::y(), hy - local.y),
        (-Vector3::y(), hy + local.y),
    ];
    let mut best: Option<(f64, PlannedPush)> = None;
    let mut nearest: Option<(f64, PlannedPush)> = None;
    for (normal, to_edge) in edges {
        let n = (table.pose.rotation * normal).xy().normalize();
        let room = to_edge - COM_MARGIN;
        if nearest.is_none_or(|(d, _)| to_edge < d) {
            nearest = Some((
                to_edge,
                PlannedPush {
                    direction: n,
                    displacement: room.max(0.0),
                },
            ));
        }
        if room <= 0.0 || best.is_some_and(|(s, _)| s <= 0.0) {
            continue;
        }
        let limit = best.map_or(room, |(s, _)| s.min(room));
        let mut s = 0.0;
        while s <= limit {
            if graspable_after(n, s) {
                best = Some((
                    s,
                    PlannedPush {
                        direction: n,
                        displacement: (s + OVERSHOOT).min(room),
                    },
                ));
                break;
            }
            s += SEARCH_STEP;
        }
    }
    best.or(nearest).map(|(_, p)| p).expect("a table has edges")
}

/// The action `[a0, a1, a2]` in `[0, 1]^3` of EdgePush that starts `radius` from the
/// object's centre on the side opposite `push.direction`, heads straight through the
/// centre (offset 0: `a1 = 0.5`) and travels far enough to move the object by
/// `push.displacement` once the pusher (half-length `pusher_half` along its heading)
/// touches it (`extent` from the centre: [`contact_distance`]), at most `max_push`.
pub(crate) fn push_action(
    push: &PlannedPush,
    radius: f64,
    extent: f64,
    pusher_half: f64,
    max_push: f64,
) -> [f32; 3] {
    let angle = (push.direction.y.atan2(push.direction.x) + PI).rem_euclid(TAU);
    let travel = (radius - extent - pusher_half).max(0.0) + push.displacement.max(0.0);
    [
        (angle / TAU).clamp(0.0, 1.0) as f32,
        0.5,
        (travel / max_push).clamp(0.0, 1.0) as f32,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    /// Half-width of `shape` at world pose `pose` along the unit world direction `n`
    /// (its support function in the table plane).
    fn extent_along(shape: &Shape, pose: &Isometry3<f64>, n: Vector2<f64>) -> f64 {
        match *shape {
            Shape::Cylinder { radius, .. } => radius,
            Shape::Cuboid { half_extents } => {
                let local = pose.rotation.inverse() * Vector3::new(n.x, n.y, 0.0);
                (half_extents.x * local.x).abs() + (half_extents.y * local.y).abs()
            }
        }
    }

    fn table(yaw: f64) -> Table {
        Table {
            name: "low_table".into(),
            pose: Isometry3::from_parts(
                Translation3::new(0.75, 0.0, 0.075),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            ),
            half_extents: Vector3::new(0.5, 0.25, 0.075),
            friction: 0.5,
        }
    }

    /// With a grasp freed by overhanging past the edge, the plan heads to the nearest edge
    /// (turned with the table) and asks for the overhang plus the overshoot.
    #[test]
    fn plans_the_shortest_freeing_push() {
        let t = table(0.05);
        let pose = Isometry3::translation(0.6, 0.1, 0.165);
        let centre = pose.translation.vector.xy();
        let plan = plan_push(&pose, &t, |n, s| {
            let p = centre + n * s;
            // Graspable once the rim (r = 0.08) overhangs by 3 cm.
            !t.covers_xy(p.x, p.y, 0.08 - 0.03)
        });
        let edge_normal = (t.pose.rotation * Vector3::y()).xy();
        assert!((plan.direction - edge_normal).norm() < 1e-9, "{plan:?}");
        let local = t
            .pose
            .inverse_transform_point(&pose.translation.vector.into());
        let to_edge = 0.25 - local.y;
        let needed = to_edge - 0.05;
        assert!(
            plan.displacement >= needed + OVERSHOOT - SEARCH_STEP
                && plan.displacement <= needed + OVERSHOOT + SEARCH_STEP,
            "{plan:?}, {needed}"
        );
        assert!(plan.displacement <= to_edge - COM_MARGIN);
    }

    #[test]
    fn the_action_starts_opposite_the_push_and_heads_through_the_centre() {
        let push = PlannedPush {
            direction: Vector2::new(0.0, 1.0),
            displacement: 0.05,
        };
        let a = push_action(&push, 0.15, 0.08, 0.01, 0.2);
        // Start at angle 3 pi / 2 (below the object), offset 0, 0.06 + 0.05 m of travel.
        assert!((a[0] - 0.75).abs() < 1e-6 && a[1] == 0.5, "{a:?}");
        assert!((f64::from(a[2]) - 0.11 / 0.2).abs() < 1e-6, "{a:?}");
        let far = PlannedPush {
            displacement: 1.0,
            ..push
        };
        assert_eq!(push_action(&far, 0.15, 0.08, 0.01, 0.2)[2], 1.0);
    }

    /// A box turned by 45 degrees is met at its corner when pushed along a diagonal, and
    /// at the middle of a face when pushed square to it.
    #[test]
    fn a_pusher_meets_a_box_where_its_face_crosses_the_boundary() {
        let shape = Shape::Cuboid {
            half_extents: Vector3::new(0.1, 0.06, 0.015),
        };
        let square = Isometry3::translation(0.3, 0.2, 0.0);
        let d = contact_distance(&shape, &square, Vector2::new(0.0, 1.0), 0.01);
        assert!((d - 0.06).abs() < 1e-12, "{d}");
        let turned = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, PI / 4.0),
        );
        // Along world y: the line through the centre leaves the box on its short face
        // (0.06 / cos 45); a face 1 cm wide reaches 1 cm farther on the slanted side.
        let d = contact_distance(&shape, &turned, Vector2::new(0.0, 1.0), 0.01);
        let on_line = 0.06 / (PI / 4.0).cos();
        assert!(
            d > on_line && d <= on_line + 0.01 + 1e-9,
            "{d} vs {on_line}"
        );
        assert!(d < extent_along(&shape, &turned, Vector2::new(0.0, 1.0)));
        let disc = Shape::Cylinder {
            radius: 0.08,
            half_height: 0.015,
        };
        assert_eq!(
            contact_distance(&disc, &turned, Vector2::new(1.0, 0.0), 0.01),
            0.08
        );
    }

    #[test]
    fn a_box_is_as_wide_as_its_turned_footprint() {
        let shape = Shape::Cuboid {
            half_extents: Vector3::new(0.1, 0.06, 0.015),
        };
        let pose = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, PI / 2.0),
        );
        assert!((extent_along(&shape, &pose, Vector2::new(0.0, 1.0)) - 0.1).abs() < 1e-12);
        assert!((extent_along(&shape, &pose, Vector2::new(1.0, 0.0)) - 0.06).abs() < 1e-12);
    }
}
