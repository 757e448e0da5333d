//! Perception: one depth frame of the in-hand D435 to what the planner and the skills need to
//! know about the table scene, for objects whose model is unknown (ORL-TAMP, "Real-World
//! Experiments").
//!
//! The frame becomes a base-frame point cloud; a voxel grid of it gives the table plane by
//! seeded RANSAC and a least-squares refit; the plane's inliers give the table outline and,
//! where the table really ends (not where the view or an occluder cuts it), its straight
//! edges, each then re-measured to the pixel in the image. Points above the plane are
//! clustered into objects (a cluster no single primitive explains is split where its
//! footprint has necks: touching objects), each fitted with a convex hull, a box or cylinder
//! with pose and size, and a confidence; a cluster that shows no top face is a wall seen from
//! the side, not an object. A tracker keeps object ids across frames. A sphere of known
//! radius is found in a cloud for the hand-eye calibration ([`fit_sphere`]). Everything is
//! deterministic in the frame and the configuration.
//!
//! This crate must never depend on the simulator, the planner or IPC transport: it reads a
//! borrowed depth image and writes plain data (or a `orl_messages::SceneEstimate`), so the
//! `orl-perception` process and offline tests drive it alike.

mod config;
mod debug_image;
mod depth_view;
mod edge_refine;
mod error;
mod footprint;
mod footprint_split;
mod object_clusters;
mod object_fit;
mod pipeline;
mod point_cloud;
mod scene_estimate;
mod sphere_fit;
mod table_edges;
mod table_plane;
mod tracker;

pub use config::PerceptionConfig;
pub use debug_image::{
    COLOR_EDGE, COLOR_HULL, COLOR_NO_RETURN, COLOR_OTHER, COLOR_TABLE, DebugImage, OBJECT_COLORS,
    render_debug_image,
};
pub use depth_view::{DepthView, isometry_from_pose, pose_from_isometry};
pub use error::PerceptionError;
pub use pipeline::Perception;
pub use point_cloud::PointCloud;
pub use scene_estimate::{
    MessageOverflow, ObjectEstimate, SceneEstimate, ShapeClass, TableEdge, TablePlane,
};
pub use sphere_fit::{SphereFit, SphereFitConfig, SphereFitError, fit_sphere};
pub use table_plane::Plane;
pub use tracker::{ObjectTracker, Track};
