//! `orl replay FILE --into perception`: the recorded inputs of one process replayed into a
//! fresh instance of it, in an iceoryx2 namespace of its own, and its outputs compared with
//! the recorded ones.
//!
//! Perception: each recorded scene estimate came from one depth frame (its capture time is
//! the frame's). Those frames are published again one at a time, in the recorded order, each
//! after the robot state measured when it was captured, and the estimate that comes back must
//! equal the recorded one field for field. orl-perception runs with `--lockstep`, so that a
//! frame's age is judged against the recorded robot state's time rather than today's clock;
//! its tracker sees the same frames in the same order, so the track ids match too.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use orl_launcher::{Graph, RestartPolicy, Supervisor, SupervisorEvent};
use orl_messages::layout::copy_from_bytes;
use orl_messages::services::{DEPTH_FRAME, ROBOT_STATE, SCENE_ESTIMATE};
use orl_messages::{DepthFrame, Ipc, RobotState, SceneEstimate};
use orl_recording::{RawMessage, RecordingFile};

/// The process whose recorded inputs are replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// orl-perception: depth frames and robot states in, scene estimates compared.
    Perception,
    /// orl-planner: not replayable yet (see the error).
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
    match args.into {
        Target::Perception => {}
        Target::Planner => bail!(
            "--into planner is not supported yet: orl-planner judges a scene estimate's age \
             (at most 1 s) and a request's observed_after_ns against CLOCK_MONOTONIC, so every \
             recorded estimate is stale when replayed, and it has no clock it could take from \
             the recording (orl-perception's --lockstep); its searches are also bounded by \
             wall-clock time, so the same inputs need not give the same plan"
        ),
        Target::Executive => bail!(
            "--into executive is not supported yet: the executive closes a 1 kHz loop with the \
             arm (orl-sim) through the driver's private wire, which is not recorded, and its \
             commands depend on when each state arrived; replaying ROBOT_STATE cannot stand in \
             for the arm"
        ),
    }
    let file = RecordingFile::open(&args.file)?;
    let summary = replay_perception(&file, Duration::from_secs_f64(args.output_timeout))?;
    println!("{}", summary.line(&args.file));
    if !summary.differences.is_empty() || summary.unanswered > 0 || summary.missing_frames > 0 {
        for d in summary.differences.iter().take(10) {
            println!("  {d}");
        }
        bail!(
            "{}: the replayed scene estimates differ from the recorded ones",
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

/// The perception process of the recorded graph, alone, started with `--lockstep`.
fn perception_graph(file: &RecordingFile) -> anyhow::Result<Graph> {
    let text = String::from_utf8(attachment(file, "graph.toml")?).with_context(|| {
        format!(
            "{}: attachment graph.toml is not UTF-8",
            file.path().display()
        )
    })?;
    let mut graph = Graph::parse(&text, format!("{} (graph.toml)", file.path().display()))?;
    let mut spec = graph
        .process("orl-perception")
        .with_context(|| {
            format!(
                "{}: the recorded graph has no process orl-perception",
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
    let graph = perception_graph(file)?;

    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let ipc = Ipc::builder("orl-replay").namespace(&namespace).open()?;
    let frame_pub = ipc.publisher(&DEPTH_FRAME)?;
    let state_pub = ipc.publisher(&ROBOT_STATE)?;
    let estimates_sub = ipc.subscriber(&SCENE_ESTIMATE)?;
    let mut supervisor = Supervisor::new(&graph, &values)?;
    let result = (|| -> anyhow::Result<PerceptionReplay> {
        supervisor.wait_ready(Duration::from_secs(60))?;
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
            let asked = Instant::now();
            let answer = loop {
                if let Some(e) = estimates_sub.receive()? {
                    break Some(e);
                }
                for event in supervisor.poll(Duration::from_millis(5)) {
                    if let SupervisorEvent::Failed(failure) = event {
                        bail!("the replayed orl-perception failed: {failure}");
                    }
                }
                if asked.elapsed() > timeout {
                    break None;
                }
            };
            match answer {
                None => out.unanswered += 1,
                Some(replayed) if *replayed == **recorded => out.identical += 1,
                Some(replayed) => out.differences.push(difference(recorded, &replayed)),
            }
        }
        out.wall_s = started.elapsed().as_secs_f64();
        Ok(out)
    })();
    supervisor.stop();
    let _ = std::fs::remove_dir_all(&dir);
    result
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
