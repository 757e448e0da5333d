//! Issue 16's acceptance for serving, the README's main job: `orl run scenarios/serving.toml
//! --skill models/edge-push --skill models/retrieve-sweep` plans from perception, pushes the
//! plate over the low table's side with EdgePush and sweeps the out-of-reach cup in with the
//! bar, each closed loop from fresh estimates, refines what follows each skill from what is
//! seen, and puts plate and cup on the high table, checked on perception's final estimate;
//! the arm never leaves its limits.

use std::time::{Duration, Instant};

use crate::support::{ArmMonitor, OrlRun, exclusive, namespace, take_report, wait_gone};

/// A seed that reached the goal in every ten-seed bench since 796e3b6 (docs/figures.md).
const SEED: &str = "3";

#[test]
fn orl_run_serving_pushes_the_plate_sweeps_the_cup_and_puts_both_on_the_high_table() {
    let _one_at_a_time = exclusive();
    assert!(
        orl_test_support::onnxruntime(),
        "the planner runs the skills' ONNX models"
    );
    let ns = namespace("run_serving");
    let monitor = ArmMonitor::start(&ns);
    let start = Instant::now();
    let (mut run, report) = OrlRun::start_with_report(
        &ns,
        &[
            "scenarios/serving.toml",
            "--seed",
            SEED,
            "--skill",
            "models/edge-push",
            "--skill",
            "models/retrieve-sweep",
        ],
    );
    let status = run.wait(Duration::from_secs(900));
    let log = run.log();
    assert!(status.success(), "orl run failed ({status}):\n{log}");
    for skill in ["edgepush", "retrieve"] {
        assert!(
            log.contains(&format!("the skill {skill} reached its effect")),
            "{skill}:\n{log}"
        );
    }
    for fact in ["(on plate high_table)", "(on cup high_table)"] {
        assert!(
            log.contains(&format!("goal {fact}: reached")),
            "{fact}:\n{log}"
        );
    }
    let (text, r) = take_report(&report);
    assert!(r["failure"].is_null(), "{text}");
    assert!(r["skill_steps"].as_u64().unwrap() >= 2, "{text}");
    assert!(r["refinements"].as_u64().unwrap() >= 2, "{text}");
    assert!(r["first_plan_s"].as_f64().is_some(), "{text}");
    eprintln!(
        "orl run serving seed {SEED}: {:.1} s, {} skill step(s)",
        start.elapsed().as_secs_f64(),
        r["skill_steps"]
    );
    monitor.record().assert_clean_run();
    let left = wait_gone(&ns, Duration::from_secs(5));
    assert!(left.is_empty(), "left running: {left:?}");
}
