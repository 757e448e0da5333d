//! Issue 5's acceptance with issue 15's grasp recovery: `orl run scenarios/pick-place.toml
//! --seed 1` on a bare machine (the sim graph starts orl-sim itself) plans from perception's
//! estimate, executes and reaches the goal through every process, checked against
//! perception's final estimate; the arm never leaves its limits. orl-sim knocks the cup from
//! between the fingers as the first grasp starts (its fault injection), so the run also shows
//! the recovery: the executive backs out along the approach, the run plans again from what
//! perception sees, and the second grasp holds. The run is recorded (`--record`): the file
//! holds every topic with plausible counts and valid viewer messages, `orl replay --into
//! perception` reproduces its scene estimates and `orl replay --into planner` its plans (one
//! run serves all three, for CI's time).

use std::path::Path;
use std::time::{Duration, Instant};

use crate::support::{ArmMonitor, OrlRun, namespace, wait_gone, whole_machine, workspace_root};

/// processes/sim.toml with orl-sim knocking the first grasp, written to `dir`.
fn knocking_graph(dir: &Path) -> String {
    let graph = std::fs::read_to_string(workspace_root().join("processes/sim.toml"))
        .expect("reading processes/sim.toml");
    let orl_sim_args = r#""--late-command-ticks", "100"]"#;
    assert!(
        graph.contains(orl_sim_args),
        "orl-sim's args changed:\n{graph}"
    );
    let graph = graph.replacen(
        orl_sim_args,
        r#""--late-command-ticks", "100", "--knock-grasps", "1"]"#,
        1,
    );
    let path = dir.join("sim-knock.toml");
    std::fs::write(&path, graph).expect("writing the graph");
    path.display().to_string()
}

#[test]
fn orl_run_pick_place_recovers_a_knocked_grasp_and_reaches_the_goal() {
    // It records the run and checks that no message was dropped.
    let _lanes = whole_machine();
    let ns = namespace("run_pick_place");
    let dir = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "pick_place");
    let graph = knocking_graph(&dir);
    let report = dir.join("report.json");
    let recording = dir.join("run.mcap");
    let monitor = ArmMonitor::start(&ns);
    let start = Instant::now();
    let mut run = OrlRun::start(
        &ns,
        &[
            "scenarios/pick-place.toml",
            "--seed",
            "1",
            "--graph",
            &graph,
            "--report",
            &report.display().to_string(),
            "--record",
            &recording.display().to_string(),
        ],
    );
    let status = run.wait(Duration::from_secs(300));
    let log = run.log();
    assert!(status.success(), "orl run failed ({status}):\n{log}");
    assert!(log.contains("fault injected: `cup` knocked"), "{log}");
    assert!(log.contains("backed out along the approach"), "{log}");
    assert!(log.contains("grasp re-plan 1 of 2"), "{log}");
    assert!(log.contains("goal (on cup high_table): reached"), "{log}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("the report")).unwrap();
    assert_eq!(report["grasp_replans"], 1, "{report}");
    assert!(report["failure"].is_null(), "{report}");
    eprintln!(
        "orl run pick-place seed 1, first grasp knocked: {:.1} s",
        start.elapsed().as_secs_f64()
    );
    let arm = monitor.record();
    assert!(arm.samples > 1000, "{arm:?}");
    // Within its limits, no reflex, at rest at the end: backing out is a motion like any.
    arm.assert_clean_run();
    // Every process of the run stopped with it.
    let left = wait_gone(&ns, Duration::from_secs(5));
    assert!(left.is_empty(), "left running: {left:?}");
    check_recording(&recording, &report);
    check_replay_into_perception(&recording);
    check_replay_into_planner(&recording);
}

/// Every topic of the run is in the file, none dropped, with counts a pick-place run with one
/// grasp re-plan gives, beside valid viewer messages.
fn check_recording(path: &Path, report: &serde_json::Value) {
    use orl_messages::{DepthFrame, ExecEvent, ExecEventKind, Plan, PlanRequest, SceneEstimate};
    use orl_recording::{FOXGLOVE_CHANNELS, RecordingFile};
    let recorded = &report["recording"];
    let span_s = recorded["span_s"].as_f64().expect("the report's recording");
    let count = |topic: &str| {
        let t = recorded["topics"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} not in the report: {recorded}"));
        assert_eq!(t["dropped"], 0, "{recorded}");
        t["recorded"].as_u64().unwrap()
    };
    // The arm's state streams at 1 kHz from the executive's start (the span begins with the
    // launcher's first heartbeat, before orl-sim is up); commands only while the arm moves.
    assert!(
        count("orl/robot_state") as f64 > 300.0 * span_s,
        "{recorded}"
    );
    assert!(count("orl/joint_command") > 1000, "{recorded}");
    assert!(
        count("orl/launcher/heartbeat") as f64 > 10.0 * span_s,
        "{recorded}"
    );
    let frames = count("orl/depth_frame");
    let estimates = count("orl/scene_estimate");
    assert!(estimates >= 5 && estimates <= frames, "{recorded}");
    // The task, then the task again after the knocked grasp.
    assert!(count("orl/plan_request") >= 2, "{recorded}");
    assert!(count("orl/plan") >= 2, "{recorded}");

    let file = RecordingFile::open(path).unwrap();
    assert_eq!(file.raw::<DepthFrame>().unwrap().len() as u64, frames);
    let events = file.decoded::<ExecEvent>().unwrap();
    for kind in [
        ExecEventKind::Started,
        ExecEventKind::BackedOut,
        ExecEventKind::Finished,
    ] {
        assert!(events.iter().any(|(_, e)| e.kind == kind), "no {kind:?}");
    }
    let plans = file.decoded::<Plan>().unwrap();
    let requests = file.decoded::<PlanRequest>().unwrap();
    assert!(plans.iter().all(|(_, p)| {
        requests
            .iter()
            .any(|(_, r)| r.sequence == p.request_sequence)
    }));
    let scenes = file.decoded::<SceneEstimate>().unwrap();
    assert!(scenes.iter().all(|(t, s)| *t == s.capture_time_ns));
    assert!(scenes.iter().any(|(_, s)| !s.objects().is_empty()));
    let metadata = file.metadata("orl.run").unwrap().unwrap();
    assert_eq!(metadata["seed"], "1");
    for channel in &FOXGLOVE_CHANNELS {
        let schema: serde_json::Value = serde_json::from_str(channel.schema).unwrap();
        let messages = file.json(channel.topic).unwrap();
        assert!(!messages.is_empty(), "no {}", channel.topic);
        for (_, m) in &messages {
            for field in schema["required"].as_array().unwrap() {
                let field = field.as_str().unwrap();
                assert!(m.get(field).is_some(), "{} lacks {field}", channel.topic);
            }
        }
    }
    assert_eq!(file.json("/camera/depth").unwrap().len() as u64, frames);
    assert_eq!(
        file.json("/perception/scene").unwrap().len() as u64,
        estimates
    );
    let plan = &file.json("/planner/plan").unwrap()[0].1;
    assert!(
        plan["actions"][0]["waypoints"].as_array().unwrap().len() >= 2,
        "a joint path: {plan}"
    );
}

/// `orl replay FILE --into TARGET`, which must succeed; its summary line.
fn replayed(path: &Path, target: &str) -> String {
    let orl = crate::support::stack_binaries().join("orl");
    let out = std::process::Command::new(&orl)
        .current_dir(workspace_root())
        .args(["replay", &path.display().to_string(), "--into", target])
        .output()
        .expect("running orl replay");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "orl replay --into {target} failed:\n{stdout}\n{stderr}"
    );
    let line = stdout
        .lines()
        .find(|l| l.starts_with("replay of"))
        .unwrap_or_else(|| panic!("no summary:\n{stdout}"))
        .to_owned();
    eprintln!("{line}");
    line
}

/// `orl replay --into planner` gives every recorded request, after the estimate it was
/// answered from, to a fresh orl-planner and gets the recorded plans back: the task plan, the
/// re-plan after the knocked grasp, bit for bit.
fn check_replay_into_planner(path: &Path) {
    let line = replayed(path, "planner");
    let at = line
        .find(" recorded answer(s), ")
        .unwrap_or_else(|| panic!("{line}"));
    let recorded: u64 = line[..at].rsplit(' ').next().unwrap().parse().unwrap();
    // The first plan and the one after backing out of the knocked grasp, at least.
    assert!(recorded >= 2, "{line}");
    assert!(
        line.contains(&format!(" {recorded} recorded answer(s), {recorded} reproduced bit for bit, 0 different, 0 without an answer")),
        "{line}"
    );
}

/// `orl replay --into perception` reproduces the recorded estimates; what it cannot replay
/// it refuses by name.
fn check_replay_into_perception(path: &Path) {
    let orl = crate::support::stack_binaries().join("orl");
    let file = path.display().to_string();
    let line = replayed(path, "perception");
    let number = |after: &str| -> u64 {
        let at = line.find(after).unwrap_or_else(|| panic!("{line}"));
        line[..at]
            .rsplit(|c: char| !c.is_ascii_digit())
            .find(|w| !w.is_empty())
            .unwrap()
            .parse()
            .unwrap()
    };
    let recorded = number(" recorded scene estimate");
    assert!(recorded >= 5, "{line}");
    assert_eq!(number(" reproduced bit for bit"), recorded, "{line}");
    assert!(
        line.contains(" 0 different, 0 without an answer, 0 without"),
        "{line}"
    );
    let refused = std::process::Command::new(&orl)
        .args(["replay", &file, "--into", "executive"])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--into executive is not supported"));
    let missing = std::process::Command::new(&orl)
        .args(["replay", "no-such-run.mcap", "--into", "perception"])
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("no-such-run.mcap"));
}
