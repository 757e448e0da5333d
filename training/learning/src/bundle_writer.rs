//! Writes a skill bundle's `skill.toml` (docs/skills.md) around the exported models and the
//! dataset, and proves it by opening the folder with `orl_skills::SkillBundle::open`.

use std::fmt::Write as _;
use std::path::Path;

use onnx_ir::{Message, ModelProto};
use orl_skill_envs::BoxSpace;

use crate::TrainError;
use crate::evaluate::skill_error;

/// Retrieve's PDDL parameters: the object, its pose, the bar, its pose, x_0 and x_g.
pub const RETRIEVE_ARGUMENTS: [&str; 6] = ["?o", "?p", "?b", "?pb", "?x_0", "?x_g"];

/// Retrieve's PDDL operator (paper, Listing 1) in the vocabulary of the Panda cell's domain
/// (`planner/domain/pddl/domain.pddl`): x_0 is bound to the poses of bar and object by
/// `RetrieveState`, the bar moves with the object (both end `Around` the sub-goal, for an
/// Observe to settle), and nothing starts while a pose is uncertain.
pub const RETRIEVE_OPERATOR: &str = "(:action Retrieve
  :parameters (?o ?p ?b ?pb ?x_0 ?x_g)
  :precondition (and (Tool ?b) (Graspable ?o) (AtPose ?o ?p) (AtPose ?b ?pb) (HandEmpty)
                     (not (Uncertain))
                     (RetrieveState ?b ?pb ?o ?p ?x_0)
                     (CanRetrieveFrom ?x_0) (CanRetrieveTo ?x_0 ?x_g))
  :effect (and (not (AtPose ?o ?p)) (not (AtPose ?b ?pb)) (Around ?o ?x_g) (Around ?b ?x_g)
               (CanMove) (increase (total-cost) 1)))";

/// Retrieve's `[planning]` table: x_0 = [bar x, y, yaw, object x, y, yaw] (docs/skills.md).
pub const RETRIEVE_PLANNING: &str = "state = \"RetrieveState\"
from = \"CanRetrieveFrom\"
to = \"CanRetrieveTo\"
target = \"?o\"
object_state = \"xy_yaw_half_turn\"
steered = true
policy_observation = \"pull_frame\"";

/// EdgePush's PDDL parameters: the object, its pose, x_0 and x_g.
pub const EDGE_PUSH_ARGUMENTS: [&str; 4] = ["?o", "?p", "?x_0", "?x_g"];

/// EdgePush's PDDL operator: its sub-goal `?x_g` is where the push leaves the object (the
/// nearest edge that frees a grasp; implicit in the policy, which takes no goal).
pub const EDGE_PUSH_OPERATOR: &str = "(:action EdgePush
  :parameters (?o ?p ?x_0 ?x_g)
  :precondition (and (Graspable ?o) (AtPose ?o ?p) (HandEmpty) (not (Uncertain))
                     (EdgePushState ?o ?p ?x_0)
                     (CanEdgePushFrom ?x_0) (CanEdgePushTo ?x_0 ?x_g))
  :effect (and (not (AtPose ?o ?p)) (Around ?o ?x_g) (CanMove) (increase (total-cost) 1)))";

/// EdgePush's `[planning]` table: x_0 = [object x, y, yaw].
pub const EDGE_PUSH_PLANNING: &str = "state = \"EdgePushState\"
from = \"CanEdgePushFrom\"
to = \"CanEdgePushTo\"
target = \"?o\"
object_state = \"xy_yaw\"
steered = false
observation = \"top_down_depth\"";

/// What the manifest says about one skill.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleSpec {
    /// The PDDL action's name (lower case), e.g. `retrieve`.
    pub name: String,
    /// PDDL parameters.
    pub arguments: Vec<String>,
    /// PDDL operator text.
    pub operator: String,
    /// Success tolerance, m.
    pub epsilon: f64,
    /// σ's neighbours.
    pub k: usize,
    /// State space (x0, x̂_g).
    pub state: BoxSpace,
    /// Goal space (x_g).
    pub goal: BoxSpace,
    /// Policy observation.
    pub observation: BoxSpace,
    /// Policy action (normalized outputs are mapped onto it).
    pub action: BoxSpace,
    /// Θ's decision threshold.
    pub threshold: f64,
    /// What Θ reads: x0 (`State`), or the policy's observation (`Observation`, image skills).
    pub discriminator_input: orl_skills::DiscriminatorInput,
    /// The `[planning]` table's body, if the planner may use the skill.
    pub planning: Option<String>,
    /// The `[motion]` table's body, if the stack can carry the skill out on the arm.
    pub motion: Option<String>,
}

/// EdgePush's `[motion]` table for the pusher the environment trained with.
pub fn edge_push_motion_table(m: &orl_skills::EdgePushMotion) -> String {
    let [hx, hy, hz] = m.pusher_half_extents;
    format!(
        "kind = \"edge_push\"\npush_radius = {}\nmax_push = {}\nstart_clearance = {}\n\
         pusher_half_extents = [{hx}, {hy}, {hz}]\npush_gap = {}\nspeed = {}\nramp = {}\n\
         max_steps = {}",
        m.push_radius, m.max_push, m.start_clearance, m.push_gap, m.speed, m.ramp, m.max_steps
    )
}

/// Scenes of the training scenario a skill's target size is read from.
const SIZE_DRAWS: u64 = 200;

/// The `[planning]` table's `target_size` line: the sizes (half the footprint's larger
/// extent, a radius) of `object` as `scenario`, the one the skill is trained on, draws it:
/// the randomisation's `half_extent_xy` range where it sets one, else the sizes of
/// [`SIZE_DRAWS`] drawn scenes. The planner offers the skill no other object.
pub fn target_size_line(
    scenario: &orl_scenario::Scenario,
    object: &str,
) -> Result<String, TrainError> {
    let size = |shape: &orl_scenario::Shape| match *shape {
        orl_scenario::Shape::Cuboid { half_extents } => half_extents.x.max(half_extents.y),
        orl_scenario::Shape::Cylinder { radius, .. } => radius,
    };
    let mut range = [f64::INFINITY, f64::NEG_INFINITY];
    for seed in 0..SIZE_DRAWS {
        let scene = scenario
            .instantiate(seed)
            .map_err(orl_skill_envs::EnvError::from)?;
        let o = scene.object(object).ok_or_else(|| {
            TrainError::Data(format!(
                "{}: no object `{object}` to take the skill's target size from",
                scenario.path.display()
            ))
        })?;
        range = [range[0].min(size(&o.shape)), range[1].max(size(&o.shape))];
    }
    for r in &scenario.randomize {
        if r.object.as_deref() == Some(object)
            && let Some([lo, hi]) = r.half_extent_xy
        {
            range = [range[0].min(lo), range[1].max(hi)];
        }
    }
    Ok(format!("target_size = [{}, {}]", range[0], range[1]))
}

/// Retrieve's `[motion]` table for a sweep the environment trained with (`space`, the hand's
/// `speed`, and `max_steps` sweeps a call).
pub fn sweep_motion_table(
    space: &orl_skills::retrieve::SweepSpace,
    speed: &orl_skill_envs::EffectorSpeed,
    max_steps: u32,
) -> String {
    let range = |[lo, hi]: [f64; 2]| format!("[{lo}, {hi}]");
    format!(
        "kind = \"sweep\"\ngrip = {}\nshort = {}\ngap = {}\nturn = {}\nspeed = {}\n\
         yaw_rate = {}\nramp = {}\nmax_steps = {max_steps}",
        space.grip,
        range(space.short),
        range(space.gap),
        range(space.turn),
        speed.linear,
        speed.yaw,
        speed.ramp,
    )
}

/// The default-domain opset an .onnx file imports.
pub fn onnx_opset(file: &Path) -> Result<i64, TrainError> {
    let bytes = std::fs::read(file).map_err(|e| TrainError::io(file, e))?;
    let model = ModelProto::parse_from_bytes(&bytes)
        .map_err(|e| TrainError::format(file, format!("not an ONNX model: {e}")))?;
    model
        .opset_import
        .iter()
        .find(|o| o.domain.is_empty() || o.domain == "ai.onnx")
        .map(|o| o.version)
        .ok_or_else(|| TrainError::format(file, "no opset import for the default ONNX domain"))
}

/// The version of the ONNX Runtime this process loaded, from its library's file name
/// (`libonnxruntime.so.1.32.0`).
pub fn onnx_runtime_version() -> Result<String, TrainError> {
    let runtime = orl_skills::OnnxRuntime::get().map_err(skill_error)?;
    let name = runtime
        .library()
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    name.split_once(".so.")
        .map(|(_, v)| v.to_string())
        .filter(|v| v.split('.').all(|p| p.parse::<u32>().is_ok()) && v.split('.').count() == 3)
        .ok_or_else(|| {
            TrainError::Data(format!(
                "cannot read the ONNX Runtime version from {}",
                runtime.library().display()
            ))
        })
}

fn toml_list(v: &[f32]) -> String {
    // f32's shortest round-trip form: 1.2, not 1.2000000476837158.
    let items: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", items.join(", "))
}

fn space_table(out: &mut String, name: &str, s: &BoxSpace) {
    let shape: Vec<String> = s.shape.iter().map(usize::to_string).collect();
    let _ = writeln!(out, "\n[spaces.{name}]");
    let _ = writeln!(out, "shape = [{}]", shape.join(", "));
    let _ = writeln!(out, "low = {}", toml_list(&s.low));
    let _ = writeln!(out, "high = {}", toml_list(&s.high));
}

/// The manifest text of `spec` with files `policy.onnx`, `discriminator.onnx` and `dataset/`.
pub fn manifest_text(spec: &BundleSpec, opset: i64, ort: &str) -> String {
    let mut out = String::new();
    let args: Vec<String> = spec.arguments.iter().map(|a| format!("{a:?}")).collect();
    let _ = writeln!(
        out,
        "# Written by skill_training's recipe; see docs/skills.md."
    );
    let _ = writeln!(out, "format = 1");
    let _ = writeln!(out, "name = {:?}", spec.name);
    let _ = writeln!(out, "arguments = [{}]", args.join(", "));
    let _ = writeln!(out, "operator = \"\"\"\n{}\n\"\"\"", spec.operator);
    let _ = writeln!(out, "epsilon = {}", spec.epsilon);
    let _ = writeln!(out, "k = {}", spec.k);
    let _ = writeln!(out, "\n[versions]");
    let _ = writeln!(out, "orl = {:?}", env!("CARGO_PKG_VERSION"));
    let _ = writeln!(out, "opset = {opset}");
    let _ = writeln!(out, "ort = {ort:?}");
    space_table(&mut out, "state", &spec.state);
    space_table(&mut out, "goal", &spec.goal);
    space_table(&mut out, "observation", &spec.observation);
    space_table(&mut out, "action", &spec.action);
    let _ = writeln!(out, "\n[policy]");
    let _ = writeln!(out, "file = \"policy.onnx\"");
    let _ = writeln!(out, "observation_input = \"observation\"");
    let _ = writeln!(out, "action_output = \"action\"");
    let _ = writeln!(out, "action_scaling = \"normalized\"");
    let _ = writeln!(out, "\n[discriminator]");
    let _ = writeln!(out, "file = \"discriminator.onnx\"");
    let _ = writeln!(out, "input = \"state\"");
    let input_space = match spec.discriminator_input {
        orl_skills::DiscriminatorInput::State => "state",
        orl_skills::DiscriminatorInput::Observation => "observation",
    };
    let _ = writeln!(out, "input_space = {input_space:?}");
    let _ = writeln!(out, "output = \"success_probability\"");
    let _ = writeln!(out, "output_kind = \"probability\"");
    let _ = writeln!(out, "threshold = {}", spec.threshold);
    let _ = writeln!(out, "\n[dataset]");
    let _ = writeln!(out, "dir = \"dataset\"");
    if let Some(planning) = &spec.planning {
        let _ = writeln!(out, "\n[planning]\n{planning}");
    }
    if let Some(motion) = &spec.motion {
        let _ = writeln!(out, "\n[motion]\n{motion}");
    }
    out
}

/// Writes `dir/skill.toml` for the models and dataset already in `dir` (the opset read from
/// the models, the ONNX Runtime version from the loaded library) and opens the bundle.
pub fn write_bundle(dir: &Path, spec: &BundleSpec) -> Result<orl_skills::SkillBundle, TrainError> {
    let policy = dir.join("policy.onnx");
    let discriminator = dir.join("discriminator.onnx");
    let opset = onnx_opset(&policy)?;
    let other = onnx_opset(&discriminator)?;
    if other != opset {
        return Err(TrainError::format(
            &discriminator,
            format!("imports opset {other}, policy.onnx imports {opset}"),
        ));
    }
    let text = manifest_text(spec, opset, &onnx_runtime_version()?);
    let file = dir.join("skill.toml");
    std::fs::write(&file, text).map_err(|e| TrainError::io(&file, e))?;
    orl_skills::SkillBundle::open(dir).map_err(skill_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(name: &str) -> orl_scenario::Scenario {
        let path = format!("{}/../../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        orl_scenario::Scenario::load(path).unwrap()
    }

    #[test]
    fn a_skills_target_size_is_the_range_its_training_scenario_draws() {
        // Retrieve's cups: half_extent_xy in [0.02, 0.035]; EdgePush's plates in [0.06, 0.10].
        assert_eq!(
            target_size_line(&scenario("retrieve"), "cup").unwrap(),
            "target_size = [0.02, 0.035]"
        );
        assert_eq!(
            target_size_line(&scenario("edge-push"), "plate").unwrap(),
            "target_size = [0.06, 0.1]"
        );
        // A size the file does not draw is the one it has.
        assert_eq!(
            target_size_line(&scenario("pick-place"), "cup").unwrap(),
            "target_size = [0.02, 0.02]"
        );
        let e = target_size_line(&scenario("pick-place"), "plate").unwrap_err();
        assert!(e.to_string().contains("`plate`"), "{e}");
    }
}
