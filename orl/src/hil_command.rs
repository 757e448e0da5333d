//! `orl hil SUITE.toml`: hardware-in-the-loop regression. A suite lists cases (a scenario,
//! its seeds, the skills and method, the faults to inject) and what each run must show (goal
//! met or the failure expected, planning and execution time bounds, tracking error and
//! joint-speed bounds, no reflex). Every run is an `orl run` of its own, on the backend asked
//! for; the verdicts, a Markdown table and plots of tracking error and timing go to the
//! output folder, and the exit code says whether anything regressed.

mod report;
mod suite;

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context;

use crate::run_command::outcome::RunReport;
use crate::run_command::{self, Backend, fault};
pub use suite::{Case, Suite};

#[derive(clap::Args)]
pub struct HilArgs {
    /// Suite file (hil/smoke.toml, hil/full.toml).
    suite: PathBuf,
    /// Where the runs happen: hardware needs --robot-ip and --confirm-robot-moves.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// Folder of the reports, logs, report.md and plots; default out/hil/<suite name>.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Hardware: the robot's FCI address (the graph's own address is never assumed).
    #[arg(long)]
    robot_ip: Option<String>,
    /// Hardware: the person at the robot confirms that it will move, the workspace is clear
    /// and the external enabling device is in hand.
    #[arg(long)]
    confirm_robot_moves: bool,
    /// Hardware: the executive's speed scale (a share of each joint's limits).
    #[arg(long, default_value_t = 0.25)]
    speed_scale: f64,
    /// iceoryx2 service prefix of the runs (each run adds its own suffix); default
    /// orl-hil-<pid>.
    #[arg(long)]
    namespace: Option<String>,
}

/// Exit codes: 0 every run as expected, 1 a regression (or the suite was interrupted),
/// 2 bad input (nothing started).
pub fn run(args: HilArgs) -> ExitCode {
    let stop = Arc::new(AtomicBool::new(false));
    {
        // Ctrl-C reaches the running `orl run` too (same process group), which stops its graph
        // in order; the suite then stops before the next run.
        let stop = Arc::clone(&stop);
        if let Err(e) = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed)) {
            eprintln!("error: installing the SIGINT/SIGTERM handler: {e}");
            return ExitCode::FAILURE;
        }
    }
    let prepared = match prepare(&args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e:#}");
            return ExitCode::from(2);
        }
    };
    match execute(&args, &prepared, &stop) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The suite, checked, and what its runs need; nothing has started.
struct Prepared {
    suite: Suite,
    dir: PathBuf,
    /// The hardware graph with the robot's address and speed scale, when on hardware.
    graph: Option<PathBuf>,
    /// franka-sim, installed, when on that backend (each run starts its own server).
    franka_sim: Option<orl_franka_sim::Installed>,
}

fn prepare(args: &HilArgs) -> anyhow::Result<Prepared> {
    let suite = Suite::load(&args.suite)?;
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/hil").join(&suite.name));
    let graph = match args.backend {
        Backend::Sim | Backend::FrankaSim => {
            anyhow::ensure!(
                args.robot_ip.is_none() && !args.confirm_robot_moves,
                "--robot-ip and --confirm-robot-moves are for --backend hardware"
            );
            None
        }
        Backend::Hardware => {
            let Some(ip) = &args.robot_ip else {
                anyhow::bail!(
                    "--backend hardware needs --robot-ip: the suite never assumes which robot \
                     it moves"
                );
            };
            anyhow::ensure!(
                ip.parse::<std::net::IpAddr>().is_ok(),
                "--robot-ip {ip:?} is not an IP address"
            );
            anyhow::ensure!(
                args.confirm_robot_moves,
                "--backend hardware moves the robot at {ip}: give --confirm-robot-moves once \
                 the workspace is clear and the enabling device is in hand"
            );
            anyhow::ensure!(
                args.speed_scale > 0.0 && args.speed_scale <= 1.0,
                "--speed-scale {} must be in (0, 1]",
                args.speed_scale
            );
            Some(ip.clone())
        }
    };
    // Every case's faults against the graph its runs start and the scene of its first seed:
    // what `orl run` would refuse is refused now, before any run moves the arm.
    let backend = args.backend;
    let (graph_template, graph_text) = run_command::graph_of(None, backend)?;
    for case in &suite.cases {
        let scene = orl_scenario::Scenario::load(&case.scenario)?.instantiate(case.seeds[0])?;
        let mut graph = graph_template.clone();
        fault::apply(&case.faults, backend, &mut graph, &scene, case.seeds[0]).map_err(|e| {
            anyhow::anyhow!("{}: case {:?}: {e:#}", args.suite.display(), case.name)
        })?;
    }
    let graph = match graph {
        Some(ip) => {
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("{}: cannot create the output folder", dir.display()))?;
            Some(hardware_graph(
                &dir,
                &graph_template,
                &graph_text,
                &ip,
                args.speed_scale,
            )?)
        }
        None => None,
    };
    let franka_sim = match args.backend {
        Backend::FrankaSim => Some(orl_franka_sim::install(&orl_franka_sim::install_dir())?),
        Backend::Sim | Backend::Hardware => None,
    };
    Ok(Prepared {
        suite,
        dir,
        graph,
        franka_sim,
    })
}

/// The hardware graph (`graph`, read from `text`) with the executive pointed at `ip` and
/// moving at `speed_scale`, written into the output folder (the run's graph, kept beside its
/// reports).
fn hardware_graph(
    dir: &Path,
    graph: &orl_launcher::Graph,
    text: &str,
    ip: &str,
    speed_scale: f64,
) -> anyhow::Result<PathBuf> {
    let source = graph.path.display();
    let index = graph
        .processes
        .iter()
        .position(|p| p.binary_name() == "orl-executive")
        .ok_or_else(|| anyhow::anyhow!("{source}: the graph runs no orl-executive"))?;
    // Edited as TOML, so that every other field of the file is written back as it was.
    let mut doc: toml::Table =
        toml::from_str(text).with_context(|| format!("{source}: not a process graph"))?;
    let executive = doc
        .get_mut("process")
        .and_then(|p| p.as_array_mut())
        .and_then(|ps| ps.get_mut(index))
        .and_then(|p| p.get_mut("args"))
        .and_then(|a| a.as_array_mut())
        .ok_or_else(|| anyhow::anyhow!("{source}: the orl-executive has no args"))?;
    let mut args: Vec<String> = executive
        .iter()
        .filter_map(|v| v.as_str().map(str::to_owned))
        .collect();
    for (flag, value) in [
        ("--robot-ip", ip.to_owned()),
        ("--speed-scale", speed_scale.to_string()),
    ] {
        match args.iter().position(|a| a == flag) {
            Some(i) if i + 1 < args.len() => args[i + 1] = value,
            _ => args.extend([flag.to_owned(), value]),
        }
    }
    *executive = args.into_iter().map(toml::Value::String).collect();
    let path = dir.join("hardware-graph.toml");
    std::fs::write(&path, toml::to_string(&doc)?)
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(path)
}

/// One run of the suite and its verdict.
pub struct Outcome {
    pub case: String,
    pub seed: u64,
    pub faults: Vec<String>,
    pub report: RunReport,
    /// Every expectation the run did not meet; empty: as expected.
    pub regressions: Vec<String>,
}

fn execute(args: &HilArgs, prepared: &Prepared, stop: &AtomicBool) -> anyhow::Result<bool> {
    let dir = &prepared.dir;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create the output folder", dir.display()))?;
    let prefix = args
        .namespace
        .clone()
        .unwrap_or_else(|| format!("orl-hil-{}", std::process::id()));
    let runs: usize = prepared.suite.cases.iter().map(|c| c.seeds.len()).sum();
    println!(
        "suite {}: {} case(s), {runs} run(s) on the {} backend",
        prepared.suite.name,
        prepared.suite.cases.len(),
        args.backend.name()
    );
    let start = Instant::now();
    let mut outcomes = Vec::new();
    let mut k = 0usize;
    'cases: for (i, case) in prepared.suite.cases.iter().enumerate() {
        for &seed in &case.seeds {
            if stop.load(Ordering::Relaxed) {
                break 'cases;
            }
            k += 1;
            let stem = format!("{:02}-{}-seed{seed}", i + 1, slug(&case.name));
            let ns = format!("{prefix}-{}-{seed}", i + 1);
            // Each run against a franka-sim of its own: its arm starts where franka-sim's
            // does, whatever the run before left behind.
            let server = match &prepared.franka_sim {
                Some(installed) => Some(orl_franka_sim::FrankaSim::start(
                    installed,
                    "orl-hil-franka-",
                    k,
                    &dir.join(format!("{stem}-franka-sim.log")),
                )?),
                None => None,
            };
            let netns = server.as_ref().map(orl_franka_sim::FrankaSim::netns);
            let report = run_case(args, prepared, case, seed, &dir.join(&stem), &ns, netns)?;
            drop(server);
            let regressions = case.expect.judge(&report);
            println!(
                "[{k}/{runs}] {} seed {seed}: {}",
                case.name,
                if regressions.is_empty() {
                    format!("as expected ({})", outcome_text(&report))
                } else {
                    format!("REGRESSION: {}", regressions.join("; "))
                }
            );
            outcomes.push(Outcome {
                case: case.name.clone(),
                seed,
                faults: case.faults.iter().map(ToString::to_string).collect(),
                report,
                regressions,
            });
        }
    }
    let interrupted = stop.load(Ordering::Relaxed);
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let written = report::write(
        dir,
        &prepared.suite,
        &outcomes,
        &report::Context {
            command,
            wall_s: start.elapsed().as_secs_f64(),
            interrupted,
        },
    )?;
    let regressed = outcomes
        .iter()
        .filter(|o| !o.regressions.is_empty())
        .count();
    println!(
        "{} of {} run(s) as expected, {regressed} regression(s), in {:.0} s; {}",
        outcomes.len() - regressed,
        outcomes.len(),
        start.elapsed().as_secs_f64(),
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if interrupted {
        eprintln!(
            "interrupted after {} of {runs} run(s): the suite did not run whole",
            outcomes.len()
        );
    }
    Ok(regressed == 0 && !interrupted)
}

/// The outcome in a few words.
pub fn outcome_text(r: &RunReport) -> String {
    match &r.failure {
        None => "goal met".to_owned(),
        Some(f) => {
            let line = first_line(&f.message);
            // A death's message goes on with the process's last lines: the table gets the death.
            let line = line.strip_suffix("; its last lines:").unwrap_or(line);
            format!("{}: {line}", f.cause.name())
        }
    }
}

fn first_line(s: &str) -> &str {
    s.lines().next().unwrap_or_default()
}

/// A case's name as a file name.
fn slug(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    s.split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

/// Runs one seed of a case as `orl run`, its output into `<stem>.log`, its report into
/// `<stem>.json`.
fn run_case(
    args: &HilArgs,
    prepared: &Prepared,
    case: &Case,
    seed: u64,
    stem: &Path,
    namespace: &str,
    robot_netns: Option<&str>,
) -> anyhow::Result<RunReport> {
    let exe = std::env::current_exe().context("locating the orl executable")?;
    let mut command = Command::new(exe);
    command
        .arg("run")
        .arg(&case.scenario)
        .args(["--seed", &seed.to_string()])
        .args(["--namespace", namespace])
        .args(["--method", case.method.name()])
        .args(["--time-limit", &case.time_limit.to_string()])
        .args(["--timeout", &case.timeout.to_string()])
        .args(["--backend", args.backend.name()]);
    if let Some(graph) = &prepared.graph {
        command.arg("--graph").arg(graph);
    }
    if let Some(netns) = robot_netns {
        command.args(["--robot-netns", netns]);
    }
    for skill in &case.skills {
        command.arg("--skill").arg(skill);
    }
    for fault in &case.faults {
        command.args(["--fault", &fault.to_string()]);
    }
    let mut blank = RunReport::new(
        &case.scenario.display().to_string(),
        seed,
        args.backend.name(),
    );
    blank.method = case.method;
    blank.time_limit_s = Some(case.time_limit);
    run_command::run_child(
        command,
        &stem.with_extension("json"),
        &stem.with_extension("log"),
        blank,
    )
}

/// Per case, in the suite's order, the runs as expected and all runs.
pub fn tally(outcomes: &[Outcome]) -> Vec<(&str, usize, usize)> {
    let mut t: Vec<(&str, usize, usize)> = Vec::new();
    for o in outcomes {
        let i = match t.iter().position(|e| e.0 == o.case) {
            Some(i) => i,
            None => {
                t.push((o.case.as_str(), 0, 0));
                t.len() - 1
            }
        };
        t[i].1 += usize::from(o.regressions.is_empty());
        t[i].2 += 1;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_case_name_becomes_a_file_name() {
        assert_eq!(
            slug("Pick-place, frames dropped (30 %)"),
            "pick-place-frames-dropped-30"
        );
    }

    #[test]
    fn the_hardware_graph_takes_the_robot_and_speed_given() {
        let dir = std::env::temp_dir().join(format!("orl-hil-graph-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (graph, text) = run_command::graph_of(None, Backend::Hardware).unwrap();
        let path = hardware_graph(&dir, &graph, &text, "10.0.0.7", 0.2).unwrap();
        let graph = orl_launcher::Graph::load(&path).unwrap();
        let exec = graph
            .processes
            .iter()
            .find(|p| p.binary == "orl-executive")
            .unwrap();
        let at = |flag: &str| {
            let i = exec.args.iter().position(|a| a == flag).unwrap();
            exec.args[i + 1].clone()
        };
        assert_eq!(at("--robot-ip"), "10.0.0.7");
        assert_eq!(at("--speed-scale"), "0.2");
        assert!(!exec.args.iter().any(|a| a == "172.16.0.2"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
