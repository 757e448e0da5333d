//! Grasps of the Franka Hand on boxes and cylinders: top grasps for objects that fit between
//! the fingers, edge grasps for thin objects too wide for them (a plate at a table's edge).
//!
//! Grasps are object-frame TCP poses; whether one works at a given pose (the fingers clear
//! the table only where the plate overhangs) is for the IK and collision streams to decide.
//!
//! The planner's grasp streams and the skills' training cells take the same grasps from here;
//! this crate must never depend on the planner, the simulator or anything learned.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use orl_scenario::Shape;
use serde::{Deserialize, Serialize};

/// How a grasp holds its object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraspKind {
    /// From above, fingers closing across the object.
    Top,
    /// From the side at an overhanging rim, fingers closing across the object's thickness.
    Edge,
}

/// A grasp: where the TCP sits in the object's frame, how wide the fingers close, and how the
/// hand approaches (along the TCP's +z by `approach` metres from the pre-grasp).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    pub kind: GraspKind,
    pub object_to_tcp: Isometry3<f64>,
    /// Total finger opening when closed on the object, m.
    pub width: f64,
    /// Length of the straight approach and retreat, m.
    pub approach: f64,
}

impl Grasp {
    /// World pose of the TCP when grasping an object at `object`.
    pub fn tcp_pose(&self, object: &Isometry3<f64>) -> Isometry3<f64> {
        object * self.object_to_tcp
    }

    /// World pose of the TCP at the start of the approach (and end of the retreat).
    pub fn pregrasp_pose(&self, object: &Isometry3<f64>) -> Isometry3<f64> {
        self.tcp_pose(object) * nalgebra::Translation3::new(0.0, 0.0, -self.approach)
    }
}

/// The hand's geometry and the margins the grasps keep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandGeometry {
    /// Total opening, m.
    pub max_width: f64,
    /// Free room left between each finger and the object when the hand comes down, m.
    pub clearance: f64,
    /// How far below an object's top the TCP goes for a top grasp, at most, m.
    pub top_grasp_depth: f64,
    /// How far the fingertips reach over a rim for an edge grasp, m.
    pub edge_grasp_depth: f64,
    /// Thickest object an edge grasp takes, m.
    pub edge_max_thickness: f64,
    /// Length of the straight approach and retreat, m.
    pub approach: f64,
}

impl Default for HandGeometry {
    fn default() -> Self {
        Self {
            max_width: 0.08,
            clearance: 0.005,
            top_grasp_depth: 0.03,
            edge_grasp_depth: 0.025,
            edge_max_thickness: 0.04,
            approach: 0.1,
        }
    }
}

/// The TCP pointing straight down with its closing axis (y) turned by `yaw` about world z.
pub fn top_down(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI)
}

/// The TCP approaching horizontally along `approach` with its closing axis vertical.
fn horizontal(approach: Vector3<f64>, closing_up: bool) -> UnitQuaternion<f64> {
    let z = approach.normalize();
    let y = if closing_up {
        Vector3::z()
    } else {
        -Vector3::z()
    };
    let x = y.cross(&z);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// The top grasps of `shape` at its centre (both yaws of each closing direction), moved
/// `offset` along its x axis: how a tool is held at a grip point (a bar at its end).
pub fn top_grasps_at(shape: &Shape, hand: &HandGeometry, offset: f64) -> Vec<Grasp> {
    grasps(shape, hand)
        .into_iter()
        .filter(|g| {
            g.kind == GraspKind::Top && g.object_to_tcp.translation.vector.xy().norm() < 1e-9
        })
        .map(|mut g| {
            g.object_to_tcp.translation.vector.x += offset;
            g
        })
        .collect()
}

/// Every grasp of `shape` the hand can make, in a fixed order.
pub fn grasps(shape: &Shape, hand: &HandGeometry) -> Vec<Grasp> {
    let fits = |width: f64| width + 2.0 * hand.clearance <= hand.max_width;
    let top = |x: f64, y: f64, dz: f64, yaw: f64, width: f64| Grasp {
        kind: GraspKind::Top,
        object_to_tcp: Isometry3::from_parts(Translation3::new(x, y, dz), top_down(yaw)),
        width,
        approach: hand.approach,
    };
    let edge = |at: Vector3<f64>, approach: Vector3<f64>, up: bool, width: f64| Grasp {
        kind: GraspKind::Edge,
        object_to_tcp: Isometry3::from_parts(Translation3::from(at), horizontal(approach, up)),
        width,
        approach: hand.approach,
    };
    let mut out = Vec::new();
    let h = shape.half_height();
    let dz = h - hand.top_grasp_depth.min(h);
    match *shape {
        Shape::Cuboid { half_extents: e } => {
            // Closing across y (hand y along the object's y): yaw 0 or pi; across x: +-pi/2.
            for (width, long, yaws) in [
                (2.0 * e.y, e.x, [0.0, PI]),
                (2.0 * e.x, e.y, [FRAC_PI_2, -FRAC_PI_2]),
            ] {
                if !fits(width) {
                    continue;
                }
                let along_x = yaws[0] == 0.0;
                // Long objects (the bar) are also held towards their ends.
                let offsets: &[f64] = if long > 3.0 * width / 2.0 {
                    &[0.0, 1.0, -1.0]
                } else {
                    &[0.0]
                };
                for &k in offsets {
                    let s = k * (long - hand.top_grasp_depth).max(0.0);
                    let (x, y) = if along_x { (s, 0.0) } else { (0.0, s) };
                    for &yaw in &yaws {
                        out.push(top(x, y, dz, yaw, width));
                    }
                }
            }
            if out.is_empty() && 2.0 * e.z <= hand.edge_max_thickness {
                for (axis, half) in [
                    (Vector3::x(), e.x),
                    (-Vector3::x(), e.x),
                    (Vector3::y(), e.y),
                    (-Vector3::y(), e.y),
                ] {
                    for up in [true, false] {
                        let at = axis * (half - hand.edge_grasp_depth).max(0.0);
                        out.push(edge(at, -axis, up, 2.0 * e.z));
                    }
                }
            }
        }
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            if fits(2.0 * radius) {
                for k in 0..8 {
                    out.push(top(0.0, 0.0, dz, k as f64 * FRAC_PI_4, 2.0 * radius));
                }
            } else if 2.0 * half_height <= hand.edge_max_thickness {
                for k in 0..8 {
                    let (s, c) = (k as f64 * FRAC_PI_4).sin_cos();
                    let axis = Vector3::new(c, s, 0.0);
                    for up in [true, false] {
                        let at = axis * (radius - hand.edge_grasp_depth).max(0.0);
                        out.push(edge(at, -axis, up, 2.0 * half_height));
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cup() -> Shape {
        Shape::Cuboid {
            half_extents: Vector3::new(0.02, 0.02, 0.03),
        }
    }

    #[test]
    fn cup_has_top_grasps_pointing_down_at_its_centre() {
        let g = grasps(&cup(), &HandGeometry::default());
        assert_eq!(g.len(), 4);
        for grasp in &g {
            assert_eq!(grasp.kind, GraspKind::Top);
            assert!((grasp.width - 0.04).abs() < 1e-12);
            // Approach (TCP z) points down; the TCP is at the cup's centre (3 cm below its top).
            let z = grasp.object_to_tcp.rotation * Vector3::z();
            assert!((z - (-Vector3::z())).norm() < 1e-12, "{z}");
            assert!(grasp.object_to_tcp.translation.vector.norm() < 1e-12);
            // The pre-grasp is 0.1 m straight above.
            let pre = grasp
                .pregrasp_pose(&Isometry3::identity())
                .translation
                .vector;
            assert!((pre - Vector3::new(0.0, 0.0, 0.1)).norm() < 1e-12, "{pre}");
        }
    }

    #[test]
    fn closing_axis_crosses_the_grasped_width() {
        let shape = Shape::Cuboid {
            half_extents: Vector3::new(0.03, 0.015, 0.05),
        };
        for g in grasps(&shape, &HandGeometry::default()) {
            let closing = g.object_to_tcp.rotation * Vector3::y();
            let across = if (g.width - 0.03).abs() < 1e-12 {
                Vector3::y()
            } else {
                Vector3::x()
            };
            assert!(
                closing.cross(&across).norm() < 1e-9,
                "closing {closing} width {}",
                g.width
            );
        }
    }

    #[test]
    fn bar_is_held_across_its_width_also_near_its_ends() {
        let bar = Shape::Cuboid {
            half_extents: Vector3::new(0.15, 0.02, 0.02),
        };
        let g = grasps(&bar, &HandGeometry::default());
        assert_eq!(g.len(), 6);
        assert!(g.iter().all(|g| (g.width - 0.04).abs() < 1e-12));
        let xs: Vec<f64> = g.iter().map(|g| g.object_to_tcp.translation.x).collect();
        assert!(
            xs.iter().any(|&x| x > 0.1) && xs.iter().any(|&x| x < -0.1),
            "{xs:?}"
        );
    }

    #[test]
    fn plate_too_wide_for_the_hand_gets_sixteen_edge_grasps() {
        let plate = Shape::Cylinder {
            radius: 0.08,
            half_height: 0.015,
        };
        let g = grasps(&plate, &HandGeometry::default());
        assert_eq!(g.len(), 16);
        for grasp in &g {
            assert_eq!(grasp.kind, GraspKind::Edge);
            assert!((grasp.width - 0.03).abs() < 1e-12);
            let p = grasp.object_to_tcp.translation.vector;
            assert!((p.norm() - 0.055).abs() < 1e-12 && p.z == 0.0);
            // Approach horizontal, towards the centre; fingers close vertically.
            let z = grasp.object_to_tcp.rotation * Vector3::z();
            assert!(z.z.abs() < 1e-12 && z.dot(&p) < 0.0);
            let y = grasp.object_to_tcp.rotation * Vector3::y();
            assert!((y.z.abs() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn boxes_too_wide_and_too_thick_have_no_grasp() {
        let crate_box = Shape::Cuboid {
            half_extents: Vector3::new(0.1, 0.1, 0.1),
        };
        assert!(grasps(&crate_box, &HandGeometry::default()).is_empty());
        let wide_box_plate = Shape::Cuboid {
            half_extents: Vector3::new(0.08, 0.07, 0.015),
        };
        let g = grasps(&wide_box_plate, &HandGeometry::default());
        assert_eq!(g.len(), 8);
        assert!(g.iter().all(|g| g.kind == GraspKind::Edge));
    }
}
