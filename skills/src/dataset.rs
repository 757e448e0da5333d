//! The sub-goal dataset of a skill: records {x0, x_g, x̂_g, s}, n episodes per (x0, x_g) pair
//! (the paper's data generation).
//!
//! On disk a dataset is a folder of columns, one NumPy `.npy` file each (little-endian, C
//! order), so `numpy.load` reads every column directly:
//!
//! | file | dtype | shape | meaning |
//! |---|---|---|---|
//! | `format.toml` | — | — | `format = "orl-subgoal-dataset"`, `version`, `state_dim`, `goal_dim`, `effects_per_pair`, `pairs` |
//! | `initial_states.npy` | `<f8` | `[pairs, state_dim]` | x0 |
//! | `sub_goals.npy` | `<f8` | `[pairs, goal_dim]` | x_g |
//! | `effect_states.npy` | `<f8` | `[pairs, effects_per_pair, state_dim]` | x̂_g of each episode |
//! | `success.npy` | `\|b1` | `[pairs, effects_per_pair]` | s of each episode |
//!
//! Record j of pair i is (`initial_states[i]`, `sub_goals[i]`, `effect_states[i, j]`,
//! `success[i, j]`). The writer replaces each column atomically (write, then rename) and
//! writes `format.toml` last; the reader checks every column against it, so a half-written
//! folder is an error, not a silently shorter dataset.

use std::io::Read;
use std::path::{Path, PathBuf};

use ndarray::{Array2, Array3};
use ndarray_npy::{ReadNpyError, read_npy, write_npy};
use serde::{Deserialize, Serialize};

use crate::SkillError;
use crate::error::{toml_error, toml_parse_error};

/// `format` in `format.toml`.
pub const DATASET_FORMAT: &str = "orl-subgoal-dataset";
/// The dataset version this crate reads and writes.
pub const DATASET_VERSION: u32 = 1;

const HEADER_FILE: &str = "format.toml";
const INITIAL_STATES: &str = "initial_states.npy";
const SUB_GOALS: &str = "sub_goals.npy";
const EFFECT_STATES: &str = "effect_states.npy";
const SUCCESS: &str = "success.npy";

/// Dimensions of a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DatasetShape {
    /// Elements of x0 and of each effect state x̂_g.
    pub state_dim: usize,
    /// Elements of a sub-goal x_g.
    pub goal_dim: usize,
    /// n: episodes run per (x0, x_g) pair.
    pub effects_per_pair: usize,
}

/// The outcome of one episode from x0 towards x_g.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeOutcome<'a> {
    /// x̂_g: the state the episode ended in.
    pub effect_state: &'a [f64],
    /// s: whether `||x_g - x̂_g|| <= epsilon` (decided by the data generator).
    pub success: bool,
}

/// A sub-goal dataset in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct SubGoalDataset {
    shape: DatasetShape,
    initial_states: Vec<f64>,
    sub_goals: Vec<f64>,
    effect_states: Vec<f64>,
    success: Vec<bool>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    format: String,
    version: u32,
    state_dim: usize,
    goal_dim: usize,
    effects_per_pair: usize,
    pairs: usize,
}

impl SubGoalDataset {
    /// An empty dataset.
    pub fn new(shape: DatasetShape) -> Result<Self, SkillError> {
        if shape.state_dim == 0 || shape.goal_dim == 0 || shape.effects_per_pair == 0 {
            return Err(SkillError::input(
                "dataset shape",
                format!("every dimension must be at least 1: {shape:?}"),
            ));
        }
        Ok(Self {
            shape,
            initial_states: Vec::new(),
            sub_goals: Vec::new(),
            effect_states: Vec::new(),
            success: Vec::new(),
        })
    }

    /// The dimensions.
    pub fn shape(&self) -> DatasetShape {
        self.shape
    }

    /// Number of (x0, x_g) pairs.
    pub fn pairs(&self) -> usize {
        self.sub_goals.len() / self.shape.goal_dim
    }

    /// Number of records (episodes): pairs × n.
    pub fn records(&self) -> usize {
        self.success.len()
    }

    /// x0 of `pair`.
    pub fn initial_state(&self, pair: usize) -> &[f64] {
        let d = self.shape.state_dim;
        &self.initial_states[pair * d..(pair + 1) * d]
    }

    /// x_g of `pair`.
    pub fn sub_goal(&self, pair: usize) -> &[f64] {
        let g = self.shape.goal_dim;
        &self.sub_goals[pair * g..(pair + 1) * g]
    }

    /// x̂_g of episode `episode` (0..n) of `pair`.
    pub fn effect_state(&self, pair: usize, episode: usize) -> &[f64] {
        let (d, n) = (self.shape.state_dim, self.shape.effects_per_pair);
        let start = (pair * n + episode) * d;
        &self.effect_states[start..start + d]
    }

    /// s of episode `episode` of `pair`.
    pub fn success(&self, pair: usize, episode: usize) -> bool {
        self.success[pair * self.shape.effects_per_pair + episode]
    }

    /// Appends the n episodes run from `initial_state` towards `sub_goal`.
    pub fn push(
        &mut self,
        initial_state: &[f64],
        sub_goal: &[f64],
        episodes: &[EpisodeOutcome],
    ) -> Result<(), SkillError> {
        let s = self.shape;
        let check = |what: &str, values: &[f64], len: usize| {
            if values.len() != len {
                return Err(SkillError::input(
                    what,
                    format!("{} values, the dataset holds {len}", values.len()),
                ));
            }
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(SkillError::input(
                    what,
                    format!("element {i} is {}", values[i]),
                ));
            }
            Ok(())
        };
        check("initial state", initial_state, s.state_dim)?;
        check("sub-goal", sub_goal, s.goal_dim)?;
        if episodes.len() != s.effects_per_pair {
            return Err(SkillError::input(
                "episodes",
                format!(
                    "{} episodes, the dataset holds {} per pair",
                    episodes.len(),
                    s.effects_per_pair
                ),
            ));
        }
        for episode in episodes {
            check("effect state", episode.effect_state, s.state_dim)?;
        }
        self.initial_states.extend_from_slice(initial_state);
        self.sub_goals.extend_from_slice(sub_goal);
        for episode in episodes {
            self.effect_states.extend_from_slice(episode.effect_state);
            self.success.push(episode.success);
        }
        Ok(())
    }

    /// Reads the dataset folder `dir`.
    pub fn read(dir: &Path) -> Result<Self, SkillError> {
        let header_file = dir.join(HEADER_FILE);
        let text =
            std::fs::read_to_string(&header_file).map_err(|e| SkillError::io(&header_file, &e))?;
        let header: Header =
            toml::from_str(&text).map_err(|e| toml_parse_error(&header_file, &text, &e))?;
        let field_error = |field: &str, message: String| {
            let span = text.find(field).map(|start| start..start + field.len());
            toml_error(&header_file, &text, span, field, message)
        };
        if header.format != DATASET_FORMAT {
            return Err(field_error(
                "format",
                format!("`{}` is not `{DATASET_FORMAT}`", header.format),
            ));
        }
        if header.version != DATASET_VERSION {
            return Err(field_error(
                "version",
                format!(
                    "version {} is not the supported {DATASET_VERSION}",
                    header.version
                ),
            ));
        }
        let shape = DatasetShape {
            state_dim: header.state_dim,
            goal_dim: header.goal_dim,
            effects_per_pair: header.effects_per_pair,
        };
        let mut data = Self::new(shape).map_err(|e| field_error("state_dim", e.to_string()))?;
        let (p, d, g, n) = (
            header.pairs,
            shape.state_dim,
            shape.goal_dim,
            shape.effects_per_pair,
        );

        let x0: Array2<f64> = read_column(dir, INITIAL_STATES, &[p, d])?;
        let xg: Array2<f64> = read_column(dir, SUB_GOALS, &[p, g])?;
        let effects: Array3<f64> = read_column(dir, EFFECT_STATES, &[p, n, d])?;
        let success: Array2<bool> = read_column(dir, SUCCESS, &[p, n])?;
        data.initial_states = finite_column(dir, INITIAL_STATES, x0.iter().copied().collect())?;
        data.sub_goals = finite_column(dir, SUB_GOALS, xg.iter().copied().collect())?;
        data.effect_states = finite_column(dir, EFFECT_STATES, effects.iter().copied().collect())?;
        // Logical (C) order whatever the file's `fortran_order`.
        data.success = success.iter().copied().collect();
        Ok(data)
    }

    /// Writes the dataset into the folder `dir` (created if missing), replacing any there.
    pub fn write(&self, dir: &Path) -> Result<(), SkillError> {
        std::fs::create_dir_all(dir).map_err(|e| SkillError::io(dir, &e))?;
        let (p, s) = (self.pairs(), self.shape);
        let array2 = |values: &[f64], cols: usize| {
            Array2::from_shape_vec((p, cols), values.to_vec()).expect("column length is p x cols")
        };
        write_column(
            dir,
            INITIAL_STATES,
            &array2(&self.initial_states, s.state_dim),
        )?;
        write_column(dir, SUB_GOALS, &array2(&self.sub_goals, s.goal_dim))?;
        let effects = Array3::from_shape_vec(
            (p, s.effects_per_pair, s.state_dim),
            self.effect_states.clone(),
        )
        .expect("effect column length is p x n x d");
        write_column(dir, EFFECT_STATES, &effects)?;
        let success = Array2::from_shape_vec((p, s.effects_per_pair), self.success.clone())
            .expect("success column length is p x n");
        write_column(dir, SUCCESS, &success)?;
        let header = Header {
            format: DATASET_FORMAT.into(),
            version: DATASET_VERSION,
            state_dim: s.state_dim,
            goal_dim: s.goal_dim,
            effects_per_pair: s.effects_per_pair,
            pairs: p,
        };
        let text = toml::to_string(&header).expect("the header serialises");
        let file = dir.join(HEADER_FILE);
        let tmp = dir.join(format!(".{HEADER_FILE}.tmp"));
        std::fs::write(&tmp, text).map_err(|e| SkillError::io(&tmp, &e))?;
        std::fs::rename(&tmp, &file).map_err(|e| SkillError::io(&file, &e))
    }
}

/// Writes a dataset while it is generated: episodes are appended in memory and the folder is
/// rewritten on [`DatasetWriter::flush`] (every so many pairs) and [`DatasetWriter::finish`],
/// so an interrupted generation keeps what was flushed.
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    data: SubGoalDataset,
}

impl DatasetWriter {
    /// A writer of a new dataset in `dir`; refuses a folder that already holds one.
    pub fn create(dir: &Path, shape: DatasetShape) -> Result<Self, SkillError> {
        if dir.join(HEADER_FILE).exists() {
            return Err(SkillError::Io {
                path: dir.join(HEADER_FILE),
                message: "a dataset is already there; use DatasetWriter::append_to to extend it"
                    .into(),
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            data: SubGoalDataset::new(shape)?,
        })
    }

    /// A writer that extends the dataset in `dir`.
    pub fn append_to(dir: &Path) -> Result<Self, SkillError> {
        Ok(Self {
            dir: dir.to_path_buf(),
            data: SubGoalDataset::read(dir)?,
        })
    }

    /// Appends the n episodes of one (x0, x_g) pair (see [`SubGoalDataset::push`]).
    pub fn append(
        &mut self,
        initial_state: &[f64],
        sub_goal: &[f64],
        episodes: &[EpisodeOutcome],
    ) -> Result<(), SkillError> {
        self.data.push(initial_state, sub_goal, episodes)
    }

    /// Pairs appended so far (flushed or not).
    pub fn pairs(&self) -> usize {
        self.data.pairs()
    }

    /// Writes everything appended so far to the folder.
    pub fn flush(&mut self) -> Result<(), SkillError> {
        self.data.write(&self.dir)
    }

    /// Flushes and returns the dataset.
    pub fn finish(mut self) -> Result<SubGoalDataset, SkillError> {
        self.flush()?;
        Ok(self.data)
    }
}

fn write_column<A: ndarray_npy::WriteNpyExt>(
    dir: &Path,
    name: &str,
    array: &A,
) -> Result<(), SkillError> {
    let file = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp"));
    write_npy(&tmp, array).map_err(|e| SkillError::Io {
        path: tmp.clone(),
        message: e.to_string(),
    })?;
    std::fs::rename(&tmp, &file).map_err(|e| SkillError::io(&file, &e))
}

/// Byte length of a .npy header (magic, version, length field and the header text), from the
/// first bytes of the file; `None` when they are not a .npy preamble.
fn npy_header_len(file: &Path) -> Option<u64> {
    let mut preamble = [0u8; 12];
    let mut f = std::fs::File::open(file).ok()?;
    f.read_exact(&mut preamble).ok()?;
    if &preamble[..6] != b"\x93NUMPY" {
        return None;
    }
    match preamble[6] {
        1 => Some(10 + u64::from(u16::from_le_bytes([preamble[8], preamble[9]]))),
        2 | 3 => Some(12 + u64::from(u32::from_le_bytes(preamble[8..12].try_into().ok()?))),
        _ => None,
    }
}

/// Reads one column and checks its shape against the header's.
fn read_column<A>(dir: &Path, name: &str, expected: &[usize]) -> Result<A, SkillError>
where
    A: ndarray_npy::ReadNpyExt + HasShape,
{
    let file = dir.join(name);
    let file_len = std::fs::metadata(&file)
        .map_err(|e| SkillError::io(&file, &e))?
        .len();
    let header_len = npy_header_len(&file);
    let header = match header_len {
        Some(h) => format!("header (bytes 0..{h})"),
        None => "header (bytes 0..12)".into(),
    };
    let array: A = read_npy(&file).map_err(|e| {
        let header = header.clone();
        let data_start = header_len.unwrap_or(0);
        match e {
            ReadNpyError::Io(e) => SkillError::io(&file, &e),
            ReadNpyError::ParseHeader(e) => {
                SkillError::dataset(&file, header, format!("not a .npy header: {e}"))
            }
            ReadNpyError::WrongNdim(got, want) => SkillError::dataset(
                &file,
                header,
                format!(
                    "field `shape`: {} dimensions, expected {want}",
                    got.map_or("unknown".into(), |g| g.to_string())
                ),
            ),
            ReadNpyError::WrongDescriptor(descr) => SkillError::dataset(
                &file,
                header,
                format!("field `descr`: {descr} is not this column's dtype"),
            ),
            ReadNpyError::LengthOverflow => {
                SkillError::dataset(&file, header, "field `shape`: the element count overflows")
            }
            ReadNpyError::MissingData => SkillError::dataset(
                &file,
                format!("data at byte offset {data_start}"),
                format!(
                    "truncated: the header's shape needs more data than the {} bytes between \
                     offset {data_start} and the end of the file at offset {file_len}",
                    file_len.saturating_sub(data_start)
                ),
            ),
            ReadNpyError::ExtraBytes(extra) => SkillError::dataset(
                &file,
                format!("byte offset {}", file_len - extra as u64),
                format!("{extra} bytes after the data the header describes"),
            ),
            ReadNpyError::ParseData(e) => SkillError::dataset(
                &file,
                format!("data from byte offset {data_start}"),
                format!("invalid element: {e}"),
            ),
        }
    })?;
    if array.dims() != expected {
        return Err(SkillError::dataset(
            &file,
            header,
            format!(
                "field `shape`: {:?}, but {HEADER_FILE} says {expected:?}",
                array.dims()
            ),
        ));
    }
    Ok(array)
}

/// Rejects NaN and infinite values, naming the element's byte offset.
fn finite_column(dir: &Path, name: &str, values: Vec<f64>) -> Result<Vec<f64>, SkillError> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let file = dir.join(name);
        let start = npy_header_len(&file).unwrap_or(0);
        return Err(SkillError::dataset(
            &file,
            format!("data at byte offset {}", start + 8 * i as u64),
            format!("element {i} is {}", values[i]),
        ));
    }
    Ok(values)
}

/// The shape of a column as read.
trait HasShape {
    fn dims(&self) -> &[usize];
}

impl<T> HasShape for Array2<T> {
    fn dims(&self) -> &[usize] {
        self.shape()
    }
}

impl<T> HasShape for Array3<T> {
    fn dims(&self) -> &[usize] {
        self.shape()
    }
}
