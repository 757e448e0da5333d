//! The simulator's true camera mount, off the scenario's nominal one by an offset the
//! scenario does not say: what a hand-eye calibration in simulation has to find.

use std::str::FromStr;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// A displacement of the camera on the hand: its optical frame moved by `translation` (m,
/// hand frame) and turned by `rpy` (rad, extrinsic x-y-z about the optical frame's own
/// axes, as a scenario's `rpy`), so that the two parts read independently.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MountOffset {
    pub translation: [f64; 3],
    pub rpy: [f64; 3],
}

impl MountOffset {
    /// The mount `nominal` displaced by this offset.
    pub fn apply(&self, nominal: &Isometry3<f64>) -> Isometry3<f64> {
        let [x, y, z] = self.translation;
        let [r, p, w] = self.rpy;
        Translation3::from(Vector3::new(x, y, z))
            * nominal
            * UnitQuaternion::from_euler_angles(r, p, w)
    }
}

impl FromStr for MountOffset {
    type Err = String;

    /// `x,y,z,roll,pitch,yaw` in m and rad.
    fn from_str(text: &str) -> Result<Self, String> {
        let values: Vec<f64> = text
            .split(',')
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .map_err(|e| format!("{v:?} is not a number ({e})"))
            })
            .collect::<Result<_, _>>()?;
        let [x, y, z, r, p, w] = values[..] else {
            return Err(format!(
                "{text:?}: give six numbers x,y,z,roll,pitch,yaw (m, rad), got {}",
                values.len()
            ));
        };
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(format!("{text:?}: {v} is not finite"));
        }
        Ok(Self {
            translation: [x, y, z],
            rpy: [r, p, w],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_offset_moves_the_position_in_the_hand_frame_and_turns_about_the_camera() {
        let nominal = Isometry3::new(Vector3::new(0.06, 0.0, 0.04), Vector3::new(0.0, 0.0, 0.3));
        let o: MountOffset = "0.1, 0, -0.002, 0, 0.01, 0".parse().unwrap();
        let truth = o.apply(&nominal);
        let d = truth.translation.vector - nominal.translation.vector;
        assert!((d - Vector3::new(0.1, 0.0, -0.002)).norm() < 1e-15);
        let turn = nominal.rotation.inverse() * truth.rotation;
        assert!((turn.angle() - 0.01).abs() < 1e-12);
        assert!((turn.axis().unwrap().into_inner() - Vector3::y()).norm() < 1e-9);
        for bad in ["1,2,3", "a,0,0,0,0,0", "0,0,0,0,0,inf", "0,0,0,0,0,0,0"] {
            assert!(bad.parse::<MountOffset>().is_err(), "{bad}");
        }
    }
}
