//! N environments stepped in parallel on a rayon pool, with automatic resets.

use rayon::prelude::*;

use crate::env::{Env, EnvError, StepInfo};
use crate::space::BoxSpace;

/// The seed of episode `episode` of environment `index` under `base`: SplitMix64 of the
/// three, so that every episode of every environment draws an unrelated stream, fixed by
/// `base` alone whatever the thread count.
pub fn episode_seed(base: u64, index: usize, episode: u64) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    mix(mix(mix(base) ^ index as u64) ^ episode)
}

/// What one step of every environment returns, flattened environment-major.
#[derive(Debug, Clone, PartialEq)]
pub struct VecStep {
    /// `len() * obs_len` values: row `i` is environment `i`'s observation. For an
    /// environment whose episode just ended this is the first observation of its next
    /// episode; the last one of the ended episode is in `final_observations[i]`.
    pub observations: Vec<f32>,
    /// Each environment's reward.
    pub rewards: Vec<f32>,
    /// Each environment's `terminated`.
    pub terminated: Vec<bool>,
    /// Each environment's `truncated`.
    pub truncated: Vec<bool>,
    /// Each environment's step info (of the step that ended an episode, if it did).
    pub infos: Vec<StepInfo>,
    /// The ended episode's last observation, for environments that were reset.
    pub final_observations: Vec<Option<Vec<f32>>>,
}

/// `N` environments of one kind with equal spaces, stepped in parallel.
pub struct VecEnv<E: Env> {
    envs: Vec<E>,
    seed: u64,
    episodes: Vec<u64>,
    pool: Option<rayon::ThreadPool>,
}

impl<E: Env> VecEnv<E> {
    /// Wraps `envs` (at least one, all with the same spaces); episodes are seeded from
    /// `seed` by [`episode_seed`]. Runs on rayon's global pool.
    pub fn new(envs: Vec<E>, seed: u64) -> Result<Self, EnvError> {
        let Some(first) = envs.first() else {
            return Err(EnvError::Mismatch("no environments".into()));
        };
        for (i, e) in envs.iter().enumerate() {
            if e.observation_space() != first.observation_space()
                || e.action_space() != first.action_space()
            {
                return Err(EnvError::Mismatch(format!(
                    "environment {i} has other spaces than environment 0"
                )));
            }
        }
        Ok(Self {
            episodes: vec![0; envs.len()],
            envs,
            seed,
            pool: None,
        })
    }

    /// Steps on a pool of its own with `threads` threads instead of the global one.
    pub fn with_threads(mut self, threads: usize) -> Result<Self, EnvError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| EnvError::ThreadPool(e.to_string()))?;
        self.pool = Some(pool);
        Ok(self)
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a `VecEnv` holds at least one environment.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The environments, for inspection.
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// Each environment's observation space.
    pub fn observation_space(&self) -> &BoxSpace {
        self.envs[0].observation_space()
    }

    /// Each environment's action space.
    pub fn action_space(&self) -> &BoxSpace {
        self.envs[0].action_space()
    }

    /// The environments' goal layout (they are all of one kind).
    pub fn goal_layout(&self) -> Option<crate::GoalLayout> {
        self.envs[0].goal_layout()
    }

    /// Every environment's [`Env::demonstration`] for its running episode, flat; `None`
    /// when one of them has none.
    pub fn demonstrations(&self) -> Option<Vec<f32>> {
        let mut out = Vec::with_capacity(self.len() * self.action_space().len());
        for env in &self.envs {
            out.extend(env.demonstration()?);
        }
        Some(out)
    }

    fn run<R: Send>(&self, job: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(pool) => pool.install(job),
            None => job(),
        }
    }

    /// Resets every environment to the next episode of its seed stream; returns the
    /// observations, `len() * obs_len` values.
    pub fn reset(&mut self) -> Result<Vec<f32>, EnvError> {
        let seed = self.seed;
        let mut envs = std::mem::take(&mut self.envs);
        let mut episodes = std::mem::take(&mut self.episodes);
        let results: Vec<Result<Vec<f32>, EnvError>> = self.run(|| {
            envs.par_iter_mut()
                .zip(episodes.par_iter_mut())
                .enumerate()
                .map(|(i, (env, episode))| {
                    let obs = env.reset(episode_seed(seed, i, *episode));
                    *episode += 1;
                    obs
                })
                .collect()
        });
        self.envs = envs;
        self.episodes = episodes;
        let mut out = Vec::with_capacity(self.len() * self.observation_space().len());
        for r in results {
            out.extend(r?);
        }
        Ok(out)
    }

    /// Steps environment `i` with `actions[i * act_len..(i + 1) * act_len]`; an environment
    /// whose episode ends is reset to its next episode at once.
    pub fn step(&mut self, actions: &[f32]) -> Result<VecStep, EnvError> {
        let act_len = self.action_space().len();
        if actions.len() != self.len() * act_len {
            return Err(EnvError::ActionLength {
                expected: self.len() * act_len,
                got: actions.len(),
            });
        }
        let seed = self.seed;
        let mut envs = std::mem::take(&mut self.envs);
        let mut episodes = std::mem::take(&mut self.episodes);
        let results: Vec<_> = self.run(|| {
            envs.par_iter_mut()
                .zip(episodes.par_iter_mut())
                .zip(actions.par_chunks(act_len))
                .enumerate()
                .map(|(i, ((env, episode), action))| {
                    let step = env.step(action)?;
                    if step.terminated || step.truncated {
                        let next = env.reset(episode_seed(seed, i, *episode))?;
                        *episode += 1;
                        Ok((step, Some(next)))
                    } else {
                        Ok((step, None))
                    }
                })
                .collect::<Vec<Result<_, EnvError>>>()
        });
        self.envs = envs;
        self.episodes = episodes;
        let n = self.len();
        let mut out = VecStep {
            observations: Vec::with_capacity(n * self.observation_space().len()),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            infos: Vec::with_capacity(n),
            final_observations: Vec::with_capacity(n),
        };
        for r in results {
            let (step, next) = r?;
            match next {
                Some(first) => {
                    out.observations.extend(first);
                    out.final_observations.push(Some(step.observation));
                }
                None => {
                    out.observations.extend(step.observation);
                    out.final_observations.push(None);
                }
            }
            out.rewards.push(step.reward);
            out.terminated.push(step.terminated);
            out.truncated.push(step.truncated);
            out.infos.push(step.info);
        }
        Ok(out)
    }
}
