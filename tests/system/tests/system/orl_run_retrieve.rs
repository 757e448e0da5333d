//! Issue 16's acceptance for Retrieve: `orl run scenarios/retrieve.toml --skill
//! models/retrieve-sweep` plans from perception (the cup of seed 1 lies past the home view's
//! border, so the camera surveys the table first), hands over to the skill, carries out its
//! sweeps with the arm closed loop (each from a fresh estimate), refines the pick and place
//! from what is seen after it, and reaches the goal on the back table, checked on perception's
//! final estimate; the arm never leaves its limits.

use std::time::{Duration, Instant};

use crate::support::{ArmMonitor, OrlRun, lane, namespace, take_report, wait_gone};

#[test]
fn orl_run_retrieve_surveys_sweeps_the_cup_within_reach_then_picks_and_places_it() {
    let _lane = lane();
    assert!(
        orl_test_support::onnxruntime(),
        "the planner runs the skill's ONNX models"
    );
    let ns = namespace("run_retrieve");
    let monitor = ArmMonitor::start(&ns);
    let start = Instant::now();
    let (mut run, report) = OrlRun::start_with_report(
        &ns,
        &[
            "scenarios/retrieve.toml",
            "--seed",
            "1",
            "--skill",
            "models/retrieve-sweep",
        ],
    );
    let status = run.wait(Duration::from_secs(500));
    let log = run.log();
    assert!(status.success(), "orl run failed ({status}):\n{log}");
    assert!(log.contains("the camera looks for it (survey)"), "{log}");
    assert!(log.contains("then the skill retrieve"), "{log}");
    assert!(log.contains("reached its effect"), "{log}");
    assert!(log.contains("goal (on cup goal_region): reached"), "{log}");
    let (text, r) = take_report(&report);
    let steps = r["skill_steps"].as_u64().unwrap();
    assert!((1..=10).contains(&steps), "{text}");
    assert!(r["surveys"].as_u64().unwrap() >= 1, "{text}");
    assert_eq!(r["refinements"].as_u64(), Some(1), "{text}");
    eprintln!(
        "orl run retrieve seed 1: {:.1} s, {steps} sweep(s)",
        start.elapsed().as_secs_f64()
    );
    monitor.record().assert_clean_run();
    let left = wait_gone(&ns, Duration::from_secs(5));
    assert!(left.is_empty(), "left running: {left:?}");
}
