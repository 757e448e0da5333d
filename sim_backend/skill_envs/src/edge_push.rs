//! EdgePush: the closed fingers push a plate-like object (cylinder or box, too wide for the
//! gripper) towards the table's edge until it overhangs enough for an edge grasp.
//!
//! - Observation: a top-down label image from 0.35 m above the object
//!   ([`TopDownDepth`]), 48 rows x 64 columns flattened row-major (`v * 64 + u`), values
//!   2 = object top, 1 = table, 0 = beyond the edge; with a goal set
//!   ([`EdgePushConfig::goal`]), two more values: the goal minus the object's position
//!   (world x, y, m).
//! - Action (3) in `[0, 1]` (REFERENCE.md): the push starts at angle `2 pi a0` around the
//!   object, `push_radius` from its centre (farther when the object is larger, so that the
//!   fingers start clear of it); it heads `pi (a1 - 0.5)` off the line to the object's
//!   centre, for `max_push a2` metres, at constant speed with the fingertips 5 mm above the
//!   table.
//! - Reward (paper: `k1 goal + k2 graspable - k3 off_table`; REFERENCE.md: -5 a step, -5
//!   and done on a fall, +10 and done once graspable): `+graspable_reward` (plus
//!   `goal.weight` when the object is within `goal.tolerance` of the goal) and terminated
//!   once an edge grasp is free ([`EdgeGraspCheck`]: the planner's edge grasps against the
//!   tables, the other objects and the pusher where the push ended); `-fall_penalty` and
//!   terminated when the object, or anything else, falls off its table; `-step_cost`
//!   otherwise; truncated after `max_steps`.
//! - Episode draw: the scene from the scenario's randomisation (`scenarios/edge-push.toml`:
//!   cylinder or box, half extent, yaw, position, table-edge yaw), redrawn while the object
//!   is already graspable.

use std::path::Path;

use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use orl_scenario::{Scenario, SceneInstance};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::cell::{Cell, EffectorSpeed};
use crate::edge_grasp::{BoxObstacle, EdgeGraspCheck};
use crate::edge_push_expert as expert;
use crate::env::{EffectState, Env, EnvError, ExecutionMode, Step, StepInfo};
use crate::space::BoxSpace;
use crate::tabletop_cell::PUSHER_HALF_EXTENTS;
use crate::vec_env::episode_seed;
use orl_depth_camera::top_down::{LABEL_BEYOND_EDGE, LABEL_OBJECT, LABEL_TABLE, TopDownDepth};
use orl_skills::EdgePushMotion;

/// Gap between the fingertips and the table top while pushing, m.
const PUSH_GAP: f64 = 0.005;
/// Free room between the pusher and the object's footprint at the push start, m.
const START_CLEARANCE: f64 = 0.005;
/// ChaCha stream of the episode seed for the goal (the scenario draws from stream 0).
const GOAL_STREAM: u64 = 1;

/// An optional sub-goal for the object's position (the paper's `k1 goal-reached` term).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EdgePushGoal {
    /// `k1`: reward added when graspable within tolerance of the goal.
    pub weight: f32,
    /// `epsilon`, m.
    pub tolerance: f64,
}

/// Where the observation's labels come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelSource {
    /// The renderer's per-pixel body: the object and anything else standing on its table
    /// are 2, the table 1, anything else 0 (what perception's segmentation gives on the
    /// robot).
    #[default]
    GroundTruth,
    /// The released code's way: the median-filtered depth against the table top's depth
    /// (a higher table nearby then reads as object).
    Depth,
}

/// Settings of [`EdgePushEnv`]; the defaults are REFERENCE.md's where it has one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EdgePushConfig {
    /// How the pusher is simulated.
    pub mode: ExecutionMode,
    /// The object to push.
    pub object: String,
    /// Steps before the episode is truncated.
    pub max_steps: u32,
    /// `k2`: reward once graspable.
    pub graspable_reward: f32,
    /// `k3`: penalty when the object falls.
    pub fall_penalty: f32,
    /// Cost of every other step.
    pub step_cost: f32,
    /// Goal conditioning; `None` (the released skill) leaves the goal out.
    pub goal: Option<EdgePushGoal>,
    /// Distance of the push start from the object's centre, m.
    pub push_radius: f64,
    /// Longest push, m.
    pub max_push: f64,
    /// The pusher's motion.
    pub speed: EffectorSpeed,
    /// Longest wait for the object to come to rest after a push, s.
    pub settle_time: f64,
    /// Physics step of [`ExecutionMode::Kinematic`], s.
    pub kinematic_dt: f64,
    /// Where the observation's labels come from.
    pub labels: LabelSource,
    /// Initial draws tried before giving up on a seed whose scenes are all graspable.
    pub max_initial_draws: u32,
}

impl Default for EdgePushConfig {
    fn default() -> Self {
        Self {
            mode: ExecutionMode::Kinematic,
            object: "plate".into(),
            max_steps: 20,
            graspable_reward: 10.0,
            fall_penalty: 5.0,
            step_cost: 5.0,
            goal: None,
            push_radius: 0.15,
            max_push: 0.2,
            speed: EffectorSpeed {
                linear: 0.1,
                yaw: 1.0,
                ramp: 0.3,
            },
            settle_time: 1.0,
            kinematic_dt: 0.002,
            labels: LabelSource::GroundTruth,
            max_initial_draws: 100,
        }
    }
}

struct Episode {
    scene: SceneInstance,
    cell: Cell,
    grasps: EdgeGraspCheck,
    goal: Option<[f64; 2]>,
    steps: u32,
    done: bool,
    /// Seed of the camera noise; each observation adds its step number.
    noise_seed: u64,
}

/// The EdgePush environment.
pub struct EdgePushEnv {
    scenario: Scenario,
    config: EdgePushConfig,
    camera: TopDownDepth,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    episode: Option<Episode>,
}

fn positive(field: &'static str, v: f64) -> Result<(), EnvError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(EnvError::Config {
            field,
            value: v.to_string(),
            reason: "must be finite and > 0".into(),
        })
    }
}

impl EdgePushEnv {
    /// Checks the configuration against the scenario: the object must exist and stand on
    /// a table.
    pub fn new(scenario: Scenario, config: EdgePushConfig) -> Result<Self, EnvError> {
        positive("push_radius", config.push_radius)?;
        positive("max_push", config.max_push)?;
        positive("settle_time", config.settle_time)?;
        positive("kinematic_dt", config.kinematic_dt)?;
        config.speed.validate()?;
        if let Some(g) = config.goal {
            positive("goal.tolerance", g.tolerance)?;
        }
        if config.max_steps == 0 || config.max_initial_draws == 0 {
            return Err(EnvError::Config {
                field: "max_steps / max_initial_draws",
                value: "0".into(),
                reason: "must be at least 1".into(),
            });
        }
        let nominal = scenario.nominal();
        if nominal.object(&config.object).is_none() {
            return Err(EnvError::Scene {
                scenario: scenario.name.clone(),
                message: format!("no object `{}` (set in EdgePushConfig)", config.object),
            });
        }
        let camera = TopDownDepth::released();
        let pixels = TopDownDepth::WIDTH * TopDownDepth::HEIGHT;
        let mut observation_space =
            BoxSpace::uniform(vec![TopDownDepth::HEIGHT, TopDownDepth::WIDTH], 0.0, 2.0);
        if config.goal.is_some() {
            observation_space.shape = vec![pixels + 2];
            observation_space.low.extend([-2.0, -2.0]);
            observation_space.high.extend([2.0, 2.0]);
        }
        Ok(Self {
            scenario,
            config,
            camera,
            observation_space,
            action_space: BoxSpace::uniform(vec![3], 0.0, 1.0),
            episode: None,
        })
    }

    /// [`EdgePushEnv::new`] of a scenario file.
    pub fn load(path: impl AsRef<Path>, config: EdgePushConfig) -> Result<Self, EnvError> {
        Self::new(Scenario::load(path)?, config)
    }

    /// The settings.
    pub fn config(&self) -> &EdgePushConfig {
        &self.config
    }

    /// The observing camera.
    pub fn camera(&self) -> &TopDownDepth {
        &self.camera
    }

    /// The running episode's scene as drawn.
    pub fn scene(&self) -> Option<&SceneInstance> {
        self.episode.as_ref().map(|e| &e.scene)
    }

    fn table<'a>(&self, scene: &'a SceneInstance) -> Result<&'a orl_scenario::Table, EnvError> {
        scene
            .object(&self.config.object)
            .and_then(|o| scene.table(&o.support))
            .ok_or_else(|| EnvError::Scene {
                scenario: scene.scenario.clone(),
                message: format!("no object `{}` on a table", self.config.object),
            })
    }

    /// The grasp obstacles of `object`: every table of the scene, every other object
    /// (where `pose_of` puts it), and the pusher where a push ended.
    fn obstacles(
        object: &str,
        scene: &SceneInstance,
        pose_of: impl Fn(&orl_scenario::Object) -> Isometry3<f64>,
        pusher: Option<Point3<f64>>,
    ) -> Vec<BoxObstacle> {
        let mut out: Vec<BoxObstacle> = scene.tables.iter().map(BoxObstacle::table).collect();
        out.extend(
            scene
                .objects
                .iter()
                .filter(|o| o.name != object)
                .map(|o| BoxObstacle::object(&o.shape, &pose_of(o))),
        );
        if let Some(p) = pusher {
            out.push(BoxObstacle {
                pose: Isometry3::translation(p.x, p.y, p.z),
                half_extents: Vector3::from(PUSHER_HALF_EXTENTS),
            });
        }
        out
    }

    /// True when an edge grasp of the object at `pose` is free of the tables, the other
    /// objects where `scene` has them, and the pusher (its box centre at `pusher`).
    pub fn graspable(
        &self,
        scene: &SceneInstance,
        pose: &Isometry3<f64>,
        pusher: Option<Point3<f64>>,
    ) -> Result<bool, EnvError> {
        let shape = scene
            .object(&self.config.object)
            .map(|o| o.shape)
            .ok_or_else(|| EnvError::Scene {
                scenario: scene.scenario.clone(),
                message: format!("no object `{}`", self.config.object),
            })?;
        let check = EdgeGraspCheck::new(&shape, &orl_robot_model::Panda::new());
        Ok(check
            .first_free(
                pose,
                &Self::obstacles(&self.config.object, scene, |o| o.pose, pusher),
            )
            .is_some())
    }

    /// True when an object of the scene is below the top of the table it started on.
    fn something_fell(scene: &SceneInstance, cell: &Cell) -> bool {
        scene.objects.iter().any(|o| {
            scene
                .table(&o.support)
                .is_some_and(|t| cell.body_pose(&o.name).translation.z < t.top_z())
        })
    }

    /// Starts an episode in `scene` with an optional sub-goal; `noise_seed` fixes the
    /// camera noise. Refuses a scene whose object is graspable already.
    pub fn reset_to(
        &mut self,
        scene: SceneInstance,
        goal: Option<[f64; 2]>,
        noise_seed: u64,
    ) -> Result<Vec<f32>, EnvError> {
        let object = scene
            .object(&self.config.object)
            .ok_or_else(|| EnvError::Scene {
                scenario: scene.scenario.clone(),
                message: format!("no object `{}`", self.config.object),
            })?;
        self.table(&scene)?;
        let grasps = EdgeGraspCheck::new(&object.shape, &orl_robot_model::Panda::new());
        if grasps.is_empty() {
            return Err(EnvError::Scene {
                scenario: scene.scenario.clone(),
                message: format!(
                    "`{}` has no edge grasp (it fits the gripper or is too thick)",
                    object.name
                ),
            });
        }
        if let Some(other) = scene
            .objects
            .iter()
            .find(|o| o.name != object.name && object.footprint_overlaps(o))
        {
            return Err(EnvError::OverlapAtStart {
                scenario: scene.scenario.clone(),
                object: object.name.clone(),
                other: other.name.clone(),
            });
        }
        if grasps
            .first_free(
                &object.pose,
                &Self::obstacles(&object.name, &scene, |o| o.pose, None),
            )
            .is_some()
        {
            return Err(EnvError::GraspableAtStart {
                scenario: scene.scenario.clone(),
                object: object.name.clone(),
            });
        }
        if self.config.goal.is_some() != goal.is_some() {
            return Err(EnvError::Config {
                field: "goal",
                value: format!("{goal:?}"),
                reason: "must be given exactly when EdgePushConfig::goal is set".into(),
            });
        }
        let cell = Cell::new(&scene, self.config.mode, self.config.kinematic_dt)?;
        self.episode = Some(Episode {
            scene,
            cell,
            grasps,
            goal,
            steps: 0,
            done: false,
            noise_seed,
        });
        Ok(self.observe())
    }

    /// The label image at full render resolution (for inspection and tests), with the
    /// rendered frame.
    pub fn label_frame(&self) -> Option<(Vec<u8>, orl_sim_world::depth_camera::DepthImage)> {
        let e = self.episode.as_ref()?;
        let object = e.cell.body_pose(&self.config.object);
        let frame = self.camera.render(
            &e.cell.render_shapes(),
            &object,
            e.noise_seed.wrapping_add(u64::from(e.steps)),
        );
        let labels = match self.config.labels {
            LabelSource::Depth => {
                let top = self.table(&e.scene).ok()?.top_z();
                let table_depth = self.camera.camera_pose(&object).translation.z - top;
                self.camera.label_frame(&frame, table_depth)
            }
            LabelSource::GroundTruth => {
                let table = self.table(&e.scene).ok()?.name.clone();
                // Anything standing on the object's table reads as object, as the depth
                // labelling reads it.
                let on_table = |n: &str| e.scene.object(n).is_some_and(|o| o.support == table);
                frame
                    .labels
                    .iter()
                    .map(|&l| match e.cell.label_name(l) {
                        Some(n) if n == table => LABEL_TABLE,
                        Some(n) if on_table(n) => LABEL_OBJECT,
                        _ => LABEL_BEYOND_EDGE,
                    })
                    .collect()
            }
        };
        Some((labels, frame))
    }

    fn observe(&self) -> Vec<f32> {
        let (labels, frame) = self.label_frame().expect("running episode");
        let mut obs =
            TopDownDepth::downsample(&labels, frame.width as usize, frame.height as usize);
        let e = self.episode.as_ref().expect("running episode");
        if let Some(goal) = e.goal {
            let p = e.cell.body_pose(&self.config.object).translation.vector;
            obs.extend([(goal[0] - p.x) as f32, (goal[1] - p.y) as f32]);
        }
        self.observation_space.clamp(&mut obs);
        obs
    }

    /// What an action means for the pusher, as the bundle's `[motion]` table writes it and
    /// the stack carries it out.
    pub fn motion(&self) -> EdgePushMotion {
        Self::motion_of(&self.config)
    }

    /// [`EdgePushEnv::motion`] of an environment with settings `config`.
    pub fn motion_of(config: &EdgePushConfig) -> EdgePushMotion {
        EdgePushMotion {
            push_radius: config.push_radius,
            max_push: config.max_push,
            start_clearance: START_CLEARANCE,
            pusher_half_extents: PUSHER_HALF_EXTENTS,
            push_gap: PUSH_GAP,
            speed: config.speed.linear,
            ramp: config.speed.ramp,
            max_steps: config.max_steps,
        }
    }

    /// Distance of the push start from the centre of an object of footprint radius
    /// `footprint` ([`EdgePushMotion::start_radius`]).
    pub fn start_radius(&self, footprint: f64) -> f64 {
        self.motion().start_radius(footprint)
    }

    /// The push an action asks for on an object at `object` with footprint radius
    /// `footprint` ([`EdgePushMotion::push_line`]).
    pub fn push_line(
        &self,
        action: &[f32],
        object: &Isometry3<f64>,
        footprint: f64,
    ) -> (Vector2<f64>, Vector2<f64>) {
        let c = object.translation.vector;
        let (start, end) = self.motion().push_line(action, [c.x, c.y], footprint);
        (Vector2::from(start), Vector2::from(end))
    }
}

impl Env for EdgePushEnv {
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, seed: u64) -> Result<Vec<f32>, EnvError> {
        let mut last = None;
        for draw in 0..u64::from(self.config.max_initial_draws) {
            let scene_seed = if draw == 0 {
                seed
            } else {
                episode_seed(seed, usize::MAX, draw)
            };
            let scene = self.scenario.instantiate(scene_seed)?;
            let goal = match self.config.goal {
                None => None,
                Some(_) => {
                    let t = self.table(&scene)?;
                    let mut rng = ChaCha8Rng::seed_from_u64(scene_seed);
                    rng.set_stream(GOAL_STREAM);
                    let local = Point3::new(
                        rng.random_range(-t.half_extents.x..t.half_extents.x),
                        rng.random_range(-t.half_extents.y..t.half_extents.y),
                        0.0,
                    );
                    let p = t.pose * local;
                    Some([p.x, p.y])
                }
            };
            match self.reset_to(scene, goal, scene_seed) {
                Err(e) if e.redraws() => last = Some(e.to_string()),
                other => return other,
            }
        }
        Err(EnvError::Scene {
            scenario: self.scenario.name.clone(),
            message: format!(
                "seed {seed}: {} draws all graspable at the start ({})",
                self.config.max_initial_draws,
                last.unwrap_or_default()
            ),
        })
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        if self.episode.as_ref().is_none_or(|e| e.done) {
            return Err(EnvError::NotRunning);
        }
        self.action_space.check_action(action)?;
        let c = self.config.clone();
        let e = self.episode.as_ref().expect("checked");
        let object = e.scene.object(&c.object).expect("checked at reset");
        let footprint = object.shape.footprint_radius();
        let top = self.table(&e.scene)?.top_z();
        let now = e.cell.body_pose(&c.object);
        let (start, end) = self.push_line(action, &now, footprint);
        let z = top + PUSH_GAP + PUSHER_HALF_EXTENTS[2];
        let (start, end) = (
            Point3::new(start.x, start.y, z),
            Point3::new(end.x, end.y, z),
        );
        let e = self.episode.as_mut().expect("checked");
        let t0 = e.cell.time();
        let failure = e.cell.push(start, end, &c.speed).err();
        e.cell.settle(&[&c.object], c.settle_time);
        e.steps += 1;
        let pose = e.cell.body_pose(&c.object);
        let off_table = Self::something_fell(&e.scene, &e.cell);
        let graspable = !off_table
            && e.grasps
                .first_free(
                    &pose,
                    &Self::obstacles(
                        &c.object,
                        &e.scene,
                        |o| e.cell.body_pose(&o.name),
                        Some(end),
                    ),
                )
                .is_some();
        let at_goal = match (c.goal, e.goal) {
            (Some(g), Some(xg)) => {
                (pose.translation.vector.xy() - Vector2::from(xg)).norm() <= g.tolerance
            }
            _ => true,
        };
        let reward = if off_table {
            -c.fall_penalty
        } else if graspable {
            c.graspable_reward + c.goal.filter(|_| at_goal).map_or(0.0, |g| g.weight)
        } else {
            -c.step_cost
        };
        let terminated = off_table || graspable;
        let truncated = !terminated && (failure.is_some() || e.steps >= c.max_steps);
        e.done = terminated || truncated;
        let info = StepInfo {
            success: graspable && at_goal,
            off_table,
            // A plate pushed out over the edge tilts as it should; one pushed too far falls
            // (off the table).
            toppled: false,
            execution_failure: failure,
            episode_step: e.steps,
            sim_time: e.cell.time() - t0,
            effect: EffectState {
                object: pose,
                tool: None,
                goal: e.goal,
            },
        };
        Ok(Step {
            observation: self.observe(),
            reward,
            terminated,
            truncated,
            info,
        })
    }

    fn effect_state(&self) -> Option<EffectState> {
        let e = self.episode.as_ref()?;
        Some(EffectState {
            object: e.cell.body_pose(&self.config.object),
            tool: None,
            goal: e.goal,
        })
    }

    /// [`crate::edge_push_expert`]'s push from the privileged state: the object's pose and
    /// shape, its table, and the grasp check against every table, the other objects and
    /// the pusher where the push would end. A goal, if set, is not pursued (the released
    /// skill has none).
    fn demonstration(&self) -> Option<Vec<f32>> {
        let e = self.episode.as_ref().filter(|e| !e.done)?;
        let shape = e.scene.object(&self.config.object)?.shape;
        let table = self.table(&e.scene).ok()?;
        let pose = e.cell.body_pose(&self.config.object);
        // The pusher is turned to its heading: x along the push, y across it.
        let (pusher_half, pusher_width) = (PUSHER_HALF_EXTENTS[0], PUSHER_HALF_EXTENTS[1]);
        let pusher_z = table.top_z() + PUSH_GAP + PUSHER_HALF_EXTENTS[2];
        let plan = expert::plan_push(&pose, table, |n, s| {
            let moved = expert::shifted(&pose, n * s);
            let contact = moved.translation.vector.xy()
                - n * (expert::contact_distance(&shape, &moved, n, pusher_width) + pusher_half);
            let pusher = Point3::new(contact.x, contact.y, pusher_z);
            e.grasps
                .first_free(
                    &moved,
                    &Self::obstacles(
                        &self.config.object,
                        &e.scene,
                        |o| e.cell.body_pose(&o.name),
                        Some(pusher),
                    ),
                )
                .is_some()
        });
        let action = expert::push_action(
            &plan,
            self.start_radius(shape.footprint_radius()),
            expert::contact_distance(&shape, &pose, plan.direction, pusher_width),
            pusher_half,
            self.config.max_push,
        );
        Some(action.to_vec())
    }
}
