//! The control loop on an in-process recording arm: execution, refusals, the watchdog.

mod common;

use std::sync::atomic::Ordering;
use std::time::Duration;

use common::{HOME, RecordingArm, first_break, home_plus, plan_of, polyline_deviation};
use orl_executive::executor::{ControlLoop, LoopConfig, LoopEvent, Outcome, Reason, loop_ports};
use orl_executive::plan::{PlanConfig, PlanError, prepare};
use orl_messages::ExecEventKind;
use orl_robot_model::limits::DOF;

fn events(peer: &mut orl_executive::executor::LoopPeer) -> Vec<LoopEvent> {
    let mut out = Vec::new();
    while let Ok(e) = peer.events.pop() {
        out.push(e);
    }
    out
}

fn kinds(events: &[LoopEvent]) -> Vec<(ExecEventKind, u32)> {
    events.iter().map(|e| (e.kind, e.action)).collect()
}

#[test]
fn a_plan_runs_to_its_last_waypoint_within_the_limits() {
    let a = home_plus([0.4, 0.2, -0.3, 0.3, 0.2, 0.2, 0.5]);
    let b = home_plus([-0.2, -0.1, 0.2, -0.2, -0.3, -0.2, -0.4]);
    let plan = plan_of(&[vec![HOME, a], vec![a, b, HOME]]);
    let config = PlanConfig::default();
    let prepared = prepare(&plan, &HOME, &config).unwrap();
    let (ports, mut peer) = loop_ports(None);
    let mut control = ControlLoop::new(RecordingArm::at(HOME), LoopConfig::default(), ports);
    assert_eq!(control.execute(&prepared), Outcome::Finished);
    let sent = &control.arm().backend().commands;
    let expected: Vec<[f64; DOF]> = prepared
        .actions
        .iter()
        .flat_map(|a| a.trajectory.samples.iter().copied())
        .collect();
    assert_eq!(
        sent, &expected,
        "the loop sends exactly the prepared samples"
    );
    assert_eq!(first_break(&HOME, sent, 0.5), None);
    assert_eq!(*sent.last().unwrap(), HOME);
    use ExecEventKind::*;
    assert_eq!(
        kinds(&events(&mut peer)),
        [
            (Started, u32::MAX),
            (ActionStarted, 0),
            (ActionDone, 0),
            (ActionStarted, 1),
            (ActionDone, 1),
            (Finished, u32::MAX)
        ]
    );
    // The state read before starting, then every command with the state after it (the
    // ring keeps the first 1024, nobody drains it here).
    let first = peer.records.pop().unwrap();
    assert_eq!((first.command, first.state.q), (None, HOME));
    let mut mirrored = 0;
    while let Ok(r) = peer.records.pop() {
        let c = r.command.expect("commanding cycles carry their command");
        assert_eq!(c.values, r.state.q);
        assert_eq!(c.values, sent[mirrored]);
        mirrored += 1;
    }
    assert_eq!(mirrored, orl_executive::executor::RECORD_RING - 1);
}

#[test]
fn a_silent_heartbeat_brakes_the_arm_on_its_segment_within_the_limits() {
    let far = home_plus([1.2, 0.8, -1.0, 1.0, 1.2, 1.0, 1.5]);
    let plan = plan_of(&[vec![HOME, far]]);
    let prepared = prepare(&plan, &HOME, &PlanConfig::default()).unwrap();
    let (ports, mut peer) = loop_ports(None);
    let shared = std::sync::Arc::clone(&peer.shared);
    let config = LoopConfig {
        heartbeat_deadline: Some(Duration::from_millis(200)),
        ..LoopConfig::default()
    };
    let mut arm = RecordingArm::at(HOME);
    // The launcher falls silent mid-motion, at full speed.
    let half = prepared.actions[0].trajectory.samples.len() / 2;
    arm.on_command = Some(Box::new(move |n| {
        if n == half {
            shared.heartbeat_ns.store(0, Ordering::Relaxed);
        } else if n < half {
            shared
                .heartbeat_ns
                .store(orl_messages::clock::monotonic_ns(), Ordering::Relaxed);
        }
    }));
    let mut control = ControlLoop::new(arm, config, ports);
    let outcome = control.execute(&prepared);
    assert!(
        matches!(outcome, Outcome::Stopped(Reason::HeartbeatSilent { .. })),
        "{outcome:?}"
    );
    let ev = events(&mut peer);
    use ExecEventKind::*;
    assert_eq!(
        kinds(&ev),
        [
            (Started, u32::MAX),
            (ActionStarted, 0),
            (Watchdog, 0),
            (Stopped, 0)
        ]
    );
    let sent = &control.arm().backend().commands;
    assert!(
        sent.len() > half && sent.len() < half + 1000,
        "{} commands",
        sent.len()
    );
    assert_eq!(
        first_break(&HOME, sent, 0.5),
        None,
        "the brake keeps the scaled limits"
    );
    let n = sent.len();
    assert_eq!(sent[n - 1], sent[n - 2], "at rest at the end");
    assert!(
        polyline_deviation(sent, &[HOME, far]) < 1e-9,
        "braked along the checked segment"
    );
    let left = (0..DOF)
        .map(|i| (far[i] - sent[n - 1][i]).abs())
        .fold(0.0, f64::max);
    assert!(left > 0.1, "stopped short of the goal ({left} rad left)");
}

#[test]
fn a_silent_robot_is_reported_by_the_watchdog() {
    let plan = plan_of(&[vec![HOME, home_plus([0.5; DOF])]]);
    let prepared = prepare(&plan, &HOME, &PlanConfig::default()).unwrap();
    let (ports, mut peer) = loop_ports(None);
    let mut arm = RecordingArm::at(HOME);
    arm.fail_after = Some(300);
    let mut control = ControlLoop::new(arm, LoopConfig::default(), ports);
    let outcome = control.execute(&prepared);
    assert!(
        matches!(outcome, Outcome::Failed(Reason::NotAtRest)),
        "{outcome:?}"
    );
    let ev = events(&mut peer);
    assert_eq!(ev[2].kind, ExecEventKind::Watchdog);
    assert!(
        matches!(ev[2].reason, Reason::Backend(t) if t.as_str().contains("test robot went silent"))
    );
    assert_eq!(control.arm().backend().commands.len(), 300);
}

#[test]
fn an_arm_that_moved_since_preparation_is_not_commanded() {
    let plan = plan_of(&[vec![HOME, home_plus([0.3; DOF])]]);
    let prepared = prepare(&plan, &HOME, &PlanConfig::default()).unwrap();
    let (ports, mut peer) = loop_ports(None);
    let moved = home_plus([0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let mut control = ControlLoop::new(RecordingArm::at(moved), LoopConfig::default(), ports);
    let outcome = control.execute(&prepared);
    assert!(
        matches!(
            outcome,
            Outcome::Failed(Reason::StartMismatch { joint: 1, .. })
        ),
        "{outcome:?}"
    );
    assert!(control.arm().backend().commands.is_empty());
    assert_eq!(events(&mut peer)[0].kind, ExecEventKind::Failed);
}

#[test]
fn bad_plans_are_refused_naming_action_waypoint_and_value() {
    let config = PlanConfig::default();
    let ok = home_plus([0.2; DOF]);
    let mut nan = ok;
    nan[4] = f64::NAN;
    let e = prepare(&plan_of(&[vec![HOME, ok], vec![ok, nan]]), &HOME, &config).unwrap_err();
    assert_eq!(
        e.to_string(),
        "action 1 (move1): waypoint 1 joint 5 = NaN is not finite"
    );
    let mut inf = ok;
    inf[0] = f64::INFINITY;
    let e = prepare(&plan_of(&[vec![HOME, inf]]), &HOME, &config).unwrap_err();
    assert!(e.to_string().contains("waypoint 1 joint 1 = inf"), "{e}");
    let mut beyond = ok;
    beyond[3] = 0.2;
    let e = prepare(&plan_of(&[vec![HOME, ok, beyond]]), &HOME, &config).unwrap_err();
    assert!(
        e.to_string().starts_with(
            "action 0 (move0): waypoint 2 joint 4 = 0.200000 rad is outside [-3.0718, -0.0698]"
        ),
        "{e}"
    );
    let e = prepare(&plan_of(&[vec![ok, HOME]]), &HOME, &config).unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::FarFromStart {
                action: 0,
                waypoint: 0,
                joint: 0,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("from the measured position"), "{e}");
    let e = prepare(&plan_of(&[vec![HOME, ok], vec![HOME, ok]]), &HOME, &config).unwrap_err();
    assert!(
        e.to_string()
            .contains("from the end of the previous action"),
        "{e}"
    );
    let e = prepare(&plan_of(&[vec![HOME], vec![]]), &HOME, &config).unwrap_err();
    assert_eq!(e.to_string(), "action 1 (move1) has an empty path");
    let few = PlanConfig {
        max_waypoints: 3,
        ..PlanConfig::default()
    };
    let e = prepare(&plan_of(&[vec![HOME; 4]]), &HOME, &few).unwrap_err();
    assert_eq!(
        e.to_string(),
        "action 0 (move0) has 4 waypoints, more than the 3 allowed"
    );
    let mut unsolved = plan_of(&[vec![HOME]]);
    unsolved.outcome = orl_messages::PlanOutcome::TimedOut;
    assert!(matches!(
        prepare(&unsolved, &HOME, &config),
        Err(PlanError::NotSolved { .. })
    ));
    let mut grasp = plan_of(&[]);
    grasp
        .push_action(
            "pick",
            &["cup1"],
            &[HOME],
            orl_messages::GripperCommand {
                action: orl_messages::GripperAction::Grasp,
                width: 0.03,
                speed: 0.1,
                force: 500.0,
            },
        )
        .unwrap();
    let e = prepare(&grasp, &HOME, &config).unwrap_err();
    assert!(
        e.to_string()
            .contains("action 0 (pick) gripper force = 500"),
        "{e}"
    );
}

/// An ideal hand on which every grasp closes on nothing; it records what it was asked.
struct EmptyHand {
    width: f64,
    calls: std::sync::Arc<std::sync::Mutex<Vec<(&'static str, f64)>>>,
}

impl orl_drivers::GripperDriver for EmptyHand {
    fn move_to(&mut self, width: f64, _speed: f64) -> Result<(), orl_drivers::GripperError> {
        self.width = width;
        self.calls.lock().unwrap().push(("move", width));
        Ok(())
    }
    fn grasp(&mut self, grasp: &orl_drivers::Grasp) -> Result<bool, orl_drivers::GripperError> {
        self.width = 0.0;
        self.calls.lock().unwrap().push(("grasp", grasp.width));
        Ok(false)
    }
    fn read_state(&mut self) -> Result<orl_drivers::GripperState, orl_drivers::GripperError> {
        Ok(orl_drivers::GripperState {
            width: self.width,
            grasped: false,
        })
    }
}

#[test]
fn a_grasp_that_holds_nothing_reopens_the_hand_and_backs_out_along_the_approach() {
    use orl_messages::{GripperAction, GripperCommand};
    let above = home_plus([0.3, 0.2, -0.2, 0.3, 0.1, 0.2, 0.3]);
    let down = home_plus([0.3, 0.35, -0.2, 0.45, 0.1, 0.3, 0.3]);
    let open = GripperCommand {
        action: GripperAction::Move,
        width: 0.07,
        speed: 0.1,
        force: 0.0,
    };
    let grasp = GripperCommand {
        action: GripperAction::Grasp,
        width: 0.04,
        speed: 0.05,
        force: 20.0,
    };
    let mut plan = plan_of(&[]);
    for (name, path, hand) in [
        ("move", vec![HOME, above], open),
        ("pick", vec![above, down], grasp),
        ("pick_retreat", vec![down, above], GripperCommand::default()),
        ("move_home", vec![above, HOME], GripperCommand::default()),
    ] {
        plan.push_action(name, &[], &path, hand).unwrap();
    }
    let prepared = prepare(&plan, &HOME, &PlanConfig::default()).unwrap();
    assert!(prepared.actions[0].back_out.is_none());
    let (reopen, _) = prepared.actions[1]
        .back_out
        .as_ref()
        .expect("a grasp backs out");
    assert_eq!(
        *reopen, open,
        "the hand reopens as the approach was planned"
    );

    let calls = std::sync::Arc::default();
    let hand = EmptyHand {
        width: 0.04,
        calls: std::sync::Arc::clone(&calls),
    };
    let (link, server) = orl_executive::executor::gripper_link();
    let hand_thread =
        std::thread::spawn(move || orl_executive::executor::serve_gripper(hand, server));
    let (ports, mut peer) = loop_ports(Some(link));
    let mut control = ControlLoop::new(RecordingArm::at(HOME), LoopConfig::default(), ports);
    let outcome = control.execute(&prepared);
    assert!(
        matches!(outcome, Outcome::BackedOut(Reason::GraspMissed { width }) if width == 0.0),
        "{outcome:?}"
    );
    use ExecEventKind::*;
    assert_eq!(
        kinds(&events(&mut peer)),
        [
            (Started, u32::MAX),
            (ActionStarted, 0),
            (ActionDone, 0),
            (ActionStarted, 1),
            (BackedOut, 1)
        ],
        "the rest of the plan is abandoned"
    );
    // After the approach, the approach's own samples in reverse, ending at rest where it
    // began; nothing of the retreat or the move home. While the hand works the arm is held
    // where it was commanded (one repeated command a cycle), so repeats are left out.
    let sent = &control.arm().backend().commands;
    let approach = &prepared.actions[1].trajectory.samples;
    let moving = approach.len() - orl_executive::trajectory::REST_CYCLES;
    let distinct = |v: &mut dyn Iterator<Item = [f64; 7]>| {
        let mut out: Vec<[f64; 7]> = Vec::new();
        for q in v {
            if out.last() != Some(&q) {
                out.push(q);
            }
        }
        out
    };
    let expected = distinct(
        &mut prepared.actions[0]
            .trajectory
            .samples
            .iter()
            .chain(approach)
            .chain(approach[..moving].iter().rev())
            .copied(),
    );
    let got = distinct(&mut sent.iter().copied());
    let first_difference = got.iter().zip(&expected).position(|(a, b)| a != b);
    assert!(
        first_difference.is_none() && got.len() >= expected.len(),
        "backs out along the approach: {} distinct commands against {}, first different at \
         {first_difference:?}: {:?} against {:?}",
        got.len(),
        expected.len(),
        first_difference.map(|i| got[i]),
        first_difference.map(|i| expected[i]),
    );
    assert_eq!(*sent.last().unwrap(), above);
    assert_eq!(first_break(&HOME, sent, 0.5), None, "one smooth history");
    drop(control);
    hand_thread.join().unwrap();
    assert_eq!(
        *calls.lock().unwrap(),
        [("move", 0.07), ("grasp", 0.04), ("move", 0.07)]
    );
}
