//! The state discriminator Θ: Pr(s = 1 | χ), an ONNX binary classifier.
//!
//! Expected model signature (names from the manifest's `[discriminator]` table; defaults
//! shown), f32, batch dimension dynamic (or fixed at 1):
//!
//! | tensor | manifest field | shape |
//! |---|---|---|
//! | input `state` | `discriminator.input` | `[batch, ..space.shape]`, space = `input_space` |
//! | output `success_probability` | `discriminator.output` | `[batch, 1]` or `[batch]` |
//!
//! With `output_kind = "logit"` the sigmoid is applied here. The precondition predicate (e.g.
//! `CanRetrieveFrom`) holds where the probability is at least `threshold`.

use std::path::{Path, PathBuf};

use ort::session::Session;

use crate::inference::{check_rows, run_rows};
use crate::signature::{BatchDim, Expected, check_signature};
use crate::{
    DiscriminatorInput, DiscriminatorSpec, OnnxRuntime, ProbabilityKind, SkillError, Spaces,
};

/// A loaded state discriminator.
pub struct Discriminator {
    session: Session,
    file: PathBuf,
    input: String,
    output: String,
    kind: ProbabilityKind,
    threshold: f64,
    input_shape: Vec<usize>,
    input_len: usize,
    batch: BatchDim,
}

impl std::fmt::Debug for Discriminator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Discriminator")
            .field("file", &self.file)
            .finish()
    }
}

impl Discriminator {
    /// Loads the discriminator of `spec` and checks its signature against `spaces`.
    pub fn load(
        runtime: &OnnxRuntime,
        spec: &DiscriminatorSpec,
        spaces: &Spaces,
    ) -> Result<Self, SkillError> {
        let session = runtime.open_session(&spec.file)?;
        let space = match spec.input_space {
            DiscriminatorInput::State => &spaces.state,
            DiscriminatorInput::Observation => &spaces.observation,
        };
        let inputs = [Expected {
            name: &spec.input,
            field: "discriminator.input",
            shape: space.shape(),
        }];
        let outputs = [Expected {
            name: &spec.output,
            field: "discriminator.output",
            shape: &[1],
        }];
        let batch = check_signature(&spec.file, &session, &inputs, &outputs)?;
        Ok(Self {
            session,
            file: spec.file.clone(),
            input: spec.input.clone(),
            output: spec.output.clone(),
            kind: spec.output_kind,
            threshold: spec.threshold,
            input_shape: space.shape().to_vec(),
            input_len: space.len(),
            batch,
        })
    }

    /// The .onnx file.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// Elements of one input.
    pub fn input_len(&self) -> usize {
        self.input_len
    }

    /// The acceptance threshold from the manifest.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// Success probability of one input (a state, or an observation for image skills).
    pub fn success_probability(&mut self, input: &[f32]) -> Result<f32, SkillError> {
        if input.len() != self.input_len {
            return Err(SkillError::input(
                "discriminator input",
                format!("{} values, the model takes {}", input.len(), self.input_len),
            ));
        }
        let mut p = [0.0];
        self.run(input, 1, &mut p)?;
        Ok(p[0])
    }

    /// Success probabilities of a batch: `inputs` holds rows of [`Self::input_len`] values.
    pub fn success_probabilities(&mut self, inputs: &[f32]) -> Result<Vec<f32>, SkillError> {
        let rows = check_rows("discriminator inputs", inputs, self.input_len)?;
        let mut p = vec![0.0; rows];
        match self.batch {
            BatchDim::Dynamic => self.run(inputs, rows, &mut p)?,
            BatchDim::One => {
                let n = self.input_len;
                for (row, p) in p.chunks_mut(1).enumerate() {
                    self.run(&inputs[row * n..(row + 1) * n], 1, p)?;
                }
            }
        }
        Ok(p)
    }

    /// Whether the skill's precondition holds: probability at least the threshold.
    pub fn accepts(&mut self, input: &[f32]) -> Result<bool, SkillError> {
        Ok(f64::from(self.success_probability(input)?) >= self.threshold)
    }

    fn run(&mut self, inputs: &[f32], rows: usize, out: &mut [f32]) -> Result<(), SkillError> {
        check_rows("discriminator input", inputs, self.input_len)?;
        run_rows(
            &mut self.session,
            &self.file,
            &[(&self.input, &self.input_shape, inputs)],
            rows,
            &self.output,
            out,
        )?;
        for p in out.iter_mut() {
            if self.kind == ProbabilityKind::Logit {
                *p = 1.0 / (1.0 + (-*p).exp());
            }
            if !(0.0..=1.0).contains(p) {
                return Err(SkillError::Inference {
                    file: self.file.clone(),
                    message: format!(
                        "output `{}` is {p}, not a probability (is output_kind \"logit\"?)",
                        self.output
                    ),
                });
            }
        }
        Ok(())
    }
}
