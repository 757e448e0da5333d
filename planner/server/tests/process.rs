//! The real orl-planner binary as a child process in a namespace of its own: a request for
//! another scenario is refused, a pick-place request is answered with a sound plan, and
//! SIGTERM ends the process with exit code 0.

use std::path::Path;
use std::time::{Duration, Instant};

use orl_messages::services::{PLAN, PLAN_REQUEST, SCENE_ESTIMATE};
use orl_messages::{
    GripperAction, Ipc, ObjectEstimate, PlanOutcome, PlanRequest, Pose, SceneEstimate, ShapeClass,
};
use orl_robot_model::JointLimits;
use orl_test_support::ChildProcess;

/// orl-planner on the pick-place scenario in `namespace`, `extra` added, once it is ready.
fn spawn_planner(namespace: &str, extra: &[&str]) -> ChildProcess {
    let scenario = orl_test_support::scenario("pick-place");
    let args = [
        &[
            "--scenario",
            scenario.to_str().expect("a UTF-8 path"),
            "--namespace",
            namespace,
            "--time-limit",
            "60",
        ],
        extra,
    ]
    .concat();
    let program = Path::new(env!("CARGO_BIN_EXE_orl-planner"));
    let mut planner = ChildProcess::spawn("orl-planner", namespace, program, &args);
    planner.wait_for_log("ready", Duration::from_secs(30));
    planner
}

#[test]
fn orl_planner_answers_requests_and_stops_on_sigterm() {
    let namespace = format!("orltest_planner_{}", std::process::id());
    let mut planner = spawn_planner(&namespace, &[]);
    let ipc = Ipc::builder("orl-planner-test")
        .namespace(&namespace)
        .open()
        .unwrap();
    let requests = ipc.publisher(&PLAN_REQUEST).unwrap();
    let plans = ipc.subscriber(&PLAN).unwrap();
    let answer = |sequence: u64| {
        let start = Instant::now();
        loop {
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "no answer to request {sequence}:\n{}",
                planner.log()
            );
            if let Some(plan) = plans.wait_for_sample(Duration::from_millis(200)).unwrap()
                && plan.payload().request_sequence == sequence
            {
                return plan;
            }
        }
    };

    // Another scenario's request: refused, with the reason in the log.
    let mut wrong = PlanRequest::new("serving", 1, 10.0).unwrap();
    wrong.sequence = 6;
    requests.send_copy(wrong).unwrap();
    let refused = answer(6);
    assert_eq!(refused.payload().outcome, PlanOutcome::Infeasible);
    assert!(refused.payload().actions().is_empty());
    drop(refused);
    assert!(planner.log().contains("serves \"pick-place\""));

    let mut request = PlanRequest::new("pick-place", 5, 60.0).unwrap();
    request.sequence = 7;
    requests.send_copy(request).unwrap();
    let sample = answer(7);
    let plan = sample.payload();
    assert_eq!(plan.outcome, PlanOutcome::Solved, "{plan:?}");
    assert!(plan.planning_time_s > 0.0);
    let actions = plan.actions();
    let names: Vec<&str> = actions.iter().map(|a| a.name.as_str()).collect();
    // The place, then the move to a viewpoint above the cup for the scene's observation.
    assert_eq!(
        names[names.len() - 2..],
        ["place_retreat", orl_domain::observe::OBSERVE_ACTION],
        "{names:?}"
    );
    // The hand opens fully at the pre-grasp, closes in the pick and opens again in the place.
    let hands: Vec<(&str, GripperAction)> = actions
        .iter()
        .filter(|a| a.gripper.action != GripperAction::Hold)
        .map(|a| (a.name.as_str(), a.gripper.action))
        .collect();
    assert_eq!(
        hands,
        [
            ("move_free", GripperAction::Move),
            ("pick", GripperAction::Grasp),
            ("place", GripperAction::Move)
        ]
    );
    // Every waypoint within the joint limits; each action starts where the previous ended,
    // the first at the scenario's home.
    let limits = JointLimits::panda();
    let home = orl_scenario::Scenario::load(orl_test_support::scenario("pick-place"))
        .unwrap()
        .robot
        .home;
    let mut at = home;
    for (i, _) in actions.iter().enumerate() {
        let path = plan.path(i);
        assert!(!path.is_empty(), "action {i} has no path");
        let gap = (0..7)
            .map(|j| (path[0][j] - at[j]).abs())
            .fold(0.0, f64::max);
        assert!(
            gap < 1e-9,
            "action {i} ({}) starts {gap} rad away",
            names[i]
        );
        for q in path {
            assert!(limits.contains(q), "action {i}: {q:?} outside the limits");
        }
        at = *path.last().unwrap();
    }
    drop(sample);

    let status = planner
        .terminate(Duration::from_secs(10))
        .expect("orl-planner stops on SIGTERM");
    assert!(status.success(), "exit {status}:\n{}", planner.log());
}

/// Waits up to 120 s for the plan answering request `sequence`.
fn answer_to(
    plans: &orl_messages::TopicSubscriber<orl_messages::Plan>,
    sequence: u64,
    planner: &ChildProcess,
) -> orl_messages::ipc::Received<orl_messages::Plan> {
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no answer to request {sequence}:\n{}",
            planner.log()
        );
        if let Some(plan) = plans.wait_for_sample(Duration::from_millis(200)).unwrap()
            && plan.payload().request_sequence == sequence
        {
            return plan;
        }
    }
}

#[test]
fn orl_planner_plans_from_a_fresh_scene_estimate_waits_for_one_and_refuses_a_stale_one() {
    let namespace = format!("orltest_planner_perception_{}", std::process::id());
    let mut planner = spawn_planner(
        &namespace,
        &[
            "--scene-source",
            "perception",
            "--max-estimate-age",
            "0.5",
            "--estimate-wait",
            "1.0",
        ],
    );
    let ipc = Ipc::builder("orl-planner-test")
        .namespace(&namespace)
        .open()
        .unwrap();
    let requests = ipc.publisher(&PLAN_REQUEST).unwrap();
    let estimates = ipc.publisher(&SCENE_ESTIMATE).unwrap();
    let plans = ipc.subscriber(&PLAN).unwrap();
    // What perception would report for the scene of seed 9 (not the seed of the requests).
    let scene = orl_scenario::Scenario::load(orl_test_support::scenario("pick-place"))
        .unwrap()
        .instantiate(9)
        .unwrap();
    let cup = scene.object("cup").unwrap();
    let orl_scenario::Shape::Cuboid { half_extents } = cup.shape else {
        panic!("the cup is a box")
    };
    let q = cup.pose.rotation.quaternion();
    let publish = |sequence: u64, age_ns: u64| {
        estimates
            .publish_with(|e: &mut SceneEstimate| {
                e.sequence = sequence;
                e.capture_time_ns = orl_messages::clock::monotonic_ns() - age_ns;
                let mut o = ObjectEstimate::default();
                o.shape = ShapeClass::Box;
                o.pose = Pose {
                    position: cup.pose.translation.vector.into(),
                    orientation_xyzw: [q.i, q.j, q.k, q.w],
                };
                o.half_extents = half_extents.into();
                o.confidence = 0.9;
                e.push_object(o).unwrap();
            })
            .unwrap();
    };
    let send = |sequence: u64| {
        let mut r = PlanRequest::new("pick-place", 2, 60.0).unwrap();
        r.sequence = sequence;
        requests.send_copy(r).unwrap();
    };

    // Only an estimate older than the limit, and none younger within the wait: refused.
    publish(1, 2_000_000_000);
    std::thread::sleep(Duration::from_millis(100));
    let asked = Instant::now();
    send(1);
    let stale = answer_to(&plans, 1, &planner);
    assert_eq!(stale.payload().outcome, PlanOutcome::Infeasible);
    drop(stale);
    assert!(planner.log().contains("s old"), "{}", planner.log());
    assert!(
        asked.elapsed() >= Duration::from_millis(900),
        "refused after {:?}, before the wait was over",
        asked.elapsed()
    );

    // A request that comes before a young estimate waits for it (a run's first request
    // comes as soon as the processes are up).
    send(2);
    std::thread::sleep(Duration::from_millis(300));
    publish(2, 0);
    let waited = answer_to(&plans, 2, &planner);
    assert_eq!(waited.payload().outcome, PlanOutcome::Solved);
    drop(waited);
    std::thread::sleep(Duration::from_millis(600));

    publish(3, 0);
    std::thread::sleep(Duration::from_millis(100));
    send(3);
    let sample = answer_to(&plans, 3, &planner);
    let plan = sample.payload();
    assert_eq!(plan.outcome, PlanOutcome::Solved, "{plan:?}");
    // The pick goes to where the estimate put the cup.
    let pick = plan
        .actions()
        .iter()
        .find(|a| a.name.as_str() == "pick")
        .unwrap();
    let at = pick.args().nth(1).unwrap();
    let t = cup.pose.translation.vector;
    assert_eq!(at, format!("pose({:.3}, {:.3}, {:.3})", t.x, t.y, t.z));
    drop(sample);

    let status = planner
        .terminate(Duration::from_secs(10))
        .expect("orl-planner stops on SIGTERM");
    assert!(status.success(), "exit {status}:\n{}", planner.log());
}

#[test]
fn a_bundle_the_planner_cannot_use_stops_it_at_start_up_naming_the_file() {
    if !orl_test_support::onnxruntime() {
        return;
    }
    let namespace = format!("orltest_planner_skill_{}", std::process::id());
    let scenario = orl_test_support::scenario("retrieve");
    // EdgePush's bundle with its `[planning] observation` line taken out: its Θ reads an
    // image and no longer says which view the planner should render for it.
    let from = orl_test_support::workspace_root().join("models/edge-push");
    let bundle = orl_test_support::scratch(
        Path::new(env!("CARGO_TARGET_TMPDIR")),
        "planner-unusable-bundle",
    );
    for file in ["policy.onnx", "discriminator.onnx"] {
        std::fs::copy(from.join(file), bundle.join(file)).unwrap();
    }
    std::fs::create_dir_all(bundle.join("dataset")).unwrap();
    for entry in std::fs::read_dir(from.join("dataset")).unwrap().flatten() {
        std::fs::copy(entry.path(), bundle.join("dataset").join(entry.file_name())).unwrap();
    }
    let manifest = std::fs::read_to_string(from.join("skill.toml")).unwrap();
    let broken = manifest.replace("observation = \"top_down_depth\"\n", "");
    assert_ne!(broken, manifest, "the committed manifest names its view");
    std::fs::write(bundle.join("skill.toml"), broken).unwrap();
    let program = Path::new(env!("CARGO_BIN_EXE_orl-planner"));
    let args = [
        "--scenario",
        scenario.to_str().expect("a UTF-8 path"),
        "--namespace",
        &namespace,
        "--skill",
        bundle.to_str().expect("a UTF-8 path"),
    ];
    let mut planner = ChildProcess::spawn("orl-planner", &namespace, program, &args);
    let status = planner
        .wait_exit(Duration::from_secs(60))
        .unwrap_or_else(|| panic!("still running:\n{}", planner.log()));
    let log = planner.log();
    assert_eq!(status.code(), Some(2), "{log}");
    assert!(
        log.contains(&format!("{}", bundle.join("skill.toml").display()))
            && log.contains("planning.observation"),
        "{log}"
    );
}
