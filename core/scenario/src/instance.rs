//! One concrete scene drawn from a scenario: every pose, size and friction fixed.

use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::file::{CameraSpec, ObjectRole};

/// A primitive solid in its own frame; cylinders stand along their local z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Shape {
    Cuboid { half_extents: Vector3<f64> },
    Cylinder { radius: f64, half_height: f64 },
}

impl Shape {
    pub fn half_height(&self) -> f64 {
        match *self {
            Shape::Cuboid { half_extents } => half_extents.z,
            Shape::Cylinder { half_height, .. } => half_height,
        }
    }

    /// Radius of the smallest vertical cylinder about the local z axis that holds the shape.
    pub fn footprint_radius(&self) -> f64 {
        match *self {
            Shape::Cuboid { half_extents } => half_extents.xy().norm(),
            Shape::Cylinder { radius, .. } => radius,
        }
    }

    /// Half the width across the local x axis in the table plane (a bar's half-thickness, the
    /// side a tool presents when it lies along x): a box's y half-extent, a cylinder's radius.
    pub fn half_width(&self) -> f64 {
        match *self {
            Shape::Cuboid { half_extents } => half_extents.y,
            Shape::Cylinder { radius, .. } => radius,
        }
    }

    /// Radius of the bounding sphere about the shape's origin.
    pub fn bounding_radius(&self) -> f64 {
        self.footprint_radius().hypot(self.half_height())
    }

    pub fn volume(&self) -> f64 {
        match *self {
            Shape::Cuboid { half_extents } => {
                8.0 * half_extents.x * half_extents.y * half_extents.z
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => std::f64::consts::PI * radius * radius * 2.0 * half_height,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub name: String,
    /// Pose of the box centre.
    pub pose: Isometry3<f64>,
    pub half_extents: Vector3<f64>,
    pub friction: f64,
}

impl Table {
    /// Height of the top surface.
    pub fn top_z(&self) -> f64 {
        self.pose.translation.z + self.half_extents.z
    }

    /// True when the world point's xy lies over the top, `margin` inside its border.
    pub fn covers_xy(&self, x: f64, y: f64, margin: f64) -> bool {
        let local = self
            .pose
            .inverse_transform_point(&Point3::new(x, y, self.pose.translation.z));
        local.x.abs() <= self.half_extents.x - margin
            && local.y.abs() <= self.half_extents.y - margin
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Region {
    pub name: String,
    pub table: String,
    /// Centre of the region on the table top.
    pub center: Point3<f64>,
    pub half_size: Vector2<f64>,
}

impl Region {
    pub fn contains_xy(&self, x: f64, y: f64) -> bool {
        (x - self.center.x).abs() <= self.half_size.x
            && (y - self.center.y).abs() <= self.half_size.y
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Object {
    pub name: String,
    pub role: ObjectRole,
    pub shape: Shape,
    pub mass: f64,
    pub friction: f64,
    /// Table the object rests on at the start.
    pub support: String,
    pub pose: Isometry3<f64>,
}

impl Object {
    /// True when the two objects share a support and their vertical footprint circles
    /// intersect: the placement rule of the scenario's randomisation (conservative for
    /// long shapes such as the bar).
    pub fn footprint_overlaps(&self, other: &Object) -> bool {
        if self.support != other.support {
            return false;
        }
        let d = (self.pose.translation.vector.xy() - other.pose.translation.vector.xy()).norm();
        d < self.shape.footprint_radius() + other.shape.footprint_radius()
    }
}

/// The shape of a calibration target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum TargetShape {
    Sphere { radius: f64 },
}

impl TargetShape {
    /// Radius of the bounding sphere about its centre.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            TargetShape::Sphere { radius } => radius,
        }
    }
}

/// A calibration target fixed on a table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Target {
    pub name: String,
    pub shape: TargetShape,
    /// The table it rests on.
    pub support: String,
    /// Its centre in the world (a sphere's: its radius above the table's top).
    pub centre: Point3<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotInstance {
    pub base: Isometry3<f64>,
    pub home: [f64; 7],
    pub finger: f64,
    pub urdf: Option<std::path::PathBuf>,
}

/// A ground fact of the goal, such as `on cup high_table`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Fact {
    pub predicate: String,
    pub args: Vec<String>,
}

impl std::fmt::Display for Fact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({}", self.predicate)?;
        for a in &self.args {
            write!(f, " {a}")?;
        }
        write!(f, ")")
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneInstance {
    pub scenario: String,
    /// The seed it was drawn from; `None` for the nominal scene of the file.
    pub seed: Option<u64>,
    pub robot: RobotInstance,
    pub camera: CameraSpec,
    pub tables: Vec<Table>,
    pub regions: Vec<Region>,
    pub objects: Vec<Object>,
    /// Calibration targets (none in a task's scenario).
    #[serde(default)]
    pub targets: Vec<Target>,
    pub goal: Vec<Fact>,
}

impl SceneInstance {
    /// The table an object of `shape` centred at `centre` stands on: of the tables under it
    /// (the centre over the top, or within the footprint's radius of it: an object pushed over
    /// a side), the one whose top is nearest the object's bottom, with that gap, m.
    pub fn table_under(&self, centre: &Vector3<f64>, shape: &Shape) -> Option<(&Table, f64)> {
        let bottom = centre.z - shape.half_height();
        self.tables
            .iter()
            .filter(|t| t.covers_xy(centre.x, centre.y, -shape.footprint_radius()))
            .map(|t| (t, (bottom - t.top_z()).abs()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Lowest and highest table top above the robot base, m (the base frame's z, as
    /// perception measures it); `None` without tables.
    pub fn table_tops_above_base(&self) -> Option<[f64; 2]> {
        let base = self.robot.base.translation.z;
        self.tables
            .iter()
            .map(|t| t.top_z() - base)
            .fold(None, |range, z| match range {
                None => Some([z, z]),
                Some([lo, hi]) => Some([lo.min(z), hi.max(z)]),
            })
    }

    pub fn table(&self, name: &str) -> Option<&Table> {
        self.tables.iter().find(|t| t.name == name)
    }

    pub fn region(&self, name: &str) -> Option<&Region> {
        self.regions.iter().find(|r| r.name == name)
    }

    pub fn object(&self, name: &str) -> Option<&Object> {
        self.objects.iter().find(|o| o.name == name)
    }

    pub fn target(&self, name: &str) -> Option<&Target> {
        self.targets.iter().find(|t| t.name == name)
    }
}
