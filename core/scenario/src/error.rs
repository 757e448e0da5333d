use std::path::{Path, PathBuf};

/// Why a scenario file was refused. Every variant names the file, the line and the field.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{path}: cannot read scenario file: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax or a field of the wrong type, missing or unknown.
    #[error("{path}:{line}:{column}: {message}")]
    Syntax {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    /// A well-formed field whose value makes no sense (negative mass, unknown table, ...).
    #[error("{path}:{line}: {field}: {message}")]
    Invalid {
        path: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
    /// Randomisation could not produce a scene free of overlaps.
    #[error("{path}: seed {seed}: {message}")]
    Sampling {
        path: PathBuf,
        seed: u64,
        message: String,
    },
}

impl ScenarioError {
    /// A TOML error of `text`, read from `path`, at its line and column.
    pub(crate) fn syntax(path: &Path, text: &str, e: &toml::de::Error) -> Self {
        let (line, column) = e.span().map_or((0, 0), |s| line_column(text, s.start));
        ScenarioError::Syntax {
            path: path.to_path_buf(),
            line,
            column,
            message: e.message().to_string(),
        }
    }
}

/// Line and column (1-based) of a byte offset in `text`.
pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(offset, |nl| offset - nl - 1) + 1;
    (line, column)
}
