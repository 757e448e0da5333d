use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use base64::Engine;
use orl_messages::plan::{PlanOutcome, RequestKind};
use orl_messages::robot::{CommandMode, GripperAction, GripperCommand};
use orl_messages::scene::{ShapeClass, TableEdge, TablePlane};
use orl_messages::services::{
    DEPTH_FRAME, EXEC_EVENT, JOINT_COMMAND, LAUNCHER_HEARTBEAT, PLAN, PLAN_REQUEST, ROBOT_STATE,
    SCENE_ESTIMATE,
};
use orl_messages::*;
use orl_recording::{
    Attachment, FOXGLOVE_CHANNELS, ReadError, Recorder, RecordingFile, RunInfo, TOPICS,
};

fn state(i: u64) -> RobotState {
    RobotState {
        time_ns: 1_000_000 * i + 7,
        sequence: i,
        q: [0.1 * i as f64, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
        dq: [0.01; JOINTS],
        tau: [-1.5; JOINTS],
        tcp: Pose {
            position: [0.4, 0.1, 0.3],
            orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
        },
        gripper_width: 0.08,
    }
}

fn command(i: u64) -> JointCommand {
    JointCommand {
        time_ns: 1_000_000 * i + 9,
        sequence: i,
        mode: CommandMode::Velocity,
        values: [0.25; JOINTS],
        gripper: GripperCommand {
            action: GripperAction::Grasp,
            width: 0.03,
            speed: 0.1,
            force: 20.0,
        },
    }
}

fn fill_frame(f: &mut DepthFrame) {
    f.time_ns = 5_000_000;
    f.sequence = 3;
    f.intrinsics = CameraIntrinsics {
        fx: 426.0,
        fy: 426.0,
        cx: 32.0,
        cy: 24.0,
    };
    f.depth_unit_m = 0.001;
    f.camera_pose = Pose {
        position: [0.3, 0.0, 0.6],
        orientation_xyzw: [0.0, 1.0, 0.0, 0.0],
    };
    f.set_size(64, 48).unwrap();
    for (i, p) in f.pixels_mut().iter_mut().enumerate() {
        *p = (i % 1000) as u16 + 300;
    }
}

fn fill_scene(s: &mut SceneEstimate) {
    s.capture_time_ns = 5_000_000;
    s.sequence = 3;
    s.table = TablePlane {
        normal: [0.0, 0.0, 1.0],
        offset: 0.2,
    };
    s.push_edge(TableEdge {
        start: [0.3, -0.4, 0.2],
        end: [0.3, 0.4, 0.2],
    })
    .unwrap();
    for (id, shape) in [(1, ShapeClass::Box), (2, ShapeClass::Cylinder)] {
        let mut o = ObjectEstimate::default();
        o.id = id;
        o.shape = shape;
        o.pose = Pose {
            position: [0.5, 0.1 * id as f64, 0.25],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        };
        o.half_extents = [0.02, 0.02, 0.05];
        o.confidence = 0.9;
        o.set_hull(&[[0.48, 0.08], [0.52, 0.08], [0.52, 0.12], [0.48, 0.12]])
            .unwrap();
        s.push_object(o).unwrap();
    }
}

fn request() -> PlanRequest {
    let mut r = PlanRequest::new("pick-place", 1, 150.0).unwrap();
    r.sequence = 1;
    r.push_goal("(on cup high_table)").unwrap();
    r.kind = RequestKind::Refine;
    r.set_start(Some([0.2; JOINTS]));
    r.observed_after_ns = 4_000_000;
    r
}

fn fill_plan(p: &mut Plan) {
    p.request_sequence = 1;
    p.sequence = 1;
    p.time_ns = 6_000_000;
    p.planning_time_s = 0.4;
    p.outcome = PlanOutcome::Solved;
    let grasp = GripperCommand {
        action: GripperAction::Grasp,
        width: 0.03,
        speed: 0.1,
        force: 20.0,
    };
    p.push_action(
        "move",
        &["q0", "q1"],
        &[[0.0; JOINTS], [0.1; JOINTS]],
        GripperCommand::default(),
    )
    .unwrap();
    p.push_action(
        "pick",
        &["cup"],
        &[[0.1; JOINTS], [0.2; JOINTS], [0.3; JOINTS]],
        grasp,
    )
    .unwrap();
}

fn event() -> ExecEvent {
    ExecEvent {
        time_ns: 7_000_000,
        sequence: 1,
        kind: ExecEventKind::BackedOut,
        action_index: 2,
        fault: ExecFault::GraspMissed,
        message: FixedString::from_text("grasp held nothing").unwrap(),
    }
}

fn heartbeat(i: u64) -> Heartbeat {
    Heartbeat {
        time_ns: 50_000_000 * i,
        sequence: i,
        pid: 4242,
        process: FixedString::from_text("orl-run").unwrap(),
    }
}

fn run_info() -> RunInfo {
    RunInfo {
        metadata: BTreeMap::from([(
            "orl.run".to_owned(),
            BTreeMap::from([("seed".to_owned(), "1".to_owned())]),
        )]),
        attachments: vec![Attachment {
            name: "scenario.toml".into(),
            media_type: "application/toml".into(),
            data: b"name = \"x\"\n".to_vec(),
        }],
    }
}

#[test]
fn every_payload_type_round_trips_through_the_recorder_and_its_viewer_messages_are_valid() {
    let ns = orl_test_support::namespace("recording_round_trip");
    let dir = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "round_trip");
    let path = dir.join("run.mcap");
    let recorder = Recorder::start(&path, &ns, &run_info(), 64 << 20).unwrap();
    let ipc = Ipc::builder("round_trip_publisher")
        .namespace(&ns)
        .open()
        .unwrap();
    let states = ipc.publisher(&ROBOT_STATE).unwrap();
    let commands = ipc.publisher(&JOINT_COMMAND).unwrap();
    let frames = ipc.publisher(&DEPTH_FRAME).unwrap();
    let scenes = ipc.publisher(&SCENE_ESTIMATE).unwrap();
    let requests = ipc.publisher(&PLAN_REQUEST).unwrap();
    let plans = ipc.publisher(&PLAN).unwrap();
    let events = ipc.publisher(&EXEC_EVENT).unwrap();
    let beats = ipc.publisher(&LAUNCHER_HEARTBEAT).unwrap();
    // 200 states and commands: within the recorder's 256-sample buffer even if it sleeps.
    for i in 1..=200 {
        states.send_copy(state(i)).unwrap();
        commands.send_copy(command(i)).unwrap();
    }
    frames.publish_with(fill_frame).unwrap();
    scenes.publish_with(fill_scene).unwrap();
    requests.send_copy(request()).unwrap();
    plans.publish_with(fill_plan).unwrap();
    events.send_copy(event()).unwrap();
    for i in 1..=3 {
        beats.send_copy(heartbeat(i)).unwrap();
    }
    std::thread::sleep(Duration::from_millis(100));
    let summary = recorder.finish().unwrap();
    let counts: Vec<(&str, u64, u64, u64)> = summary
        .topics
        .iter()
        .map(|t| (t.topic, t.recorded, t.dropped, t.sequence_gaps))
        .collect();
    assert_eq!(
        counts,
        [
            ("orl/robot_state", 200, 0, 0),
            ("orl/joint_command", 200, 0, 0),
            ("orl/depth_frame", 1, 0, 0),
            ("orl/scene_estimate", 1, 0, 0),
            ("orl/plan_request", 1, 0, 0),
            ("orl/plan", 1, 0, 0),
            ("orl/exec_event", 1, 0, 0),
            ("orl/launcher/heartbeat", 3, 0, 0),
        ],
        "{}",
        summary.report()
    );
    assert!(summary.report().contains("orl/robot_state"));

    let file = RecordingFile::open(&path).unwrap();
    let decoded = file.decoded::<RobotState>().unwrap();
    assert_eq!(decoded.len(), 200);
    for (i, (log_ns, s)) in decoded.iter().enumerate() {
        assert_eq!(**s, state(i as u64 + 1));
        assert_eq!(*log_ns, s.time_ns, "logged at the measurement time");
    }
    let decoded = file.decoded::<JointCommand>().unwrap();
    assert!(
        decoded
            .iter()
            .enumerate()
            .all(|(i, (_, c))| **c == command(i as u64 + 1))
    );
    let mut frame = placement::boxed_default::<DepthFrame>();
    fill_frame(&mut frame);
    assert_eq!(*file.decoded::<DepthFrame>().unwrap()[0].1, *frame);
    let mut scene = placement::boxed_default::<SceneEstimate>();
    fill_scene(&mut scene);
    let (log_ns, recorded) = &file.decoded::<SceneEstimate>().unwrap()[0];
    assert_eq!(**recorded, *scene);
    assert_eq!(*log_ns, 5_000_000, "logged at the frame's capture time");
    let (log_ns, recorded) = &file.decoded::<PlanRequest>().unwrap()[0];
    assert_eq!(**recorded, request());
    assert!(
        *log_ns > 0,
        "a request carries no time: logged when received"
    );
    let mut plan = placement::boxed_default::<Plan>();
    fill_plan(&mut plan);
    assert_eq!(*file.decoded::<Plan>().unwrap()[0].1, *plan);
    assert_eq!(*file.decoded::<ExecEvent>().unwrap()[0].1, event());
    let beats_back = file.decoded::<Heartbeat>().unwrap();
    assert_eq!(*beats_back[2].1, heartbeat(3));

    assert_eq!(
        file.metadata("orl.run").unwrap().unwrap()["seed"],
        "1".to_owned()
    );
    assert_eq!(
        file.attachment("scenario.toml").unwrap().unwrap(),
        b"name = \"x\"\n"
    );
    assert!(file.metadata("absent").unwrap().is_none());

    // Every channel is there with its schema, the raw ones naming their layout.
    let channels = file.channels().unwrap();
    for t in &TOPICS {
        let c = channels.iter().find(|c| c.topic == t.name).unwrap();
        assert_eq!(c.message_encoding, "orl-repr-c");
        assert_eq!(c.schema_name, (t.layout)().type_name);
        let layout: serde_json::Value = serde_json::from_slice(&c.schema).unwrap();
        assert_eq!(layout["size"], (t.layout)().size);
    }
    for f in &FOXGLOVE_CHANNELS {
        let c = channels
            .iter()
            .find(|c| c.topic == f.topic)
            .unwrap_or_else(|| panic!("no viewer channel {}", f.topic));
        assert_eq!(
            (c.message_encoding.as_str(), c.schema_encoding.as_str()),
            ("json", "jsonschema")
        );
        let schema: serde_json::Value = serde_json::from_slice(&c.schema).unwrap();
        assert_eq!(schema["type"], "object", "{}", f.schema_name);
        // Every message has the fields its schema requires.
        for (_, m) in file.json(f.topic).unwrap() {
            for field in schema["required"].as_array().unwrap() {
                assert!(
                    m.get(field.as_str().unwrap()).is_some(),
                    "{} lacks {field}: {m}",
                    f.topic
                );
            }
        }
    }
    let image = &file.json("/camera/depth").unwrap()[0].1;
    assert_eq!(
        (image["width"].as_u64(), image["height"].as_u64()),
        (Some(64), Some(48))
    );
    assert_eq!(image["encoding"], "16UC1");
    let data = base64::engine::general_purpose::STANDARD
        .decode(image["data"].as_str().unwrap())
        .unwrap();
    assert_eq!(data.len(), 64 * 48 * 2);
    assert_eq!(u16::from_le_bytes([data[2], data[3]]), frame.pixels()[1]);
    let update = &file.json("/perception/scene").unwrap()[0].1;
    let entity = &update["entities"][0];
    assert_eq!(entity["cubes"].as_array().unwrap().len(), 1);
    assert_eq!(entity["cylinders"].as_array().unwrap().len(), 1);
    assert_eq!(entity["cubes"][0]["size"]["z"], 0.1);
    // Two hulls (loops) and the edges (a list).
    assert_eq!(entity["lines"].as_array().unwrap().len(), 3);
    assert_eq!(entity["lines"][0]["points"][0]["z"], 0.2);
    let joints = &file.json("/robot/joint_states").unwrap()[5].1;
    assert_eq!(joints["name"][6], "panda_joint7");
    assert_eq!(joints["position"][0], 0.6000000000000001);
    let trajectory = &file.json("/planner/plan").unwrap()[0].1;
    assert_eq!(
        trajectory["actions"][1]["waypoints"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    assert_eq!(trajectory["actions"][1]["gripper"], "grasp");
    let log = &file.json("/executive/log").unwrap()[0].1;
    assert_eq!(log["level"], 3);
    assert!(
        log["message"]
            .as_str()
            .unwrap()
            .contains("grasp held nothing")
    );
    orl_test_support::clean_up(&ns);
}

/// An MCAP file whose robot-state channel names another layout.
fn file_of_another_layout(path: &Path) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(path).unwrap(),
    ))
    .unwrap();
    let schema = serde_json::json!({
        "type": "orl_messages::robot::RobotState", "size": 999, "align": 8, "layout_version": 1,
    });
    let id = w
        .add_schema(
            "orl_messages::robot::RobotState",
            "orl-layout",
            schema.to_string().as_bytes(),
        )
        .unwrap();
    let channel = w
        .add_channel(id, "orl/robot_state", "orl-repr-c", &BTreeMap::new())
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 1,
            log_time: 1,
            publish_time: 1,
        },
        &[0u8; 999],
    )
    .unwrap();
    w.finish().unwrap();
}

#[test]
fn a_file_of_another_layout_a_missing_topic_or_no_file_is_refused_by_name() {
    let dir = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "layout");
    let path = dir.join("other.mcap");
    file_of_another_layout(&path);
    let file = RecordingFile::open(&path).unwrap();
    let err = file.decoded::<RobotState>().unwrap_err();
    assert!(matches!(err, ReadError::Layout { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("other.mcap"), "{text}");
    assert!(text.contains("999 bytes"), "{text}");
    assert!(
        text.contains(&format!("{} bytes", core::mem::size_of::<RobotState>())),
        "{text}"
    );
    let err = file.decoded::<DepthFrame>().unwrap_err();
    assert!(
        matches!(&err, ReadError::NoChannel { topic, .. } if topic == "orl/depth_frame"),
        "{err}"
    );
    assert!(
        err.to_string().contains("orl/robot_state"),
        "lists what is there: {err}"
    );
    let missing = dir.join("missing.mcap");
    let err = RecordingFile::open(&missing).err().unwrap();
    assert!(err.to_string().contains("missing.mcap"), "{err}");
    let not_mcap = dir.join("text.mcap");
    std::fs::write(&not_mcap, "not an mcap file").unwrap();
    let err = RecordingFile::open(&not_mcap).err().unwrap();
    assert!(matches!(err, ReadError::Mcap { .. }), "{err}");
}
