//! Planning one scene end to end: problem, streams, PDDLStream's adaptive algorithm, plan.

use std::sync::Arc;
use std::time::Duration;

use orl_pddlstream::search::SearchConfig;
use orl_pddlstream::stream::{AdaptiveOptions, PlanStatus, solve_adaptive};
use orl_robot_model::Panda;
use orl_scenario::SceneInstance;

use crate::plan::{Plan, PlanError};
use crate::problem::{ManipulationProblem, ProblemError};
use crate::skill_actions::{
    PlanningSkill, SkillLoadError, SkillSettings, add_skills, skill_streams,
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

/// Plans `scene` with the Panda `panda`.
pub fn plan_scene(
    scene: &SceneInstance,
    panda: &Panda,
    options: &PlanningOptions,
) -> Result<Plan, PlanningError> {
    let mut problem = ManipulationProblem::from_scene(scene, &options.streams.hand)?;
    add_skills(&mut problem.problem, &options.skills)?;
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
            .map(|(name, s)| format!("{name} {} of {} calls", s.calls - s.successes, s.calls))
            .collect();
        let mut why = if failed.is_empty() {
            "no stream came back empty".to_string()
        } else {
            format!("streams that came back empty: {}", failed.join(", "))
        };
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
