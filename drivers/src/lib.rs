//! Hardware drivers of orl: one trait per capability ([`ArmDriver`], [`GripperDriver`],
//! [`DepthCameraDriver`]) and [`SafeArm`], the safety wrapper every arm backend goes through.
//!
//! The executive talks to these traits only, so a robot and the simulator are interchangeable
//! at this boundary. Backends get a module each beside these: [`sim_client`] (the simulator
//! over iceoryx2), `franka` (the Panda / FR3 and the Franka Hand over franka-rs; cargo
//! feature `franka`); the D435 is a crate of its own, `orl-realsense`, so that it compiles
//! without librealsense2 and changes nothing else. This crate depends on robot_model's limits
//! and on the message types; it must never depend on the planner, the simulator, perception
//! or any process, and nothing here may allocate, lock or print on the 1 kHz path (errors
//! snapshot their log once, when raised).

pub mod arm;
pub mod camera;
pub mod control_log;
#[cfg(feature = "franka")]
pub mod franka;
pub mod gripper;
pub mod safety;
pub mod sim_client;

pub use arm::{ArmCommand, ArmDriver, ArmError, CYCLE_S, StopReason};
pub use camera::{CameraError, DepthCameraDriver};
pub use control_log::{ControlLog, ControlRecord, LOG_CAPACITY};
pub use gripper::{Grasp, GripperDriver, GripperError, GripperState};
pub use safety::{SafeArm, SafetyState, Violation};
