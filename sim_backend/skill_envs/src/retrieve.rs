//! Retrieve: the hand slides the bar across the table to bring an out-of-reach object
//! (the cup) to a sub-goal near the robot.
//!
//! - Observation (12, flat): `[bar_x, bar_y, bar_yaw, obj_x, obj_y, obj_yaw, goal_x, goal_y]`,
//!   world frame, metres and radians, then the same bar in the pull frame ([`PullFrame`]:
//!   `along`, `lateral`, `yaw` from the pull's direction) and the object's distance from
//!   the goal: derived, not new information, but the actor fits the slides from them
//!   where it could not from the world poses alone. The policy is goal-conditioned, `pi(x, x_g)`, as in the
//!   paper (the released code had no goal in its 5-vector). Yaws are folded into
//!   `[-pi/2, pi/2]`: the bar and a box cup look the same turned half a turn. Bounds:
//!   REFERENCE.md's (`x_bar` in `[-0.5, 1.2]`, `x_obj` in `[0, 1.2]`, `y` in `[-1.2, 1.2]`);
//!   an observation past them (an object on the floor) is clamped.
//! - Action (3) in `[-1, 1]`: the bar's next pose in the frame of the pull
//!   ([`PullFrame`]: origin at the cup, `d` towards the goal, `n` across), mapped affinely
//!   onto [`RetrieveConfig::along`] and [`RetrieveConfig::lateral`] (default `along = 0.3 +
//!   0.7 a0`, `lateral = 0.3 a1`), its yaw `relative_yaw a2` from `d`'s; then clamped to
//!   [`RetrieveConfig::bar_x`] x [`RetrieveConfig::bar_y`], the table. REFERENCE.md's
//!   released world range `x = 0.5 + 0.2 a0` puts a 0.3 m bar's far end at 0.85 m at most,
//!   short of getting behind cups drawn up to 1.1 m; and a world-frame action must hit
//!   centimetre targets that move with the cup, which SAC's actor could not fit here
//!   (below 10 % success even when cloning a 97 % demonstrator), while in the pull frame
//!   the same slides are nearly constants. The bar is grasped, slid there in a straight line at constant speed
//!   with its yaw turned uniformly (the shorter way), released, and the scene settles.
//! - Reward: `+success_reward` and terminated when the object is within `goal_tolerance` of
//!   the goal; `-off_table_penalty` and terminated when the object or the bar falls off its
//!   table; `-step_cost` otherwise; truncated after `max_steps`. Defaults +20 / -5 / -1 / 20.
//! - Episode draw: the scene from the scenario's randomisation (`scenarios/retrieve-released.toml`:
//!   cup pose, size and friction, bar pose), the goal uniformly over the part of the object's
//!   table that lies between `goal_radius` from the robot base (REFERENCE.md's success ring,
//!   0.35 to 0.6 m).

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;

use nalgebra::Isometry3;
use orl_scenario::{Scenario, SceneInstance};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::cell::{Cell, EffectorSpeed, yaw_of};
use crate::env::{EffectState, Env, EnvError, ExecutionMode, Step, StepInfo};
pub use crate::retrieve_expert::{PullFrame, TableTop};
use crate::space::BoxSpace;

/// Settings of [`RetrieveEnv`]; the defaults are REFERENCE.md's where it has one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RetrieveConfig {
    /// How the bar is moved.
    pub mode: ExecutionMode,
    /// The object to bring back.
    pub object: String,
    /// The bar.
    pub tool: String,
    /// Steps before the episode is truncated.
    pub max_steps: u32,
    /// `k`: reward once the goal is reached.
    pub success_reward: f32,
    /// Penalty when the object or the bar falls off the table.
    pub off_table_penalty: f32,
    /// Cost of every other step.
    pub step_cost: f32,
    /// Goals lie this far from the robot base, m (in the table plane).
    pub goal_radius: [f64; 2],
    /// ... and at least this far inside the table's border, m.
    pub goal_margin: f64,
    /// `epsilon` of `goal-reached`: largest distance of the object from the goal, m.
    pub goal_tolerance: f64,
    /// Range of the bar centre's position along the pull that actions span, m.
    pub along: [f64; 2],
    /// Range of the bar centre's position across the pull that actions span, m.
    pub lateral: [f64; 2],
    /// Largest yaw of the bar from the pull's direction, rad.
    pub relative_yaw: f64,
    /// The bar centre's x is kept in this range (world), m.
    pub bar_x: [f64; 2],
    /// The bar centre's y is kept in this range (world), m.
    pub bar_y: [f64; 2],
    /// The bar's motion.
    pub speed: EffectorSpeed,
    /// Longest wait for the scene to come to rest after an action, s.
    pub settle_time: f64,
    /// Physics step of [`ExecutionMode::Kinematic`], s ([`ExecutionMode::Arm`] runs at
    /// the Franka's 1 kHz).
    pub kinematic_dt: f64,
    /// What an action asks of the bar.
    #[serde(default)]
    pub action: RetrieveAction,
    /// The sweep's settings ([`RetrieveAction::Sweep`]).
    #[serde(default)]
    pub sweep: SweepConfig,
}

/// What a Retrieve action asks of the bar.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RetrieveAction {
    /// The bar's next pose in the pull frame, slid there held at its centre (the paper's).
    #[default]
    Slide,
    /// Held at its near end ([`SweepConfig::grip`]), the bar is set down beside the cup on the
    /// frame's `-n` side (away from the table's middle) pointing away from the goal (`-d`),
    /// then turned about the hand
    /// towards the cup: `a0` spans [`SweepConfig::short`] (how far towards the goal from the
    /// cup the grip is set down), `a1` [`SweepConfig::gap`] (the bar's side from the cup's
    /// footprint), `a2` [`SweepConfig::turn`]. Within the Panda's reach where the slide is not
    /// (docs/figures.md, "Retrieve by sweeping").
    Sweep,
}

/// Ranges of [`RetrieveAction::Sweep`]'s actions: the bundle's `[motion]` for a sweep.
pub use orl_skills::retrieve::SweepSpace as SweepConfig;

impl Default for RetrieveConfig {
    fn default() -> Self {
        Self {
            mode: ExecutionMode::Kinematic,
            object: "cup".into(),
            tool: "bar".into(),
            max_steps: 20,
            success_reward: 20.0,
            off_table_penalty: 5.0,
            step_cost: 1.0,
            goal_radius: [0.35, 0.6],
            goal_margin: 0.05,
            goal_tolerance: 0.05,
            along: [-0.4, 1.0],
            lateral: [-0.3, 0.3],
            relative_yaw: 2.0,
            bar_x: [0.3, 1.25],
            bar_y: [-0.4, 0.4],
            speed: EffectorSpeed {
                linear: 0.2,
                yaw: 1.0,
                ramp: 0.3,
            },
            settle_time: 1.0,
            kinematic_dt: 0.002,
            action: RetrieveAction::Slide,
            sweep: SweepConfig::default(),
        }
    }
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

pub use orl_skills::retrieve::Sweep;
pub(crate) use orl_skills::retrieve::fold_half_turn;
use orl_skills::retrieve::{span, unspan};

/// What one step does with the bar.
enum BarMotion {
    Slide {
        target_xy: [f64; 2],
        yaw: f64,
        grip: Option<f64>,
    },
    Sweep(Sweep),
}

/// ChaCha stream of the episode seed the goal is drawn from.
const GOAL_STREAM: u64 = 1;

struct Episode {
    scene: SceneInstance,
    cell: Cell,
    goal: [f64; 2],
    steps: u32,
    done: bool,
}

/// Angle of a pose's z axis (an object's up axis: scenarios stand them along z) from the
/// vertical, degrees.
fn tilt_deg(pose: &Isometry3<f64>) -> f64 {
    (pose.rotation * nalgebra::Vector3::z())
        .z
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// The sweep demonstrator's grid: the grip set down at `SWEEP_GRID.0 + 1` distances short of
/// the cup across the action's range, turned by `SWEEP_GRID.1 + 1` angles across its range.
const SWEEP_GRID: (u32, u32) = (8, 26);
/// The demonstrator's gap between the bar and the cup's footprint at the set-down, m.
const SWEEP_GAP: f64 = 0.01;
/// Half-size of the table [`SweepEnds`] are measured on, m: wider than any sweep reaches.
const SWEEP_MODEL_TABLE_HALF: f64 = 1.5;

/// Where each sweep of the demonstrator's grid leaves the cup, in the pull frame (the cup at
/// its origin, the goal along +x), as measured in the kinematic cell; `None` where the cup
/// slid off the bar's far end or the cell refused the sweep. Measured, not modelled: a cup
/// does not ride round the grip at its distance (the arc the first demonstrator assumed) but
/// slides out along the bar as it turns (at 0.08 m from the grip by 0.03 m, at 0.16 m by
/// 0.08 m), and from 0.2 m it slides off the end: the model's ends were 0.14 m from where
/// the cups went (median), and 40 of 720 steps swept the cup off the table.
struct SweepEnds {
    gap: f64,
    /// Row-major over (short, turn).
    ends: Vec<Option<nalgebra::Vector2<f64>>>,
}

impl SweepEnds {
    /// The action of grid cell `(i, k)`.
    fn action(&self, w: &SweepConfig, i: u32, k: u32) -> Vec<f32> {
        let short = w.short[0] + (w.short[1] - w.short[0]) * f64::from(i) / f64::from(SWEEP_GRID.0);
        let turn = w.turn[0] + (w.turn[1] - w.turn[0]) * f64::from(k) / f64::from(SWEEP_GRID.1);
        vec![
            unspan(w.short, short) as f32,
            unspan(w.gap, self.gap) as f32,
            unspan(w.turn, turn) as f32,
        ]
    }

    /// Where grid cell `(i, k)` left the cup, if it stayed on the bar.
    fn at(&self, i: u32, k: u32) -> Option<nalgebra::Vector2<f64>> {
        *self.ends.get((i * (SWEEP_GRID.1 + 1) + k) as usize)?
    }
}

/// The Retrieve environment.
pub struct RetrieveEnv {
    scenario: Scenario,
    /// The object's table in the scenario (the pull frame's side of room).
    table: TableTop,
    config: RetrieveConfig,
    observation_space: BoxSpace,
    action_space: BoxSpace,
    episode: Option<Episode>,
    /// The sweep demonstrator's model, measured once on first use with the cup and bar of
    /// that episode (their sizes and frictions: the other episodes' cups differ a little).
    sweep_ends: std::sync::OnceLock<SweepEnds>,
}

impl RetrieveEnv {
    /// Checks the configuration against the scenario: the object and the tool must exist.
    pub fn new(scenario: Scenario, config: RetrieveConfig) -> Result<Self, EnvError> {
        positive("goal_tolerance", config.goal_tolerance)?;
        positive("settle_time", config.settle_time)?;
        positive("kinematic_dt", config.kinematic_dt)?;
        if config.goal_margin < 0.0 || !config.goal_margin.is_finite() {
            return Err(EnvError::Config {
                field: "goal_margin",
                value: config.goal_margin.to_string(),
                reason: "must be finite and >= 0".into(),
            });
        }
        let [r0, r1] = config.goal_radius;
        if !(r0.is_finite() && r1.is_finite() && 0.0 <= r0 && r0 < r1) {
            return Err(EnvError::Config {
                field: "goal_radius",
                value: format!("{:?}", config.goal_radius),
                reason: "must be [low, high] with 0 <= low < high".into(),
            });
        }
        if config.max_steps == 0 {
            return Err(EnvError::Config {
                field: "max_steps",
                value: "0".into(),
                reason: "must be at least 1".into(),
            });
        }
        positive("relative_yaw", config.relative_yaw)?;
        for (field, [lo, hi]) in [
            ("along", config.along),
            ("lateral", config.lateral),
            ("bar_x", config.bar_x),
            ("bar_y", config.bar_y),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(EnvError::Config {
                    field,
                    value: format!("{:?}", [lo, hi]),
                    reason: "must be [low, high] with low < high".into(),
                });
            }
        }
        config.speed.validate()?;
        let w = &config.sweep;
        for (field, [lo, hi]) in [
            ("sweep.short", w.short),
            ("sweep.gap", w.gap),
            ("sweep.turn", w.turn),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(EnvError::Config {
                    field,
                    value: format!("{:?}", [lo, hi]),
                    reason: "must be [low, high] with low <= high".into(),
                });
            }
        }
        if !(w.turn[0] >= 0.0 && w.turn[1] < PI && w.grip.is_finite()) {
            return Err(EnvError::Config {
                field: "sweep.turn",
                value: format!("{:?}", w.turn),
                reason: "must lie in [0, pi): the hand turns the shorter way".into(),
            });
        }
        let nominal = scenario.nominal();
        for name in [&config.object, &config.tool] {
            if nominal.object(name).is_none() {
                return Err(EnvError::Scene {
                    scenario: scenario.name.clone(),
                    message: format!("no object `{name}` (set in RetrieveConfig)"),
                });
            }
        }
        let y = 1.2f32;
        let half = FRAC_PI_2 as f32;
        let observation_space = BoxSpace::vector(&[
            (-0.5, 1.2),
            (-y, y),
            (-half, half),
            (0.0, 1.2),
            (-y, y),
            (-half, half),
            (0.0, 1.2),
            (-y, y),
            (-1.5, 1.5),
            (-1.5, 1.5),
            (-half, half),
            (0.0, 1.5),
        ]);
        let table = nominal
            .object(&config.object)
            .and_then(|o| nominal.table(&o.support))
            .map(|t| TableTop {
                centre: t.pose.translation.vector.xy(),
                half: t.half_extents.xy(),
            })
            .ok_or_else(|| EnvError::Scene {
                scenario: scenario.name.clone(),
                message: format!("`{}` stands on no table", config.object),
            })?;
        Ok(Self {
            scenario,
            table,
            config,
            observation_space,
            action_space: BoxSpace::uniform(vec![3], -1.0, 1.0),
            episode: None,
            sweep_ends: std::sync::OnceLock::new(),
        })
    }

    /// [`RetrieveEnv::new`] of a scenario file.
    pub fn load(path: impl AsRef<Path>, config: RetrieveConfig) -> Result<Self, EnvError> {
        Self::new(Scenario::load(path)?, config)
    }

    /// The settings.
    pub fn config(&self) -> &RetrieveConfig {
        &self.config
    }

    /// The running episode's scene as drawn (initial poses, sizes, frictions).
    pub fn scene(&self) -> Option<&SceneInstance> {
        self.episode.as_ref().map(|e| &e.scene)
    }

    /// The bar pose (world `(x, y)` and yaw) an action asks for in the running episode.
    pub fn bar_target(&self, action: &[f32]) -> Result<([f64; 2], f64), EnvError> {
        let obs = self.observe_running()?;
        Ok(self.target_of(&PullFrame::of_observation(&obs, &self.table), action))
    }

    fn target_of(&self, frame: &PullFrame, action: &[f32]) -> ([f64; 2], f64) {
        let a = |i: usize| f64::from(action[i]);
        let c = &self.config;
        let (xy, yaw) = frame.to_world(
            span(c.along, a(0)),
            span(c.lateral, a(1)),
            c.relative_yaw * a(2),
        );
        (
            [
                xy.x.clamp(c.bar_x[0], c.bar_x[1]),
                xy.y.clamp(c.bar_y[0], c.bar_y[1]),
            ],
            yaw,
        )
    }

    /// The action that asks for the bar at `(along, lateral, yaw)` of the running
    /// episode's pull frame (clamped into the action space).
    pub fn action_for(&self, along: f64, lateral: f64, yaw: f64) -> Vec<f32> {
        let c = &self.config;
        vec![
            unspan(c.along, along) as f32,
            unspan(c.lateral, lateral) as f32,
            (yaw / c.relative_yaw).clamp(-1.0, 1.0) as f32,
        ]
    }

    /// The running episode's pull frame.
    pub fn pull_frame(&self) -> Result<PullFrame, EnvError> {
        Ok(PullFrame::of_observation(
            &self.observe_running()?,
            &self.table,
        ))
    }

    fn observe_running(&self) -> Result<Vec<f32>, EnvError> {
        if self.episode.is_none() {
            return Err(EnvError::NotRunning);
        }
        Ok(self.observe())
    }

    /// Draws a goal for `scene` from `rng`: uniform over the object's table inside the
    /// goal ring.
    pub fn draw_goal(
        &self,
        scene: &SceneInstance,
        rng: &mut impl Rng,
    ) -> Result<[f64; 2], EnvError> {
        let table = self.support(scene)?;
        let reach = table.half_extents.xy().norm();
        let c = table.pose.translation.vector;
        let [r0, r1] = self.config.goal_radius;
        for _ in 0..10_000 {
            let x = c.x + rng.random_range(-reach..reach);
            let y = c.y + rng.random_range(-reach..reach);
            let base = scene.robot.base.translation.vector;
            let r = (x - base.x).hypot(y - base.y);
            if (r0..=r1).contains(&r) && table.covers_xy(x, y, self.config.goal_margin) {
                return Ok([x, y]);
            }
        }
        Err(EnvError::Scene {
            scenario: scene.scenario.clone(),
            message: format!(
                "no point of `{}` lies {r0} to {r1} m from the robot base",
                table.name
            ),
        })
    }

    fn support<'a>(&self, scene: &'a SceneInstance) -> Result<&'a orl_scenario::Table, EnvError> {
        scene
            .object(&self.config.object)
            .and_then(|o| scene.table(&o.support))
            .ok_or_else(|| EnvError::Scene {
                scenario: scene.scenario.clone(),
                message: format!("no object `{}` on a table", self.config.object),
            })
    }

    /// Starts an episode in `scene` (drawn by the caller, for example a data generator's
    /// chosen initial state) with sub-goal `goal`.
    pub fn reset_to(&mut self, scene: SceneInstance, goal: [f64; 2]) -> Result<Vec<f32>, EnvError> {
        for name in [&self.config.object, &self.config.tool] {
            if scene.object(name).is_none() {
                return Err(EnvError::Scene {
                    scenario: scene.scenario.clone(),
                    message: format!("no object `{name}`"),
                });
            }
        }
        if !goal.iter().all(|g| g.is_finite()) {
            return Err(EnvError::Config {
                field: "goal",
                value: format!("{goal:?}"),
                reason: "must be finite".into(),
            });
        }
        let cell = Cell::new(&scene, self.config.mode, self.config.kinematic_dt)?;
        self.episode = Some(Episode {
            scene,
            cell,
            goal,
            steps: 0,
            done: false,
        });
        Ok(self.observe())
    }

    fn observe(&self) -> Vec<f32> {
        let e = self.episode.as_ref().expect("running episode");
        let bar = e.cell.body_pose(&self.config.tool);
        let obj = e.cell.body_pose(&self.config.object);
        let state = [
            bar.translation.x as f32,
            bar.translation.y as f32,
            fold_half_turn(yaw_of(&bar)) as f32,
            obj.translation.x as f32,
            obj.translation.y as f32,
            fold_half_turn(yaw_of(&obj)) as f32,
        ];
        self.policy_observation(&state, [e.goal[0] as f32, e.goal[1] as f32])
    }

    /// The policy's observation for a state `[bar x, y, yaw, cup x, y, yaw]` and a goal:
    /// what the planner feeds the exported policy (the derived pull-frame elements
    /// included).
    pub fn policy_observation(&self, state: &[f32; 6], goal: [f32; 2]) -> Vec<f32> {
        orl_skills::retrieve::pull_observation(state, goal, &self.table, |o| {
            self.observation_space.clamp(o)
        })
    }

    fn fell(scene: &SceneInstance, name: &str, pose: &Isometry3<f64>) -> bool {
        let top = scene
            .object(name)
            .and_then(|o| scene.table(&o.support))
            .map_or(0.0, |t| t.top_z());
        pose.translation.z < top
    }
}

impl Env for RetrieveEnv {
    fn observation_space(&self) -> &BoxSpace {
        &self.observation_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action_space
    }

    fn reset(&mut self, seed: u64) -> Result<Vec<f32>, EnvError> {
        let scene = self.scenario.instantiate(seed)?;
        // The scenario draws from stream 0 of the same seed.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(GOAL_STREAM);
        let goal = self.draw_goal(&scene, &mut rng)?;
        self.reset_to(scene, goal)
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        if self.episode.as_ref().is_none_or(|e| e.done) {
            return Err(EnvError::NotRunning);
        }
        self.action_space.check_action(action)?;
        if self.config.action == RetrieveAction::Sweep {
            let sweep = self.sweep_of(action)?;
            return self.move_bar(BarMotion::Sweep(sweep));
        }
        let (target_xy, yaw) = self.bar_target(action)?;
        let e = self.episode.as_ref().expect("checked");
        // The bar looks the same turned half a turn: turn the shorter way.
        let now = yaw_of(&e.cell.body_pose(&self.config.tool));
        let yaw = now + fold_half_turn(yaw - now);
        self.move_bar(BarMotion::Slide {
            target_xy,
            yaw,
            grip: None,
        })
    }

    /// The demonstrator's action, if it has one (see [`Env::demonstration`]).
    fn demonstration(&self) -> Option<Vec<f32>> {
        self.demonstration_action()
    }

    fn goal_layout(&self) -> Option<crate::GoalLayout> {
        self.layout()
    }

    fn effect_state(&self) -> Option<EffectState> {
        self.effect()
    }
}

impl RetrieveEnv {
    /// The sweep demonstrator: of a grid of set-down places (the grip 5 to 25 cm short of
    /// the cup, 1 cm beside it) and turns, the sweep that leaves the cup nearest its goal by
    /// [`SweepEnds`] (where each sweep of the grid was measured to leave a cup in this
    /// cell); sweeps the cup slid off the bar's end in are not proposed. Greedy: a goal
    /// farther than one sweep brings the cup is approached step by step.
    fn sweep_demonstration(&self) -> Option<Vec<f32>> {
        let e = self.episode.as_ref().filter(|e| !e.done)?;
        let w = &self.config.sweep;
        let obs = self.observe();
        let frame = PullFrame::of_observation(&obs, &self.table);
        let goal = frame.to_local(nalgebra::Vector2::from(e.goal), 0.0);
        let goal = nalgebra::Vector2::new(goal.0, goal.1);
        let ends = self
            .sweep_ends
            .get_or_init(|| self.measure_sweep_ends(&e.scene));
        let mut grid: Vec<_> = (0..=SWEEP_GRID.0)
            .flat_map(|i| (0..=SWEEP_GRID.1).map(move |k| (i, k)))
            .filter_map(|(i, k)| {
                let at = ends.at(i, k)?;
                Some(((at - goal).norm(), ends.action(w, i, k)))
            })
            .collect();
        grid.sort_by(|a, b| a.0.total_cmp(&b.0));
        let in_reach = grid.iter().map(|(_, a)| a).find(|a| {
            self.sweep_of(a).is_ok_and(|s| {
                e.cell
                    .sweep_in_reach(&e.scene, &self.config.tool, &s)
                    .is_ok()
            })
        });
        // None in reach: the nearest, which the step refuses with the reason.
        in_reach.or_else(|| grid.first().map(|(_, a)| a)).cloned()
    }

    /// Measures [`SweepEnds`] for `scene`'s cup and bar: each sweep of the demonstrator's grid
    /// carried out once in the kinematic cell, from the cup alone at the centre of its
    /// table, the table widened so that no sweep reaches its border.
    fn measure_sweep_ends(&self, scene: &SceneInstance) -> SweepEnds {
        let c = &self.config;
        let w = &c.sweep;
        let gap = SWEEP_GAP.clamp(w.gap[0], w.gap[1]);
        let mut scene = scene.clone();
        scene
            .objects
            .retain(|o| o.name == c.object || o.name == c.tool);
        let (cup_radius, bar_half_width) = self.sweep_sizes(&scene);
        let bar_half_length = match scene.object(&c.tool).map(|o| o.shape) {
            Some(orl_scenario::Shape::Cuboid { half_extents }) => half_extents.x,
            Some(s) => s.footprint_radius(),
            None => 0.0,
        };
        let mut ends = SweepEnds {
            gap,
            ends: Vec::new(),
        };
        let Some(support) = scene.object(&c.object).map(|o| o.support.clone()) else {
            return ends;
        };
        let Some(table) = scene.tables.iter_mut().find(|t| t.name == support) else {
            return ends;
        };
        table.half_extents.x = SWEEP_MODEL_TABLE_HALF;
        table.half_extents.y = SWEEP_MODEL_TABLE_HALF;
        let centre = table.pose.translation.vector.xy();
        let top = TableTop {
            centre,
            half: nalgebra::Vector2::repeat(SWEEP_MODEL_TABLE_HALF),
        };
        if let Some(cup) = scene.objects.iter_mut().find(|o| o.name == c.object) {
            cup.pose.translation.x = centre.x;
            cup.pose.translation.y = centre.y;
        }
        // The goal towards the robot's base, as the scenarios' rings put it.
        let towards_base = if centre.norm() > 1e-6 {
            -centre.normalize()
        } else {
            nalgebra::Vector2::x()
        };
        let frame = PullFrame::new(centre, centre + towards_base * 0.3, &top);
        for i in 0..=SWEEP_GRID.0 {
            for k in 0..=SWEEP_GRID.1 {
                let action = ends.action(w, i, k);
                let sweep = w.sweep(&action, &frame, cup_radius, bar_half_width);
                let end = Cell::new(&scene, ExecutionMode::Kinematic, c.kinematic_dt)
                    .ok()
                    .and_then(|mut cell| {
                        cell.set_down_and_turn(&scene, &c.tool, &sweep, &c.speed)
                            .ok()?;
                        cell.settle(&[&c.object, &c.tool], c.settle_time);
                        let cup = cell.body_pose(&c.object).translation.vector;
                        // Slid off the bar's end: where it stops is no sweep's doing.
                        let along = (cell
                            .body_pose(&c.tool)
                            .inverse_transform_point(&nalgebra::Point3::from(cup)))
                        .x;
                        (along.abs() <= bar_half_length).then(|| {
                            let (a, l, _) = frame.to_local(cup.xy(), 0.0);
                            nalgebra::Vector2::new(a, l)
                        })
                    });
                ends.ends.push(end);
            }
        }
        ends
    }

    /// One step of the running episode whose action is a slide of the bar held at `grip` (m
    /// along its axis from its centre): the grip point moves in a straight line to where the
    /// bar's centre at `target_xy` with yaw `target_yaw` puts it, the yaw turned the shorter
    /// way (the bar held off-centre is no longer the same turned half a turn); a target that
    /// keeps the grip point turns the bar about the hand. Rewarded and ended as
    /// [`Env::step`].
    pub fn step_gripped(
        &mut self,
        grip: f64,
        target_xy: [f64; 2],
        target_yaw: f64,
    ) -> Result<Step, EnvError> {
        if self.episode.as_ref().is_none_or(|e| e.done) {
            return Err(EnvError::NotRunning);
        }
        if !(grip.is_finite() && target_xy.iter().all(|v| v.is_finite()) && target_yaw.is_finite())
        {
            return Err(EnvError::Config {
                field: "gripped slide",
                value: format!("grip {grip}, target {target_xy:?}, yaw {target_yaw}"),
                reason: "must be finite".into(),
            });
        }
        self.move_bar(BarMotion::Slide {
            target_xy,
            yaw: target_yaw,
            grip: Some(grip),
        })
    }

    /// The cup's footprint radius and the bar's half-width in `scene`.
    fn sweep_sizes(&self, scene: &SceneInstance) -> (f64, f64) {
        let c = &self.config;
        let size = |name: &str, of: fn(&orl_scenario::Shape) -> f64| {
            scene.object(name).map_or(0.0, |o| of(&o.shape))
        };
        (
            size(&c.object, orl_scenario::Shape::footprint_radius),
            size(&c.tool, orl_scenario::Shape::half_width),
        )
    }

    /// The sweep a [`RetrieveAction::Sweep`] action asks for in the running episode.
    pub fn sweep_of(&self, action: &[f32]) -> Result<Sweep, EnvError> {
        let obs = self.observe_running()?;
        let frame = PullFrame::of_observation(&obs, &self.table);
        let e = self.episode.as_ref().expect("running");
        let (cup, bar) = self.sweep_sizes(&e.scene);
        Ok(self.config.sweep.sweep(action, &frame, cup, bar))
    }

    /// Where the sweep demonstrator expects its action `action` to leave the cup, in world
    /// terms, from the running episode's state: the measured end ([`SweepEnds`]) of the grid
    /// cell nearest the action; `None` where that cell slid the cup off the bar.
    pub fn expected_cup_end(&self, action: &[f32]) -> Result<Option<[f64; 2]>, EnvError> {
        let obs = self.observe_running()?;
        let frame = PullFrame::of_observation(&obs, &self.table);
        let e = self.episode.as_ref().expect("running");
        let ends = self
            .sweep_ends
            .get_or_init(|| self.measure_sweep_ends(&e.scene));
        let cell = |x: f32, n: u32| (((x + 1.0) / 2.0 * n as f32).round() as u32).min(n);
        let (i, k) = (cell(action[0], SWEEP_GRID.0), cell(action[2], SWEEP_GRID.1));
        Ok(ends.at(i, k).map(|at| {
            let world = frame.to_world(at.x, at.y, 0.0).0;
            [world.x, world.y]
        }))
    }

    fn move_bar(&mut self, motion: BarMotion) -> Result<Step, EnvError> {
        let c = &self.config;
        let e = self.episode.as_mut().expect("checked");
        let start = e.cell.time();
        let failure = match motion {
            BarMotion::Slide {
                target_xy,
                yaw,
                grip: None,
            } => e
                .cell
                .slide_tool(&e.scene, &c.tool, target_xy, yaw, &c.speed),
            BarMotion::Slide {
                target_xy,
                yaw,
                grip: Some(g),
            } => e
                .cell
                .slide_tool_gripped(&e.scene, &c.tool, g, target_xy, yaw, &c.speed),
            BarMotion::Sweep(w) => e.cell.set_down_and_turn(&e.scene, &c.tool, &w, &c.speed),
        }
        .err();
        e.cell.settle(&[&c.object, &c.tool], c.settle_time);
        e.steps += 1;
        let obj = e.cell.body_pose(&c.object);
        let bar = e.cell.body_pose(&c.tool);
        let off_table =
            Self::fell(&e.scene, &c.object, &obj) || Self::fell(&e.scene, &c.tool, &bar);
        let toppled = tilt_deg(&obj) > crate::env::TOPPLED_TILT_DEG;
        let distance = (obj.translation.vector.xy() - nalgebra::Vector2::from(e.goal)).norm();
        let success = !off_table && !toppled && distance <= c.goal_tolerance;
        let reward = if success {
            c.success_reward
        } else if off_table || toppled {
            -c.off_table_penalty
        } else {
            -c.step_cost
        };
        let terminated = success || off_table || toppled;
        let truncated = !terminated && (failure.is_some() || e.steps >= c.max_steps);
        e.done = terminated || truncated;
        let info = StepInfo {
            success,
            off_table,
            toppled,
            execution_failure: failure,
            episode_step: e.steps,
            sim_time: e.cell.time() - start,
            effect: EffectState {
                object: obj,
                tool: Some(bar),
                goal: Some(e.goal),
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

    /// The square demonstrator in the kinematic mode; within the arm's reach (the other two
    /// modes) the one that turns to oblique pulls where the square one is out of reach.
    fn demonstration_action(&self) -> Option<Vec<f32>> {
        if self.config.action == RetrieveAction::Sweep {
            return self.sweep_demonstration();
        }
        let e = self.episode.as_ref().filter(|e| !e.done)?;
        let observation = self.observe();
        let (along, lateral, yaw) = match e.cell.reach() {
            None => crate::retrieve_expert::expert_bar_pose(&observation, &self.table),
            Some(reach) => {
                let shape = e.scene.object(&self.config.tool)?.shape;
                let bar_z = e.cell.body_pose(&self.config.tool).translation.z;
                let cup = [e
                    .cell
                    .body_pose(&self.config.object)
                    .translation
                    .vector
                    .xy()];
                let cup_radius = e
                    .scene
                    .object(&self.config.object)?
                    .shape
                    .footprint_radius();
                let pose = |(xy, yaw): (nalgebra::Vector2<f64>, f64)| {
                    nalgebra::Isometry3::from_parts(
                        nalgebra::Translation3::new(xy.x, xy.y, bar_z),
                        nalgebra::UnitQuaternion::from_axis_angle(
                            &nalgebra::Vector3::z_axis(),
                            yaw,
                        ),
                    )
                };
                crate::retrieve_expert::expert_bar_pose_in_reach(
                    &observation,
                    &self.table,
                    cup_radius,
                    |from, to| {
                        crate::cell::slide_grasp(&shape, &pose(from), &pose(to), &cup, reach)
                            .is_ok()
                    },
                )
            }
        };
        Some(self.action_for(along, lateral, yaw))
    }

    fn layout(&self) -> Option<crate::GoalLayout> {
        Some(crate::GoalLayout {
            goal: 6..8,
            achieved: 3..5,
            tolerance: self.config.goal_tolerance as f32,
            success_reward: self.config.success_reward,
            step_cost: self.config.step_cost,
            derive: Some({
                let table = self.table;
                crate::env::Derive::new(move |obs: &mut [f32]| {
                    crate::retrieve_expert::write_pull_features(obs, &table)
                })
            }),
        })
    }

    fn effect(&self) -> Option<EffectState> {
        let e = self.episode.as_ref()?;
        Some(EffectState {
            object: e.cell.body_pose(&self.config.object),
            tool: Some(e.cell.body_pose(&self.config.tool)),
            goal: Some(e.goal),
        })
    }
}
