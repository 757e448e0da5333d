//! Policy evaluation: N episodes on seeds of their own, spread over worker threads, with the
//! success rate and its Wilson interval, off-table and execution-failure rates and episode
//! lengths. Each episode depends on its seed alone, so the figures do not depend on the
//! number of workers.

use std::path::Path;

use burn::module::Module;
use burn::tensor::Device;
use orl_skill_envs::{BoxSpace, EffectState, Env, ExecutionMode};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::nets::{SquashedGaussianActor, matrix, values};

/// Anything that maps an observation to an action in the environment's action space.
pub trait Actor {
    /// The action for `observation`.
    fn act(&mut self, observation: &[f32]) -> Result<Vec<f32>, TrainError>;
}

/// A `orl_skills::Policy` error as a training error (its message names the .onnx file).
pub(crate) fn skill_error(e: orl_skills::SkillError) -> TrainError {
    TrainError::Data(format!("skills: {e}"))
}

/// The deployed policy: an exported `policy.onnx` run by ONNX Runtime through
/// `orl_skills::Policy`, exactly as the executive runs it (normalized actions mapped onto the
/// action bounds).
pub struct OnnxActor {
    policy: orl_skills::Policy,
}

impl OnnxActor {
    /// Loads `file` for observations of `observation` and actions of `action` (both flat
    /// vectors), `action_scaling = "normalized"`, tensors `observation` -> `action`.
    pub fn load(
        file: &Path,
        observation: &BoxSpace,
        action: &BoxSpace,
    ) -> Result<Self, TrainError> {
        let runtime = orl_skills::OnnxRuntime::get().map_err(skill_error)?;
        let space = |b: &BoxSpace, what: &str| {
            orl_skills::Space::new(
                b.shape.clone(),
                b.low.iter().map(|&v| f64::from(v)).collect(),
                b.high.iter().map(|&v| f64::from(v)).collect(),
            )
            .map_err(|e| TrainError::Data(format!("{what} space: {e}")))
        };
        let obs = space(observation, "observation")?;
        let spaces = orl_skills::Spaces {
            state: obs.clone(),
            goal: obs.clone(),
            observation: obs,
            action: space(action, "action")?,
        };
        let spec = orl_skills::PolicySpec {
            file: file.to_path_buf(),
            observation_input: "observation".into(),
            goal_input: None,
            action_output: "action".into(),
            action_scaling: orl_skills::ActionScaling::Normalized,
        };
        let policy = orl_skills::Policy::load(runtime, &spec, &spaces).map_err(skill_error)?;
        Ok(Self { policy })
    }
}

impl Actor for OnnxActor {
    fn act(&mut self, observation: &[f32]) -> Result<Vec<f32>, TrainError> {
        self.policy.act(observation, None).map_err(skill_error)
    }
}

/// SAC's actor in burn, deterministic (`tanh(mean)`, what `Sac::act(.., true, ..)` and the
/// ONNX export compute), mapped onto the action bounds.
#[derive(Clone)]
pub struct SacActor {
    actor: SquashedGaussianActor,
    observation_len: usize,
    action: BoxSpace,
}

impl SacActor {
    /// The inference copy of `sac`'s actor.
    pub fn new(sac: &crate::Sac, action: &BoxSpace) -> Self {
        Self {
            actor: sac.actor().valid(),
            observation_len: sac.observation_space().len(),
            action: action.clone(),
        }
    }
}

impl Actor for SacActor {
    fn act(&mut self, observation: &[f32]) -> Result<Vec<f32>, TrainError> {
        if observation.len() != self.observation_len {
            return Err(TrainError::Data(format!(
                "observation of {} values, the actor takes {}",
                observation.len(),
                self.observation_len
            )));
        }
        let x = matrix(
            observation.to_vec(),
            1,
            self.observation_len,
            &Device::flex(),
        );
        Ok(crate::to_env_actions(
            &values(self.actor.deterministic(x)),
            &self.action,
        ))
    }
}

/// How one episode ended.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeResult {
    /// The last step reported success.
    pub success: bool,
    /// The object or the tool fell off its table.
    pub off_table: bool,
    /// The object lies tipped over.
    pub toppled: bool,
    /// The arm could not execute an action (Arm mode), with the reason.
    pub execution_failure: Option<String>,
    /// Steps taken.
    pub steps: u32,
    /// Undiscounted return.
    pub episode_return: f32,
    /// The state the episode ended in.
    pub effect: EffectState,
}

impl EpisodeResult {
    /// How an episode ended by its last `step`, with its undiscounted return.
    pub fn ended_by(step: orl_skill_envs::Step, episode_return: f32) -> Self {
        Self {
            success: step.info.success,
            off_table: step.info.off_table,
            toppled: step.info.toppled,
            execution_failure: step.info.execution_failure,
            steps: step.info.episode_step,
            episode_return,
            effect: step.info.effect,
        }
    }
}

/// Runs `actor` in `env` from its current first observation `observation` until the
/// episode terminates or is truncated.
pub fn run_episode<E: Env, A: Actor + ?Sized>(
    env: &mut E,
    actor: &mut A,
    mut observation: Vec<f32>,
) -> Result<EpisodeResult, TrainError> {
    let mut episode_return = 0.0;
    loop {
        let action = actor.act(&observation)?;
        let step = env.step(&action)?;
        episode_return += step.reward;
        if step.terminated || step.truncated {
            return Ok(EpisodeResult::ended_by(step, episode_return));
        }
        observation = step.observation;
    }
}

/// The 95 % Wilson score interval of `successes` out of `n`.
pub fn wilson_interval(successes: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    const Z: f64 = 1.959_963_984_540_054;
    let (n, p) = (n as f64, successes as f64 / n as f64);
    let z2 = Z * Z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Why an episode failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureCause {
    /// The object or the tool fell off its table.
    OffTable,
    /// The object lies tipped over on its table.
    Toppled,
    /// The arm met a reflex (its limits or a contact force) while moving.
    Reflex,
    /// No motion free of collisions (with the scene or the held tool) was found.
    Collision,
    /// A pose of the action lies outside the arm's reach or joint ranges.
    OutOfReach,
    /// The arm could not carry out the action for another reason (a failed grasp...).
    OtherExecution,
    /// The episode ran to its step limit without reaching the goal.
    GoalMissed,
}

impl FailureCause {
    /// The cause of `r`'s failure, `None` when it succeeded. An execution failure is
    /// classified by its reason's words (the arm's errors are text: "reflex: ...", "all 18
    /// IK solutions collide ...", "... unreachable", "no grasp of the tool in reach"), a
    /// collision before a reach, since an unreachable pose for want of a collision-free IK
    /// solution is the scene's doing.
    pub fn of(r: &EpisodeResult) -> Option<Self> {
        if r.success {
            return None;
        }
        Some(if r.off_table {
            Self::OffTable
        } else if r.toppled {
            Self::Toppled
        } else if let Some(reason) = &r.execution_failure {
            let has = |w: &str| reason.contains(w);
            if has("reflex") {
                Self::Reflex
            } else if has("collide") || has("collision") || has("overlaps") {
                Self::Collision
            } else if has("reach") || has("IK") || has("joint range") || has("limit") {
                Self::OutOfReach
            } else {
                Self::OtherExecution
            }
        } else {
            Self::GoalMissed
        })
    }
}

/// The failed episodes of an evaluation by [`FailureCause`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FailureCauses {
    /// Episodes of [`FailureCause::OffTable`].
    pub off_table: usize,
    /// Episodes of [`FailureCause::Toppled`].
    pub toppled: usize,
    /// Episodes of [`FailureCause::Reflex`].
    pub reflex: usize,
    /// Episodes of [`FailureCause::Collision`].
    pub collision: usize,
    /// Episodes of [`FailureCause::OutOfReach`].
    pub out_of_reach: usize,
    /// Episodes of [`FailureCause::OtherExecution`].
    pub other_execution: usize,
    /// Episodes of [`FailureCause::GoalMissed`].
    pub goal_missed: usize,
    /// How far the object ended from its goal in the [`FailureCause::GoalMissed`] episodes
    /// that had one: median, 90th percentile and largest, m.
    pub goal_missed_by_m: Option<[f64; 3]>,
}

impl FailureCauses {
    /// Counts `results`' failures.
    pub fn of(results: &[EpisodeResult]) -> Self {
        let mut c = Self::default();
        let mut missed_by = Vec::new();
        for r in results {
            let Some(cause) = FailureCause::of(r) else {
                continue;
            };
            *match cause {
                FailureCause::OffTable => &mut c.off_table,
                FailureCause::Toppled => &mut c.toppled,
                FailureCause::Reflex => &mut c.reflex,
                FailureCause::Collision => &mut c.collision,
                FailureCause::OutOfReach => &mut c.out_of_reach,
                FailureCause::OtherExecution => &mut c.other_execution,
                FailureCause::GoalMissed => &mut c.goal_missed,
            } += 1;
            if let (FailureCause::GoalMissed, Some(goal)) = (cause, r.effect.goal) {
                let at = r.effect.object.translation.vector.xy();
                missed_by.push((at - nalgebra::Vector2::from(goal)).norm());
            }
        }
        missed_by.sort_by(f64::total_cmp);
        let q = |p: f64| missed_by[((missed_by.len() - 1) as f64 * p).round() as usize];
        c.goal_missed_by_m = (!missed_by.is_empty()).then(|| [q(0.5), q(0.9), q(1.0)]);
        c
    }

    /// One line: `off table 3, toppled 1, ..., goal missed 4 (by 0.08 m median)`.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "off table {}, toppled {}, reflex {}, collision {}, out of reach {}, other execution {}, goal missed {}",
            self.off_table,
            self.toppled,
            self.reflex,
            self.collision,
            self.out_of_reach,
            self.other_execution,
            self.goal_missed
        );
        if let Some([p50, p90, max]) = self.goal_missed_by_m {
            s += &format!(" (by {p50:.3} m median, {p90:.3} p90, {max:.3} max)");
        }
        s
    }
}

/// The figures of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluationReport {
    /// Execution mode of the environment.
    pub mode: ExecutionMode,
    /// Episodes run.
    pub episodes: usize,
    /// Episodes that reached the goal.
    pub successes: usize,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// Wilson 95 % interval of the success rate.
    pub success_wilson95: [f64; 2],
    /// Share of episodes in which the object or the tool fell off the table.
    pub off_table_rate: f64,
    /// The failed episodes by cause.
    #[serde(default)]
    pub failures: FailureCauses,
    /// Episodes truncated because the arm could not execute an action.
    pub execution_failures: usize,
    /// The first few execution failures' reasons, for diagnosis.
    pub execution_failure_examples: Vec<String>,
    /// Mean steps per episode.
    pub mean_steps: f64,
    /// Mean steps of the successful episodes.
    pub mean_steps_successful: Option<f64>,
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Base seed of the episode seeds.
    pub seed: u64,
    /// Wall time, s.
    pub wall_s: f64,
}

impl EvaluationReport {
    /// Summarises `results`.
    pub fn of(results: &[EpisodeResult], mode: ExecutionMode, seed: u64, wall_s: f64) -> Self {
        let n = results.len();
        let nf = n.max(1) as f64;
        let successes = results.iter().filter(|r| r.success).count();
        let ok_steps: Vec<f64> = results
            .iter()
            .filter(|r| r.success)
            .map(|r| f64::from(r.steps))
            .collect();
        let failures: Vec<&String> = results
            .iter()
            .filter_map(|r| r.execution_failure.as_ref())
            .collect();
        Self {
            mode,
            episodes: n,
            successes,
            success_rate: successes as f64 / nf,
            success_wilson95: wilson_interval(successes, n),
            off_table_rate: results.iter().filter(|r| r.off_table).count() as f64 / nf,
            failures: FailureCauses::of(results),
            execution_failures: failures.len(),
            execution_failure_examples: failures.iter().take(5).map(|s| (*s).clone()).collect(),
            mean_steps: results.iter().map(|r| f64::from(r.steps)).sum::<f64>() / nf,
            mean_steps_successful: (!ok_steps.is_empty())
                .then(|| ok_steps.iter().sum::<f64>() / ok_steps.len() as f64),
            mean_return: results
                .iter()
                .map(|r| f64::from(r.episode_return))
                .sum::<f64>()
                / nf,
            seed,
            wall_s,
        }
    }

    /// One line for logs: `412/500 = 0.824 [0.788, 0.855] ...`.
    pub fn summary(&self) -> String {
        format!(
            "{:?}: success {}/{} = {:.3} [{:.3}, {:.3}], off table {:.3}, execution failures {}, mean steps {:.2}",
            self.mode,
            self.successes,
            self.episodes,
            self.success_rate,
            self.success_wilson95[0],
            self.success_wilson95[1],
            self.off_table_rate,
            self.execution_failures,
            self.mean_steps
        )
    }
}

/// A rayon pool of `workers` threads (0: one per core).
pub(crate) fn pool(workers: usize) -> Result<rayon::ThreadPool, TrainError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()
        .map_err(|e| TrainError::config("workers", workers, &e.to_string()))
}

/// A progress bar over `total` items (drawn only on a terminal).
pub(crate) fn item_bar(total: u64, label: &str, unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{prefix}} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} {unit} ({{per_sec}}, eta {{eta}})"
        ))
        .expect("valid progress template"),
    );
    bar.set_prefix(label.to_string());
    bar
}

/// Runs `jobs` independent jobs on `workers` threads, each worker holding one environment
/// and one actor made by `make` (built once per rayon split, reused across its jobs);
/// results in job order. The progress bar advances per job.
pub(crate) fn parallel_jobs<S, R, M, J>(
    jobs: usize,
    workers: usize,
    label: &str,
    unit: &str,
    make: M,
    job: J,
) -> Result<Vec<R>, TrainError>
where
    R: Send,
    M: Fn() -> Result<S, TrainError> + Sync,
    J: Fn(&mut S, usize) -> Result<R, TrainError> + Sync,
{
    let bar = item_bar(jobs as u64, label, unit);
    let results: Vec<Result<R, TrainError>> = pool(workers)?.install(|| {
        (0..jobs)
            .into_par_iter()
            .map_init(&make, |state, i| {
                let out = match state {
                    Ok(s) => job(s, i),
                    Err(e) => Err(TrainError::Data(format!("worker set-up: {e}"))),
                };
                bar.inc(1);
                out
            })
            .collect()
    });
    bar.finish_and_clear();
    results.into_iter().collect()
}

/// Evaluates on `episodes` episodes: episode `i` is `env.reset(seeds(i))`. `make` builds one
/// environment and one actor per worker.
pub fn evaluate<E, A, M>(
    episodes: usize,
    workers: usize,
    seed: u64,
    mode: ExecutionMode,
    make: M,
) -> Result<(EvaluationReport, Vec<EpisodeResult>), TrainError>
where
    E: Env,
    A: Actor,
    M: Fn() -> Result<(E, A), TrainError> + Sync,
{
    let started = std::time::Instant::now();
    let results = parallel_jobs(
        episodes,
        workers,
        &format!("evaluate {mode:?}"),
        "episodes",
        make,
        |(env, actor), i| {
            let first = env.reset(evaluation_seed(seed, i))?;
            run_episode(env, actor, first)
        },
    )?;
    let report = EvaluationReport::of(&results, mode, seed, started.elapsed().as_secs_f64());
    Ok((report, results))
}

/// Seed of evaluation episode `i` under `seed`. Training draws its episodes from
/// `episode_seed(segment_seed(seed, s), env, e)`; evaluation hashes under the index
/// `usize::MAX - 1`, a stream training never uses, so the two seed sets do not share a
/// construction (and coincide only by a 64-bit hash collision).
pub fn evaluation_seed(seed: u64, i: usize) -> u64 {
    orl_skill_envs::episode_seed(seed, usize::MAX - 1, i as u64)
}

/// How many of the `episodes_a` evaluation episodes under `seed_a` are also among the
/// `episodes_b` under `seed_b` (the same reset seed: the same scene). Checkpoint selection and
/// the final evaluation are both evaluations; a policy scored on the episodes it was selected
/// on would report a biased figure, so recipes refuse a pair of seeds that shares any.
pub fn shared_episodes(seed_a: u64, episodes_a: usize, seed_b: u64, episodes_b: usize) -> usize {
    let a: std::collections::HashSet<u64> = (0..episodes_a)
        .map(|i| evaluation_seed(seed_a, i))
        .collect();
    (0..episodes_b)
        .filter(|&i| a.contains(&evaluation_seed(seed_b, i)))
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_closed_form() {
        // 8 of 10: the textbook interval is [0.490, 0.943].
        let [lo, hi] = wilson_interval(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        let [lo, hi] = wilson_interval(0, 50);
        assert!(lo == 0.0 && (hi - 0.0713).abs() < 1e-3, "{hi}");
        assert_eq!(wilson_interval(0, 0), [0.0, 1.0]);
    }
}
