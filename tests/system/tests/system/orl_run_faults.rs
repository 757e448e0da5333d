//! Faults during motion: each process of a pick-place run killed with -9 while the arm moves.
//! The arm must stop within its limits (orl-sim's own state stream, read by a monitor), the
//! launcher must name the process that died (or restart it per processes/sim.toml), and the
//! next `orl run` in the same namespace must work without any manual clean-up.

use std::time::{Duration, Instant};

use crate::support::{ArmMonitor, ArmRecord, OrlRun, clean_up, lane, namespace, wait_gone};

const SCENARIO: [&str; 3] = ["scenarios/pick-place.toml", "--seed", "1"];
/// Faster than this the arm is in a motion of the plan, rad/s.
const MOVING: f64 = 0.05;

/// Starts a run and waits until the arm moves under its plan.
fn run_until_moving(ns: &str) -> (OrlRun, ArmMonitor) {
    let monitor = ArmMonitor::start(ns);
    let mut run = OrlRun::start(ns, &SCENARIO);
    run.wait_for_log("executive: ActionStarted", Duration::from_secs(240));
    assert!(
        monitor.wait_moving(MOVING, Duration::from_secs(60)),
        "the arm never moved faster than {MOVING} rad/s:\n{}",
        run.log()
    );
    (run, monitor)
}

fn assert_within_limits(what: &str, arm: &ArmRecord, reflex_allowed: bool) {
    assert!(arm.position_violation.is_none(), "{what}: {arm:?}");
    assert!(arm.peak_speed_ratio <= 1.0, "{what}: {arm:?}");
    if !reflex_allowed {
        assert!(arm.reflex.is_none(), "{what}: {arm:?}");
    }
}

fn kill_9(pid: u32) {
    // SAFETY: kill(2) on a process of this test's own run.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
}

/// A process whose death ends the run: the launcher names it and exits non-zero.
fn fatal_death(ns: &str, victim: &str) -> ArmRecord {
    let (mut run, monitor) = run_until_moving(ns);
    let pid = run.child_pid(victim).expect("the launcher logged the pid");
    kill_9(pid);
    let killed = Instant::now();
    let status = run.wait(Duration::from_secs(60));
    let log = run.log();
    assert_eq!(status.code(), Some(1), "{victim}: {log}");
    assert!(
        log.contains(&format!("{victim} died (killed by SIGKILL)")),
        "{victim}: the launcher did not name it:\n{log}"
    );
    eprintln!(
        "kill -9 {victim}: orl run exited 1 after {:.2} s",
        killed.elapsed().as_secs_f64()
    );
    let left = wait_gone(ns, Duration::from_secs(15));
    assert!(left.is_empty(), "{victim}: left running: {left:?}");
    monitor.record()
}

/// The restartable processes, each killed in turn while the arm moves: the launcher restarts
/// each and the run still reaches its goal. One run for all of them (a run each had cost CI
/// two more minutes of pick-place): each kill waits for the restart before the next, and for
/// the arm to move again, so every death falls in a motion.
fn survived_deaths(ns: &str, victims: &[&str]) {
    let (mut run, monitor) = run_until_moving(ns);
    for victim in victims {
        assert!(
            monitor.wait_moving(MOVING, Duration::from_secs(60)),
            "{victim}: the arm no longer moved:\n{}",
            run.log()
        );
        let pid = run.child_pid(victim).expect("the launcher logged the pid");
        kill_9(pid);
        run.wait_for_log(
            &format!("{victim} died (killed by SIGKILL); restart 1 of"),
            Duration::from_secs(30),
        );
        eprintln!("kill -9 {victim}: restarted");
    }
    let status = run.wait(Duration::from_secs(300));
    let log = run.log();
    assert!(
        status.success(),
        "{victims:?}: the run did not recover ({status}):\n{log}"
    );
    assert_within_limits("restarted processes", &monitor.record(), false);
    let left = wait_gone(ns, Duration::from_secs(15));
    assert!(left.is_empty(), "left running: {left:?}");
}

#[test]
fn kill_9_of_any_process_during_motion_stops_the_arm_and_the_next_run_works() {
    let _lane = lane();
    // One namespace for every run: each must start over what the previous kill left behind.
    let ns = namespace("faults");

    // orl-sim: the world itself is gone; the launcher names it.
    let arm = fatal_death(&ns, "orl-sim");
    assert_within_limits("orl-sim", &arm, false);

    // orl-executive: nothing commands the arm any more; orl-sim holds it as a Panda does when
    // its controller falls silent (at speed through its reflex), and it comes to rest.
    {
        let (mut run, monitor) = run_until_moving(&ns);
        let pid = run.child_pid("orl-executive").unwrap();
        kill_9(pid);
        let rest = monitor.wait_rest(Duration::from_secs(2));
        assert!(
            rest.is_some(),
            "the arm did not stop: {:?}",
            monitor.record()
        );
        eprintln!(
            "kill -9 orl-executive: arm at rest after {:?}",
            rest.unwrap()
        );
        let status = run.wait(Duration::from_secs(60));
        let log = run.log();
        assert_eq!(status.code(), Some(1), "{log}");
        assert!(
            log.contains("orl-executive died (killed by SIGKILL)"),
            "{log}"
        );
        assert_within_limits("orl-executive", &monitor.record(), true);
        assert!(wait_gone(&ns, Duration::from_secs(15)).is_empty());
    }

    // The launcher itself: every child is told to stop (SIGTERM on the launcher's death), the
    // executive brings the arm to rest, nothing of the run is left behind.
    {
        let (run, monitor) = run_until_moving(&ns);
        run.signal(libc::SIGKILL);
        let left = wait_gone(&ns, Duration::from_secs(15));
        assert!(left.is_empty(), "orphans of a killed launcher: {left:?}");
        assert_within_limits("orl run", &monitor.record(), false);
        drop(run);
    }

    // And after all of that, in the same namespace, a whole run reaches its goal although
    // each restartable process dies during its motions: the launcher restarts them.
    survived_deaths(&ns, &["orl-camera", "orl-perception", "orl-planner"]);
    clean_up(&ns);
}

#[test]
fn a_hung_launcher_lets_the_executive_stop_the_arm() {
    let _lane = lane();
    let ns = namespace("hung_launcher");
    let (mut run, monitor) = run_until_moving(&ns);
    // SIGSTOP: the launcher and its heartbeat freeze, its children live on.
    run.signal(libc::SIGSTOP);
    let rest = monitor.wait_rest(Duration::from_secs(2));
    // And it stays there (not a pause between two motions).
    std::thread::sleep(Duration::from_secs(1));
    let arm = monitor.record();
    run.signal(libc::SIGCONT);
    assert!(
        arm.last_speed <= crate::support::REST_SPEED,
        "the arm moved on: {arm:?}"
    );
    assert!(
        rest.is_some(),
        "the executive did not stop the arm: {arm:?}"
    );
    eprintln!("launcher stopped: arm at rest after {:?}", rest.unwrap());
    assert_within_limits("hung launcher", &arm, false);
    // Back, the launcher learns of the watchdog and fails the run.
    let status = run.wait(Duration::from_secs(60));
    let log = run.log();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(log.contains("watchdog"), "{log}");
}
