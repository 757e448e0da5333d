//! `skill.toml`, the manifest of a skill bundle: what the skill is symbolically (name,
//! arguments, PDDL operator), its spaces, its models and its data. See `docs/skills.md` for an
//! annotated example.
//!
//! Loading validates every value and that every named file exists; an error names
//! `file:line:column`, the dotted field and what is wrong.

use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use crate::error::{toml_error, toml_parse_error};
use crate::{SkillError, Space};

/// The file name of a bundle's manifest inside its folder.
pub const MANIFEST_FILE: &str = "skill.toml";

/// The bundle format this crate reads (`format` in the manifest).
pub const BUNDLE_FORMAT: u32 = 1;

/// The largest state dimension the sub-goal generator's KD-tree is built for.
pub const MAX_STATE_DIM: usize = 16;

/// A validated skill manifest.
#[derive(Debug, Clone)]
pub struct SkillManifest {
    /// The manifest file.
    pub file: PathBuf,
    /// The bundle folder (the manifest's folder); relative paths are resolved against it.
    pub dir: PathBuf,
    /// Skill name, e.g. `retrieve`; the PDDL action's name.
    pub name: String,
    /// PDDL parameters of the operator, e.g. `["?a", "?o", "?p", "?x_0", "?x_g"]`.
    pub arguments: Vec<String>,
    /// The PDDL operator text (inline, or read from `operator_file`).
    pub operator: String,
    /// Goal tolerance: an episode succeeded when `||x_g - x̂_g|| <= epsilon`.
    pub epsilon: f64,
    /// Number of nearest initial states the sub-goal generator looks at.
    pub k: usize,
    /// Versions the bundle was made with.
    pub versions: Versions,
    /// The four spaces.
    pub spaces: Spaces,
    /// The policy model and its tensor names.
    pub policy: PolicySpec,
    /// The state discriminator model and its tensor names.
    pub discriminator: DiscriminatorSpec,
    /// The sub-goal dataset folder (see [`crate::dataset`]).
    pub dataset: PathBuf,
    /// How a task planner grounds the operator's skill predicates; `None` for a bundle that
    /// declares none (it can be run and evaluated, not planned with).
    pub planning: Option<PlanningSpec>,
    /// What the policy's action means for the hand; `None` for a bundle that the stack cannot
    /// carry out on the arm (it can still be planned with and evaluated).
    pub motion: Option<MotionSpec>,
}

/// The `[motion]` table: how one action of the policy becomes a motion of the hand, so the
/// stack executes exactly what the skill was trained on.
#[derive(Debug, Clone, PartialEq)]
pub enum MotionSpec {
    /// EdgePush: the closed fingers' box, `pusher_half_extents`, starts on a circle of
    /// `push_radius` (or farther, to start clear of the object) about the object's centre at
    /// the angle `2 pi a0`, heads back across the centre turned by `pi (a1 - 0.5)`, and
    /// pushes `max_push * a2` in a straight line at `speed`, `push_gap` above the table.
    EdgePush(EdgePushMotion),
    /// Retrieve by sweeping: held at `grip`, the bar is picked up, carried to beside the cup
    /// and set down there, turned about the hand and let go ([`crate::retrieve::SweepSpace`]
    /// says what the action's three elements in [-1, 1] span).
    Sweep(SweepMotion),
}

/// [`MotionSpec::Sweep`]'s parameters, m, rad, m/s and rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepMotion {
    /// The grip on the bar, m along its axis from its centre.
    pub grip: f64,
    /// Range of the grip's distance from the cup towards the goal, m.
    pub short: [f64; 2],
    /// Range of the gap between the bar's side and the cup's footprint circle, m.
    pub gap: [f64; 2],
    /// Range of the turn about the hand, rad.
    pub turn: [f64; 2],
    /// Speed of the hand along straight lines, m/s.
    pub speed: f64,
    /// Rate of the turn, rad/s.
    pub yaw_rate: f64,
    /// Seconds of the speed ramp at either end of each line.
    pub ramp: f64,
    /// Most sweeps of one call (the episode length it was trained with).
    pub max_steps: u32,
}

impl SweepMotion {
    /// Height the hand lifts the bar to after grasping it, and carries it at where it can,
    /// m (over a 6 cm cup with room).
    pub const CARRY_LIFT: f64 = 0.1;
    /// Height above the set-down the carry ends at where the reach needs it (it shrinks with
    /// height), and the lift after letting go, m: transits are checked against the scene
    /// with the bar in the hand.
    pub const CLEARANCE: f64 = 0.04;
    /// Height of the bar above the table while it turns: dragged along the table it would
    /// twist in the fingers, m.
    pub const TURN_LIFT: f64 = 0.003;

    /// The action's ranges.
    pub fn space(&self) -> crate::retrieve::SweepSpace {
        crate::retrieve::SweepSpace {
            grip: self.grip,
            short: self.short,
            gap: self.gap,
            turn: self.turn,
        }
    }
}

/// [`MotionSpec::EdgePush`]'s parameters, m and m/s.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgePushMotion {
    pub push_radius: f64,
    pub max_push: f64,
    /// Clearance of the pusher's box from the object at the start.
    pub start_clearance: f64,
    pub pusher_half_extents: [f64; 3],
    /// Height of the pusher's bottom above the table.
    pub push_gap: f64,
    pub speed: f64,
    /// Seconds of the speed ramp at either end of the push.
    pub ramp: f64,
    /// Most pushes of one call (the episode length it was trained with).
    pub max_steps: u32,
}

impl EdgePushMotion {
    /// Height above the push's start the closed fingers come straight down from, m.
    pub const APPROACH: f64 = 0.1;
    /// Straight lift of the hand after the push, m.
    pub const RETREAT: f64 = 0.2;
    /// The fingertips' distance below the TCP (the Franka Hand's finger pads: centre 0.028 m
    /// and half length 0.025 m on fingers 0.0584 m down the hand; TCP at 0.1034 m), m.
    pub const FINGERTIP_BELOW_TCP: f64 = 0.008;

    /// The hand's yaw for a push heading `heading` (rad, world): the closed fingers are
    /// square, so every quarter turn presents the same face; of those, the one nearest the
    /// wrist's yaw at home, `home` (a small turn of the arm).
    pub fn hand_yaw(heading: f64, home: f64) -> f64 {
        use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
        home + ((heading - home + FRAC_PI_4).rem_euclid(FRAC_PI_2) - FRAC_PI_4)
    }

    /// Height of the TCP above the table top while pushing, m.
    pub fn tcp_height(&self) -> f64 {
        self.push_gap + Self::FINGERTIP_BELOW_TCP
    }

    /// Distance of the push start from the centre of an object of footprint radius
    /// `footprint`: `push_radius`, or farther for the pusher to start clear of it.
    pub fn start_radius(&self, footprint: f64) -> f64 {
        let [hx, hy, _] = self.pusher_half_extents;
        self.push_radius
            .max(footprint + hx.hypot(hy) + self.start_clearance)
    }

    /// The push that `action` (in [0, 1]^3) asks for on an object centred at `centre` with
    /// footprint radius `footprint`: start and end of the pusher box's centre in the table
    /// plane.
    pub fn push_line(
        &self,
        action: &[f32],
        centre: [f64; 2],
        footprint: f64,
    ) -> ([f64; 2], [f64; 2]) {
        use std::f64::consts::{PI, TAU};
        let a = |i: usize| f64::from(action[i]);
        let angle = TAU * a(0);
        let radius = self.start_radius(footprint);
        let start = [
            centre[0] + radius * angle.cos(),
            centre[1] + radius * angle.sin(),
        ];
        let heading = angle + PI + PI * (a(1) - 0.5);
        let length = self.max_push * a(2);
        let end = [
            start[0] + length * heading.cos(),
            start[1] + length * heading.sin(),
        ];
        (start, end)
    }
}

/// The `[planning]` table: which predicates of the operator Θ and σ decide, and how the
/// skill's state x is built from the scene, so that a planner can add the skill's action and
/// streams with no code of its own.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanningSpec {
    /// Precondition predicate binding the skill's objects and their poses to its state:
    /// `(STATE ?o1 ?p1 .. ?on ?pn ?x_0)`, x_0 the concatenated features of each pose.
    pub state: String,
    /// Number of objects in the state predicate (its arity is `2 * objects + 1`).
    pub objects: usize,
    /// Precondition predicate Θ decides: `(FROM ?x_0)`.
    pub from: String,
    /// Precondition predicate σ certifies: `(TO ?x_0 ?x_g)`.
    pub to: String,
    /// The operator parameter whose object the next action handles (Retrieve: the cup); σ's
    /// optimism is judged on its effect pose.
    pub target: String,
    /// Its place among the state predicate's objects (0-based).
    pub target_index: usize,
    /// Features of one object's pose in the state vector.
    pub object_state: ObjectState,
    /// Whether π is conditioned on the sub-goal x_g (Retrieve's is, EdgePush's is not); a
    /// policy that is not is judged by its neighbourhood's share of useful outcomes.
    pub steered: bool,
    /// For a Θ that reads the policy's observation, the view the planner renders from the
    /// scene it estimates to ask it.
    pub observation: Option<ObservationKind>,
    /// The observation the planner builds for π in execution: `observation`'s view unless
    /// the table names another (Retrieve: `pull_frame`); `None` when the planner builds none.
    pub policy_observation: Option<ObservationKind>,
    /// The target objects the skill was trained on, by half their footprint's larger
    /// horizontal extent (a cylinder's radius), m: `[smallest, largest]`. The planner offers
    /// the skill no other object (Θ and π never saw one); `None`: any.
    pub target_size: Option<[f64; 2]>,
}

/// An observation the planner can render from the poses it believes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObservationKind {
    /// EdgePush's view: the table seen straight down from above the target object, labelled
    /// per pixel beyond the edge (0), table (1) or object (2), 48 rows of 64.
    TopDownDepth,
    /// Retrieve's: the state (bar, then cup, as `[x, y, yaw]` with the yaw folded to a half
    /// turn), the goal `[x, y]`, and the bar's pose in the pull frame with the cup's distance
    /// from the goal ([`crate::retrieve::write_pull_features`]).
    PullFrame,
}

impl ObservationKind {
    /// Number of observation elements.
    pub const fn elements(self) -> usize {
        match self {
            Self::TopDownDepth => 48 * 64,
            Self::PullFrame => crate::retrieve::OBSERVATION_LEN,
        }
    }
}

/// The features of one object's pose in a skill's state vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectState {
    /// `[x, y, yaw]` in the world frame, yaw folded into `[-pi/2, pi/2]` (objects that look
    /// the same turned half a turn: a bar, a box).
    XyYawHalfTurn,
    /// `[x, y, yaw]` in the world frame, yaw in `[-pi, pi]`.
    XyYaw,
}

impl ObjectState {
    /// Number of state elements per object.
    pub const fn features(self) -> usize {
        3
    }
}

/// Versions recorded in a bundle.
#[derive(Debug, Clone, PartialEq)]
pub struct Versions {
    /// orl version that wrote the bundle.
    pub orl: String,
    /// ONNX opset the models were exported with.
    pub opset: u32,
    /// ONNX Runtime version the models were checked with.
    pub ort: String,
}

/// The spaces of a skill.
#[derive(Debug, Clone, PartialEq)]
pub struct Spaces {
    /// X of the paper: initial states x0 and effect states x̂g (a vector, bounded).
    pub state: Space,
    /// Sub-goals x_g (a vector).
    pub goal: Space,
    /// What the policy observes (a vector or an image).
    pub observation: Space,
    /// What the policy outputs (a vector, bounded).
    pub action: Space,
}

/// How a policy's raw output relates to the action space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionScaling {
    /// The model outputs values in [-1, 1] (tanh-squashed, as Stable-Baselines3's SAC actor);
    /// they are mapped affinely onto [low, high] and clipped.
    Normalized,
    /// The model outputs actions in the action space's units; they are clipped to [low, high].
    Bounded,
}

/// The policy model.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicySpec {
    /// The .onnx file.
    pub file: PathBuf,
    /// Input tensor fed the observation, `[batch, ..observation.shape]`.
    pub observation_input: String,
    /// Input tensor fed the sub-goal, `[batch, goal.len]`; `None` for a policy without goal.
    pub goal_input: Option<String>,
    /// Output tensor holding the action, `[batch, action.len]`.
    pub action_output: String,
    /// How the output maps onto the action space.
    pub action_scaling: ActionScaling,
}

/// Which space the discriminator reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiscriminatorInput {
    /// The state x0 (the paper's χ = x0), for vector states.
    State,
    /// The observation, for image-based skills (EdgePush's CNN).
    Observation,
}

/// What the discriminator outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProbabilityKind {
    /// A probability in [0, 1] (the model ends in a sigmoid).
    Probability,
    /// A logit; the sigmoid is applied here (models trained with BCE-with-logits).
    Logit,
}

/// The state discriminator model.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscriminatorSpec {
    /// The .onnx file.
    pub file: PathBuf,
    /// Input tensor name.
    pub input: String,
    /// Which space feeds the input, `[batch, ..space.shape]`.
    pub input_space: DiscriminatorInput,
    /// Output tensor name, `[batch, 1]` or `[batch]`.
    pub output: String,
    /// Probability or logit.
    pub output_kind: ProbabilityKind,
    /// Success probability at and above which a state is accepted (the paper uses 0.5).
    pub threshold: f64,
}

// ---- the TOML as written ---------------------------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawManifest {
    format: Spanned<u32>,
    name: Spanned<String>,
    arguments: Spanned<Vec<String>>,
    operator: Option<Spanned<String>>,
    operator_file: Option<Spanned<String>>,
    epsilon: Spanned<f64>,
    k: Spanned<i64>,
    versions: RawVersions,
    spaces: RawSpaces,
    policy: RawPolicy,
    discriminator: RawDiscriminator,
    dataset: RawDataset,
    planning: Option<RawPlanning>,
    motion: Option<Spanned<RawMotion>>,
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum RawMotion {
    EdgePush(EdgePushMotion),
    Sweep(SweepMotion),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlanning {
    state: Spanned<String>,
    from: Spanned<String>,
    to: Spanned<String>,
    target: Spanned<String>,
    object_state: Spanned<ObjectState>,
    steered: bool,
    #[serde(default)]
    observation: Option<Spanned<ObservationKind>>,
    #[serde(default)]
    policy_observation: Option<Spanned<ObservationKind>>,
    #[serde(default)]
    target_size: Option<Spanned<[f64; 2]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVersions {
    orl: Spanned<String>,
    opset: Spanned<i64>,
    ort: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpaces {
    state: RawSpace,
    goal: RawSpace,
    observation: RawSpace,
    action: RawSpace,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawBound {
    All(f64),
    Each(Vec<f64>),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpace {
    shape: Spanned<Vec<i64>>,
    low: Spanned<RawBound>,
    high: Spanned<RawBound>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPolicy {
    file: Spanned<String>,
    #[serde(default = "default_observation_input")]
    observation_input: String,
    goal_input: Option<String>,
    #[serde(default = "default_action_output")]
    action_output: String,
    action_scaling: ActionScaling,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDiscriminator {
    file: Spanned<String>,
    #[serde(default = "default_discriminator_input")]
    input: String,
    #[serde(default = "default_input_space")]
    input_space: DiscriminatorInput,
    #[serde(default = "default_discriminator_output")]
    output: String,
    #[serde(default = "default_output_kind")]
    output_kind: ProbabilityKind,
    #[serde(default = "default_threshold")]
    threshold: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDataset {
    dir: Spanned<String>,
}

fn default_observation_input() -> String {
    "observation".into()
}
fn default_action_output() -> String {
    "action".into()
}
fn default_discriminator_input() -> String {
    "state".into()
}
fn default_input_space() -> DiscriminatorInput {
    DiscriminatorInput::State
}
fn default_discriminator_output() -> String {
    "success_probability".into()
}
fn default_output_kind() -> ProbabilityKind {
    ProbabilityKind::Probability
}
fn default_threshold() -> Spanned<f64> {
    Spanned::new(0..0, 0.5)
}

/// Errors at spans of one manifest text.
struct Locator<'a> {
    file: &'a Path,
    text: &'a str,
}

impl Locator<'_> {
    fn error(&self, span: Range<usize>, field: &str, message: impl Into<String>) -> SkillError {
        let span = (span != (0..0)).then_some(span);
        toml_error(self.file, self.text, span, field, message)
    }

    /// A file named relative to the bundle folder, which must exist (as a file or a folder).
    fn existing(
        &self,
        dir: &Path,
        name: &Spanned<String>,
        field: &str,
        folder: bool,
    ) -> Result<PathBuf, SkillError> {
        let path = dir.join(name.get_ref());
        let ok = if folder {
            path.is_dir()
        } else {
            path.is_file()
        };
        if ok {
            Ok(path)
        } else {
            let kind = if folder { "folder" } else { "file" };
            Err(self.error(
                name.span(),
                field,
                format!("no such {kind}: {}", path.display()),
            ))
        }
    }

    fn space(&self, raw: &RawSpace, field: &str) -> Result<Space, SkillError> {
        let shape_field = format!("{field}.shape");
        let mut shape = Vec::with_capacity(raw.shape.get_ref().len());
        for &d in raw.shape.get_ref() {
            if d < 1 {
                return Err(self.error(
                    raw.shape.span(),
                    &shape_field,
                    format!("dimension {d} must be at least 1"),
                ));
            }
            shape.push(d as usize);
        }
        if shape.is_empty() {
            return Err(self.error(raw.shape.span(), &shape_field, "shape is empty"));
        }
        let len: usize = shape.iter().product();
        let expand = |bound: &Spanned<RawBound>, name: &str| match bound.get_ref() {
            RawBound::All(v) => Ok(vec![*v; len]),
            RawBound::Each(values) if values.len() == len => Ok(values.clone()),
            RawBound::Each(values) => Err(self.error(
                bound.span(),
                &format!("{field}.{name}"),
                format!(
                    "{} values for shape {shape:?} ({len} elements); give {len} or one number",
                    values.len()
                ),
            )),
        };
        let low = expand(&raw.low, "low")?;
        let high = expand(&raw.high, "high")?;
        Space::new(shape.clone(), low, high).map_err(|message| {
            let (span, name) = if message.starts_with("high") {
                (raw.high.span(), "high")
            } else {
                (raw.low.span(), "low")
            };
            self.error(span, &format!("{field}.{name}"), message)
        })
    }

    fn tensor_name(&self, name: &str, span: Range<usize>, field: &str) -> Result<(), SkillError> {
        if name.trim().is_empty() {
            return Err(self.error(span, field, "tensor name is empty"));
        }
        Ok(())
    }
}

impl SkillManifest {
    /// Loads and validates the manifest of the bundle folder `dir` (its `skill.toml`).
    pub fn load(dir: &Path) -> Result<Self, SkillError> {
        Self::load_file(&dir.join(MANIFEST_FILE))
    }

    /// Loads and validates a manifest file; relative paths in it are resolved against its folder.
    pub fn load_file(file: &Path) -> Result<Self, SkillError> {
        let text = std::fs::read_to_string(file).map_err(|e| SkillError::io(file, &e))?;
        Self::parse(file, &text)
    }

    /// Validates manifest `text` as if read from `file`.
    pub fn parse(file: &Path, text: &str) -> Result<Self, SkillError> {
        let dir = file.parent().unwrap_or(Path::new(".")).to_path_buf();
        let raw: RawManifest =
            toml::from_str(text).map_err(|e| toml_parse_error(file, text, &e))?;
        let at = Locator { file, text };

        if *raw.format.get_ref() != BUNDLE_FORMAT {
            return Err(at.error(
                raw.format.span(),
                "format",
                format!(
                    "bundle format {} is not the supported {BUNDLE_FORMAT}",
                    raw.format.get_ref()
                ),
            ));
        }
        let name = raw.name.get_ref().trim().to_string();
        if name.is_empty() || name.contains(char::is_whitespace) {
            return Err(at.error(raw.name.span(), "name", "must be one non-empty PDDL name"));
        }
        let arguments = raw.arguments.get_ref().clone();
        if let Some(bad) = arguments
            .iter()
            .find(|a| !a.starts_with('?') || a.len() < 2)
        {
            return Err(at.error(
                raw.arguments.span(),
                "arguments",
                format!("`{bad}` is not a PDDL variable (`?name`)"),
            ));
        }

        let (operator, span, field) = match (&raw.operator, &raw.operator_file) {
            (Some(text), None) => (text.get_ref().clone(), text.span(), "operator"),
            (None, Some(path)) => {
                let path = at.existing(&dir, path, "operator_file", false)?;
                let body = std::fs::read_to_string(&path).map_err(|e| SkillError::io(&path, &e))?;
                let span = raw.operator_file.as_ref().map_or(0..0, Spanned::span);
                (body, span, "operator_file")
            }
            _ => {
                return Err(at.error(
                    0..0,
                    "operator",
                    "give exactly one of `operator` (PDDL text) and `operator_file`",
                ));
            }
        };
        check_operator(&operator, &name, &arguments).map_err(|m| at.error(span, field, m))?;

        let epsilon = *raw.epsilon.get_ref();
        if !(epsilon.is_finite() && epsilon > 0.0) {
            return Err(at.error(
                raw.epsilon.span(),
                "epsilon",
                format!("{epsilon} must be positive and finite"),
            ));
        }
        let k = *raw.k.get_ref();
        if k < 1 {
            return Err(at.error(raw.k.span(), "k", format!("{k} must be at least 1")));
        }

        let versions = &raw.versions;
        for (value, field) in [
            (&versions.orl, "versions.orl"),
            (&versions.ort, "versions.ort"),
        ] {
            if !is_version(value.get_ref()) {
                return Err(at.error(
                    value.span(),
                    field,
                    format!("`{}` is not a version like 1.32.0", value.get_ref()),
                ));
            }
        }
        let opset = *versions.opset.get_ref();
        if !(1..=u32::MAX as i64).contains(&opset) {
            return Err(at.error(
                versions.opset.span(),
                "versions.opset",
                format!("opset {opset} must be a positive integer"),
            ));
        }

        let spaces = Spaces {
            state: at.space(&raw.spaces.state, "spaces.state")?,
            goal: at.space(&raw.spaces.goal, "spaces.goal")?,
            observation: at.space(&raw.spaces.observation, "spaces.observation")?,
            action: at.space(&raw.spaces.action, "spaces.action")?,
        };
        let state = &raw.spaces.state;
        if spaces.state.shape().len() != 1 || spaces.state.len() > MAX_STATE_DIM {
            return Err(at.error(
                state.shape.span(),
                "spaces.state.shape",
                format!(
                    "the state is searched by a KD-tree: it must be a vector of 1 to \
                     {MAX_STATE_DIM} elements, not {:?}",
                    spaces.state.shape()
                ),
            ));
        }
        if !spaces.state.is_bounded() {
            return Err(at.error(
                state.low.span(),
                "spaces.state",
                "bounds must be finite: nearest neighbours are searched in bounds-normalised units",
            ));
        }
        if spaces.goal.shape().len() != 1 {
            return Err(at.error(
                raw.spaces.goal.shape.span(),
                "spaces.goal.shape",
                "a sub-goal is a vector",
            ));
        }
        let action = &raw.spaces.action;
        if spaces.action.shape().len() != 1 || !spaces.action.is_bounded() {
            return Err(at.error(
                action.shape.span(),
                "spaces.action",
                "an action is a vector with finite bounds",
            ));
        }

        let p = &raw.policy;
        let policy = PolicySpec {
            file: at.existing(&dir, &p.file, "policy.file", false)?,
            observation_input: p.observation_input.clone(),
            goal_input: p.goal_input.clone(),
            action_output: p.action_output.clone(),
            action_scaling: p.action_scaling,
        };
        let span = p.file.span();
        at.tensor_name(
            &policy.observation_input,
            span.clone(),
            "policy.observation_input",
        )?;
        at.tensor_name(&policy.action_output, span.clone(), "policy.action_output")?;
        if let Some(goal) = &policy.goal_input {
            at.tensor_name(goal, span, "policy.goal_input")?;
        }

        let d = &raw.discriminator;
        let threshold = *d.threshold.get_ref();
        if !(0.0..=1.0).contains(&threshold) {
            return Err(at.error(
                d.threshold.span(),
                "discriminator.threshold",
                format!("{threshold} is not a probability"),
            ));
        }
        let discriminator = DiscriminatorSpec {
            file: at.existing(&dir, &d.file, "discriminator.file", false)?,
            input: d.input.clone(),
            input_space: d.input_space,
            output: d.output.clone(),
            output_kind: d.output_kind,
            threshold,
        };
        at.tensor_name(&discriminator.input, d.file.span(), "discriminator.input")?;
        at.tensor_name(&discriminator.output, d.file.span(), "discriminator.output")?;

        for (model, field) in [
            (&policy.file, "policy.file"),
            (&discriminator.file, "discriminator.file"),
        ] {
            let bytes = std::fs::read(model).map_err(|e| SkillError::io(model, &e))?;
            let model_opset = crate::onnx_file::default_opset(&bytes)
                .map_err(|m| SkillError::model(model, format!("{field}: {m}")))?;
            if model_opset != opset {
                return Err(at.error(
                    versions.opset.span(),
                    "versions.opset",
                    format!(
                        "{opset}, but {} ({field}) imports opset {model_opset}",
                        model.display()
                    ),
                ));
            }
        }

        let dataset = at.existing(&dir, &raw.dataset.dir, "dataset.dir", true)?;
        let planning = match &raw.planning {
            Some(p) => Some(planning_spec(
                &at,
                p,
                &operator,
                &arguments,
                &spaces,
                discriminator.input_space,
            )?),
            None => None,
        };
        let motion = match &raw.motion {
            Some(m) => Some(motion_spec(&at, m, &spaces)?),
            None => None,
        };

        Ok(Self {
            file: file.to_path_buf(),
            dir,
            name,
            arguments,
            operator,
            epsilon,
            k: k as usize,
            versions: Versions {
                orl: versions.orl.get_ref().clone(),
                opset: opset as u32,
                ort: versions.ort.get_ref().clone(),
            },
            spaces,
            policy,
            discriminator,
            dataset,
            planning,
            motion,
        })
    }
}

/// Checks `[motion]`: lengths positive and finite, an action of three elements in [0, 1].
fn motion_spec(
    at: &Locator,
    raw: &Spanned<RawMotion>,
    spaces: &Spaces,
) -> Result<MotionSpec, SkillError> {
    let m = match raw.get_ref() {
        RawMotion::EdgePush(m) => m,
        RawMotion::Sweep(m) => return sweep_motion(at, raw, m, spaces),
    };
    let lengths = [
        ("motion.push_radius", m.push_radius),
        ("motion.max_push", m.max_push),
        ("motion.speed", m.speed),
        ("motion.ramp", m.ramp),
        ("motion.pusher_half_extents", m.pusher_half_extents[0]),
        ("motion.pusher_half_extents", m.pusher_half_extents[1]),
        ("motion.pusher_half_extents", m.pusher_half_extents[2]),
    ];
    for (field, v) in lengths {
        if !(v.is_finite() && v > 0.0) {
            return Err(at.error(
                raw.span(),
                field,
                format!("{v} must be positive and finite"),
            ));
        }
    }
    for (field, v) in [
        ("motion.start_clearance", m.start_clearance),
        ("motion.push_gap", m.push_gap),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(at.error(raw.span(), field, format!("{v} must be finite and >= 0")));
        }
    }
    if m.max_steps == 0 {
        return Err(at.error(raw.span(), "motion.max_steps", "must be at least 1"));
    }
    let action = &spaces.action;
    let unit = action.low().iter().all(|&l| l == 0.0) && action.high().iter().all(|&h| h == 1.0);
    if action.low().len() != 3 || !unit {
        return Err(at.error(
            raw.span(),
            "motion.kind",
            "edge_push reads an action of three elements in [0, 1] (spaces.action)",
        ));
    }
    Ok(MotionSpec::EdgePush(*m))
}

/// Checks a sweep's `[motion]`: ranges finite and ordered, speeds positive, an action of three
/// elements in [-1, 1].
fn sweep_motion(
    at: &Locator,
    raw: &Spanned<RawMotion>,
    m: &SweepMotion,
    spaces: &Spaces,
) -> Result<MotionSpec, SkillError> {
    if !m.grip.is_finite() {
        return Err(at.error(
            raw.span(),
            "motion.grip",
            format!("{} must be finite", m.grip),
        ));
    }
    for (field, [lo, hi]) in [
        ("motion.short", m.short),
        ("motion.gap", m.gap),
        ("motion.turn", m.turn),
    ] {
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(at.error(
                raw.span(),
                field,
                format!("[{lo}, {hi}] must be finite with low <= high"),
            ));
        }
    }
    if m.gap[0] < 0.0 {
        return Err(at.error(raw.span(), "motion.gap", "a gap below 0 overlaps the cup"));
    }
    for (field, v) in [
        ("motion.speed", m.speed),
        ("motion.yaw_rate", m.yaw_rate),
        ("motion.ramp", m.ramp),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(at.error(
                raw.span(),
                field,
                format!("{v} must be positive and finite"),
            ));
        }
    }
    if m.max_steps == 0 {
        return Err(at.error(raw.span(), "motion.max_steps", "must be at least 1"));
    }
    let action = &spaces.action;
    let unit = action.low().iter().all(|&l| l == -1.0) && action.high().iter().all(|&h| h == 1.0);
    if action.low().len() != 3 || !unit {
        return Err(at.error(
            raw.span(),
            "motion.kind",
            "sweep reads an action of three elements in [-1, 1] (spaces.action)",
        ));
    }
    Ok(MotionSpec::Sweep(*m))
}

/// Checks `[planning]` against the operator and the state space.
fn planning_spec(
    at: &Locator,
    raw: &RawPlanning,
    operator: &str,
    arguments: &[String],
    spaces: &Spaces,
    theta_reads: DiscriminatorInput,
) -> Result<PlanningSpec, SkillError> {
    let atoms = operator_atoms(operator);
    let arity = |name: &str| {
        atoms
            .iter()
            .find(|a| a[0].eq_ignore_ascii_case(name))
            .map(|a| a.len() - 1)
    };
    let mut names = Vec::new();
    for (value, field) in [
        (&raw.state, "planning.state"),
        (&raw.from, "planning.from"),
        (&raw.to, "planning.to"),
    ] {
        let name = value.get_ref().trim();
        if arity(name).is_none() {
            return Err(at.error(
                value.span(),
                field,
                format!("`{name}` occurs in no atom of the operator"),
            ));
        }
        names.push(name.to_string());
    }
    let object_state = *raw.object_state.get_ref();
    let state_arity = arity(&names[0]).unwrap_or(0);
    if state_arity < 3 || state_arity % 2 == 0 {
        return Err(at.error(
            raw.state.span(),
            "planning.state",
            format!(
                "`{}` takes {state_arity} arguments; a state predicate takes an object and its pose per object, then the state (2n + 1)",
                names[0]
            ),
        ));
    }
    let objects = (state_arity - 1) / 2;
    if objects * object_state.features() != spaces.state.len() {
        return Err(at.error(
            raw.object_state.span(),
            "planning.object_state",
            format!(
                "{objects} object(s) of {} features make {} state elements, spaces.state has {}",
                object_state.features(),
                objects * object_state.features(),
                spaces.state.len()
            ),
        ));
    }
    for (name, want) in [(&names[1], 1), (&names[2], 2)] {
        let got = arity(name).unwrap_or(0);
        if got != want {
            let field = if want == 1 {
                "planning.from"
            } else {
                "planning.to"
            };
            return Err(at.error(
                if want == 1 {
                    raw.from.span()
                } else {
                    raw.to.span()
                },
                field,
                format!("`{name}` takes {got} arguments in the operator, expected {want}"),
            ));
        }
    }
    let target = raw.target.get_ref().trim().to_string();
    if !arguments.iter().any(|a| a.eq_ignore_ascii_case(&target)) {
        return Err(at.error(
            raw.target.span(),
            "planning.target",
            format!("`{target}` is not one of the arguments {arguments:?}"),
        ));
    }
    let state_atom = atoms
        .iter()
        .find(|a| a[0].eq_ignore_ascii_case(&names[0]))
        .expect("found above");
    let Some(target_index) = state_atom[1..]
        .iter()
        .step_by(2)
        .position(|v| v.eq_ignore_ascii_case(&target))
    else {
        return Err(at.error(
            raw.target.span(),
            "planning.target",
            format!(
                "`{target}` is not one of the objects of `{}` ({})",
                names[0],
                state_atom[1..].join(" ")
            ),
        ));
    };
    let observation = raw.observation.as_ref().map(|o| (*o.get_ref(), o.span()));
    match (theta_reads, observation.clone()) {
        (DiscriminatorInput::Observation, None) => {
            return Err(at.error(
                raw.state.span(),
                "planning.observation",
                "discriminator.input_space is \"observation\": say which view the planner renders for Θ (\"top_down_depth\")",
            ));
        }
        (DiscriminatorInput::Observation, Some((kind, span)))
            if kind.elements() != spaces.observation.len() =>
        {
            return Err(at.error(
                span,
                "planning.observation",
                format!(
                    "{kind:?} has {} elements, spaces.observation {}",
                    kind.elements(),
                    spaces.observation.len()
                ),
            ));
        }
        (DiscriminatorInput::State, Some((_, span))) => {
            return Err(at.error(
                span,
                "planning.observation",
                "Θ reads the state (discriminator.input_space), so the planner renders nothing",
            ));
        }
        _ => {}
    }
    let policy_observation = match &raw.policy_observation {
        Some(o) if o.get_ref().elements() != spaces.observation.len() => {
            return Err(at.error(
                o.span(),
                "planning.policy_observation",
                format!(
                    "{:?} has {} elements, spaces.observation {}",
                    o.get_ref(),
                    o.get_ref().elements(),
                    spaces.observation.len()
                ),
            ));
        }
        Some(o) if *o.get_ref() == ObservationKind::PullFrame && objects != 2 => {
            return Err(at.error(
                o.span(),
                "planning.policy_observation",
                "pull_frame reads two objects' poses (the bar's, then the cup's)",
            ));
        }
        Some(o) => Some(*o.get_ref()),
        None => observation.as_ref().map(|o| o.0),
    };
    let target_size = match &raw.target_size {
        Some(size) => {
            let [lo, hi] = *size.get_ref();
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(at.error(
                    size.span(),
                    "planning.target_size",
                    format!("[{lo}, {hi}] must be sizes in m, 0 < smallest <= largest"),
                ));
            }
            Some([lo, hi])
        }
        None => None,
    };
    Ok(PlanningSpec {
        state: names[0].clone(),
        objects,
        from: names[1].clone(),
        to: names[2].clone(),
        target,
        target_index,
        object_state,
        steered: raw.steered,
        observation: observation.map(|o| o.0),
        policy_observation,
        target_size,
    })
}

/// The atoms `(name arg..)` of a PDDL text whose arguments are all symbols: enough to find a
/// predicate's arity without the planner's parser.
fn operator_atoms(text: &str) -> Vec<Vec<String>> {
    let mut atoms = Vec::new();
    let mut open: Vec<Vec<String>> = Vec::new();
    let mut word = String::new();
    let flush = |word: &mut String, open: &mut Vec<Vec<String>>| {
        if !word.is_empty() {
            if let Some(top) = open.last_mut() {
                top.push(std::mem::take(word));
            }
            word.clear();
        }
    };
    let mut nested = Vec::new();
    for c in text.chars() {
        match c {
            '(' => {
                flush(&mut word, &mut open);
                if let Some(n) = nested.last_mut() {
                    *n = true;
                }
                open.push(Vec::new());
                nested.push(false);
            }
            ')' => {
                flush(&mut word, &mut open);
                let had_list = nested.pop().unwrap_or(true);
                if let Some(list) = open.pop()
                    && !had_list
                    && !list.is_empty()
                    && !list[0].starts_with([':', '?'])
                {
                    atoms.push(list);
                }
            }
            c if c.is_whitespace() => flush(&mut word, &mut open),
            c => word.push(c),
        }
    }
    atoms
}

fn is_version(s: &str) -> bool {
    let parts: Vec<&str> = s.split('.').collect();
    (2..=3).contains(&parts.len())
        && parts
            .iter()
            .all(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
}

/// A light check of the operator text; the planner's PDDL parser does the full one.
fn check_operator(text: &str, name: &str, arguments: &[String]) -> Result<(), String> {
    let lower = text.to_ascii_lowercase();
    let header = format!("(:action {}", name.to_ascii_lowercase());
    if !lower
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .contains(&header)
    {
        return Err(format!("the PDDL text holds no `(:action {name}`"));
    }
    let mut depth = 0i64;
    for c in text.chars() {
        depth += match c {
            '(' => 1,
            ')' => -1,
            _ => 0,
        };
        if depth < 0 {
            return Err("unbalanced parentheses: a `)` closes nothing".into());
        }
    }
    if depth != 0 {
        return Err(format!("unbalanced parentheses: {depth} left open"));
    }
    if let Some(missing) = arguments
        .iter()
        .find(|a| !lower.contains(&a.to_ascii_lowercase()))
    {
        return Err(format!(
            "argument `{missing}` does not occur in the operator"
        ));
    }
    Ok(())
}
