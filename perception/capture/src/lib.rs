//! orl-camera: captures depth frames from the camera backend (the D435, or orl-sim's simulated
//! one) and publishes them on `orl/depth_frame`, each stamped with the camera's pose at capture.
//!
//! On the simulator the pose is the one the frame was rendered from; on hardware it is forward
//! kinematics of the arm state measured nearest the capture time composed with the hand-eye
//! transform ([`camera_pose`]). Each frame is written once, by the driver, straight into a loaned
//! shared-memory sample (with `--delay-frames-ms`, into the delay queue and copied out when
//! due). Faults for hardware-in-the-loop suites are injected after capture and before
//! publication ([`fault`]), whatever the backend. This crate owns the camera driver only: it must
//! never depend on the simulator itself, perception or the planner.

pub mod camera_pose;
pub mod fault;
pub mod server;
pub mod state_history;

pub use camera_pose::{
    HandEyeError, HandEyeFile, camera_pose, load_hand_eye, parse_hand_eye, pose_message,
};
pub use fault::{DelayQueue, FaultConfig, FaultError, FaultInjector, Injected, NoiseBursts};
pub use server::{
    Backend, CameraConfig, CameraServerError, CaptureDevice, CaptureSummary, PoseSource, serve,
};
pub use state_history::StateHistory;
