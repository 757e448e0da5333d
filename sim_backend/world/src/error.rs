use std::path::PathBuf;

use orl_robot_model::DOF;

/// Why the simulator refused to build a world or to take a command.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("robot description {path}: {message}")]
    RobotModel { path: PathBuf, message: String },
    #[error("scene: {0}")]
    Scene(String),
    #[error("camera: {0}")]
    Camera(#[from] crate::depth_camera::DepthCameraError),
    #[error("arm command refused: the arm is stopped after a reflex ({0}); call recover() first")]
    ArmStopped(ArmFault),
    #[error("arm command refused: joint {joint} value {value} is not finite")]
    NotFinite { joint: usize, value: f64 },
    #[error("gripper width {width} m outside [0, {max}] m")]
    GripperWidth { width: f64, max: f64 },
    #[error("no body named `{0}`")]
    UnknownBody(String),
    #[error("no object named `{name}` in the scene (its objects: {})", .known.join(", "))]
    UnknownObject { name: String, known: Vec<String> },
    #[error("`{0}` is held in the hand; open the gripper before displacing it")]
    ObjectHeld(String),
    #[error("displacement of `{object}` is not finite: offset {offset:?} m, yaw {yaw} rad")]
    DisplacementNotFinite {
        object: String,
        offset: [f64; 3],
        yaw: f64,
    },
    #[error(
        "`{object}` displaced to ({:.3}, {:.3}, {:.3}) would overlap `{other}`, even lifted \
         {:.0} mm",
        .at[0], .at[1], .at[2], .max_lift * 1e3
    )]
    DisplacedIntoBody {
        object: String,
        at: [f64; 3],
        other: String,
        max_lift: f64,
    },
    #[error("cannot write {path}: {message}")]
    Output { path: PathBuf, message: String },
}

/// Which derivative of the commanded motion broke its limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitKind {
    Position,
    Velocity,
    Acceleration,
    Jerk,
}

/// A joint-limit reflex, as the Franka raises it: the motion is aborted and the arm held.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ArmFault {
    /// 0-based joint index.
    pub joint: usize,
    pub kind: LimitKind,
    pub value: f64,
    pub limit: f64,
    /// Simulation step at which it happened.
    pub step: u64,
}

impl std::fmt::Display for ArmFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "joint {} {:?} {:.6} beyond limit {:.6} at step {}",
            self.joint + 1,
            self.kind,
            self.value,
            self.limit,
            self.step
        )
    }
}

const _: () = assert!(DOF == 7);
