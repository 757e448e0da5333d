//! Shape distances against hand-computed cases.

use nalgebra::{Isometry3, Point3, Vector3};
use orl_motion::{CollisionShape, GeometryError};

fn unit_box() -> CollisionShape {
    // A 0.2 x 0.4 x 0.6 box.
    CollisionShape::cuboid(Vector3::new(0.1, 0.2, 0.3)).unwrap()
}

#[test]
fn sphere_touching_a_box_face_edge_and_corner() {
    let b = unit_box();
    // Face: 0.05 above the top face.
    let face = Point3::new(0.0, 0.0, 0.35);
    assert!((b.signed_distance(&face) - 0.05).abs() < 1e-12);
    assert!(b.overlaps_sphere(&face, 0.051));
    assert!(!b.overlaps_sphere(&face, 0.049));
    // Edge along z at (0.1, 0.2): 0.03 out along x and 0.04 along y -> 0.05.
    let edge = Point3::new(0.13, 0.24, 0.0);
    assert!((b.signed_distance(&edge) - 0.05).abs() < 1e-12);
    assert!(b.overlaps_sphere(&edge, 0.0501));
    assert!(!b.overlaps_sphere(&edge, 0.0499));
    // Corner (0.1, 0.2, 0.3) with offset (0.02, 0.03, 0.06): distance 0.07.
    let corner = Point3::new(0.12, -0.23, 0.36);
    assert!((b.signed_distance(&corner) - 0.07).abs() < 1e-12);
    assert!(b.overlaps_sphere(&corner, 0.0701));
    assert!(!b.overlaps_sphere(&corner, 0.0699));
    // Inside: 0.02 from the +x face, the nearest.
    let inside = Point3::new(0.08, 0.0, 0.0);
    assert!((b.signed_distance(&inside) + 0.02).abs() < 1e-12);
    assert!(b.overlaps_sphere(&inside, 1e-6));
}

#[test]
fn sphere_touching_a_cylinder_side_cap_and_rim() {
    let c = CollisionShape::cylinder(0.08, 0.015).unwrap();
    // Side: radial distance 0.1 at mid height -> 0.02 out.
    let side = Point3::new(0.06, 0.08, 0.0);
    assert!((c.signed_distance(&side) - 0.02).abs() < 1e-12);
    assert!(c.overlaps_sphere(&side, 0.0201));
    assert!(!c.overlaps_sphere(&side, 0.0199));
    // Cap: 0.025 above the top at radius 0.05.
    let cap = Point3::new(0.05, 0.0, 0.04);
    assert!((c.signed_distance(&cap) - 0.025).abs() < 1e-12);
    assert!(c.overlaps_sphere(&cap, 0.0251));
    assert!(!c.overlaps_sphere(&cap, 0.0249));
    // Rim: 0.03 out radially and 0.04 above -> 0.05.
    let rim = Point3::new(0.0, -0.11, -0.055);
    assert!((c.signed_distance(&rim) - 0.05).abs() < 1e-12);
    assert!(c.overlaps_sphere(&rim, 0.0501));
    assert!(!c.overlaps_sphere(&rim, 0.0499));
    // Inside: 0.005 below the top cap, 0.03 from the side.
    let inside = Point3::new(0.05, 0.0, 0.01);
    assert!((c.signed_distance(&inside) + 0.005).abs() < 1e-12);
}

#[test]
fn convex_hull_of_box_corners_matches_the_box() {
    let half = Vector3::new(0.1, 0.2, 0.3);
    let mut corners = Vec::new();
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                corners.push(Point3::new(sx * half.x, sy * half.y, sz * half.z));
            }
        }
    }
    // An interior point must not change the hull.
    corners.push(Point3::new(0.01, 0.02, 0.03));
    let hull = CollisionShape::convex_hull(&corners).unwrap();
    let b = CollisionShape::cuboid(half).unwrap();
    for p in [
        Point3::new(0.0, 0.0, 0.35),
        Point3::new(0.13, 0.24, 0.0),
        Point3::new(0.12, -0.23, 0.36),
        Point3::new(0.08, 0.0, 0.0),
        Point3::new(-0.5, 0.4, -0.2),
    ] {
        // parry3d works in f32.
        assert!(
            (hull.signed_distance(&p) - b.signed_distance(&p)).abs() < 1e-5,
            "{p:?}: hull {} box {}",
            hull.signed_distance(&p),
            b.signed_distance(&p)
        );
        for reach in [0.01, 0.049, 0.051, 0.0699, 0.0701] {
            let d = b.signed_distance(&p);
            if (d - reach).abs() > 1e-4 {
                assert_eq!(hull.overlaps_sphere(&p, reach), d < reach, "{p:?} {reach}");
            }
        }
    }
    assert!((hull.bounding_radius() - half.norm()).abs() < 1e-6);
}

#[test]
fn degenerate_and_malformed_shapes_are_refused() {
    let flat = [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
        Point3::new(1.0, 1.0, 0.0),
    ];
    assert!(matches!(
        CollisionShape::convex_hull(&flat),
        Err(GeometryError::DegenerateHull { points: 4 })
    ));
    assert!(matches!(
        CollisionShape::convex_hull(&flat[..3]),
        Err(GeometryError::DegenerateHull { points: 3 })
    ));
    let bad = [Point3::new(0.0, f64::NAN, 0.0)];
    assert!(matches!(
        CollisionShape::convex_hull(&bad),
        Err(GeometryError::NonFinitePoint { index: 0, .. })
    ));
    let err = CollisionShape::cylinder(-0.1, 0.1).unwrap_err();
    assert_eq!(
        err.to_string(),
        "shape dimension `radius` = -0.1 must be finite and > 0"
    );
    assert!(CollisionShape::cuboid(Vector3::new(0.1, 0.0, 0.1)).is_err());
}

#[test]
fn shape_to_shape_distance_and_bounds() {
    let cup = CollisionShape::cuboid(Vector3::new(0.02, 0.02, 0.03)).unwrap();
    let table = CollisionShape::cuboid(Vector3::new(0.5, 0.25, 0.075)).unwrap();
    let table_pose = Isometry3::translation(0.75, 0.0, 0.075);
    // Cup bottom 0.01 above the table top (0.15).
    let above = Isometry3::translation(0.6, 0.0, 0.19);
    assert!((cup.distance_to(&above, &table, &table_pose) - 0.01).abs() < 1e-5);
    assert!(cup.within(&above, &table, &table_pose, 0.0101));
    assert!(!cup.within(&above, &table, &table_pose, 0.0099));
    // 0.01 into it.
    let sunk = Isometry3::translation(0.6, 0.0, 0.17);
    assert!((cup.distance_to(&sunk, &table, &table_pose) + 0.01).abs() < 1e-5);
    assert!(cup.within(&sunk, &table, &table_pose, 0.0));
    // A plate lying on the table: cylinder along z, 0.005 above.
    let plate = CollisionShape::cylinder(0.08, 0.015).unwrap();
    let plate_pose = Isometry3::translation(0.55, 0.1, 0.17);
    assert!((plate.distance_to(&plate_pose, &table, &table_pose) - 0.005).abs() < 1e-5);
    let aabb = plate.aabb(&plate_pose);
    assert!((aabb.min - Point3::new(0.47, 0.02, 0.155)).norm() < 1e-12);
    assert!((aabb.max - Point3::new(0.63, 0.18, 0.185)).norm() < 1e-12);
}
