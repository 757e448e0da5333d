//! The planner process: requests in, plans out.
//!
//! The iceoryx2 ports live on the serving thread; plans are computed on a worker thread so
//! that the serving thread keeps reading scene estimates and notices SIGTERM while a plan of
//! many seconds is under way. Requests that arrive meanwhile wait in the subscriber's buffer.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use orl_domain::method::Method;
use orl_domain::observe::end_with_observation;
use orl_domain::plan::{Motion, Plan, PlanStep, SkillCall};
use orl_domain::refine::{
    Observation, RefineError, Refinement, after_observes, from_where_the_arm_is, refine,
};
use orl_domain::sampled::SharedSimulator;
use orl_domain::skill_actions::{PlanningSkill, SkillSettings, open_skills, skill_target_facts};
use orl_domain::skill_step::{
    SkillStep, SkillStepError, plan_planned_push, plan_sampled_action, plan_skill_step,
};
use orl_domain::solve::{PlanningError, PlanningOptions, plan_scene};
use orl_domain::survey::{camera_pose, survey_step};
use orl_forward_sim::CellSimulator;
use orl_messages::services::{PLAN, PLAN_REQUEST, SCENE_ESTIMATE};
use orl_messages::{Ipc, PlanOutcome, PlanRequest, RequestKind, SceneEstimate};
use orl_pddlstream::stream::{PlanStatus, PlannerStats};
use orl_robot_model::Panda;
use orl_scenario::{Fact, ObjectRole, Scenario, ScenarioError, SceneInstance};

use crate::plan_message::{PlanMessageError, write_plan, write_step};
use crate::scene_from_estimate::{
    KnownPlaces, SceneEstimateError, check_estimate_age, describe_estimate, partial_scene,
    scene_from_estimate_knowing,
};

/// Where the scene of a request comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum SceneSource {
    /// The scenario file drawn with the request's seed (the simulator builds the same scene).
    #[default]
    Scenario,
    /// The latest scene estimate of orl-perception, merged with the scenario file.
    Perception,
}

/// Settings of the planner process.
#[derive(Debug, Clone)]
pub struct PlannerConfig {
    pub scenario: PathBuf,
    pub namespace: String,
    pub scene_source: SceneSource,
    /// Longest planning time of any request, s; also the limit of a request that names none.
    pub time_limit_s: f64,
    /// Oldest scene estimate a `perception` request is planned from, s.
    pub max_estimate_age_s: f64,
    /// How long a `perception` request waits for an estimate that young, s: a run's first
    /// request comes as soon as the processes are up, before perception has seen a frame.
    pub estimate_wait_s: f64,
    /// Skill bundle folders whose actions join the domain.
    pub skills: Vec<PathBuf>,
    /// A scenario overlay (`orl calibrate table`) laid over the scenario: its tables as
    /// measured.
    pub overlay: Option<PathBuf>,
    /// How skills are grounded and whether their effects are observed: the paper's method
    /// or one of its baselines.
    pub method: Method,
    /// Replay (`orl replay --into planner`): each request is answered from the newest
    /// estimate published before it, at once, its age judged against its own capture time
    /// (the recorded run's clock is not this one).
    pub lockstep: bool,
}

impl PlannerConfig {
    /// Defaults: scene from the scenario, the paper's 150 s limit, estimates up to 1 s old,
    /// waited for up to 5 s.
    pub fn new(scenario: impl Into<PathBuf>) -> Self {
        Self {
            scenario: scenario.into(),
            namespace: String::new(),
            scene_source: SceneSource::Scenario,
            time_limit_s: 150.0,
            max_estimate_age_s: 1.0,
            estimate_wait_s: 5.0,
            skills: Vec::new(),
            overlay: None,
            method: Method::Orl,
            lockstep: false,
        }
    }
}

/// Why the planner could not start or had to stop (a bad request is answered, never this).
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error("scenario {path}: {source}")]
    Scenario {
        path: PathBuf,
        source: ScenarioError,
    },
    #[error("skill bundle: {0}")]
    Skill(#[from] orl_domain::skill_actions::SkillLoadError),
    #[error("robot description {path}: {source}")]
    Robot {
        path: PathBuf,
        source: Box<orl_robot_model::ModelError>,
    },
    #[error("--{flag} {value}: {reason}")]
    Setting {
        flag: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("SB's simulator: {0}")]
    Simulator(#[from] orl_forward_sim::ForwardSimError),
    #[error(transparent)]
    Ipc(#[from] orl_messages::IpcError),
    #[error("the planning thread died")]
    Worker,
}

impl PlannerError {
    /// A bad command line or configuration (exit code 2) rather than a failure while running.
    pub fn is_configuration(&self) -> bool {
        matches!(
            self,
            PlannerError::Scenario { .. }
                | PlannerError::Skill(_)
                | PlannerError::Robot { .. }
                | PlannerError::Setting { .. }
                | PlannerError::Simulator(_)
        )
    }
}

/// Why one request got no plan. Each maps to the outcome it is answered with.
#[derive(Debug, thiserror::Error)]
pub enum RequestError {
    #[error("request for scenario {requested:?}, but this planner serves {loaded:?}")]
    WrongScenario { requested: String, loaded: String },
    #[error("no scene estimate received yet (--scene-source perception)")]
    NoEstimate,
    #[error(transparent)]
    Estimate(#[from] SceneEstimateError),
    #[error(transparent)]
    Scene(#[from] ScenarioError),
    #[error("goal {fact:?}: {reason}")]
    Goal { fact: String, reason: String },
    #[error(transparent)]
    Planning(#[from] PlanningError),
    #[error("plan does not fit the message: {0}")]
    Message(#[from] PlanMessageError),
    #[error("skill step: {0}")]
    SkillStep(#[from] SkillStepError),
    #[error("no skill `{0}` is loaded (orl-planner --skill)")]
    UnknownSkill(String),
    #[error(transparent)]
    Refine(#[from] orl_domain::refine::RefineError),
    #[error("the planner panicked: {0}")]
    Panicked(String),
    #[error("{missing}; after {views} view(s) of {tables} no viewpoint shows more of it")]
    NotFound {
        missing: SceneEstimateError,
        views: usize,
        tables: String,
    },
}

impl RequestError {
    /// The outcome a request that failed this way is answered with: `TimedOut` when the
    /// solver ran out of time, `Infeasible` for everything else (no plan will come of it).
    pub fn outcome(&self) -> PlanOutcome {
        match self {
            RequestError::Planning(PlanningError::NotSolved {
                status: PlanStatus::Timeout,
                ..
            }) => PlanOutcome::TimedOut,
            _ => PlanOutcome::Infeasible,
        }
    }
}

/// Parses "(on cup high_table)" (parentheses optional) against the names of `scene`.
fn parse_goal(text: &str, scene: &SceneInstance) -> Result<Fact, RequestError> {
    let bad = |reason: String| RequestError::Goal {
        fact: text.to_owned(),
        reason,
    };
    let inner = text.trim();
    let inner = inner
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .unwrap_or(inner);
    let mut words = inner.split_whitespace();
    let predicate = words
        .next()
        .ok_or_else(|| bad("empty fact".into()))?
        .to_lowercase();
    let args: Vec<String> = words.map(str::to_owned).collect();
    let known = |n: &str| {
        scene.object(n).is_some() || scene.table(n).is_some() || scene.region(n).is_some()
    };
    if let Some(unknown) = args.iter().find(|a| !known(a)) {
        return Err(bad(format!(
            "`{unknown}` is no object, table or region of scenario {:?}",
            scene.scenario
        )));
    }
    Ok(Fact { predicate, args })
}

/// What one request needs besides the loaded scenario.
#[derive(Debug, Clone)]
pub struct Job {
    pub request: PlanRequest,
    /// The latest scene estimate when the request came (perception only).
    pub estimate: Option<Box<SceneEstimate>>,
    /// CLOCK_MONOTONIC time the request came, ns.
    pub received_ns: u64,
}

/// The loaded scenario and robot, and how requests are turned into plans.
#[derive(Debug, Clone)]
pub struct Planner {
    config: PlannerConfig,
    scenario: Scenario,
    panda: Panda,
    skills: Vec<Arc<PlanningSkill>>,
    /// The skills' effect model (their training cells): SB's effects in planning; for ORL and
    /// SRL, what a sweep the arm cannot make is replaced by in execution. HB has none.
    simulator: Option<SharedSimulator>,
}

impl Planner {
    /// Loads the scenario and its robot; checks the settings.
    pub fn new(config: PlannerConfig) -> Result<Self, PlannerError> {
        let positive = |flag, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(PlannerError::Setting {
                    flag,
                    value,
                    reason: "must be a positive number of seconds",
                })
            }
        };
        positive("time-limit", config.time_limit_s)?;
        positive("max-estimate-age", config.max_estimate_age_s)?;
        positive("estimate-wait", config.estimate_wait_s)?;
        let scenario = Scenario::load_with_overlay(&config.scenario, config.overlay.as_deref())
            .map_err(|source| PlannerError::Scenario {
                path: config.scenario.clone(),
                source,
            })?;
        if let Some(overlay) = &scenario.overlay {
            tracing::info!("tables as measured in the overlay {}", overlay.display());
        }
        let nominal = scenario.nominal();
        let panda = match &nominal.robot.urdf {
            Some(path) => Panda::from_urdf_file(path).map_err(|source| PlannerError::Robot {
                path: path.clone(),
                source: Box::new(source),
            })?,
            None => Panda::new(),
        };
        // A bundle that cannot be planned with stops the process at start-up, not a request.
        let skills = open_skills(&config.skills)?;
        for s in &skills {
            tracing::info!(skill = s.name(), bundle = %s.manifest.dir.display(), "skill loaded");
        }
        let simulator = match config.method {
            Method::Sb => Some(CellSimulator::shared(&scenario, &skills)?),
            // Only a fallback in execution: without it, the nearest sweep the arm can make.
            Method::Orl | Method::Srl => CellSimulator::shared(&scenario, &skills)
                .inspect_err(|e| {
                    tracing::warn!(
                        "no effect model for the skills ({e}): a sweep the arm cannot make is \
                         replaced by the nearest it can, whatever its effect"
                    )
                })
                .ok(),
            Method::Hb => None,
        };
        Ok(Self {
            config,
            scenario,
            panda,
            skills,
            simulator,
        })
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The planning time a request gets: its own limit, at most `--time-limit`.
    pub fn time_limit(&self, request: &PlanRequest) -> Duration {
        let asked = request.time_limit_s;
        let limit = if asked.is_finite() && asked > 0.0 {
            asked.min(self.config.time_limit_s)
        } else {
            self.config.time_limit_s
        };
        Duration::from_secs_f64(limit)
    }

    /// The scene a request is planned in, with the request's goal if it names one.
    pub fn scene(&self, job: &Job) -> Result<SceneInstance, RequestError> {
        self.scene_seen(job, job.estimate.as_deref(), &[])
    }

    /// [`Planner::scene`] from `estimate` (the job's, or what a survey saw with it), its
    /// objects matched near where the run last knew them.
    fn scene_seen(
        &self,
        job: &Job,
        estimate: Option<&SceneEstimate>,
        known: &KnownPlaces,
    ) -> Result<SceneInstance, RequestError> {
        let request = &job.request;
        if request.scenario.as_str() != self.scenario.name {
            return Err(RequestError::WrongScenario {
                requested: request.scenario.as_str().to_owned(),
                loaded: self.scenario.name.clone(),
            });
        }
        let mut scene = match self.config.scene_source {
            SceneSource::Scenario => self.scenario.instantiate(request.seed)?,
            SceneSource::Perception => {
                let estimate = estimate.ok_or(RequestError::NoEstimate)?;
                let latest = job.estimate.as_deref().ok_or(RequestError::NoEstimate)?;
                check_estimate_age(latest, job.received_ns, self.config.max_estimate_age_s)?;
                let scene = scene_from_estimate_knowing(&self.scenario, estimate, known)?;
                for t in &scene.tables {
                    let c = t.pose.translation.vector;
                    tracing::info!(
                        "request {}: {} at ({:.4}, {:.4}), yaw {:.4} rad from {} seen edge(s)",
                        request.sequence,
                        t.name,
                        c.x,
                        c.y,
                        t.pose.rotation.euler_angles().2,
                        estimate.edges().len()
                    );
                }
                for o in &scene.objects {
                    let t = o.pose.translation.vector;
                    tracing::info!(
                        "request {}: {} seen at ({:.4}, {:.4}, {:.4}), yaw {:.3} rad, {:?} \
                         (estimate {})",
                        request.sequence,
                        o.name,
                        t.x,
                        t.y,
                        t.z,
                        o.pose.rotation.euler_angles().2,
                        o.shape,
                        estimate.sequence
                    );
                }
                scene
            }
        };
        if let Some(q) = request.start() {
            scene.robot.home = q;
        }
        if !request.goals().is_empty() {
            scene.goal = request
                .goals()
                .iter()
                .map(|g| parse_goal(g.as_str(), &scene))
                .collect::<Result<_, _>>()?;
        }
        Ok(scene)
    }

    /// The objects a request's goal facts name first (`(on cup2 goal_region)`: cup2).
    fn goal_objects(&self, request: &PlanRequest) -> Result<Vec<String>, RequestError> {
        let nominal = self.scenario.nominal();
        request
            .goals()
            .iter()
            .map(|g| {
                let fact = parse_goal(g.as_str(), &nominal)?;
                fact.args
                    .first()
                    .cloned()
                    .ok_or_else(|| RequestError::Goal {
                        fact: g.as_str().to_owned(),
                        reason: "it names no object".into(),
                    })
            })
            .collect()
    }

    fn options(&self, request: &PlanRequest) -> PlanningOptions {
        PlanningOptions {
            seed: request.seed,
            max_time: self.time_limit(request),
            // SRL's TAMP knows pick, place and motions alone; its skills are tried outside it.
            skills: match self.config.method {
                Method::Srl => Vec::new(),
                Method::Orl | Method::Hb | Method::Sb => self.skills.clone(),
            },
            skill_settings: SkillSettings {
                method: self.config.method,
                simulator: match self.config.method {
                    Method::Sb => self.simulator.clone(),
                    Method::Orl | Method::Hb | Method::Srl => None,
                },
                ..SkillSettings::default()
            },
            ..PlanningOptions::default()
        }
    }

    /// Plans one task request.
    pub fn plan(&self, job: &Job) -> Result<Plan, RequestError> {
        self.plan_in(job, self.scene(job)?)
    }

    fn plan_in(&self, job: &Job, scene: SceneInstance) -> Result<Plan, RequestError> {
        let options = self.options(&job.request);
        let mut plan = plan_scene(&scene, &self.panda, &options)?;
        self.end_observed(&scene, &mut plan, &options);
        Ok(plan)
    }

    /// The scene is observed after the plan (the goal check): end it with the camera over
    /// what it placed, not a few centimetres from it.
    fn end_observed(&self, scene: &SceneInstance, plan: &mut Plan, options: &PlanningOptions) {
        if !end_with_observation(scene, &self.panda, plan, &options.streams) {
            tracing::warn!(
                "no reachable viewpoint above what the plan places: the scene will be observed \
                 from where the plan ends"
            );
        }
    }

    /// The scene a request is planned in, from what this view and the survey's earlier ones
    /// saw; or, while an object of the scenario is missing from them, a survey: the step to a
    /// viewpoint of the part of its table no view has shown, after which the request is asked
    /// again. Views are merged only while nothing but the camera moves: those of a survey,
    /// and those the last request was answered from when its answer moved nothing (a skill's
    /// last step, after which its refinement is asked at once).
    fn look(&self, job: &Job, session: &mut Session) -> Result<Seen, RequestError> {
        if self.config.scene_source != SceneSource::Perception {
            return self.scene(job).map(|s| Seen::Scene(Box::new(s)));
        }
        let now = job.estimate.as_deref().ok_or(RequestError::NoEstimate)?;
        let before = session.survey.take().or_else(|| session.settled.take());
        let seen = match &before {
            Some(views) => Box::new(SceneEstimate::merge_views(&views.seen, now)),
            None => Box::new(now.clone()),
        };
        tracing::debug!(
            "request {}: seen in {} view(s): {}",
            job.request.sequence,
            before.as_ref().map_or(1, |s| s.cameras.len() + 1),
            describe_estimate(&seen)
        );
        let (partial, mut missing) = partial_scene(&self.scenario, &seen, &session.known)?;
        let looking = job.request.kind == RequestKind::Look;
        if looking {
            // A look after the plan is for the goal's objects alone: the bar set down out of
            // every view is no concern of the goal check.
            let wanted = self.goal_objects(&job.request)?;
            missing.retain(|m| {
                matches!(m, SceneEstimateError::MissingObject { object, .. }
                    if wanted.contains(object))
            });
        }
        let start = job
            .request
            .start()
            .unwrap_or(self.scenario.nominal().robot.home);
        let mut cameras = before.map(|s| s.cameras).unwrap_or_default();
        cameras.push(camera_pose(&partial, &self.panda, &start));
        if missing.is_empty() && looking {
            tracing::info!(
                "request {}: every object of the goal seen, in {} view(s)",
                job.request.sequence,
                cameras.len()
            );
            return Ok(Seen::Goal);
        }
        if missing.is_empty() {
            if cameras.len() > 1 {
                tracing::info!(
                    "request {}: every object of the task seen, with {} earlier view(s)",
                    job.request.sequence,
                    cameras.len() - 1
                );
            }
            let scene = self.scene_seen(job, Some(&seen), &session.known)?;
            session.note_seen(&scene);
            session.settled = Some(Survey { seen, cameras });
            return Ok(Seen::Scene(Box::new(scene)));
        }
        let nominal = self.scenario.nominal();
        let mut tables: Vec<&str> = Vec::new();
        // A view counts as showing where the largest missing object could stand only if it
        // would show that object whole.
        let mut object_radius: f64 = 0.0;
        for m in &missing {
            if let SceneEstimateError::MissingObject { object, .. } = m
                && let Some(o) = nominal.object(object)
            {
                object_radius = object_radius.max(o.shape.footprint_radius());
                // Where to look, likeliest first: the table it was last seen on or a plan of
                // this run put it on, then the one it starts on (a plan cut short, a grasp
                // that held nothing in serving seed 5, never put it down where it was to go).
                let last = session
                    .last_known(object)
                    .and_then(|pose| nominal.table_under(&pose.translation.vector, &o.shape))
                    .map(|(t, _)| t.name.as_str());
                for table in last.into_iter().chain([o.support.as_str()]) {
                    if !tables.contains(&table) {
                        tables.push(table);
                    }
                }
            }
        }
        let not_found = |missing: SceneEstimateError, views| RequestError::NotFound {
            missing,
            views,
            tables: tables.join(", "),
        };
        if cameras.len() > MAX_SURVEY_VIEWS * tables.len() {
            return Err(not_found(missing.swap_remove(0), cameras.len()));
        }
        let options = self.options(&job.request);
        let mut scene = partial;
        scene.robot.home = start;
        // The likeliest table until no view shows more of it, then the next one with it.
        let Some((step, looked)) = (1..=tables.len()).find_map(|n| {
            survey_step(
                &scene,
                &self.panda,
                &start,
                &tables[..n],
                object_radius,
                &cameras,
                &options.streams.rrt,
                options.streams.margin,
            )
            .map(|step| (step, &tables[..n]))
        }) else {
            return Err(not_found(missing.swap_remove(0), cameras.len()));
        };
        let also: Vec<&str> = missing[1..]
            .iter()
            .filter_map(|m| match m {
                SceneEstimateError::MissingObject { object, .. } => Some(object.as_str()),
                _ => None,
            })
            .collect();
        tracing::info!(
            "request {}: {}{}; survey view {} of {}",
            job.request.sequence,
            missing[0],
            match also.is_empty() {
                true => String::new(),
                false => format!(" (not seen either: {})", also.join(", ")),
            },
            cameras.len() + 1,
            looked.join(", ")
        );
        session.survey = Some(Survey { seen, cameras });
        Ok(Seen::Survey(Plan {
            scenario: self.scenario.name.clone(),
            seed: Some(job.request.seed),
            steps: vec![step],
            cost: 0.0,
            stats: Default::default(),
        }))
    }

    /// Answers one request of any kind, with what `session` remembers of the run's earlier
    /// ones.
    pub fn answer(&self, job: &Job, session: &mut Session) -> Result<Reply, RequestError> {
        let reply = self.answer_in(job, session);
        // What was seen holds for the next request only if nothing but the camera moves
        // before it: after a skill's last step (no motion) its refinement is asked at once.
        if !matches!(reply, Ok(Reply::Step(SkillStep::Done))) {
            session.settled = None;
        }
        reply
    }

    fn answer_in(&self, job: &Job, session: &mut Session) -> Result<Reply, RequestError> {
        let request = &job.request;
        // A method that does not observe its skills' effects carries on with the plan as it
        // was made: no look, no refinement.
        if request.kind == RequestKind::Refine
            && !self.config.method.observes_effects()
            && let Some(previous) = session.pending.take()
        {
            let (plan, assumed) = self.as_planned(job, &previous, session.pending_scene.take())?;
            tracing::info!(
                "request {}: {} does not observe a skill's effect: the {} steps after it run as \
                 planned",
                request.sequence,
                self.config.method,
                plan.steps.len()
            );
            session.pending = hands_over(&plan).then(|| plan.clone());
            session.pending_scene = assumed;
            return Ok(Reply::Plan(plan));
        }
        let scene = match self.look(job, session)? {
            Seen::Survey(plan) => return Ok(Reply::Survey(plan)),
            // A look plans nothing: its objects are seen (every method's plan is judged on
            // the same views).
            Seen::Goal => return Ok(Reply::Step(SkillStep::Done)),
            Seen::Scene(_) if request.kind == RequestKind::Look => {
                return Ok(Reply::Step(SkillStep::Done));
            }
            Seen::Scene(scene) => *scene,
        };
        if self.config.method == Method::Srl && request.kind != RequestKind::SkillStep {
            let plan = self.srl_plan(job, scene, session)?;
            session.note_places(&plan);
            return Ok(Reply::Plan(plan));
        }
        // What HB's and SB's rest of the plan is assumed to start from.
        let planned_in = (!self.config.method.observes_effects()).then(|| scene.clone());
        let plan = match request.kind {
            RequestKind::SkillStep => return self.skill_step(job, scene).map(Reply::Step),
            RequestKind::Task => self.plan_in(job, scene)?,
            RequestKind::Look => unreachable!("a look is answered above"),
            RequestKind::Refine => match session.pending.take() {
                Some(previous) => self.refined(job, scene, &previous)?,
                None => {
                    tracing::warn!(
                        "request {}: no plan to refine (none handed over to a skill); the task is \
                         planned from what is seen",
                        request.sequence
                    );
                    self.plan_in(job, scene)?
                }
            },
        };
        session.pending = hands_over(&plan).then(|| plan.clone());
        session.pending_scene = planned_in.filter(|_| session.pending.is_some());
        session.note_places(&plan);
        Ok(Reply::Plan(plan))
    }

    /// HB's and SB's answer to a refinement: what follows the skill as planned, its motions
    /// grounded again from where the arm is now among the objects where the plan assumes
    /// them (`planned_in`: the scene the plan was made in, kept with it in the session); and
    /// that assumed scene, for the next skill's refinement.
    fn as_planned(
        &self,
        job: &Job,
        previous: &Plan,
        planned_in: Option<SceneInstance>,
    ) -> Result<(Plan, Option<SceneInstance>), RequestError> {
        let scene = planned_in.ok_or_else(|| RefineError {
            failures: vec!["no scene kept with the plan to carry on".into()],
        })?;
        let started = Instant::now();
        let (_, following) = after_the_skill(previous);
        let done = Plan {
            steps: previous.steps[..previous.steps.len() - following.len()].to_vec(),
            ..previous.clone()
        };
        let assumed = done.scene_after(&scene).map_err(|e| RefineError {
            failures: vec![format!("the scene the plan assumes after the skill: {e}")],
        })?;
        let start = job
            .request
            .start()
            .unwrap_or(self.scenario.nominal().robot.home);
        let options = self.options(&job.request);
        let steps = from_where_the_arm_is(&assumed, &self.panda, following, start, &options)?;
        let plan = Plan {
            steps,
            // Only its motions were planned for it.
            stats: PlannerStats {
                total_seconds: started.elapsed().as_secs_f64(),
                ..PlannerStats::default()
            },
            ..previous.clone()
        };
        Ok((plan, Some(assumed)))
    }

    /// The next step of the skill a [`RequestKind::SkillStep`] names, from the scene seen now.
    fn skill_step(&self, job: &Job, scene: SceneInstance) -> Result<SkillStep, RequestError> {
        let request = &job.request;
        let call = &request.skill;
        let name = call.skill.as_str();
        let skill = self
            .skills
            .iter()
            .find(|s| s.name().eq_ignore_ascii_case(name))
            .ok_or_else(|| RequestError::UnknownSkill(name.to_owned()))?;
        let objects: Vec<String> = call.objects().map(str::to_owned).collect();
        // The step starts where the arm is (the request's start, in the scene's
        // home) and ends at the scenario's home, where the camera sees the table.
        let home = self.scenario.nominal().robot.home;
        // HB's x_g is the push it planned, SB's the action it sampled; the others' is π's
        // goal, run closed loop.
        let (start, seed) = (
            &scene.robot.home,
            request.seed.wrapping_add(u64::from(call.step)),
        );
        let (goal, steps) = (call.goal(), call.step);
        let planned = match self.config.method {
            Method::Hb => plan_planned_push(
                &scene,
                &self.panda,
                skill,
                &objects,
                goal,
                start,
                &home,
                steps,
                seed,
            ),
            Method::Sb => plan_sampled_action(
                &scene,
                &self.panda,
                skill,
                &objects,
                goal,
                start,
                &home,
                steps,
                seed,
            ),
            Method::Orl | Method::Srl => plan_skill_step(
                &scene,
                &self.panda,
                skill,
                &objects,
                goal,
                start,
                &home,
                steps,
                seed,
                self.simulator.as_ref().map(|s| s.0.as_ref()),
            ),
        };
        let step = match planned {
            // A trial of SRL's ends when its steps are spent; the task is then planned again
            // from what it left.
            Err(e @ SkillStepError::OutOfSteps { .. }) if self.config.method == Method::Srl => {
                tracing::info!("request {}: SRL's trial ends: {e}", request.sequence);
                SkillStep::Done
            }
            other => other?,
        };
        match &step {
            SkillStep::Done => tracing::info!(
                "request {}: skill {name} on {objects:?}: effect reached after {} step(s)",
                request.sequence,
                call.step
            ),
            SkillStep::Motion { action, push, .. } => tracing::info!(
                "request {}: skill {name} step {}: action {action:?}, push ({:.3}, {:.3}) \
                 -> ({:.3}, {:.3})",
                request.sequence,
                call.step + 1,
                push.0[0],
                push.0[1],
                push.1[0],
                push.1[1]
            ),
        }
        Ok(step)
    }

    /// SRL's answer to a task or refinement request: TAMP without skills from what is seen,
    /// within what is left of the run's planning budget; where it finds no plan, the next of
    /// its skill trials (a plan that hands over to it at once).
    fn srl_plan(
        &self,
        job: &Job,
        scene: SceneInstance,
        session: &mut Session,
    ) -> Result<Plan, RequestError> {
        let started = Instant::now();
        let mut options = self.options(&job.request);
        options.max_time = options
            .max_time
            .saturating_sub(Duration::from_secs_f64(session.srl_planning_s));
        let planned = plan_scene(&scene, &self.panda, &options);
        session.srl_planning_s += started.elapsed().as_secs_f64();
        let failed = match planned {
            Ok(mut plan) => {
                self.end_observed(&scene, &mut plan, &options);
                return Ok(plan);
            }
            Err(e @ PlanningError::NotSolved { .. }) if !options.max_time.is_zero() => e,
            Err(e) => return Err(e.into()),
        };
        let trials = srl_trials(&scene, &self.skills);
        let Some(call) = session.next_trial(&trials) else {
            tracing::info!(
                "request {}: SRL found no plan, and each of its {} skill trial(s) was made \
                 {SRL_ROUNDS} time(s)",
                job.request.sequence,
                trials.len()
            );
            return Err(failed.into());
        };
        tracing::info!(
            "request {}: SRL found no plan ({failed}); it tries the skill {} on {:?}",
            job.request.sequence,
            call.skill,
            call.objects
        );
        let target = self
            .skills
            .iter()
            .find(|s| s.name() == call.skill)
            .map(|s| call.objects[s.spec.target_index].clone());
        Ok(Plan {
            scenario: scene.scenario.clone(),
            seed: Some(job.request.seed),
            steps: vec![PlanStep {
                action: call.skill.to_lowercase(),
                args: call.objects.clone(),
                object: target,
                object_pose: None,
                grasp: None,
                motion: Motion::Skill(call),
            }],
            cost: 0.0,
            stats: PlannerStats {
                total_seconds: started.elapsed().as_secs_f64(),
                ..PlannerStats::default()
            },
        })
    }

    /// After the skill `previous` handed over to, and its observe: the steps that followed
    /// it grounded again in the scene as seen now, from where the arm is (paper, III-E).
    fn refined(
        &self,
        job: &Job,
        scene: SceneInstance,
        previous: &Plan,
    ) -> Result<Plan, RequestError> {
        let started = Instant::now();
        let options = self.options(&job.request);
        let (skill, following) = after_the_skill(previous);
        let observation = Observation {
            poses: scene
                .objects
                .iter()
                .map(|o| (o.name.clone(), o.pose))
                .collect(),
            configuration: scene.robot.home,
        };
        // The skill handed over to has reached its effect, and it was observed: a task
        // planned again does not offer it that target once more.
        let mut options = options;
        if let Some(done) = previous
            .steps
            .get(skill)
            .filter(|s| matches!(s.motion, Motion::Skill(_)))
            && let Some(target) = &done.object
        {
            options
                .effects_reached
                .push((done.action.clone(), target.clone()));
        }
        let refined = refine(
            &scene,
            &self.panda,
            following,
            &observation,
            &options,
            MAX_TASK_TRIES,
        )?;
        for f in &refined.failures {
            tracing::info!("request {}: refinement: {f}", job.request.sequence);
        }
        tracing::info!(
            "request {}: refined by {:?}, {} steps",
            job.request.sequence,
            refined.how,
            refined.steps.len()
        );
        let mut plan = Plan {
            steps: refined.steps,
            ..previous.clone()
        };
        if matches!(refined.how, Refinement::Task { .. }) {
            self.end_observed(&scene, &mut plan, &options);
        }
        // The time is this request's, not the task plan's it came from.
        plan.stats = PlannerStats {
            total_seconds: started.elapsed().as_secs_f64(),
            ..PlannerStats::default()
        };
        Ok(plan)
    }
}

/// The index of the first skill step of `previous` (0 if none) and the steps after its
/// observes: what a refinement grounds again, or HB runs as planned.
fn after_the_skill(previous: &Plan) -> (usize, &[PlanStep]) {
    let skill = previous
        .steps
        .iter()
        .position(|s| matches!(s.motion, Motion::Skill(_)))
        .unwrap_or(0);
    let observe = previous.steps[skill..]
        .iter()
        .position(|s| matches!(s.motion, Motion::Observe))
        .map_or(previous.steps.len(), |i| skill + i);
    (skill, after_observes(previous, observe))
}

/// How many times SRL makes each of its skill trials in one run before it gives up.
const SRL_ROUNDS: usize = 2;

/// SRL's skill trials in `scene`: every skill on every object it could take (a target of the
/// sizes it was trained on, with a tool of the scene where it needs one), in the order the
/// skills were loaded. Without σ, a policy steered by a goal is given its goal space's centre.
fn srl_trials(scene: &SceneInstance, skills: &[Arc<PlanningSkill>]) -> Vec<SkillCall> {
    let mut trials = Vec::new();
    for skill in skills {
        let spec = &skill.spec;
        let goal: Vec<f64> = match spec.steered {
            true => {
                let space = &skill.manifest.spaces.goal;
                space
                    .low()
                    .iter()
                    .zip(space.high())
                    .map(|(lo, hi)| 0.5 * (lo + hi))
                    .collect()
            }
            false => Vec::new(),
        };
        let targets: Vec<String> = skill_target_facts(scene, std::slice::from_ref(skill), &[])
            .iter()
            .filter_map(|f| f.args.first().and_then(|v| v.as_name()).map(str::to_owned))
            .collect();
        for target in targets {
            let with: Vec<Vec<String>> = match spec.objects {
                1 => vec![vec![target.clone()]],
                2 => scene
                    .objects
                    .iter()
                    .filter(|o| o.role == ObjectRole::Tool && o.name != target)
                    .map(|tool| {
                        let mut objects = vec![tool.name.clone(); 2];
                        objects[spec.target_index] = target.clone();
                        objects
                    })
                    .collect(),
                _ => Vec::new(),
            };
            trials.extend(with.into_iter().map(|objects| SkillCall {
                skill: skill.name().to_owned(),
                objects,
                initial_state: Vec::new(),
                sub_goal: goal.clone(),
                expected_effect: Vec::new(),
                optimism: 0.0,
            }));
        }
    }
    trials
}

/// Task plans tried from the observed scene when the refined motions fail.
const MAX_TASK_TRIES: usize = 2;

/// True when `plan` hands over to a skill (the executive runs only what comes before it).
fn hands_over(plan: &Plan) -> bool {
    plan.steps
        .iter()
        .any(|s| matches!(s.motion, Motion::Skill(_)))
}

/// What a request is answered with.
#[derive(Debug)]
pub enum Reply {
    Plan(Plan),
    Step(SkillStep),
    /// Camera motion to look for what the task needs (outcome `Survey`).
    Survey(Plan),
}

/// A request's scene, or the survey that looks for what it lacks.
enum Seen {
    Scene(Box<SceneInstance>),
    Survey(Plan),
    /// A [`RequestKind::Look`]'s objects are all seen.
    Goal,
}

/// Most views (the one a request came with included) taken to find the task's objects, per
/// table they may be on.
pub const MAX_SURVEY_VIEWS: usize = 4;

/// The views taken so far to find the task's objects, while one is still missing.
#[derive(Debug, Clone)]
pub struct Survey {
    /// What they saw together.
    pub seen: Box<SceneEstimate>,
    /// Where the camera was for each.
    pub cameras: Vec<nalgebra::Isometry3<f64>>,
}

/// What the planner remembers between the requests of one run.
#[derive(Debug, Clone, Default)]
pub struct Session {
    /// The last task plan that handed over to a skill: a refinement grounds what followed
    /// that skill again.
    pub pending: Option<Plan>,
    /// HB and SB: the scene `pending` was planned in (or, after a skill, the scene it
    /// assumes then), from which its motions after a skill are grounded again.
    pub pending_scene: Option<SceneInstance>,
    /// The survey under way (none once the task is planned).
    pub survey: Option<Survey>,
    /// The views the last request was answered from, while that answer moved nothing.
    pub settled: Option<Survey>,
    /// Where the run last knew each object to be: seen in a whole scene, or put down by a
    /// plan since (the places before each hand-over to a skill, which the executive carries
    /// out before the next request). An estimate is matched near these places, and a survey
    /// looks for a missing object on the table it was last known on first.
    pub known: Vec<(String, nalgebra::Isometry3<f64>)>,
    /// SRL: the skill trials made so far in this run, and its planning time so far, s.
    pub srl_tried: Vec<SkillCall>,
    pub srl_planning_s: f64,
}

impl Session {
    /// The first of `trials` made fewer than [`SRL_ROUNDS`] times, which is then counted
    /// made; the same (skill, objects) in another scene is the same trial.
    fn next_trial(&mut self, trials: &[SkillCall]) -> Option<SkillCall> {
        let made = |t: &SkillCall| {
            self.srl_tried
                .iter()
                .filter(|d| d.skill == t.skill && d.objects == t.objects)
                .count()
        };
        let least = trials.iter().map(made).min()?;
        if least >= SRL_ROUNDS {
            return None;
        }
        let next = trials.iter().find(|t| made(t) == least)?.clone();
        self.srl_tried.push(next.clone());
        Some(next)
    }

    /// Notes where `object` is now known to be.
    fn note(&mut self, object: &str, pose: nalgebra::Isometry3<f64>) {
        self.known.retain(|(o, _)| o != object);
        self.known.push((object.to_owned(), pose));
    }

    /// Notes where every object of a scene seen whole is.
    fn note_seen(&mut self, scene: &SceneInstance) {
        for o in &scene.objects {
            self.note(&o.name, o.pose);
        }
    }

    /// Notes the places of `plan` that run before its first skill.
    fn note_places(&mut self, plan: &Plan) {
        for step in plan
            .steps
            .iter()
            .take_while(|s| !matches!(s.motion, Motion::Skill(_)))
        {
            if step.action == "place"
                && let (Some(object), Some(pose)) = (&step.object, step.object_isometry())
            {
                self.note(object, pose);
            }
        }
    }

    /// Where the run last knew `object` to be, if it has seen it or put it down.
    fn last_known(&self, object: &str) -> Option<&nalgebra::Isometry3<f64>> {
        self.known
            .iter()
            .find(|(o, _)| o == object)
            .map(|(_, pose)| pose)
    }
}

/// The answer to one job.
struct Answer {
    request: PlanRequest,
    /// Of the estimate it was answered from (0: none).
    estimate_capture_ns: u64,
    result: Result<Reply, RequestError>,
    seconds: f64,
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

fn spawn_worker(
    planner: Planner,
    jobs: Receiver<Job>,
    answers: Sender<Answer>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name("planning".into())
        .spawn(move || {
            let mut session = Session::default();
            for job in jobs {
                let start = Instant::now();
                // A bug in a sampler must cost one request, not the process.
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    planner.answer(&job, &mut session)
                }))
                .unwrap_or_else(|p| Err(RequestError::Panicked(panic_text(&*p))));
                let answer = Answer {
                    estimate_capture_ns: job.estimate.as_ref().map_or(0, |e| e.capture_time_ns),
                    request: job.request,
                    result,
                    seconds: start.elapsed().as_secs_f64(),
                };
                if answers.send(answer).is_err() {
                    break;
                }
            }
        })
}

/// What a run of the planner did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ServeSummary {
    pub requests: u64,
    pub solved: u64,
}

/// How long the serving loop waits for a plan or a request before it looks at the stop flag
/// (and the newest scene estimate) again.
const POLL: Duration = Duration::from_millis(50);

/// Serves plan requests until `stop` is set (by SIGINT/SIGTERM).
pub fn serve(planner: Planner, stop: &AtomicBool) -> Result<ServeSummary, PlannerError> {
    let config = planner.config().clone();
    let scenario_name = planner.scenario().name.clone();
    let ipc = Ipc::builder("orl-planner")
        .namespace(&config.namespace)
        .open()?;
    let requests = ipc.subscriber(&PLAN_REQUEST)?;
    let estimates = ipc.subscriber(&SCENE_ESTIMATE)?;
    let plans = ipc.publisher(&PLAN)?;
    let (job_tx, job_rx) = channel();
    let (answer_tx, answer_rx) = channel();
    let worker = spawn_worker(planner, job_rx, answer_tx).map_err(|_| PlannerError::Worker)?;
    tracing::info!(
        "ready: planning scenario {scenario_name:?} ({}) from {:?} in namespace {:?}",
        config.scenario.display(),
        config.scene_source,
        config.namespace
    );
    let mut latest_estimate: Option<Box<SceneEstimate>> = None;
    let mut summary = ServeSummary::default();
    let mut busy = false;
    let mut sequence = 0u64;
    // A perception request waiting for an estimate young enough, and since when.
    let mut waiting: Option<(PlanRequest, Instant)> = None;
    let estimate_wait = Duration::from_secs_f64(config.estimate_wait_s);
    // The newest estimate published, kept in place.
    let take_latest = |slot: &mut Option<Box<SceneEstimate>>| -> Result<(), PlannerError> {
        if let Some(sample) = estimates.latest()? {
            let slot = slot.get_or_insert_with(orl_messages::boxed_default::<SceneEstimate>);
            (**slot).clone_from(sample.payload());
        }
        Ok(())
    };
    while !stop.load(Ordering::Relaxed) {
        take_latest(&mut latest_estimate)?;
        if busy {
            match answer_rx.recv_timeout(POLL) {
                Ok(answer) => {
                    busy = false;
                    sequence += 1;
                    if publish(&plans, answer, sequence)? == PlanOutcome::Solved {
                        summary.solved += 1;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Err(PlannerError::Worker),
            }
            continue;
        }
        let request = match waiting.take() {
            Some((request, since)) => {
                let now = orl_messages::clock::monotonic_ns();
                let young = latest_estimate.as_deref().is_some_and(|e| {
                    check_estimate_age(e, now, config.max_estimate_age_s).is_ok()
                        && e.capture_time_ns >= request.observed_after_ns
                });
                if !young && since.elapsed() < estimate_wait {
                    waiting = Some((request, since));
                    std::thread::sleep(Duration::from_millis(10));
                    continue;
                }
                request
            }
            None => {
                // Woken by the request's notification; a signal (SIGTERM) wakes the wait
                // too, and the loop then sees the stop flag.
                let Some(sample) = requests.wait_for_sample(POLL)? else {
                    continue;
                };
                let request = sample.payload().clone();
                drop(sample);
                summary.requests += 1;
                tracing::info!(
                    "request {} for {:?}, seed {}, limit {:.1} s, {} goal facts",
                    request.sequence,
                    request.scenario.as_str(),
                    request.seed,
                    request.time_limit_s,
                    request.goals().len()
                );
                if config.scene_source == SceneSource::Perception && !config.lockstep {
                    waiting = Some((request, Instant::now()));
                    continue;
                }
                request
            }
        };
        // In lockstep the estimate to plan from was published before the request: take it
        // now, not the one seen before the wait for the request began.
        if config.lockstep {
            take_latest(&mut latest_estimate)?;
        }
        let estimate = match config.scene_source {
            SceneSource::Perception => latest_estimate.clone(),
            SceneSource::Scenario => None,
        };
        let received_ns = match (config.lockstep, &estimate) {
            // The recorded run's clock is not today's: the estimate is as old as it was then,
            // which was young enough for the answer recorded.
            (true, Some(e)) => e.capture_time_ns,
            _ => orl_messages::clock::monotonic_ns(),
        };
        let job = Job {
            request,
            estimate,
            received_ns,
        };
        job_tx.send(job).map_err(|_| PlannerError::Worker)?;
        busy = true;
    }
    // A plan under way is abandoned: the process is stopping and nobody waits for it.
    drop(job_tx);
    if !busy {
        let _ = worker.join();
    }
    Ok(summary)
}

/// Writes the answer into a loaned sample in place and sends it; returns its outcome.
fn publish(
    plans: &orl_messages::TopicPublisher<orl_messages::Plan>,
    answer: Answer,
    sequence: u64,
) -> Result<PlanOutcome, PlannerError> {
    let mut sample = plans.loan()?;
    let msg = sample.payload_mut();
    let request = &answer.request;
    let written = answer.result.and_then(|reply| match reply {
        Reply::Plan(plan) => write_plan(&plan, msg)
            .map(|()| {
                let st = &plan.stats;
                msg.search_s = st.search_seconds;
                msg.streams_s = st.sample_seconds;
                msg.skill_streams_s = st
                    .streams
                    .iter()
                    .filter(|(name, _)| name.ends_with("-sub-goal"))
                    .map(|(_, s)| s.seconds)
                    .sum();
                msg.predicted_success = plan
                    .steps
                    .iter()
                    .filter_map(|s| match &s.motion {
                        orl_domain::plan::Motion::Skill(call) => Some(call.optimism),
                        _ => None,
                    })
                    .product();
                st.total_seconds
            })
            .map_err(RequestError::from),
        Reply::Survey(plan) => write_plan(&plan, msg)
            .map(|()| {
                msg.outcome = PlanOutcome::Survey;
                answer.seconds
            })
            .map_err(RequestError::from),
        Reply::Step(step) => write_step(&step, &request.skill, msg)
            .map(|()| answer.seconds)
            .map_err(RequestError::from),
    });
    match &written {
        Ok(seconds) => {
            msg.planning_time_s = *seconds;
            tracing::info!(
                "request {}: {:?}, {} actions, {} waypoints{}, {:.2} s",
                request.sequence,
                msg.outcome,
                msg.actions().len(),
                msg.waypoints().len(),
                if msg.skill.is_some() {
                    format!(", then the skill {}", msg.skill.skill.as_str())
                } else {
                    String::new()
                },
                answer.seconds
            );
        }
        Err(e) => {
            msg.clear();
            msg.outcome = e.outcome();
            msg.set_reason(&e.to_string());
            msg.planning_time_s = answer.seconds;
            tracing::warn!(
                "request {}: answered {:?}: {e}",
                request.sequence,
                msg.outcome
            );
        }
    }
    msg.request_sequence = request.sequence;
    msg.estimate_capture_ns = answer.estimate_capture_ns;
    msg.sequence = sequence;
    msg.time_ns = orl_messages::clock::monotonic_ns();
    let outcome = msg.outcome;
    plans.send(sample)?;
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srl_tries_every_skill_on_every_object_it_could_take_twice_then_gives_up() {
        if !orl_test_support::onnxruntime() {
            return;
        }
        let root = orl_test_support::workspace_root();
        let skills = open_skills(&[
            root.join("models/edge-push"),
            root.join("models/retrieve-sweep"),
        ])
        .unwrap();
        let scene = Scenario::load(orl_test_support::scenario("serving"))
            .unwrap()
            .instantiate(1)
            .unwrap();
        let trials = srl_trials(&scene, &skills);
        let named: Vec<(&str, Vec<&str>)> = trials
            .iter()
            .map(|t| {
                let objects = t.objects.iter().map(String::as_str).collect();
                (t.skill.as_str(), objects)
            })
            .collect();
        // The plate for EdgePush (the cup is too small for it); the cup with the bar, the
        // scene's one tool, for Retrieve (the plate is too large for it).
        assert_eq!(
            named,
            [
                ("edgepush", vec!["plate"]),
                ("retrieve", vec!["bar", "cup"])
            ]
        );
        // No σ: the steered policy gets its goal space's centre, the other none.
        assert!(trials[0].sub_goal.is_empty());
        assert_eq!(trials[1].sub_goal, [0.6, 0.0]);
        let mut session = Session::default();
        let order: Vec<String> = std::iter::from_fn(|| session.next_trial(&trials))
            .map(|t| t.skill)
            .collect();
        assert_eq!(order, ["edgepush", "retrieve", "edgepush", "retrieve"]);
    }

    fn planner(source: SceneSource) -> Planner {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/pick-place.toml"
        );
        let mut config = PlannerConfig::new(path);
        config.scene_source = source;
        Planner::new(config).unwrap()
    }

    fn job(scenario: &str) -> Job {
        Job {
            request: PlanRequest::new(scenario, 4, 30.0).unwrap(),
            estimate: None,
            received_ns: 0,
        }
    }

    #[test]
    fn requests_for_another_scenario_or_without_an_estimate_are_refused() {
        let p = planner(SceneSource::Scenario);
        let err = p.plan(&job("serving")).unwrap_err();
        assert!(matches!(err, RequestError::WrongScenario { .. }), "{err}");
        assert_eq!(err.outcome(), PlanOutcome::Infeasible);
        assert!(err.to_string().contains("\"pick-place\""), "{err}");
        let p = planner(SceneSource::Perception);
        let err = p.scene(&job("pick-place")).unwrap_err();
        assert!(matches!(err, RequestError::NoEstimate), "{err}");
    }

    #[test]
    fn request_goals_replace_the_scenario_goal_and_unknown_names_are_refused() {
        let p = planner(SceneSource::Scenario);
        let mut j = job("pick-place");
        j.request.push_goal("(on cup low_table)").unwrap();
        let scene = p.scene(&j).unwrap();
        assert_eq!(scene.goal.len(), 1);
        assert_eq!(scene.goal[0].to_string(), "(on cup low_table)");
        j.request.push_goal("(on mug high_table)").unwrap();
        let err = p.scene(&j).unwrap_err();
        assert!(err.to_string().contains("`mug`"), "{err}");
    }

    #[test]
    fn the_time_limit_is_the_request_s_capped_by_the_setting() {
        let p = planner(SceneSource::Scenario);
        let mut j = job("pick-place");
        assert_eq!(p.time_limit(&j.request), Duration::from_secs(30));
        j.request.time_limit_s = 1e6;
        assert_eq!(p.time_limit(&j.request), Duration::from_secs(150));
        j.request.time_limit_s = f64::NAN;
        assert_eq!(p.time_limit(&j.request), Duration::from_secs(150));
        let mut config = p.config().clone();
        config.time_limit_s = -1.0;
        let err = Planner::new(config).unwrap_err();
        assert!(err.is_configuration());
        assert!(err.to_string().contains("--time-limit -1"), "{err}");
    }

    /// What a perfect perception reports of `names` in `scene`.
    fn seen(scene: &SceneInstance, names: &[&str]) -> Box<SceneEstimate> {
        let mut e = orl_messages::boxed_default::<SceneEstimate>();
        for o in scene
            .objects
            .iter()
            .filter(|o| names.contains(&o.name.as_str()))
        {
            let orl_scenario::Shape::Cuboid { half_extents } = o.shape else {
                panic!("retrieve's objects are boxes")
            };
            let mut m = orl_messages::ObjectEstimate::default();
            m.shape = orl_messages::ShapeClass::Box;
            let q = o.pose.rotation.quaternion();
            m.pose = orl_messages::Pose {
                position: o.pose.translation.vector.into(),
                orientation_xyzw: [q.i, q.j, q.k, q.w],
            };
            m.half_extents = half_extents.into();
            m.confidence = 1.0;
            e.push_object(m).unwrap();
        }
        e
    }

    #[test]
    fn a_request_whose_estimate_lacks_an_object_is_answered_with_a_survey() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/retrieve.toml");
        let mut config = PlannerConfig::new(path);
        config.scene_source = SceneSource::Perception;
        let p = Planner::new(config).unwrap();
        let scene = p.scenario().instantiate(1).unwrap();
        let mut session = Session::default();
        let mut j = Job {
            request: PlanRequest::new("retrieve", 1, 30.0).unwrap(),
            estimate: Some(seen(&scene, &["bar"])),
            received_ns: 0,
        };
        let Reply::Survey(survey) = p.answer(&j, &mut session).unwrap() else {
            panic!("the cup is not seen: a survey")
        };
        assert_eq!(survey.steps.len(), 1);
        assert_eq!(survey.steps[0].action, "survey");
        let end = *survey.steps[0]
            .motion
            .paths()
            .last()
            .unwrap()
            .last()
            .unwrap();
        assert_eq!(session.survey.as_ref().unwrap().cameras.len(), 1);
        // From the survey's viewpoint only the cup is seen: with the first view's bar the
        // scene is whole, and the survey is over.
        j.request.set_start(Some(end));
        j.estimate = Some(seen(&scene, &["cup"]));
        let reply = p.answer(&j, &mut session);
        assert!(session.survey.is_none());
        match reply {
            Ok(Reply::Plan(_)) => {}
            Err(RequestError::Planning(_)) => {} // no Retrieve loaded: the far cup is unplannable
            other => panic!("planned from both views, got {other:?}"),
        }
        // A scene no view finds the cup in: after MAX_SURVEY_VIEWS the request fails, naming it.
        let mut session = Session::default();
        j.estimate = Some(seen(&scene, &["bar"]));
        let mut last = None;
        for _ in 0..=MAX_SURVEY_VIEWS {
            match p.answer(&j, &mut session) {
                Ok(Reply::Survey(plan)) => {
                    let q = *plan.steps[0].motion.paths().last().unwrap().last().unwrap();
                    j.request.set_start(Some(q));
                }
                Ok(other) => panic!("no cup seen, got {other:?}"),
                Err(e) => {
                    last = Some(e);
                    break;
                }
            }
        }
        let err = last.expect("the survey ends");
        assert!(matches!(err, RequestError::NotFound { .. }), "{err}");
        assert!(err.to_string().contains("`cup`"), "{err}");
    }

    /// An object this run's plan put on the high table and that no view shows is looked
    /// for there, not on the low table the scenario starts it on.
    #[test]
    fn a_refinement_asked_right_after_a_skill_s_last_step_keeps_its_views() {
        // Multi-retrieve seed 3 through the stack: the skill's last step (which moves
        // nothing) was answered from two views; its refinement, asked at once from a view
        // that cut the bar off, began a survey of its own and never found the swept cup.
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        let mut config = PlannerConfig::new(format!("{root}/scenarios/retrieve.toml"));
        config.scene_source = SceneSource::Perception;
        config.skills = vec![PathBuf::from(format!("{root}/models/retrieve-sweep"))];
        let p = Planner::new(config).unwrap();
        let mut scene = p.scenario().instantiate(1).unwrap();
        let top = scene.table("low_table").unwrap().top_z();
        // The cup swept within reach: the skill's effect is reached.
        let cup = scene.objects.iter_mut().find(|o| o.name == "cup").unwrap();
        cup.pose = nalgebra::Isometry3::translation(0.5, 0.2, top + 0.03);
        let mut session = Session::default();
        let mut j = Job {
            request: PlanRequest::new("retrieve", 1, 30.0).unwrap(),
            estimate: Some(seen(&scene, &["bar", "cup"])),
            received_ns: 0,
        };
        j.request.kind = RequestKind::SkillStep;
        j.request.skill = orl_messages::SkillCall::new("retrieve", &["bar", "cup"], &[]).unwrap();
        j.request.skill.step = 1;
        let reply = p.answer(&j, &mut session);
        assert!(
            matches!(reply, Ok(Reply::Step(SkillStep::Done))),
            "{reply:?}"
        );
        assert!(session.settled.is_some());
        // Its refinement at once, from a view without the bar: planned from both views.
        j.request.kind = RequestKind::Refine;
        j.estimate = Some(seen(&scene, &["cup"]));
        let reply = p.answer(&j, &mut session);
        assert!(matches!(reply, Ok(Reply::Plan(_))), "{reply:?}");
        // That plan moves the cup: the next request's view is taken alone.
        assert!(session.settled.is_none());
        j.request.kind = RequestKind::Task;
        let reply = p.answer(&j, &mut session);
        assert!(matches!(reply, Ok(Reply::Survey(_))), "{reply:?}");
    }

    #[test]
    fn a_survey_looks_for_an_object_where_the_run_put_it() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/retrieve.toml");
        let mut config = PlannerConfig::new(path);
        config.scene_source = SceneSource::Perception;
        let p = Planner::new(config).unwrap();
        let scene = p.scenario().instantiate(1).unwrap();
        let survey_tables = |session: &mut Session| {
            let mut j = Job {
                request: PlanRequest::new("retrieve", 1, 30.0).unwrap(),
                estimate: Some(seen(&scene, &["bar"])),
                received_ns: 0,
            };
            // The table each survey view aims at, in order.
            let mut aims = Vec::new();
            for _ in 0..=2 * MAX_SURVEY_VIEWS {
                match p.answer(&j, session) {
                    Ok(Reply::Survey(plan)) => {
                        let q = *plan.steps[0].motion.paths().last().unwrap().last().unwrap();
                        let camera = orl_domain::survey::camera_pose(&scene, &p.panda, &q);
                        aims.extend(
                            orl_domain::survey::table_in_sight(&scene, &camera)
                                .map(|t| t.name.clone()),
                        );
                        j.request.set_start(Some(q));
                    }
                    Ok(other) => panic!("no cup seen, got {other:?}"),
                    Err(RequestError::NotFound { tables, .. }) => return (tables, aims),
                    Err(e) => panic!("{e}"),
                }
            }
            panic!("the survey does not end")
        };
        assert_eq!(survey_tables(&mut Session::default()).0, "low_table");
        let on_back_table = nalgebra::Isometry3::translation(-0.4, 0.0, 0.18);
        let back = scene
            .table_under(
                &on_back_table.translation.vector,
                &scene.object("cup").unwrap().shape,
            )
            .unwrap()
            .0
            .name
            .clone();
        assert_ne!(back, "low_table");
        let mut session = Session {
            known: vec![("cup".into(), on_back_table)],
            ..Session::default()
        };
        // There first; then, no view showing more of it, on the table it started on too.
        let (tables, aims) = survey_tables(&mut session);
        assert_eq!(tables, format!("{back}, low_table"));
        assert_eq!(
            aims.first().map(String::as_str),
            Some(back.as_str()),
            "{aims:?}"
        );
        assert!(aims.iter().any(|t| t == "low_table"), "{aims:?}");
    }

    /// Multi-retrieve seed 6 through the stack: both cups stood in the goal region, 0.2 m
    /// apart on the back table, and the view after the plan showed one; the goal check
    /// took the other for unseen. A look finds it where the run put it, and once every goal
    /// object is seen in the views since, it is answered Done; the bar, in no view, is no
    /// concern of the goal's.
    #[test]
    fn a_look_after_the_plan_surveys_for_the_goal_objects_the_view_missed() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        let mut config = PlannerConfig::new(format!("{root}/scenarios/multi-retrieve.toml"));
        config.scene_source = SceneSource::Perception;
        let p = Planner::new(config).unwrap();
        let mut scene = p.scenario().instantiate(6).unwrap();
        let region = scene.region("goal_region").unwrap().center;
        for (name, dy) in [("cup1", -0.1), ("cup2", 0.1)] {
            let cup = scene.objects.iter_mut().find(|o| o.name == name).unwrap();
            cup.pose = nalgebra::Isometry3::translation(region.x, region.y + dy, region.z + 0.03);
        }
        let mut session = Session {
            known: ["cup1", "cup2"]
                .map(|n| (n.to_owned(), scene.object(n).unwrap().pose))
                .to_vec(),
            ..Session::default()
        };
        let look = |goal: &[&str], estimate| {
            let mut request = PlanRequest::new("multi-retrieve", 6, 30.0).unwrap();
            request.kind = RequestKind::Look;
            for g in goal {
                request.push_goal(g).unwrap();
            }
            Job {
                request,
                estimate: Some(estimate),
                received_ns: 0,
            }
        };
        // Both cups in view: nothing to look for.
        let j = look(&["(on cup2 goal_region)"], seen(&scene, &["cup1", "cup2"]));
        let reply = p.answer(&j, &mut Session::default());
        assert!(
            matches!(reply, Ok(Reply::Step(SkillStep::Done))),
            "{reply:?}"
        );
        // Only cup1 in view: a survey view toward where cup2 was put.
        let mut j = look(&["(on cup2 goal_region)"], seen(&scene, &["cup1"]));
        let Ok(Reply::Survey(survey)) = p.answer(&j, &mut session) else {
            panic!("cup2 is not seen: a survey")
        };
        assert_eq!(survey.steps.len(), 1);
        assert_eq!(survey.steps[0].action, "survey");
        let end = *survey.steps[0]
            .motion
            .paths()
            .last()
            .unwrap()
            .last()
            .unwrap();
        let camera = orl_domain::survey::camera_pose(&scene, &p.panda, &end);
        assert_eq!(
            orl_domain::survey::table_in_sight(&scene, &camera).map(|t| t.name.as_str()),
            Some("back_table")
        );
        // From there only cup2 is seen: with the first view, every goal object is.
        j.request.set_start(Some(end));
        j.estimate = Some(seen(&scene, &["cup2"]));
        let reply = p.answer(&j, &mut session);
        assert!(
            matches!(reply, Ok(Reply::Step(SkillStep::Done))),
            "{reply:?}"
        );
    }

    #[test]
    fn an_exhausted_time_limit_is_answered_timed_out() {
        let p = planner(SceneSource::Scenario);
        let mut j = job("pick-place");
        j.request.time_limit_s = 1e-6;
        let err = p.plan(&j).unwrap_err();
        assert_eq!(err.outcome(), PlanOutcome::TimedOut, "{err}");
    }
}
