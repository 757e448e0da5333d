//! HB's heuristic sampler for EdgePush (the paper's heuristic-based baseline, section IV): a
//! straight push along the outward normal of a side of the object's table, and the effect
//! assumed to be the object translated by what the push would move it, yaw unchanged. No
//! learned part and no simulation: what a hand-written TAMP domain would say of a push.

use nalgebra::{Isometry3, Translation3, Vector2, Vector3};
use orl_scenario::Shape;
use orl_skills::EdgePushMotion;

use crate::placement::{Overhang, Surface, footprint_half_extents};

/// One push and the effect HB assumes of it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeuristicPush {
    /// Start and end of the pusher box's centre in the table plane, world frame.
    pub from: [f64; 2],
    pub to: [f64; 2],
    /// The object's pose after the push as HB assumes it.
    pub effect: Isometry3<f64>,
}

impl HeuristicPush {
    /// The push line as the skill call's x_g carries it: `[from x, from y, to x, to y]`.
    pub fn line(&self) -> Vec<f64> {
        vec![self.from[0], self.from[1], self.to[0], self.to[1]]
    }
}

/// Height within which an object stands on a table's top, m (as the done check's).
const ON_TOP: f64 = 0.01;

/// The table whose top bears an object of `shape` at `pose`: at the top's height, its
/// centre over the top.
pub fn table_under<'a>(
    surfaces: &'a [Surface],
    shape: &Shape,
    pose: &Isometry3<f64>,
) -> Option<&'a Surface> {
    surfaces.iter().find(|s| {
        let local = (s.frame.inverse() * pose).translation.vector;
        s.overhang(shape, pose, ON_TOP).is_some()
            && local.x.abs() < s.half_size[0]
            && local.y.abs() < s.half_size[1]
    })
}

/// HB's pushes of an object of `shape` at `pose` on `table`, one per side of the top that it
/// can be pushed over, nearest side first: along that side's outward normal, far enough that
/// the footprint reaches past the side by the middle of the range `overhang` allows a rim
/// placement (the fingers' least reach, and the most with the centre still on the table; a
/// side the object cannot reach past that way is left out). Where one push of `motion` (its
/// `max_push`) falls short, the longest push it allows: the plan then pushes again from the
/// pose it assumes.
pub fn edge_pushes(
    table: &Surface,
    shape: &Shape,
    pose: &Isometry3<f64>,
    motion: &EdgePushMotion,
    overhang: &Overhang,
) -> Vec<HeuristicPush> {
    let local = table.frame.inverse() * pose;
    let c = local.translation.vector;
    let [ex, ey] = footprint_half_extents(shape, local.rotation.euler_angles().2);
    let start_radius = motion.start_radius(shape.footprint_radius());
    // The closed fingers are square, so the pusher presents the same half width whichever
    // quarter turn the hand takes.
    let pusher = motion.pusher_half_extents[0];
    let mut pushes: Vec<(f64, HeuristicPush)> = Vec::new();
    // Sides facing +x, -x, +y and -y of the table's frame.
    for (axis, sign) in [(0usize, 1.0f64), (0, -1.0), (1, 1.0), (1, -1.0)] {
        let extent = [ex, ey][axis];
        let to_side = table.half_size[axis] - sign * c[axis];
        let most = extent - overhang.centre_inside;
        if most < overhang.min {
            continue;
        }
        let past = extent - to_side;
        let wanted = 0.5 * (overhang.min + most) - past;
        if wanted <= 1e-3 {
            continue;
        }
        // The pusher comes into contact after closing the gap from its start.
        let gap = start_radius - extent - pusher;
        let length = (gap + wanted).min(motion.max_push);
        let moved = length - gap;
        if moved <= 1e-3 {
            continue;
        }
        let mut n = Vector3::zeros();
        n[axis] = sign;
        let normal = table.frame.rotation * n;
        let normal = Vector2::new(normal.x, normal.y).normalize();
        let centre = Vector2::new(pose.translation.x, pose.translation.y);
        let from = centre - normal * start_radius;
        let to = from + normal * length;
        let shift = Translation3::new(normal.x * moved, normal.y * moved, 0.0);
        pushes.push((
            to_side,
            HeuristicPush {
                from: [from.x, from.y],
                to: [to.x, to.y],
                effect: shift * pose,
            },
        ));
    }
    pushes.sort_by(|a, b| a.0.total_cmp(&b.0));
    pushes.into_iter().map(|(_, p)| p).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    /// The fingers' 4.5 cm under the rim, the centre 1.5 cm inside.
    const ROOM: Overhang = Overhang {
        min: 0.045,
        centre_inside: 0.015,
    };

    fn motion() -> EdgePushMotion {
        EdgePushMotion {
            push_radius: 0.15,
            max_push: 0.2,
            start_clearance: 0.005,
            pusher_half_extents: [0.01, 0.01, 0.025],
            push_gap: 0.005,
            speed: 0.1,
            ramp: 0.3,
            max_steps: 20,
        }
    }

    /// A 1.0 x 0.8 m top at height 0.7, turned a quarter about z at (1, 0).
    fn table() -> Surface {
        Surface {
            name: "t".into(),
            frame: Isometry3::from_parts(
                Translation3::new(1.0, 0.0, 0.7),
                UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            ),
            half_size: [0.5, 0.4],
            is_table: true,
        }
    }

    #[test]
    fn the_nearest_side_comes_first_and_its_push_leaves_the_rim_as_far_past_as_asked() {
        let plate = Shape::Cylinder {
            radius: 0.09,
            half_height: 0.01,
        };
        let t = table();
        // 0.15 m from the world +x side (the table's -y side, 0.4 from its centre).
        let pose = Isometry3::translation(1.25, 0.1, 0.71);
        let pushes = edge_pushes(&t, &plate, &pose, &motion(), &ROOM);
        assert_eq!(pushes.len(), 4, "{pushes:?}");
        let first = &pushes[0];
        // Along world +x, from behind the centre, yaw and height kept.
        assert!((first.to[1] - first.from[1]).abs() < 1e-12);
        assert!(first.to[0] > first.from[0]);
        assert_eq!(first.effect.rotation, pose.rotation);
        assert!((first.effect.translation.z - 0.71).abs() < 1e-12);
        // The middle of 4.5 cm and the 7.5 cm that keep the centre 1.5 cm inside.
        let past = t.overhang(&plate, &first.effect, 0.02).unwrap();
        assert!((past - 0.06).abs() < 1e-9, "{past}");
        // The pusher starts clear of the rim and ends where the rim has moved to.
        let start_gap = pose.translation.x - first.from[0];
        assert!(start_gap > 0.09 + 0.01, "{start_gap}");
        let moved = first.effect.translation.x - pose.translation.x;
        assert!((first.to[0] + 0.01 - (first.effect.translation.x - 0.09)).abs() < 1e-9);
        assert!((moved - (0.06 - (0.09 - 0.15))).abs() < 1e-9, "{moved}");
        assert!(table_under(std::slice::from_ref(&t), &plate, &pose).is_some());
    }

    #[test]
    fn a_push_longer_than_the_skill_allows_is_cut_to_its_longest() {
        let plate = Shape::Cuboid {
            half_extents: Vector3::new(0.08, 0.08, 0.01),
        };
        let t = table();
        let pose = Isometry3::translation(1.0, 0.0, 0.71);
        let pushes = edge_pushes(&t, &plate, &pose, &motion(), &ROOM);
        for p in &pushes {
            let length = ((p.to[0] - p.from[0]).powi(2) + (p.to[1] - p.from[1]).powi(2)).sqrt();
            assert!(length <= 0.2 + 1e-12, "{length}");
        }
        // From the centre every side is too far for one push: each stops short of the side.
        assert!(
            pushes
                .iter()
                .all(|p| t.overhang(&plate, &p.effect, 0.02).unwrap() < 0.0)
        );
    }

    #[test]
    fn a_side_the_centre_would_have_to_cross_is_left_out() {
        // A plate 5 cm in half size cannot reach 4.5 cm past a side with its centre 1.5 cm in.
        let plate = Shape::Cylinder {
            radius: 0.05,
            half_height: 0.01,
        };
        let pose = Isometry3::translation(1.15, 0.1, 0.71);
        assert!(edge_pushes(&table(), &plate, &pose, &motion(), &ROOM).is_empty());
    }
}
