//! EdgePush's `graspable` criterion: is one of the planner's edge grasps of the object
//! (`orl_grasps`) free of the table and the pusher?
//!
//! The hand and fingers are the sphere model of `robot_model` placed at the grasp's TCP
//! pose, the fingers closed on the object's thickness; the object itself is what the
//! fingers hold and is not checked. A grasp counts when both its pose and its pre-grasp
//! pose (the approach start) are free.

use nalgebra::{Isometry3, Point3, Vector3};
use orl_robot_model::{HOME, LinkId, Panda};
use orl_scenario::{Shape, Table};

use orl_grasps::{Grasp, GraspKind};
use orl_grasps::{HandGeometry, grasps};
use orl_motion::CollisionShape;

/// A box obstacle: pose of its centre and half extents.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxObstacle {
    /// World pose of the box's centre.
    pub pose: Isometry3<f64>,
    /// Half its size along each axis, m.
    pub half_extents: Vector3<f64>,
}

impl BoxObstacle {
    /// The top of a table as a box obstacle.
    pub fn table(table: &Table) -> Self {
        Self {
            pose: table.pose,
            half_extents: table.half_extents,
        }
    }

    /// A box holding an object of `shape` at `pose` (a cylinder's square prism).
    pub fn object(shape: &Shape, pose: &Isometry3<f64>) -> Self {
        let half_extents = match *shape {
            Shape::Cuboid { half_extents } => half_extents,
            Shape::Cylinder {
                radius,
                half_height,
            } => Vector3::new(radius, radius, half_height),
        };
        Self {
            pose: *pose,
            half_extents,
        }
    }

    fn hits_sphere(&self, center: &Point3<f64>, radius: f64) -> bool {
        let local = self.pose.inverse_transform_point(center);
        CollisionShape::Cuboid {
            half_extents: self.half_extents,
        }
        .signed_distance(&local)
            < radius
    }
}

/// Edge grasps of one object shape with the hand's spheres, ready to be tried at poses.
#[derive(Debug, Clone)]
pub struct EdgeGraspCheck {
    grasps: Vec<Grasp>,
    /// Spheres of the hand and fingers in the TCP frame, per grasp (fingers at the grasp's
    /// width): centre and radius.
    spheres: Vec<Vec<(Point3<f64>, f64)>>,
}

impl EdgeGraspCheck {
    /// The edge grasps `orl_grasps::grasps` gives for `shape` (none for objects
    /// that fit between the fingers or are too thick).
    pub fn new(shape: &Shape, panda: &Panda) -> Self {
        let grasps: Vec<Grasp> = grasps(shape, &HandGeometry::default())
            .into_iter()
            .filter(|g| g.kind == GraspKind::Edge)
            .collect();
        let poses = panda.link_poses(&HOME);
        let tcp_to_hand = poses.tcp.inverse() * poses.hand();
        let model = panda.sphere_model();
        let spheres = grasps
            .iter()
            .map(|g| {
                let fingers = panda.finger_poses(&tcp_to_hand, 0.5 * g.width);
                model
                    .spheres
                    .iter()
                    .filter_map(|s| {
                        let frame = match s.link {
                            LinkId::Hand => tcp_to_hand,
                            LinkId::LeftFinger => fingers[0],
                            LinkId::RightFinger => fingers[1],
                            _ => return None,
                        };
                        Some((frame * Point3::from(s.center), s.radius))
                    })
                    .collect()
            })
            .collect();
        Self { grasps, spheres }
    }

    /// Number of edge grasps tried.
    pub fn len(&self) -> usize {
        self.grasps.len()
    }

    /// True when the shape has no edge grasp at all.
    pub fn is_empty(&self) -> bool {
        self.grasps.is_empty()
    }

    fn free(&self, k: usize, tcp: &Isometry3<f64>, obstacles: &[BoxObstacle]) -> bool {
        self.spheres[k].iter().all(|(c, r)| {
            let c = tcp * c;
            !obstacles.iter().any(|o| o.hits_sphere(&c, *r))
        })
    }

    /// Index of the first grasp of the object at `object` whose pose and pre-grasp pose
    /// keep the hand clear of every obstacle, if any.
    pub fn first_free(&self, object: &Isometry3<f64>, obstacles: &[BoxObstacle]) -> Option<usize> {
        (0..self.grasps.len()).find(|&k| {
            let g = &self.grasps[k];
            self.free(k, &g.tcp_pose(object), obstacles)
                && self.free(k, &g.pregrasp_pose(object), obstacles)
        })
    }

    /// Indices of every grasp of the object at `object` that is free (see
    /// [`Self::first_free`]).
    pub fn free_grasps(&self, object: &Isometry3<f64>, obstacles: &[BoxObstacle]) -> Vec<usize> {
        (0..self.grasps.len())
            .filter(|&k| {
                let g = &self.grasps[k];
                self.free(k, &g.tcp_pose(object), obstacles)
                    && self.free(k, &g.pregrasp_pose(object), obstacles)
            })
            .collect()
    }

    /// The grasps, in the sampler's order.
    pub fn grasps(&self) -> &[Grasp] {
        &self.grasps
    }
}
