//! One skill execution, in either mode: the effector's straight-line motion, settling, and
//! the poses and render shapes of what the effector moved.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use orl_grasps::{Grasp, GraspKind};
use orl_robot_model::LinkId;
use orl_scenario::{SceneInstance, Shape};
use orl_sim_world::depth_camera::RenderShape;

use crate::arm_cell::{ArmCell, ExecutionFailure};
use crate::env::{EnvError, ExecutionMode};
use crate::line_profile::LineProfile;
use crate::reach::HandReach;
use crate::tabletop_cell::TabletopCell;
use orl_skills::retrieve::Sweep;

/// How fast the effector moves along a line.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EffectorSpeed {
    /// Cruise speed along the line, m/s.
    pub linear: f64,
    /// Cruise yaw rate, rad/s.
    pub yaw: f64,
    /// Duration of each speed ramp, s.
    pub ramp: f64,
}

impl EffectorSpeed {
    /// Refuses a speed, yaw rate or ramp that is not finite and positive.
    pub fn validate(&self) -> Result<(), EnvError> {
        for (field, v) in [
            ("speed.linear", self.linear),
            ("speed.yaw", self.yaw),
            ("speed.ramp", self.ramp),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EnvError::Config {
                    field,
                    value: v.to_string(),
                    reason: "must be finite and > 0".into(),
                });
            }
        }
        Ok(())
    }
}

/// Settling after a motion: the skill's bodies slower than these for `quiet_cycles` in a
/// row, or `max_time` elapsed.
const SETTLE_LINEAR: f64 = 2e-3;
const SETTLE_ANGULAR: f64 = 2e-2;
const SETTLE_QUIET_CYCLES: u32 = 20;

/// Height of the bar above its resting place while the hand slides or turns it
/// ([`ExecutionMode::Arm`]): dragged along the table it would twist in the fingers.
const SLIDE_LIFT: f64 = orl_skills::SweepMotion::TURN_LIFT;
/// The fingertips' distance below the TCP.
const FINGERTIP_BELOW_TCP: f64 = orl_skills::EdgePushMotion::FINGERTIP_BELOW_TCP;
/// Height the hand lifts a tool to before it carries it elsewhere, m.
pub(crate) const CARRY_LIFT: f64 = orl_skills::SweepMotion::CARRY_LIFT;
/// Straight lift after a slide or push, m: the joint-space transit home that follows dips
/// below the straight line it replaces.
const RETREAT: f64 = 0.2;
/// The sweep's lift after it lets go of the tool, and the height its carry ends at above the
/// set-down where the reach needs it, m.
const SWEEP_CLEARANCE: f64 = orl_skills::SweepMotion::CLEARANCE;
/// Opening before a grasp, m.
const OPEN_WIDTH: f64 = 0.08;

/// The TCP pointing straight down, its closing axis turned by `yaw`.
fn top_down(position: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(position), orl_grasps::top_down(yaw))
}

/// Yaw of a pose's x axis in the table plane.
pub(crate) fn yaw_of(pose: &Isometry3<f64>) -> f64 {
    let x = pose.rotation * Vector3::x();
    x.y.atan2(x.x)
}

pub(crate) enum Cell {
    Kinematic {
        cell: Box<TabletopCell>,
        /// The arm's reach, checked before each motion ([`ExecutionMode::KinematicInReach`]).
        reach: Option<Box<HandReach>>,
    },
    Arm {
        arm: Box<ArmCell>,
        /// For choosing the grasp of the bar, as the kinematic mode in reach does.
        reach: Box<HandReach>,
    },
}

impl Cell {
    pub fn new(
        scene: &SceneInstance,
        mode: ExecutionMode,
        kinematic_dt: f64,
    ) -> Result<Self, EnvError> {
        let kinematic = |reach| Cell::Kinematic {
            cell: Box::new(TabletopCell::new(
                scene,
                kinematic_dt,
                orl_sim_world::SimConfig::default().solver_iterations,
            )),
            reach,
        };
        Ok(match mode {
            ExecutionMode::Kinematic => kinematic(None),
            ExecutionMode::KinematicInReach => kinematic(Some(Box::new(HandReach::new(scene)?))),
            ExecutionMode::Arm => Cell::Arm {
                arm: Box::new(ArmCell::new(scene)?),
                reach: Box::new(HandReach::new(scene)?),
            },
        })
    }

    /// The arm's reach, in the modes that respect it.
    pub fn reach(&self) -> Option<&HandReach> {
        match self {
            Cell::Kinematic { reach, .. } => reach.as_deref(),
            Cell::Arm { reach, .. } => Some(reach),
        }
    }

    /// Positions in the table plane of the scene's objects other than `name`, where the
    /// simulation has them now.
    fn others_xy(&self, scene: &SceneInstance, name: &str) -> Vec<Vector2<f64>> {
        scene
            .objects
            .iter()
            .filter(|o| o.name != name)
            .map(|o| {
                let pose = match self {
                    Cell::Kinematic { cell, .. } => cell.body_pose(&o.name),
                    Cell::Arm { arm, .. } => arm.world.body_pose(&o.name).ok(),
                };
                pose.unwrap_or(o.pose).translation.vector.xy()
            })
            .collect()
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        match self {
            Cell::Kinematic { cell, .. } => cell.time(),
            Cell::Arm { arm, .. } => arm.world.time(),
        }
    }

    pub fn body_pose(&self, name: &str) -> Isometry3<f64> {
        match self {
            Cell::Kinematic { cell, .. } => cell.body_pose(name),
            Cell::Arm { arm, .. } => arm.world.body_pose(name).ok(),
        }
        .unwrap_or_else(|| panic!("body `{name}` checked at reset"))
    }

    /// Slides the tool from where it is to `target` (its pose on the table; z and tilt are
    /// the tool's own) in a straight line at constant speed, the yaw turned uniformly.
    pub fn slide_tool(
        &mut self,
        scene: &SceneInstance,
        tool: &str,
        target_xy: [f64; 2],
        target_yaw: f64,
        speed: &EffectorSpeed,
    ) -> Result<(), ExecutionFailure> {
        self.slide(scene, tool, target_xy, target_yaw, None, speed)
    }

    /// As [`Cell::slide_tool`], the tool held at `grip` (m along its own x axis from its
    /// centre, with the top grasp there): the grip point moves in a straight line from where
    /// it is to where `target` puts it, the yaw turned uniformly (the shorter way), in every
    /// mode. A target that keeps the grip point where it is turns the tool about the hand:
    /// a sweep.
    pub fn slide_tool_gripped(
        &mut self,
        scene: &SceneInstance,
        tool: &str,
        grip: f64,
        target_xy: [f64; 2],
        target_yaw: f64,
        speed: &EffectorSpeed,
    ) -> Result<(), ExecutionFailure> {
        if !grip.is_finite() {
            return Err(format!("grip offset {grip} is not finite"));
        }
        self.slide(scene, tool, target_xy, target_yaw, Some(grip), speed)
    }

    fn slide(
        &mut self,
        scene: &SceneInstance,
        tool: &str,
        target_xy: [f64; 2],
        target_yaw: f64,
        grip: Option<f64>,
        speed: &EffectorSpeed,
    ) -> Result<(), ExecutionFailure> {
        let start = self.body_pose(tool);
        let target = Isometry3::from_parts(
            Translation3::new(target_xy[0], target_xy[1], start.translation.z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), target_yaw),
        );
        // The point that moves in a straight line: the grip, else the tool's centre.
        let held_at = Translation3::new(grip.unwrap_or(0.0), 0.0, 0.0);
        let profile = held_line(&start, &target, &held_at, speed);
        let others = self.others_xy(scene, tool);
        let grasp = |reach: &HandReach| -> Result<Grasp, ExecutionFailure> {
            let shape = tool_shape(scene, tool)?;
            match grip {
                None => slide_grasp(&shape, &start, &target, &others, reach),
                Some(g) => {
                    choose_slide_grasp(grip_grasps(&shape, g), &start, &target, &others, reach)
                }
            }
        };
        match self {
            Cell::Kinematic { cell, reach } => {
                if let Some(reach) = reach {
                    grasp(reach)?;
                }
                cell.set_held(tool, true);
                kinematic_line(cell, tool, &start, &target, &held_at, &profile);
                cell.set_held(tool, false);
                Ok(())
            }
            Cell::Arm { arm, reach } => {
                let grasp = grasp(reach)?;
                let approach = grasp.approach;
                let phase = |name: &'static str| move |e: String| format!("{name}: {e}");
                arm.move_fingers(OPEN_WIDTH).map_err(phase("opening"))?;
                let approach_profile = LineProfile::new(&[(approach, speed.linear)], speed.ramp);
                // The approach, the lift and the slide with the bar as the grasp plans it.
                let lift = Translation3::new(0.0, 0.0, SLIDE_LIFT);
                let lift_profile = LineProfile::new(&[(SLIDE_LIFT, speed.linear)], speed.ramp);
                let above = arm
                    .line_start(
                        &grasp.pregrasp_pose(&start),
                        &[
                            (grasp.tcp_pose(&start), &approach_profile),
                            (lift * grasp.tcp_pose(&start), &lift_profile),
                            (lift * grasp.tcp_pose(&target), &profile),
                        ],
                    )
                    .map_err(phase("transit to the bar"))?;
                arm.move_joints(above)
                    .map_err(phase("transit to the bar"))?;
                arm.line(&grasp.tcp_pose(&start), &approach_profile)
                    .map_err(phase("approach"))?;
                arm.grasp(tool).map_err(phase("grasp"))?;
                arm.shift(Vector3::z() * SLIDE_LIFT, speed.linear, speed.ramp)
                    .map_err(phase("lift"))?;
                let held = arm.world.body_pose(tool).map_err(|e| e.to_string())?;
                let tool_to_tcp = held.inverse() * arm.world.tcp_pose();
                let lifted = Translation3::new(0.0, 0.0, held.translation.z - start.translation.z);
                arm.line(&(lifted * target * tool_to_tcp), &profile)
                    .map_err(phase("slide"))?;
                arm.shift(-Vector3::z() * SLIDE_LIFT, speed.linear, speed.ramp)
                    .map_err(phase("lower"))?;
                arm.move_fingers(OPEN_WIDTH).map_err(phase("release"))?;
                arm.shift(Vector3::z() * RETREAT, speed.linear, speed.ramp)
                    .map_err(phase("retreat"))?;
                arm.go_home().map_err(phase("transit home"))
            }
        }
    }

    /// Picks the tool up at `grip` (m along its x axis from its centre, the top grasp there),
    /// lifts it [`CARRY_LIFT`], carries it to above `set_down` (its pose on the table; z is
    /// the tool's own), lowers it to just above the table and turns it about the grip to yaw
    /// `turn_to` (the shorter way): a sweep, in one grasp. A tool that looks the same turned
    /// half a turn (a box, a cylinder) is gripped at whichever end the hand reaches. With the
    /// arm the carry is a joint-space transit with the tool in the hand, checked against the
    /// scene (a straight carry runs the wrist through fast turns); the set-down and the turn
    /// are straight lines. Refused before anything moves when the set-down pose overlaps
    /// another object's footprint, or (the modes that respect the reach) when the hand could
    /// not follow the path, or (with the arm) when no configuration starts its lines.
    pub fn set_down_and_turn(
        &mut self,
        scene: &SceneInstance,
        tool: &str,
        sweep: &Sweep,
        speed: &EffectorSpeed,
    ) -> Result<(), ExecutionFailure> {
        let plan = self.plan_sweep(scene, tool, sweep, speed)?;
        let SweepPlan {
            start,
            down,
            turned,
            held_at,
            ..
        } = plan;
        let lift = Translation3::new(0.0, 0.0, CARRY_LIFT);
        let line =
            |from: &Isometry3<f64>, to: &Isometry3<f64>| held_line(from, to, &held_at, speed);
        match self {
            Cell::Kinematic { cell, .. } => {
                let lifted_start = lift * start;
                let lifted_down = lift * down;
                cell.set_held(tool, true);
                for (from, to) in [
                    (&start, &lifted_start),
                    (&lifted_start, &lifted_down),
                    (&lifted_down, &down),
                    (&down, &turned),
                ] {
                    kinematic_line(cell, tool, from, to, &held_at, &line(from, to));
                }
                cell.set_held(tool, false);
                Ok(())
            }
            Cell::Arm { arm, .. } => {
                let ArmSweep {
                    grasp,
                    pregrasp,
                    carry_end,
                } = plan.arm.expect("planned with the arm");
                let phase = |name: &'static str| move |e: String| format!("{name}: {e}");
                let approach = LineProfile::new(&[(grasp.approach, speed.linear)], speed.ramp);
                arm.move_fingers(OPEN_WIDTH).map_err(phase("opening"))?;
                arm.move_joints(pregrasp)
                    .map_err(phase("transit to the bar"))?;
                arm.line(&grasp.tcp_pose(&start), &approach)
                    .map_err(phase("approach"))?;
                arm.grasp(tool).map_err(phase("grasp"))?;
                arm.shift(Vector3::z() * CARRY_LIFT, speed.linear, speed.ramp)
                    .map_err(phase("lift"))?;
                // Where the hand really holds the tool (in the frame the sweep was planned
                // in), for the lines that follow.
                let body = arm.world.body_pose(tool).map_err(|e| e.to_string())?;
                let held = body * (plan.body_to_frame);
                let tool_to_tcp = held.inverse() * arm.world.tcp_pose();
                let raised = |pose: &Isometry3<f64>, dz: f64| {
                    Translation3::new(0.0, 0.0, dz) * pose * tool_to_tcp
                };
                let lines = sweep_lines(&down, &turned, &held_at, speed, carry_end, raised);
                let lines: Vec<_> = lines.iter().map(|(p, l)| (*p, l)).collect();
                // The carry is checked with the tool in the hand, where it will be.
                arm.hold(tool, None)?;
                let carry = arm
                    .line_start(&raised(&down, carry_end), &lines)
                    .and_then(|above| arm.move_joints(above));
                arm.unhold()?;
                carry.map_err(phase("carry"))?;
                for ((end, profile), name) in lines.iter().zip(SWEEP_LINE_NAMES) {
                    arm.line(end, profile).map_err(phase(name))?;
                    if name == "lower" {
                        arm.move_fingers(OPEN_WIDTH).map_err(phase("release"))?;
                    }
                }
                arm.go_home().map_err(phase("transit home"))
            }
        }
    }

    /// The sweep [`Cell::set_down_and_turn`] would carry out, planned without moving: the
    /// frame of the tool it grips (the tool's own or turned half a turn), its poses, and with
    /// the arm the grasp and the configuration above the tool the arm starts from. Refused
    /// as [`Cell::set_down_and_turn`] refuses.
    pub fn plan_sweep(
        &mut self,
        scene: &SceneInstance,
        tool: &str,
        sweep: &Sweep,
        speed: &EffectorSpeed,
    ) -> Result<SweepPlan, ExecutionFailure> {
        let geometry = self.sweep_geometry(scene, tool, sweep)?;
        let ranked = self.sweep_grasps(&geometry)?;
        let SweepGeometry {
            body,
            down,
            turned,
            held_at,
            ..
        } = geometry;
        let plan = |start: Isometry3<f64>, arm| SweepPlan {
            start,
            down,
            turned,
            held_at,
            body_to_frame: body.inverse() * start,
            arm,
        };
        let Cell::Arm { arm, .. } = self else {
            return Ok(plan(ranked.map_or(body, |r| r[0].1), None));
        };
        let lift = Translation3::new(0.0, 0.0, CARRY_LIFT);
        let up = LineProfile::new(&[(CARRY_LIFT, speed.linear)], speed.ramp);
        let mut first_failure = None;
        for (g, start) in ranked.expect("the arm has its reach") {
            let approach = LineProfile::new(&[(g.approach, speed.linear)], speed.ramp);
            let planned = arm
                .line_start(
                    &g.pregrasp_pose(&start),
                    &[
                        (g.tcp_pose(&start), &approach),
                        (lift * g.tcp_pose(&start), &up),
                    ],
                )
                .map_err(|e| format!("transit to the bar: {e}"))
                .and_then(|pregrasp| {
                    // Checked with the tool in the hand as the grasp will hold it. The carry
                    // ends high where it can (clear of what the set-down comes down beside),
                    // else low (the reach shrinks with height).
                    arm.hold(tool, Some(g.object_to_tcp.inverse()))?;
                    let mut failure = String::new();
                    let mut carry_end = None;
                    for height in [CARRY_LIFT, SWEEP_CLEARANCE] {
                        let lines =
                            sweep_lines(&down, &turned, &held_at, speed, height, |p, dz| {
                                Translation3::new(0.0, 0.0, dz) * g.tcp_pose(p)
                            });
                        let lines: Vec<_> = lines.iter().map(|(p, l)| (*p, l)).collect();
                        let above = Translation3::new(0.0, 0.0, height) * g.tcp_pose(&down);
                        match arm.line_start(&above, &lines) {
                            Ok(_) => {
                                carry_end = Some(height);
                                break;
                            }
                            Err(e) => failure = e,
                        }
                    }
                    arm.unhold()?;
                    let carry_end = carry_end.ok_or_else(|| format!("carry: {failure}"))?;
                    Ok(ArmSweep {
                        grasp: g,
                        pregrasp,
                        carry_end,
                    })
                });
            match planned {
                Ok(arm) => return Ok(plan(start, Some(arm))),
                Err(e) => {
                    first_failure.get_or_insert(e);
                }
            }
        }
        Err(first_failure.unwrap_or_else(|| "no grasp of the tool".into()))
    }

    /// Whether the hand could follow the sweep [`Cell::set_down_and_turn`] describes, as far
    /// as the arm's reach tells without moving (always, in the mode without a reach): what a
    /// demonstrator asks before it proposes the sweep.
    pub fn sweep_in_reach(
        &self,
        scene: &SceneInstance,
        tool: &str,
        sweep: &Sweep,
    ) -> Result<(), ExecutionFailure> {
        let geometry = self.sweep_geometry(scene, tool, sweep)?;
        self.sweep_grasps(&geometry).map(|_| ())
    }

    /// The poses of a sweep and the grasps it could grip the tool with; refused when a value
    /// is not finite or the set-down pose overlaps another object's footprint.
    fn sweep_geometry(
        &self,
        scene: &SceneInstance,
        tool: &str,
        sweep: &Sweep,
    ) -> Result<SweepGeometry, ExecutionFailure> {
        let Sweep {
            grip,
            set_down,
            set_down_yaw,
            turn_to,
        } = *sweep;
        let values = [grip, set_down[0], set_down[1], set_down_yaw, turn_to];
        if !values.iter().all(|v| v.is_finite()) {
            return Err(format!("set-down and turn {values:?} is not finite"));
        }
        let shape = tool_shape(scene, tool)?;
        let body = self.body_pose(tool);
        let z = body.translation.z;
        let yawed = |xy: Vector2<f64>, yaw: f64| {
            Isometry3::from_parts(
                Translation3::new(xy.x, xy.y, z),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            )
        };
        let held_at = Translation3::new(grip, 0.0, 0.0);
        let down = yawed(Vector2::from(set_down), set_down_yaw);
        // Turned about the grip: the grip stays where the set-down put it.
        let grip_xy = (down * held_at).translation.vector.xy();
        let turned = {
            let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn_to);
            let centre = grip_xy - (r * held_at.vector).xy();
            yawed(centre, turn_to)
        };
        let others = self.others_xy(scene, tool);
        let others_named = scene.objects.iter().filter(|o| o.name != tool);
        for (other, &at) in others_named.zip(&others) {
            let radius = other.shape.footprint_radius();
            if let Some(clear) = footprint_clearance(&shape, &down, at, radius)
                && clear < 0.0
            {
                return Err(format!(
                    "the set-down pose of `{tool}` overlaps `{}` by {:.3} m",
                    other.name, -clear
                ));
            }
        }
        // Every tool shape (a box, a cylinder) looks the same turned half a turn.
        let half_turn = Isometry3::rotation(Vector3::z() * std::f64::consts::PI);
        let frames = match shape {
            Shape::Cuboid { .. } | Shape::Cylinder { .. } => [body, body * half_turn],
        };
        let candidates = frames
            .iter()
            .flat_map(|f| grip_grasps(&shape, grip).into_iter().map(|g| (g, *f)))
            .collect();
        Ok(SweepGeometry {
            body,
            down,
            turned,
            held_at,
            candidates,
            others,
        })
    }

    /// The grasps of `geometry` whose path the hand can follow, best first
    /// ([`rank_grasps`]); `None` in the mode without a reach.
    fn sweep_grasps(
        &self,
        geometry: &SweepGeometry,
    ) -> Result<Option<Vec<FramedGrasp>>, ExecutionFailure> {
        let Some(reach) = self.reach() else {
            return Ok(None);
        };
        let lift = Translation3::new(0.0, 0.0, CARRY_LIFT);
        let above = Translation3::new(0.0, 0.0, SWEEP_CLEARANCE);
        let path = |g: &Grasp, start: &Isometry3<f64>| {
            let end = g.tcp_pose(&geometry.turned);
            vec![
                g.pregrasp_pose(start),
                g.tcp_pose(start),
                lift * g.tcp_pose(start),
                // The carry is no line: only its ends are checked.
                above * g.tcp_pose(&geometry.down),
                g.tcp_pose(&geometry.down),
                end,
                above * end,
            ]
        };
        rank_grasps(
            geometry.candidates.clone(),
            &geometry.others,
            reach,
            |g, s| {
                let p = path(g, s);
                reach.follows_path(&p[..3])?;
                reach.follows_path(&p[3..])
            },
        )
        .map(Some)
    }

    /// Pushes with the closed fingers: their box's centre moves from `start` to `end` in a
    /// straight line at constant speed (the box's bottom at `start.z - 0.025`).
    pub fn push(
        &mut self,
        start: Point3<f64>,
        end: Point3<f64>,
        speed: &EffectorSpeed,
    ) -> Result<(), ExecutionFailure> {
        let line = end - start;
        let yaw = line.y.atan2(line.x);
        let profile = LineProfile::new(&[(line.norm(), speed.linear)], speed.ramp);
        match self {
            Cell::Kinematic { cell, reach } => {
                if let Some(reach) = reach {
                    let (above, first, last) = push_tcp_line(start, end, reach);
                    reach.follows_path(&[above, first, last, retreated(&last)])?;
                }
                let at = |p: Point3<f64>| {
                    Isometry3::from_parts(
                        Translation3::from(p.coords),
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                    )
                };
                cell.place_pusher(Some(&at(start)));
                let dt = cell.dt();
                let name = cell.pusher_name().to_string();
                for k in 1..=profile.cycles(dt) {
                    let s = profile.progress(k as f64 * dt);
                    cell.set_kinematic_target(&name, &at(start + line * s));
                    cell.step();
                }
                cell.place_pusher(None);
                Ok(())
            }
            Cell::Arm { arm, reach } => {
                let (above, tcp_start, tcp_end) = push_tcp_line(start, end, reach);
                let phase = |name: &'static str| move |e: String| format!("{name}: {e}");
                arm.move_fingers(0.0).map_err(phase("closing"))?;
                let descent = LineProfile::new(&[(PUSH_APPROACH, speed.linear)], speed.ramp);
                let q = arm
                    .line_start(&above, &[(tcp_start, &descent), (tcp_end, &profile)])
                    .map_err(phase("transit to the push"))?;
                arm.move_joints(q).map_err(phase("transit to the push"))?;
                arm.line(&tcp_start, &descent).map_err(phase("descent"))?;
                arm.line(&tcp_end, &profile).map_err(phase("push"))?;
                arm.shift(Vector3::z() * RETREAT, speed.linear, speed.ramp)
                    .map_err(phase("retreat"))?;
                arm.go_home().map_err(phase("transit home"))
            }
        }
    }

    /// Runs the physics until `bodies` have come to rest, or for `max_time` seconds.
    pub fn settle(&mut self, bodies: &[&str], max_time: f64) {
        let mut quiet = 0;
        let start = self.time();
        while self.time() - start < max_time && quiet < SETTLE_QUIET_CYCLES {
            let still = match self {
                Cell::Kinematic { cell, .. } => {
                    cell.step();
                    let (v, w) = cell.max_speeds();
                    v < SETTLE_LINEAR && w < SETTLE_ANGULAR
                }
                Cell::Arm { arm, .. } => {
                    arm.world.step();
                    bodies.iter().all(|b| {
                        arm.world
                            .body_velocity(b)
                            .is_ok_and(|v| v.norm() < SETTLE_LINEAR)
                    })
                }
            };
            quiet = if still { quiet + 1 } else { 0 };
        }
    }

    /// The floor, tables and objects as render primitives (no robot, no pusher: the
    /// observing camera looks down from above them).
    pub fn render_shapes(&self) -> Vec<RenderShape> {
        match self {
            Cell::Kinematic { cell, .. } => cell.render_shapes(),
            Cell::Arm { arm: a, .. } => a
                .world
                .render_shapes()
                .into_iter()
                .filter(|s| {
                    a.world
                        .label_name(s.label)
                        .is_some_and(|n| !LinkId::ALL.iter().any(|l| l.urdf_name() == n))
                })
                .collect(),
        }
    }

    /// Name of the body a render label stands for.
    pub fn label_name(&self, label: u16) -> Option<&str> {
        match self {
            Cell::Kinematic { cell, .. } => cell.label_name(label),
            Cell::Arm { arm, .. } => arm.world.label_name(label),
        }
    }
}

/// The timing of a tool's motion from `from` to `to` (tool poses) whose point `held_at`
/// moves in a straight line and whose yaw turns uniformly, at `speed`.
fn held_line(
    from: &Isometry3<f64>,
    to: &Isometry3<f64>,
    held_at: &Translation3<f64>,
    speed: &EffectorSpeed,
) -> LineProfile {
    let distance = ((to * held_at).translation.vector - (from * held_at).translation.vector).norm();
    let turn = from.rotation.angle_to(&to.rotation);
    LineProfile::new(&[(distance, speed.linear), (turn, speed.yaw)], speed.ramp)
}

/// A grasp of a tool with the tool's frame it is relative to (the body's own, or turned
/// half a turn for a tool that looks the same that way).
type FramedGrasp = (Grasp, Isometry3<f64>);

/// The poses of a sweep ([`Cell::sweep_geometry`]).
struct SweepGeometry {
    /// The tool's body pose now.
    body: Isometry3<f64>,
    down: Isometry3<f64>,
    turned: Isometry3<f64>,
    held_at: Translation3<f64>,
    /// The grasps of the grip, each with the tool's frame it grips.
    candidates: Vec<FramedGrasp>,
    /// Where the other objects are, in the table plane.
    others: Vec<Vector2<f64>>,
}

/// A sweep planned by [`Cell::plan_sweep`].
pub(crate) struct SweepPlan {
    /// The tool's frame the sweep grips (its body's, or turned half a turn).
    start: Isometry3<f64>,
    /// The tool's pose set down, and turned.
    down: Isometry3<f64>,
    turned: Isometry3<f64>,
    /// The grip point in the tool's frame.
    held_at: Translation3<f64>,
    /// The tool's body frame to the gripped frame.
    body_to_frame: Isometry3<f64>,
    /// With the arm: how.
    arm: Option<ArmSweep>,
}

/// How the arm carries out a sweep.
pub(crate) struct ArmSweep {
    grasp: Grasp,
    /// The configuration above the tool the approach starts at.
    pregrasp: orl_robot_model::JointVector,
    /// Height above the set-down the carry ends at, m.
    carry_end: f64,
}

/// The sweep's straight lines after the carry, in this order.
const SWEEP_LINE_NAMES: [&str; 4] = ["set-down", "turn", "lower", "retreat"];

/// The TCP's straight lines of a sweep after the carry ([`SWEEP_LINE_NAMES`]): down to
/// just above the table, the turn about the grip, the lowering, and (the fingers opened)
/// the retreat up, after a carry that ended `carry_end` above the set-down; `tcp(pose, dz)` is the TCP holding the tool at `pose` raised by `dz`.
fn sweep_lines(
    down: &Isometry3<f64>,
    turned: &Isometry3<f64>,
    held_at: &Translation3<f64>,
    speed: &EffectorSpeed,
    carry_end: f64,
    tcp: impl Fn(&Isometry3<f64>, f64) -> Isometry3<f64>,
) -> [(Isometry3<f64>, LineProfile); 4] {
    let straight = |d: f64| LineProfile::new(&[(d, speed.linear)], speed.ramp);
    [
        (tcp(down, SLIDE_LIFT), straight(carry_end - SLIDE_LIFT)),
        (
            tcp(turned, SLIDE_LIFT),
            held_line(down, turned, held_at, speed),
        ),
        (tcp(turned, 0.0), straight(SLIDE_LIFT)),
        (tcp(turned, SWEEP_CLEARANCE), straight(SWEEP_CLEARANCE)),
    ]
}

/// Moves the held kinematic `tool` from `from` to `to` (tool poses) timed by `profile`: the
/// point `held_at` of the tool in a straight line, the rotation slerped.
fn kinematic_line(
    cell: &mut TabletopCell,
    tool: &str,
    from: &Isometry3<f64>,
    to: &Isometry3<f64>,
    held_at: &Translation3<f64>,
    profile: &LineProfile,
) {
    let (a, b) = (from * held_at, to * held_at);
    let back = held_at.inverse();
    let dt = cell.dt();
    for k in 1..=profile.cycles(dt) {
        let s = profile.progress(k as f64 * dt);
        let at = Isometry3::from_parts(
            Translation3::from(a.translation.vector.lerp(&b.translation.vector, s)),
            from.rotation.slerp(&to.rotation, s),
        );
        cell.set_kinematic_target(tool, &(at * back));
        cell.step();
    }
}

/// How far a footprint circle (`centre`, `radius`) keeps from a box tool's footprint at
/// `pose`, m (negative: they overlap); `None` for a tool that is not a box.
fn footprint_clearance(
    shape: &Shape,
    pose: &Isometry3<f64>,
    centre: Vector2<f64>,
    radius: f64,
) -> Option<f64> {
    let Shape::Cuboid { half_extents } = *shape else {
        return None;
    };
    Some(orl_skills::retrieve::box_clearance(
        half_extents.xy(),
        pose.translation.vector.xy(),
        yaw_of(pose),
        centre,
        radius,
    ))
}

/// Where the TCP ends the straight lift after a slide or push that ended at `tcp`.
fn retreated(tcp: &Isometry3<f64>) -> Isometry3<f64> {
    Translation3::new(0.0, 0.0, RETREAT) * tcp
}

/// The shape of the tool named `tool`.
fn tool_shape(scene: &SceneInstance, tool: &str) -> Result<Shape, ExecutionFailure> {
    scene
        .object(tool)
        .map(|o| o.shape)
        .ok_or_else(|| format!("no tool `{tool}` in the scene"))
}

/// The top grasp the hand slides the tool with, from `start` to `target`: of the tool's
/// top grasps (the bar's: at its centre and towards either end, two yaws each), those the
/// TCP can follow within the arm's reach (the approach from above, the slide, the retreat
/// up); of those, the grasp where the hand (0.2 m wide along its closing axis, and lower
/// than a cup's top) keeps farthest from the other objects, then the one nearest the
/// wrist's yaw at home (where every action starts). Refused when none is in reach.
pub(crate) fn slide_grasp(
    shape: &Shape,
    start: &Isometry3<f64>,
    target: &Isometry3<f64>,
    others: &[Vector2<f64>],
    reach: &HandReach,
) -> Result<Grasp, ExecutionFailure> {
    let top = orl_grasps::grasps(shape, &orl_grasps::HandGeometry::default())
        .into_iter()
        .filter(|g| g.kind == GraspKind::Top)
        .collect();
    choose_slide_grasp(top, start, target, others, reach)
}

/// The tool's top grasps at a grip point `grip` along its x axis.
pub(crate) fn grip_grasps(shape: &Shape, grip: f64) -> Vec<Grasp> {
    orl_grasps::top_grasps_at(shape, &orl_grasps::HandGeometry::default(), grip)
}

/// Of the top grasps `candidates`, the one [`slide_grasp`] describes.
fn choose_slide_grasp(
    candidates: Vec<Grasp>,
    start: &Isometry3<f64>,
    target: &Isometry3<f64>,
    others: &[Vector2<f64>],
    reach: &HandReach,
) -> Result<Grasp, ExecutionFailure> {
    choose_grasp(candidates, start, others, reach, |g| {
        let end = g.tcp_pose(target);
        vec![
            g.pregrasp_pose(start),
            g.tcp_pose(start),
            end,
            retreated(&end),
        ]
    })
}

/// Of the top grasps `candidates` of a tool at `start`, those whose TCP path (`path` of the
/// grasp) the hand can follow; of those the one keeping farthest from the other objects,
/// then the one nearest the wrist's yaw at home.
fn choose_grasp(
    candidates: Vec<Grasp>,
    start: &Isometry3<f64>,
    others: &[Vector2<f64>],
    reach: &HandReach,
    path: impl Fn(&Grasp) -> Vec<Isometry3<f64>>,
) -> Result<Grasp, ExecutionFailure> {
    let candidates = candidates.into_iter().map(|g| (g, *start)).collect();
    let ranked = rank_grasps(candidates, others, reach, |g, _| {
        reach.follows_path(&path(g))
    })?;
    Ok(ranked.into_iter().next().expect("ranked is never empty").0)
}

/// Of the top grasps `candidates` (each with the tool's frame at the start it grips), those
/// `feasible` accepts, best first: the one keeping farthest from the other objects, then
/// the one nearest the wrist's yaw at home. Refused, with the first reason, when none is.
fn rank_grasps(
    candidates: Vec<FramedGrasp>,
    others: &[Vector2<f64>],
    reach: &HandReach,
    feasible: impl Fn(&Grasp, &Isometry3<f64>) -> Result<(), ExecutionFailure>,
) -> Result<Vec<FramedGrasp>, ExecutionFailure> {
    let home = reach.home_tcp();
    let mut first_failure = None;
    let top = candidates.len();
    let mut ranked: Vec<_> = candidates
        .into_iter()
        .filter(|(g, start)| {
            let ok = feasible(g, start);
            if let Err(e) = &ok {
                first_failure.get_or_insert_with(|| e.clone());
            }
            ok.is_ok()
        })
        .map(|(g, start)| {
            let at = g.tcp_pose(&start).translation.vector.xy();
            let clearance = others
                .iter()
                .map(|o| (o - at).norm())
                .fold(f64::INFINITY, f64::min);
            let turn = g.tcp_pose(&start).rotation.angle_to(&home.rotation);
            ((g, start), (clearance * 100.0).round(), turn)
        })
        .collect();
    ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.2.total_cmp(&b.2)));
    if ranked.is_empty() {
        return Err(match first_failure {
            Some(e) if top > 0 => format!("no grasp of the tool in reach: {e}"),
            _ => "the tool has no top grasp".to_string(),
        });
    }
    Ok(ranked.into_iter().map(|(c, _, _)| c).collect())
}

/// Height of the closed fingers' start above the push, m.
const PUSH_APPROACH: f64 = orl_skills::EdgePushMotion::APPROACH;

/// The TCP's poses of a push of the closed fingers' box from `start` to `end`: above the
/// start, at the start, at the end. The fingers are square (as the kinematic pusher): of the
/// four yaws that present the same face to the push, the hand takes the one nearest the
/// wrist's yaw at home, so that the transit stays a small turn of the arm.
fn push_tcp_line(
    start: Point3<f64>,
    end: Point3<f64>,
    reach: &HandReach,
) -> (Isometry3<f64>, Isometry3<f64>, Isometry3<f64>) {
    let line = end - start;
    let yaw = line.y.atan2(line.x);
    let half_height = crate::tabletop_cell::PUSHER_HALF_EXTENTS[2];
    let tcp_z = -half_height + FINGERTIP_BELOW_TCP;
    let home = yaw_of(&reach.home_tcp());
    let hand_yaw = orl_skills::EdgePushMotion::hand_yaw(yaw, home);
    let first = top_down(start.coords + Vector3::z() * tcp_z, hand_yaw);
    (
        Translation3::new(0.0, 0.0, PUSH_APPROACH) * first,
        first,
        Translation3::from(line) * first,
    )
}
