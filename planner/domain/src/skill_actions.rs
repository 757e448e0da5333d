//! Skills as planning actions (paper, III-C to III-E): a bundle's operator merged into the
//! cell's domain, and the streams that ground it.
//!
//! For a skill whose `skill.toml` has a `[planning]` table naming its state predicate
//! `(STATE ?o1 ?p1 .. ?on ?pn ?x_0)`, Θ's predicate `(FROM ?x_0)` and σ's `(TO ?x_0 ?x_g)`,
//! one stream `NAME-sub-goal` is declared and implemented here, with no code of the skill's
//! own. Given the objects' poses it builds x_0 (`[x, y, yaw]` each, as the skill was trained),
//! certifies `FROM` where Θ(x_0) reaches the bundle's threshold (ONNX Runtime through `ort`),
//! and then yields σ's candidate substitutions κ = (x_g, {x̂_g}) among the k nearest initial
//! states, ranked by optimism η(x_g | x) = the share of κ's effect states in which the next
//! action's predicate holds (a Pick of the target object: a grasp with IK and a clear
//! approach, the other objects where the same effect state puts them): one per call, best
//! first, those with η at or above [`SkillSettings::min_optimism`], each with `TO` and the
//! effect pose of every object (`Observes ?o ?x_g ?p`), which the domain's `observe` turns
//! into `AtPose`. One stream rather than three (state, Θ, σ) because each stream level costs
//! the adaptive algorithm a complexity step, and every step multiplies the optimistic
//! motions and collision axioms the search grounds.
//!
//! A Θ that reads the policy's observation (EdgePush's CNN on the labelled top-down depth
//! view) is asked with that view rendered from the poses the planner believes: the skill's
//! objects where the state puts them, the others where the scene estimate has them, through
//! the same camera model, labelling and seeded noise the skill was trained on
//! (`orl-depth-camera`).

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use orl_depth_camera::scene_shapes;
use orl_depth_camera::top_down::TopDownDepth;
use orl_pddlstream::pddl::{
    Atom, Formula, PredicateDecl, TypedName, parse_domain, parse_stream_file,
};
use orl_pddlstream::stream::{Fact, StreamInfo, StreamMap, StreamProblem, StreamResult, Value};
use orl_scenario::{SceneInstance, Shape};
use orl_skills::{
    Discriminator, DiscriminatorInput, EdgePushMotion, MotionSpec, ObjectState, ObservationKind,
    PlanningSpec, Policy, SkillBundle, SkillError, SkillManifest, SubGoalGenerator,
};

use crate::heuristic::{edge_pushes, table_under};
use crate::method::Method;
use crate::placement::Overhang;
use crate::sampled::{SB_BATCHES, SharedSimulator, sampled_sub_goals};
use crate::skill_step::{SkillStepError, push_motions};
use crate::streams::{CENTRE_ON_TABLE, SceneGeometry, rim_overhang_needed};
use crate::values::ObjectPose;

/// A skill the planner can use: its manifest, Θ and σ.
pub struct PlanningSkill {
    pub manifest: SkillManifest,
    pub spec: PlanningSpec,
    discriminator: Mutex<Discriminator>,
    /// π, for the skill's steps in execution.
    policy: Mutex<Policy>,
    sub_goals: SubGoalGenerator,
    /// The view Θ or π reads, for a skill on observations.
    view: Option<TopDownDepth>,
}

/// Seed of the camera noise of a rendered view: fixed, so that a state is judged the same
/// whenever the planner asks.
const VIEW_SEED: u64 = 0;

impl fmt::Debug for PlanningSkill {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PlanningSkill")
            .field("name", &self.manifest.name)
            .field("bundle", &self.manifest.dir)
            .finish()
    }
}

/// Why a bundle cannot be planned with.
#[derive(Debug, thiserror::Error)]
pub enum SkillLoadError {
    #[error("{0}")]
    Bundle(#[from] SkillError),
    #[error("{}: {reason}", file.display())]
    Unusable { file: PathBuf, reason: String },
}

impl SkillLoadError {
    fn unusable(manifest: &SkillManifest, reason: impl Into<String>) -> Self {
        Self::Unusable {
            file: manifest.file.clone(),
            reason: reason.into(),
        }
    }
}

impl PlanningSkill {
    /// Opens the bundle folder `dir` (manifest, both models through ONNX Runtime, dataset)
    /// and checks that the planner can ground it.
    pub fn open(dir: &Path) -> Result<Self, SkillLoadError> {
        let bundle = SkillBundle::open(dir)?;
        let manifest = bundle.manifest;
        let Some(spec) = manifest.planning.clone() else {
            return Err(SkillLoadError::unusable(
                &manifest,
                "no [planning] table: the planner cannot tell which predicates Θ and σ decide",
            ));
        };
        // The manifest checked that a Θ on observations names a view of the right size.
        let top_down = |o| o == Some(ObservationKind::TopDownDepth);
        let view = match top_down(spec.observation) || top_down(spec.policy_observation) {
            true => {
                if spec.objects != 1 {
                    return Err(SkillLoadError::unusable(
                        &manifest,
                        "planning.observation \"top_down_depth\" looks down on one object; the state has more",
                    ));
                }
                Some(TopDownDepth::released())
            }
            false => None,
        };
        Ok(Self {
            manifest,
            spec,
            discriminator: Mutex::new(bundle.discriminator),
            policy: Mutex::new(bundle.policy),
            sub_goals: bundle.sub_goals,
            view,
        })
    }

    /// The PDDL action's name.
    pub fn name(&self) -> &str {
        &self.manifest.name
    }

    /// x_0 in the skill's state space for `poses` (one per state object, in order).
    pub fn state_of(&self, poses: &[Isometry3<f64>]) -> Vec<f64> {
        poses
            .iter()
            .flat_map(|p| {
                let t = p.translation.vector;
                let yaw = yaw_of(p);
                let yaw = match self.spec.object_state {
                    ObjectState::XyYawHalfTurn => orl_skills::retrieve::fold_half_turn(yaw),
                    ObjectState::XyYaw => yaw,
                };
                [t.x, t.y, yaw]
            })
            .collect()
    }

    /// True when `state` lies in the bundle's state space, where Θ was trained.
    fn in_state_space(&self, state: &[f64]) -> bool {
        let space = &self.manifest.spaces.state;
        state
            .iter()
            .zip(space.low().iter().zip(space.high()))
            .all(|(x, (lo, hi))| (lo - 1e-9..=hi + 1e-9).contains(x))
    }

    /// Θ(x_0) >= threshold; false for a state outside the skill's state space (Θ was never
    /// trained there).
    pub fn accepts(&self, state: &[f64]) -> Result<bool, SkillError> {
        if !self.in_state_space(state) {
            return Ok(false);
        }
        let input: Vec<f32> = state.iter().map(|&x| x as f32).collect();
        self.discriminator
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .accepts(&input)
    }

    /// Θ of the skill's objects at `poses` in `scene` (the other objects where the scene
    /// has them): on the state x_0, or on the view rendered there for a Θ on observations.
    /// False outside the skill's state space.
    pub fn accepts_in(
        &self,
        scene: &SceneInstance,
        objects: &[String],
        poses: &[Isometry3<f64>],
    ) -> Result<bool, SkillError> {
        let state = self.state_of(poses);
        let view = match &self.view {
            Some(view)
                if self.manifest.discriminator.input_space == DiscriminatorInput::Observation =>
            {
                view
            }
            _ => return self.accepts(&state),
        };
        if !self.in_state_space(&state) {
            return Ok(false);
        }
        let Some(observation) = self.view_in(view, scene, objects, poses) else {
            return Ok(false);
        };
        self.discriminator
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .accepts(&observation)
    }

    /// The view rendered from `scene` with the skill's objects at `poses`, looking down on
    /// the first; `None` when that object stands on no table.
    fn view_in(
        &self,
        view: &TopDownDepth,
        scene: &SceneInstance,
        objects: &[String],
        poses: &[Isometry3<f64>],
    ) -> Option<Vec<f32>> {
        let table_top = scene
            .object(&objects[0])
            .and_then(|o| scene.table(&o.support))
            .map(|t| t.top_z())?;
        let shapes = scene_shapes(scene, |name| {
            objects.iter().position(|o| o == name).map(|i| poses[i])
        });
        Some(view.observe(&shapes, &poses[0], table_top, VIEW_SEED))
    }

    /// Retrieve's observation ([`orl_skills::retrieve::pull_observation`]) of the skill's
    /// objects at `poses` (bar, cup) towards `goal`, on the target's table; `None` when it
    /// stands on no table.
    fn pull_observation_in(
        &self,
        scene: &SceneInstance,
        objects: &[String],
        poses: &[Isometry3<f64>],
        goal: &[f64],
    ) -> Option<Vec<f32>> {
        let table = scene
            .object(&objects[self.spec.target_index])
            .and_then(|o| scene.table(&o.support))?;
        let top = orl_skills::retrieve::TableTop {
            centre: table.pose.translation.vector.xy(),
            half: table.half_extents.xy(),
        };
        let state: Vec<f32> = self.state_of(poses).iter().map(|&x| x as f32).collect();
        let state: [f32; 6] = state.try_into().ok()?;
        let goal = [*goal.first()? as f32, *goal.get(1)? as f32];
        let space = &self.manifest.spaces.observation;
        Some(orl_skills::retrieve::pull_observation(
            &state,
            goal,
            &top,
            |o| {
                for (v, (lo, hi)) in o.iter_mut().zip(space.low().iter().zip(space.high())) {
                    *v = v.clamp(*lo as f32, *hi as f32);
                }
            },
        ))
    }

    /// π's action for the skill's objects as `scene` has them, towards `goal` for a policy
    /// steered by x_g. The observation is the view the planner renders from the scene it
    /// believes (perception's estimate in execution), as Θ reads it.
    pub fn act_in(
        &self,
        scene: &SceneInstance,
        objects: &[String],
        goal: &[f64],
    ) -> Result<Vec<f32>, SkillStepError> {
        let poses = objects
            .iter()
            .map(|n| {
                scene
                    .object(n)
                    .map(|o| o.pose)
                    .ok_or_else(|| SkillStepError::UnknownObject(n.clone()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let observation = match self.spec.policy_observation {
            Some(ObservationKind::TopDownDepth) => {
                let view = self
                    .view
                    .as_ref()
                    .expect("opened with the view its policy reads");
                self.view_in(view, scene, objects, &poses)
            }
            Some(ObservationKind::PullFrame) => {
                self.pull_observation_in(scene, objects, &poses, goal)
            }
            None => return Err(SkillStepError::NoObservation(self.name().to_string())),
        }
        .ok_or_else(|| SkillStepError::NotOnATable(objects[0].clone()))?;
        let goal: Vec<f32> = goal.iter().map(|&x| x as f32).collect();
        let goal = self
            .manifest
            .policy
            .goal_input
            .as_ref()
            .map(|_| goal.as_slice());
        self.policy
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .act(&observation, goal)
            .map_err(SkillStepError::Policy)
    }

    /// σ(x) ranked by η under `predicate`: candidates with η >= `min_optimism`, best first,
    /// at most `limit`. For a policy not steered by x_g, one candidate: η is the
    /// neighbourhood's share of useful outcomes, and the effect assumed is the medoid of those
    /// useful outcomes over the whole neighbourhood (π is run the same way from each of its
    /// initial states, so every one of them says what π does near x). Taking the nearest
    /// state's outcomes alone had left EdgePush without a sub-goal on 10 of 50 serving seeds
    /// whose other neighbours' pushes left the plate graspable.
    pub fn rank_sub_goals(
        &self,
        state: &[f64],
        min_optimism: f64,
        limit: usize,
        mut predicate: impl FnMut(&[f64]) -> bool,
    ) -> Result<Vec<RankedSubGoal>, SkillError> {
        let k = self.manifest.k;
        let neighbourhood = self.sub_goals.query(state, k)?;
        let mut ranked = Vec::new();
        if !self.spec.steered {
            // η is the neighbourhood share (`SubGoalGenerator::neighbourhood_share`), counted
            // here on the same useful outcomes the effect is chosen from: the predicate (IK and
            // approach checks) runs once per outcome.
            let episodes = self.sub_goals.episodes_in(&neighbourhood);
            if episodes == 0 || limit == 0 {
                return Ok(ranked);
            }
            let good: Vec<(&[f64], usize)> = neighbourhood
                .substitutions
                .iter()
                .enumerate()
                .flat_map(|(i, s)| s.effect_states().map(move |x| (x, i)))
                .filter(|(x, _)| predicate(x))
                .collect();
            let share = good.len() as f64 / episodes as f64;
            if share < min_optimism {
                return Ok(ranked);
            }
            let effects: Vec<&[f64]> = good.iter().map(|(x, _)| *x).collect();
            if let Some(m) = medoid_index(&effects) {
                let s = &neighbourhood.substitutions[good[m].1];
                ranked.push(RankedSubGoal {
                    sub_goal: s.sub_goal().to_vec(),
                    effect: effects[m].to_vec(),
                    optimism: share,
                    success_rate: s.success_rate(),
                    distance: s.distance,
                });
            }
            return Ok(ranked);
        }
        for s in &neighbourhood.substitutions {
            let good: Vec<&[f64]> = s.effect_states().filter(|x| predicate(x)).collect();
            let optimism = good.len() as f64 / s.successes as f64;
            if optimism < min_optimism {
                continue;
            }
            if let Some(effect) = medoid(&good) {
                ranked.push(RankedSubGoal {
                    sub_goal: s.sub_goal().to_vec(),
                    effect: effect.to_vec(),
                    optimism,
                    success_rate: s.success_rate(),
                    distance: s.distance,
                });
            }
        }
        ranked.sort_by(|a, b| {
            b.optimism
                .total_cmp(&a.optimism)
                .then(b.success_rate.total_cmp(&a.success_rate))
                .then(a.distance.total_cmp(&b.distance))
        });
        ranked.truncate(limit);
        Ok(ranked)
    }
}

/// One of σ's substitutions as the planner grounds it.
#[derive(Debug, Clone, PartialEq)]
pub struct RankedSubGoal {
    /// x_g.
    pub sub_goal: Vec<f64>,
    /// The effect state the plan assumes: of κ's effect states that satisfy the next action's
    /// predicate, the one nearest the others.
    pub effect: Vec<f64>,
    /// η(x_g | x).
    pub optimism: f64,
    /// Share of κ's episodes that succeeded.
    pub success_rate: f64,
    /// Distance of κ's initial state from x, in σ's normalised units.
    pub distance: f64,
}

/// The value of `?x_0`: a skill's state built from the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillState {
    pub skill: String,
    /// The state objects, in the skill's order.
    pub objects: Vec<String>,
    /// Their poses when the state was taken.
    pub poses: Vec<Isometry3<f64>>,
    pub vector: Vec<f64>,
}

/// The value of `?x_g`: the sub-goal the skill is run with and what the plan expects of it.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillEffect {
    pub skill: String,
    pub objects: Vec<String>,
    /// The object the next action handles.
    pub target: String,
    /// x_0 the skill starts from.
    pub initial_state: Vec<f64>,
    /// x_g, the policy's goal.
    pub sub_goal: Vec<f64>,
    /// The effect state the plan assumes until an observe replaces it.
    pub expected_effect: Vec<f64>,
    /// η of the sub-goal.
    pub optimism: f64,
}

/// One skill state's substitutions as the stream hands them out.
struct Cursor {
    state: SkillState,
    ranked: Vec<RankedSubGoal>,
    /// Substitutions handed out so far.
    next: usize,
    /// SB: batches of samples drawn so far.
    batches: usize,
}

impl Cursor {
    /// Whether SB may still draw a batch of samples for this state.
    fn may_sample(&self, method: Method) -> bool {
        method == Method::Sb && self.batches < SB_BATCHES
    }
}

/// Settings of the skill streams.
#[derive(Debug, Clone)]
pub struct SkillSettings {
    /// Smallest η a sub-goal is grounded with: below it the planner looks elsewhere. The
    /// default 0 is the paper's rule (the most optimistic sub-goal, whatever its η, so long as
    /// some stored effect satisfies the next action's predicate); a lab that would rather
    /// have no plan than a likely retry raises it.
    pub min_optimism: f64,
    /// Most substitutions one state yields (best first).
    pub max_sub_goals: usize,
    /// How the skills are grounded: Θ and σ (ORL), HB's heuristic or SB's samples.
    pub method: Method,
    /// What finds an SB sample's effect; SB grounds no skill without one.
    pub simulator: Option<SharedSimulator>,
}

impl Default for SkillSettings {
    fn default() -> Self {
        Self {
            min_optimism: 0.0,
            max_sub_goals: 3,
            method: Method::Orl,
            simulator: None,
        }
    }
}

/// Opens each bundle folder in `dirs`; the first that cannot be planned with is the error.
pub fn open_skills(dirs: &[PathBuf]) -> Result<Vec<Arc<PlanningSkill>>, SkillLoadError> {
    dirs.iter()
        .map(|d| PlanningSkill::open(d).map(Arc::new))
        .collect()
}

pub(crate) fn yaw_of(p: &Isometry3<f64>) -> f64 {
    let x = p.rotation * nalgebra::Vector3::x();
    x.y.atan2(x.x)
}

/// The element of `states` with the smallest summed distance to the others.
fn medoid<'a>(states: &[&'a [f64]]) -> Option<&'a [f64]> {
    medoid_index(states).map(|i| states[i])
}

/// The index of [`medoid`]'s element.
fn medoid_index(states: &[&[f64]]) -> Option<usize> {
    let distance = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    };
    (0..states.len())
        .map(|i| {
            let s = states[i];
            (i, states.iter().map(|o| distance(s, o)).sum::<f64>())
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Predicates some action adds or deletes: the others are facts of the scene.
fn fluents(problem: &StreamProblem) -> Vec<String> {
    let mut names: Vec<String> = problem
        .domain
        .actions
        .iter()
        .flat_map(|a| {
            a.add
                .iter()
                .chain(&a.delete)
                .map(|x| x.predicate.clone())
                .chain(a.effects.iter().flat_map(|e| {
                    e.add
                        .iter()
                        .chain(&e.delete)
                        .map(|x| x.predicate.clone())
                        .collect::<Vec<_>>()
                }))
                .collect::<Vec<_>>()
        })
        .collect();
    names.extend(
        problem
            .domain
            .derived_predicates()
            .into_iter()
            .map(String::from),
    );
    names.sort();
    names.dedup();
    names
}

fn atoms_of(f: &Formula) -> Vec<&orl_pddlstream::pddl::Atom> {
    match f {
        Formula::Atom(a) => vec![a],
        Formula::And(parts) => parts.iter().flat_map(atoms_of).collect(),
        _ => Vec::new(),
    }
}

/// Merges each skill's operator and predicates into `problem`'s domain and declares its three
/// streams. Refuses an operator that does not parse against the cell's predicates, or one
/// that repeats an action's name, naming the bundle's manifest.
pub fn add_skills(
    problem: &mut StreamProblem,
    skills: &[Arc<PlanningSkill>],
) -> Result<(), SkillLoadError> {
    for skill in skills {
        let m = &skill.manifest;
        let spec = &skill.spec;
        let n = spec.objects;
        let params = |k: usize| -> Vec<TypedName> {
            (0..k)
                .map(|i| TypedName {
                    name: format!("?a{i}"),
                    ty: None,
                })
                .collect()
        };
        let mut declared = problem.domain.predicates.clone();
        for (name, arity) in [(&spec.state, 2 * n + 1), (&spec.from, 1), (&spec.to, 2)] {
            if declared.iter().any(|p| p.name.eq_ignore_ascii_case(name)) {
                return Err(SkillLoadError::unusable(
                    m,
                    format!("planning predicate `{name}` is already a predicate of the domain"),
                ));
            }
            declared.push(PredicateDecl {
                name: name.to_lowercase(),
                params: params(arity),
            });
        }
        let predicates: String = declared
            .iter()
            .map(|p| {
                let args: Vec<&str> = p.params.iter().map(|t| t.name.as_str()).collect();
                format!("({} {})", p.name, args.join(" "))
            })
            .collect::<Vec<_>>()
            .join(" ");
        // The operator starts on line 2, so a parse error's line minus one is the operator's.
        let wrapper = format!(
            "(define (domain skill) (:requirements :strips :negative-preconditions :equality :action-costs) (:predicates {predicates}) (:functions (total-cost))\n{}\n)",
            m.operator
        );
        let parsed = parse_domain(&wrapper, &m.file.display().to_string()).map_err(|e| {
            SkillLoadError::unusable(
                m,
                format!(
                    "field `operator`, line {} of the operator: {} in `{}`",
                    e.line.saturating_sub(1),
                    e.message,
                    e.form
                ),
            )
        })?;
        let Some(mut action) = parsed.actions.into_iter().next() else {
            return Err(SkillLoadError::unusable(
                m,
                "field `operator` holds no action",
            ));
        };
        // A skill's steps start wherever the arm is and end at home: a motion just before a
        // skill would move the arm where nothing uses it (and the arm would make it before
        // handing over). The cell asks every skill what it asks pick and place between
        // motions, (CanMove).
        action.precondition = Formula::And(vec![
            action.precondition,
            Formula::Atom(Atom {
                predicate: "canmove".into(),
                args: Vec::new(),
            }),
        ]);
        if problem
            .domain
            .actions
            .iter()
            .any(|a| a.name.eq_ignore_ascii_case(&action.name))
        {
            return Err(SkillLoadError::unusable(
                m,
                format!("action `{}` is already in the domain", action.name),
            ));
        }
        let precondition = atoms_of(&action.precondition);
        let state_atom = precondition
            .iter()
            .find(|a| a.predicate.eq_ignore_ascii_case(&spec.state))
            .ok_or_else(|| {
                SkillLoadError::unusable(
                    m,
                    format!(
                        "planning.state `{}` is not a positive precondition of the operator",
                        spec.state
                    ),
                )
            })?;
        let vars: Vec<String> = state_atom
            .args
            .iter()
            .map(|t| t.as_var().cloned().unwrap_or_default())
            .collect();
        if vars.iter().any(String::is_empty) {
            return Err(SkillLoadError::unusable(
                m,
                format!("`{}` must take variables only", spec.state),
            ));
        }
        if spec.target_size.is_some() {
            declared.push(PredicateDecl {
                name: target_predicate(skill),
                params: params(1),
            });
        }
        problem.domain.predicates = declared;
        let fluents = fluents(problem);
        // Scene facts the operator asks of each state object restrict where x_0 is built.
        let mut domain = Vec::new();
        for i in 0..n {
            domain.push(format!("(Resting ?o{i} ?p{i})"));
            for a in &precondition {
                if a.args.len() == 1
                    && a.args[0].as_var() == Some(&vars[2 * i])
                    && !fluents.iter().any(|f| f.eq_ignore_ascii_case(&a.predicate))
                {
                    domain.push(format!("({} ?o{i})", a.predicate));
                }
            }
        }
        if spec.target_size.is_some() {
            domain.push(format!(
                "({} ?o{})",
                target_predicate(skill),
                spec.target_index
            ));
        }
        let inputs: Vec<String> = (0..n).map(|i| format!("?o{i} ?p{i}")).collect();
        let inputs = inputs.join(" ");
        let state = format!("({} {inputs} ?x)", spec.state);
        let effects: Vec<String> = (0..n).map(|i| format!("?e{i}")).collect();
        let certified: Vec<String> = (0..n)
            .map(|i| {
                format!(
                    "(Pose ?o{i} ?e{i}) (AnyGrasp ?o{i} ?e{i}) (Resting ?o{i} ?e{i}) \
                     (Observes ?o{i} ?g ?e{i})"
                )
            })
            .collect();
        let name = m.name.to_lowercase();
        let text = format!(
            "(define (stream {name})
  (:stream {name}-sub-goal
    :inputs ({inputs}) :domain (and {})
    :outputs (?x ?g {})
    :certified (and {state} ({} ?x) ({} ?x ?g) {})))",
            domain.join(" "),
            effects.join(" "),
            spec.from,
            spec.to,
            certified.join(" ")
        );
        let streams = parse_stream_file(&text, &format!("{} (streams)", m.file.display()))
            .map_err(|e| SkillLoadError::unusable(m, format!("its streams: {e}")))?;
        problem.domain.actions.push(action);
        problem.streams.streams.extend(streams.streams);
    }
    Ok(())
}

/// The pose an effect state gives object `i`: its x, y and yaw; its height and tilt as when
/// the state was taken (the skills slide objects on their table).
pub(crate) fn effect_pose(state: &SkillState, effect: &[f64], i: usize) -> Isometry3<f64> {
    let before = state.poses[i];
    let (x, y, yaw) = (effect[3 * i], effect[3 * i + 1], effect[3 * i + 2]);
    Isometry3::from_parts(
        Translation3::new(x, y, before.translation.vector.z),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

fn name_of(v: &Value) -> &str {
    v.as_name()
        .expect("stream inputs are checked by the domain")
}

fn custom<T: 'static>(v: &Value) -> &T {
    v.downcast_ref::<T>()
        .expect("stream inputs are certified by the domain")
}

/// The static predicate naming the objects a skill with a `target_size` may take as its
/// target (see [`skill_target_facts`]).
fn target_predicate(skill: &PlanningSkill) -> String {
    format!("{}-target", skill.manifest.name.to_lowercase())
}

/// The facts saying which objects of `scene` each skill may take as its target: those whose
/// size lies in the skill's `target_size` (half the footprint's larger extent), so that no
/// state, Θ query or sub-goal is ever made for an object the skill was not trained on
/// (EdgePush offered a 4 cm cup, Retrieve a 16 cm plate); a (skill, object) pair of
/// `effects_reached` is left out.
pub fn skill_target_facts(
    scene: &SceneInstance,
    skills: &[Arc<PlanningSkill>],
    effects_reached: &[(String, String)],
) -> Vec<Fact> {
    let mut facts = Vec::new();
    for skill in skills {
        let Some([lo, hi]) = skill.spec.target_size else {
            continue;
        };
        let reached = |o: &str| {
            effects_reached
                .iter()
                .any(|(s, t)| s.eq_ignore_ascii_case(skill.name()) && t == o)
        };
        for o in scene.objects.iter().filter(|o| !reached(&o.name)) {
            let size = match o.shape {
                Shape::Cuboid { half_extents } => half_extents.x.max(half_extents.y),
                Shape::Cylinder { radius, .. } => radius,
            };
            // A millimetre's grace: a size perception estimates lies that close to the file's.
            if (lo - 1e-3..=hi + 1e-3).contains(&size) {
                facts.push(Fact::new(&target_predicate(skill), [Value::name(&o.name)]));
            }
        }
    }
    facts
}

/// The implementations of each skill's streams over one scene, added to `map`.
pub fn skill_streams(
    mut map: StreamMap,
    geometry: Arc<SceneGeometry>,
    skills: &[Arc<PlanningSkill>],
    settings: &SkillSettings,
) -> StreamMap {
    for skill in skills {
        let name = skill.manifest.name.to_lowercase();
        let n = skill.spec.objects;
        let target = skill.spec.target_index;

        let s = skill.clone();
        let g = geometry.clone();
        let settings = settings.clone();
        // Each state's ranked substitutions, how many have been handed out, and (SB) how
        // many batches of samples have been drawn for it.
        let mut cursors: HashMap<Vec<u64>, Cursor> = HashMap::new();
        map = map.stream(&format!("{name}-sub-goal"), move |inputs: &[Value]| {
            let objects: Vec<String> = (0..n).map(|i| name_of(&inputs[2 * i]).into()).collect();
            if (1..n).any(|i| objects[..i].contains(&objects[i])) {
                return StreamResult::exhausted();
            }
            let poses: Vec<Isometry3<f64>> = (0..n)
                .map(|i| custom::<ObjectPose>(&inputs[2 * i + 1]).0)
                .collect();
            let vector = s.state_of(&poses);
            let key: Vec<u64> = vector.iter().map(|x| x.to_bits()).collect();
            let cursor = cursors.entry(key).or_insert_with(|| {
                let state = SkillState {
                    skill: s.name().to_string(),
                    objects,
                    poses,
                    vector,
                };
                // Θ verifies the precondition; only then does σ look for sub-goals. HB and
                // SB have neither: HB's heuristic alone decides, and SB samples as it is
                // asked for more (below).
                let accepted = matches!(settings.method, Method::Hb | Method::Sb)
                    || s.accepts_in(&g.scene, &state.objects, &state.poses)
                    .unwrap_or_else(|e| {
                        tracing::warn!(skill = s.name(), error = %e, "Θ could not be asked; the state is refused");
                        false
                    });
                let ranked = match settings.method {
                    Method::Hb => heuristic_sub_goals(&g, &s, &state),
                    Method::Sb => Vec::new(),
                    Method::Orl | Method::Srl if accepted => s
                        .rank_sub_goals(
                            &state.vector,
                            settings.min_optimism,
                            settings.max_sub_goals,
                            |effect| next_pick_possible(&g, &state, effect, target),
                        )
                        .unwrap_or_default(),
                    Method::Orl | Method::Srl => Vec::new(),
                };
                tracing::debug!(
                    skill = s.name(),
                    objects = ?state.objects,
                    x0 = ?state.vector,
                    theta = accepted,
                    sub_goals = ranked.len(),
                    best_optimism = ranked.first().map(|r| r.optimism),
                    "skill sub-goals"
                );
                Cursor {
                    state,
                    ranked,
                    next: 0,
                    batches: 0,
                }
            });
            if cursor.next == cursor.ranked.len() && cursor.may_sample(settings.method) {
                let Some(simulator) = &settings.simulator else {
                    tracing::warn!(skill = s.name(), "SB has no simulator to find effects with");
                    return StreamResult::exhausted();
                };
                let found =
                    sampled_sub_goals(&g, &s, &cursor.state, simulator.0.as_ref(), cursor.batches);
                cursor.batches += 1;
                cursor.ranked.extend(found);
            }
            let Some(kappa) = cursor.ranked.get(cursor.next) else {
                return if cursor.may_sample(settings.method) {
                    StreamResult::none()
                } else {
                    StreamResult::exhausted()
                };
            };
            cursor.next += 1;
            let state = &cursor.state;
            let mut out = vec![
                Value::custom(state.clone()),
                Value::custom(SkillEffect {
                    skill: s.name().to_string(),
                    objects: state.objects.clone(),
                    target: state.objects[target].clone(),
                    initial_state: state.vector.clone(),
                    sub_goal: kappa.sub_goal.clone(),
                    expected_effect: kappa.effect.clone(),
                    optimism: kappa.optimism,
                }),
            ];
            out.extend(
                (0..n).map(|i| Value::custom(ObjectPose(effect_pose(state, &kappa.effect, i)))),
            );
            let more = cursor.next < cursor.ranked.len() || cursor.may_sample(settings.method);
            if more {
                StreamResult::some(vec![out])
            } else {
                StreamResult::last(vec![out])
            }
        });
        map = map.info(
            &format!("{name}-sub-goal"),
            StreamInfo {
                p_success: 0.8,
                overhead: 2.0,
                optimistic_by_objects: true,
                ..StreamInfo::default()
            },
        );
    }
    map
}

/// HB's grounding of a skill on `state`: for EdgePush, the heuristic pushes (one per side the
/// plate can be pushed over, nearest first: the sampler's whole sequence) that the arm can
/// make, each its push line as x_g and the pose it is assumed to leave as the effect, η 1
/// (HB takes its effects as certain). No other skill has a heuristic: none.
fn heuristic_sub_goals(
    geometry: &SceneGeometry,
    skill: &PlanningSkill,
    state: &SkillState,
) -> Vec<RankedSubGoal> {
    let Some(MotionSpec::EdgePush(motion)) = &skill.manifest.motion else {
        return Vec::new();
    };
    let target = skill.spec.target_index;
    let Some(object) = geometry.scene.object(&state.objects[target]) else {
        return Vec::new();
    };
    let pose = state.poses[target];
    let Some(table) = table_under(&geometry.surfaces, &object.shape, &pose) else {
        return Vec::new();
    };
    // The room a placement by the rim has (`SceneGeometry::rim_overhang`).
    let room = Overhang {
        min: rim_overhang_needed(&geometry.settings.hand),
        centre_inside: CENTRE_ON_TABLE,
    };
    let scene = scene_in_state(geometry, state);
    let target_name = &state.objects[target];
    edge_pushes(table, &object.shape, &pose, motion, &room)
        .into_iter()
        .filter(|push| {
            arm_can_push(
                &scene,
                geometry,
                motion,
                target_name,
                table.frame.translation.z,
                push.from,
                push.to,
            )
        })
        .map(|push| {
            let mut poses = state.poses.clone();
            poses[target] = push.effect;
            RankedSubGoal {
                sub_goal: push.line(),
                effect: skill.state_of(&poses),
                optimism: 1.0,
                success_rate: 1.0,
                distance: 0.0,
            }
        })
        .collect()
}

/// The scene as `state` has it: the skill's objects at the state's poses, the others where
/// the scene estimate has them.
pub(crate) fn scene_in_state(geometry: &SceneGeometry, state: &SkillState) -> SceneInstance {
    let mut scene = geometry.scene.clone();
    for (name, p) in state.objects.iter().zip(&state.poses) {
        if let Some(o) = scene.objects.iter_mut().find(|o| &o.name == name) {
            o.pose = *p;
        }
    }
    scene
}

/// Whether the arm can make the push of the pusher's centre from `from` to `to` on a table
/// top at `top_z` in `scene`, from home and back: IK above its start, the descent, push and
/// lift lines, and both transits. A push is a motion of the plan like any other, and a
/// grounding that offers one the arm cannot make only moves the failure into execution.
#[allow(clippy::too_many_arguments)]
pub(crate) fn arm_can_push(
    scene: &SceneInstance,
    geometry: &SceneGeometry,
    motion: &EdgePushMotion,
    target: &str,
    top_z: f64,
    from: [f64; 2],
    to: [f64; 2],
) -> bool {
    let home = scene.robot.home;
    push_motions(
        scene,
        &geometry.panda,
        motion,
        target,
        top_z,
        from,
        to,
        &home,
        &home,
        0,
    )
    .is_ok()
}

/// The next action's predicate on one effect state: some grasp of the target object, where
/// the effect state puts it, has an IK solution with a straight approach clear of the fixed
/// scene and of the skill's other objects where the same effect state puts them.
pub(crate) fn next_pick_possible(
    geometry: &SceneGeometry,
    state: &SkillState,
    effect: &[f64],
    target: usize,
) -> bool {
    let pose = effect_pose(state, effect, target);
    let object = &state.objects[target];
    let others: Vec<(String, Isometry3<f64>)> = (0..state.objects.len())
        .filter(|&i| i != target)
        .map(|i| (state.objects[i].clone(), effect_pose(state, effect, i)))
        .collect();
    geometry.pick_possible(object, &pose, &others)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_medoid_is_the_state_nearest_the_others() {
        let a = [0.0, 0.0];
        let b = [1.0, 0.0];
        let c = [1.1, 0.0];
        let d = [5.0, 0.0];
        let states: Vec<&[f64]> = vec![&a, &b, &c, &d];
        assert_eq!(medoid(&states), Some(&b[..]));
        assert_eq!(medoid(&[]), None);
    }
}
