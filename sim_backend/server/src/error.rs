use std::path::PathBuf;

/// Why orl-sim could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("scenario {path}: {source}")]
    Scenario {
        path: PathBuf,
        source: orl_scenario::ScenarioError,
    },
    #[error("building the simulated world of {path}: {source}")]
    World {
        path: PathBuf,
        source: orl_sim_world::SimError,
    },
    #[error("--depth-rate {0} Hz must be finite, >= 0 and <= 1000 (0 turns the camera off)")]
    DepthRate(f64),
    #[error(
        "--follow-arm follows an arm in real time; it cannot run with --lockstep (which steps \
         on joint commands)"
    )]
    FollowInLockstep,
    #[error(transparent)]
    Ipc(#[from] orl_messages::IpcError),
    #[error("depth render thread: {0}")]
    DepthStream(String),
}

impl ServerError {
    /// Whether the error is in what orl-sim was given (scenario, settings), not in running.
    pub fn is_configuration(&self) -> bool {
        matches!(
            self,
            ServerError::Scenario { .. }
                | ServerError::World { .. }
                | ServerError::DepthRate(_)
                | ServerError::FollowInLockstep
        )
    }
}

impl From<ServerError> for orl_process::ProcessError {
    fn from(e: ServerError) -> Self {
        if e.is_configuration() {
            Self::bad_input(e)
        } else {
            Self::failure(e)
        }
    }
}
