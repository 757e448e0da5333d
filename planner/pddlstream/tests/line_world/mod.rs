//! A one-dimensional continuous pick-and-place world with real streams, shared by the
//! adaptive-planning tests and benchmarks.

#![allow(dead_code)]

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use orl_pddlstream::stream::{Fact, Sampler, StreamMap, StreamProblem, StreamResult, Value};
use rand::Rng;

/// A pose (centre of a block) on the line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose(pub f64);

/// A robot configuration: its position on the line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conf(pub f64);

/// Geometry of one scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Movable blocks: name, width, initial centre.
    pub blocks: Vec<(&'static str, f64, f64)>,
    /// Fixed obstacles: name, width, centre.
    pub obstacles: Vec<(&'static str, f64, f64)>,
    /// Regions: name, [lo, hi]; `finite` regions offer only their listed slots.
    pub regions: Vec<(&'static str, f64, f64)>,
    pub finite_slots: HashMap<&'static str, Vec<f64>>,
    /// The robot cannot cross this x (a wall), if set.
    pub wall: Option<f64>,
    pub robot: f64,
    /// Inverse kinematics fails on its first call for every pose (and succeeds after).
    pub flaky_ik: bool,
    /// Inverse kinematics fails for every pose farther than this from the origin.
    pub reach: Option<f64>,
    pub goal: Vec<(&'static str, &'static str)>,
}

pub fn pose_of(v: &Value) -> f64 {
    v.downcast_ref::<Pose>().map(|p| p.0).expect("a pose")
}

pub fn conf_of(v: &Value) -> f64 {
    v.downcast_ref::<Conf>()
        .map(|p| p.0)
        .unwrap_or_else(|| panic!("not a configuration: {v:?}"))
}

impl Scene {
    pub fn width(&self, b: &str) -> f64 {
        self.blocks
            .iter()
            .chain(&self.obstacles)
            .find(|x| x.0 == b)
            .map(|x| x.1)
            .expect("known block")
    }

    pub fn problem(&self) -> StreamProblem {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/domains/line/");
        let d = std::fs::read_to_string(format!("{dir}domain.pddl")).unwrap();
        let s = std::fs::read_to_string(format!("{dir}stream.pddl")).unwrap();
        let mut init = vec![
            Fact::new("HandEmpty", []),
            Fact::new("AtConf", [Value::custom(Conf(self.robot))]),
        ];
        for &(b, _, x) in &self.blocks {
            let p = Value::custom(Pose(x));
            init.push(Fact::new("Block", [b.into()]));
            init.push(Fact::new("Pose", [b.into(), p.clone()]));
            init.push(Fact::new("AtPose", [b.into(), p]));
        }
        for &(b, _, x) in &self.obstacles {
            let p = Value::custom(Pose(x));
            init.push(Fact::new("Obstacle", [b.into()]));
            init.push(Fact::new("Pose", [b.into(), p.clone()]));
            init.push(Fact::new("AtPose", [b.into(), p]));
        }
        let robot = init[1].args[0].clone();
        init.push(Fact::new("Conf", [robot]));
        for &(r, _, _) in &self.regions {
            init.push(Fact::new("Region", [r.into()]));
        }
        let goal = self
            .goal
            .iter()
            .map(|&(b, r)| Fact::new("In", [b.into(), r.into()]));
        StreamProblem::parse(&d, "line/domain.pddl", &s, "line/stream.pddl")
            .unwrap()
            .with_init(init)
            .with_goal_facts(goal)
    }

    /// Streams over this scene. `calls` counts calls per stream for the tests.
    pub fn streams(&self, calls: Arc<Mutex<HashMap<String, usize>>>) -> StreamMap {
        let scene = Arc::new(self.clone());
        let count = move |name: &str| {
            *calls.lock().unwrap().entry(name.to_string()).or_default() += 1;
        };
        let (s1, s2, s3, s4) = (scene.clone(), scene.clone(), scene.clone(), scene);
        let mut tried: Vec<u64> = Vec::new();
        let (c1, c2, c3, c4) = (count.clone(), count.clone(), count.clone(), count);
        let mut offered: HashMap<(String, String), usize> = HashMap::new();
        StreamMap::new()
            .stream(
                "sample-pose",
                Sampler::new(move |rng, inputs: &[Value]| {
                    c1("sample-pose");
                    let (b, r) = (inputs[0].as_name().unwrap(), inputs[1].as_name().unwrap());
                    let w = s1.width(b);
                    if let Some(slots) = s1.finite_slots.get(r) {
                        let k = offered.entry((b.to_string(), r.to_string())).or_default();
                        let out = slots
                            .get(*k)
                            .map(|&x| vec![vec![Value::custom(Pose(x))]])
                            .unwrap_or_default();
                        *k += 1;
                        return StreamResult {
                            exhausted: *k >= slots.len(),
                            outputs: out,
                        };
                    }
                    let &(_, lo, hi) = s1.regions.iter().find(|x| x.0 == r).unwrap();
                    if hi - lo < w {
                        return StreamResult::exhausted();
                    }
                    let x = rng.random_range(lo + w / 2.0..=hi - w / 2.0);
                    StreamResult::some(vec![vec![Value::custom(Pose(x))]])
                }),
            )
            .stream("inverse-kinematics", move |inputs: &[Value]| {
                c2("inverse-kinematics");
                let x = pose_of(&inputs[1]);
                if s2.reach.is_some_and(|r| x.abs() > r) {
                    return StreamResult::exhausted();
                }
                if s2.flaky_ik && !tried.contains(&x.to_bits()) {
                    tried.push(x.to_bits());
                    return StreamResult::none();
                }
                // The gripper sits right above the block's centre: one solution.
                StreamResult::last(vec![vec![Value::custom(Conf(x))]])
            })
            .stream("plan-motion", move |inputs: &[Value]| {
                c3("plan-motion");
                let (a, b) = (conf_of(&inputs[0]), conf_of(&inputs[1]));
                let blocked = s3.wall.is_some_and(|w| (a - w) * (b - w) < 0.0);
                StreamResult::test(!blocked)
            })
            .stream("test-cfree", move |inputs: &[Value]| {
                c4("test-cfree");
                let (b, p, b2, p2) = (
                    inputs[0].as_name().unwrap(),
                    pose_of(&inputs[1]),
                    inputs[2].as_name().unwrap(),
                    pose_of(&inputs[3]),
                );
                let gap = (s4.width(b) + s4.width(b2)) / 2.0;
                StreamResult::test((p - p2).abs() >= gap - 1e-9)
            })
            .function("dist", move |inputs: &[Value]| {
                Some((conf_of(&inputs[0]) - conf_of(&inputs[1])).abs())
            })
            .info(
                "dist",
                orl_pddlstream::stream::StreamInfo {
                    optimistic_value: 0.0,
                    ..Default::default()
                },
            )
    }
}

/// One block from the start region to the goal region, free space.
pub fn transfer() -> Scene {
    Scene {
        blocks: vec![("b1", 1.0, 0.0)],
        obstacles: vec![],
        regions: vec![("start", -1.0, 1.0), ("goal", 4.0, 6.0)],
        finite_slots: HashMap::new(),
        wall: None,
        robot: -2.0,
        flaky_ik: false,
        reach: None,
        goal: vec![("b1", "goal")],
    }
}

/// The goal region holds an obstacle in its middle: only about a third of the sampled
/// placements are collision free.
pub fn cluttered() -> Scene {
    Scene {
        obstacles: vec![("rock", 1.0, 5.0)],
        regions: vec![("start", -1.0, 1.0), ("goal", 3.0, 7.0)],
        ..transfer()
    }
}

/// Two blocks must both end in the goal region without overlapping.
pub fn two_blocks() -> Scene {
    Scene {
        blocks: vec![("b1", 1.0, 0.0), ("b2", 1.0, -1.5)],
        regions: vec![("start", -2.5, 1.0), ("goal", 4.0, 7.0)],
        goal: vec![("b1", "goal"), ("b2", "goal")],
        ..transfer()
    }
}

/// The shelf offers a single slot, occupied by an obstacle: provably infeasible once the
/// slot stream is exhausted.
pub fn blocked_shelf() -> Scene {
    Scene {
        obstacles: vec![("box", 1.0, 10.5)],
        regions: vec![("start", -1.0, 1.0), ("shelf", 10.0, 11.0)],
        finite_slots: HashMap::from([("shelf", vec![10.5]), ("start", vec![0.0])]),
        goal: vec![("b1", "shelf")],
        ..transfer()
    }
}

/// The goal lies behind a wall the robot cannot cross; the pose sampler never runs dry,
/// so only the time limit ends the search.
pub fn behind_wall() -> Scene {
    Scene {
        regions: vec![("start", -1.0, 1.0), ("goal", 9.0, 10.0)],
        wall: Some(8.0),
        ..transfer()
    }
}

/// Three blocks into a goal region that also holds an obstacle.
pub fn three_blocks() -> Scene {
    Scene {
        blocks: vec![("b1", 1.0, 0.0), ("b2", 1.0, -1.5), ("b3", 1.0, -3.0)],
        obstacles: vec![("rock", 1.0, 6.0)],
        regions: vec![("start", -3.5, 1.0), ("goal", 4.0, 9.0)],
        goal: vec![("b1", "goal"), ("b2", "goal"), ("b3", "goal")],
        ..transfer()
    }
}
