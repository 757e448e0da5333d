//! Checks an ONNX session's inputs and outputs against what the manifest declares.

use std::path::Path;

use ort::session::Session;
use ort::value::{Outlet, TensorElementType, ValueType};

use crate::SkillError;

/// A tensor the manifest expects: `[batch, ..shape]` of f32.
pub(crate) struct Expected<'a> {
    /// Tensor name in the model.
    pub name: &'a str,
    /// Manifest field that declared the name, for the error message.
    pub field: &'a str,
    /// Shape without the batch dimension.
    pub shape: &'a [usize],
}

/// How the model's batch dimension was declared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BatchDim {
    /// Dynamic (`-1` / a symbol): any batch size.
    Dynamic,
    /// Fixed at 1: batches run one row at a time.
    One,
}

fn describe(outlet: &Outlet) -> String {
    match outlet.dtype() {
        ValueType::Tensor {
            ty,
            shape,
            dimension_symbols,
        } => {
            let dims: Vec<String> = shape
                .iter()
                .zip(dimension_symbols.iter())
                .map(|(&d, symbol)| match (d, symbol.is_empty()) {
                    (d, _) if d >= 0 => d.to_string(),
                    (_, false) => symbol.clone(),
                    (_, true) => "?".into(),
                })
                .collect();
            format!("`{}` {ty}[{}]", outlet.name(), dims.join(", "))
        }
        other => format!("`{}` {other:?}", outlet.name()),
    }
}

fn list(outlets: &[Outlet]) -> String {
    outlets.iter().map(describe).collect::<Vec<_>>().join(", ")
}

/// Checks one tensor of `outlets` (the session's inputs or outputs) against `expected`.
fn check(
    file: &Path,
    outlets: &[Outlet],
    kind: &str,
    expected: &Expected,
    allow_flat: bool,
) -> Result<BatchDim, SkillError> {
    let Some(outlet) = outlets.iter().find(|o| o.name() == expected.name) else {
        return Err(SkillError::model(
            file,
            format!(
                "the model has no {kind} `{}` (declared by {}); its {kind}s are {}",
                expected.name,
                expected.field,
                list(outlets)
            ),
        ));
    };
    let mismatch = |what: String| {
        SkillError::model(
            file,
            format!(
                "{kind} {} does not match {}: {what}; expected f32[batch, {}]",
                describe(outlet),
                expected.field,
                expected
                    .shape
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )
    };
    let ValueType::Tensor { ty, shape, .. } = outlet.dtype() else {
        return Err(mismatch("it is not a tensor".into()));
    };
    if *ty != TensorElementType::Float32 {
        return Err(mismatch(format!("element type {ty} is not f32")));
    }
    // A `[batch]` output is accepted for one-element outputs (a discriminator's probability).
    let flat = allow_flat && shape.len() == 1 && expected.shape == [1];
    if shape.len() != expected.shape.len() + 1 && !flat {
        return Err(mismatch(format!(
            "rank {} instead of {}",
            shape.len(),
            expected.shape.len() + 1
        )));
    }
    let batch = match shape[0] {
        d if d < 0 => BatchDim::Dynamic,
        1 => BatchDim::One,
        d => {
            return Err(mismatch(format!(
                "fixed batch dimension {d}; export it dynamic or as 1"
            )));
        }
    };
    if !flat {
        for (axis, (&got, &want)) in shape[1..].iter().zip(expected.shape).enumerate() {
            if got >= 0 && got as usize != want {
                return Err(mismatch(format!(
                    "dimension {} is {got}, not {want}",
                    axis + 1
                )));
            }
        }
    }
    Ok(batch)
}

/// Checks that the session's inputs are exactly `inputs` and that it has `outputs` (others are
/// ignored: Stable-Baselines3's PPO export also returns values and log-probabilities).
/// Returns [`BatchDim::One`] when any tensor fixes the batch at 1.
pub(crate) fn check_signature(
    file: &Path,
    session: &Session,
    inputs: &[Expected],
    outputs: &[Expected],
) -> Result<BatchDim, SkillError> {
    let mut batch = BatchDim::Dynamic;
    for input in session.inputs() {
        if !inputs.iter().any(|e| e.name == input.name()) {
            let declared: Vec<String> = inputs
                .iter()
                .map(|e| format!("`{}` ({})", e.name, e.field))
                .collect();
            return Err(SkillError::model(
                file,
                format!(
                    "the model's input {} is not declared by the manifest, which feeds {}",
                    describe(input),
                    declared.join(", ")
                ),
            ));
        }
    }
    for expected in inputs {
        if check(file, session.inputs(), "input", expected, false)? == BatchDim::One {
            batch = BatchDim::One;
        }
    }
    for expected in outputs {
        if check(file, session.outputs(), "output", expected, true)? == BatchDim::One {
            batch = BatchDim::One;
        }
    }
    Ok(batch)
}
