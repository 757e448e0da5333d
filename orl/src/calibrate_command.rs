//! `orl calibrate`: calibrations that need nothing but the arm and its depth camera, run
//! through the stack's own processes (processes/calibrate-<backend>.toml: the executive and
//! orl-camera, and orl-sim on the simulation backend).
//!
//! - `orl calibrate hand-eye`: the camera's mount on the hand, from a sphere on the table
//!   seen from viewpoints chosen for spread; writes the hand-eye file orl-camera reads.
//! - `orl calibrate table`: the table tops and their edges, from views along each side;
//!   writes a scenario overlay the planner and perception read (`--overlay`).
//!
//! Every viewpoint and every motion is planned before the arm moves; after any error
//! nothing more is sent to the executive, and the graph is stopped.

mod hand_eye;
mod stack;
mod table;
mod viewpoint;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use orl_launcher::Graph;
use orl_robot_model::Panda;
use orl_scenario::Scenario;

use crate::run_command::Backend;

#[derive(clap::Subcommand)]
pub enum CalibrateCommand {
    /// Hand-eye calibration from a sphere target (the scenario's `[[targets]]`): the arm
    /// takes the camera through viewpoints around it, the sphere's centre is fitted in each
    /// depth frame, and hand_T_camera is solved with its residuals; writes the hand-eye
    /// file (`--out`) that `orl-camera --hand-eye` reads.
    HandEye(hand_eye::HandEyeArgs),
    /// Table calibration: the tops and edges of the scenario's tables measured from views
    /// along their sides; writes a scenario overlay (`--out`) for `--overlay`.
    Table(table::TableArgs),
}

pub fn run(command: CalibrateCommand) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the SIGINT/SIGTERM handler")?;
    }
    match command {
        CalibrateCommand::HandEye(args) => hand_eye::run(&args, stop),
        CalibrateCommand::Table(args) => table::run(&args, stop),
    }
}

/// What both calibrations start the stack with.
#[derive(clap::Args, Debug, Clone)]
pub struct StackArgs {
    /// The cell's devices.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// Process graph; default: processes/calibrate-<backend>.toml of the working directory if
    /// there is one, else the copy built into this binary.
    #[arg(long)]
    graph: Option<PathBuf>,
    /// iceoryx2 service prefix; default: orl-calibrate-<pid>.
    #[arg(long)]
    namespace: Option<String>,
    /// Seed of the simulated scene (orl-sim draws the scenario's randomisation from it: a
    /// table turned by an angle the nominal file does not say).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Longest whole calibration (start-up, planning, motions), s.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
}

const SIM_GRAPH: &str = include_str!("../../processes/calibrate-sim.toml");
const HARDWARE_GRAPH: &str = include_str!("../../processes/calibrate-hardware.toml");

fn load_graph(args: &StackArgs) -> anyhow::Result<Graph> {
    if let Some(path) = &args.graph {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read the process graph", path.display()))?;
        return Ok(Graph::parse(&text, path)?);
    }
    let name = format!("calibrate-{}.toml", args.backend.name());
    let local = Path::new("processes").join(&name);
    if local.is_file() {
        let text = std::fs::read_to_string(&local)
            .with_context(|| format!("{}: cannot read the process graph", local.display()))?;
        return Ok(Graph::parse(&text, &local)?);
    }
    let text = match args.backend {
        Backend::Sim => SIM_GRAPH,
        Backend::Hardware => HARDWARE_GRAPH,
        Backend::FrankaSim => anyhow::bail!(
            "--backend franka-sim: orl calibrate has graphs for sim and hardware only \
             (processes/calibrate-sim.toml, calibrate-hardware.toml)"
        ),
    };
    Ok(Graph::parse(text, format!("<built-in processes/{name}>"))?)
}

/// The scenario, its nominal scene, the robot model, the graph and its placeholder values.
struct Setup {
    scene: orl_scenario::SceneInstance,
    panda: Panda,
    graph: Graph,
    values: BTreeMap<String, String>,
    namespace: String,
}

fn setup(scenario: &Path, args: &StackArgs) -> anyhow::Result<Setup> {
    anyhow::ensure!(
        args.timeout.is_finite() && args.timeout > 0.0,
        "--timeout {} must be a positive number of seconds",
        args.timeout
    );
    // What the stack believes: the file as written (the simulator draws its truth itself).
    let loaded = Scenario::load(scenario)?;
    let scene = loaded.nominal();
    let panda = match &scene.robot.urdf {
        Some(path) => Panda::from_urdf_file(path)
            .with_context(|| format!("robot description {}", path.display()))?,
        None => Panda::new(),
    };
    let scenario_path = std::fs::canonicalize(scenario)
        .with_context(|| format!("{}: cannot resolve the path", scenario.display()))?;
    let graph = load_graph(args)?;
    let namespace = args
        .namespace
        .clone()
        .unwrap_or_else(|| format!("orl-calibrate-{}", std::process::id()));
    let values: BTreeMap<String, String> = [
        ("scenario", scenario_path.display().to_string()),
        ("seed", args.seed.to_string()),
        ("namespace", namespace.clone()),
        ("backend", args.backend.name().to_owned()),
        ("skills", String::new()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    Ok(Setup {
        scene,
        panda,
        graph,
        values,
        namespace,
    })
}

/// Appends `args` to the arguments of the graph's orl-sim (the simulator's truth).
fn append_sim_args(graph: &mut Graph, backend: Backend, args: &[String]) -> anyhow::Result<()> {
    anyhow::ensure!(
        backend == Backend::Sim,
        "{} is a simulation setting: the hardware backend has no simulator",
        args.first().map_or("", String::as_str)
    );
    append_args(graph, "orl-sim", args)
}

/// Appends `args` to the arguments of the graph's process running `binary`.
fn append_args(graph: &mut Graph, binary: &str, args: &[String]) -> anyhow::Result<()> {
    let path = graph.path.display().to_string();
    let process = graph
        .process_of_binary_mut(binary)
        .with_context(|| format!("{path}: the graph starts no {binary} to take {args:?}"))?;
    process.args.extend(args.iter().cloned());
    Ok(())
}

/// orl-camera poses frames with this hand-eye file instead of the scenario's mount.
fn camera_hand_eye(graph: &mut Graph, hand_eye: Option<&Path>) -> anyhow::Result<()> {
    let Some(path) = hand_eye else {
        return Ok(());
    };
    let path = std::fs::canonicalize(path)
        .with_context(|| format!("--hand-eye {}: cannot resolve the path", path.display()))?;
    orl_capture::load_hand_eye(&path)?;
    append_args(
        graph,
        "orl-camera",
        &["--hand-eye".into(), path.display().to_string()],
    )
}

/// The text of a float array for TOML, with enough digits for a tenth of a micrometre.
fn toml_array(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|v| format!("{v:.9}")).collect();
    format!("[{}]", items.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_calibration_graphs_parse_and_only_the_sim_one_takes_a_mount_offset() {
        for (text, name) in [
            (SIM_GRAPH, "calibrate-sim.toml"),
            (HARDWARE_GRAPH, "calibrate-hardware.toml"),
        ] {
            let graph = Graph::parse(text, name).unwrap_or_else(|e| panic!("{name}: {e}"));
            // No planner and no perception: orl calibrate is the only publisher of orl/plan.
            let binaries: Vec<&str> = graph.processes.iter().map(|p| p.binary.as_str()).collect();
            assert!(binaries.contains(&"orl-executive") && binaries.contains(&"orl-camera"));
            assert!(!binaries.contains(&"orl-planner") && !binaries.contains(&"orl-perception"));
        }
        let offset = ["--camera-mount-offset".to_owned(), "0,0,0,0,0,0".to_owned()];
        let mut sim = Graph::parse(SIM_GRAPH, "calibrate-sim.toml").unwrap();
        append_sim_args(&mut sim, Backend::Sim, &offset).unwrap();
        assert!(sim.processes[0].args.ends_with(&offset));
        let mut hardware = Graph::parse(HARDWARE_GRAPH, "calibrate-hardware.toml").unwrap();
        let e = append_sim_args(&mut hardware, Backend::Hardware, &offset).unwrap_err();
        assert!(e.to_string().contains("simulation setting"), "{e}");
        let e = append_args(&mut hardware, "orl-sim", &offset).unwrap_err();
        assert!(e.to_string().contains("starts no orl-sim"), "{e}");
        // The sim graph's camera poses frames from the joints, never from the simulator.
        let camera = sim
            .processes
            .iter()
            .find(|p| p.binary == "orl-camera")
            .unwrap();
        assert!(
            camera
                .args
                .windows(2)
                .any(|w| w == ["--pose-source", "measured"])
        );
    }
}
