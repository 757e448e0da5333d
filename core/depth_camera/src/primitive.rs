//! Shapes the depth camera can see.

use nalgebra::{Isometry3, Vector3};

use super::error::DepthCameraError;

/// A convex solid in its own frame, centred on the origin.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Primitive {
    /// Axis-aligned box with the given half extents.
    Cuboid { half_extents: Vector3<f64> },
    /// Solid cylinder with flat caps; axis = local z, spanning `[-half_height, half_height]`.
    Cylinder { radius: f64, half_height: f64 },
    /// Segment from `-half_height` to `half_height` on local z, swept by a ball of `radius`.
    Capsule { radius: f64, half_height: f64 },
    /// Ball.
    Sphere { radius: f64 },
}

impl From<&orl_scenario::Shape> for Primitive {
    fn from(shape: &orl_scenario::Shape) -> Self {
        match *shape {
            orl_scenario::Shape::Cuboid { half_extents } => Primitive::Cuboid { half_extents },
            orl_scenario::Shape::Cylinder {
                radius,
                half_height,
            } => Primitive::Cylinder {
                radius,
                half_height,
            },
        }
    }
}

impl Primitive {
    /// Radius of the smallest origin-centred ball enclosing the shape.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Primitive::Cuboid { half_extents } => half_extents.norm(),
            Primitive::Cylinder {
                radius,
                half_height,
            } => radius.hypot(half_height),
            Primitive::Capsule {
                radius,
                half_height,
            } => radius + half_height,
            Primitive::Sphere { radius } => radius,
        }
    }

    /// Whether a point given in the shape's frame lies inside or on the surface.
    pub fn contains_local_point(&self, p: &Vector3<f64>) -> bool {
        match *self {
            Primitive::Cuboid { half_extents } => {
                p.x.abs() <= half_extents.x
                    && p.y.abs() <= half_extents.y
                    && p.z.abs() <= half_extents.z
            }
            Primitive::Cylinder {
                radius,
                half_height,
            } => p.x * p.x + p.y * p.y <= radius * radius && p.z.abs() <= half_height,
            Primitive::Capsule {
                radius,
                half_height,
            } => {
                let dz = p.z - p.z.clamp(-half_height, half_height);
                p.x * p.x + p.y * p.y + dz * dz <= radius * radius
            }
            Primitive::Sphere { radius } => p.norm_squared() <= radius * radius,
        }
    }
}

/// One solid of the scene as the camera sees it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RenderShape {
    /// World pose of the shape's frame.
    pub pose: Isometry3<f64>,
    pub primitive: Primitive,
    /// Body id written to the label image; 0 means "no label".
    pub label: u16,
}

impl RenderShape {
    /// Checks that every size is finite and positive (zero allowed for capsule/cylinder
    /// half height and cuboid extents of a flat plate).
    pub fn validate(&self) -> Result<(), DepthCameraError> {
        let bad = |field, value, reason| {
            Err(DepthCameraError::InvalidShape {
                label: self.label,
                field,
                value,
                reason,
            })
        };
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        match self.primitive {
            Primitive::Cuboid { half_extents } => {
                for (field, v) in [
                    ("half_extents.x", half_extents.x),
                    ("half_extents.y", half_extents.y),
                    ("half_extents.z", half_extents.z),
                ] {
                    if !non_negative(v) {
                        return bad(field, v, "must be finite and >= 0");
                    }
                }
            }
            Primitive::Cylinder {
                radius,
                half_height,
            }
            | Primitive::Capsule {
                radius,
                half_height,
            } => {
                if !positive(radius) {
                    return bad("radius", radius, "must be finite and > 0");
                }
                if !non_negative(half_height) {
                    return bad("half_height", half_height, "must be finite and >= 0");
                }
            }
            Primitive::Sphere { radius } => {
                if !positive(radius) {
                    return bad("radius", radius, "must be finite and > 0");
                }
            }
        }
        let t = self.pose.translation.vector;
        let q = self.pose.rotation.coords;
        if !(t.iter().all(|v| v.is_finite()) && q.iter().all(|v| v.is_finite())) {
            return bad("pose", f64::NAN, "pose must be finite");
        }
        Ok(())
    }
}

/// A scene's tables and objects as the camera sees them, labelled 1.. in that order (tables,
/// then objects); each object where `pose_of` puts it, or where the scene has it when
/// `pose_of` gives nothing (the robot is not part of it).
pub fn scene_shapes(
    scene: &orl_scenario::SceneInstance,
    pose_of: impl Fn(&str) -> Option<Isometry3<f64>>,
) -> Vec<RenderShape> {
    let tables = scene.tables.iter().map(|t| {
        (
            t.pose,
            Primitive::Cuboid {
                half_extents: t.half_extents,
            },
        )
    });
    let objects = scene.objects.iter().map(|o| {
        (
            pose_of(&o.name).unwrap_or(o.pose),
            Primitive::from(&o.shape),
        )
    });
    tables
        .chain(objects)
        .enumerate()
        .map(|(i, (pose, primitive))| RenderShape {
            pose,
            primitive,
            label: (i + 1) as u16,
        })
        .collect()
}
