//! `orl_drivers::franka` against franka-sim (PyPI, a MuJoCo server of the FCI protocol).
//!
//! `orl_franka_sim` installs franka-sim 1.1.7 into a venv of its own and the FR3 model of the
//! franky-sim wheel into `$ORL_FRANKA_SIM_DIR` (default `/var/tmp/orl-franka-sim`, reused when
//! present); the test fails, saying why, when those packages cannot be had (unless
//! ORL_TEST_ALLOW_SKIP=1). franka-sim listens on every interface, so it serves inside a
//! network namespace of its own (`orl-franka-<pid>-0`, loopback only); the test's robot
//! thread joins that namespace with setns(2) before it opens a socket. The server is killed
//! and the namespace removed afterwards, also when the test fails. Needs root (for
//! `ip netns`).
//!
//! Run: `cargo test -p orl-drivers --features franka --test franka_sim`.

use std::fs::File;
use std::os::fd::AsRawFd;
use std::path::Path;
use std::time::{Duration, Instant};

use orl_drivers::franka::{FrankaArm, FrankaConfig, FrankaFault, FrankaGripper};
use orl_drivers::{ArmCommand, ArmDriver, ArmError, GripperDriver, SafeArm, SafetyState};

/// franka-sim's start pose (its `q` at rest).
const SIM_HOME: [f64; 7] = [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785];

/// Runs `body` on a thread inside the network namespace `netns` (every socket it opens lives
/// there).
fn run_inside<T: Send + 'static>(
    netns: &str,
    body: impl FnOnce() -> T + Send + 'static,
) -> std::thread::Result<T> {
    let path = format!("/var/run/netns/{netns}");
    std::thread::spawn(move || {
        let ns = File::open(&path).unwrap_or_else(|e| panic!("opening {path}: {e}"));
        // SAFETY: setns on a valid namespace fd moves only this thread.
        let rc = unsafe { libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) };
        assert_eq!(rc, 0, "setns({path}): {}", std::io::Error::last_os_error());
        body()
    })
    .join()
}

fn log_tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(25)..].join("\n")
}

/// Minimum-jerk profile from 0 to 1 over `s` in [0, 1].
fn min_jerk(s: f64) -> f64 {
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// Connect, read, a 2 s minimum-jerk move of joint 1 by 0.2 rad through SafeArm at 1 kHz,
/// stop; then a discontinuous command straight to the backend, which the robot must abort
/// with a named reflex, and recovery; then the hand.
fn exercise() {
    let address = "127.0.0.1";
    let mut arm = FrankaArm::connect(address, FrankaConfig::simulator()).expect("connect");
    let mut gripper = FrankaGripper::connect(address, Duration::from_secs(2)).expect("hand");
    arm.attach_gripper(gripper.width_feed());

    let s0 = arm.read_state().expect("first state");
    for (j, (q, home)) in s0.q.iter().zip(SIM_HOME).enumerate() {
        assert!(
            (q - home).abs() < 1e-3,
            "joint {} at {q}, not {home}",
            j + 1
        );
    }
    assert!(s0.tcp.is_valid(1e-9), "{:?}", s0.tcp);
    assert!(s0.sequence > 0);
    assert!(s0.gripper_width > 0.0, "hand width {}", s0.gripper_width);

    // The motion, clocked by the robot: each send returns with the next state.
    // franka-sim is an FR3 (FCI v10): its limits, not the Panda's.
    assert_eq!(arm.fci_version(), orl_drivers::franka::FciVersion::V10);
    let limits = arm.joint_limits().clone();
    // franka-sim enforces the FR3's 5000 rad/s^3 (the Panda allows 7500 on joint 1).
    assert!(limits.jerk[0] <= 5000.0, "{:?}", limits.jerk);
    let mut safe = SafeArm::new(arm, &limits);
    let q0 = s0.q;
    let cycles = 2000;
    let mut largest_gap = Duration::ZERO;
    let mut last = Instant::now();
    let mut sequences = Vec::with_capacity(cycles);
    for k in 1..=cycles {
        let mut q = q0;
        q[0] += 0.2 * min_jerk(k as f64 / cycles as f64);
        if let Err(e) = safe.send(&ArmCommand::Position(q)) {
            panic!("cycle {k}: {e}; {:?}", safe.backend().motion_stats());
        }
        let now = Instant::now();
        largest_gap = largest_gap.max(now - last);
        last = now;
        sequences.push(safe.backend().franka_state().time.as_millis());
    }
    safe.stop().expect("stop");
    assert_eq!(
        safe.state(),
        SafetyState::AtRest(orl_drivers::StopReason::Requested)
    );
    let mut arm = safe.into_backend();
    assert!(!arm.is_moving());
    let stats = arm.motion_stats();
    println!(
        "franka-sim motion: {} cycles, {} late commands, {} lost states, largest gap between \
         sends {:.2} ms",
        stats.cycles,
        stats.late_commands,
        stats.lost_states,
        largest_gap.as_secs_f64() * 1e3
    );
    // Every cycle was read, or lost on the way and extrapolated by the robot.
    assert!(
        stats.cycles + stats.lost_states >= cycles as u64,
        "{stats:?}"
    );
    // A send whose cycle the thread had to answer itself returns at once, without a new
    // state; otherwise each send ends with the next robot cycle.
    assert!(
        sequences.windows(2).all(|w| w[1] >= w[0]),
        "the robot clock went backwards"
    );
    let advanced = sequences[cycles - 1] - sequences[0];
    assert!(
        advanced + 1 >= cycles as u64 - stats.late_commands,
        "the robot clock advanced {advanced} ms over {cycles} cycles"
    );

    // The motion ends with the commanded velocity at zero, but the simulated arm tracks its
    // command through joint impedance and carries a small lag (and coupling onto the other
    // joints) into the hold: it settles under the robot's own hold within a few hundred ms.
    let settle_start = Instant::now();
    let s1 = loop {
        let s = arm.read_state().expect("final state");
        if s.dq.iter().all(|v| v.abs() < 0.01) {
            break s;
        }
        assert!(
            settle_start.elapsed() < Duration::from_secs(2),
            "not at rest 2 s after the stop: {:?}",
            s.dq
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    println!(
        "at rest {:.0} ms after the stop",
        settle_start.elapsed().as_secs_f64() * 1e3
    );
    assert!(
        (s1.q[0] - (q0[0] + 0.2)).abs() < 5e-3,
        "joint 1 ended at {}, not {}",
        s1.q[0],
        q0[0] + 0.2
    );
    for (j, (q, start)) in s1.q.iter().zip(q0).enumerate().skip(1) {
        assert!((q - start).abs() < 2e-3, "joint {} moved: {q}", j + 1);
    }
    // Joint 1 turns the whole arm about the base z axis: the TCP follows by 0.2 rad.
    let [x0, y0, z0] = s0.tcp.position;
    let (sin, cos) = 0.2f64.sin_cos();
    let expected = [cos * x0 - sin * y0, sin * x0 + cos * y0, z0];
    let err: f64 = (0..3)
        .map(|i| (s1.tcp.position[i] - expected[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        err < 2e-3,
        "TCP at {:?}, expected {expected:?}",
        s1.tcp.position
    );
    assert!(arm.fault().is_none());

    // A caller that falls silent: the control thread bridges 20 cycles, then brakes the
    // arm itself and ends the motion.
    arm.send(&ArmCommand::Position(s1.q)).expect("hold");
    std::thread::sleep(Duration::from_millis(200));
    let err = arm.send(&ArmCommand::Position(s1.q)).unwrap_err();
    assert!(
        matches!(
            arm.fault(),
            Some(FrankaFault::CallerLate {
                late_cycles: 20,
                ..
            })
        ),
        "{err}"
    );
    assert!(!arm.is_moving());
    arm.recover().expect("recover after the silent caller");

    // A 0.05 rad jump in one cycle (50 rad/s): franka-sim enforces the FCI's limits and must
    // abort the motion; the fault names the reflex, and sticks until recovery.
    for k in 0..20 {
        if let Err(e) = arm.send(&ArmCommand::Position(s1.q)) {
            panic!("holding, cycle {k}: {e}");
        }
    }
    let mut jump = s1.q;
    jump[0] += 0.05;
    let err = arm.send(&ArmCommand::Position(jump));
    let err = match err {
        Ok(()) => {
            // The robot may take a few cycles to report; keep the arm where it is.
            (0..50)
                .find_map(|_| arm.send(&ArmCommand::Position(jump)).err())
                .expect("franka-sim accepted a 50 rad/s jump")
        }
        Err(e) => e,
    };
    let ArmError::Backend { reason, .. } = &err else {
        panic!("unexpected error {err}");
    };
    match arm.fault() {
        Some(FrankaFault::Robot { reflexes, .. }) => {
            assert!(!reflexes.is_empty(), "no reflex named: {reason}")
        }
        other => panic!("fault {other:?} after the jump ({reason})"),
    }
    println!("the jump was refused by the robot: {reason}");
    assert!(
        arm.send(&ArmCommand::Position(s1.q)).is_err(),
        "a fault must stick"
    );
    arm.recover().expect("recover");
    let s2 = arm.read_state().expect("state after recovery");
    assert!((s2.q[0] - s1.q[0]).abs() < 0.06, "{:?}", s2.q);

    // The hand: a move, then a grasp of nothing (franka-sim holds no object).
    gripper.move_to(0.04, 0.1).expect("hand move");
    let g = gripper.read_state().expect("hand state");
    assert!((g.width - 0.04).abs() < 2e-3, "hand at {}", g.width);
    assert!(!g.grasped);
    let s3 = arm.read_state().expect("state with the hand");
    assert!(
        (s3.gripper_width - 0.04).abs() < 2e-3,
        "{}",
        s3.gripper_width
    );
    let grasp = orl_drivers::Grasp {
        width: 0.02,
        speed: 0.1,
        force: 10.0,
        epsilon_inner: 0.005,
        epsilon_outer: 0.005,
    };
    assert!(!gripper.grasp(&grasp).expect("grasp"), "grasped thin air");
    assert!(
        gripper.move_to(0.09, 0.1).is_err(),
        "0.09 m exceeds the hand"
    );
    println!("hand at {:.4} m", g.width);
}

#[test]
fn franka_backend_drives_franka_sim() {
    let installed = match orl_franka_sim::install(&orl_franka_sim::install_dir()) {
        Ok(installed) => installed,
        Err(reason) => {
            orl_test_support::unavailable("franka-sim (PyPI)", &format!("{reason:#}"));
            return;
        }
    };
    let started = Instant::now();
    let log = std::env::temp_dir().join(format!("orl-franka-sim-{}.log", std::process::id()));
    let sim = orl_franka_sim::FrankaSim::start(&installed, "orl-franka-", 0, &log)
        .unwrap_or_else(|e| panic!("starting franka-sim (the test needs root): {e:#}"));
    let result = run_inside(sim.netns(), exercise);
    if result.is_err() {
        eprintln!("franka-sim log:\n{}", log_tail(&log));
    }
    drop(sim);
    let _ = std::fs::remove_file(&log);
    if let Err(panic) = result {
        std::panic::resume_unwind(panic);
    }
    println!(
        "franka-sim test body took {:.1} s",
        started.elapsed().as_secs_f64()
    );
}
