//! The skill's policy π(x, x_g): an ONNX model run by ONNX Runtime.
//!
//! Expected model signature (names come from the manifest's `[policy]` table; the defaults are
//! shown), all f32, batch dimension dynamic (or fixed at 1):
//!
//! | tensor | manifest field | shape |
//! |---|---|---|
//! | input `observation` | `policy.observation_input` | `[batch, ..spaces.observation.shape]` |
//! | input `goal` (optional) | `policy.goal_input` | `[batch, spaces.goal.shape[0]]` |
//! | output `action` | `policy.action_output` | `[batch, spaces.action.shape[0]]` |
//!
//! The model must have no other inputs; other outputs are ignored. With `action_scaling =
//! "normalized"` the output is read as lying in [-1, 1] and mapped onto the action bounds (this
//! is what Stable-Baselines3's SAC actor returns); with `"bounded"` it is in action units. Either
//! way the returned action is clipped to the bounds, and a non-finite output is an error.

use std::path::{Path, PathBuf};

use ort::session::Session;

use crate::inference::{check_rows, run_rows};
use crate::signature::{BatchDim, Expected, check_signature};
use crate::{ActionScaling, OnnxRuntime, PolicySpec, SkillError, Spaces};

/// A loaded policy.
pub struct Policy {
    session: Session,
    file: PathBuf,
    observation_input: String,
    goal_input: Option<String>,
    action_output: String,
    scaling: ActionScaling,
    observation_shape: Vec<usize>,
    observation_len: usize,
    goal_len: usize,
    low: Vec<f32>,
    high: Vec<f32>,
    batch: BatchDim,
}

impl std::fmt::Debug for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Policy").field("file", &self.file).finish()
    }
}

impl Policy {
    /// Loads the policy of `spec` and checks its signature against `spaces`.
    pub fn load(
        runtime: &OnnxRuntime,
        spec: &PolicySpec,
        spaces: &Spaces,
    ) -> Result<Self, SkillError> {
        let session = runtime.open_session(&spec.file)?;
        let goal_shape = [spaces.goal.len()];
        let action_shape = [spaces.action.len()];
        let mut inputs = vec![Expected {
            name: &spec.observation_input,
            field: "policy.observation_input",
            shape: spaces.observation.shape(),
        }];
        if let Some(goal) = &spec.goal_input {
            inputs.push(Expected {
                name: goal,
                field: "policy.goal_input",
                shape: &goal_shape,
            });
        }
        let outputs = [Expected {
            name: &spec.action_output,
            field: "policy.action_output",
            shape: &action_shape,
        }];
        let batch = check_signature(&spec.file, &session, &inputs, &outputs)?;
        Ok(Self {
            session,
            file: spec.file.clone(),
            observation_input: spec.observation_input.clone(),
            goal_input: spec.goal_input.clone(),
            action_output: spec.action_output.clone(),
            scaling: spec.action_scaling,
            observation_shape: spaces.observation.shape().to_vec(),
            observation_len: spaces.observation.len(),
            goal_len: spaces.goal.len(),
            low: spaces.action.low().iter().map(|&v| v as f32).collect(),
            high: spaces.action.high().iter().map(|&v| v as f32).collect(),
            batch,
        })
    }

    /// The .onnx file.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// Elements of one observation.
    pub fn observation_len(&self) -> usize {
        self.observation_len
    }

    /// Elements of one sub-goal, `None` for a policy without goal input.
    pub fn goal_len(&self) -> Option<usize> {
        self.goal_input.as_ref().map(|_| self.goal_len)
    }

    /// Elements of one action.
    pub fn action_len(&self) -> usize {
        self.low.len()
    }

    /// The action for one observation (and sub-goal, for a goal-conditioned policy), written
    /// into `action` (of [`Self::action_len`] elements). Allocation-free apart from ort's own.
    pub fn act_into(
        &mut self,
        observation: &[f32],
        goal: Option<&[f32]>,
        action: &mut [f32],
    ) -> Result<(), SkillError> {
        if observation.len() != self.observation_len {
            return Err(SkillError::input(
                "observation",
                format!(
                    "{} values, the policy takes {}",
                    observation.len(),
                    self.observation_len
                ),
            ));
        }
        if action.len() != self.action_len() {
            return Err(SkillError::input(
                "action",
                format!(
                    "buffer of {} values, the policy outputs {}",
                    action.len(),
                    self.action_len()
                ),
            ));
        }
        self.run(observation, goal, 1, action)
    }

    /// The action for one observation (and sub-goal), see [`Self::act_into`].
    pub fn act(
        &mut self,
        observation: &[f32],
        goal: Option<&[f32]>,
    ) -> Result<Vec<f32>, SkillError> {
        let mut action = vec![0.0; self.action_len()];
        self.act_into(observation, goal, &mut action)?;
        Ok(action)
    }

    /// Actions for a batch: `observations` holds rows of [`Self::observation_len`] values
    /// (row-major), `goals` as many rows of sub-goals; returns the actions row-major.
    pub fn act_batch(
        &mut self,
        observations: &[f32],
        goals: Option<&[f32]>,
    ) -> Result<Vec<f32>, SkillError> {
        let rows = check_rows("observations", observations, self.observation_len)?;
        let mut actions = vec![0.0; rows * self.action_len()];
        match self.batch {
            BatchDim::Dynamic => self.run(observations, goals, rows, &mut actions)?,
            BatchDim::One => {
                let (o, g, a) = (self.observation_len, self.goal_len, self.action_len());
                for row in 0..rows {
                    let goal = goals.map(|g_all| g_all.get(row * g..(row + 1) * g).unwrap_or(&[]));
                    self.run(
                        &observations[row * o..(row + 1) * o],
                        goal,
                        1,
                        &mut actions[row * a..(row + 1) * a],
                    )?;
                }
            }
        }
        Ok(actions)
    }

    fn run(
        &mut self,
        observations: &[f32],
        goals: Option<&[f32]>,
        rows: usize,
        out: &mut [f32],
    ) -> Result<(), SkillError> {
        check_rows("observation", observations, self.observation_len)?;
        let goal_shape = [self.goal_len];
        let mut inputs: [(&str, &[usize], &[f32]); 2] = [
            (
                &self.observation_input,
                &self.observation_shape,
                observations,
            ),
            ("", &[], &[]),
        ];
        let count = match (&self.goal_input, goals) {
            (Some(name), Some(goals)) => {
                if goals.len() != rows * self.goal_len {
                    return Err(SkillError::input(
                        "goal",
                        format!(
                            "{} values for {rows} rows of {}",
                            goals.len(),
                            self.goal_len
                        ),
                    ));
                }
                check_rows("goal", goals, self.goal_len)?;
                inputs[1] = (name, &goal_shape, goals);
                2
            }
            (Some(name), None) => {
                return Err(SkillError::input(
                    "goal",
                    format!(
                        "{} is goal-conditioned (input `{name}`): pass a sub-goal",
                        self.file.display()
                    ),
                ));
            }
            (None, Some(_)) => {
                return Err(SkillError::input(
                    "goal",
                    format!(
                        "{} takes no sub-goal (manifest has no policy.goal_input)",
                        self.file.display()
                    ),
                ));
            }
            (None, None) => 1,
        };
        run_rows(
            &mut self.session,
            &self.file,
            &inputs[..count],
            rows,
            &self.action_output,
            out,
        )?;
        let n = self.low.len();
        for (i, a) in out.iter_mut().enumerate() {
            let (low, high) = (self.low[i % n], self.high[i % n]);
            let mapped = match self.scaling {
                ActionScaling::Normalized => low + (a.clamp(-1.0, 1.0) + 1.0) * 0.5 * (high - low),
                ActionScaling::Bounded => *a,
            };
            *a = mapped.clamp(low, high);
        }
        Ok(())
    }
}
