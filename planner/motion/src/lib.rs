//! Geometric motion planning for the Panda: collision checking of the arm's sphere model
//! (and a held object) against the scene's boxes, cylinders and convex hulls, RRT-Connect
//! in joint space with shortcutting, and straight-line TCP approach and retreat paths.
//!
//! It is the geometric core under the planner's manipulation streams: pure functions over
//! plain data (a [`CollisionWorld`] built from a `orl_scenario::SceneInstance`), deterministic
//! for a seed. It must never depend on the simulator, the task planner, IPC or any process.
//!
//! ```
//! use orl_motion::{CollisionOptions, CollisionWorld, RrtOptions, rrt_connect};
//! use orl_robot_model::{HOME, Panda};
//!
//! let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/pick-place.toml");
//! let scene = orl_scenario::Scenario::load(file).unwrap().nominal();
//! let world = CollisionWorld::from_scene(&scene, &Panda::new(), &CollisionOptions::default()).unwrap();
//! assert!(world.is_free(&HOME));
//! let goal = [0.5, 0.3, 0.0, -2.0, 0.0, 2.2, 0.7];
//! let path = rrt_connect(&world, &HOME, &goal, &RrtOptions::default()).unwrap();
//! assert_eq!(path.start(), Some(&HOME));
//! assert_eq!(path.end(), Some(&goal));
//! ```

#![warn(missing_docs)]

pub mod cartesian;
pub mod collision_world;
pub mod geometry;
pub mod joint_path;
mod robot_spheres;
pub mod rrt_connect;
pub mod shortcut;

pub use cartesian::{
    CartesianError, CartesianOptions, LineFrame, TURN_STEP, approach_line, cartesian_line,
    pose_line,
};
pub use collision_world::{
    Body, Clearance, CollisionOptions, CollisionWorld, Contact, FLOOR, HeldObject, Obstacle,
    RestingContact, WorldError,
};
pub use geometry::{Aabb, CollisionShape, ConvexHull, GeometryError};
pub use joint_path::{
    JointPath, MIN_RESOLUTION, SegmentSamples, interpolate, joint_distance, max_joint_difference,
    segment_samples,
};
pub use rrt_connect::{PlanError, PlanStats, RrtOptions, rrt_connect, rrt_connect_with_stats};
pub use shortcut::{ShortcutOptions, shortcut};
