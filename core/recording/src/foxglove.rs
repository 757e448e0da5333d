//! What a person sees of a run in Foxglove (or another viewer of its well-known schemas): JSON
//! messages with their JSON Schema (`jsonschema` encoding; bytes as base64 strings marked
//! `"contentEncoding": "base64"`, times as `{sec, nsec}`, as Foxglove's convention says).

use base64::Engine;
use orl_messages::plan::PlanOutcome;
use orl_messages::robot::{CommandMode, GripperAction};
use orl_messages::scene::ShapeClass;
use orl_messages::{
    DepthFrame, ExecEvent, ExecEventKind, Heartbeat, JOINTS, JointCommand, Plan, PlanRequest, Pose,
    RobotState, SceneEstimate,
};
use serde_json::{Value, json};

/// One viewer channel: its topic and JSON Schema.
#[derive(Debug, Clone, Copy)]
pub struct FoxgloveChannel {
    pub topic: &'static str,
    pub schema_name: &'static str,
    pub schema: &'static str,
}

macro_rules! with_time {
    ($body:literal) => {
        concat!(
            r##"{"$defs":{"Time":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]},"##,
            r##""Vector3":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]},"##,
            r##""Quaternion":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]},"##,
            r##""Pose":{"type":"object","properties":{"position":{"$ref":"#/$defs/Vector3"},"orientation":{"$ref":"#/$defs/Quaternion"}},"required":["position","orientation"]},"##,
            r##""Color":{"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}},"required":["r","g","b","a"]}},"##,
            $body,
            "}"
        )
    };
}

/// Index of each viewer channel in [`FOXGLOVE_CHANNELS`].
pub(crate) const DEPTH_IMAGE: usize = 0;
pub(crate) const CAMERA_FRAME: usize = 1;
pub(crate) const SCENE: usize = 2;
pub(crate) const JOINT_STATES: usize = 3;
pub(crate) const JOINT_COMMANDS: usize = 4;
pub(crate) const PLANS: usize = 5;
pub(crate) const PLAN_REQUESTS: usize = 6;
pub(crate) const EXEC_LOG: usize = 7;
pub(crate) const HEARTBEATS: usize = 8;

/// Every viewer channel of a recording.
pub const FOXGLOVE_CHANNELS: [FoxgloveChannel; 9] = [
    FoxgloveChannel {
        topic: "/camera/depth",
        schema_name: "foxglove.RawImage",
        schema: with_time!(
            r##""title":"foxglove.RawImage","type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"frame_id":{"type":"string"},"width":{"type":"integer"},"height":{"type":"integer"},"encoding":{"type":"string"},"step":{"type":"integer"},"data":{"type":"string","contentEncoding":"base64"}},"required":["timestamp","frame_id","width","height","encoding","step","data"]"##
        ),
    },
    FoxgloveChannel {
        topic: "/tf",
        schema_name: "foxglove.FrameTransform",
        schema: with_time!(
            r##""title":"foxglove.FrameTransform","type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"$ref":"#/$defs/Vector3"},"rotation":{"$ref":"#/$defs/Quaternion"}},"required":["timestamp","parent_frame_id","child_frame_id","translation","rotation"]"##
        ),
    },
    FoxgloveChannel {
        topic: "/perception/scene",
        schema_name: "foxglove.SceneUpdate",
        schema: with_time!(
            r##""title":"foxglove.SceneUpdate","type":"object","properties":{"deletions":{"type":"array"},"entities":{"type":"array","items":{"type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"frame_id":{"type":"string"},"id":{"type":"string"},"lifetime":{"$ref":"#/$defs/Time"},"frame_locked":{"type":"boolean"},"metadata":{"type":"array"},"arrows":{"type":"array"},"cubes":{"type":"array","items":{"type":"object","properties":{"pose":{"$ref":"#/$defs/Pose"},"size":{"$ref":"#/$defs/Vector3"},"color":{"$ref":"#/$defs/Color"}}}},"spheres":{"type":"array","items":{"type":"object","properties":{"pose":{"$ref":"#/$defs/Pose"},"size":{"$ref":"#/$defs/Vector3"},"color":{"$ref":"#/$defs/Color"}}}},"cylinders":{"type":"array","items":{"type":"object","properties":{"pose":{"$ref":"#/$defs/Pose"},"size":{"$ref":"#/$defs/Vector3"},"bottom_scale":{"type":"number"},"top_scale":{"type":"number"},"color":{"$ref":"#/$defs/Color"}}}},"lines":{"type":"array","items":{"type":"object","properties":{"type":{"type":"integer","description":"0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},"pose":{"$ref":"#/$defs/Pose"},"thickness":{"type":"number"},"scale_invariant":{"type":"boolean"},"points":{"type":"array","items":{"$ref":"#/$defs/Vector3"}},"color":{"$ref":"#/$defs/Color"},"colors":{"type":"array"},"indices":{"type":"array"}}}},"triangles":{"type":"array"},"texts":{"type":"array"},"models":{"type":"array"}},"required":["timestamp","frame_id","id","lifetime","frame_locked","metadata","arrows","cubes","spheres","cylinders","lines","triangles","texts","models"]}}},"required":["deletions","entities"]"##
        ),
    },
    FoxgloveChannel {
        topic: "/robot/joint_states",
        schema_name: "orl.JointStates",
        schema: with_time!(
            r##""title":"orl.JointStates","description":"The measured arm (ROBOT_STATE): joint names with positions (rad), velocities (rad/s), torques (Nm), and the hand's opening (m).","type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"sequence":{"type":"integer"},"name":{"type":"array","items":{"type":"string"}},"position":{"type":"array","items":{"type":"number"}},"velocity":{"type":"array","items":{"type":"number"}},"effort":{"type":"array","items":{"type":"number"}},"gripper_width":{"type":"number"},"tcp":{"$ref":"#/$defs/Pose"}},"required":["timestamp","sequence","name","position","velocity","effort","gripper_width","tcp"]"##
        ),
    },
    FoxgloveChannel {
        topic: "/robot/joint_commands",
        schema_name: "orl.JointCommand",
        schema: with_time!(
            r##""title":"orl.JointCommand","description":"The executive's 1 kHz command (JOINT_COMMAND): positions (rad) or velocities (rad/s) per joint, and the hand command.","type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"sequence":{"type":"integer"},"mode":{"type":"string","enum":["position","velocity"]},"name":{"type":"array","items":{"type":"string"}},"values":{"type":"array","items":{"type":"number"}},"gripper":{"type":"object","properties":{"action":{"type":"string"},"width":{"type":"number"},"speed":{"type":"number"},"force":{"type":"number"}}}},"required":["timestamp","sequence","mode","name","values","gripper"]"##
        ),
    },
    FoxgloveChannel {
        topic: "/planner/plan",
        schema_name: "orl.PlannedTrajectory",
        schema: with_time!(
            r##""title":"orl.PlannedTrajectory","description":"A plan (PLAN): each action with its arguments, hand command and joint path (waypoints of the joints in joint_names, rad).","type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"request_sequence":{"type":"integer"},"sequence":{"type":"integer"},"outcome":{"type":"string"},"planning_time_s":{"type":"number"},"reason":{"type":"string"},"skill":{"type":"string"},"joint_names":{"type":"array","items":{"type":"string"}},"actions":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"args":{"type":"array","items":{"type":"string"}},"gripper":{"type":"string"},"gripper_width":{"type":"number"},"min_duration_s":{"type":"number"},"waypoints":{"type":"array","items":{"type":"array","items":{"type":"number"}}}},"required":["name","args","waypoints"]}}},"required":["timestamp","request_sequence","sequence","outcome","actions","joint_names"]"##
        ),
    },
    FoxgloveChannel {
        topic: "/planner/request",
        schema_name: "orl.PlanRequest",
        schema: with_time!(
            r##""title":"orl.PlanRequest","type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"sequence":{"type":"integer"},"scenario":{"type":"string"},"seed":{"type":"integer"},"kind":{"type":"string"},"goals":{"type":"array","items":{"type":"string"}},"skill":{"type":"string"},"skill_step":{"type":"integer"},"start":{"type":["array","null"],"items":{"type":"number"}},"observed_after_ns":{"type":"integer"},"time_limit_s":{"type":"number"}},"required":["timestamp","sequence","scenario","seed","kind","goals"]"##
        ),
    },
    FoxgloveChannel {
        topic: "/executive/log",
        schema_name: "foxglove.Log",
        schema: with_time!(
            r##""title":"foxglove.Log","type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"level":{"type":"integer","description":"1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"},"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer"}},"required":["timestamp","level","message","name","file","line"]"##
        ),
    },
    FoxgloveChannel {
        topic: "/launcher/heartbeat",
        schema_name: "orl.Heartbeat",
        schema: with_time!(
            r##""title":"orl.Heartbeat","type":"object","properties":{"timestamp":{"$ref":"#/$defs/Time"},"sequence":{"type":"integer"},"pid":{"type":"integer"},"process":{"type":"string"}},"required":["timestamp","sequence","pid","process"]"##
        ),
    },
];

/// The viewer messages of one recorded payload: (channel index, JSON bytes).
#[derive(Debug, Default)]
pub(crate) struct FoxgloveOut {
    pub messages: Vec<(usize, Vec<u8>)>,
}

impl FoxgloveOut {
    fn push(&mut self, channel: usize, value: &Value) {
        // Serialising a `Value` cannot fail (string keys, finite or null numbers).
        if let Ok(bytes) = serde_json::to_vec(value) {
            self.messages.push((channel, bytes));
        }
    }
}

/// What a type turns into for a viewer.
pub(crate) trait FoxgloveOf {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut);
}

fn time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

const JOINT_NAMES: [&str; JOINTS] = [
    "panda_joint1",
    "panda_joint2",
    "panda_joint3",
    "panda_joint4",
    "panda_joint5",
    "panda_joint6",
    "panda_joint7",
];

fn vector(v: [f64; 3]) -> Value {
    json!({"x": v[0], "y": v[1], "z": v[2]})
}

fn pose(p: &Pose) -> Value {
    let q = p.orientation_xyzw;
    json!({"position": vector(p.position), "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}})
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn gripper_action(a: GripperAction) -> &'static str {
    match a {
        GripperAction::Hold => "hold",
        GripperAction::Move => "move",
        GripperAction::Grasp => "grasp",
    }
}

impl FoxgloveOf for RobotState {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut) {
        out.push(
            JOINT_STATES,
            &json!({
                "timestamp": time(log_ns),
                "sequence": self.sequence,
                "name": JOINT_NAMES,
                "position": self.q,
                "velocity": self.dq,
                "effort": self.tau,
                "gripper_width": self.gripper_width,
                "tcp": pose(&self.tcp),
            }),
        );
    }
}

impl FoxgloveOf for JointCommand {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut) {
        out.push(
            JOINT_COMMANDS,
            &json!({
                "timestamp": time(log_ns),
                "sequence": self.sequence,
                "mode": match self.mode {
                    CommandMode::Position => "position",
                    CommandMode::Velocity => "velocity",
                },
                "name": JOINT_NAMES,
                "values": self.values,
                "gripper": {
                    "action": gripper_action(self.gripper.action),
                    "width": self.gripper.width,
                    "speed": self.gripper.speed,
                    "force": self.gripper.force,
                },
            }),
        );
    }
}

impl FoxgloveOf for DepthFrame {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut) {
        // 16UC1 in raw units (depth_unit_m each), little-endian as the machine writes them.
        let mut bytes = Vec::with_capacity(self.pixels().len() * 2);
        for p in self.pixels() {
            bytes.extend_from_slice(&p.to_le_bytes());
        }
        out.push(
            DEPTH_IMAGE,
            &json!({
                "timestamp": time(log_ns),
                "frame_id": "camera",
                "width": self.width(),
                "height": self.height(),
                "encoding": "16UC1",
                "step": self.width() * 2,
                "data": base64::engine::general_purpose::STANDARD.encode(&bytes),
            }),
        );
        let q = self.camera_pose.orientation_xyzw;
        out.push(
            CAMERA_FRAME,
            &json!({
                "timestamp": time(log_ns),
                "parent_frame_id": "base",
                "child_frame_id": "camera",
                "translation": vector(self.camera_pose.position),
                "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
            }),
        );
    }
}

/// Height of the table plane `normal . x = offset` at (x, y); the plane's own offset where it
/// is vertical (a corrupt estimate) so that nothing divides by zero.
fn table_z(scene: &SceneEstimate, x: f64, y: f64) -> f64 {
    let n = scene.table.normal;
    if n[2].abs() < 1e-6 {
        return scene.table.offset;
    }
    (scene.table.offset - n[0] * x - n[1] * y) / n[2]
}

impl FoxgloveOf for SceneEstimate {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut) {
        let (mut cubes, mut cylinders, mut spheres, mut lines) = (vec![], vec![], vec![], vec![]);
        let object_color = color(0.2, 0.6, 1.0, 0.6);
        for o in self.objects() {
            let h = o.half_extents;
            let size = vector([2.0 * h[0], 2.0 * h[1], 2.0 * h[2]]);
            match o.shape {
                ShapeClass::Box | ShapeClass::Unknown => {
                    cubes.push(json!({"pose": pose(&o.pose), "size": size, "color": object_color}))
                }
                ShapeClass::Cylinder => cylinders.push(json!({
                    "pose": pose(&o.pose), "size": size, "bottom_scale": 1.0, "top_scale": 1.0,
                    "color": object_color,
                })),
                ShapeClass::Sphere => spheres
                    .push(json!({"pose": pose(&o.pose), "size": size, "color": object_color})),
            }
            let hull: Vec<Value> = o
                .hull()
                .iter()
                .map(|&[x, y]| vector([x, y, table_z(self, x, y)]))
                .collect();
            if !hull.is_empty() {
                lines.push(json!({
                    "type": 1, "pose": pose(&Pose::IDENTITY), "thickness": 0.004,
                    "scale_invariant": false, "points": hull, "color": color(1.0, 0.8, 0.0, 1.0),
                    "colors": [], "indices": [],
                }));
            }
        }
        let edges: Vec<Value> = self
            .edges()
            .iter()
            .flat_map(|e| [vector(e.start), vector(e.end)])
            .collect();
        if !edges.is_empty() {
            lines.push(json!({
                "type": 2, "pose": pose(&Pose::IDENTITY), "thickness": 0.006,
                "scale_invariant": false, "points": edges, "color": color(1.0, 0.2, 0.2, 1.0),
                "colors": [], "indices": [],
            }));
        }
        // One entity, replaced by each estimate (same id, no lifetime).
        out.push(
            SCENE,
            &json!({
                "deletions": [],
                "entities": [{
                    "timestamp": time(log_ns),
                    "frame_id": "base",
                    "id": "scene_estimate",
                    "lifetime": time(0),
                    "frame_locked": false,
                    "metadata": [
                        {"key": "sequence", "value": self.sequence.to_string()},
                        {"key": "objects", "value": self.objects().len().to_string()},
                    ],
                    "arrows": [], "cubes": cubes, "spheres": spheres, "cylinders": cylinders,
                    "lines": lines, "triangles": [], "texts": [], "models": [],
                }],
            }),
        );
    }
}

fn outcome(o: PlanOutcome) -> &'static str {
    match o {
        PlanOutcome::Empty => "empty",
        PlanOutcome::Solved => "solved",
        PlanOutcome::Infeasible => "infeasible",
        PlanOutcome::TimedOut => "timed_out",
        PlanOutcome::Done => "done",
        PlanOutcome::Survey => "survey",
    }
}

impl FoxgloveOf for Plan {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut) {
        let actions: Vec<Value> = self
            .actions()
            .iter()
            .enumerate()
            .map(|(i, a)| {
                json!({
                    "name": a.name.as_str(),
                    "args": a.args().collect::<Vec<_>>(),
                    "gripper": gripper_action(a.gripper.action),
                    "gripper_width": a.gripper.width,
                    "min_duration_s": a.min_duration_s,
                    "waypoints": self.path(i),
                })
            })
            .collect();
        out.push(
            PLANS,
            &json!({
                "timestamp": time(log_ns),
                "request_sequence": self.request_sequence,
                "sequence": self.sequence,
                "outcome": outcome(self.outcome),
                "planning_time_s": self.planning_time_s,
                "reason": self.reason.as_str(),
                "skill": self.skill.skill.as_str(),
                "joint_names": JOINT_NAMES,
                "actions": actions,
            }),
        );
    }
}

impl FoxgloveOf for PlanRequest {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut) {
        out.push(
            PLAN_REQUESTS,
            &json!({
                "timestamp": time(log_ns),
                "sequence": self.sequence,
                "scenario": self.scenario.as_str(),
                "seed": self.seed,
                "kind": format!("{:?}", self.kind),
                "goals": self.goals().iter().map(|g| g.as_str()).collect::<Vec<_>>(),
                "skill": self.skill.skill.as_str(),
                "skill_step": self.skill.step,
                "start": self.start(),
                "observed_after_ns": self.observed_after_ns,
                "time_limit_s": self.time_limit_s,
            }),
        );
    }
}

impl FoxgloveOf for ExecEvent {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut) {
        let level = match self.kind {
            ExecEventKind::Failed => 4,
            ExecEventKind::Stopped | ExecEventKind::Watchdog | ExecEventKind::BackedOut => 3,
            _ => 2,
        };
        let action = if self.action_index == u32::MAX {
            String::new()
        } else {
            format!(" (action {})", self.action_index)
        };
        out.push(
            EXEC_LOG,
            &json!({
                "timestamp": time(log_ns),
                "level": level,
                "message": format!("{:?}{action}: {} [fault {:?}]", self.kind, self.message, self.fault),
                "name": "orl-executive",
                "file": "",
                "line": 0,
            }),
        );
    }
}

impl FoxgloveOf for Heartbeat {
    fn foxglove(&self, log_ns: u64, out: &mut FoxgloveOut) {
        out.push(
            HEARTBEATS,
            &json!({
                "timestamp": time(log_ns),
                "sequence": self.sequence,
                "pid": self.pid,
                "process": self.process.as_str(),
            }),
        );
    }
}
