//! The supervisor against real child processes (`sh` scripts): start order and readiness,
//! restarts and their limit, which process died and how, clean and forced stops, readiness
//! timeouts, and children that follow the launcher when it dies.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use orl_launcher::{
    AfterExit, ExitDescription, Graph, ProcessFailure, Supervisor, SupervisorEvent,
};

fn graph(text: &str) -> Graph {
    Graph::parse(text, "test-graph.toml").unwrap_or_else(|e| panic!("{e}"))
}

fn values() -> BTreeMap<String, String> {
    [
        ("seed", "7"),
        ("namespace", "ns"),
        ("scenario", "s.toml"),
        ("backend", "sim"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v.to_owned()))
    .collect()
}

/// A `[[process]]` running `script` under sh.
fn sh(name: &str, script: &str, extra: &str) -> String {
    format!(
        "[[process]]\nname = \"{name}\"\nbinary = \"sh\"\nargs = [\"-c\", {script:?}]\n{extra}\n"
    )
}

const SERVE: &str = "echo starting; echo \"ready seed={seed}\" >&2; exec sleep 60";

fn alive(pid: u32) -> bool {
    // A zombie still answers kill(0); its state in /proc tells.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            !s.rsplit(')')
                .next()
                .unwrap_or("")
                .trim_start()
                .starts_with('Z')
        })
        .unwrap_or(false)
}

/// Polls until `until` holds for the events seen so far, or panics after `timeout`.
fn poll_until(
    sup: &mut Supervisor,
    timeout: Duration,
    mut until: impl FnMut(&[SupervisorEvent]) -> bool,
) -> Vec<SupervisorEvent> {
    let start = Instant::now();
    let mut events = Vec::new();
    while !until(&events) {
        assert!(
            start.elapsed() < timeout,
            "condition not met within {timeout:?}; events: {events:#?}"
        );
        events.extend(sup.poll(Duration::from_millis(20)));
    }
    events
}

#[test]
fn processes_start_in_order_once_ready_and_stop_in_reverse_on_sigterm() {
    let g = graph(&format!(
        "{}{}",
        sh("first", SERVE, ""),
        sh("second", SERVE, "")
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    let events = sup.wait_ready(Duration::from_secs(20)).unwrap();
    let order: Vec<String> = events
        .iter()
        .filter_map(|e| match e {
            SupervisorEvent::Started { process, .. } => Some(format!("start {process}")),
            SupervisorEvent::Ready { process, .. } => Some(format!("ready {process}")),
            _ => None,
        })
        .collect();
    assert_eq!(
        order,
        ["start first", "ready first", "start second", "ready second"]
    );
    // The placeholder reached the child, and its output was kept.
    assert!(
        sup.recent_lines("first")
            .contains(&"ready seed=7".to_owned())
    );
    assert!(sup.recent_lines("first").contains(&"starting".to_owned()));
    let pids = [sup.pid("first").unwrap(), sup.pid("second").unwrap()];
    assert!(pids.iter().all(|&p| alive(p)));

    let report = sup.stop();
    let stopped: Vec<&str> = report
        .processes
        .iter()
        .map(|p| p.process.as_str())
        .collect();
    assert_eq!(stopped, ["second", "first"]);
    for p in &report.processes {
        assert!(!p.killed, "{p:?}");
        assert_eq!(
            p.status,
            Some(ExitDescription::Signal {
                signal: libc::SIGTERM,
                core_dumped: false
            })
        );
    }
    assert!(pids.iter().all(|&p| !alive(p)));
}

#[test]
fn a_failing_process_is_restarted_up_to_its_limit_then_fails_the_run() {
    let g = graph(&sh(
        "flaky",
        "echo ready >&2; sleep 0.1; echo 'lost the device' >&2; exit 3",
        "restart = \"on-failure\"\nmax_restarts = 2\nbackoff_s = 0.05",
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    let events = poll_until(&mut sup, Duration::from_secs(20), |e| {
        e.iter().any(|e| matches!(e, SupervisorEvent::Failed(_)))
    });
    let exits: Vec<AfterExit> = events
        .iter()
        .filter_map(|e| match e {
            SupervisorEvent::Exited { status, next, .. } => {
                assert_eq!(*status, ExitDescription::Code(3));
                Some(*next)
            }
            _ => None,
        })
        .collect();
    assert_eq!(
        exits,
        [
            AfterExit::Restart {
                attempt: 1,
                after: Duration::from_millis(50)
            },
            AfterExit::Restart {
                attempt: 2,
                after: Duration::from_millis(100)
            },
            AfterExit::RunFails
        ]
    );
    let starts = events
        .iter()
        .filter(|e| matches!(e, SupervisorEvent::Started { .. }))
        .count();
    assert_eq!(starts, 3);
    let failure = sup.failure().unwrap().clone();
    assert!(matches!(
        failure,
        ProcessFailure::Died {
            restarts: 2,
            status: ExitDescription::Code(3),
            ..
        }
    ));
    let message = failure.to_string();
    assert!(
        message.starts_with("flaky died (exit code 3) after 2 restarts; its last lines:"),
        "{message}"
    );
    assert!(message.contains("lost the device"), "{message}");
    assert_eq!(sup.restarts("flaky"), Some(2));
}

#[test]
fn a_process_that_recovered_for_its_window_restarts_with_a_fresh_count() {
    // One restart allowed, but every run stays ready longer than the window: each death is a
    // recovered fault, never the final one.
    let g = graph(&sh(
        "recovering",
        "echo ready >&2; sleep 0.4; exit 3",
        "restart = \"on-failure\"\nmax_restarts = 1\nbackoff_s = 0.05\nrestart_window_s = 0.2",
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    let events = poll_until(&mut sup, Duration::from_secs(20), |e| {
        e.iter()
            .filter(|e| matches!(e, SupervisorEvent::Exited { .. }))
            .count()
            >= 4
            || e.iter().any(|e| matches!(e, SupervisorEvent::Failed(_)))
    });
    let exits: Vec<AfterExit> = events
        .iter()
        .filter_map(|e| match e {
            SupervisorEvent::Exited { next, .. } => Some(*next),
            _ => None,
        })
        .collect();
    let again = AfterExit::Restart {
        attempt: 1,
        after: Duration::from_millis(50),
    };
    assert_eq!(exits, [again; 4], "{events:#?}");
    assert!(sup.failure().is_none());
    sup.stop();

    // The same process with a window longer than its runs dies for good at its second death.
    let g = graph(&sh(
        "recovering",
        "echo ready >&2; sleep 0.4; exit 3",
        "restart = \"on-failure\"\nmax_restarts = 1\nbackoff_s = 0.05\nrestart_window_s = 30",
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    poll_until(&mut sup, Duration::from_secs(20), |e| {
        e.iter().any(|e| matches!(e, SupervisorEvent::Failed(_)))
    });
    assert!(matches!(
        sup.failure(),
        Some(ProcessFailure::Died { restarts: 1, .. })
    ));
}

/// The nice value the graph's `batch` process (nice 7) starts with, the weights applied or not.
fn batch_nice(applies: bool) -> Option<ExitDescription> {
    let g = graph(&format!(
        "{}{}",
        sh(
            "batch",
            "echo ready >&2; exit $(nice)",
            "nice = 7\nfails_run = false"
        ),
        sh("plain", SERVE, "")
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    sup.set_nice_applies(applies);
    let events = poll_until(&mut sup, Duration::from_secs(20), |e| {
        e.iter()
            .any(|e| matches!(e, SupervisorEvent::Exited { process, .. } if process == "batch"))
    });
    sup.stop();
    events.iter().find_map(|e| match e {
        SupervisorEvent::Exited { status, .. } => Some(*status),
        _ => None,
    })
}

#[test]
fn a_process_starts_with_the_nice_value_of_its_graph_where_sched_fifo_is_refused() {
    // Decided by the host: the weights apply exactly where SCHED_FIFO is refused.
    let g = graph(&sh("plain", SERVE, ""));
    let sup = Supervisor::new(&g, &values()).unwrap();
    assert_eq!(
        sup.nice_applies(),
        !orl_process::scheduling::fifo_permitted()
    );
    let launcher = orl_process::scheduling::thread_nice().unwrap();
    // A value, not an increment: 7, or the launcher's own where it already runs nicer.
    assert_eq!(
        batch_nice(true),
        Some(ExitDescription::Code(launcher.max(7)))
    );
    // With FIFO for the loops, batch work keeps the launcher's weight.
    assert_eq!(batch_nice(false), Some(ExitDescription::Code(launcher)));
    let refused = Graph::parse(&sh("batch", SERVE, "nice = -5"), "g.toml").unwrap_err();
    assert!(
        refused.to_string().contains("nice") && refused.to_string().contains("-5"),
        "{refused}"
    );
}

#[test]
fn the_launcher_names_the_process_that_was_killed() {
    let g = graph(&format!(
        "{}{}",
        sh("steady", SERVE, ""),
        sh("victim", SERVE, "")
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    sup.wait_ready(Duration::from_secs(20)).unwrap();
    let victim = sup.pid("victim").unwrap();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(victim as i32, libc::SIGKILL) };
    let events = poll_until(&mut sup, Duration::from_secs(10), |e| {
        e.iter().any(|e| matches!(e, SupervisorEvent::Failed(_)))
    });
    let failed = events
        .iter()
        .find_map(|e| match e {
            SupervisorEvent::Failed(f) => Some(f.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(failed.process(), "victim");
    assert!(
        failed
            .to_string()
            .starts_with("victim died (killed by SIGKILL)"),
        "{failed}"
    );
    assert!(!sup.all_ready());
    let report = sup.stop();
    // The steady one is stopped by SIGTERM; the victim was already gone.
    assert_eq!(report.processes[0].process, "victim");
    assert_eq!(report.processes[0].status, None);
    assert!(!report.processes[1].killed);
}

#[test]
fn a_process_that_ignores_sigterm_is_killed_after_the_grace_period() {
    let g = graph(&format!(
        "stop_grace_s = 0.3\n{}",
        sh(
            "stubborn",
            "trap '' TERM; echo ready >&2; while :; do sleep 0.05; done",
            ""
        )
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    sup.wait_ready(Duration::from_secs(20)).unwrap();
    let pid = sup.pid("stubborn").unwrap();
    let start = Instant::now();
    let report = sup.stop();
    let waited = start.elapsed();
    assert!(report.processes[0].killed);
    assert_eq!(
        report.processes[0].status,
        Some(ExitDescription::Signal {
            signal: libc::SIGKILL,
            core_dumped: false
        })
    );
    assert!(waited >= Duration::from_millis(300), "{waited:?}");
    assert!(!alive(pid));
}

#[test]
fn a_process_that_never_gets_ready_times_out_by_name() {
    let g = graph(&format!(
        "{}{}",
        sh(
            "mute",
            "echo 'waiting for a device' >&2; exec sleep 60",
            "ready_timeout_s = 0.4"
        ),
        sh("later", SERVE, "")
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    let pid = {
        sup.poll(Duration::ZERO);
        sup.pid("mute").unwrap()
    };
    let err = sup.wait_ready(Duration::from_secs(20)).unwrap_err();
    let message = err.to_string();
    assert!(
        message.starts_with("mute did not log its ready line (\"ready\") within 400ms"),
        "{message}"
    );
    assert!(message.contains("waiting for a device"), "{message}");
    // The hung process is killed; the one after it never started.
    poll_until(&mut sup, Duration::from_secs(5), |_| !alive(pid));
    assert_eq!(sup.pid("later"), None);
}

#[test]
fn a_process_that_may_die_leaves_the_run_going() {
    let g = graph(&format!(
        "{}{}",
        sh("optional", "echo ready >&2; exit 1", "fails_run = false"),
        sh("main", SERVE, "")
    ));
    let mut sup = Supervisor::new(&g, &values()).unwrap();
    let events = poll_until(&mut sup, Duration::from_secs(20), |e| {
        e.iter()
            .any(|e| matches!(e, SupervisorEvent::Exited { .. }))
            && e.iter()
                .any(|e| matches!(e, SupervisorEvent::Ready { process, .. } if process == "main"))
    });
    assert!(events.iter().any(|e| matches!(
        e,
        SupervisorEvent::Exited { process, next: AfterExit::Gone, .. } if process == "optional"
    )));
    assert!(sup.all_ready());
    assert!(sup.failure().is_none());
}

#[test]
fn a_missing_binary_is_refused_before_anything_starts() {
    let g = graph(&format!(
        "{}[[process]]\nname = \"ghost\"\nbinary = \"orl-no-such-binary\"\n",
        sh("first", SERVE, "")
    ));
    let err = match Supervisor::new(&g, &values()) {
        Ok(_) => panic!("a missing binary was accepted"),
        Err(e) => e,
    };
    let message = err.to_string();
    assert!(
        message.starts_with("ghost: binary \"orl-no-such-binary\" found neither next to"),
        "{message}"
    );
}

#[test]
fn children_are_stopped_when_the_thread_that_launched_them_dies() {
    // PR_SET_PDEATHSIG: the kernel sends SIGTERM when the launching thread goes, also when the
    // whole launcher is killed with SIGKILL. Here the thread ends without stopping anything.
    let g = graph(&sh("orphan", SERVE, ""));
    let pid = std::thread::spawn(move || {
        let mut sup = Supervisor::new(&g, &values()).unwrap();
        sup.wait_ready(Duration::from_secs(20)).unwrap();
        let pid = sup.pid("orphan").unwrap();
        // No stop, no drop: as if the launcher vanished.
        std::mem::forget(sup);
        pid
    })
    .join()
    .unwrap();
    let start = Instant::now();
    while alive(pid) {
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "the child outlived its launcher"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}
