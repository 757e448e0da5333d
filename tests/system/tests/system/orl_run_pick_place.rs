//! Issue 5's acceptance with issue 15's grasp recovery: `orl run scenarios/pick-place.toml
//! --seed 1` on a bare machine (the sim graph starts orl-sim itself) plans from perception's
//! estimate, executes and reaches the goal through every process, checked against
//! perception's final estimate; the arm never leaves its limits. orl-sim knocks the cup from
//! between the fingers as the first grasp starts (its fault injection), so the run also shows
//! the recovery: the executive backs out along the approach, the run plans again from what
//! perception sees, and the second grasp holds.

use std::path::Path;
use std::time::{Duration, Instant};

use crate::support::{ArmMonitor, OrlRun, exclusive, namespace, wait_gone, workspace_root};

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
    let _one_at_a_time = exclusive();
    let ns = namespace("run_pick_place");
    let dir = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "pick_place");
    let graph = knocking_graph(&dir);
    let report = dir.join("report.json");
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
}
