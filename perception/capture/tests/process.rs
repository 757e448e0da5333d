//! The real orl-camera binary against the real orl-sim, each a child process, in a namespace
//! of their own: frames come on orl/depth_frame with increasing sequences and the camera pose
//! of the arm at capture, and SIGTERM ends both with exit code 0; injected faults show in the
//! stream and in the summary at stop.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use orl_capture::{camera_pose, pose_message};
use orl_messages::services::{DEPTH_FRAME, ROBOT_STATE};
use orl_messages::{Ipc, Pose, RobotState};
use orl_robot_model::{HOME, Panda};
use orl_test_support::{ChildProcess, binaries};

/// orl-sim, from beside this test's profile folder (`scripts/test-all` builds every binary
/// first), built there with this test's profile when missing, so that it speaks the
/// `orl-messages` this test was built with.
fn orl_sim() -> PathBuf {
    binaries(&[("orl-sim-server", "orl-sim")]).join("orl-sim")
}

/// Starts `program` and waits for `ready` in its log.
fn spawn(name: &str, namespace: &str, program: &Path, args: &[&str], ready: &str) -> ChildProcess {
    let mut process = ChildProcess::spawn(name, namespace, program, args);
    process.wait_for_log(ready, Duration::from_secs(30));
    process
}

fn namespace(test: &str) -> String {
    orl_test_support::namespace(&format!("camera_{test}"))
}

fn start_sim(namespace: &str) -> ChildProcess {
    let scenario = orl_test_support::scenario("pick-place");
    spawn(
        "orl-sim",
        namespace,
        &orl_sim(),
        &[
            "--scenario",
            scenario.to_str().unwrap(),
            "--namespace",
            namespace,
        ],
        "serving",
    )
}

/// The machine running tests is shared with builds: silence and age limits get slack.
const SLACK: [&str; 4] = ["--silence-ms", "3000", "--max-frame-age-ms", "1000"];

fn start_camera(namespace: &str, extra: &[&str]) -> ChildProcess {
    let mut args = vec!["--namespace", namespace];
    args.extend(SLACK);
    args.extend(extra);
    spawn(
        "orl-camera",
        namespace,
        Path::new(env!("CARGO_BIN_EXE_orl-camera")),
        &args,
        "ready",
    )
}

/// What a test saw of one frame.
struct Seen {
    pose: Pose,
    sequence: u64,
    /// Time from capture to receipt, ns.
    age_ns: u64,
}

/// Receives `n` frames; checks their size and increasing sequences; returns their poses.
fn receive_frames(namespace: &str, n: usize) -> Vec<Pose> {
    receive(namespace, n).into_iter().map(|s| s.pose).collect()
}

/// Receives `n` frames, checked as [`receive_frames`] does.
fn receive(namespace: &str, n: usize) -> Vec<Seen> {
    let ipc = Ipc::builder("orl-camera-test")
        .namespace(namespace)
        .open()
        .unwrap();
    let frames = ipc.subscriber(&DEPTH_FRAME).unwrap();
    let mut poses = Vec::new();
    let mut last: Option<u64> = None;
    let start = Instant::now();
    while poses.len() < n {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{} of {n} frames in 30 s",
            poses.len()
        );
        let Some(sample) = frames.wait_for_sample(Duration::from_millis(500)).unwrap() else {
            continue;
        };
        let f = sample.payload();
        assert!(
            last.is_none_or(|l| f.sequence > l),
            "sequence {} after {last:?}",
            f.sequence
        );
        last = Some(f.sequence);
        assert_eq!((f.width(), f.height()), (848, 480));
        let seen = f.pixels().iter().filter(|&&d| d != 0).count();
        assert!(seen > f.pixels().len() / 2, "only {seen} pixels with depth");
        assert!(f.camera_pose.is_valid(1e-9), "{:?}", f.camera_pose);
        poses.push(Seen {
            pose: f.camera_pose,
            sequence: f.sequence,
            age_ns: orl_messages::clock::monotonic_ns().saturating_sub(f.time_ns),
        });
    }
    poses
}

fn assert_pose_near(got: &Pose, want: &Pose, tolerance: f64) {
    let dp = (0..3)
        .map(|i| (got.position[i] - want.position[i]).abs())
        .fold(0.0, f64::max);
    let dot: f64 = (0..4)
        .map(|i| got.orientation_xyzw[i] * want.orientation_xyzw[i])
        .sum();
    assert!(
        dp < tolerance && dot.abs() > 1.0 - tolerance,
        "{got:?} vs {want:?}"
    );
}

fn mount() -> nalgebra::Isometry3<f64> {
    orl_scenario::Scenario::load(orl_test_support::scenario("pick-place"))
        .unwrap()
        .camera
        .mount
        .isometry()
}

#[test]
fn frames_from_orl_sim_are_republished_with_the_simulator_pose() {
    let ns = namespace("sim_pose");
    let mut sim = start_sim(&ns);
    let mut camera = start_camera(&ns, &[]);
    let poses = receive_frames(&ns, 10);
    // The arm rests at home: the simulator's camera is where FK and the mount put it.
    let want = pose_message(&camera_pose(&Panda::new(), &HOME, &mount()));
    for p in &poses {
        assert_pose_near(p, &want, 1e-9);
    }
    let status = camera
        .terminate(Duration::from_secs(10))
        .expect("orl-camera stops on SIGTERM");
    assert!(status.success(), "orl-camera: {status}\n{}", camera.log());
    let status = sim
        .terminate(Duration::from_secs(10))
        .expect("orl-sim stops on SIGTERM");
    assert!(status.success(), "orl-sim: {status}");
}

#[test]
fn measured_poses_come_from_the_arm_state_nearest_each_capture() {
    let ns = namespace("measured_pose");
    let mut sim = start_sim(&ns);
    // The executive's part: arm states at 1 kHz, here with joint 1 turned away from where the
    // simulated arm is, so a frame posed by the simulator would show.
    let mut q = HOME;
    q[0] = 0.5;
    let stop = Arc::new(AtomicBool::new(false));
    let states = {
        let (stop, ns) = (Arc::clone(&stop), ns.clone());
        std::thread::spawn(move || {
            let ipc = Ipc::builder("orl-camera-test-states")
                .namespace(&ns)
                .open()
                .unwrap();
            let publisher = ipc.publisher(&ROBOT_STATE).unwrap();
            let mut sequence = 0;
            while !stop.load(Ordering::Relaxed) {
                sequence += 1;
                let state = RobotState {
                    time_ns: orl_messages::clock::monotonic_ns(),
                    sequence,
                    q,
                    ..Default::default()
                };
                publisher.send_copy(state).unwrap();
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let scenario = orl_test_support::scenario("pick-place");
    let mut camera = start_camera(
        &ns,
        &[
            "--pose-source",
            "measured",
            "--scenario",
            scenario.to_str().unwrap(),
        ],
    );
    let poses = receive_frames(&ns, 5);
    let want = pose_message(&camera_pose(&Panda::new(), &q, &mount()));
    for p in &poses {
        assert_pose_near(p, &want, 1e-9);
    }
    // The simulator goes away: the camera falls silent, which is an error.
    sim.terminate(Duration::from_secs(10));
    let status = camera
        .wait_exit(Duration::from_secs(15))
        .expect("orl-camera exits when its camera falls silent");
    assert_eq!(status.code(), Some(1), "{}", camera.log());
    let log = camera.log();
    assert!(log.contains("camera silent"), "{log}");
    stop.store(true, Ordering::Relaxed);
    states.join().unwrap();
}

#[test]
fn a_missing_simulator_or_backend_is_a_clear_error() {
    let ns = namespace("errors");
    let camera = Path::new(env!("CARGO_BIN_EXE_orl-camera"));
    let run = |args: &[&str]| {
        let out = Command::new(camera)
            .args(["--namespace", &ns])
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, log) = run(&["--connect-timeout", "1"]);
    assert_eq!(code, Some(1), "{log}");
    assert!(log.contains("no depth frame from orl-sim"), "{log}");
    let (code, log) = run(&[
        "--backend",
        "hardware",
        "--scenario",
        orl_test_support::scenario("pick-place").to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{log}");
    assert!(log.contains("built without the RealSense backend"), "{log}");
    let (code, log) = run(&["--fps", "5"]);
    assert_eq!(code, Some(2), "{log}");
    assert!(log.contains("misses the 100 ms deadline"), "{log}");
    let _ = orl_messages::ipc::cleanup_dead_nodes(iceoryx2::prelude::Config::global_config());
}

/// The count before `what` in the summary line `stopped: ...` of `log`.
fn summary_count(log: &str, what: &str) -> u64 {
    let line = log
        .lines()
        .find(|l| l.contains("stopped: "))
        .unwrap_or_else(|| panic!("no summary line in\n{log}"));
    let at = line
        .find(what)
        .unwrap_or_else(|| panic!("no {what:?} in {line:?}"));
    line[..at]
        .split_whitespace()
        .next_back()
        .and_then(|n| n.trim_start_matches('(').parse().ok())
        .unwrap_or_else(|| panic!("no count before {what:?} in {line:?}"))
}

#[test]
fn injected_faults_show_in_the_stream_and_the_summary() {
    let ns = namespace("faults");
    let mut sim = start_sim(&ns);
    let delay_ms = 150;
    let mut camera = start_camera(
        &ns,
        &[
            "--drop-frames",
            "0.5",
            "--delay-frames-ms",
            &delay_ms.to_string(),
            "--depth-noise-bursts",
            "0.01,1,0.5",
            "--fault-seed",
            "3",
        ],
    );
    let log = camera.log();
    assert!(
        log.contains(
            "fault injection: each frame dropped with probability 0.5; frames published 150 ms late"
        ),
        "{log}"
    );
    // 40 frames of the 30 fps stream, about half dropped: some 3 s, past the first bursts.
    let seen = receive(&ns, 40);
    for s in &seen {
        assert!(
            s.age_ns >= delay_ms * 1_000_000,
            "frame {} came {:.1} ms after capture, sooner than its delay",
            s.sequence,
            s.age_ns as f64 * 1e-6
        );
    }
    let skipped_over: u64 = seen
        .windows(2)
        .map(|w| w[1].sequence - w[0].sequence - 1)
        .sum();
    assert!(skipped_over > 0, "no frame of orl-sim's stream is missing");
    let status = camera
        .terminate(Duration::from_secs(10))
        .expect("orl-camera stops on SIGTERM");
    assert!(status.success(), "orl-camera: {status}\n{}", camera.log());
    let log = camera.log();
    let count = |what| summary_count(&log, what);
    let (dropped, delayed, published) = (
        count("dropped"),
        count("delayed"),
        count("frames published"),
    );
    // Every frame that passed the other checks was dropped or queued; with P = 0.5 over some
    // 80 frames the share dropped lies within 0.3 and 0.7 (over 3.5 standard deviations).
    let share = dropped as f64 / (dropped + delayed) as f64;
    assert!(
        (0.3..=0.7).contains(&share),
        "{dropped} dropped of {}: {log}",
        dropped + delayed
    );
    assert!(
        published >= seen.len() as u64 && published <= delayed,
        "{log}"
    );
    assert_eq!(count("lost to a full delay queue"), 0, "{log}");
    // Each delayed frame is published, too old when due, or still queued at stop ("too old"
    // also counts frames stale at capture, never queued).
    let unsent = count("still queued at stop");
    assert!(
        published + unsent <= delayed && delayed <= published + count("too old") + unsent,
        "{log}"
    );
    assert!(count("noised") > 0, "{log}");
    let status = sim
        .terminate(Duration::from_secs(10))
        .expect("orl-sim stops on SIGTERM");
    assert!(status.success(), "orl-sim: {status}");
}

#[test]
fn bad_fault_values_are_refused_naming_the_option_and_value() {
    let camera = Path::new(env!("CARGO_BIN_EXE_orl-camera"));
    for (option, value, reason) in [
        ("--drop-frames", "1", "must be in [0, 1)"),
        ("--delay-frames-ms", "0", "whole number of ms, 1 to 2000"),
        (
            "--depth-noise-bursts",
            "0.01,1,2",
            "does not fit in its period",
        ),
        (
            "--depth-noise-bursts",
            "0.01,1",
            "expected SIGMA_M,EVERY_S,FOR_S",
        ),
    ] {
        let out = Command::new(camera).args([option, value]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{option} {value}: {err}");
        assert!(
            err.contains(option) && err.contains(&format!("'{value}'")) && err.contains(reason),
            "{option} {value}: {err}"
        );
    }
}
