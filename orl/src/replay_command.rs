//! `orl replay FILE --into perception|planner`: the recorded inputs of one process replayed
//! into a fresh instance of it, in an iceoryx2 namespace of its own, and its outputs compared
//! with the recorded ones.
//!
//! Perception: each recorded scene estimate came from one depth frame (its capture time is
//! the frame's). Those frames are published again one at a time, in the recorded order, each
//! after the robot state measured when it was captured, and the estimate that comes back must
//! equal the recorded one field for field. orl-perception runs with `--lockstep`, so that a
//! frame's age is judged against the recorded robot state's time rather than today's clock;
//! its tracker sees the same frames in the same order, so the track ids match too.
//!
//! Planner: every recorded request is sent again in the recorded order, each after the scene
//! estimate its recorded answer was planned from ([`Plan::estimate_capture_ns`]), to an
//! orl-planner started with `--lockstep` (each request answered at once from the estimate
//! published before it, its age judged against its own capture time). The planner's session
//! (survey views, where objects were put) builds up from the same requests as in the run. An
//! answer must match the recorded one in outcome, skill call, actions and every waypoint bit
//! for bit; its times may differ. A search cut by its time limit need not end in the same
//! place, and the summary says how many recorded answers were.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use orl_launcher::{Graph, RestartPolicy, Supervisor, SupervisorEvent};
use orl_messages::layout::copy_from_bytes;
use orl_messages::services::{DEPTH_FRAME, PLAN, PLAN_REQUEST, ROBOT_STATE, SCENE_ESTIMATE};
use orl_messages::{DepthFrame, Ipc, Plan, PlanOutcome, PlanRequest, RobotState, SceneEstimate};
use orl_recording::{RawMessage, RecordingFile};

/// The process whose recorded inputs are replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// orl-perception: depth frames and robot states in, scene estimates compared.
    Perception,
    /// orl-planner: plan requests (each after the estimate it was answered from) in, plans
    /// compared.
    Planner,
    /// orl-executive: not replayable yet (see the error).
    Executive,
}

#[derive(clap::Args)]
pub struct ReplayArgs {
    /// A recording of `orl run --record`.
    file: PathBuf,
    /// The process to replay the recorded inputs into.
    #[arg(long, value_enum)]
    into: Target,
    /// Longest wait for one output of the replayed process, s.
    #[arg(long, default_value_t = 30.0)]
    output_timeout: f64,
}

pub fn run(args: ReplayArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.output_timeout.is_finite() && args.output_timeout > 0.0,
        "--output-timeout {} must be a positive number",
        args.output_timeout
    );
    let timeout = Duration::from_secs_f64(args.output_timeout);
    if args.into == Target::Executive {
        bail!(
            "--into executive is not supported yet: the executive closes a 1 kHz loop with the \
             arm (orl-sim) through the driver's private wire, which is not recorded, and its \
             commands depend on when each state arrived; replaying ROBOT_STATE cannot stand in \
             for the arm"
        );
    }
    let file = RecordingFile::open(&args.file)?;
    // (summary line, differences, whether every output was reproduced, what was compared)
    let (line, differences, reproduced, outputs) = match args.into {
        Target::Perception => {
            let s = replay_perception(&file, timeout)?;
            let whole = s.differences.is_empty() && s.unanswered == 0 && s.missing_frames == 0;
            (s.line(&args.file), s.differences, whole, "scene estimates")
        }
        Target::Planner => {
            let s = replay_planner(&file, timeout)?;
            let whole = s.differences.is_empty() && s.unanswered == 0;
            (s.line(&args.file), s.differences, whole, "plans")
        }
        Target::Executive => unreachable!("refused above"),
    };
    println!("{line}");
    if !reproduced {
        for d in differences.iter().take(10) {
            println!("  {d}");
        }
        bail!(
            "{}: the replayed {outputs} differ from the recorded ones",
            args.file.display()
        );
    }
    Ok(())
}

/// What a perception replay found.
#[derive(Debug, Default)]
pub struct PerceptionReplay {
    pub recorded: usize,
    pub identical: usize,
    /// One line per estimate that came back different.
    pub differences: Vec<String>,
    /// Frames that got no estimate within the timeout.
    pub unanswered: usize,
    /// Recorded estimates whose frame the recording lacks.
    pub missing_frames: usize,
    pub wall_s: f64,
}

impl PerceptionReplay {
    fn line(&self, file: &Path) -> String {
        format!(
            "replay of {} into orl-perception: {} recorded scene estimate(s), {} reproduced bit \
             for bit, {} different, {} without an answer, {} without their frame in the \
             recording ({:.1} s)",
            file.display(),
            self.recorded,
            self.identical,
            self.differences.len(),
            self.unanswered,
            self.missing_frames,
            self.wall_s
        )
    }
}

/// A file of the recording written out for the replayed process.
fn attachment(file: &RecordingFile, name: &str) -> anyhow::Result<Vec<u8>> {
    file.attachment(name)?.with_context(|| {
        format!(
            "{}: no attachment {name:?} (not a recording of `orl run --record`)",
            file.path().display()
        )
    })
}

/// One process of the recorded graph (`binary`), alone, started with `--lockstep`.
fn lockstep_graph(file: &RecordingFile, binary: &str) -> anyhow::Result<Graph> {
    let text = String::from_utf8(attachment(file, "graph.toml")?).with_context(|| {
        format!(
            "{}: attachment graph.toml is not UTF-8",
            file.path().display()
        )
    })?;
    let mut graph = Graph::parse(&text, format!("{} (graph.toml)", file.path().display()))?;
    let mut spec = graph
        .process_of_binary_mut(binary)
        .with_context(|| {
            format!(
                "{}: the recorded graph has no process {binary}",
                file.path().display()
            )
        })?
        .clone();
    spec.args.push("--lockstep".into());
    // A replayed process that dies is the replay's failure, never restarted behind it.
    spec.restart = RestartPolicy::Never;
    spec.fails_run = true;
    graph.processes = vec![spec];
    Ok(graph)
}

/// Where a replayed process runs: a scratch folder with the recorded scenario, the recorded
/// graph's values pointing at it, the graph of that process alone, and the replay's ports in
/// an iceoryx2 namespace of its own.
struct Setting {
    dir: PathBuf,
    values: BTreeMap<String, String>,
    graph: Graph,
    ipc: Ipc,
}

impl Setting {
    /// Starts the process, waits until it is ready, runs `body` with its supervisor, then
    /// stops it.
    fn serve<T>(
        &self,
        body: impl FnOnce(&mut Supervisor) -> anyhow::Result<T>,
    ) -> anyhow::Result<T> {
        let mut supervisor = Supervisor::new(&self.graph, &self.values)?;
        let result = match supervisor.wait_ready(Duration::from_secs(60)) {
            Ok(_) => body(&mut supervisor),
            Err(e) => Err(e.into()),
        };
        supervisor.stop();
        result
    }
}

impl Drop for Setting {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The setting for replaying into the recorded graph's process running `binary`.
fn setting(file: &RecordingFile, binary: &str) -> anyhow::Result<Setting> {
    let mut values: BTreeMap<String, String> =
        file.metadata("orl.graph_values")?.with_context(|| {
            format!(
                "{}: no metadata orl.graph_values (not a recording of `orl run --record`)",
                file.path().display()
            )
        })?;
    let dir = std::env::temp_dir().join(format!("orl-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    let scenario = dir.join("scenario.toml");
    std::fs::write(&scenario, attachment(file, "scenario.toml")?)
        .with_context(|| format!("{}: cannot write the scenario", scenario.display()))?;
    let namespace = format!("orl-replay-{}", std::process::id());
    values.insert("scenario".into(), scenario.display().to_string());
    values.insert("namespace".into(), namespace.clone());
    let graph = lockstep_graph(file, binary)?;
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let ipc = Ipc::builder("orl-replay").namespace(&namespace).open()?;
    Ok(Setting {
        dir,
        values,
        graph,
        ipc,
    })
}

/// Waits for the replayed process's next output on `sub`, watching that it stays alive.
fn next_output<T: orl_messages::ipc::Payload>(
    sub: &orl_messages::TopicSubscriber<T>,
    supervisor: &mut Supervisor,
    process: &str,
    timeout: Duration,
) -> anyhow::Result<Option<orl_messages::ipc::Received<T>>> {
    let asked = Instant::now();
    loop {
        if let Some(out) = sub.receive()? {
            return Ok(Some(out));
        }
        for event in supervisor.poll(Duration::from_millis(5)) {
            if let SupervisorEvent::Failed(failure) = event {
                bail!("the replayed {process} failed: {failure}");
            }
        }
        if asked.elapsed() > timeout {
            return Ok(None);
        }
    }
}

/// The robot state measured when a frame captured at `t` arrived: the first at or after it.
fn state_at(states: &[RawMessage], t: u64) -> Option<&RawMessage> {
    let i = states.partition_point(|s| s.log_ns < t);
    states.get(i).or_else(|| states.last())
}

fn replay_perception(file: &RecordingFile, timeout: Duration) -> anyhow::Result<PerceptionReplay> {
    let started = Instant::now();
    let frames = file.raw::<DepthFrame>()?;
    let mut states = file.raw::<RobotState>()?;
    states.sort_by_key(|s| s.log_ns);
    let estimates = file.decoded::<SceneEstimate>()?;
    let by_time: HashMap<u64, usize> = frames
        .iter()
        .enumerate()
        .map(|(i, f)| (f.log_ns, i))
        .collect();
    let setting = setting(file, "orl-perception")?;
    let frame_pub = setting.ipc.publisher(&DEPTH_FRAME)?;
    let state_pub = setting.ipc.publisher(&ROBOT_STATE)?;
    let estimates_sub = setting.ipc.subscriber(&SCENE_ESTIMATE)?;
    setting.serve(|supervisor| {
        let mut out = PerceptionReplay {
            recorded: estimates.len(),
            ..PerceptionReplay::default()
        };
        for (_, recorded) in &estimates {
            let Some(&f) = by_time.get(&recorded.capture_time_ns) else {
                out.missing_frames += 1;
                continue;
            };
            if let Some(state) = state_at(&states, frames[f].log_ns) {
                let mut sample = state_pub.loan()?;
                copy_from_bytes::<RobotState>(&mut sample, &state.bytes)?;
                state_pub.send(sample)?;
            }
            let mut sample = frame_pub.loan()?;
            copy_from_bytes::<DepthFrame>(&mut sample, &frames[f].bytes)?;
            frame_pub.send(sample)?;
            let answer = next_output(&estimates_sub, supervisor, "orl-perception", timeout)?;
            match answer {
                None => out.unanswered += 1,
                Some(replayed) if *replayed == **recorded => out.identical += 1,
                Some(replayed) => out.differences.push(difference(recorded, &replayed)),
            }
        }
        out.wall_s = started.elapsed().as_secs_f64();
        Ok(out)
    })
}

/// What a planner replay found.
#[derive(Debug, Default)]
pub struct PlannerReplay {
    pub recorded: usize,
    pub identical: usize,
    /// One line per answer that came back different.
    pub differences: Vec<String>,
    /// Requests that got no answer within the timeout.
    pub unanswered: usize,
    /// Recorded requests the run ended before the planner answered (not sent again).
    pub unanswered_in_run: usize,
    /// Recorded answers of a search its time limit cut short (reproduced or not).
    pub timed_out: usize,
    pub wall_s: f64,
}

impl PlannerReplay {
    fn line(&self, file: &Path) -> String {
        format!(
            "replay of {} into orl-planner: {} recorded answer(s), {} reproduced bit for bit, \
             {} different, {} without an answer, {} request(s) the run left unanswered, {} \
             recorded answer(s) cut by the time limit ({:.1} s)",
            file.display(),
            self.recorded,
            self.identical,
            self.differences.len(),
            self.unanswered,
            self.unanswered_in_run,
            self.timed_out,
            self.wall_s
        )
    }
}

fn replay_planner(file: &RecordingFile, timeout: Duration) -> anyhow::Result<PlannerReplay> {
    let started = Instant::now();
    let requests = file.decoded::<PlanRequest>()?;
    let plans = file.decoded::<Plan>()?;
    let estimates = file.raw::<SceneEstimate>()?;
    // An estimate is logged at its own capture time (`Recorded::stamp_ns`).
    let by_capture: HashMap<u64, &RawMessage> = estimates.iter().map(|m| (m.log_ns, m)).collect();
    let setting = setting(file, "orl-planner")?;
    let estimate_pub = setting.ipc.publisher(&SCENE_ESTIMATE)?;
    let request_pub = setting.ipc.publisher(&PLAN_REQUEST)?;
    let plans_sub = setting.ipc.subscriber(&PLAN)?;
    setting.serve(|supervisor| {
        request_pub.update_connections()?;
        let mut out = PlannerReplay::default();
        for (_, request) in &requests {
            let Some((_, recorded)) = plans
                .iter()
                .find(|(_, p)| p.request_sequence == request.sequence)
            else {
                out.unanswered_in_run += 1;
                continue;
            };
            out.recorded += 1;
            if recorded.outcome == PlanOutcome::TimedOut {
                out.timed_out += 1;
            }
            if recorded.estimate_capture_ns != 0 {
                let Some(estimate) = by_capture.get(&recorded.estimate_capture_ns) else {
                    out.differences.push(format!(
                        "request {}: the estimate captured at {} ns it was answered from is not \
                         in the recording",
                        request.sequence, recorded.estimate_capture_ns
                    ));
                    continue;
                };
                let mut sample = estimate_pub.loan()?;
                copy_from_bytes::<SceneEstimate>(&mut sample, &estimate.bytes)?;
                estimate_pub.send(sample)?;
            }
            request_pub.send_copy((**request).clone())?;
            match next_output(&plans_sub, supervisor, "orl-planner", timeout)? {
                None => out.unanswered += 1,
                Some(replayed) => match plan_difference(recorded, &replayed) {
                    None => out.identical += 1,
                    Some(d) => out.differences.push(d),
                },
            }
        }
        out.wall_s = started.elapsed().as_secs_f64();
        Ok(out)
    })
}

/// How a replayed answer differs from the recorded one in what the planner decides (its
/// times and sequence numbers are the replay's own), for people; `None` where it does not.
fn plan_difference(recorded: &Plan, replayed: &Plan) -> Option<String> {
    let mut what = Vec::new();
    if replayed.request_sequence != recorded.request_sequence {
        what.push(format!(
            "answers request {} instead",
            replayed.request_sequence
        ));
    }
    if replayed.outcome != recorded.outcome {
        what.push(format!(
            "outcome {:?} against {:?} ({})",
            replayed.outcome,
            recorded.outcome,
            replayed.reason.as_str()
        ));
    }
    if replayed.skill != recorded.skill {
        what.push(format!(
            "skill {:?} against {:?}",
            replayed.skill, recorded.skill
        ));
    }
    let names = |p: &Plan| {
        p.actions()
            .iter()
            .map(|a| a.name.as_str().to_owned())
            .collect::<Vec<_>>()
            .join(", ")
    };
    if replayed.actions() != recorded.actions() {
        what.push(format!(
            "actions [{}] against [{}]",
            names(replayed),
            names(recorded)
        ));
    }
    let (a, b) = (recorded.waypoints(), replayed.waypoints());
    if a != b {
        let off = a
            .iter()
            .zip(b)
            .flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs()))
            .fold(0.0, f64::max);
        what.push(format!(
            "{} waypoint(s) against {}, joints off by up to {off:.3e} rad",
            b.len(),
            a.len()
        ));
    }
    if replayed.predicted_success.to_bits() != recorded.predicted_success.to_bits() {
        what.push(format!(
            "predicted success {} against {}",
            replayed.predicted_success, recorded.predicted_success
        ));
    }
    (!what.is_empty()).then(|| {
        format!(
            "request {} ({:?}): {}",
            recorded.request_sequence,
            recorded.outcome,
            what.join("; ")
        )
    })
}

/// How a replayed estimate differs from the recorded one, for people.
fn difference(recorded: &SceneEstimate, replayed: &SceneEstimate) -> String {
    let mut what = Vec::new();
    if recorded.sequence != replayed.sequence {
        what.push(format!(
            "sequence {} against {}",
            replayed.sequence, recorded.sequence
        ));
    }
    if recorded.table != replayed.table {
        what.push(format!(
            "table plane {:?} against {:?}",
            replayed.table, recorded.table
        ));
    }
    if recorded.edges() != replayed.edges() {
        what.push(format!(
            "{} edge(s) against {}",
            replayed.edges().len(),
            recorded.edges().len()
        ));
    }
    let (a, b) = (recorded.objects(), replayed.objects());
    if a.len() != b.len() {
        what.push(format!("{} object(s) against {}", b.len(), a.len()));
    }
    for (i, (r, p)) in a.iter().zip(b).enumerate() {
        if r != p {
            let dp = r
                .pose
                .position
                .iter()
                .zip(&p.pose.position)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            what.push(format!(
                "object {i} (id {} against {}): position off by {:.3e} m, confidence {} against {}",
                p.id, r.id, dp, p.confidence, r.confidence
            ));
        }
    }
    if what.is_empty() {
        what.push("unused capacity differs".into());
    }
    format!(
        "estimate of the frame captured at {} ns: {}",
        recorded.capture_time_ns,
        what.join("; ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use orl_messages::GripperCommand;

    fn plan(last_joint: f64) -> Box<Plan> {
        let mut p = orl_messages::boxed_default::<Plan>();
        p.outcome = PlanOutcome::Solved;
        p.request_sequence = 3;
        let path = [
            [0.0; orl_messages::JOINTS],
            [0.1, 0.0, 0.0, -1.5, 0.0, 1.5, last_joint],
        ];
        p.push_action("move", &["q0", "q1"], &path, GripperCommand::default())
            .unwrap();
        p
    }

    #[test]
    fn a_replayed_plan_differs_only_in_what_the_planner_decides() {
        let recorded = plan(0.785);
        let mut replayed = plan(0.785);
        // Its times and numbering are the replay's own.
        replayed.time_ns = 42;
        replayed.planning_time_s = 9.0;
        replayed.sequence = 7;
        assert_eq!(plan_difference(&recorded, &replayed), None);
        let moved = plan(0.785 + 1e-12);
        let d = plan_difference(&recorded, &moved).expect("one joint moved");
        assert!(d.contains("joints off by up to 1.000e-12 rad"), "{d}");
        let mut refused = plan(0.785);
        refused.outcome = PlanOutcome::Infeasible;
        let d = plan_difference(&recorded, &refused).expect("another outcome");
        assert!(
            d.starts_with("request 3 (Solved): outcome Infeasible"),
            "{d}"
        );
    }
}
