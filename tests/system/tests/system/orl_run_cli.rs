//! `orl run` itself, on small graphs of orl-sim and fixture processes: the heartbeat and the
//! plan request it publishes, the process it names when one dies, a clean stop on SIGTERM, and
//! bad input refused before anything starts.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::support::{OrlRun, binaries, lane, namespace, wait_gone, workspace_root};
use orl_messages::Ipc;
use orl_messages::services::{LAUNCHER_HEARTBEAT, PLAN_REQUEST};

const SIM: [(&str, &str); 2] = [("orl", "orl"), ("orl-sim-server", "orl-sim")];

const SIM_PROCESS: &str = r#"
[[process]]
name = "orl-sim"
binary = "orl-sim"
args = ["--scenario", "{scenario}", "--seed", "{seed}", "--namespace", "{namespace}"]
publishes = ["orl/sim/robot_state"]
ready = "serving"
"#;

/// Writes a graph file for one test.
fn graph_file(ns: &str, text: &str) -> PathBuf {
    let path = std::env::temp_dir().join(format!("{ns}_graph.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn orl_run_beats_at_20_hz_and_requests_the_scenario_goal() {
    let _lane = lane();
    binaries(&SIM);
    let ns = namespace("cli_heartbeat");
    let graph = graph_file(&ns, SIM_PROCESS);
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let ipc = Ipc::builder("orltest-cli").namespace(&ns).open().unwrap();
    let beats = ipc.subscriber(&LAUNCHER_HEARTBEAT).unwrap();
    let requests = ipc.subscriber(&PLAN_REQUEST).unwrap();
    let mut run = OrlRun::start_built(
        &ns,
        &[
            "scenarios/serving.toml",
            "--seed",
            "5",
            "--graph",
            graph.to_str().unwrap(),
            "--timeout",
            "6",
            "--time-limit",
            "42",
        ],
    );
    run.wait_for_log("asked for a plan", Duration::from_secs(60));
    let request = requests
        .wait_for_sample(Duration::from_secs(5))
        .unwrap()
        .expect("a plan request");
    assert_eq!(request.scenario, "serving");
    assert_eq!(request.seed, 5);
    assert_eq!(request.time_limit_s, 42.0);
    let goals: Vec<&str> = request.goals().iter().map(|g| g.as_str()).collect();
    assert_eq!(goals, ["(on plate high_table)", "(on cup high_table)"]);

    // Two seconds of heartbeats: 20 Hz, never a gap of the executive's 200 ms deadline.
    let _ = beats.latest().unwrap();
    let start = Instant::now();
    let mut first: Option<(u64, u64)> = None;
    let mut last = (0u64, 0u64);
    let mut widest_gap_ns = 0u64;
    while start.elapsed() < Duration::from_secs(2) {
        while let Some(b) = beats.receive().unwrap() {
            assert_eq!(b.pid, run.pid());
            assert_eq!(b.process, "orl-run");
            if first.is_some() {
                widest_gap_ns = widest_gap_ns.max(b.time_ns - last.1);
            }
            first.get_or_insert((b.sequence, b.time_ns));
            last = (b.sequence, b.time_ns);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let (seq0, t0) = first.expect("heartbeats");
    let rate = (last.0 - seq0) as f64 / ((last.1 - t0) as f64 * 1e-9);
    eprintln!(
        "heartbeat: {rate:.1} Hz, widest gap {:.1} ms",
        widest_gap_ns as f64 * 1e-6
    );
    assert!((17.0..=21.0).contains(&rate), "{rate} Hz");
    assert!(widest_gap_ns < 200_000_000, "{widest_gap_ns} ns");

    // Nobody plans here: the run times out, says while doing what, and stops orl-sim.
    let status = run.wait(Duration::from_secs(30));
    let log = run.log();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(
        log.contains("error: the run timed out after 6 s while waiting for the plan"),
        "{log}"
    );
    assert!(
        log.contains("orl-sim | ") && log.contains("stopped after"),
        "{log}"
    );
    assert!(wait_gone(&ns, Duration::from_secs(5)).is_empty());
    let _ = std::fs::remove_file(graph);
}

#[test]
fn orl_run_names_the_process_that_died_and_stops_the_others() {
    let _lane = lane();
    binaries(&SIM);
    let ns = namespace("cli_died");
    let graph = graph_file(
        &ns,
        &format!(
            "{SIM_PROCESS}\n[[process]]\nname = \"fixture\"\nbinary = \"sh\"\n\
             args = [\"-c\", \"echo ready >&2; sleep 0.5; echo 'fixture gave up' >&2; exit 3\"]\n"
        ),
    );
    let mut run = OrlRun::start_built(
        &ns,
        &[
            "scenarios/pick-place.toml",
            "--graph",
            graph.to_str().unwrap(),
        ],
    );
    let status = run.wait(Duration::from_secs(60));
    let log = run.log();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(log.contains("error: fixture died (exit code 3)"), "{log}");
    assert!(log.contains("fixture gave up"), "{log}");
    // orl-sim was stopped by SIGTERM and said goodbye.
    assert!(log.contains("stopped after"), "{log}");
    assert!(wait_gone(&ns, Duration::from_secs(5)).is_empty());
    let _ = std::fs::remove_file(graph);
}

#[test]
fn sigterm_stops_the_graph_cleanly() {
    let _lane = lane();
    binaries(&SIM);
    let ns = namespace("cli_sigterm");
    let graph = graph_file(&ns, SIM_PROCESS);
    let mut run = OrlRun::start_built(
        &ns,
        &[
            "scenarios/pick-place.toml",
            "--graph",
            graph.to_str().unwrap(),
        ],
    );
    run.wait_for_log("asked for a plan", Duration::from_secs(60));
    let sim = run.child_pid("orl-sim").unwrap();
    run.signal(libc::SIGTERM);
    let status = run.wait(Duration::from_secs(20));
    let log = run.log();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(
        log.contains("interrupted (SIGINT/SIGTERM) while waiting for the plan"),
        "{log}"
    );
    assert!(log.contains("stopped after"), "{log}");
    assert!(!log.contains("had to be killed"), "{log}");
    assert!(wait_gone(&ns, Duration::from_secs(5)).is_empty());
    assert!(!std::path::Path::new(&format!("/proc/{sim}")).exists());
    let _ = std::fs::remove_file(graph);
}

#[test]
fn bad_input_is_refused_before_anything_starts() {
    let _lane = lane();
    let bin = binaries(&[("orl", "orl")]).join("orl");
    let ns = namespace("cli_bad");
    let graph = graph_file(
        &ns,
        "[[process]]\nname = \"x\"\nbinary = \"sh\"\npublishes = [\"orl/plans\"]\n",
    );
    let run = |args: &[&str]| {
        let out = std::process::Command::new(&bin)
            .current_dir(workspace_root())
            .arg("run")
            .args(args)
            .args(["--namespace", &ns])
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, err) = run(&[
        "scenarios/pick-place.toml",
        "--graph",
        graph.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "{}:4: process[0] (x).publishes[0]: unknown topic \"orl/plans\"",
            graph.display()
        )),
        "{err}"
    );
    let (code, err) = run(&["scenarios/no-such.toml"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("scenarios/no-such.toml: cannot read scenario file"),
        "{err}"
    );
    let (code, err) = run(&["scenarios/pick-place.toml", "--time-limit", "0"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("--time-limit 0 must be a positive number"),
        "{err}"
    );
    let (code, err) = run(&["scenarios/edge-push.toml", "--skill", "models/no-such"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("--skill models/no-such: no skill.toml in that folder"),
        "{err}"
    );
    let missing = graph_file(
        &ns,
        "[[process]]\nname = \"ghost\"\nbinary = \"orl-ghost\"\n",
    );
    let (code, err) = run(&[
        "scenarios/pick-place.toml",
        "--graph",
        missing.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("ghost: binary \"orl-ghost\" found neither next to"),
        "{err}"
    );
    let _ = std::fs::remove_file(graph);
}
