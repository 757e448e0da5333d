//! orl-sim served to the drivers' sim_client backends, end to end: the real binary as a child
//! process, one iceoryx2 namespace per test.

mod support;

use std::time::{Duration, Instant};

use orl_drivers::sim_client::{GripperPhase, SimArm, SimCamera, SimGripper, protocol};
use orl_drivers::{
    ArmCommand, ArmDriver, ArmError, DepthCameraDriver, Grasp, GripperDriver, SafeArm,
};
use orl_messages::{DepthFrame, boxed_default};
use support::{client_config, connect, namespace, spawn_sim};

/// Joint 1 moved by this much, rad.
const MOVE: f64 = 0.3;

/// Quintic (minimum-jerk-like, rest to rest) blend from 0 to 1 over [0, 1].
fn quintic(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// Moves joint 1 by [`MOVE`] over `seconds` at 1 kHz through the safety wrapper, then holds
/// for 100 cycles; returns the start and the final state.
fn quintic_move(
    arm: &mut SafeArm<SimArm>,
    seconds: f64,
) -> (orl_messages::RobotState, orl_messages::RobotState) {
    let start = arm.read_state().unwrap();
    let cycles = (seconds * 1000.0) as usize;
    for k in 1..=cycles + 100 {
        let s = quintic(k as f64 / cycles as f64);
        let mut q = start.q;
        q[0] += MOVE * s;
        arm.send(&ArmCommand::Position(q))
            .unwrap_or_else(|e| panic!("cycle {k}: {e}"));
    }
    (start, arm.read_state().unwrap())
}

fn assert_reached(start: &orl_messages::RobotState, end: &orl_messages::RobotState) {
    assert!(
        (end.q[0] - (start.q[0] + MOVE)).abs() < 1e-9,
        "joint 1 at {} instead of {}",
        end.q[0],
        start.q[0] + MOVE
    );
    for j in 1..7 {
        assert!(
            (end.q[j] - start.q[j]).abs() < 1e-12,
            "joint {} moved",
            j + 1
        );
    }
    assert!(
        end.dq.iter().all(|v| v.abs() < 1e-9),
        "still moving: {:?}",
        end.dq
    );
    // Joint 1 turns the whole arm about the base z axis: the TCP keeps its height and radius.
    let (p0, p1) = (start.tcp.position, end.tcp.position);
    assert!((p0[2] - p1[2]).abs() < 1e-9);
    let angle = p1[1].atan2(p1[0]) - p0[1].atan2(p0[0]);
    assert!((angle - MOVE).abs() < 1e-6, "TCP turned by {angle} rad");
}

#[test]
fn safe_arm_runs_a_quintic_move_in_lockstep() {
    let ns = namespace("lockstep_move");
    let _sim = spawn_sim(&ns, &["--lockstep", "--depth-rate", "0"]);
    let config = client_config(&ns, true);
    let mut arm = SafeArm::panda(connect(|| SimArm::connect(&config)));
    let (start, end) = quintic_move(&mut arm, 1.0);
    assert_reached(&start, &end);
    // Lock-step: one step per command, time is simulated time.
    assert_eq!(end.sequence, start.sequence + 1100);
    assert_eq!(end.time_ns, end.sequence * 1_000_000);
    arm.stop().unwrap();
}

#[test]
fn safe_arm_runs_a_quintic_move_in_real_time() {
    let ns = namespace("real_time_move");
    let _sim = spawn_sim(&ns, &["--depth-rate", "0"]);
    let config = client_config(&ns, false);
    let mut arm = SafeArm::panda(connect(|| SimArm::connect(&config)));
    let (start, end) = quintic_move(&mut arm, 1.0);
    assert_reached(&start, &end);
    // Real time: states carry CLOCK_MONOTONIC and the server ticked at least once per command.
    let now = orl_messages::clock::monotonic_ns();
    assert!(end.time_ns <= now && now - end.time_ns < 1_000_000_000);
    assert!(end.sequence >= start.sequence + 1100);
}

#[test]
fn a_reflex_holds_the_arm_until_recovery() {
    let ns = namespace("reflex");
    let _sim = spawn_sim(&ns, &["--lockstep", "--depth-rate", "0"]);
    let config = client_config(&ns, true);
    // The bare backend, so the jump reaches the simulated robot's own reflex.
    let mut arm = connect(|| SimArm::connect(&config));
    let start = arm.read_state().unwrap();
    let mut jump = start.q;
    jump[2] += 0.05; // 50 rad/s for one cycle
    let err = arm.send(&ArmCommand::Position(jump)).unwrap_err();
    assert!(matches!(err, ArmError::Backend { .. }));
    assert!(err.to_string().contains("joint 3 Velocity"), "{err}");
    let reflex = arm.reflex().unwrap().expect("reflex reported");
    assert_eq!(reflex.joint, 2);
    // Held where it was, state still published, motion refused until recovery.
    let held = arm.read_state().unwrap();
    assert_eq!(held.q, start.q);
    assert!(arm.send(&ArmCommand::Position(start.q)).is_err());
    arm.recover().unwrap();
    assert_eq!(arm.reflex().unwrap(), None);
    let mut q = start.q;
    q[2] += 1e-6;
    arm.send(&ArmCommand::Position(q)).unwrap();
    assert_eq!(arm.read_state().unwrap().q, q);
}

#[test]
fn gripper_moves_and_a_grasp_on_nothing_is_not_held() {
    let ns = namespace("gripper");
    let _sim = spawn_sim(&ns, &["--depth-rate", "0"]);
    let config = client_config(&ns, false);
    let mut hand = connect(|| SimGripper::connect(&config));
    hand.move_to(0.07, 0.1).unwrap();
    let s = hand.read_state().unwrap();
    assert!((s.width - 0.07).abs() < 1e-9, "width {}", s.width);
    assert!(!s.grasped);
    let held = hand
        .grasp(&Grasp {
            width: 0.02,
            speed: 0.1,
            force: 10.0,
            epsilon_inner: 0.005,
            epsilon_outer: 0.005,
        })
        .unwrap();
    assert!(!held, "a grasp in free space held something");
    assert_eq!(hand.status().gripper.phase, GripperPhase::ClosedOnNothing);
    // The fingers closed fully, as the hand's grasp does on nothing, whatever width was
    // expected.
    let s = hand.read_state().unwrap();
    assert!(s.width < 1e-9, "width {}", s.width);
    // Out of the hand's range: refused before anything is sent.
    assert!(hand.move_to(0.2, 0.1).is_err());
}

#[test]
fn a_lockstep_gripper_request_steps_the_world_itself() {
    let ns = namespace("lockstep_gripper");
    let _sim = spawn_sim(&ns, &["--lockstep", "--depth-rate", "0"]);
    let config = client_config(&ns, true);
    let mut hand = connect(|| SimGripper::connect(&config));
    let before = hand.status().step;
    hand.move_to(0.08, 0.1).unwrap();
    // 0.04 m more opening at 0.1 m/s: 400 steps of 1 ms.
    let steps = hand.status().step - before;
    assert!((399..=401).contains(&steps), "{steps} steps");
    assert!((hand.read_state().unwrap().width - 0.08).abs() < 1e-9);
}

#[test]
fn depth_frames_of_the_home_view_see_the_table() {
    let ns = namespace("depth");
    let _sim = spawn_sim(&ns, &[]);
    let config = client_config(&ns, false);
    let mut camera = connect(|| SimCamera::connect(&config));
    assert_eq!(camera.resolution(), (848, 480));
    assert_eq!(camera.intrinsics().fx, 426.0);
    assert_eq!(camera.depth_unit_m(), 0.001);
    let mut frame: Box<DepthFrame> = boxed_default();
    camera.next_frame(&mut frame).unwrap();
    let first = frame.sequence;
    camera.next_frame(&mut frame).unwrap();
    assert!(frame.sequence > first);
    assert_eq!((frame.width(), frame.height()), (848, 480));
    let valid: Vec<f64> = frame
        .pixels()
        .iter()
        .filter(|&&d| d != 0)
        .map(|&d| f64::from(d) * 0.001)
        .collect();
    let fraction = valid.len() as f64 / frame.pixels().len() as f64;
    assert!(
        fraction > 0.5,
        "only {:.1} % of the pixels have depth",
        fraction * 100.0
    );
    assert!(valid.iter().all(|&z| (0.11..=3.0).contains(&z)));
    assert!(camera.camera_pose().is_valid(1e-9));
}

#[test]
fn a_killed_server_is_reported_silent_and_a_restart_needs_no_cleanup() {
    let ns = namespace("kill9");
    let mut sim = spawn_sim(&ns, &["--lockstep", "--depth-rate", "0"]);
    let config = client_config(&ns, true);
    let mut arm = connect(|| SimArm::connect(&config));
    let start = arm.read_state().unwrap();
    let mut q = start.q;
    for k in 1..=50 {
        q[0] = start.q[0] + 1e-6 * k as f64;
        arm.send(&ArmCommand::Position(q)).unwrap();
    }
    sim.kill_hard();
    q[0] += 1e-6;
    let t = Instant::now();
    let err = arm.send(&ArmCommand::Position(q)).unwrap_err();
    let waited = t.elapsed();
    assert!(err.to_string().contains("orl-sim silent"), "{err}");
    assert!(
        err.to_string()
            .contains(&format!("{ns}/orl/sim/robot_state")),
        "{err}"
    );
    assert!(
        waited >= config.state_timeout && waited < config.state_timeout * 3,
        "{waited:?}"
    );
    drop(arm);

    // Same namespace, nothing removed by hand: the new server cleans up the dead one.
    let _restarted = spawn_sim(&ns, &["--lockstep", "--depth-rate", "0"]);
    let mut arm = connect(|| SimArm::connect(&config));
    let fresh = arm.read_state().unwrap();
    assert_eq!(fresh.q, start.q, "a new world starts at home");
    let mut q = fresh.q;
    q[0] += 1e-6;
    arm.send(&ArmCommand::Position(q)).unwrap();
    assert_eq!(arm.read_state().unwrap().q, q);
}

#[test]
fn sigterm_stops_the_server_cleanly() {
    let ns = namespace("sigterm");
    let mut sim = spawn_sim(&ns, &[]);
    let config = client_config(&ns, false);
    let mut arm = connect(|| SimArm::connect(&config));
    arm.read_state().unwrap();
    let pid = sim.pid();
    let status = sim
        .terminate(Duration::from_secs(5))
        .expect("exit after SIGTERM");
    assert!(status.success(), "{status:?}\n{}", sim.log());
    assert!(sim.log().contains("stopped after"), "{}", sim.log());
    // It removed its own node: nothing of its pid is left for others to clean up.
    let report =
        orl_messages::ipc::cleanup_dead_nodes(iceoryx2::prelude::Config::global_config()).unwrap();
    assert!(
        report.removed.iter().all(|n| n.pid != Some(pid as i32)),
        "{report:?}"
    );
    // And the client notices the silence.
    std::thread::sleep(config.state_timeout);
    assert!(
        arm.read_state()
            .unwrap_err()
            .to_string()
            .contains("orl-sim silent")
    );
}

/// Lock-step at 100 frames per simulated second: the frames of steps 0 and 10.
fn lockstep_frames(ns: &str) -> Vec<(u64, u64, Vec<u16>)> {
    let _sim = spawn_sim(ns, &["--lockstep", "--depth-rate", "100", "--seed", "7"]);
    let config = client_config(ns, true);
    let mut arm = connect(|| SimArm::connect(&config));
    let mut camera = connect(|| SimCamera::connect(&config));
    let mut frame: Box<DepthFrame> = boxed_default();
    let mut frames = Vec::new();
    camera.next_frame(&mut frame).unwrap();
    frames.push((frame.sequence, frame.time_ns, frame.pixels().to_vec()));
    let home = arm.read_state().unwrap().q;
    for _ in 0..10 {
        arm.send(&ArmCommand::Position(home)).unwrap();
    }
    camera.next_frame(&mut frame).unwrap();
    frames.push((frame.sequence, frame.time_ns, frame.pixels().to_vec()));
    frames
}

#[test]
fn lockstep_frames_come_at_simulated_times_and_repeat_across_runs() {
    let a = lockstep_frames(&namespace("lockstep_depth_a"));
    assert_eq!((a[0].0, a[0].1), (0, 0));
    assert_eq!((a[1].0, a[1].1), (1, 10_000_000));
    assert!(a[1].2.iter().filter(|&&d| d != 0).count() > a[1].2.len() / 2);
    // Noise differs from frame to frame, but a run with the same seed repeats to the bit.
    assert_ne!(a[0].2, a[1].2);
    let b = lockstep_frames(&namespace("lockstep_depth_b"));
    assert!(
        a == b,
        "two lock-step runs with the same seed rendered different frames"
    );
}

/// Sends `request` on orl-sim's request topic and waits for the status that names it.
fn request_and_wait(
    requests: &orl_messages::TopicPublisher<protocol::SimRequest>,
    status: &orl_messages::TopicSubscriber<protocol::SimStatus>,
    request: protocol::SimRequest,
) -> protocol::SimStatus {
    requests.send_copy(request).unwrap();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(5) {
        if let Some(s) = status.wait_for_sample(Duration::from_millis(100)).unwrap()
            && s.payload().last_request == request.id
        {
            return *s.payload();
        }
    }
    panic!("no status for request {:#x} within 5 s", request.id);
}

#[test]
fn a_displace_request_moves_the_cup_and_an_unknown_object_is_refused() {
    let ns = namespace("displace");
    let mut sim = spawn_sim(&ns, &["--lockstep", "--depth-rate", "0"]);
    let config = client_config(&ns, true);
    let mut arm = connect(|| SimArm::connect(&config));
    // A fault injector of its own, as a regression suite's runner is.
    let ipc = orl_messages::Ipc::builder("displace-test")
        .namespace(&ns)
        .open()
        .unwrap();
    let requests = ipc.publisher(&protocol::SIM_REQUEST).unwrap();
    let status = ipc.subscriber(&protocol::SIM_STATUS).unwrap();

    let id = protocol::next_request_id();
    let done = request_and_wait(
        &requests,
        &status,
        protocol::SimRequest::displace(id, "cup", [0.05, 0.0, 0.0]).unwrap(),
    );
    assert!(
        done.last_request_accepted,
        "{}",
        done.last_request_error.as_str()
    );
    let refused = request_and_wait(
        &requests,
        &status,
        protocol::SimRequest::displace(protocol::next_request_id(), "mug", [0.05, 0.0, 0.0])
            .unwrap(),
    );
    assert!(!refused.last_request_accepted);
    assert_eq!(
        refused.last_request_error.as_str(),
        "no object named `mug` in the scene (its objects: cup)"
    );

    // Lock-step: the cup settles over the client's steps.
    let home = arm.read_state().unwrap().q;
    for _ in 0..300 {
        arm.send(&ArmCommand::Position(home)).unwrap();
    }
    drop(arm);
    assert!(
        sim.terminate(Duration::from_secs(5))
            .is_some_and(|s| s.success())
    );
    let log = sim.log();
    assert!(
        log.contains("displaced cup by (0.050, 0.000, 0.000) m"),
        "{log}"
    );
    assert!(log.contains("request") && log.contains("refused: no object named `mug`"));
    // pick-place's nominal cup stands at (0.55, 0.1); the server's last word on it is truth.
    let end = log
        .lines()
        .find_map(|l| l.split("ground truth at the end: cup at (").nth(1))
        .unwrap_or_else(|| panic!("no final cup pose in {log}"));
    let xy: Vec<f64> = end
        .split([',', ')'])
        .take(2)
        .map(|v| v.trim().parse().unwrap())
        .collect();
    assert!(
        (xy[0] - 0.60).abs() < 0.003 && (xy[1] - 0.1).abs() < 0.003,
        "cup ended at {xy:?}"
    );
}
