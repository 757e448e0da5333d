//! Running a session on row-major f32 inputs, shared by the policy and the discriminator.

use std::path::Path;

use ort::session::Session;
use ort::value::TensorRef;

use crate::SkillError;

/// Checks that `data` holds `rows` rows of `len` finite values.
pub(crate) fn check_rows(what: &str, data: &[f32], len: usize) -> Result<usize, SkillError> {
    if data.is_empty() || !data.len().is_multiple_of(len) {
        return Err(SkillError::input(
            what,
            format!(
                "{} values are not a whole number of rows of {len}",
                data.len()
            ),
        ));
    }
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(SkillError::input(
            what,
            format!("element {i} is {}", data[i]),
        ));
    }
    Ok(data.len() / len)
}

/// Runs `session` on named f32 inputs (row-major, `rows` rows) and copies output `output`,
/// which must hold `rows * out_len` finite values, into `out`.
pub(crate) fn run_rows(
    session: &mut Session,
    file: &Path,
    inputs: &[(&str, &[usize], &[f32])],
    rows: usize,
    output: &str,
    out: &mut [f32],
) -> Result<(), SkillError> {
    let failed = |e: ort::Error| SkillError::Inference {
        file: file.to_path_buf(),
        message: e.to_string(),
    };
    let mut values = Vec::with_capacity(inputs.len());
    for &(name, item_shape, data) in inputs {
        let mut shape = Vec::with_capacity(item_shape.len() + 1);
        shape.push(rows);
        shape.extend_from_slice(item_shape);
        let tensor = TensorRef::from_array_view((shape, data)).map_err(failed)?;
        values.push((name, tensor));
    }
    let outputs = session.run(values).map_err(failed)?;
    let value = outputs.get(output).ok_or_else(|| SkillError::Inference {
        file: file.to_path_buf(),
        message: format!("no output `{output}`"),
    })?;
    let (_, data) = value.try_extract_tensor::<f32>().map_err(failed)?;
    if data.len() != out.len() {
        return Err(SkillError::Inference {
            file: file.to_path_buf(),
            message: format!(
                "output `{output}` holds {} values for {rows} rows, expected {}",
                data.len(),
                out.len()
            ),
        });
    }
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(SkillError::Inference {
            file: file.to_path_buf(),
            message: format!("output `{output}` element {i} is {}", data[i]),
        });
    }
    out.copy_from_slice(data);
    Ok(())
}
