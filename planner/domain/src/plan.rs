//! The plan the executive runs: every action with its arguments bound and, for each motion,
//! its joint path. Serialisable for the IPC message and for logs; printable for people.

use std::fmt;

use orl_pddlstream::stream::{PlannerStats, Solution, Value};
use orl_robot_model::JointVector;
use serde::{Deserialize, Serialize};

use crate::skill_actions::{SkillEffect, SkillState};
use crate::values::{Configuration, Grasp, GraspKind, ObjectPose, Trajectory};

/// What the hand does at the end of an approach.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum HandAction {
    /// Close on the object, expecting it `width` wide.
    Grasp { width: f64 },
    /// Open to release.
    Release { width: f64 },
}

/// How one action moves the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Motion {
    /// Follow the path.
    Path { path: Vec<JointVector> },
    /// Follow the approach path, act with the hand, then follow it back.
    Approach {
        path: Vec<JointVector>,
        hand: HandAction,
    },
    /// Run a learned skill closed loop from where the arm is; it returns the arm there.
    Skill(SkillCall),
    /// Take a scene estimate: the step's object is where perception sees it, which replaces
    /// the pose the plan assumed (`object_pose`), and what follows is refined from it.
    Observe,
}

/// A skill action as the plan grounds it (paper, III-D): the policy's goal and what the
/// plan expects it to achieve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillCall {
    /// The bundle's name.
    pub skill: String,
    /// The skill's state objects, in its order.
    pub objects: Vec<String>,
    /// x_0 when planned.
    pub initial_state: Vec<f64>,
    /// x_g, the sub-goal the policy is given.
    pub sub_goal: Vec<f64>,
    /// The effect state the rest of the plan was grounded on.
    pub expected_effect: Vec<f64>,
    /// η(x_g | x_0).
    pub optimism: f64,
}

impl Motion {
    /// The joint paths in the order they are run.
    pub fn paths(&self) -> Vec<Vec<JointVector>> {
        match self {
            Motion::Path { path } => vec![path.clone()],
            Motion::Approach { path, .. } => {
                vec![path.clone(), path.iter().rev().copied().collect()]
            }
            Motion::Skill(_) | Motion::Observe => Vec::new(),
        }
    }
}

/// One bound action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanStep {
    pub action: String,
    /// Arguments as printed: names, or a short description of a continuous value.
    pub args: Vec<String>,
    /// The object an action manipulates, if any.
    pub object: Option<String>,
    /// Where that object is (pick) or will be (place), world frame: position and xyzw.
    pub object_pose: Option<([f64; 3], [f64; 4])>,
    /// The grasp of a pick or place, so the step can be grounded again where the object is
    /// seen (plan refinement).
    #[serde(default)]
    pub grasp: Option<Grasp>,
    pub motion: Motion,
}

/// A plan for one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub scenario: String,
    pub seed: Option<u64>,
    pub steps: Vec<PlanStep>,
    pub cost: f64,
    pub stats: PlannerStats,
}

#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("action `{action}` argument {index}: expected {expected}, got {got}")]
    Argument {
        action: String,
        index: usize,
        expected: &'static str,
        got: String,
    },
    #[error("unknown action `{0}` in the solution")]
    UnknownAction(String),
}

fn arg<'a, T: 'static>(
    a: &'a orl_pddlstream::stream::BoundAction,
    i: usize,
    what: &'static str,
) -> Result<&'a T, PlanError> {
    a.args
        .get(i)
        .and_then(|v| v.downcast_ref::<T>())
        .ok_or_else(|| PlanError::Argument {
            action: a.name.clone(),
            index: i,
            expected: what,
            got: a.args.get(i).map_or("nothing".into(), |v| format!("{v:?}")),
        })
}

fn name(a: &orl_pddlstream::stream::BoundAction, i: usize) -> Result<String, PlanError> {
    a.args
        .get(i)
        .and_then(Value::as_name)
        .map(str::to_string)
        .ok_or_else(|| PlanError::Argument {
            action: a.name.clone(),
            index: i,
            expected: "an object name",
            got: a.args.get(i).map_or("nothing".into(), |v| format!("{v:?}")),
        })
}

fn describe(v: &Value) -> String {
    if let Some(n) = v.as_name() {
        n.to_string()
    } else if let Some(p) = v.downcast_ref::<ObjectPose>() {
        let t = p.0.translation.vector;
        format!("pose({:.3}, {:.3}, {:.3})", t.x, t.y, t.z)
    } else if let Some(g) = v.downcast_ref::<Grasp>() {
        format!(
            "{}-grasp(w {:.3})",
            if g.kind == GraspKind::Top {
                "top"
            } else {
                "edge"
            },
            g.width
        )
    } else if let Some(q) = v.downcast_ref::<Configuration>() {
        format!(
            "conf[{}]",
            q.0.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(" ")
        )
    } else if let Some(t) = v.downcast_ref::<Trajectory>() {
        format!("traj({} waypoints)", t.path.len())
    } else if let Some(x) = v.downcast_ref::<SkillState>() {
        format!("x0({})", numbers(&x.vector))
    } else if let Some(e) = v.downcast_ref::<SkillEffect>() {
        format!("xg({}; eta {:.2})", numbers(&e.sub_goal), e.optimism)
    } else {
        format!("{v}")
    }
}

fn numbers(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A pose as a plan step holds it: position and quaternion xyzw.
pub fn pose_parts(pose: &nalgebra::Isometry3<f64>) -> ([f64; 3], [f64; 4]) {
    let q = pose.rotation.quaternion();
    (pose.translation.vector.into(), [q.i, q.j, q.k, q.w])
}

/// The pose [`pose_parts`] wrote.
pub fn pose_from_parts((t, q): &([f64; 3], [f64; 4])) -> nalgebra::Isometry3<f64> {
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(t[0], t[1], t[2]),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q[3], q[0], q[1], q[2],
        )),
    )
}

impl PlanStep {
    /// Where the step's object is (pick, observe) or will be (place).
    pub fn object_isometry(&self) -> Option<nalgebra::Isometry3<f64>> {
        self.object_pose.as_ref().map(pose_from_parts)
    }
}

impl Plan {
    /// Turns a solved stream plan over the tamp domain into executable steps.
    pub fn from_solution(
        scenario: &str,
        seed: Option<u64>,
        solution: &Solution,
        stats: PlannerStats,
    ) -> Result<Self, PlanError> {
        let mut steps = Vec::new();
        for a in &solution.actions {
            let args = a.args.iter().map(describe).collect();
            let step = match a.name.as_str() {
                "move_free" => PlanStep {
                    action: a.name.clone(),
                    args,
                    object: None,
                    object_pose: None,
                    grasp: None,
                    motion: Motion::Path {
                        path: arg::<Trajectory>(a, 2, "a trajectory")?.path.clone(),
                    },
                },
                "move_holding" => PlanStep {
                    action: a.name.clone(),
                    args,
                    object: Some(name(a, 2)?),
                    object_pose: None,
                    grasp: None,
                    motion: Motion::Path {
                        path: arg::<Trajectory>(a, 4, "a trajectory")?.path.clone(),
                    },
                },
                "pick" | "place" => {
                    let pose = arg::<ObjectPose>(a, 1, "an object pose")?.0;
                    let grasp = arg::<Grasp>(a, 2, "a grasp")?;
                    let hand = if a.name == "pick" {
                        HandAction::Grasp { width: grasp.width }
                    } else {
                        HandAction::Release { width: 0.08 }
                    };
                    PlanStep {
                        action: a.name.clone(),
                        args,
                        object: Some(name(a, 0)?),
                        object_pose: Some(pose_parts(&pose)),
                        grasp: Some(*grasp),
                        motion: Motion::Approach {
                            path: arg::<Trajectory>(a, 4, "a trajectory")?.path.clone(),
                            hand,
                        },
                    }
                }
                "observe" => PlanStep {
                    action: a.name.clone(),
                    args,
                    object: Some(name(a, 0)?),
                    object_pose: Some(pose_parts(&arg::<ObjectPose>(a, 2, "an object pose")?.0)),
                    grasp: None,
                    motion: Motion::Observe,
                },
                // A skill's action, whatever its name: the one whose arguments hold a
                // sub-goal from its σ.
                other => {
                    let Some(effect) = a.args.iter().find_map(|v| v.downcast_ref::<SkillEffect>())
                    else {
                        return Err(PlanError::UnknownAction(other.to_string()));
                    };
                    PlanStep {
                        action: a.name.clone(),
                        args,
                        object: Some(effect.target.clone()),
                        object_pose: None,
                        grasp: None,
                        motion: Motion::Skill(SkillCall {
                            skill: effect.skill.clone(),
                            objects: effect.objects.clone(),
                            initial_state: effect.initial_state.clone(),
                            sub_goal: effect.sub_goal.clone(),
                            expected_effect: effect.expected_effect.clone(),
                            optimism: effect.optimism,
                        }),
                    }
                }
            };
            steps.push(step);
        }
        Ok(Self {
            scenario: scenario.to_string(),
            seed,
            steps,
            cost: solution.cost,
            stats,
        })
    }

    /// Number of joint waypoints over all motions.
    pub fn waypoint_count(&self) -> usize {
        self.steps
            .iter()
            .map(|s| s.motion.paths().iter().map(Vec::len).sum::<usize>())
            .sum()
    }
}

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "plan for {} (seed {:?}): {} actions, cost {:.3}",
            self.scenario,
            self.seed,
            self.steps.len(),
            self.cost
        )?;
        for (i, s) in self.steps.iter().enumerate() {
            let waypoints: usize = s.motion.paths().iter().map(Vec::len).sum();
            writeln!(
                f,
                "  {i:2}. ({} {})  [{waypoints} waypoints]",
                s.action,
                s.args.join(" ")
            )?;
        }
        let st = &self.stats;
        writeln!(
            f,
            "time: {:.1} ms total, {:.1} ms search ({} searches), {:.1} ms sampling; final complexity {}",
            st.total_seconds * 1e3,
            st.search_seconds * 1e3,
            st.searches,
            st.sample_seconds * 1e3,
            st.final_complexity
        )?;
        for (name, s) in &st.streams {
            writeln!(
                f,
                "  stream {name:26} {:5} calls {:5} ok {:8.2} ms",
                s.calls,
                s.successes,
                s.seconds * 1e3
            )?;
        }
        Ok(())
    }
}
