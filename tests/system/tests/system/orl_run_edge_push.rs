//! Issue 16's acceptance for EdgePush: `orl run scenarios/edge-push.toml --skill
//! models/edge-push` plans from perception, hands over to the skill, carries out its pushes
//! with the arm closed loop (each from a fresh estimate), refines the pick and place from what
//! is seen after it, and reaches the goal, checked on perception's final estimate; the arm
//! never leaves its limits. The heuristic baseline runs through the same processes.

use std::time::{Duration, Instant};

use crate::support::{ArmMonitor, OrlRun, exclusive, namespace, take_report, wait_gone};

#[test]
fn orl_run_edge_push_pushes_the_plate_over_the_side_then_picks_and_places_it() {
    let _one_at_a_time = exclusive();
    assert!(
        orl_test_support::onnxruntime(),
        "the planner runs the skill's ONNX models"
    );
    let ns = namespace("run_edge_push");
    let monitor = ArmMonitor::start(&ns);
    let start = Instant::now();
    let (mut run, report) = OrlRun::start_with_report(
        &ns,
        &[
            "scenarios/edge-push.toml",
            "--seed",
            "3",
            "--skill",
            "models/edge-push",
        ],
    );
    let status = run.wait(Duration::from_secs(400));
    let log = run.log();
    assert!(status.success(), "orl run failed ({status}):\n{log}");
    assert!(log.contains("then the skill edgepush"), "{log}");
    assert!(log.contains("reached its effect"), "{log}");
    assert!(log.contains("goal (on plate high_table): reached"), "{log}");
    let (text, r) = take_report(&report);
    let steps = r["skill_steps"].as_u64().unwrap();
    assert!((1..=20).contains(&steps), "{text}");
    assert_eq!(r["refinements"].as_u64(), Some(1), "{text}");
    eprintln!(
        "orl run edge-push seed 3: {:.1} s, {steps} push(es)",
        start.elapsed().as_secs_f64()
    );
    monitor.record().assert_clean_run();
    let left = wait_gone(&ns, Duration::from_secs(5));
    assert!(left.is_empty(), "left running: {left:?}");
}

/// The heuristic baseline through the same processes (issue 18): `--method hb` plans pushes
/// toward the plate's nearest side with their effects assumed, and the stack carries each
/// planned push out once and the rest of the plan as planned, with no policy and no look in
/// between. Seed 3 is one HB plans (2 pushes) and whose pushes leave the plate where HB
/// assumed it closely enough for the planned pick.
#[test]
fn orl_run_hb_carries_its_planned_pushes_out_and_the_rest_of_its_plan_as_planned() {
    let _one_at_a_time = exclusive();
    assert!(
        orl_test_support::onnxruntime(),
        "the planner opens the skill's bundle through ONNX Runtime"
    );
    let ns = namespace("run_hb_edge_push");
    let monitor = ArmMonitor::start(&ns);
    let (mut run, report) = OrlRun::start_with_report(
        &ns,
        &[
            "scenarios/edge-push.toml",
            "--seed",
            "3",
            "--skill",
            "models/edge-push",
            "--method",
            "hb",
        ],
    );
    let status = run.wait(Duration::from_secs(400));
    let log = run.log();
    assert!(status.success(), "orl run failed ({status}):\n{log}");
    assert!(
        log.contains("hb does not observe a skill's effect"),
        "{log}"
    );
    assert!(log.contains("goal (on plate high_table): reached"), "{log}");
    let (text, r) = take_report(&report);
    assert_eq!(r["method"].as_str(), Some("hb"), "{text}");
    // One step per planned push, each taken as done after it: two of each.
    let pushes = log.matches("then the skill edgepush").count();
    assert!(pushes >= 2, "{log}");
    assert_eq!(r["skill_steps"].as_u64(), Some(2), "{text}");
    assert_eq!(r["grasp_replans"].as_u64(), Some(0), "{text}");
    monitor.record().assert_clean_run();
    let left = wait_gone(&ns, Duration::from_secs(5));
    assert!(left.is_empty(), "left running: {left:?}");
}
