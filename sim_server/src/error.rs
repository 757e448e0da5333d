use std::path::PathBuf;

/// Why orl-sim could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("scenario {path}: {source}")]
    Scenario {
        path: PathBuf,
        source: scenario::ScenarioError,
    },
    #[error("building the simulated world of {path}: {source}")]
    World {
        path: PathBuf,
        source: sim_backend::SimError,
    },
    #[error("--depth-rate {0} Hz must be finite, >= 0 and <= 1000 (0 turns the camera off)")]
    DepthRate(f64),
    #[error(transparent)]
    Ipc(#[from] messages::IpcError),
    #[error("depth render thread: {0}")]
    DepthStream(String),
}
