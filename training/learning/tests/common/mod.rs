//! Shared by the integration tests: a 2-D point-mass reaching environment, scratch folders
//! and the ONNX Runtime provisioning.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use orl_skill_envs::{BoxSpace, EffectState, Env, EnvError, Step, StepInfo, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest displacement per step, per axis.
pub const STEP: f32 = 0.25;
/// Success radius around the goal.
pub const RADIUS: f32 = 0.15;
/// Steps before truncation.
pub const HORIZON: u32 = 20;

/// A point in [-1, 1]^2 that must reach a goal drawn in the same square. Observation
/// [x, y, gx, gy]; action [dx, dy] in [-1, 1] moves by `STEP` times it. Reward: minus the
/// distance after the move, +5 and terminated on reaching the goal; truncated after
/// `HORIZON` steps.
pub struct PointMass {
    observation: BoxSpace,
    action: BoxSpace,
    position: [f32; 2],
    goal: [f32; 2],
    steps: u32,
    running: bool,
}

impl PointMass {
    pub fn new() -> Self {
        Self {
            observation: BoxSpace::uniform(vec![4], -1.0, 1.0),
            action: BoxSpace::uniform(vec![2], -1.0, 1.0),
            position: [0.0; 2],
            goal: [0.0; 2],
            steps: 0,
            running: false,
        }
    }

    fn obs(&self) -> Vec<f32> {
        vec![
            self.position[0],
            self.position[1],
            self.goal[0],
            self.goal[1],
        ]
    }

    fn distance(&self) -> f32 {
        ((self.position[0] - self.goal[0]).powi(2) + (self.position[1] - self.goal[1]).powi(2))
            .sqrt()
    }
}

impl Env for PointMass {
    fn observation_space(&self) -> &BoxSpace {
        &self.observation
    }

    fn action_space(&self) -> &BoxSpace {
        &self.action
    }

    fn reset(&mut self, seed: u64) -> Result<Vec<f32>, EnvError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        loop {
            self.position = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            self.goal = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            if self.distance() > 2.0 * RADIUS {
                break;
            }
        }
        self.steps = 0;
        self.running = true;
        Ok(self.obs())
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        self.action.check_action(action)?;
        for (p, a) in self.position.iter_mut().zip(action) {
            *p = (*p + STEP * a).clamp(-1.0, 1.0);
        }
        self.steps += 1;
        let d = self.distance();
        let success = d < RADIUS;
        let truncated = !success && self.steps >= HORIZON;
        self.running = !(success || truncated);
        Ok(Step {
            observation: self.obs(),
            reward: if success { 5.0 } else { -d },
            terminated: success,
            truncated,
            info: StepInfo {
                success,
                off_table: false,
                toppled: false,
                execution_failure: None,
                episode_step: self.steps,
                sim_time: 0.0,
                effect: self.effect_state().expect("running"),
            },
        })
    }

    fn effect_state(&self) -> Option<EffectState> {
        Some(EffectState {
            object: nalgebra::Isometry3::translation(
                self.position[0] as f64,
                self.position[1] as f64,
                0.0,
            ),
            tool: None,
            goal: Some([self.goal[0] as f64, self.goal[1] as f64]),
        })
    }
}

/// `n` point masses, episodes seeded from `seed`, stepped on one thread.
pub fn point_masses(n: usize, seed: u64) -> Result<VecEnv<PointMass>, EnvError> {
    VecEnv::new((0..n).map(|_| PointMass::new()).collect(), seed)?.with_threads(1)
}

/// Success rate of `policy` (observations -> actions in [-1, 1]) over `episodes` fresh
/// episodes seeded from `seed`.
pub fn success_rate(episodes: u64, seed: u64, mut policy: impl FnMut(&[f32]) -> Vec<f32>) -> f32 {
    let mut env = PointMass::new();
    let mut successes = 0;
    for e in 0..episodes {
        let mut obs = env.reset(orl_skill_envs::episode_seed(seed, 0, e)).unwrap();
        loop {
            let step = env.step(&policy(&obs)).unwrap();
            if step.terminated || step.truncated {
                successes += u32::from(step.info.success);
                break;
            }
            obs = step.observation;
        }
    }
    successes as f32 / episodes as f32
}

/// A fresh, empty folder for one test under cargo's scratch folder for tests.
pub fn scratch(test: &str) -> PathBuf {
    orl_test_support::scratch(
        Path::new(env!("CARGO_TARGET_TMPDIR")),
        &format!("skill-training-{test}"),
    )
}

/// The process's ONNX Runtime, provisioned by the test support (`scripts/onnxruntime`).
/// `None` only when it cannot be had here and the run allows skipping; otherwise a test that
/// cannot run fails.
pub fn runtime() -> Option<&'static orl_skills::OnnxRuntime> {
    orl_test_support::onnxruntime()
        .then(|| orl_skills::OnnxRuntime::get().unwrap_or_else(|e| panic!("{e}")))
}
