//! Planning one scene end to end: problem, streams, PDDLStream's adaptive algorithm, plan.

use std::sync::Arc;
use std::time::{Duration, Instant};

use orl_pddlstream::search::SearchConfig;
use orl_pddlstream::stream::{AdaptiveOptions, PlanStatus, PlannerStats, solve_adaptive};
use orl_robot_model::Panda;
use orl_scenario::SceneInstance;

use crate::plan::{Plan, PlanError};
use crate::problem::{ManipulationProblem, ProblemError};
use crate::skill_actions::{
    PlanningSkill, SkillLoadError, SkillSettings, add_skills, skill_streams, skill_target_facts,
};
use crate::streams::{SceneGeometry, StreamSettings, stream_map};

/// Options of [`plan_scene`].
#[derive(Debug, Clone)]
pub struct PlanningOptions {
    pub seed: u64,
    pub max_time: Duration,
    pub initial_complexity: u32,
    pub search_sample_ratio: f64,
    pub search: SearchConfig,
    pub streams: StreamSettings,
    /// Skills whose actions join the domain (opened with
    /// [`crate::skill_actions::open_skills`]).
    pub skills: Vec<Arc<PlanningSkill>>,
    pub skill_settings: SkillSettings,
    /// Plan a goal of several facts one fact at a time (see [`plan_scene`]) before all of
    /// them together.
    pub goal_by_goal: bool,
    /// (skill, target object) pairs whose effect was reached and observed in this run: the
    /// skill is not offered that target again (a refinement that failed after it would
    /// otherwise plan the same skill once more, which would be done at once).
    pub effects_reached: Vec<(String, String)>,
}

impl Default for PlanningOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            max_time: Duration::from_secs(60),
            initial_complexity: 0,
            search_sample_ratio: 1.0,
            // Lazy weighted A* (Fast Downward's lazy_wastar with FF and preferred operators):
            // the same plans as the authors' eager ff-wastar3 here, in half the search time.
            search: SearchConfig::ff_lazy_wastar(3.0),
            streams: StreamSettings::default(),
            skills: Vec::new(),
            skill_settings: SkillSettings::default(),
            goal_by_goal: true,
            effects_reached: Vec::new(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PlanningError {
    #[error(transparent)]
    Problem(#[from] ProblemError),
    #[error(transparent)]
    Skill(#[from] SkillLoadError),
    #[error("collision world: {0}")]
    World(#[from] orl_motion::WorldError),
    #[error("planner setup: {0}")]
    Setup(String),
    #[error(
        "no plan: {status:?} after {seconds:.2} s ({searches} searches, complexity {complexity}); {failed}"
    )]
    NotSolved {
        status: PlanStatus,
        seconds: f64,
        searches: usize,
        complexity: u32,
        /// The streams that came back empty, with how often: where the geometry said no.
        failed: String,
    },
    #[error(transparent)]
    Plan(#[from] PlanError),
}

/// Share of the time limit that planning goal by goal may take before the goals are planned
/// together in what is left.
const GOAL_BY_GOAL_SHARE: f64 = 0.5;

/// Plans `scene` with the Panda `panda`.
///
/// A goal of several facts is planned one fact at a time first (with
/// [`PlanningOptions::goal_by_goal`]): the first fact from the scene, then the first two from
/// where that plan leaves the scene, and so on, each part keeping the facts before it, so the
/// parts joined are a plan for the whole goal. The facts of a cell's goal meet only in space
/// (serving: the plate and the cup each on the high table), and each part is a problem of a
/// few actions where the whole is one of many: the adaptive algorithm's optimistic plans, and
/// the stream instances it binds, grow with every object a plan may move. Where a part fails
/// (an earlier part's choice in the way), the goal is planned whole in the time left.
pub fn plan_scene(
    scene: &SceneInstance,
    panda: &Panda,
    options: &PlanningOptions,
) -> Result<Plan, PlanningError> {
    if !options.goal_by_goal {
        return plan_goal(scene, panda, options, None);
    }
    if scene.goal.len() == 1 {
        return plan_goal_by_goal(scene, panda, options, options.max_time).map_err(|b| b.0);
    }
    let started = Instant::now();
    let share = options.max_time.mul_f64(GOAL_BY_GOAL_SHARE);
    let tried = match plan_goal_by_goal(scene, panda, options, share) {
        Ok(plan) => return Ok(plan),
        Err(failed) => {
            let (cause, stats) = *failed;
            tracing::info!(%cause, "planning goal by goal failed; planning the goal whole");
            stats
        }
    };
    let whole = PlanningOptions {
        max_time: options.max_time.saturating_sub(started.elapsed()),
        ..options.clone()
    };
    let mut plan = plan_goal(scene, panda, &whole, None)?;
    let mut stats = tried;
    stats.add(&plan.stats);
    plan.stats = stats;
    Ok(plan)
}

/// [`plan_scene`]'s parts, one goal fact more each, within `budget`; on failure, the last
/// part's error and the counters of the parts tried.
fn plan_goal_by_goal(
    scene: &SceneInstance,
    panda: &Panda,
    options: &PlanningOptions,
    budget: Duration,
) -> Result<Plan, Box<(PlanningError, PlannerStats)>> {
    let deadline = Instant::now() + budget;
    let mut now = scene.clone();
    let mut steps = Vec::new();
    let mut cost = 0.0;
    let mut stats = PlannerStats::default();
    for facts in 1..=scene.goal.len() {
        now.goal = scene.goal[..facts].to_vec();
        // First with only the new fact's object movable, the rest obstacles where they
        // stand (a tool still a skill's tool); then, where that fails (something in its
        // way), with every object movable.
        let moved: Vec<String> = scene.goal[facts - 1].args.iter().take(1).cloned().collect();
        let reduced = now.objects.iter().any(|o| !moved.contains(&o.name));
        let tries: &[(Option<&[String]>, f64)] = if reduced && !stuck(&now, panda, options, &moved)
        {
            &[(Some(moved.as_slice()), 0.5), (None, 1.0)]
        } else {
            &[(None, 1.0)]
        };
        let mut plan = None;
        let mut error = None;
        for &(movable, share) in tries {
            let left = deadline.saturating_duration_since(Instant::now());
            let part = PlanningOptions {
                max_time: left.mul_f64(share),
                ..options.clone()
            };
            match plan_goal(&now, panda, &part, movable) {
                Ok(p) => {
                    plan = Some(p);
                    break;
                }
                Err(e) => {
                    if let PlanningError::NotSolved {
                        seconds, searches, ..
                    } = &e
                    {
                        stats.total_seconds += seconds;
                        stats.searches += searches;
                    }
                    tracing::info!(
                        goal = %goal_text(&now),
                        moving = movable.map_or("every object".into(), |m| m.join(", ")),
                        cause = %e,
                        "part not planned"
                    );
                    error = Some(e);
                }
            }
        }
        let Some(plan) = plan else {
            let e = error.expect("a part is tried at least once");
            return Err(Box::new((e, stats)));
        };
        stats.add(&plan.stats);
        tracing::debug!(
            goal = %goal_text(&now),
            actions = plan.steps.len(),
            seconds = plan.stats.total_seconds,
            "part planned"
        );
        now = match plan.scene_after(&now) {
            Ok(after) => after,
            Err(why) => {
                return Err(Box::new((
                    PlanningError::Setup(format!("after the part for {}: {why}", goal_text(&now))),
                    stats,
                )));
            }
        };
        cost += plan.cost;
        steps.extend(plan.steps);
    }
    Ok(Plan {
        scenario: scene.scenario.clone(),
        seed: scene.seed,
        steps,
        cost,
        stats,
    })
}

/// True when the objects of `moved` can be moved only by moving something else first: none
/// can be picked where it stands among the others (no grasp clears them), and no skill is
/// offered it. Planning with only them movable could then never succeed, and would search
/// until its share of the time is spent (15 s of 30 after a sweep that left the bar against
/// the cup), so that try is left out.
fn stuck(
    scene: &SceneInstance,
    panda: &Panda,
    options: &PlanningOptions,
    moved: &[String],
) -> bool {
    let Ok(geometry) = SceneGeometry::new(scene, panda.clone(), options.streams.clone()) else {
        return false;
    };
    let targets = skill_target_facts(scene, &options.skills, &options.effects_reached);
    moved.iter().all(|name| {
        let Some(object) = scene.object(name) else {
            return false;
        };
        let others: Vec<(String, nalgebra::Isometry3<f64>)> = scene
            .objects
            .iter()
            .filter(|o| &o.name != name)
            .map(|o| (o.name.clone(), o.pose))
            .collect();
        let offered = targets
            .iter()
            .any(|f| f.args.first().and_then(|a| a.as_name()) == Some(name.as_str()));
        if offered || geometry.pick_possible(name, &object.pose, &others) {
            return false;
        }
        tracing::info!(
            object = %name,
            "not planned with only it movable: it cannot be picked where it stands among the \
             others, and no skill is offered it"
        );
        true
    })
}

fn goal_text(scene: &SceneInstance) -> String {
    let facts: Vec<String> = scene.goal.iter().map(|f| format!("({f})")).collect();
    facts.join(" ")
}

/// Plans `scene`'s whole goal at once, moving only the objects named in `movable` (all when
/// `None`).
fn plan_goal(
    scene: &SceneInstance,
    panda: &Panda,
    options: &PlanningOptions,
    movable: Option<&[String]>,
) -> Result<Plan, PlanningError> {
    let mut problem = ManipulationProblem::moving(scene, &options.streams.hand, movable)?;
    add_skills(&mut problem.problem, &options.skills)?;
    problem.problem.init.extend(skill_target_facts(
        scene,
        &options.skills,
        &options.effects_reached,
    ));
    let geometry = Arc::new(SceneGeometry::new(
        scene,
        panda.clone(),
        options.streams.clone(),
    )?);
    let mut streams = skill_streams(
        stream_map(geometry.clone(), options.seed),
        geometry,
        &options.skills,
        &options.skill_settings,
    );
    let adaptive = AdaptiveOptions {
        max_time: options.max_time,
        initial_complexity: options.initial_complexity,
        search_sample_ratio: options.search_sample_ratio,
        seed: options.seed,
        search: options.search.clone(),
        ..AdaptiveOptions::default()
    };
    let outcome = solve_adaptive(&problem.problem, &mut streams, &adaptive)
        .map_err(|e| PlanningError::Setup(e.to_string()))?;
    let Some(solution) = outcome.solution else {
        let failed: Vec<String> = outcome
            .stats
            .streams
            .iter()
            .filter(|(_, s)| s.successes < s.calls)
            .map(|(name, s)| {
                format!(
                    "{name} {} of {} calls ({:.1} s)",
                    s.calls - s.successes,
                    s.calls,
                    s.seconds
                )
            })
            .collect();
        let mut why = if failed.is_empty() {
            "no stream came back empty".to_string()
        } else {
            format!("streams that came back empty: {}", failed.join(", "))
        };
        why = format!(
            "{why}; {:.1} s in search, {:.1} s in streams",
            outcome.stats.search_seconds, outcome.stats.sample_seconds
        );
        if !outcome.stats.unreached_goals.is_empty() {
            why = format!(
                "no action reaches {}; {why}",
                outcome.stats.unreached_goals.join(", ")
            );
        }
        return Err(PlanningError::NotSolved {
            status: outcome.status,
            seconds: outcome.stats.total_seconds,
            searches: outcome.stats.searches,
            complexity: outcome.stats.final_complexity,
            failed: why,
        });
    };
    Ok(Plan::from_solution(
        &scene.scenario,
        scene.seed,
        &solution,
        outcome.stats,
    )?)
}
