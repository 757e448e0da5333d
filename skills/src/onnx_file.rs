//! Reads the default-domain opset from an .onnx file's `ModelProto`, without ONNX Runtime, so
//! a manifest's `versions.opset` can be checked against its models. Only the top level of the
//! protobuf is walked (the graph is skipped by its length); a full ONNX parser is not needed
//! for one integer.

fn varint(bytes: &[u8], at: &mut usize) -> Result<u64, String> {
    let mut value = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *bytes
            .get(*at)
            .ok_or_else(|| format!("truncated varint at byte offset {at}"))?;
        *at += 1;
        value |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Ok(value);
        }
    }
    Err(format!("varint too long before byte offset {at}"))
}

/// Calls `field(number, wire_type, payload)` for each top-level field of a protobuf message;
/// the payload is the bytes of a length-delimited field, empty otherwise.
fn fields(bytes: &[u8], mut field: impl FnMut(u64, u64, &[u8], u64)) -> Result<(), String> {
    let mut at = 0;
    while at < bytes.len() {
        let key = varint(bytes, &mut at)?;
        let (number, wire) = (key >> 3, key & 7);
        match wire {
            0 => {
                let v = varint(bytes, &mut at)?;
                field(number, wire, &[], v);
            }
            1 | 5 => {
                let len = if wire == 1 { 8 } else { 4 };
                at += len;
                if at > bytes.len() {
                    return Err(format!("truncated field {number}"));
                }
            }
            2 => {
                let len = varint(bytes, &mut at)? as usize;
                let end = at
                    .checked_add(len)
                    .filter(|&e| e <= bytes.len())
                    .ok_or_else(|| format!("field {number} runs past the end of the file"))?;
                field(number, wire, &bytes[at..end], 0);
                at = end;
            }
            _ => {
                return Err(format!(
                    "wire type {wire} of field {number}: not an ONNX model"
                ));
            }
        }
    }
    Ok(())
}

/// The opset version imported for the default ONNX domain ("" or "ai.onnx").
pub(crate) fn default_opset(model: &[u8]) -> Result<i64, String> {
    const OPSET_IMPORT: u64 = 8;
    let mut opset = None;
    let mut inner_error = None;
    fields(model, |number, wire, payload, _| {
        if number != OPSET_IMPORT || wire != 2 {
            return;
        }
        let (mut domain, mut version) = (Vec::new(), None);
        let parsed = fields(payload, |n, w, p, v| match (n, w) {
            (1, 2) => domain = p.to_vec(),
            (2, 0) => version = Some(v as i64),
            _ => {}
        });
        if let Err(e) = parsed {
            inner_error = Some(e);
        } else if domain.is_empty() || domain == b"ai.onnx" {
            opset = version;
        }
    })?;
    if let Some(e) = inner_error {
        return Err(e);
    }
    opset.ok_or_else(|| "no opset import for the default ONNX domain".into())
}

#[cfg(test)]
mod tests {
    use super::default_opset;

    #[test]
    fn the_fixtures_declare_opset_17() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        for name in [
            "policy_mlp.onnx",
            "discriminator_mlp.onnx",
            "sb3_style_policy.onnx",
        ] {
            let bytes = std::fs::read(dir.join(name)).unwrap();
            assert_eq!(default_opset(&bytes), Ok(17), "{name}");
            assert!(
                default_opset(&bytes[..bytes.len() - 3]).is_err(),
                "{name} truncated"
            );
        }
        assert!(default_opset(b"not a model at all").is_err());
    }
}
