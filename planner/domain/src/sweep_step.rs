//! Retrieve's step in execution (`[motion] kind = "sweep"`), the motion the training
//! environment's arm mode makes: the bar gripped at whichever end the hand reaches (it looks
//! the same turned half a turn), lifted, carried to above where it is set down beside the cup
//! by a transit that keeps it clear of the scene in the hand, lowered to just above the table,
//! turned about the hand so that its far part carries the cup round, lowered, let go, and a
//! transit home, where the camera sees the table for the next estimate.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use orl_grasps::{Grasp, HandGeometry};
use orl_motion::{
    CartesianOptions, CollisionOptions, CollisionWorld, JointPath, RrtOptions, pose_line,
    rrt_connect,
};
use orl_robot_model::{IkOptions, JointVector, Panda};
use orl_scenario::{SceneInstance, Shape};
use orl_skills::SweepMotion;
use orl_skills::retrieve::{PullFrame, TableTop, box_clearance};

use crate::skill_step::{Fingers, SkillStep, SkillStepError, StepMotion};
use crate::streams::{SceneGeometry, StreamSettings};

/// Extension rounds of a transit's RRT-Connect search.
const TRANSIT_ITERATIONS: usize = 5_000;
/// IK solutions of each seed a motion's first configuration is chosen from.
const IK_SOLUTIONS: usize = 4;
/// The wrist's q7 values the IK is also seeded at: the nearest solutions all turn the wrist
/// alike, and the turn needs room in its range, rad.
const SPREAD_Q7: [f64; 5] = [-2.4, -1.2, 0.0, 1.2, 2.4];
/// The hand's full opening, m.
const HAND_OPEN: f64 = 0.08;

/// The motions of the sweep `action` asks of `tool` for `target` (towards `goal`), with the
/// arm at `start`; `home` is where the step ends.
#[allow(clippy::too_many_arguments)]
pub(crate) fn plan_sweep(
    scene: &SceneInstance,
    panda: &Panda,
    motion: &SweepMotion,
    tool: &str,
    target: &str,
    goal: &[f64],
    action: Vec<f32>,
    start: &JointVector,
    home: &JointVector,
    seed: u64,
) -> Result<SkillStep, SkillStepError> {
    let bar = scene
        .object(tool)
        .ok_or_else(|| SkillStepError::UnknownObject(tool.to_string()))?;
    let cup = scene
        .object(target)
        .ok_or_else(|| SkillStepError::UnknownObject(target.to_string()))?;
    let table = scene
        .table(&cup.support)
        .ok_or_else(|| SkillStepError::NotOnATable(target.to_string()))?;
    let [gx, gy] = [goal.first(), goal.get(1)].map(|g| g.copied().unwrap_or(f64::NAN));
    let top = TableTop {
        centre: table.pose.translation.vector.xy(),
        half: table.half_extents.xy(),
    };
    let frame = PullFrame::new(cup.pose.translation.vector.xy(), Vector2::new(gx, gy), &top);
    let sweep = motion.space().sweep(
        &action,
        &frame,
        cup.shape.footprint_radius(),
        bar.shape.half_width(),
    );
    let z = bar.pose.translation.z;
    let yawed = |xy: Vector2<f64>, yaw: f64| {
        Isometry3::from_parts(
            Translation3::new(xy.x, xy.y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    };
    let held_at = Translation3::new(sweep.grip, 0.0, 0.0);
    let down = yawed(Vector2::from(sweep.set_down), sweep.set_down_yaw);
    let grip_xy = (down * held_at).translation.vector.xy();
    let turned = {
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), sweep.turn_to);
        yawed(grip_xy - (r * held_at.vector).xy(), sweep.turn_to)
    };
    let unreachable = |reason: String| SkillStepError::Unreachable {
        start: sweep.set_down,
        end: [turned.translation.x, turned.translation.y],
        reason,
    };
    // Set down on nothing: the bar comes down beside the cup, not on it (nor on another).
    // Only what stands at the bar's height counts: a plate on the high table reaching out
    // over the low one is above the bar, and the carry's collision checks keep the arm clear
    // of it.
    if let Shape::Cuboid { half_extents } = bar.shape {
        let at_bar_height = |o: &&orl_scenario::Object| {
            (o.pose.translation.z - z).abs() < o.shape.half_height() + half_extents.z
        };
        for other in scene
            .objects
            .iter()
            .filter(|o| o.name != tool)
            .filter(at_bar_height)
        {
            let clear = box_clearance(
                half_extents.xy(),
                down.translation.vector.xy(),
                sweep.set_down_yaw,
                other.pose.translation.vector.xy(),
                other.shape.footprint_radius(),
            );
            if clear < 0.0 {
                return Err(unreachable(format!(
                    "the set-down overlaps `{}` by {:.3} m",
                    other.name, -clear
                )));
            }
        }
    }

    let open = CollisionWorld::from_scene(
        scene,
        panda,
        &CollisionOptions {
            finger: Some(0.5 * HAND_OPEN),
            ..CollisionOptions::default()
        },
    )?;
    // The contact motions are the skill's own: kinematics only, as the arm mode trains them.
    let contact = CartesianOptions {
        check_collisions: false,
        ..CartesianOptions::default()
    };
    let rrt = RrtOptions {
        seed,
        max_iterations: TRANSIT_ITERATIONS,
        ..RrtOptions::default()
    };
    let base = scene.robot.base;
    let ik = |tcp: &Isometry3<f64>, near: &JointVector| {
        let mut solutions = Vec::new();
        let seeds = std::iter::once(*near).chain(SPREAD_Q7.map(|q7| {
            let mut s = *near;
            s[6] = q7;
            s
        }));
        for s in seeds {
            let found = panda
                .inverse_kinematics(
                    &(base.inverse() * tcp),
                    &IkOptions::analytic_near(s, IK_SOLUTIONS),
                )
                .unwrap_or_default();
            solutions.extend(found);
        }
        solutions
    };
    let lift = |dz: f64, pose: Isometry3<f64>| Translation3::new(0.0, 0.0, dz) * pose;
    let line = |q: &JointVector, to: &Isometry3<f64>| pose_line(&open, q, to, &contact);
    let timed =
        |length: f64, turn: f64| (length / motion.speed).max(turn / motion.yaw_rate) + motion.ramp;

    // Of the bar's two frames (its own, and turned half a turn) and the grip's grasps, the
    // first whose whole step the arm can make.
    // The pick's own approach test (hand and open fingers along the approach), with the
    // margin of the sweep's collision world.
    let hand = SceneGeometry::new(
        scene,
        panda.clone(),
        StreamSettings {
            margin: CollisionOptions::default().margin,
            ..StreamSettings::default()
        },
    )?;
    let half_turn = Isometry3::rotation(Vector3::z() * std::f64::consts::PI);
    let grasps = orl_grasps::top_grasps_at(&bar.shape, &HandGeometry::default(), sweep.grip);
    // Why each frame and grasp failed, for the message when all do.
    let mut failures: Vec<String> = Vec::new();
    for (end, frame) in [bar.pose, bar.pose * half_turn].into_iter().enumerate() {
        for (k, g) in grasps.iter().enumerate() {
            let mut fail = |e: String| failures.push(format!("end {end} grasp {k}: {e}"));
            let tcp = |pose: &Isometry3<f64>| g.tcp_pose(pose);
            // The approach is a contact motion, unchecked against the bar it closes on, but
            // the open fingers must not come down on what stands beside it: a cup a sweep
            // left against the bar, which the hand would press down on and knock over.
            if let Some(met) = scene
                .objects
                .iter()
                .filter(|o| o.name != tool)
                .find(|o| !hand.approach_clear(&frame, g, &o.name, &o.pose))
            {
                fail(format!(
                    "approach: the open hand meets `{}` beside the bar",
                    met.name
                ));
                continue;
            }
            // To the bar and up with it.
            let Some(q_pre) = ik(&g.pregrasp_pose(&frame), start)
                .into_iter()
                .find(|q| open.is_valid(q))
            else {
                fail(format!("no IK above the grip at {:?}", xyz(&tcp(&frame))));
                continue;
            };
            let approach = match line(&q_pre, &tcp(&frame)) {
                Ok(p) => p,
                Err(e) => {
                    fail(format!("approach: {e}"));
                    continue;
                }
            };
            let q_grasp = *approach.end().unwrap_or(&q_pre);
            let up = match line(&q_grasp, &lift(SweepMotion::CARRY_LIFT, tcp(&frame))) {
                Ok(p) => p,
                Err(e) => {
                    fail(format!("lift: {e}"));
                    continue;
                }
            };
            let q_up = *up.end().unwrap_or(&q_grasp);
            let to_bar = match rrt_connect(&open, start, &q_pre, &rrt) {
                Ok(p) => p.waypoints,
                Err(e) => {
                    fail(format!("transit to the bar: {e}"));
                    continue;
                }
            };
            // Carried in the hand from here on.
            let mut holding = open.clone();
            holding.grasp(tool, &q_grasp, None, 0.0)?;
            match carry_and_turn(CarryCall {
                holding: &holding,
                open: &open,
                grasp: g,
                down: &down,
                turned: &turned,
                q_up,
                tool,
                target,
                home,
                rrt: &rrt,
                contact: &contact,
                ik: &ik,
            }) {
                Ok(rest) => {
                    let mut motions = vec![
                        StepMotion {
                            name: "open_hand",
                            path: vec![*start],
                            fingers: Some(Fingers::Move(HAND_OPEN)),
                            min_duration_s: 0.0,
                        },
                        StepMotion {
                            name: "skill_transit",
                            path: to_bar,
                            fingers: None,
                            min_duration_s: 0.0,
                        },
                        StepMotion {
                            name: "skill_approach",
                            path: approach.waypoints,
                            fingers: Some(Fingers::Grasp { width: g.width }),
                            min_duration_s: timed(g.approach, 0.0),
                        },
                        StepMotion {
                            name: "skill_lift",
                            path: up.waypoints,
                            fingers: None,
                            min_duration_s: timed(SweepMotion::CARRY_LIFT, 0.0),
                        },
                    ];
                    motions.extend(rest.into_motions(&timed, &down, &turned, &held_at));
                    return Ok(SkillStep::Motion {
                        action,
                        push: (sweep.set_down, [turned.translation.x, turned.translation.y]),
                        motions,
                    });
                }
                Err(e) => fail(e),
            }
        }
    }
    if failures.is_empty() {
        failures.push("the bar has no top grasp at its grip".into());
    }
    Err(unreachable(failures.join("; ")))
}

/// What [`carry_and_turn`] plans from.
struct CarryCall<'a, F> {
    /// The scene with the bar in the hand.
    holding: &'a CollisionWorld,
    /// The scene with the hand open and nothing in it.
    open: &'a CollisionWorld,
    grasp: &'a Grasp,
    down: &'a Isometry3<f64>,
    turned: &'a Isometry3<f64>,
    /// Where the lift ended.
    q_up: JointVector,
    tool: &'a str,
    target: &'a str,
    home: &'a JointVector,
    rrt: &'a RrtOptions,
    contact: &'a CartesianOptions,
    ik: &'a F,
}

/// The carry and what follows it, planned.
struct CarryPlan {
    carry: Vec<JointVector>,
    carry_end: f64,
    set_down: JointPath,
    turn: JointPath,
    back_off: JointPath,
    lower: JointPath,
    retreat: JointPath,
    to_home: Vec<JointVector>,
}

impl CarryPlan {
    fn into_motions(
        self,
        timed: &impl Fn(f64, f64) -> f64,
        down: &Isometry3<f64>,
        turned: &Isometry3<f64>,
        held_at: &Translation3<f64>,
    ) -> Vec<StepMotion> {
        let moved =
            ((turned * held_at).translation.vector - (down * held_at).translation.vector).norm();
        let turn = down.rotation.angle_to(&turned.rotation);
        let step = |name, path: JointPath, fingers, min_duration_s| StepMotion {
            name,
            path: path.waypoints,
            fingers,
            min_duration_s,
        };
        vec![
            StepMotion {
                name: "skill_carry",
                path: self.carry,
                fingers: None,
                min_duration_s: 0.0,
            },
            step(
                "skill_set_down",
                self.set_down,
                None,
                timed(self.carry_end - SweepMotion::TURN_LIFT, 0.0),
            ),
            step("skill_turn", self.turn, None, timed(moved, turn)),
            step(
                "skill_back_off",
                self.back_off,
                None,
                timed(0.0, BACK_OFF_TURN),
            ),
            step(
                "skill_lower",
                self.lower,
                Some(Fingers::Move(HAND_OPEN)),
                timed(SweepMotion::TURN_LIFT, 0.0),
            ),
            step(
                "skill_retreat",
                self.retreat,
                None,
                timed(SweepMotion::CLEARANCE, 0.0),
            ),
            StepMotion {
                name: "skill_home",
                path: self.to_home,
                fingers: None,
                min_duration_s: 0.0,
            },
        ]
    }
}

/// The carry to above the set-down (high where it can, else low: the reach shrinks with
/// height) and the lines after it, from a configuration whose wrist leaves the turn room;
/// then the transit home, the bar and the cup left out (they are where the turn left them).
fn carry_and_turn<F>(c: CarryCall<'_, F>) -> Result<CarryPlan, String>
where
    F: Fn(&Isometry3<f64>, &JointVector) -> Vec<JointVector>,
{
    let tcp =
        |pose: &Isometry3<f64>, dz: f64| Translation3::new(0.0, 0.0, dz) * c.grasp.tcp_pose(pose);
    let line = |q: &JointVector, to: &Isometry3<f64>| {
        pose_line(c.holding, q, to, c.contact).map_err(|e| e.to_string())
    };
    // After the turn the bar is turned back a little about the grip, leaving the cup it
    // carried standing clear of it: left against the bar, the cup is seen merged with it
    // and no grasp of either comes down between them (multi-retrieve through the stack).
    let grip = tcp(c.turned, 0.0).translation.vector;
    let turned_by = c
        .down
        .rotation
        .rotation_to(&c.turned.rotation)
        .scaled_axis()
        .z;
    let back = Translation3::from(grip)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -turned_by.signum() * BACK_OFF_TURN)
        * Translation3::from(-grip);
    let backed = back * c.turned;
    let mut failure = String::from("no IK above the set-down clear of the scene");
    for carry_end in [SweepMotion::CARRY_LIFT, SweepMotion::CLEARANCE] {
        for q in (c.ik)(&tcp(c.down, carry_end), &c.q_up)
            .into_iter()
            .filter(|q| c.holding.is_valid(q))
        {
            let lines = (|| {
                let set_down = line(&q, &tcp(c.down, SweepMotion::TURN_LIFT))?;
                let at = *set_down.end().unwrap_or(&q);
                let turn = line(&at, &tcp(c.turned, SweepMotion::TURN_LIFT))
                    .map_err(|e| format!("turn: {e}"))?;
                let at = *turn.end().unwrap_or(&at);
                let back_off = line(&at, &tcp(&backed, SweepMotion::TURN_LIFT))
                    .map_err(|e| format!("back-off: {e}"))?;
                let at = *back_off.end().unwrap_or(&at);
                let lower = line(&at, &tcp(&backed, 0.0))?;
                let at = *lower.end().unwrap_or(&at);
                let retreat = line(&at, &tcp(&backed, SweepMotion::CLEARANCE))?;
                Ok::<_, String>((set_down, turn, back_off, lower, retreat))
            })();
            let (set_down, turn, back_off, lower, retreat) = match lines {
                Ok(l) => l,
                Err(e) => {
                    failure = e;
                    continue;
                }
            };
            let carry = match rrt_connect(c.holding, &c.q_up, &q, c.rrt) {
                Ok(p) => p.waypoints,
                Err(e) => {
                    failure = format!("carry: {e}");
                    continue;
                }
            };
            // The bar and the cup have moved: the way home leaves them out (the retreat took
            // the hand clear of them).
            let mut after = c.open.clone();
            for name in [c.tool, c.target] {
                after.remove_obstacle(name).map_err(|e| e.to_string())?;
            }
            let lifted = *retreat.end().unwrap_or(&q);
            let to_home = match rrt_connect(&after, &lifted, c.home, c.rrt) {
                Ok(p) => p.waypoints,
                Err(e) => {
                    failure = format!("transit home: {e}");
                    continue;
                }
            };
            return Ok(CarryPlan {
                carry,
                carry_end,
                set_down,
                turn,
                back_off,
                lower,
                retreat,
                to_home,
            });
        }
    }
    Err(failure)
}

/// How far the bar is turned back about the grip after the sweep's turn, rad: 2.4 cm of room
/// beside a cup 8 cm from the grip, 7.5 cm at 25 cm.
const BACK_OFF_TURN: f64 = 0.3;

/// A pose's position, mm precision.
fn xyz(pose: &Isometry3<f64>) -> [f64; 3] {
    let p = pose.translation.vector;
    [p.x, p.y, p.z].map(|v| (v * 1000.0).round() / 1000.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use orl_scenario::Scenario;

    fn place(scene: &mut SceneInstance, name: &str, x: f64, y: f64, yaw: f64) {
        let o = scene.objects.iter_mut().find(|o| o.name == name).unwrap();
        let z = o.pose.translation.z;
        o.pose = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
    }

    /// The retrieve scene with its cup beyond the reach at (0.85, 0.1) and the bar at
    /// (0.72, -0.12), turned half a turn.
    fn cup_beyond_reach() -> SceneInstance {
        let path = format!(
            "{}/../../scenarios/retrieve.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let mut scene = Scenario::load(path).unwrap().nominal();
        place(&mut scene, "cup", 0.85, 0.1, 0.0);
        place(&mut scene, "bar", 0.72, -0.12, std::f64::consts::PI);
        scene
    }

    /// The sweep `action` asks of the bar for the cup of [`cup_beyond_reach`] towards `goal`.
    fn sweep_of(
        scene: &SceneInstance,
        action: &[f32],
        goal: [f64; 2],
    ) -> orl_skills::retrieve::Sweep {
        let frame = PullFrame::new(
            Vector2::new(0.85, 0.1),
            Vector2::from(goal),
            &TableTop {
                centre: scene.tables[0].pose.translation.vector.xy(),
                half: scene.tables[0].half_extents.xy(),
            },
        );
        motion()
            .space()
            .sweep(action, &frame, 0.02f64.hypot(0.02), 0.02)
    }

    /// The sweep step `action` asks for the cup of [`cup_beyond_reach`] towards (0.5, 0.05),
    /// from home to home, in `scene`.
    fn plan_in(scene: &SceneInstance, action: &[f32]) -> Result<SkillStep, SkillStepError> {
        let home = scene.robot.home;
        plan_sweep(
            scene,
            &Panda::new(),
            &motion(),
            "bar",
            "cup",
            &[0.5, 0.05],
            action.to_vec(),
            &home,
            &home,
            1,
        )
    }

    fn motion() -> SweepMotion {
        let s = orl_skills::retrieve::SweepSpace::default();
        SweepMotion {
            grip: s.grip,
            short: s.short,
            gap: s.gap,
            turn: s.turn,
            speed: 0.2,
            yaw_rate: 1.0,
            ramp: 0.3,
            max_steps: 20,
        }
    }

    /// Serving seed 2 through the stack: the plate, set down on the high table, reached out
    /// over the low one where π set the bar down, 23 cm below it; the set-down was refused as
    /// an overlap and the run ended.
    #[test]
    fn only_what_stands_at_the_bars_height_keeps_the_set_down_off() {
        let mut scene = cup_beyond_reach();
        let action = vec![0.6, -0.6, 0.0];
        let goal = [0.5, 0.05];
        let sweep = sweep_of(&scene, &action, goal);
        let bar_z = scene.object("bar").unwrap().pose.translation.z;
        let mut plate = scene.object("cup").unwrap().clone();
        plate.name = "plate".into();
        scene.objects.push(plate);
        for (dz, refused) in [(0.0, true), (0.23, false)] {
            let [x, y] = sweep.set_down;
            place(&mut scene, "plate", x, y, 0.0);
            let o = scene
                .objects
                .iter_mut()
                .find(|o| o.name == "plate")
                .unwrap();
            o.pose.translation.z = bar_z + dz;
            let overlap = match plan_in(&scene, &action) {
                Ok(_) => false,
                Err(e) => e.to_string().contains("the set-down overlaps `plate`"),
            };
            assert_eq!(overlap, refused, "the plate {dz} m above the bar");
        }
    }

    /// Multi-retrieve seeds 3 and 5 through the stack: the first cup, swept back, rests
    /// against the bar where the next sweep grips it; the open hand came down on the cup and
    /// knocked it over. Here the only end in reach has a cup against its side: the step is
    /// refused before anything moves, naming the cup. Without it the same step is planned.
    #[test]
    fn the_bars_grasp_does_not_come_down_on_a_cup_beside_it() {
        let mut scene = cup_beyond_reach();
        let plan = |scene: &SceneInstance| plan_in(scene, &[0.6, -0.6, 0.0]);
        assert!(plan(&scene).is_ok());
        // The bar lies along x at (0.72, -0.12), gripped 0.12 m from its centre: the end in
        // reach is the one at x = 0.60. A cup of 4 cm touching its side there.
        let mut other = scene.object("cup").unwrap().clone();
        other.name = "cup2".into();
        scene.objects.push(other);
        place(&mut scene, "cup2", 0.60, -0.12 + 0.02 + 0.02 + 0.002, 0.0);
        let refused = plan(&scene)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            refused.contains("the open hand meets `cup2`"),
            "refused: {refused:?}"
        );
    }

    /// The step is the arm's whole sweep: the bar's named end lies beyond the reach, so the
    /// other is gripped; the grasp closes on the bar, the hand lets go after the turn, every
    /// configuration is within the joint ranges, and the turn ends with the grip where the
    /// sweep set it down.
    #[test]
    fn a_sweep_step_grips_the_reachable_end_and_turns_about_the_hand() {
        let scene = cup_beyond_reach();
        let panda = Panda::new();
        let action = vec![0.6, -0.6, 0.0];
        let step = plan_in(&scene, &action).unwrap();
        let SkillStep::Motion { motions, push, .. } = step else {
            panic!("a motion")
        };
        let names: Vec<&str> = motions.iter().map(|m| m.name).collect();
        assert_eq!(
            names,
            [
                "open_hand",
                "skill_transit",
                "skill_approach",
                "skill_lift",
                "skill_carry",
                "skill_set_down",
                "skill_turn",
                "skill_back_off",
                "skill_lower",
                "skill_retreat",
                "skill_home"
            ]
        );
        assert!(
            matches!(motions[2].fingers, Some(Fingers::Grasp { width }) if (width - 0.04).abs() < 1e-9)
        );
        assert_eq!(motions[8].fingers, Some(Fingers::Move(HAND_OPEN)));
        let limits = &panda.limits().joints;
        for m in &motions {
            for q in &m.path {
                assert!(limits.first_violation(q).is_none(), "{}: {q:?}", m.name);
            }
        }
        // Consecutive motions join.
        for w in motions.windows(2) {
            let (a, b) = (w[0].path.last().unwrap(), w[1].path.first().unwrap());
            let gap = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(gap < 1e-9, "{} to {}: {gap}", w[0].name, w[1].name);
        }
        // The grip at the end of the turn is where the sweep set it down, 3 mm up.
        let sweep = sweep_of(&scene, &action, [0.5, 0.05]);
        let axis = Vector2::new(sweep.set_down_yaw.cos(), sweep.set_down_yaw.sin());
        let grip = Vector2::from(sweep.set_down) + axis * sweep.grip;
        let tcp = scene.robot.base * panda.tcp_pose(motions[6].path.last().unwrap());
        assert!(
            (tcp.translation.vector.xy() - grip).norm() < 1e-3,
            "TCP at {} for a grip at {grip}",
            tcp.translation.vector
        );
        assert_eq!(push.0, sweep.set_down);
        // The grip kept its place while the bar turned: the TCP did not travel.
        let start = scene.robot.base * panda.tcp_pose(motions[6].path.first().unwrap());
        assert!((start.translation.vector - tcp.translation.vector).norm() < 1e-3);
        // Then it turned back a little about the same place, against the turn.
        let backed = scene.robot.base * panda.tcp_pose(motions[7].path.last().unwrap());
        assert!((backed.translation.vector - tcp.translation.vector).norm() < 1e-3);
        let yaw = |r: &UnitQuaternion<f64>| r.scaled_axis().z;
        let turned = yaw(&start.rotation.rotation_to(&tcp.rotation));
        let back = yaw(&tcp.rotation.rotation_to(&backed.rotation));
        assert!(
            (back.abs() - BACK_OFF_TURN).abs() < 1e-3 && back.signum() != turned.signum(),
            "turned {turned} rad, then {back}"
        );
    }
}
