//! Finding and loading the ONNX Runtime shared library, once per process.
//!
//! ort is built with `load-dynamic`: nothing is downloaded at build time, and the library is
//! the one from PyPI's `onnxruntime` wheel, which `scripts/onnxruntime` unpacks outside the
//! clone. The library is looked up, in order, at
//! 1. `ORT_DYLIB_PATH` (a file), then
//! 2. `$ORL_ONNXRUNTIME_DIR/onnxruntime/capi/libonnxruntime.so.*`, the folder defaulting to
//!    [`DEFAULT_RUNTIME_DIR`] (the script's default too).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;

use crate::SkillError;

/// Where `scripts/onnxruntime` installs the wheel unless `ORL_ONNXRUNTIME_DIR` says otherwise.
pub const DEFAULT_RUNTIME_DIR: &str = "/var/tmp/orl-onnxruntime";

/// The loaded ONNX Runtime: one per process (ONNX Runtime allows a single environment).
#[derive(Debug)]
pub struct OnnxRuntime {
    library: PathBuf,
    environment: Environment,
}

static RUNTIME: OnceLock<Result<OnnxRuntime, SkillError>> = OnceLock::new();

impl OnnxRuntime {
    /// The process's runtime, loading the library on first use (see the module docs for where
    /// it is looked up). Later calls return the same runtime, or the same error.
    pub fn get() -> Result<&'static OnnxRuntime, SkillError> {
        RUNTIME
            .get_or_init(|| Self::load(&locate_library()?))
            .as_ref()
            .map_err(Clone::clone)
    }

    fn load(library: &Path) -> Result<Self, SkillError> {
        let load_error = |message: String| SkillError::RuntimeLoad {
            library: library.to_path_buf(),
            message,
        };
        let environment = ort::init_from(library)
            .map_err(|e| load_error(e.to_string()))?
            .with_name("orl-skills")
            .build()
            .map_err(|e| load_error(e.to_string()))?;
        Ok(Self {
            library: library.to_path_buf(),
            environment,
        })
    }

    /// The shared library in use.
    pub fn library(&self) -> &Path {
        &self.library
    }

    /// Opens `file` as a session for small-batch inference on the CPU.
    ///
    /// One intra-op thread: the models are small MLPs and CNNs, for which ONNX Runtime's
    /// spinning thread pool costs more than it saves and would steal cores from the 1 kHz loop.
    pub(crate) fn open_session(&self, file: &Path) -> Result<Session, SkillError> {
        if !file.is_file() {
            return Err(SkillError::model(file, "no such file"));
        }
        let model_error = |message: String| SkillError::model(file, message);
        let builder =
            Session::builder(&self.environment).map_err(|e| model_error(e.to_string()))?;
        let builder = builder
            .with_intra_threads(1)
            .map_err(|e| model_error(e.to_string()))?;
        let builder = builder
            .with_inter_threads(1)
            .map_err(|e| model_error(e.to_string()))?;
        builder
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| model_error(e.to_string()))?
            .commit_from_file(file)
            .map_err(|e| model_error(format!("ONNX Runtime cannot load the model: {e}")))
    }
}

/// The ONNX Runtime library this process would load, without loading it.
pub fn locate_library() -> Result<PathBuf, SkillError> {
    let dir = std::env::var_os("ORL_ONNXRUNTIME_DIR")
        .map_or_else(|| PathBuf::from(DEFAULT_RUNTIME_DIR), PathBuf::from);
    locate_library_in(std::env::var_os("ORT_DYLIB_PATH").map(PathBuf::from), &dir)
}

/// [`locate_library`] given the value of `ORT_DYLIB_PATH` and the install folder.
fn locate_library_in(ort_dylib_path: Option<PathBuf>, dir: &Path) -> Result<PathBuf, SkillError> {
    if let Some(path) = ort_dylib_path {
        if path.is_file() {
            return Ok(path);
        }
        return Err(SkillError::RuntimeMissing {
            looked: format!("ORT_DYLIB_PATH={} is not a file", path.display()),
            default_dir: dir.to_path_buf(),
        });
    }
    let capi = dir.join("onnxruntime").join("capi");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&capi)
        .into_iter()
        .flatten()
        .filter_map(Result::ok)
        .map(|entry| entry.path())
        .filter(|path| {
            path.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libonnxruntime.so."))
        })
        .collect();
    found.sort();
    found.pop().ok_or_else(|| SkillError::RuntimeMissing {
        looked: format!(
            "ORT_DYLIB_PATH is unset and {} holds no libonnxruntime.so.*",
            capi.display()
        ),
        default_dir: dir.to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_runtime_names_both_places_and_the_script() {
        let dir = std::env::temp_dir().join(format!("orl-skills-no-ort-{}", std::process::id()));
        let err = locate_library_in(None, &dir).unwrap_err().to_string();
        assert!(err.contains("ORT_DYLIB_PATH is unset"), "{err}");
        assert!(
            err.contains(&dir.join("onnxruntime/capi").display().to_string()),
            "{err}"
        );
        assert!(err.contains("scripts/onnxruntime"), "{err}");

        let err = locate_library_in(Some(dir.join("libonnxruntime.so.1.32.0")), &dir)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("is not a file") && err.contains("ORT_DYLIB_PATH="),
            "{err}"
        );
    }

    #[test]
    fn the_newest_versioned_library_in_the_folder_is_found() {
        let dir = std::env::temp_dir().join(format!("orl-skills-fake-ort-{}", std::process::id()));
        let capi = dir.join("onnxruntime/capi");
        std::fs::create_dir_all(&capi).unwrap();
        for name in [
            "libonnxruntime.so.1.31.0",
            "libonnxruntime.so.1.32.0",
            "other.so",
        ] {
            std::fs::write(capi.join(name), b"").unwrap();
        }
        assert_eq!(
            locate_library_in(None, &dir).unwrap(),
            capi.join("libonnxruntime.so.1.32.0")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
