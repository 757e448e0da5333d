//! The safety wrapper every arm backend goes through.

pub mod envelope;
pub mod motion;
mod safe_arm;
pub mod stopping;
pub mod violation;

#[cfg(test)]
mod kinematic_arm;
#[cfg(test)]
mod tests;

pub use envelope::{JointEnvelope, NUMERICAL_MARGIN};
pub use motion::JointMotion;
pub use safe_arm::{SafeArm, SafetyState};
pub use violation::{LimitKind, Violation};
