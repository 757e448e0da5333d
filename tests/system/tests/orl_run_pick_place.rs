//! Issue 5's acceptance: `orl run scenarios/pick-place.toml --seed 1` on a bare machine (the
//! sim graph starts orl-sim itself) plans from perception's estimate, executes and reaches the
//! goal through every process, checked against perception's final estimate; the arm never
//! leaves its limits.

mod support;

use std::time::{Duration, Instant};

use support::{ArmMonitor, OrlRun, exclusive, namespace, wait_gone};

#[test]
fn orl_run_pick_place_reaches_the_goal_through_every_process() {
    let _one_at_a_time = exclusive();
    let ns = namespace("run_pick_place");
    let monitor = ArmMonitor::start(&ns);
    let start = Instant::now();
    let mut run = OrlRun::start(&ns, &["scenarios/pick-place.toml", "--seed", "1"]);
    let status = run.wait(Duration::from_secs(300));
    let log = run.log();
    assert!(status.success(), "orl run failed ({status}):\n{log}");
    assert!(log.contains("goal (on cup high_table): reached"), "{log}");
    eprintln!(
        "orl run pick-place seed 1: {:.1} s",
        start.elapsed().as_secs_f64()
    );
    let arm = monitor.record();
    assert!(arm.samples > 1000, "{arm:?}");
    // Within its limits, no reflex, at rest at the end.
    arm.assert_clean_run();
    // Every process of the run stopped with it.
    let left = wait_gone(&ns, Duration::from_secs(5));
    assert!(left.is_empty(), "left running: {left:?}");
}
