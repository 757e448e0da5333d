//! The simulated Franka Hand: two fingers that move at a set speed, and grasping that holds
//! an object by a fixed joint once both fingers rest on it.

use serde::{Deserialize, Serialize};

/// A command to the hand, as `franka::Gripper` takes them. Widths are the total opening.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum GripperCommand {
    /// Move the fingers to `width`, releasing whatever is held.
    Move { width: f64, speed: f64 },
    /// Close until both fingers rest on a body, which is then held, or until they meet.
    /// `width` is the object's expected width: the caller checks the final opening against it.
    Grasp { width: f64, speed: f64, force: f64 },
}

/// What the last grasp did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum GraspOutcome {
    /// Still closing.
    Closing,
    /// Both fingers rest on this body, which now moves with the hand.
    Holding { body: String, width: f64 },
    /// The fingers closed fully without closing on anything.
    ClosedOnNothing { width: f64 },
    /// A finger pressed on this body, which did not give way (held against something, or
    /// the finger came down on it), and the hand stopped there holding nothing, as the Franka
    /// Hand stops at its grasp force.
    Blocked { body: String, width: f64 },
    /// The hold was released by a move command.
    Released { body: String },
}

/// Consecutive cycles both fingers must touch the same body before it counts as grasped:
/// one touch can be a bounce, a few milliseconds of it is a stable contact.
pub const STABLE_CONTACT_CYCLES: u32 = 3;

/// Gap (m) below which a finger pad counts as touching.
pub const TOUCH_DISTANCE: f32 = 5e-4;

/// Depth (m) a finger pad may press into a body while closing. A pad pushing a free body
/// along sits within rapier's allowed penetration (1 mm) of it; deeper, the body is not giving
/// way, and a kinematic pad, unlike the Franka Hand's force-limited fingers, would drive on
/// into it: a hold narrower than the body, and an impulse that throws the body out when the
/// hand reopens.
pub const PAD_PRESS_DEPTH: f32 = 2e-3;

/// Consecutive cycles a pad presses deeper than [`PAD_PRESS_DEPTH`] before the grasp stops:
/// a body that was only slow to start moving gets a few tens of milliseconds to give way.
pub const BLOCKED_CYCLES: u32 = 30;

/// Finger pad in the finger frame: its inner face lies on the frame's y = 0 plane.
pub const FINGER_PAD_HALF_EXTENTS: [f64; 3] = [0.01, 0.005, 0.025];
pub const FINGER_PAD_CENTER: [f64; 3] = [0.0, 0.005, 0.028];

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum GripperMode {
    Idle,
    Moving { target: f64, speed: f64 },
    Closing { target: f64, speed: f64 },
    Holding { body: usize },
}

#[derive(Debug, Clone)]
pub(crate) struct GripperState {
    /// Each finger's distance from the hand's centre plane, m.
    pub finger: f64,
    pub mode: GripperMode,
    pub outcome: Option<GraspOutcome>,
    /// Body both fingers have touched, and for how many cycles.
    pub touching: Option<(usize, u32)>,
    /// Cycles a pad has pressed into a body that does not give way.
    pub blocked: u32,
    pub joint: Option<rapier3d::dynamics::ImpulseJointHandle>,
}

impl GripperState {
    pub fn new(finger: f64) -> Self {
        Self {
            finger,
            mode: GripperMode::Idle,
            outcome: None,
            touching: None,
            blocked: 0,
            joint: None,
        }
    }

    pub fn width(&self) -> f64 {
        2.0 * self.finger
    }

    /// Moves the fingers one cycle towards `target_width`; true once there.
    pub fn approach(&mut self, target_width: f64, speed: f64, dt: f64) -> bool {
        let target = 0.5 * target_width;
        // `speed` is the rate of the total opening, as for `franka::Gripper`.
        let step = 0.5 * speed * dt;
        let delta = target - self.finger;
        if delta.abs() <= step {
            self.finger = target;
            true
        } else {
            self.finger += step.copysign(delta);
            false
        }
    }
}
