//! The one error type of the crate: every variant names the file (and where it can, the line,
//! field or byte offset) that was wrong.

use std::path::{Path, PathBuf};

/// Why a skill, its models or its data could not be loaded or run.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SkillError {
    /// The ONNX Runtime shared library was not found.
    #[error(
        "ONNX Runtime not found: {looked}; run `scripts/onnxruntime` (installs the PyPI wheel into \
         {default_dir}) or set ORT_DYLIB_PATH to a libonnxruntime.so.1.32.*"
    )]
    RuntimeMissing {
        /// Where it looked, in words.
        looked: String,
        /// The folder `scripts/onnxruntime` installs into.
        default_dir: PathBuf,
    },
    /// The library was found but ort could not load it or create its environment.
    #[error("ONNX Runtime at {library}: {message}")]
    RuntimeLoad {
        /// The library file.
        library: PathBuf,
        /// What ort said.
        message: String,
    },
    /// A TOML file (bundle manifest, dataset header) is malformed or holds a bad value.
    #[error("{}:{line}:{column}: {field}: {message}", file.display())]
    Manifest {
        /// The TOML file.
        file: PathBuf,
        /// 1-based line of the offending value (1 when unknown).
        line: usize,
        /// 1-based column.
        column: usize,
        /// Dotted path of the field, e.g. `spaces.action.low`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's message.
        message: String,
    },
    /// An ONNX model does not match what its manifest declares, or failed to load.
    #[error("{}: {message}", file.display())]
    Model {
        /// The .onnx file.
        file: PathBuf,
        /// The mismatch.
        message: String,
    },
    /// ONNX Runtime failed while running a model.
    #[error("{}: inference failed: {message}", file.display())]
    Inference {
        /// The .onnx file.
        file: PathBuf,
        /// What ort said.
        message: String,
    },
    /// Input of the wrong size or with non-finite values was passed to a model or the generator.
    #[error("{what}: {message}")]
    Input {
        /// Which argument.
        what: String,
        /// What is wrong with it.
        message: String,
    },
    /// A dataset column is corrupt, truncated or inconsistent with the others.
    #[error("{}: {location}: {message}", file.display())]
    Dataset {
        /// The column file.
        file: PathBuf,
        /// The field or byte offset, e.g. `header (bytes 0..128)` or `data at byte offset 4224`.
        location: String,
        /// What is wrong.
        message: String,
    },
}

impl SkillError {
    pub(crate) fn io(path: &Path, error: &std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            message: error.to_string(),
        }
    }

    pub(crate) fn model(file: &Path, message: impl Into<String>) -> Self {
        Self::Model {
            file: file.to_path_buf(),
            message: message.into(),
        }
    }

    pub(crate) fn input(what: &str, message: impl Into<String>) -> Self {
        Self::Input {
            what: what.to_string(),
            message: message.into(),
        }
    }

    pub(crate) fn dataset(
        file: &Path,
        location: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self::Dataset {
            file: file.to_path_buf(),
            location: location.into(),
            message: message.into(),
        }
    }
}

/// Line and column (1-based) of a byte offset in `text`.
pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

/// A TOML error located at a span of `text`.
pub(crate) fn toml_error(
    file: &Path,
    text: &str,
    span: Option<std::ops::Range<usize>>,
    field: &str,
    message: impl Into<String>,
) -> SkillError {
    let (line, column) = span.map_or((1, 1), |s| line_column(text, s.start));
    SkillError::Manifest {
        file: file.to_path_buf(),
        line,
        column,
        field: field.to_string(),
        message: message.into(),
    }
}

/// A parse error from the `toml` crate, with the field path recovered from its message where
/// serde put one.
pub(crate) fn toml_parse_error(file: &Path, text: &str, error: &toml::de::Error) -> SkillError {
    let message = error.message().trim().to_string();
    // serde reports unknown/missing fields as "... field `x` ..."; the span locates the table.
    let field = message
        .split('`')
        .nth(1)
        .filter(|_| message.contains("field"))
        .unwrap_or("(syntax)")
        .to_string();
    toml_error(file, text, error.span(), &field, message)
}

#[cfg(test)]
mod tests {
    use super::line_column;

    #[test]
    fn line_column_counts_from_one() {
        let text = "a = 1\nbb = 2\n";
        assert_eq!(line_column(text, 0), (1, 1));
        assert_eq!(line_column(text, 6), (2, 1));
        assert_eq!(line_column(text, 11), (2, 6));
    }
}
