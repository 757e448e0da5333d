//! Scenario overlays: what a calibration measured of the cell (`orl calibrate table`), laid
//! over the scenario file it was measured in. The file keeps the cell as designed; the
//! overlay says where its tables really are, so the planner and perception take the measured
//! cell without the scenario being edited, and the simulator keeps the file as its truth.
//!
//! ```toml
//! # written by `orl calibrate table`
//! scenario = "pick-place"          # optional; checked against the scenario's name
//!
//! [[tables]]
//! name = "low_table"               # a table of the scenario
//! center = [0.7512, 0.0021, 0.0751] # replaces the file's values (each key optional)
//! size = [1.0, 0.5, 0.1502]
//! yaw = 0.0013
//!
//! [tables.measured]                # what was seen, for people and checks
//! top_z = 0.1502
//! normal = [0.0, 0.0, 1.0]
//! plane_rms_mm = 0.4
//! views = 6
//! edges = [{ side = "-x", start = [0.25, -0.2, 0.15], end = [0.25, 0.2, 0.15], support = 310 }]
//! ```
//!
//! A table an overlay names loses its randomisation: it was measured, there is nothing to draw.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::error::{ScenarioError, line_column};
use crate::validate::Scenario;

/// An overlay file, field for field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OverlayFile {
    /// Name of the scenario it was measured in; `None`: any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    #[serde(default)]
    pub tables: Vec<TableOverlay>,
}

/// The measured values of one table. Keys left out keep the scenario's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableOverlay {
    pub name: String,
    /// Centre of the box, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    /// Full extent of the box, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<[f64; 3]>,
    /// rad
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured: Option<MeasuredTable>,
}

/// What a table calibration saw: read back and checked, but the scenario takes only
/// `center`, `size` and `yaw`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredTable {
    /// Height of the top in the world, m.
    pub top_z: f64,
    /// Unit normal of the top, world frame.
    pub normal: [f64; 3],
    /// RMS of the plane's inliers about it, mm.
    pub plane_rms_mm: f64,
    /// Views the plane was measured in.
    pub views: usize,
    #[serde(default)]
    pub edges: Vec<MeasuredEdge>,
}

/// One straight edge of a table's top, world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredEdge {
    /// Which side of the table's box it is: `+x`, `-x`, `+y`, `-y` (table frame).
    pub side: String,
    pub start: [f64; 3],
    pub end: [f64; 3],
    /// Outline cells on it, over all views.
    pub support: usize,
}

/// The sides a measured edge may name.
pub const SIDES: [&str; 4] = ["+x", "-x", "+y", "-y"];

/// An overlay file read and checked on its own (its tables are checked against a scenario by
/// [`Scenario::with_overlay`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Overlay {
    pub path: PathBuf,
    pub file: OverlayFile,
    /// Line of each `[[tables]]` entry, for errors.
    lines: Vec<usize>,
}

#[derive(Deserialize)]
struct SpannedOverlay {
    #[serde(default)]
    scenario: Option<String>,
    #[serde(default)]
    tables: Vec<Spanned<TableOverlay>>,
}

impl Overlay {
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        // Unknown keys are refused by the plain form; the spanned one gives the lines.
        let syntax = |e: toml::de::Error| ScenarioError::syntax(path, text, &e);
        let file: OverlayFile = toml::from_str(text).map_err(syntax)?;
        let spanned: SpannedOverlay = toml::from_str(text).map_err(syntax)?;
        let lines: Vec<usize> = spanned
            .tables
            .iter()
            .map(|t| line_column(text, t.span().start).0)
            .collect();
        debug_assert_eq!(spanned.scenario, file.scenario);
        let overlay = Self {
            path: path.to_path_buf(),
            file,
            lines,
        };
        overlay.check_values()?;
        Ok(overlay)
    }

    fn invalid(&self, i: usize, field: String, message: String) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.path.clone(),
            line: self.lines.get(i).copied().unwrap_or(0),
            field,
            message,
        }
    }

    fn check_values(&self) -> Result<(), ScenarioError> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (i, t) in self.file.tables.iter().enumerate() {
            let f = |k: &str| format!("tables[{i}] ({}).{k}", t.name);
            if let Some(c) = t.center
                && !finite(&c)
            {
                return Err(self.invalid(i, f("center"), format!("must be finite, got {c:?}")));
            }
            if let Some(s) = t.size
                && !s.iter().all(|v| v.is_finite() && *v > 0.0)
            {
                return Err(self.invalid(i, f("size"), format!("must be positive, got {s:?}")));
            }
            if let Some(y) = t.yaw
                && !y.is_finite()
            {
                return Err(self.invalid(i, f("yaw"), format!("must be finite, got {y}")));
            }
            let Some(m) = &t.measured else { continue };
            if !(m.top_z.is_finite() && finite(&m.normal) && m.plane_rms_mm.is_finite()) {
                return Err(self.invalid(
                    i,
                    f("measured"),
                    "top_z, normal and plane_rms_mm must be finite".into(),
                ));
            }
            let n = nalgebra::Vector3::from(m.normal).norm();
            if (n - 1.0).abs() > 1e-3 {
                return Err(self.invalid(
                    i,
                    f("measured.normal"),
                    format!("must be a unit vector, got {:?} (norm {n})", m.normal),
                ));
            }
            for (k, e) in m.edges.iter().enumerate() {
                if !SIDES.contains(&e.side.as_str()) {
                    return Err(self.invalid(
                        i,
                        f(&format!("measured.edges[{k}].side")),
                        format!("{:?} is none of {SIDES:?}", e.side),
                    ));
                }
                if !(finite(&e.start) && finite(&e.end)) {
                    return Err(self.invalid(
                        i,
                        f(&format!("measured.edges[{k}]")),
                        "start and end must be finite".into(),
                    ));
                }
            }
        }
        Ok(())
    }
}

impl Scenario {
    /// Reads a scenario and lays `overlay` over it when given.
    pub fn load_with_overlay(
        path: impl AsRef<Path>,
        overlay: Option<&Path>,
    ) -> Result<Self, ScenarioError> {
        let scenario = Self::load(path)?;
        match overlay {
            Some(o) => scenario.with_overlay(&Overlay::load(o)?),
            None => Ok(scenario),
        }
    }

    /// The scenario with the overlay's tables: each named table takes the overlay's centre,
    /// size and yaw (those given) and loses its randomisation. Refused, naming the overlay's
    /// file, line and field, when a table is unknown, the overlay was measured in another
    /// scenario, or the objects no longer stand on their tables.
    pub fn with_overlay(mut self, overlay: &Overlay) -> Result<Self, ScenarioError> {
        if let Some(name) = &overlay.file.scenario
            && *name != self.name
        {
            return Err(ScenarioError::Invalid {
                path: overlay.path.clone(),
                line: 1,
                field: "scenario".into(),
                message: format!(
                    "measured in scenario `{name}`, not `{}` ({})",
                    self.name,
                    self.path.display()
                ),
            });
        }
        for (i, t) in overlay.file.tables.iter().enumerate() {
            let Some(table) = self.tables.iter_mut().find(|x| x.name == t.name) else {
                let known: Vec<&str> = self.tables.iter().map(|x| x.name.as_str()).collect();
                return Err(overlay.invalid(
                    i,
                    format!("tables[{i}].name"),
                    format!(
                        "no table `{}` in {} (tables: {})",
                        t.name,
                        self.path.display(),
                        known.join(", ")
                    ),
                ));
            };
            if let Some(c) = t.center {
                table.center = c;
            }
            if let Some(s) = t.size {
                table.size = s;
            }
            if let Some(y) = t.yaw {
                table.yaw = y;
            }
            self.randomize
                .retain(|r| r.table.as_deref() != Some(t.name.as_str()));
        }
        // Objects, regions and targets must still stand on their (moved) tables.
        if let Err(e) = self.check_nominal("") {
            return Err(ScenarioError::Invalid {
                path: overlay.path.clone(),
                line: overlay.lines.first().copied().unwrap_or(0),
                field: "tables".into(),
                message: format!(
                    "with these tables the scenario {} no longer holds: {e}",
                    self.path.display()
                ),
            });
        }
        self.overlay = Some(overlay.path.clone());
        Ok(self)
    }
}
