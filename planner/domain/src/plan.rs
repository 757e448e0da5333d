//! The plan the executive runs: every action with its arguments bound and, for each motion,
//! its joint path. Serialisable for the IPC message and for logs; printable for people.

use std::fmt;

use nalgebra::Isometry3;
use orl_pddlstream::stream::{PlannerStats, Solution, Value};
use orl_robot_model::JointVector;
use orl_scenario::SceneInstance;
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

    /// `scene` as this plan, run from it, leaves it: each object where the last place or
    /// observe put it (on the table under it there), the arm where the last motion ends (as
    /// the scene's start configuration). An error names what the plan leaves unknown: an
    /// object in the hand, or one a skill moved and no observe saw.
    pub fn scene_after(&self, scene: &SceneInstance) -> Result<SceneInstance, String> {
        let mut after = scene.clone();
        let mut unknown: Vec<String> = Vec::new();
        let mut set = |after: &mut SceneInstance, name: &str, pose: Option<Isometry3<f64>>| {
            unknown.retain(|n| n != name);
            let Some(pose) = pose else {
                unknown.push(name.to_string());
                return;
            };
            let Some(shape) = after.object(name).map(|o| o.shape) else {
                return;
            };
            let support = after
                .table_under(&pose.translation.vector, &shape)
                .map(|(t, _)| t.name.clone());
            if let Some(o) = after.objects.iter_mut().find(|o| o.name == name) {
                o.pose = pose;
                if let Some(support) = support {
                    o.support = support;
                }
            }
        };
        for step in &self.steps {
            let object = step.object.as_deref().unwrap_or_default();
            match &step.motion {
                Motion::Path { path } => {
                    if let Some(q) = path.last() {
                        after.robot.home = *q;
                    }
                }
                // The approach starts and ends at its first waypoint.
                Motion::Approach { path, hand } => {
                    if let Some(q) = path.first() {
                        after.robot.home = *q;
                    }
                    let pose = match hand {
                        HandAction::Grasp { .. } => None,
                        HandAction::Release { .. } => step.object_isometry(),
                    };
                    set(&mut after, object, pose);
                }
                Motion::Skill(call) => {
                    for o in &call.objects {
                        set(&mut after, o, None);
                    }
                }
                Motion::Observe => set(&mut after, object, step.object_isometry()),
            }
        }
        if unknown.is_empty() {
            Ok(after)
        } else {
            Err(format!(
                "the plan leaves {} where it does not know them (held, or moved by a skill \
                 and not observed)",
                unknown.join(", ")
            ))
        }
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
            "time: {:.1} ms total, {:.1} ms search ({} searches: instantiation {:.1} ms, grounding {:.1} ms, state search {:.1} ms), {:.1} ms sampling; final complexity {}",
            st.total_seconds * 1e3,
            st.search_seconds * 1e3,
            st.searches,
            st.instantiate_seconds * 1e3,
            st.ground_seconds * 1e3,
            st.state_search_seconds * 1e3,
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

#[cfg(test)]
mod tests {
    use super::*;

    fn step(action: &str, object: &str, motion: Motion) -> PlanStep {
        PlanStep {
            action: action.into(),
            args: Vec::new(),
            object: Some(object.into()),
            object_pose: Some(([0.5, 0.2, 0.43], [0.0, 0.0, 0.0, 1.0])),
            grasp: None,
            motion,
        }
    }

    fn plan(steps: Vec<PlanStep>) -> Plan {
        Plan {
            scenario: "retrieve".into(),
            seed: None,
            steps,
            cost: 0.0,
            stats: PlannerStats::default(),
        }
    }

    #[test]
    fn the_scene_after_a_plan_is_unknown_where_a_skill_moved_an_object_no_observe_saw() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/retrieve.toml");
        let scene = orl_scenario::Scenario::load(path).unwrap().nominal();
        let skill = Motion::Skill(SkillCall {
            skill: "retrieve".into(),
            objects: vec!["cup".into(), "bar".into()],
            initial_state: Vec::new(),
            sub_goal: Vec::new(),
            expected_effect: Vec::new(),
            optimism: 1.0,
        });
        let swept = plan(vec![
            step("Retrieve", "cup", skill.clone()),
            step("observe", "cup", Motion::Observe),
        ]);
        let e = swept.scene_after(&scene).unwrap_err();
        assert!(e.contains("bar") && !e.contains("cup"), "{e}");

        let q = [0.1, 0.0, 0.0, -1.6, 0.0, 1.6, 0.7];
        let seen = plan(vec![
            step("Retrieve", "cup", skill),
            step("observe", "cup", Motion::Observe),
            step("observe", "bar", Motion::Observe),
            step(
                "move_free",
                "bar",
                Motion::Path {
                    path: vec![scene.robot.home, q],
                },
            ),
        ]);
        let after = seen.scene_after(&scene).unwrap();
        assert_eq!(after.robot.home, q);
        let cup = after.object("cup").unwrap().pose.translation.vector;
        assert_eq!([cup.x, cup.y, cup.z], [0.5, 0.2, 0.43]);
    }
}
