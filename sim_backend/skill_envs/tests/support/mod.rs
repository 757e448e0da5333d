//! Scenes and environments for the tests.

#![allow(dead_code)]

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use orl_scenario::{Scenario, SceneInstance};
use orl_skill_envs::Env;

pub fn scenario(name: &str) -> Scenario {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"));
    Scenario::load(path).unwrap_or_else(|e| panic!("{e}"))
}

/// Moves object `name` of `scene` to `(x, y)` with yaw `yaw`, resting on its table.
pub fn place(scene: &mut SceneInstance, name: &str, x: f64, y: f64, yaw: f64) {
    let top = {
        let o = scene.object(name).expect("object");
        scene.table(&o.support).expect("support").top_z()
    };
    let o = scene
        .objects
        .iter_mut()
        .find(|o| o.name == name)
        .expect("object");
    o.pose = Isometry3::from_parts(
        Translation3::new(x, y, top + o.shape.half_height()),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
}

/// Successes of the environment's demonstrator over one episode per seed.
pub fn demonstrator_successes(env: &mut impl Env, seeds: impl IntoIterator<Item = u64>) -> usize {
    let mut successes = 0;
    for seed in seeds {
        env.reset(seed).unwrap();
        loop {
            let step = env.step(&env.demonstration().unwrap()).unwrap();
            if step.terminated || step.truncated {
                successes += usize::from(step.info.success);
                break;
            }
        }
    }
    successes
}
