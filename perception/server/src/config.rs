//! What one `orl-perception` process runs with: the pipeline's tuning, the tracker's gate,
//! the frame-age limit and its IPC namespace, from defaults, an optional TOML file and the
//! command line (which wins).

use std::path::{Path, PathBuf};
use std::time::Duration;

use orl_perception::{ObjectTracker, PerceptionConfig};
use serde::Deserialize;

/// Everything the process needs to start.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// iceoryx2 service prefix ("" for none).
    pub namespace: String,
    /// Pipeline parameters; `max_frame_age_ns` is the refusal limit for old frames.
    pub pipeline: PerceptionConfig,
    pub tracker: TrackerConfig,
    /// How often throughput and refusals are logged.
    pub report_interval: Duration,
    /// Where the debug image of the latest processed frame is rewritten, once per report.
    pub debug_png: Option<PathBuf>,
    /// Lock-step simulation: frame times are simulated time, judged against the newest
    /// `ROBOT_STATE` time instead of CLOCK_MONOTONIC.
    pub lockstep: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            namespace: String::new(),
            pipeline: PerceptionConfig::default(),
            tracker: TrackerConfig::default(),
            report_interval: Duration::from_secs(5),
            debug_png: None,
            lockstep: false,
        }
    }
}

/// Identity gate of the object tracker.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Farthest an object's centre may move between two sightings and keep its id, m.
    pub max_match_distance: f64,
    /// Frames an unseen object keeps its id (hidden by the arm, out of view).
    pub max_missed_frames: u32,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        let t = ObjectTracker::default();
        Self {
            max_match_distance: t.max_match_distance,
            max_missed_frames: t.max_missed_frames,
        }
    }
}

impl TrackerConfig {
    pub fn tracker(&self) -> ObjectTracker {
        ObjectTracker::new(self.max_match_distance, self.max_missed_frames)
    }
}

/// The configuration file: every key optional.
///
/// ```toml
/// max_frame_age_ms = 100
/// [pipeline]            # any field of orl_perception::PerceptionConfig
/// voxel_size = 0.01
/// table_height_range = [0.1, 0.2]
/// [tracker]
/// max_match_distance = 0.05
/// max_missed_frames = 30
/// ```
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConfigFile {
    pub max_frame_age_ms: Option<u64>,
    pub pipeline: PerceptionConfig,
    pub tracker: TrackerConfig,
}

/// Why a configuration was refused; each names the file or option and the value.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("config file {path}: {reason}")]
    Parse { path: PathBuf, reason: String },
    #[error("{source_name}: {reason}")]
    Invalid { source_name: String, reason: String },
}

impl ConfigFile {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            path: path.to_owned(),
            reason: e.to_string(),
        })?;
        toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.to_owned(),
            reason: e.to_string(),
        })
    }
}

/// Command-line settings that override the file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    pub namespace: String,
    pub max_frame_age_ms: Option<u64>,
    pub report_interval: Option<Duration>,
    pub debug_png: Option<PathBuf>,
    pub lockstep: bool,
    /// Lowest and highest table top of the cell above the robot base, m (from its scenario):
    /// where the file sets no `table_height_range`, planes further than
    /// [`TABLE_TOP_MARGIN`] outside them are never the table.
    pub table_tops: Option<[f64; 2]>,
}

/// How far a table top may be measured from the cell's stated heights, m. The floor under a
/// table stands its whole height (at least 0.15 m in the paper's cells) lower.
pub const TABLE_TOP_MARGIN: f64 = 0.05;

/// Default frame-age limit: three frames at 30 fps.
pub const DEFAULT_MAX_FRAME_AGE_MS: u64 = 100;

impl ServerConfig {
    /// Defaults, then `file` (named `source_name` in errors), then `overrides`; validated.
    pub fn resolve(
        file: ConfigFile,
        source_name: &str,
        overrides: Overrides,
    ) -> Result<Self, ConfigError> {
        let invalid = |reason: String| ConfigError::Invalid {
            source_name: source_name.to_owned(),
            reason,
        };
        let mut pipeline = file.pipeline;
        let age_ms = overrides
            .max_frame_age_ms
            .or(file.max_frame_age_ms)
            .unwrap_or(DEFAULT_MAX_FRAME_AGE_MS);
        if age_ms == 0 {
            return Err(invalid(
                "max_frame_age_ms = 0: every frame would be refused".into(),
            ));
        }
        pipeline.max_frame_age_ns = age_ms.saturating_mul(1_000_000);
        if pipeline.table_height_range.is_none()
            && let Some([lo, hi]) = overrides.table_tops
        {
            pipeline.table_height_range = Some([lo - TABLE_TOP_MARGIN, hi + TABLE_TOP_MARGIN]);
        }
        pipeline.validate().map_err(|e| invalid(e.to_string()))?;
        let tracker = file.tracker;
        if !(tracker.max_match_distance.is_finite() && tracker.max_match_distance > 0.0) {
            return Err(invalid(format!(
                "tracker.max_match_distance = {} must be finite and > 0",
                tracker.max_match_distance
            )));
        }
        let report_interval = overrides
            .report_interval
            .unwrap_or(ServerConfig::default().report_interval);
        if report_interval.is_zero() {
            return Err(invalid("report interval must be > 0".into()));
        }
        Ok(Self {
            namespace: overrides.namespace,
            pipeline,
            tracker,
            report_interval,
            debug_png: overrides.debug_png,
            lockstep: overrides.lockstep,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ConfigFile, toml::de::Error> {
        toml::from_str(text)
    }

    #[test]
    fn the_cells_table_tops_bound_the_table_unless_the_file_does() {
        let tops = Overrides {
            table_tops: Some([0.15, 0.4]),
            ..Default::default()
        };
        let c = ServerConfig::resolve(ConfigFile::default(), "-", tops.clone()).unwrap();
        let [lo, hi] = c.pipeline.table_height_range.unwrap();
        assert!((lo - (0.15 - TABLE_TOP_MARGIN)).abs() < 1e-12);
        assert!((hi - (0.4 + TABLE_TOP_MARGIN)).abs() < 1e-12);
        let file = parse("[pipeline]\ntable_height_range = [0.7, 0.8]\n").unwrap();
        let c = ServerConfig::resolve(file, "f.toml", tops).unwrap();
        assert_eq!(c.pipeline.table_height_range, Some([0.7, 0.8]));
        let c = ServerConfig::resolve(ConfigFile::default(), "-", Overrides::default()).unwrap();
        assert_eq!(c.pipeline.table_height_range, None);
    }

    #[test]
    fn file_values_apply_and_the_command_line_wins() {
        let file = parse(
            "max_frame_age_ms = 250\n[pipeline]\nvoxel_size = 0.02\n\
             table_height_range = [0.1, 0.2]\n[tracker]\nmax_missed_frames = 5\n",
        )
        .unwrap();
        let c = ServerConfig::resolve(file.clone(), "f.toml", Overrides::default()).unwrap();
        assert_eq!(c.pipeline.max_frame_age_ns, 250_000_000);
        assert_eq!(c.pipeline.voxel_size, 0.02);
        assert_eq!(c.pipeline.table_height_range, Some([0.1, 0.2]));
        assert_eq!(
            c.pipeline.plane_iterations, 120,
            "unset fields keep defaults"
        );
        assert_eq!(c.tracker.max_missed_frames, 5);
        assert_eq!(c.tracker.max_match_distance, 0.05);
        let c = ServerConfig::resolve(
            file,
            "f.toml",
            Overrides {
                max_frame_age_ms: Some(40),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(c.pipeline.max_frame_age_ns, 40_000_000);
    }

    #[test]
    fn bad_values_and_unknown_keys_are_named() {
        let err = parse("[pipeline]\nvoxel_sise = 0.02\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("voxel_sise"), "{err}");
        let err = parse("[pipeline]\nmax_frame_age_ns = 5\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("max_frame_age_ns"),
            "set by the process only: {err}"
        );
        let file = parse("[pipeline]\nvoxel_size = -1.0\n").unwrap();
        let err = ServerConfig::resolve(file, "f.toml", Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("f.toml") && err.contains("voxel_size"),
            "{err}"
        );
        let err = ServerConfig::resolve(
            ConfigFile::default(),
            "command line",
            Overrides {
                max_frame_age_ms: Some(0),
                ..Default::default()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("max_frame_age_ms = 0"), "{err}");
        let err = ConfigFile::load(Path::new("/nonexistent/perception.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/perception.toml"), "{err}");
    }
}
