//! The planning problem of a scene: initial facts, values and the goal, over the domain of
//! `pddl/domain.pddl`.

use orl_pddlstream::pddl::ParseError;
use orl_pddlstream::stream::{Fact, StreamProblem, Value};
use orl_scenario::{ObjectRole, SceneInstance, Shape};

use crate::placement::{Surface, rim_on_a_table};
use crate::values::{Configuration, ObjectPose};
use orl_grasps::{GraspKind, HandGeometry, grasps};

/// The problem and the values it starts from, so the streams and the plan can refer to them.
pub struct ManipulationProblem {
    pub problem: StreamProblem,
    pub initial_conf: Value,
    /// Each object's name and its initial pose value.
    pub initial_poses: Vec<(String, Value)>,
    pub surfaces: Vec<Surface>,
}

#[derive(Debug, thiserror::Error)]
pub enum ProblemError {
    #[error("the built-in tamp domain does not parse: {0}")]
    Domain(#[from] ParseError),
    #[error("goal fact {fact}: {reason}")]
    Goal { fact: String, reason: String },
}

impl ManipulationProblem {
    pub fn from_scene(scene: &SceneInstance, hand: &HandGeometry) -> Result<Self, ProblemError> {
        Self::moving(scene, hand, None)
    }

    /// The problem in which only the objects named in `movable` (all when `None`) may be
    /// picked and placed; the others stay where they are, obstacles the plan goes around
    /// (a tool is still a skill's tool): no grasp, placement, IK or motion holding them is
    /// ever sampled.
    pub fn moving(
        scene: &SceneInstance,
        hand: &HandGeometry,
        movable: Option<&[String]>,
    ) -> Result<Self, ProblemError> {
        let problem = StreamProblem::parse(
            crate::DOMAIN_PDDL,
            "manipulation/pddl/domain.pddl",
            crate::STREAM_PDDL,
            "manipulation/pddl/stream.pddl",
        )?;
        let surfaces = Surface::all(scene);
        let q0 = Value::custom(Configuration(scene.robot.home));
        let mut init = vec![
            Fact::new("Conf", [q0.clone()]),
            Fact::new("AtConf", [q0.clone()]),
            Fact::new("HandEmpty", []),
            Fact::new("CanMove", []),
        ];
        for s in &surfaces {
            init.push(Fact::new("Surface", [Value::name(&s.name)]));
        }
        let mut initial_poses = Vec::new();
        for o in &scene.objects {
            let name = Value::name(&o.name);
            let all = grasps(&o.shape, hand);
            let moves = movable.is_none_or(|names| names.contains(&o.name));
            if !all.is_empty() && moves {
                init.push(Fact::new("Graspable", [name.clone()]));
            }
            if o.role == ObjectRole::Tool {
                init.push(Fact::new("Tool", [name.clone()]));
            }
            let p0 = Value::custom(ObjectPose(o.pose));
            init.push(Fact::new("Pose", [name.clone(), p0.clone()]));
            // An object held only by its rim stands with it over a table's side (the
            // `sample-edge-pose` stream), so on tables only.
            let by_rim = !all.is_empty() && all.iter().all(|g| g.kind == GraspKind::Edge);
            // Such an object lying with no rim past a side has no grasp where it lies (the
            // lower finger would meet the table): no inverse kinematics is tried there, and
            // no plan picks it there (which would sample placement after placement for a
            // pick that cannot be).
            if !(by_rim && rim_on_a_table(&surfaces, &o.shape, &o.pose, hand)) {
                init.push(Fact::new("AnyGrasp", [name.clone(), p0.clone()]));
            }
            init.push(Fact::new("AtPose", [name.clone(), p0.clone()]));
            init.push(Fact::new("Resting", [name.clone(), p0.clone()]));
            for s in &surfaces {
                if !moves {
                    // Stays where it is: no placement for it.
                } else if !by_rim {
                    init.push(Fact::new("Stackable", [name.clone(), Value::name(&s.name)]));
                } else if s.is_table {
                    init.push(Fact::new(
                        "EdgeStackable",
                        [name.clone(), Value::name(&s.name)],
                    ));
                }
                // One put down by its rim stands on a table with its centre over the top.
                let stands = if by_rim && s.is_table {
                    s.bears(&o.shape, &o.pose)
                } else {
                    s.supports(&o.shape, &o.pose)
                };
                if stands {
                    init.push(Fact::new(
                        "Supported",
                        [name.clone(), p0.clone(), Value::name(&s.name)],
                    ));
                }
            }
            initial_poses.push((o.name.clone(), p0));
        }
        let mut goal = Vec::new();
        for fact in &scene.goal {
            match (fact.predicate.as_str(), fact.args.as_slice()) {
                ("on", [o, s]) if surfaces.iter().any(|x| &x.name == s) => {
                    // Only a pick moves an object onto a surface: say so rather than search.
                    if let Some(object) = scene.object(o)
                        && grasps(&object.shape, hand).is_empty()
                    {
                        return Err(ProblemError::Goal {
                            fact: fact.to_string(),
                            reason: format!(
                                "`{o}` has no grasp the hand can make ({}; the hand opens {:.3} m, \
                                 {:.3} m clearance a side)",
                                footprint(&object.shape),
                                hand.max_width,
                                hand.clearance
                            ),
                        });
                    }
                    goal.push(Fact::new("On", [Value::name(o), Value::name(s)]));
                }
                _ => {
                    return Err(ProblemError::Goal {
                        fact: fact.to_string(),
                        reason: "only `on OBJECT TABLE_OR_REGION` goals are planned so far".into(),
                    });
                }
            }
        }
        Ok(Self {
            problem: problem.with_init(init).with_goal_facts(goal),
            initial_conf: q0,
            initial_poses,
            surfaces,
        })
    }
}

/// An object's footprint as people read it.
fn footprint(shape: &Shape) -> String {
    match *shape {
        Shape::Cuboid { half_extents: h } => {
            format!("a box {:.3} x {:.3} m", 2.0 * h.x, 2.0 * h.y)
        }
        Shape::Cylinder { radius, .. } => format!("a cylinder {:.3} m across", 2.0 * radius),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problem_of(scenario: &str) -> ManipulationProblem {
        let path = format!(
            "{}/../../scenarios/{scenario}.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let scene = orl_scenario::Scenario::load(path).unwrap().nominal();
        ManipulationProblem::from_scene(&scene, &HandGeometry::default()).unwrap()
    }

    /// Some initial fact of `p` is `pred` with `args` as its first arguments (names).
    fn has(p: &ManipulationProblem, pred: &str, args: &[&str]) -> bool {
        p.problem.init.iter().any(|f| {
            f.predicate.eq_ignore_ascii_case(pred)
                && f.args.len() >= args.len()
                && f.args.iter().zip(args).all(|(a, b)| a.as_name() == Some(b))
        })
    }

    #[test]
    fn pick_place_problem_parses_and_holds_the_scene() {
        let p = problem_of("pick-place");
        assert!(has(&p, "Graspable", &["cup"]));
        assert!(has(&p, "Stackable", &["cup", "high_table"]));
        assert!(has(&p, "Supported", &["cup"]));
        assert!(has(&p, "HandEmpty", &[]));
        assert_eq!(p.problem.goal_facts.len(), 1);
        assert!(p.problem.goal_facts[0].predicate.eq_ignore_ascii_case("On"));
    }

    #[test]
    fn the_plate_is_not_graspable_from_above_but_has_edge_grasps() {
        let p = problem_of("edge-push");
        // Edge grasps exist for it, so it is Graspable; where they work is the IK's business.
        assert!(has(&p, "Graspable", &["plate"]));
        // Held by its rim, it is put down with the rim over a table's side, so on tables only.
        assert!(has(&p, "EdgeStackable", &["plate", "high_table"]));
        assert!(!has(&p, "Stackable", &["plate"]));
    }
}
