//! The continuous values the streams produce; they travel through the planner as
//! `planner::stream::Value::Custom`.

use nalgebra::Isometry3;
use robot_model::JointVector;
use serde::{Deserialize, Serialize};

/// A world pose of an object's centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObjectPose(pub Isometry3<f64>);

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

/// A configuration of the arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Configuration(pub JointVector);

/// What a trajectory carries, for collision tests against other objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Carrying {
    Nothing,
    Object { name: String, grasp: Grasp },
}

/// A joint path, geometric (untimed): the executive time-parameterises it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub path: Vec<JointVector>,
    pub carrying: Carrying,
}
