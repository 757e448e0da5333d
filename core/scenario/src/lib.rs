//! Scenario files: the tables, regions, objects, bar tool, robot, in-hand camera, goal and
//! randomisation ranges of one manipulation problem, read from TOML and validated.
//!
//! A [`Scenario`] is the validated file; [`Scenario::instantiate`] draws one concrete
//! [`SceneInstance`] from a seed, which the simulator, the planner and the skills all build
//! from. A malformed file is refused with its path, line and the field at fault. An
//! [`Overlay`] (what `orl calibrate table` measured) lays measured tables over a file.
//! This crate is plain data: it must never depend on the simulator, planner or IPC.

mod error;
mod file;
mod instance;
mod overlay;
mod randomization;
mod validate;

pub use error::ScenarioError;
pub use file::{
    CameraSpec, ObjectRole, ObjectSpec, PoseSpec, RandomizeSpec, RegionSpec, RobotSpec, ShapeKind,
    ShapeSpec, TableSpec, TargetShapeSpec, TargetSpec,
};
pub use instance::{
    Fact, Object, Region, RobotInstance, SceneInstance, Shape, Table, Target, TargetShape,
};
pub use overlay::{MeasuredEdge, MeasuredTable, Overlay, OverlayFile, SIDES, TableOverlay};
pub use validate::Scenario;
