//! The Panda's reach along an effector's line: which TCP poses have an IK solution within
//! the joint limits. The arm mode chooses its grasp of the bar with it; the
//! [`ExecutionMode::KinematicInReach`](crate::ExecutionMode::KinematicInReach) mode refuses
//! what the arm could not follow.

use nalgebra::{Isometry3, Translation3, Vector3};
use orl_robot_model::{IkOptions, JointVector, Panda};
use orl_scenario::SceneInstance;

use crate::arm_cell::ExecutionFailure;
use crate::env::EnvError;

/// Spacing of the checked TCP poses along a line, m and rad: the reachable set at the hand's
/// height is an annulus about the base (0.24 m to 0.80 m for a top-down TCP 0.19 m up, at
/// any hand yaw: `robot_model`'s `top_down_reach` example), so a line whose samples are all
/// inside leaves it by no more than a millimetre between them.
const LINE_STEP: f64 = 0.02;
const TURN_STEP: f64 = 0.1;

/// The arm's kinematics in the world frame of a scene.
pub(crate) struct HandReach {
    panda: Panda,
    base: Isometry3<f64>,
    home: JointVector,
    options: IkOptions,
}

impl HandReach {
    /// The scene's robot: its URDF when it names one (refused with the file's error), the
    /// Panda of `robot_model` otherwise.
    pub fn new(scene: &SceneInstance) -> Result<Self, EnvError> {
        let panda = match &scene.robot.urdf {
            Some(path) => Panda::from_urdf_file(path).map_err(|e| EnvError::Scene {
                scenario: scene.scenario.clone(),
                message: format!("robot URDF {}: {e}", path.display()),
            })?,
            None => Panda::new(),
        };
        Ok(Self {
            panda,
            base: scene.robot.base,
            home: scene.robot.home,
            // Unreachable targets are common here (the analytic sweep alone finds 99.993 %
            // of reachable targets).
            options: IkOptions::analytic_near(scene.robot.home, 1),
        })
    }

    /// World pose of the TCP at the home configuration.
    pub fn home_tcp(&self) -> Isometry3<f64> {
        self.base * self.panda.tcp_pose(&self.home)
    }

    /// Whether the TCP can be at `tcp` (world frame).
    pub fn reaches(&self, tcp: &Isometry3<f64>) -> bool {
        self.panda
            .inverse_kinematics(&(self.base.inverse() * tcp), &self.options)
            .is_ok()
    }

    /// Whether the TCP can follow the straight line from `start` to `end` (translation
    /// interpolated, rotation slerped), checked every [`LINE_STEP`] / [`TURN_STEP`]; the
    /// error names the first pose it cannot.
    pub fn follows(
        &self,
        start: &Isometry3<f64>,
        end: &Isometry3<f64>,
    ) -> Result<(), ExecutionFailure> {
        let distance = (end.translation.vector - start.translation.vector).norm();
        let turn = start.rotation.angle_to(&end.rotation);
        let samples = ((distance / LINE_STEP).max(turn / TURN_STEP).ceil() as usize).max(1);
        for k in 0..=samples {
            let s = k as f64 / samples as f64;
            let pose = Isometry3::from_parts(
                Translation3::from(start.translation.vector.lerp(&end.translation.vector, s)),
                start.rotation.slerp(&end.rotation, s),
            );
            if !self.reaches(&pose) {
                return Err(out_of_reach(&pose.translation.vector));
            }
        }
        Ok(())
    }

    /// Whether the TCP can follow the straight lines between consecutive `poses`
    /// ([`Self::follows`] each); the error names the first pose it cannot.
    pub fn follows_path(&self, poses: &[Isometry3<f64>]) -> Result<(), ExecutionFailure> {
        poses
            .windows(2)
            .try_for_each(|w| self.follows(&w[0], &w[1]))
    }
}

pub(crate) fn out_of_reach(at: &Vector3<f64>) -> ExecutionFailure {
    format!(
        "TCP pose at [{:.3}, {:.3}, {:.3}] out of the arm's reach",
        at.x, at.y, at.z
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use std::f64::consts::PI;

    fn top_down(x: f64, y: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, 0.19),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
        )
    }

    fn reach() -> HandReach {
        let scenario = orl_scenario::Scenario::load(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../scenarios/retrieve-released.toml"),
        )
        .expect("retrieve scenario");
        HandReach::new(&scenario.nominal()).expect("the Panda")
    }

    #[test]
    fn a_line_is_followed_only_while_inside_the_reach() {
        let r = reach();
        assert!(r.reaches(&top_down(0.6, 0.0)));
        assert!(!r.reaches(&top_down(0.9, 0.0)));
        r.follows(&top_down(0.5, -0.2), &top_down(0.7, 0.2))
            .expect("inside");
        let err = r
            .follows(&top_down(0.6, 0.0), &top_down(1.0, 0.0))
            .unwrap_err();
        // The first sample beyond the 0.80 m reach.
        assert!(err.contains("[0.8"), "{err}");
    }
}
