//! Whether a scene estimate satisfies a scenario's goal facts.
//!
//! Perception reports objects by shape and size, not by name, so each scenario object is
//! matched to the estimated object most like it (the closest pairs first, each estimate used
//! once). A fact `on OBJECT SURFACE` holds when the estimated centre lies over the surface (a
//! table's top, or a region on it) and the object's bottom is within a tolerance of the
//! surface's height.

use nalgebra::{Point3, Vector3};
use orl_scenario::{SceneInstance, Shape};

use orl_messages::{SceneEstimate, ShapeClass};

/// Tolerances of the goal check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalTolerance {
    /// Largest distance between an object's bottom and its goal surface, m.
    pub height: f64,
}

impl GoalTolerance {
    pub const fn default() -> Self {
        // Perception's height errors are millimetres (REFERENCE.md: about 1 mm RMS at 0.5 m);
        // an object placed on the wrong table is off by tens of centimetres.
        GoalTolerance { height: 0.02 }
    }
}

/// The verdict on one goal fact.
#[derive(Debug, Clone, PartialEq)]
pub struct FactCheck {
    /// The fact, e.g. "(on cup high_table)".
    pub fact: String,
    pub satisfied: bool,
    /// Where the object was seen and how far from the goal.
    pub detail: String,
    /// How far the seen object is from satisfying the fact, m (0 when it does): the distance
    /// of its centre outside the surface in the plane and of its bottom beyond the height
    /// tolerance, combined. `None` when it was not seen or the fact cannot be checked.
    pub miss_m: Option<f64>,
    /// The fact's object was matched to nothing perception reported: another view may show
    /// it.
    pub unseen: bool,
}

/// Half extents as (larger in-plane, smaller in-plane, half height): the same for a box turned
/// by any yaw.
fn size_key(shape: &Shape) -> Vector3<f64> {
    match *shape {
        Shape::Cuboid { half_extents: h } => Vector3::new(h.x.max(h.y), h.x.min(h.y), h.z),
        Shape::Cylinder {
            radius,
            half_height,
        } => Vector3::new(radius, radius, half_height),
    }
}

/// A class mismatch counts as this much size difference, m: perception may misclassify a
/// squat cylinder, so it weighs against a match rather than forbidding it.
const CLASS_MISMATCH: f64 = 0.02;

fn match_cost(shape: &Shape, class: ShapeClass, half_extents: [f64; 3]) -> f64 {
    let [a, b, c] = half_extents;
    let seen = Vector3::new(a.max(b), a.min(b), c);
    let same_class = matches!(
        (shape, class),
        (Shape::Cuboid { .. }, ShapeClass::Box)
            | (Shape::Cylinder { .. }, ShapeClass::Cylinder)
            | (_, ShapeClass::Unknown)
    );
    (size_key(shape) - seen).norm() + if same_class { 0.0 } else { CLASS_MISMATCH }
}

/// Checks every goal fact of `scene` against `estimate` (object poses in the robot base frame).
/// Height of the estimate's table plane above the base at the base's xy, m: says which
/// surface perception took for the table.
fn plane_height(estimate: &SceneEstimate) -> f64 {
    let p = &estimate.table;
    if p.normal[2].abs() < 1e-9 {
        return f64::NAN;
    }
    // normal . x = offset at x = (0, 0, z).
    p.offset / p.normal[2]
}

pub fn check_goal(
    scene: &SceneInstance,
    estimate: &SceneEstimate,
    tolerance: &GoalTolerance,
) -> Vec<FactCheck> {
    let seen = estimate.objects();
    // Closest (scenario object, estimate) pairs first; each side used once.
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, o) in scene.objects.iter().enumerate() {
        for (j, e) in seen.iter().enumerate() {
            pairs.push((match_cost(&o.shape, e.shape, e.half_extents), i, j));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut estimate_of = vec![None; scene.objects.len()];
    let mut used = vec![false; seen.len()];
    for (cost, i, j) in pairs {
        if estimate_of[i].is_none() && !used[j] {
            estimate_of[i] = Some((j, cost));
            used[j] = true;
        }
    }

    scene
        .goal
        .iter()
        .map(|fact| {
            let verdict = |satisfied, detail: String| FactCheck {
                fact: fact.to_string(),
                satisfied,
                detail,
                miss_m: None,
                unseen: false,
            };
            let (object, surface) = match (fact.predicate.as_str(), fact.args.as_slice()) {
                ("on", [object, surface]) => (object, surface),
                _ => {
                    return verdict(
                        false,
                        "only `on OBJECT SURFACE` facts can be checked".into(),
                    );
                }
            };
            let Some(index) = scene.objects.iter().position(|o| &o.name == object) else {
                return verdict(
                    false,
                    format!("`{object}` is not an object of the scenario"),
                );
            };
            let Some((j, cost)) = estimate_of[index] else {
                return FactCheck {
                    unseen: true,
                    ..verdict(
                        false,
                        format!(
                            "`{object}` was not seen: perception reported {} object(s), none \
                             left to match it, above a table plane at z = {:.3} m, normal \
                             {:.3?} (estimate {})",
                            seen.len(),
                            plane_height(estimate),
                            estimate.table.normal,
                            estimate.sequence
                        ),
                    )
                };
            };
            let e = &seen[j];
            let centre = scene.robot.base * Point3::from(e.pose.position);
            let bottom = centre.z - scene.objects[index].shape.half_height();
            let place = format!(
                "`{object}` estimated at ({:.3}, {:.3}, {:.3}) m, size match {:.3} m",
                centre.x, centre.y, centre.z, cost
            );
            // (how far the centre is outside the surface in the plane, surface height, name)
            let target = if let Some(table) = scene.table(surface) {
                let local = table.pose.inverse_transform_point(&centre);
                let dx = (local.x.abs() - table.half_extents.x).max(0.0);
                let dy = (local.y.abs() - table.half_extents.y).max(0.0);
                Some((dx.hypot(dy), table.top_z(), format!("`{surface}`'s top")))
            } else if let Some(region) = scene.region(surface) {
                let dx = ((centre.x - region.center.x).abs() - region.half_size.x).max(0.0);
                let dy = ((centre.y - region.center.y).abs() - region.half_size.y).max(0.0);
                Some((dx.hypot(dy), region.center.z, format!("region `{surface}`")))
            } else {
                None
            };
            let Some((outside, height, name)) = target else {
                return verdict(
                    false,
                    format!("`{surface}` is neither a table nor a region"),
                );
            };
            let dz = (bottom - height).abs();
            let satisfied = outside == 0.0 && dz <= tolerance.height;
            FactCheck {
                miss_m: Some(outside.hypot((dz - tolerance.height).max(0.0))),
                ..verdict(
                    satisfied,
                    format!(
                        "{place}: {outside:.3} m outside {name}, bottom {dz:.3} m from its \
                         height {height:.3} m (tolerance {:.3} m)",
                        tolerance.height
                    ),
                )
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use orl_messages::{ObjectEstimate, Pose};

    fn scene(name: &str, seed: u64) -> SceneInstance {
        let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        orl_scenario::Scenario::load(path)
            .unwrap()
            .instantiate(seed)
            .unwrap()
    }

    fn seen(shape: ShapeClass, half_extents: [f64; 3], position: [f64; 3]) -> ObjectEstimate {
        let mut o = ObjectEstimate::default();
        o.shape = shape;
        o.half_extents = half_extents;
        o.confidence = 0.9;
        o.pose = Pose {
            position,
            ..Pose::IDENTITY
        };
        o
    }

    const CUP: [f64; 3] = [0.02, 0.02, 0.03];

    #[test]
    fn a_cup_on_the_high_table_reaches_the_pick_place_goal() {
        let scene = scene("pick-place", 1);
        let top = scene.table("high_table").unwrap().top_z();
        let mut estimate = SceneEstimate::default();
        estimate
            .push_object(seen(ShapeClass::Box, CUP, [0.5, -0.45, top + 0.032]))
            .unwrap();
        let checks = check_goal(&scene, &estimate, &GoalTolerance::default());
        assert_eq!(checks.len(), 1);
        assert!(checks[0].satisfied, "{checks:?}");
        assert_eq!(checks[0].fact, "(on cup high_table)");
    }

    #[test]
    fn a_cup_left_on_the_low_table_fails_and_says_by_how_much() {
        let scene = scene("pick-place", 1);
        let cup = scene.object("cup").unwrap().pose.translation.vector;
        let mut estimate = SceneEstimate::default();
        estimate
            .push_object(seen(ShapeClass::Box, CUP, [cup.x, cup.y, cup.z]))
            .unwrap();
        let checks = check_goal(&scene, &estimate, &GoalTolerance::default());
        assert!(!checks[0].satisfied);
        // The low table's top is 0.25 m below the high table's.
        assert!(
            checks[0]
                .detail
                .contains("bottom 0.250 m from its height 0.400 m"),
            "{checks:?}"
        );
        // Over the low table, outside the high table's footprint in y.
        assert!(!checks[0].detail.contains(" 0.000 m outside"), "{checks:?}");
    }

    #[test]
    fn objects_are_matched_by_size_and_unseen_ones_are_named() {
        let scene = scene("serving", 2);
        let top = scene.table("high_table").unwrap().top_z();
        let plate = scene.object("plate").unwrap();
        let plate_key = size_key(&plate.shape);
        let plate_seen = seen(
            ShapeClass::Unknown,
            [plate_key.x, plate_key.y, plate_key.z],
            [0.5, -0.5, top + plate_key.z],
        );
        let mut estimate = SceneEstimate::default();
        // Only the plate is seen, on the goal table: the plate fact holds, the cup's does not.
        estimate.push_object(plate_seen).unwrap();
        let checks = check_goal(&scene, &estimate, &GoalTolerance::default());
        let by_fact = |f: &str| checks.iter().find(|c| c.fact == f).unwrap();
        assert!(by_fact("(on plate high_table)").satisfied, "{checks:?}");
        let cup = by_fact("(on cup high_table)");
        assert!(!cup.satisfied);
        assert!(cup.detail.contains("`cup` was not seen"), "{cup:?}");
    }

    #[test]
    fn region_goals_need_the_centre_inside_the_region() {
        let scene = scene("retrieve", 0);
        let region = scene.region("goal_region").unwrap();
        let cup = scene.object("cup").unwrap();
        let key = size_key(&cup.shape);
        let z = region.center.z + cup.shape.half_height();
        let inside = [region.center.x, region.center.y, z];
        let outside = [
            region.center.x + region.half_size.x + 0.05,
            region.center.y,
            z,
        ];
        for (position, expected) in [(inside, true), (outside, false)] {
            let mut estimate = SceneEstimate::default();
            estimate
                .push_object(seen(ShapeClass::Unknown, [key.x, key.y, key.z], position))
                .unwrap();
            let checks = check_goal(&scene, &estimate, &GoalTolerance::default());
            assert_eq!(checks[0].satisfied, expected, "{checks:?}");
            if !expected {
                assert!(
                    checks[0].detail.contains("0.050 m outside region"),
                    "{checks:?}"
                );
            }
        }
    }
}
