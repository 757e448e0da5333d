//! The streams of `pddl/stream.pddl` over one scene: placements, grasps, inverse kinematics
//! with a straight approach, RRT-Connect motions (free and holding), and collision tests.
//!
//! Motions are planned against the fixed scene (floor and tables); movable objects enter
//! through the collision tests, as PDDLStream does, so a motion stays valid whatever the
//! other objects' poses turn out to be and the planner reasons about which poses it crosses.

use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use orl_motion::{
    CartesianOptions, CollisionOptions, CollisionShape, CollisionWorld, HeldObject, LineFrame,
    RrtOptions, approach_line, joint_distance, rrt_connect,
};
use orl_pddlstream::stream::{
    Fact, FluentStream, Sampler, StreamInfo, StreamMap, StreamResult, Value,
};
use orl_robot_model::{IkOptions, JointVector, LinkId, Panda};
use orl_scenario::SceneInstance;

use crate::placement::{Overhang, Surface, rim_on_a_table};
use crate::values::{Carrying, Configuration, Grasp, ObjectPose, Trajectory};
use orl_grasps::{GraspKind, HandGeometry, grasps};

/// Settings of the geometric streams.
#[derive(Debug, Clone)]
pub struct StreamSettings {
    pub hand: HandGeometry,
    /// Clearance motions keep from the fixed scene, m.
    pub margin: f64,
    pub rrt: RrtOptions,
    pub cartesian: CartesianOptions,
    /// Clearance motions keep from the movable objects beyond `margin`, m: their poses are
    /// estimates, and the sphere model's fingertips stop up to 6 mm short of the pads'
    /// corners (a path planned around an object grazes it at the margin).
    pub object_clearance: f64,
    /// Distinct IK solutions returned per grasp, each valid with a clear straight approach.
    pub ik_solutions: usize,
    /// IK solutions screened (nearest the arm's configuration first) for `ik_solutions`
    /// valid ones where the `ik_solutions` nearest give none. With the nearest alone, whether
    /// an object can be picked depends on where the arm is: 12 to 17 of 900 cup positions on
    /// the serving table disagreed between home and a random configuration (0 with 16), and
    /// serving seed 9's sweep was judged done from one configuration, its pick refused from
    /// another. Screening 16 always, rather than only where the nearest fail, changed which
    /// configurations picks take, and edge-push seed 3's rim grasp then missed through the
    /// stack in 2 runs of 2.
    pub ik_candidates: usize,
}

impl Default for StreamSettings {
    fn default() -> Self {
        Self {
            hand: HandGeometry::default(),
            margin: 0.005,
            rrt: RrtOptions {
                max_time: Some(Duration::from_millis(500)),
                resample: Some(0.05),
                ..RrtOptions::default()
            },
            cartesian: CartesianOptions::default(),
            object_clearance: 0.005,
            ik_solutions: 2,
            ik_candidates: 16,
        }
    }
}

/// Beyond the edge grasp's depth, how far a rim must overhang for the lower finger to pass
/// under it clear of the table, m.
const RIM_FINGER_ROOM: f64 = 0.02;

/// How far a rim must reach past a table's side for `hand`'s edge grasp: the grasp's depth and
/// the lower finger's room under it.
pub fn rim_overhang_needed(hand: &HandGeometry) -> f64 {
    hand.edge_grasp_depth + RIM_FINGER_ROOM
}
/// How far inside the table's side the centre of an overhanging object stays, m: its weight
/// stays on the table with 20 times perception's p95 position error to spare (0.6 mm,
/// docs/figures.md), and the smallest plate the edge-push scenario draws (6 cm half extent)
/// can still overhang by the fingers' 4.5 cm.
pub(crate) const CENTRE_ON_TABLE: f64 = 0.015;

/// What every stream of one scene shares.
pub struct SceneGeometry {
    pub panda: Panda,
    pub scene: SceneInstance,
    pub surfaces: Vec<Surface>,
    pub settings: StreamSettings,
    /// Floor and tables, hand open.
    fixed: CollisionWorld,
}

fn name_of(v: &Value) -> &str {
    v.as_name()
        .expect("stream inputs are checked by the domain")
}

fn custom<T: 'static>(v: &Value) -> &T {
    v.downcast_ref::<T>()
        .expect("stream inputs are certified by the domain")
}

impl SceneGeometry {
    pub fn new(
        scene: &SceneInstance,
        panda: Panda,
        settings: StreamSettings,
    ) -> Result<Self, orl_motion::WorldError> {
        let movable: Vec<String> = scene.objects.iter().map(|o| o.name.clone()).collect();
        let fixed = CollisionWorld::from_scene(
            scene,
            &panda,
            &CollisionOptions {
                margin: settings.margin,
                finger: Some(panda.limits().gripper.finger_max),
                excluded: movable,
                ..CollisionOptions::default()
            },
        )?;
        Ok(Self {
            surfaces: Surface::all(scene),
            panda,
            scene: scene.clone(),
            settings,
            fixed,
        })
    }

    fn shape(&self, object: &str) -> CollisionShape {
        let o = self
            .scene
            .object(object)
            .expect("objects come from the scene");
        CollisionShape::from_scene(&o.shape).expect("scene shapes are validated")
    }

    /// The fixed world with `object` held at `grasp` and the fingers closed on it; it may
    /// touch the tables near where it rests at `ends`.
    pub(crate) fn holding_world(
        &self,
        object: &str,
        grasp: &Grasp,
        ends: &[JointVector],
    ) -> Option<CollisionWorld> {
        let mut world = self.fixed.clone();
        world.set_finger(0.5 * grasp.width).ok()?;
        let held = HeldObject::new(object, self.shape(object), grasp.object_to_tcp.inverse());
        world.attach(held).ok()?;
        for q in ends {
            for t in &self.scene.tables {
                world.allow_resting_at(&t.name, q, 0.02).ok()?;
            }
        }
        Some(world)
    }

    /// The fixed world with each of `others` at its pose, holding `held` (object, grasp)
    /// where given, for a motion between `ends`: what a refined motion must stay clear of.
    pub(crate) fn world_with(
        &self,
        others: &[(String, Isometry3<f64>)],
        held: Option<(&str, &Grasp)>,
        ends: &[JointVector],
    ) -> Option<CollisionWorld> {
        let mut world = match held {
            Some((object, grasp)) => self.holding_world(object, grasp, ends)?,
            None => self.fixed.clone(),
        };
        for (name, pose) in others {
            world
                .add_obstacle(name, self.obstacle_shape(name), *pose)
                .ok()?;
        }
        Some(world)
    }

    /// `object`'s shape grown by [`StreamSettings::object_clearance`] on every side: what a
    /// motion must keep clear of.
    fn obstacle_shape(&self, object: &str) -> CollisionShape {
        let grow = self.settings.object_clearance;
        match self.shape(object) {
            CollisionShape::Cuboid { half_extents } => CollisionShape::Cuboid {
                half_extents: half_extents.add_scalar(grow),
            },
            CollisionShape::Cylinder {
                radius,
                half_height,
            } => CollisionShape::Cylinder {
                radius: radius + grow,
                half_height: half_height + grow,
            },
            // Scene objects are boxes and cylinders (`CollisionShape::from_scene`).
            hull @ CollisionShape::ConvexHull(_) => hull,
        }
    }

    pub(crate) fn inverse_kinematics(
        &self,
        pose: &Isometry3<f64>,
        grasp: &Grasp,
    ) -> Vec<(JointVector, Trajectory)> {
        let base = self.scene.robot.base;
        let target = base.inverse() * grasp.tcp_pose(pose);
        let screened = |candidates: usize| -> Vec<(JointVector, Trajectory)> {
            let opts = IkOptions::analytic_near(self.scene.robot.home, candidates);
            let Ok(solutions) = self.panda.inverse_kinematics(&target, &opts) else {
                return Vec::new();
            };
            solutions
                .into_iter()
                .filter(|q| self.fixed.is_valid(q))
                .filter_map(|q| {
                    let approach = Vector3::new(0.0, 0.0, grasp.approach);
                    let path = approach_line(
                        &self.fixed,
                        &q,
                        &approach,
                        LineFrame::Tcp,
                        &self.settings.cartesian,
                    )
                    .ok()?;
                    let pre = *path.start()?;
                    Some((
                        pre,
                        Trajectory {
                            path: path.waypoints,
                            carrying: Carrying::Nothing,
                        },
                    ))
                })
                .take(self.settings.ik_solutions)
                .collect()
        };
        let nearest = screened(self.settings.ik_solutions);
        if !nearest.is_empty() || self.settings.ik_candidates <= self.settings.ik_solutions {
            return nearest;
        }
        screened(self.settings.ik_candidates)
    }

    /// The predicate σ's optimism is judged by for a Pick that follows a skill, and a skill's
    /// step by whether its effect is reached: some grasp of `object` at `pose` has an IK
    /// solution with a straight approach clear of the fixed scene and of each of `others` at
    /// its pose. An object held only by its rim must have it past a table's side, as the
    /// task's problem asks of it (`ManipulationProblem`, [`rim_on_a_table`]): a step judged
    /// done by another test than the problem's would hand the task a pick it does not have.
    pub fn pick_possible(
        &self,
        object: &str,
        pose: &Isometry3<f64>,
        others: &[(String, Isometry3<f64>)],
    ) -> bool {
        let Some(o) = self.scene.object(object) else {
            return false;
        };
        let all = grasps(&o.shape, &self.settings.hand);
        let by_rim = !all.is_empty() && all.iter().all(|g| g.kind == GraspKind::Edge);
        if by_rim && rim_on_a_table(&self.surfaces, &o.shape, pose, &self.settings.hand) {
            return false;
        }
        all.iter().any(|g| {
            others
                .iter()
                .all(|(name, p)| self.approach_clear(pose, g, name, p))
                && !self.inverse_kinematics(pose, g).is_empty()
        })
    }

    /// How an object held by its rim with `grasp` is put down: the rim the grasp holds
    /// overhangs a side, so the lower finger passes under it clear of the table, and the
    /// direction (in the object's frame) of where it holds, against the grasp's approach.
    /// `None` when the object is too small to reach that far past a side with its centre
    /// on the table.
    pub(crate) fn rim_overhang(
        &self,
        shape: &orl_scenario::Shape,
        grasp: &Grasp,
    ) -> Option<(Overhang, Vector2<f64>)> {
        let approach = grasp.object_to_tcp.rotation * Vector3::z();
        let held = -Vector2::new(approach.x, approach.y);
        let overhang = Overhang {
            min: rim_overhang_needed(&self.settings.hand),
            centre_inside: CENTRE_ON_TABLE,
        };
        overhang.range(shape, held)?;
        Some((overhang, held))
    }

    /// A placement of `object` held with `grasp` on `surface` that the arm can put down
    /// among `others` (no overlap, a clear straight approach, an IK solution), drawn as the
    /// task's streams draw them (`sample-pose`, or `sample-edge-pose` for a rim grasp);
    /// `None` after `draws` draws. For a place whose pick changed grasp where the object was
    /// seen: the planned placement was the other grasp's.
    pub(crate) fn placement_for(
        &self,
        object: &str,
        grasp: &Grasp,
        surface: &Surface,
        others: &[(String, Isometry3<f64>)],
        draws: usize,
        rng: &mut impl rand::Rng,
    ) -> Option<(Isometry3<f64>, JointVector, Trajectory)> {
        let shape = self.scene.object(object)?.shape;
        let rim = match grasp.kind {
            GraspKind::Edge => Some(self.rim_overhang(&shape, grasp)?),
            _ => None,
        };
        let margin = self.settings.margin + self.settings.object_clearance;
        let me = self.shape(object);
        (0..draws).find_map(|_| {
            let pose = match &rim {
                Some((overhang, held)) => surface.sample_at_edge(&shape, overhang, *held, rng)?,
                None => surface.sample(&shape, rng)?,
            };
            let clear = others.iter().all(|(n, p)| {
                !me.within(&pose, &self.shape(n), p, margin)
                    && self.approach_clear(&pose, grasp, n, p)
            });
            if !clear {
                return None;
            }
            let (q, t) = self.inverse_kinematics(&pose, grasp).into_iter().next()?;
            Some((pose, q, t))
        })
    }

    /// True when the hand and fingers, with the TCP anywhere on the approach of `grasp` to
    /// `object` at `pose`, stay clear of `other` at `other_pose`.
    pub(crate) fn approach_clear(
        &self,
        pose: &Isometry3<f64>,
        grasp: &Grasp,
        other: &str,
        other_pose: &Isometry3<f64>,
    ) -> bool {
        let shape = self.shape(other);
        let chain = self.panda.chain();
        let tcp_to_hand = chain.hand_to_tcp.inverse();
        let grasp_tcp = grasp.tcp_pose(pose);
        let steps = (grasp.approach / 0.01).ceil().max(1.0) as usize;
        let finger = 0.5 * self.settings.hand.max_width;
        let spheres = &self.panda.sphere_model().spheres;
        (0..=steps).all(|k| {
            let back = grasp.approach * k as f64 / steps as f64;
            let tcp = grasp_tcp * nalgebra::Translation3::new(0.0, 0.0, -back);
            let hand = tcp * tcp_to_hand;
            let fingers = self.panda.finger_poses(&hand, finger);
            spheres.iter().all(|s| {
                let frame = match s.link {
                    LinkId::Hand => hand,
                    LinkId::LeftFinger => fingers[0],
                    LinkId::RightFinger => fingers[1],
                    _ => return true,
                };
                let centre = other_pose.inverse() * (frame * Point3::from(s.center));
                !shape.overlaps_sphere(&centre, s.radius + self.settings.margin)
            })
        })
    }
}

/// The objects where the state puts them: its `AtPose` facts (what a motion must avoid).
fn standing(fluents: &[Fact]) -> Vec<(String, Isometry3<f64>)> {
    fluents
        .iter()
        .filter(|f| f.predicate == "atpose")
        .map(|f| {
            (
                name_of(&f.args[0]).to_string(),
                custom::<ObjectPose>(&f.args[1]).0,
            )
        })
        .collect()
}

/// The stream implementations of `pddl/stream.pddl` for one scene.
pub fn stream_map(geometry: Arc<SceneGeometry>, seed: u64) -> StreamMap {
    let g = geometry;
    let (g1, g2, g3, g4, g5, g6, g7, g8) = (
        g.clone(),
        g.clone(),
        g.clone(),
        g.clone(),
        g.clone(),
        g.clone(),
        g.clone(),
        g,
    );
    let mut motion_calls = 0u64;
    let mut holding_calls = 0u64;
    StreamMap::new()
        .stream(
            "sample-pose",
            Sampler::new(move |rng, inputs: &[Value]| {
                let (o, s) = (name_of(&inputs[0]), name_of(&inputs[1]));
                let (Some(object), Some(surface)) =
                    (g1.scene.object(o), g1.surfaces.iter().find(|x| x.name == s))
                else {
                    return StreamResult::exhausted();
                };
                // A few draws: a long object fits a small region only at some yaws.
                for _ in 0..20 {
                    if let Some(p) = surface.sample(&object.shape, rng) {
                        return StreamResult::some(vec![vec![Value::custom(ObjectPose(p))]]);
                    }
                }
                StreamResult::none()
            }),
        )
        .stream(
            "sample-edge-pose",
            Sampler::new(move |rng, inputs: &[Value]| {
                let (o, grasp, s) = (
                    name_of(&inputs[0]),
                    custom::<Grasp>(&inputs[1]),
                    name_of(&inputs[2]),
                );
                let (Some(object), Some(surface)) =
                    (g8.scene.object(o), g8.surfaces.iter().find(|x| x.name == s))
                else {
                    return StreamResult::exhausted();
                };
                let Some((overhang, held)) = g8.rim_overhang(&object.shape, grasp) else {
                    return StreamResult::exhausted();
                };
                if !surface.is_table {
                    return StreamResult::exhausted();
                }
                // A few draws: an object may fit along some sides only, and the arm reach
                // some of them only.
                for _ in 0..20 {
                    let Some(p) = surface.sample_at_edge(&object.shape, &overhang, held, rng)
                    else {
                        continue;
                    };
                    let out: Vec<Vec<Value>> = g8
                        .inverse_kinematics(&p, grasp)
                        .into_iter()
                        .map(|(q, t)| {
                            vec![
                                Value::custom(ObjectPose(p)),
                                Value::custom(Configuration(q)),
                                Value::custom(t),
                            ]
                        })
                        .collect();
                    if !out.is_empty() {
                        return StreamResult::some(out);
                    }
                }
                StreamResult::none()
            }),
        )
        .stream("sample-grasp", move |inputs: &[Value]| {
            let Some(object) = g2.scene.object(name_of(&inputs[0])) else {
                return StreamResult::exhausted();
            };
            let all = grasps(&object.shape, &g2.settings.hand);
            StreamResult::last(all.into_iter().map(|x| vec![Value::custom(x)]).collect())
        })
        .stream("inverse-kinematics", move |inputs: &[Value]| {
            let pose = custom::<ObjectPose>(&inputs[1]).0;
            let grasp = custom::<Grasp>(&inputs[2]);
            let out = g3
                .inverse_kinematics(&pose, grasp)
                .into_iter()
                .map(|(q, t)| vec![Value::custom(Configuration(q)), Value::custom(t)])
                .collect();
            StreamResult::last(out)
        })
        .stream(
            "plan-free-motion",
            FluentStream(move |inputs: &[Value], fluents: &[Fact]| {
                let (a, b) = (
                    custom::<Configuration>(&inputs[0]).0,
                    custom::<Configuration>(&inputs[1]).0,
                );
                let Some(world) = g4.world_with(&standing(fluents), None, &[a, b]) else {
                    return StreamResult::none();
                };
                motion_calls += 1;
                let opts = RrtOptions {
                    seed: seed ^ motion_calls.wrapping_mul(0x9E37_79B9_7F4A_7C15),
                    ..g4.settings.rrt.clone()
                };
                match rrt_connect(&world, &a, &b, &opts) {
                    Ok(path) => StreamResult::last(vec![vec![Value::custom(Trajectory {
                        path: path.waypoints,
                        carrying: Carrying::Nothing,
                    })]]),
                    Err(_) => StreamResult::none(),
                }
            }),
        )
        .stream(
            "plan-holding-motion",
            FluentStream(move |inputs: &[Value], fluents: &[Fact]| {
                let (a, b) = (
                    custom::<Configuration>(&inputs[0]).0,
                    custom::<Configuration>(&inputs[1]).0,
                );
                let (o, grasp) = (name_of(&inputs[2]), custom::<Grasp>(&inputs[3]));
                let Some(world) = g5.world_with(&standing(fluents), Some((o, grasp)), &[a, b])
                else {
                    return StreamResult::exhausted();
                };
                holding_calls += 1;
                let opts = RrtOptions {
                    seed: seed ^ holding_calls.wrapping_mul(0xD1B5_4A32_D192_ED03),
                    ..g5.settings.rrt.clone()
                };
                match rrt_connect(&world, &a, &b, &opts) {
                    Ok(path) => StreamResult::last(vec![vec![Value::custom(Trajectory {
                        path: path.waypoints,
                        carrying: Carrying::Object {
                            name: o.to_string(),
                            grasp: *grasp,
                        },
                    })]]),
                    Err(e) => {
                        tracing::debug!(object = o, error = %e, "no holding motion");
                        StreamResult::none()
                    }
                }
            }),
        )
        .stream("test-cfree-pose-pose", move |inputs: &[Value]| {
            let (o, p) = (name_of(&inputs[0]), custom::<ObjectPose>(&inputs[1]).0);
            let (o2, p2) = (name_of(&inputs[2]), custom::<ObjectPose>(&inputs[3]).0);
            if o == o2 {
                return StreamResult::test(true);
            }
            // As far apart as motions keep the held object from the others: a pose closer
            // than that is one the arm could put down but never carry away.
            let margin = g6.settings.margin + g6.settings.object_clearance;
            StreamResult::test(!g6.shape(o).within(&p, &g6.shape(o2), &p2, margin))
        })
        .stream("test-cfree-approach-pose", move |inputs: &[Value]| {
            let (o, p) = (name_of(&inputs[0]), custom::<ObjectPose>(&inputs[1]).0);
            let grasp = custom::<Grasp>(&inputs[2]);
            let (o2, p2) = (name_of(&inputs[3]), custom::<ObjectPose>(&inputs[4]).0);
            StreamResult::test(o == o2 || g7.approach_clear(&p, grasp, o2, &p2))
        })
        .function("distance", |inputs: &[Value]| {
            Some(joint_distance(
                &custom::<Configuration>(&inputs[0]).0,
                &custom::<Configuration>(&inputs[1]).0,
            ))
        })
        .info(
            "distance",
            StreamInfo {
                optimistic_value: 0.0,
                ..StreamInfo::default()
            },
        )
        // Analytic IK and an approach line: tenths of a millisecond, and most (pose, grasp)
        // pairs fail (an edge grasp is only on the rim over the edge). Called lazily, each
        // failing pair cost the planner a search of its own.
        .info(
            "inverse-kinematics",
            StreamInfo {
                eager: true,
                ..StreamInfo::default()
            },
        )
        .info(
            "plan-free-motion",
            StreamInfo {
                p_success: 0.9,
                overhead: 5.0,
                ..StreamInfo::default()
            },
        )
        .info(
            "plan-holding-motion",
            StreamInfo {
                p_success: 0.9,
                overhead: 5.0,
                ..StreamInfo::default()
            },
        )
}
