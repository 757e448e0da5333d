//! The TOML file format, field for field. Validation lives in `validate.rs`.

use serde::{Deserialize, Serialize};
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScenarioFile {
    pub name: Spanned<String>,
    #[serde(default)]
    pub description: String,
    pub robot: Spanned<RobotSpec>,
    pub camera: Spanned<CameraSpec>,
    pub tables: Vec<Spanned<TableSpec>>,
    #[serde(default)]
    pub regions: Vec<Spanned<RegionSpec>>,
    /// A calibration cell moves nothing: no objects, no goal.
    #[serde(default)]
    pub objects: Vec<Spanned<ObjectSpec>>,
    #[serde(default)]
    pub targets: Vec<Spanned<TargetSpec>>,
    pub goal: Spanned<Vec<Spanned<String>>>,
    #[serde(default)]
    pub randomize: Vec<Spanned<RandomizeSpec>>,
}

/// A rigid pose: position in metres and roll-pitch-yaw (extrinsic x, y, z) in radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    pub position: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl PoseSpec {
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        let [x, y, z] = self.position;
        let [r, p, yaw] = self.rpy;
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(x, y, z),
            nalgebra::UnitQuaternion::from_euler_angles(r, p, yaw),
        )
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Pose of the robot base (link 0) in the world.
    pub base: PoseSpec,
    /// Home joint configuration, rad.
    pub home: [f64; 7],
    /// Opening of each finger at home, m (0 to 0.04).
    pub finger: f64,
    /// Optional URDF of the lab's own arm description, relative to the scenario file.
    #[serde(default)]
    pub urdf: Option<String>,
}

/// The in-hand depth camera: where it sits on the hand and its depth stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Pose of the optical frame (x right, y down, z forward) in the hand frame.
    pub mount: PoseSpec,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// No return nearer than this, m.
    pub min_depth: f64,
    /// No return farther than this, m.
    pub max_depth: f64,
    /// Metres per Z16 count.
    pub depth_unit: f64,
    /// Stereo baseline, m, and subpixel accuracy, px: RMS error = Z^2 * subpixel / (fx * baseline).
    pub baseline: f64,
    pub subpixel: f64,
    /// Share of pixels that return nothing at random.
    #[serde(default)]
    pub dropout: f64,
}

/// A table: a fixed box. `size` is the full extent, `center` its centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSpec {
    pub name: String,
    pub size: [f64; 3],
    pub center: [f64; 3],
    #[serde(default)]
    pub yaw: f64,
    pub friction: f64,
}

/// A rectangular region on a table's top, axis-aligned in the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    pub name: String,
    pub on: String,
    pub center: [f64; 2],
    pub size: [f64; 2],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectRole {
    /// Something the goal moves.
    #[default]
    Object,
    /// A tool the robot may use, such as the bar of Retrieve.
    Tool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    Box,
    Cylinder,
}

/// `{ type = "box", half_extents = [..] }` or `{ type = "cylinder", radius = .., height = .. }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeSpec {
    Box { half_extents: [f64; 3] },
    Cylinder { radius: f64, height: f64 },
}

/// A movable body resting on a table: its xy and yaw in the world, z from the support's top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    pub name: String,
    #[serde(default)]
    pub role: ObjectRole,
    pub shape: ShapeSpec,
    pub mass: f64,
    pub friction: f64,
    pub on: String,
    pub xy: [f64; 2],
    #[serde(default)]
    pub yaw: f64,
}

/// Ranges drawn per seed for one object or table. Every range is `[low, high]`, uniform.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomizeSpec {
    #[serde(default)]
    pub object: Option<String>,
    #[serde(default)]
    pub table: Option<String>,
    #[serde(default)]
    pub x: Option<[f64; 2]>,
    #[serde(default)]
    pub y: Option<[f64; 2]>,
    /// Polar placement about the robot base, instead of x and y: distance and angle.
    #[serde(default)]
    pub radius: Option<[f64; 2]>,
    #[serde(default)]
    pub angle: Option<[f64; 2]>,
    #[serde(default)]
    pub yaw: Option<[f64; 2]>,
    /// Gaussian yaw noise N(0, sigma), rad (for a table's edge).
    #[serde(default)]
    pub yaw_sigma: Option<f64>,
    /// Shape drawn uniformly from these kinds; the height is kept.
    #[serde(default)]
    pub shape: Option<Vec<ShapeKind>>,
    /// Half extent in the table plane: a box's x and y half extents (each drawn), a cylinder's radius.
    #[serde(default)]
    pub half_extent_xy: Option<[f64; 2]>,
    #[serde(default)]
    pub friction: Option<[f64; 2]>,
}

/// The shape of a calibration target: `{ type = "sphere", radius = .. }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetShapeSpec {
    Sphere { radius: f64 },
}

/// A calibration target fixed on a table (glued: nothing moves it), seen by the camera and
/// avoided by every motion, but no object of the task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    pub name: String,
    pub shape: TargetShapeSpec,
    pub on: String,
    /// Where it rests, world x and y, m. On the lab robot: where it was put, roughly (a hint
    /// for the viewpoints; the calibration measures it).
    pub xy: [f64; 2],
}
