//! Issue 16's acceptance for EdgePush: `orl run scenarios/edge-push.toml --skill
//! models/edge-push` plans from perception, hands over to the skill, carries out its pushes
//! with the arm closed loop (each from a fresh estimate), refines the pick and place from what
//! is seen after it, and reaches the goal, checked on perception's final estimate; the arm
//! never leaves its limits.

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
