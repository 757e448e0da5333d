//! `orl run`: starts the process graph of a backend, asks the planner for the scenario's goal,
//! watches the executive carry the plan out, and decides from perception's latest scene
//! estimate whether the goal was reached.
//!
//! While the run lasts this process beats LAUNCHER_HEARTBEAT at 20 Hz from the same loop that
//! supervises the children, so the executive stops the arm when the launcher hangs or dies.

mod arm_watch;
pub mod fault;
mod goal_check;
pub mod outcome;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use orl_domain::method::Method;
use orl_launcher::{Graph, Supervisor, SupervisorEvent};
use orl_messages::services::{
    EXEC_EVENT, LAUNCHER_HEARTBEAT, PLAN, PLAN_REQUEST, ROBOT_STATE, SCENE_ESTIMATE,
};
use orl_messages::{
    ExecEventKind, Ipc, PlanOutcome, PlanRequest, RequestKind, SceneEstimate, SkillCall,
};
use orl_scenario::{Scenario, SceneInstance};

use goal_check::{GoalTolerance, check_goal};
use orl_drivers::sim_client::protocol::{
    SIM_REQUEST, SIM_STATUS, SimRequest, SimStatus, next_request_id,
};
use outcome::{FailureCause, GoalFact, RunFailure, RunReport};

/// Which devices the graph drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// orl-sim stands for the arm, the hand and the camera (started by the graph).
    Sim,
    /// The Franka Panda, the Franka Hand and the RealSense D435.
    Hardware,
    /// The Franka backend's arm against franka-sim (PyPI, the FCI served by a MuJoCo FR3;
    /// `orl hil` starts it), orl-sim following that arm with the hand, the objects and the
    /// camera (binaries built with `--features orl-executive/franka`).
    FrankaSim,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Sim => "sim",
            Backend::Hardware => "hardware",
            Backend::FrankaSim => "franka-sim",
        }
    }

    /// Whether orl-sim runs in the graph (the hand, the objects and the camera are
    /// simulated; simulation-only faults apply).
    pub fn simulates_world(self) -> bool {
        matches!(self, Backend::Sim | Backend::FrankaSim)
    }
}

#[derive(clap::Args)]
pub struct RunArgs {
    /// Scenario file.
    scenario: PathBuf,
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// --backend franka-sim: the network namespace franka-sim listens in (`orl hil` makes
    /// one per run); default: this one.
    #[arg(long)]
    pub(crate) robot_netns: Option<String>,
    /// Seed of the scene's randomisation and of every sampler of the run.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Process graph; default: processes/<backend>.toml of the working directory if there is
    /// one, else the copy built into this binary.
    #[arg(long)]
    graph: Option<PathBuf>,
    /// iceoryx2 service prefix of the run; default: orl-run-<pid>, unique per run.
    #[arg(long)]
    namespace: Option<String>,
    /// The planner's time budget, s (the paper's limit per problem: 150 s).
    #[arg(long, default_value_t = 150.0)]
    time_limit: f64,
    /// Longest whole run (start-up, planning, execution), s.
    #[arg(long, default_value_t = 900.0)]
    timeout: f64,
    /// How far an object's bottom may be from its goal surface, m.
    #[arg(long, default_value_t = GoalTolerance::default().height)]
    height_tolerance: f64,
    /// Write what the run did (outcome, its cause, timings, ticks lost, the goal checks) to
    /// this JSON file, whatever the outcome.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Skill bundle folder whose action joins the planner's domain (repeat for several), e.g.
    /// models/edge-push; the stack executes its steps closed loop from perception.
    #[arg(long = "skill")]
    skills: Vec<PathBuf>,
    /// Grasps that held nothing the run plans again from what perception sees next (the
    /// executive backs the arm out along the approach first); one more ends the run.
    #[arg(long, default_value_t = 2)]
    grasp_replans: u32,
    /// Record every topic of the run to this MCAP file: the raw payloads (for `orl replay`)
    /// and Foxglove's schemas (depth images, the scene estimate, joint states, plans).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Scenario overlay (`orl calibrate table --out`): the graph's orl-planner and
    /// orl-perception lay it over the scenario (`--overlay`), and so does the goal check.
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// How the planner grounds skills: orl (the paper's method), hb (the heuristic baseline:
    /// effects assumed, nothing observed or refined, no grasp re-plan), sb (sampled actions,
    /// their effects simulated in planning and assumed in execution, as HB's) or srl (TAMP
    /// without skills, which are tried in turn wherever it finds no plan).
    #[arg(long, default_value = "orl")]
    pub(crate) method: Method,
    /// Inject a fault (repeat for several kinds; what `orl hil` suites ask for):
    /// camera-drop:P (orl-camera drops each frame with probability P), camera-delay:MS
    /// (publishes each frame MS ms late), depth-noise:SIGMA_M,EVERY_S,FOR_S (bursts of depth
    /// noise), knock-grasp:N (orl-sim knocks the first N grasps), kill:PROCESS (SIGKILL once
    /// the arm first moves under a plan), displace:OBJECT,DX_M,DY_M (orl-sim moves the object
    /// once the arm first moves under a skill's step).
    #[arg(long = "fault")]
    pub(crate) faults: Vec<fault::Fault>,
}

/// Most payload bytes the recorder's writer may fall behind by before it drops messages
/// (counted, reported): about ten seconds of depth frames.
const RECORD_QUEUE_BYTES: usize = 256 << 20;

/// Period of the heartbeat (20 Hz; the executive's deadline is 200 ms).
const HEARTBEAT_PERIOD: Duration = Duration::from_millis(50);
/// How long a failure the executive reports waits for a process death that would explain it.
const ROOT_CAUSE_WAIT: Duration = Duration::from_millis(300);
/// How long after Finished a scene estimate of the final scene may take to arrive.
const FINAL_ESTIMATE_WAIT: Duration = Duration::from_secs(10);
/// Most looks for goal objects the final view did not show (each a survey view of the
/// planner's, the views merged for the check): two cups 0.2 m apart on multi-retrieve's back
/// table fit in no one reachable view whole.
const MAX_GOAL_LOOKS: u32 = 3;

const SIM_GRAPH: &str = include_str!("../../processes/sim.toml");
pub(crate) const HARDWARE_GRAPH: &str = include_str!("../../processes/hardware.toml");
const FRANKA_SIM_GRAPH: &str = include_str!("../../processes/franka-sim.toml");

/// The run's process graph and the text it was read from.
fn load_graph(args: &RunArgs) -> anyhow::Result<(Graph, String)> {
    graph_of(args.graph.as_deref(), args.backend)
}

/// The graph file given, else processes/<backend>.toml of the working directory if there is
/// one, else the copy built into this binary; with the text it was read from.
pub(crate) fn graph_of(graph: Option<&Path>, backend: Backend) -> anyhow::Result<(Graph, String)> {
    let read = |path: &Path| -> anyhow::Result<(Graph, String)> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read the process graph", path.display()))?;
        Ok((Graph::parse(&text, path)?, text))
    };
    if let Some(path) = graph {
        return read(path);
    }
    let local = Path::new("processes").join(format!("{}.toml", backend.name()));
    if local.is_file() {
        return read(&local);
    }
    let text = match backend {
        Backend::Sim => SIM_GRAPH,
        Backend::Hardware => HARDWARE_GRAPH,
        Backend::FrankaSim => FRANKA_SIM_GRAPH,
    };
    Ok((
        Graph::parse(
            text,
            format!("<built-in processes/{}.toml>", backend.name()),
        )?,
        text.to_owned(),
    ))
}

/// What a recording says about its run: the run's arguments, the graph's placeholder values,
/// and the scenario and graph files themselves (a replay starts a process as the run did).
fn run_info(
    args: &RunArgs,
    scenario_path: &Path,
    graph: &Graph,
    graph_text: &str,
    values: &BTreeMap<String, String>,
) -> anyhow::Result<orl_recording::RunInfo> {
    let scenario_text = std::fs::read(scenario_path)
        .with_context(|| format!("{}: cannot read the scenario", scenario_path.display()))?;
    let run = BTreeMap::from([
        ("scenario".to_owned(), scenario_path.display().to_string()),
        ("seed".to_owned(), args.seed.to_string()),
        ("backend".to_owned(), args.backend.name().to_owned()),
        ("graph".to_owned(), graph.path.display().to_string()),
        ("time_limit_s".to_owned(), args.time_limit.to_string()),
        (
            "orl_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
    ]);
    Ok(orl_recording::RunInfo {
        metadata: BTreeMap::from([
            ("orl.run".to_owned(), run),
            ("orl.graph_values".to_owned(), values.clone()),
        ]),
        attachments: vec![
            orl_recording::Attachment {
                name: "scenario.toml".into(),
                media_type: "application/toml".into(),
                data: scenario_text,
            },
            orl_recording::Attachment {
                name: "graph.toml".into(),
                media_type: "application/toml".into(),
                data: graph_text.as_bytes().to_vec(),
            },
        ],
    })
}

/// What the run does once the executive has finished what it runs now.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // one on the stack, copied a few times a run
enum Then {
    /// Observe the scene and check the goal.
    CheckGoal,
    /// Ask the planner for this skill call's next step (closed loop, from what is seen).
    SkillStep(SkillCall),
    /// Ask for the task again, from what is seen now.
    Replan,
    /// Ask the request a survey answered again, from what is seen now.
    Again(RequestKind, SkillCall),
}

/// Where the run stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    StartingGraph,
    /// A request is out (task, skill step or refinement); no answer yet.
    Planning,
    /// The plan is out; the executive has not started it yet.
    Planned,
    /// The executive reported Started.
    Executing,
    /// The executive finished at this CLOCK_MONOTONIC time; waiting for an estimate after it.
    Observing {
        finished_ns: u64,
        since: Instant,
    },
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the SIGINT/SIGTERM handler")?;
    }
    let report = execute(&args, &stop)?;
    if let Some(path) = &args.report {
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("{}: cannot write the run report", path.display()))?;
    }
    println!("{}", report.summary_line());
    match &report.failure {
        None => Ok(()),
        Some(f) => bail!("{}", f.message),
    }
}

/// Runs the scenario through the graph. Bad input (scenario, graph, arguments) is an error
/// before anything starts; once the graph runs, every outcome is a [`RunReport`].
pub fn execute(args: &RunArgs, stop: &AtomicBool) -> anyhow::Result<RunReport> {
    for (name, v) in [
        ("--time-limit", args.time_limit),
        ("--timeout", args.timeout),
        ("--height-tolerance", args.height_tolerance),
    ] {
        anyhow::ensure!(
            v.is_finite() && v > 0.0,
            "{name} {v} must be a positive number"
        );
    }
    let scenario = Scenario::load_with_overlay(&args.scenario, args.overlay.as_deref())?;
    let scene = scenario.instantiate(args.seed)?;
    let scenario_path = std::fs::canonicalize(&args.scenario)
        .with_context(|| format!("{}: cannot resolve the path", args.scenario.display()))?;
    let (mut graph, graph_text) = load_graph(args)?;
    if let Some(overlay) = &args.overlay {
        pass_overlay(&mut graph, overlay)?;
    }
    if args.method != Method::Orl {
        pass_method(&mut graph, args.method)?;
    }
    fault::apply(&args.faults, args.backend, &mut graph, &scene, args.seed)?;
    let mut triggers = fault::Triggers::new(&args.faults);
    let namespace = args
        .namespace
        .clone()
        .unwrap_or_else(|| format!("orl-run-{}", std::process::id()));
    let mut request = PlanRequest::new(&scene.scenario, args.seed, args.time_limit)?;
    for fact in &scene.goal {
        request.push_goal(&fact.to_string())?;
    }
    let values: BTreeMap<String, String> = [
        ("scenario", scenario_path.display().to_string()),
        ("seed", args.seed.to_string()),
        ("namespace", namespace.clone()),
        ("backend", args.backend.name().to_owned()),
        ("robot_netns", args.robot_netns.clone().unwrap_or_default()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .chain(std::iter::once((
        "skills".to_owned(),
        skill_list(&args.skills)?,
    )))
    .collect();

    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    // Our ports exist before any child starts: the heartbeat is there when the executive
    // looks for it, and no executive event is published before we subscribe.
    let ipc = Ipc::builder("orl-run").namespace(&namespace).open()?;
    let ports = Ports {
        heartbeat: ipc.publisher(&LAUNCHER_HEARTBEAT)?,
        request: ipc.publisher(&PLAN_REQUEST)?,
        events: ipc.subscriber(&EXEC_EVENT)?,
        plans: ipc.subscriber(&PLAN)?,
        robot: ipc.subscriber(&ROBOT_STATE)?,
        estimates: ipc.subscriber(&SCENE_ESTIMATE)?,
        sim_status: match args.backend.simulates_world() {
            true => Some(ipc.subscriber(&SIM_STATUS)?),
            false => None,
        },
        sim_requests: match triggers.displaces() {
            true => Some(ipc.publisher(&SIM_REQUEST)?),
            false => None,
        },
    };
    let arm_watch = arm_watch::ArmWatch::start(&namespace)?;
    // Subscribed before any child starts: nothing the run publishes is missed.
    let recorder = match &args.record {
        Some(path) => {
            let info = run_info(args, &scenario_path, &graph, &graph_text, &values)?;
            Some(orl_recording::Recorder::start(
                path,
                &namespace,
                &info,
                RECORD_QUEUE_BYTES,
            )?)
        }
        None => None,
    };
    let mut supervisor = Supervisor::new(&graph, &values)?;
    tracing::info!(
        "run of {} (seed {}) on the {} backend, graph {}, namespace {namespace:?}",
        scene.scenario,
        args.seed,
        args.backend.name(),
        graph.path.display()
    );
    let start = Instant::now();
    let mut report = RunReport::new(&scene.scenario, args.seed, args.backend.name());
    report.method = args.method;
    report.time_limit_s = Some(args.time_limit);
    let outcome = supervise(
        args,
        &scene,
        &request,
        &ports,
        &mut supervisor,
        stop,
        &mut report,
        &mut triggers,
    );
    // The last status orl-sim sent before it stopped (its counters are cumulative).
    if let Some(status) = &ports.sim_status {
        while let Ok(Some(s)) = status.receive() {
            report.take_sim_status(s.payload());
        }
    }
    let stopped = supervisor.stop();
    report.arm = Some(arm_watch.finish());
    report.faults = triggers.reports;
    for p in &stopped.processes {
        if p.killed {
            tracing::warn!("{} had to be killed on stop", p.process);
        }
    }
    if stopped.cleaned_nodes > 0 {
        tracing::info!(
            "removed the stale shared memory of {} dead node(s)",
            stopped.cleaned_nodes
        );
    }
    report.wall_s = start.elapsed().as_secs_f64();
    // After the stop: the executive's last events and the arm at rest are in the file.
    if let Some(recorder) = recorder {
        let summary = recorder.finish()?;
        tracing::info!("{}", summary.report());
        if summary.dropped() > 0 {
            tracing::warn!(
                "the recorder dropped {} message(s): its writer fell behind by more than {} MB",
                summary.dropped(),
                RECORD_QUEUE_BYTES >> 20
            );
        }
        report.recording = Some((&summary).into());
    }
    if let Err(failure) = outcome {
        report.failure = Some(failure);
    }
    if let Some(lost) = report.ticks_lost {
        tracing::info!(
            "orl-sim lost {lost} ticks to overruns (longest period {:.1} ms)",
            report.longest_period_us.unwrap_or(0) as f64 * 1e-3
        );
    }
    Ok(report)
}

struct Ports {
    heartbeat: orl_messages::TopicPublisher<orl_messages::Heartbeat>,
    request: orl_messages::TopicPublisher<PlanRequest>,
    events: orl_messages::TopicSubscriber<orl_messages::ExecEvent>,
    plans: orl_messages::TopicSubscriber<orl_messages::Plan>,
    /// The arm's measured state: where each plan after the first starts.
    robot: orl_messages::TopicSubscriber<orl_messages::RobotState>,
    estimates: orl_messages::TopicSubscriber<SceneEstimate>,
    /// The simulation backend's status: ticks lost so far.
    sim_status: Option<orl_messages::TopicSubscriber<SimStatus>>,
    /// orl-sim's requests, for a displacement fault.
    sim_requests: Option<orl_messages::TopicPublisher<SimRequest>>,
}

// The run's inputs, its ports and supervisor, and the three things it fills in.
#[allow(clippy::too_many_arguments)]
fn supervise(
    args: &RunArgs,
    scene: &SceneInstance,
    request: &PlanRequest,
    ports: &Ports,
    supervisor: &mut Supervisor,
    stop: &AtomicBool,
    report: &mut RunReport,
    triggers: &mut fault::Triggers,
) -> Result<(), RunFailure> {
    let start = Instant::now();
    let timeout = Duration::from_secs_f64(args.timeout);
    let mut phase = Phase::StartingGraph;
    let mut beat = 0u64;
    let mut next_beat = Instant::now();
    let mut last_beat: Option<Instant> = None;
    let mut executive_failure: Option<(RunFailure, Instant)> = None;
    let mut latest: Option<Box<SceneEstimate>> = None;
    // The views since the plan ended, merged (only the camera moves between them), while the
    // goal check looks for what they do not show.
    let mut goal_views: Option<Box<SceneEstimate>> = None;
    // The request answered next.
    let mut current = request.clone();
    let mut after = Then::CheckGoal;
    // Whether the skill now running was handed over to by a refinement, and how many such
    // skills in a row were found done before any step: the planner may choose a skill for an
    // object that the skill finds within reach already (refined once more, the pick runs),
    // but a second in a row means the refinement goes round (the steps after the skill
    // cannot be refined, and the task planned again hands over to a skill done at once).
    let mut refined_into_skill = false;
    // A method that observes nothing after a skill plans nothing again after a missed grasp.
    let grasp_replans = match args.method.observes_effects() {
        true => args.grasp_replans,
        false => 0,
    };
    let mut done_at_once = 0u32;
    // CLOCK_MONOTONIC time the arm last came to rest (0: it has not moved yet).
    let mut rest_ns = 0u64;
    let mut measured: Option<[f64; orl_messages::JOINTS]> = None;
    let pid = std::process::id();
    // Transport errors of our own ports end the run as a process failure of orl-run.
    let ipc = |e: orl_messages::IpcError| {
        RunFailure::new(
            FailureCause::ProcessDied,
            format!("orl-run's own ports: {e}"),
        )
    };
    loop {
        if stop.load(Ordering::Relaxed) {
            return Err(RunFailure::new(
                FailureCause::Interrupted,
                format!("interrupted (SIGINT/SIGTERM) while {}", describe(phase)),
            ));
        }
        if start.elapsed() > timeout {
            return Err(RunFailure::new(
                FailureCause::Timeout,
                format!(
                    "the run timed out after {:.0} s while {}",
                    timeout.as_secs_f64(),
                    describe(phase)
                ),
            ));
        }
        let now = Instant::now();
        if now >= next_beat {
            if let Some(last) = last_beat
                && now - last > 2 * HEARTBEAT_PERIOD
            {
                tracing::warn!(
                    "heartbeat late: {:.0} ms since the last one",
                    (now - last).as_secs_f64() * 1e3
                );
            }
            last_beat = Some(now);
            beat += 1;
            ports
                .heartbeat
                .publish_with(|h| {
                    h.time_ns = orl_messages::clock::monotonic_ns();
                    h.sequence = beat;
                    h.pid = pid;
                    let _ = h.process.set("orl-run");
                })
                .map_err(ipc)?;
            // After a stall, beat on from now rather than in a burst.
            next_beat = (next_beat + HEARTBEAT_PERIOD).max(now);
        }
        for event in supervisor.poll(next_beat.saturating_duration_since(Instant::now())) {
            if let SupervisorEvent::Failed(failure) = event {
                let mut message = failure.to_string();
                if let Some((report, _)) = &executive_failure {
                    message = format!("{message}\n(the executive: {})", report.message);
                }
                return Err(RunFailure::new(FailureCause::ProcessDied, message)
                    .in_process(failure.process()));
            }
        }
        // A process death is the root cause of what the executive reports about it: give
        // the supervisor a moment to see it before blaming the executive.
        if let Some((failure, since)) = &executive_failure
            && since.elapsed() > ROOT_CAUSE_WAIT
        {
            return Err(failure.clone());
        }
        // Every status since the last turn, not only the newest: the answer to a displacement
        // may be overtaken by a gripper request's within one turn (each status names only the
        // last request handled), and a reflex recovered from within it would go unseen.
        if let Some(status) = &ports.sim_status {
            while let Some(s) = status.receive().map_err(ipc)? {
                report.take_sim_status(s.payload());
                triggers.take_status(
                    s.last_request,
                    s.last_request_accepted,
                    s.last_request_error.as_str(),
                );
            }
        }

        let mut moving = false;
        if let Some(state) = ports.robot.latest().map_err(ipc)? {
            measured = Some(state.payload().q);
            moving = state.payload().dq.iter().any(|v| v.abs() > fault::MOVING);
        }
        if phase == Phase::Executing {
            fire_faults(
                triggers,
                supervisor,
                ports,
                moving,
                current.kind == RequestKind::SkillStep,
                start,
            )
            .map_err(ipc)?;
        }
        if phase == Phase::StartingGraph && supervisor.all_ready() {
            ports.request.update_connections().map_err(ipc)?;
            ask(ports, &mut current, RequestKind::Task, None, 0, measured).map_err(ipc)?;
            tracing::info!(
                "every process is ready after {:.1} s; asked for a plan of {} with goal {}",
                start.elapsed().as_secs_f64(),
                scene.scenario,
                goal_text(request)
            );
            report.start_up_s = Some(start.elapsed().as_secs_f64());
            phase = Phase::Planning;
        }
        // What to do now that the arm is at rest (since the time given), with nothing to run.
        let mut act: Option<(Then, u64)> = None;
        while let Some(plan) = ports.plans.receive().map_err(ipc)? {
            if plan.request_sequence != current.sequence {
                continue;
            }
            *report.planning_time_s.get_or_insert(0.0) += plan.planning_time_s;
            let stepping = current.kind == RequestKind::SkillStep;
            let what = if stepping {
                format!(
                    "step {} of the skill {}",
                    current.skill.step + 1,
                    current.skill.skill.as_str()
                )
            } else if current.kind == RequestKind::Refine {
                "refinement".to_owned()
            } else if current.kind == RequestKind::Look {
                "look for the goal's objects".to_owned()
            } else {
                "plan".to_owned()
            };
            let planned = matches!(plan.outcome, PlanOutcome::Solved | PlanOutcome::Done);
            if current.kind == RequestKind::Task && planned && report.first_plan_s.is_none() {
                report.first_plan_s = Some(plan.planning_time_s);
                report.first_plan_split = Some(outcome::TimeSplit {
                    search_s: plan.search_s,
                    streams_s: plan.streams_s,
                    skill_streams_s: plan.skill_streams_s,
                });
                report.predicted_success = Some(plan.predicted_success);
            }
            match plan.outcome {
                PlanOutcome::Solved => {
                    tracing::info!(
                        "{what}: {} actions in {:.2} s: {}{}",
                        plan.actions().len(),
                        plan.planning_time_s,
                        plan.actions()
                            .iter()
                            .map(|a| a.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                        if !stepping && plan.skill.is_some() {
                            format!(", then the skill {}", plan.skill.skill.as_str())
                        } else {
                            String::new()
                        }
                    );
                    let then = if stepping {
                        report.skill_steps += 1;
                        refined_into_skill = false;
                        done_at_once = 0;
                        let mut next = current.skill;
                        next.step += 1;
                        Then::SkillStep(next)
                    } else if plan.skill.is_some() {
                        refined_into_skill = current.kind == RequestKind::Refine;
                        // Motions before the skill are progress of their own.
                        if !plan.actions().is_empty() {
                            done_at_once = 0;
                        }
                        Then::SkillStep(plan.skill)
                    } else {
                        Then::CheckGoal
                    };
                    *report.plan_actions.get_or_insert(0) += plan.actions().len();
                    if plan.hands_over_at_once() {
                        act = Some((then, rest_ns));
                    } else {
                        after = then;
                        if phase == Phase::Planning {
                            phase = Phase::Planned;
                        }
                    }
                }
                PlanOutcome::Survey => {
                    tracing::info!(
                        "{what}: an object of the scene is not seen yet; the camera looks for \
                         it ({}), then the {what} is asked for again",
                        plan.actions()
                            .iter()
                            .map(|a| a.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                    after = match current.kind {
                        RequestKind::Look => {
                            report.goal_looks += 1;
                            Then::CheckGoal
                        }
                        kind => {
                            report.surveys += 1;
                            Then::Again(kind, current.skill)
                        }
                    };
                    if phase == Phase::Planning {
                        phase = Phase::Planned;
                    }
                }
                // The planner sees every goal object in the views since the plan ended (or,
                // out of views to try, none it looked for): the goal is judged on them.
                PlanOutcome::Done | PlanOutcome::Infeasible | PlanOutcome::TimedOut
                    if current.kind == RequestKind::Look =>
                {
                    if plan.outcome != PlanOutcome::Done {
                        tracing::warn!(
                            "{what}: the planner found no view of them: {}",
                            plan.reason.as_str()
                        );
                    }
                    return match goal_views.as_deref() {
                        Some(views) => judge(goal_checks(scene, views, args), report),
                        None => Err(RunFailure::new(
                            FailureCause::Perception,
                            "goal not checked: no scene estimate to check it on".to_owned(),
                        )),
                    };
                }
                PlanOutcome::Done
                    if refined_into_skill && current.skill.step == 0 && done_at_once >= 1 =>
                {
                    return Err(RunFailure::new(
                        FailureCause::NoPlan,
                        format!(
                            "no refinement: the steps after the skill {} cannot be refined \
                             from what is seen, and the task planned again hands over, a \
                             second time in a row, to a skill whose effect is already reached \
                             (the planner's log names the step that failed)",
                            current.skill.skill.as_str()
                        ),
                    ));
                }
                PlanOutcome::Done => {
                    if refined_into_skill && current.skill.step == 0 {
                        done_at_once += 1;
                    }
                    tracing::info!(
                        "the skill {} reached its effect after {} step(s); refining what follows \
                         from what is seen",
                        current.skill.skill.as_str(),
                        current.skill.step
                    );
                    report.refinements += 1;
                    ask(
                        ports,
                        &mut current,
                        RequestKind::Refine,
                        None,
                        rest_ns,
                        measured,
                    )
                    .map_err(ipc)?;
                    phase = Phase::Planning;
                }
                // A skill's step refused before any motion of it (another object where the
                // tool would be set down): the other goal facts may be planned first, which
                // moves that object out of the way.
                PlanOutcome::Infeasible
                    if stepping
                        && report.task_reorders < MAX_TASK_REORDERS
                        && goals_naming_last(&mut current) =>
                {
                    report.task_reorders += 1;
                    tracing::warn!(
                        "{what} is refused ({}); the task is planned again from what is seen \
                         with the goal facts in the order {} (re-order {} of \
                         {MAX_TASK_REORDERS})",
                        plan.reason.as_str(),
                        goal_text(&current),
                        report.task_reorders
                    );
                    act = Some((Then::Replan, rest_ns));
                }
                PlanOutcome::Infeasible | PlanOutcome::TimedOut => {
                    let reason = plan.reason.as_str();
                    let why = if plan.outcome == PlanOutcome::TimedOut {
                        format!("ran out of its {:.0} s budget", args.time_limit)
                    } else {
                        format!("found none after {:.1} s", plan.planning_time_s)
                    };
                    return Err(RunFailure::new(
                        if stepping {
                            FailureCause::Skill
                        } else {
                            FailureCause::NoPlan
                        },
                        format!(
                            "no {what}: the planner {why} for {} (seed {}){}",
                            scene.scenario,
                            args.seed,
                            if reason.is_empty() {
                                String::new()
                            } else {
                                format!(": {reason}")
                            }
                        ),
                    ));
                }
                PlanOutcome::Empty => {}
            }
        }
        while let Some(event) = ports.events.receive().map_err(ipc)? {
            let action = if event.action_index == u32::MAX {
                String::new()
            } else {
                format!(" (action {})", event.action_index)
            };
            let message = event.message.as_str();
            match event.kind {
                // The arm is at rest where the approach began, clear of the scene: the
                // object may have moved, so plan the task again from what is seen now (the
                // paper's refinement at its smallest).
                ExecEventKind::BackedOut
                    if matches!(phase, Phase::Planned | Phase::Executing)
                        && report.grasp_replans < grasp_replans =>
                {
                    report.grasp_replans += 1;
                    tracing::warn!(
                        "executive{action}: {message}; planning again from what is seen \
                         (grasp re-plan {} of {})",
                        report.grasp_replans,
                        grasp_replans
                    );
                    rest_ns = event.time_ns;
                    act = Some((Then::Replan, event.time_ns));
                }
                ExecEventKind::Finished => {
                    tracing::info!("executive: finished{action} {message}");
                    if matches!(phase, Phase::Planned | Phase::Executing) {
                        report.execution_s = report.start_up_s.map(|s| {
                            start.elapsed().as_secs_f64()
                                - s
                                - report.planning_time_s.unwrap_or(0.0)
                        });
                        rest_ns = event.time_ns;
                        act = Some((after, event.time_ns));
                    }
                }
                // Before its plan starts the arm is at rest: the executive reports what it
                // saw, and refuses the plan (Failed) if it cannot run it.
                ExecEventKind::Stopped | ExecEventKind::Watchdog
                    if matches!(
                        phase,
                        Phase::StartingGraph | Phase::Planning | Phase::Planned
                    ) =>
                {
                    tracing::warn!(
                        "executive, before the plan: {:?}{action} {message}",
                        event.kind
                    );
                }
                ExecEventKind::Failed
                | ExecEventKind::Stopped
                | ExecEventKind::Watchdog
                | ExecEventKind::BackedOut => {
                    let what = match event.kind {
                        ExecEventKind::Failed => "the executive failed".to_owned(),
                        ExecEventKind::Stopped => "the executive stopped the arm".to_owned(),
                        ExecEventKind::BackedOut => format!(
                            "the executive backed out of a missed grasp after {} re-plan(s) \
                             (--grasp-replans {})",
                            report.grasp_replans, grasp_replans
                        ),
                        _ => "the executive's watchdog stopped the arm".to_owned(),
                    };
                    // The first report names the fault; the Stopped that follows it repeats it.
                    executive_failure.get_or_insert((
                        RunFailure::new(
                            FailureCause::of_fault(event.fault),
                            format!("{what}{action}: {message}"),
                        )
                        .at_action(event.action_index),
                        Instant::now(),
                    ));
                }
                kind => {
                    tracing::info!("executive: {kind:?}{action} {message}");
                    if matches!(phase, Phase::Planning | Phase::Planned)
                        && kind == ExecEventKind::Started
                    {
                        phase = Phase::Executing;
                    }
                }
            }
        }
        match act.take() {
            Some((Then::CheckGoal, finished_ns)) => {
                phase = Phase::Observing {
                    finished_ns,
                    since: Instant::now(),
                };
            }
            Some((Then::Replan, rest)) => {
                ask(ports, &mut current, RequestKind::Task, None, rest, measured).map_err(ipc)?;
                phase = Phase::Planning;
            }
            Some((Then::Again(kind, call), rest)) => {
                let skill = (kind == RequestKind::SkillStep).then_some(call);
                ask(ports, &mut current, kind, skill, rest, measured).map_err(ipc)?;
                phase = Phase::Planning;
            }
            Some((Then::SkillStep(call), rest)) => {
                ask(
                    ports,
                    &mut current,
                    RequestKind::SkillStep,
                    Some(call),
                    rest,
                    measured,
                )
                .map_err(ipc)?;
                phase = Phase::Planning;
            }
            None => {}
        }
        if let Some(estimate) = ports.estimates.latest().map_err(ipc)? {
            latest = Some(Box::new((*estimate).clone()));
        }
        if let Phase::Observing { finished_ns, since } = phase {
            let fresh = latest.as_ref().filter(|e| e.capture_time_ns >= finished_ns);
            if let Some(estimate) = fresh {
                let views = match goal_views.take() {
                    Some(before) => Box::new(SceneEstimate::merge_views(&before, estimate)),
                    None => estimate.clone(),
                };
                let checks = goal_checks(scene, &views, args);
                let unseen: Vec<&str> = checks
                    .iter()
                    .filter(|c| c.unseen)
                    .map(|c| c.fact.as_str())
                    .collect();
                // Every look asked was answered by a view (a look answered otherwise ends the
                // run), so the views made count the looks.
                if unseen.is_empty() || report.goal_looks >= MAX_GOAL_LOOKS {
                    return judge(checks, report);
                }
                tracing::info!(
                    "the view after the plan does not show {}: the camera looks for it (look \
                     {} of {MAX_GOAL_LOOKS}), and the goal is checked on the views together",
                    unseen.join(", "),
                    report.goal_looks + 1
                );
                current.clear_goals();
                if unseen.iter().any(|fact| current.push_goal(fact).is_err()) {
                    return judge(checks, report);
                }
                ask(
                    ports,
                    &mut current,
                    RequestKind::Look,
                    None,
                    finished_ns,
                    measured,
                )
                .map_err(ipc)?;
                goal_views = Some(views);
                phase = Phase::Planning;
                continue;
            }
            if since.elapsed() > FINAL_ESTIMATE_WAIT {
                let age = latest.as_ref().map_or_else(
                    || "perception published no estimate at all".to_owned(),
                    |e| {
                        format!(
                            "the latest was captured {:.2} s before",
                            (finished_ns.saturating_sub(e.capture_time_ns)) as f64 * 1e-9
                        )
                    },
                );
                return Err(RunFailure::new(
                    FailureCause::Perception,
                    format!(
                        "goal not checked: no scene estimate captured after the arm came to \
                         rest within {FINAL_ESTIMATE_WAIT:?} ({age})"
                    ),
                ));
            }
        }
    }
}

/// Fires the faults whose moment has come: the arm moves under a plan (kill) or under a
/// skill's step (displace).
fn fire_faults(
    triggers: &mut fault::Triggers,
    supervisor: &Supervisor,
    ports: &Ports,
    moving: bool,
    in_skill: bool,
    start: Instant,
) -> Result<(), orl_messages::IpcError> {
    let at = start.elapsed().as_secs_f64();
    if let Some((index, process)) = triggers.kill_due(moving) {
        let detail = match supervisor.pid(&process) {
            Some(pid) => {
                // SAFETY: kill(2) on a child this run started and still supervises.
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
                tracing::warn!("fault: killed {process} (pid {pid}) with SIGKILL, the arm moving");
                format!("killed {process} (pid {pid}) with SIGKILL while the arm moved")
            }
            None => format!("{process} was not running when the arm moved"),
        };
        triggers.fired(index, at, detail);
    }
    if let Some((index, object, [dx, dy])) = triggers.displace_due(moving && in_skill)
        && let Some(requests) = &ports.sim_requests
    {
        let id = next_request_id();
        let detail = match SimRequest::displace(id, &object, [dx, dy, 0.0]) {
            Ok(request) => {
                requests.send_copy(request)?;
                triggers.await_request(index, id);
                tracing::warn!(
                    "fault: asked orl-sim to displace {object} by ({dx:.3}, {dy:.3}) m during \
                     a skill's step"
                );
                format!(
                    "asked orl-sim to displace {object} by ({dx}, {dy}) m during a skill's step"
                )
            }
            Err(e) => format!("not sent: {e}"),
        };
        triggers.fired(index, at, detail);
    }
    Ok(())
}

/// The goal facts of `request`, in its order, as one line.
fn goal_text(request: &PlanRequest) -> String {
    let facts: Vec<&str> = request.goals().iter().map(|g| g.as_str()).collect();
    facts.join(" ")
}

/// Most times one run plans its task again with the goal facts re-ordered.
const MAX_TASK_REORDERS: u32 = 2;

/// Moves the goal facts of `request` that name one of its skill call's objects after the
/// others, keeping each group's order; false (and nothing moved) where no such fact comes
/// before another.
fn goals_naming_last(request: &mut PlanRequest) -> bool {
    let call = request.skill;
    let names = |g: &orl_messages::plan::GoalFact| {
        let fact = g.as_str().trim_matches(|c| c == '(' || c == ')');
        fact.split_whitespace()
            .skip(1)
            .any(|arg| call.objects().any(|o| o == arg))
    };
    let goals = request.goals_mut();
    let naming: Vec<bool> = goals.iter().map(names).collect();
    if !naming.windows(2).any(|w| w[0] && !w[1]) {
        return false;
    }
    goals.sort_by_key(names);
    true
}

/// Sends `current` as the run's next request: numbered on, as `kind` (with `skill`), from
/// the arm's measured configuration `start`, planned from an estimate captured after
/// `observed_after_ns`; its scenario, seed, limit and goal stay the run's.
fn ask(
    ports: &Ports,
    current: &mut PlanRequest,
    kind: RequestKind,
    skill: Option<SkillCall>,
    observed_after_ns: u64,
    start: Option<[f64; orl_messages::JOINTS]>,
) -> Result<(), orl_messages::IpcError> {
    current.sequence += 1;
    current.kind = kind;
    current.skill = skill.unwrap_or_default();
    current.observed_after_ns = observed_after_ns;
    current.set_start(start);
    ports.request.send_copy(current.clone()).map(|_| ())
}

/// An `orl run` child, as `orl bench` and `orl hil` start one for each run: `command` (an
/// `orl run ...` without `--report`) with its report at `report` and its output, without
/// colour codes, into `log`. Gives what it reported; when it wrote no report (it refused its
/// input or died itself), `blank` as a failure of orl-run that names the exit status and the
/// log.
pub(crate) fn run_child(
    mut command: std::process::Command,
    report: &Path,
    log: &Path,
    mut blank: RunReport,
) -> anyhow::Result<RunReport> {
    let _ = std::fs::remove_file(report);
    let out = std::fs::File::create(log)
        .with_context(|| format!("{}: cannot create the log", log.display()))?;
    let status = command
        .arg("--report")
        .arg(report)
        .env("NO_COLOR", "1")
        .stdin(std::process::Stdio::null())
        .stdout(out.try_clone()?)
        .stderr(out)
        .status()
        .context("starting orl run")?;
    if report.is_file() {
        return RunReport::read(report);
    }
    blank.failure = Some(
        RunFailure::new(
            FailureCause::ProcessDied,
            format!(
                "orl run ended ({status}) without a report; see {}",
                log.display()
            ),
        )
        .in_process("orl-run"),
    );
    Ok(blank)
}

/// Appends `--overlay FILE` to the graph's orl-planner and orl-perception: the only
/// processes that plan or see with the scenario's tables (the simulator keeps the file's as
/// its truth). A graph with neither would silently ignore the overlay: refused.
fn pass_overlay(graph: &mut Graph, overlay: &Path) -> anyhow::Result<()> {
    let path = std::fs::canonicalize(overlay)
        .with_context(|| format!("--overlay {}: cannot resolve the path", overlay.display()))?;
    let mut taken = 0;
    for p in &mut graph.processes {
        let binary = p.binary_name();
        if binary == "orl-planner" || binary == "orl-perception" {
            p.args
                .extend(["--overlay".to_owned(), path.display().to_string()]);
            taken += 1;
        }
    }
    anyhow::ensure!(
        taken > 0,
        "--overlay {}: the graph {} runs no orl-planner or orl-perception to take it",
        overlay.display(),
        graph.path.display()
    );
    Ok(())
}

/// Gives the graph's orl-planner `--method`.
fn pass_method(graph: &mut Graph, method: Method) -> anyhow::Result<()> {
    let path = graph.path.display().to_string();
    let Some(planner) = graph.process_of_binary_mut("orl-planner") else {
        anyhow::bail!("--method {method}: the graph {path} runs no orl-planner to take it");
    };
    planner
        .args
        .extend(["--method".to_owned(), method.name().to_owned()]);
    Ok(())
}

/// The planner's `--skill` value: the bundle folders, absolute, comma-separated (empty for
/// none). Each must be a folder with a `skill.toml`.
fn skill_list(skills: &[PathBuf]) -> anyhow::Result<String> {
    let mut out = Vec::new();
    for dir in skills {
        anyhow::ensure!(
            dir.join("skill.toml").is_file(),
            "--skill {}: no skill.toml in that folder",
            dir.display()
        );
        let dir = std::fs::canonicalize(dir)
            .with_context(|| format!("--skill {}: cannot resolve the path", dir.display()))?;
        let text = dir.display().to_string();
        anyhow::ensure!(
            !text.contains(','),
            "--skill {text}: a bundle path may not contain a comma"
        );
        out.push(text);
    }
    Ok(out.join(","))
}

fn describe(phase: Phase) -> &'static str {
    match phase {
        Phase::StartingGraph => "starting the processes",
        Phase::Planning => "waiting for the plan",
        Phase::Planned => "waiting for the executive to start the plan",
        Phase::Executing => "executing the plan",
        Phase::Observing { .. } => "waiting for the final scene estimate",
    }
}

/// Every goal fact of `scene` checked on `estimate` with the run's tolerance.
fn goal_checks(
    scene: &SceneInstance,
    estimate: &SceneEstimate,
    args: &RunArgs,
) -> Vec<goal_check::FactCheck> {
    let tolerance = GoalTolerance {
        height: args.height_tolerance,
    };
    check_goal(scene, estimate, &tolerance)
}

/// The run's end on the goal checks: logged, in the report, a failure naming every fact not
/// reached.
fn judge(checks: Vec<goal_check::FactCheck>, report: &mut RunReport) -> Result<(), RunFailure> {
    for c in &checks {
        tracing::info!(
            "goal {}: {} ({})",
            c.fact,
            if c.satisfied {
                "reached"
            } else {
                "NOT reached"
            },
            c.detail
        );
    }
    report.goal = checks.iter().map(GoalFact::from).collect();
    let failed: Vec<String> = checks
        .iter()
        .filter(|c| !c.satisfied)
        .map(|c| format!("{}: {}", c.fact, c.detail))
        .collect();
    if failed.is_empty() {
        tracing::info!("goal reached");
        return Ok(());
    }
    // An object perception did not see is perception's failure; one seen off its goal is the
    // execution's.
    let cause = if checks.iter().any(|c| !c.satisfied && c.miss_m.is_none()) {
        FailureCause::Perception
    } else {
        FailureCause::GoalMissed
    };
    Err(RunFailure::new(
        cause,
        format!("goal not reached: {}", failed.join("; ")),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// After a refused step of the skill on cup1, the facts naming cup1 go last, each group
    /// in its order; once they are last, nothing is moved and no re-order is offered.
    #[test]
    fn the_goal_facts_of_a_refused_skill_call_go_last_once() {
        let mut request = PlanRequest::new("multi-retrieve", 1, 10.0).unwrap();
        for fact in [
            "(on cup1 goal_region)",
            "(on cup2 goal_region)",
            "(on cup3 goal_region)",
        ] {
            request.push_goal(fact).unwrap();
        }
        request.skill = SkillCall::new("retrieve", &["bar", "cup1"], &[0.5, 0.0]).unwrap();
        assert!(goals_naming_last(&mut request));
        assert_eq!(
            goal_text(&request),
            "(on cup2 goal_region) (on cup3 goal_region) (on cup1 goal_region)"
        );
        assert!(!goals_naming_last(&mut request));
        // A call on no object of the goal moves nothing.
        request.skill = SkillCall::new("retrieve", &["bar", "mug"], &[0.5, 0.0]).unwrap();
        assert!(!goals_naming_last(&mut request));
    }
}
