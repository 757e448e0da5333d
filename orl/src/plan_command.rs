//! `orl plan`: plans a scenario with PDDLStream's adaptive algorithm over the manipulation
//! streams and prints the plan with the time spent in search and in each stream.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use orl_domain::method::Method;
use orl_domain::observe::end_with_observation;
use orl_domain::plan::Motion;
use orl_domain::skill_actions::{SkillSettings, open_skills};
use orl_domain::solve::{PlanningOptions, plan_scene};
use orl_robot_model::Panda;
use orl_scenario::Scenario;

#[derive(clap::Args)]
pub struct PlanArgs {
    /// Scenario file.
    #[arg(long, default_value = "scenarios/pick-place.toml")]
    scenario: PathBuf,
    /// Scenario overlay (`orl calibrate table --out`): the tables where they were measured.
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// Seed of the scene's randomisation and of the samplers; without it the scene is planned
    /// as written, with sampler seed 0.
    #[arg(long)]
    seed: Option<u64>,
    /// Planning time limit, s.
    #[arg(long, default_value_t = 60.0)]
    max_time: f64,
    /// Symbolic search: ff-lazy-wastar3, ff-wastar3 (the authors'), ff-astar, ff-gbfs, ...
    #[arg(long, default_value = "ff-lazy-wastar3")]
    search: String,
    /// Write the plan as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Skill bundle folders whose actions join the domain (repeat for several; default the
    /// committed Retrieve that the arm carries out, the sweep, and EdgePush).
    #[arg(long = "skill", default_values = ["models/retrieve-sweep", "models/edge-push"])]
    skills: Vec<PathBuf>,
    /// Plan without any skill.
    #[arg(long, conflicts_with = "skills")]
    no_skills: bool,
    /// Smallest optimism η a skill's sub-goal is grounded with (0: the paper's rule, the
    /// most optimistic one whatever its η).
    #[arg(long, default_value_t = 0.0)]
    min_optimism: f64,
    /// Plan this many seeds from --seed (default 1) and print the tally instead of a plan.
    #[arg(long)]
    seeds: Option<u64>,
    /// Plan a goal of several facts whole, not one fact at a time first.
    #[arg(long)]
    whole_goal: bool,
    /// How skills are grounded: orl (Θ and σ, the paper's), hb (the heuristic baseline), sb
    /// (uniform samples of the action space, each one's effect simulated in the skill's
    /// cell) or srl (no skill in the plan: SRL tries its skills in execution, where this
    /// finds none).
    #[arg(long, default_value = "orl")]
    method: Method,
}

pub fn run(args: PlanArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.max_time.is_finite() && args.max_time > 0.0,
        "--max-time {} must be a positive number of seconds",
        args.max_time
    );
    let scenario = Scenario::load_with_overlay(&args.scenario, args.overlay.as_deref())?;
    let scene = match args.seed {
        Some(seed) => scenario.instantiate(seed)?,
        None => scenario.nominal(),
    };
    let panda = match &scene.robot.urdf {
        Some(path) => Panda::from_urdf_file(path)?,
        None => Panda::new(),
    };
    let search = orl_pddlstream::search::SearchConfig::from_name(&args.search)
        .map_err(|e| anyhow::anyhow!("--search {}: {e}", args.search))?;
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.min_optimism),
        "--min-optimism {} must lie in [0, 1]",
        args.min_optimism
    );
    // SRL's TAMP plans without skills (it tries them in execution, where this finds none).
    let skills = if args.no_skills || args.method == Method::Srl {
        Vec::new()
    } else {
        open_skills(&args.skills).context("loading the skills (--skill)")?
    };
    // SB finds a sampled action's effect by simulating it in the cell the skill was trained in.
    let simulator = match args.method {
        Method::Sb => Some(
            orl_forward_sim::CellSimulator::shared(&scenario, &skills)
                .context("SB's simulator (--method sb)")?,
        ),
        Method::Orl | Method::Hb | Method::Srl => None,
    };
    let options = PlanningOptions {
        seed: args.seed.unwrap_or(0),
        search,
        max_time: Duration::from_secs_f64(args.max_time),
        skills,
        skill_settings: SkillSettings {
            min_optimism: args.min_optimism,
            method: args.method,
            simulator,
            ..SkillSettings::default()
        },
        goal_by_goal: !args.whole_goal,
        ..PlanningOptions::default()
    };
    if let Some(count) = args.seeds {
        return tally(&args, &scenario, &panda, &options, count);
    }
    let mut plan = plan_scene(&scene, &panda, &options)
        .with_context(|| format!("planning {}", args.scenario.display()))?;
    // As the planner process does: the plan ends at a viewpoint of what it placed.
    if !end_with_observation(&scene, &panda, &mut plan, &options.streams) {
        tracing::warn!("no reachable viewpoint above what the plan places");
    }
    print!("{plan}");
    if let Some(path) = args.json {
        std::fs::write(&path, serde_json::to_string_pretty(&plan)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("plan written to {}", path.display());
    }
    Ok(())
}

/// Plans `count` seeds of `scenario` and prints plan success, planning time (median, p95,
/// max), the symbolic side's share (median and slowest seed) and how often each skill was
/// used.
fn tally(
    args: &PlanArgs,
    scenario: &Scenario,
    panda: &Panda,
    options: &PlanningOptions,
    count: u64,
) -> anyhow::Result<()> {
    let first = args.seed.unwrap_or(1);
    let mut times = Vec::new();
    // (symbolic time: optimistic instantiation, grounding and search; seed)
    let mut searching: Vec<(f64, u64)> = Vec::new();
    let mut failures = Vec::new();
    let mut skill_steps = 0usize;
    for seed in first..first + count {
        let scene = scenario.instantiate(seed)?;
        let options = PlanningOptions {
            seed,
            ..options.clone()
        };
        let started = std::time::Instant::now();
        let result = plan_scene(&scene, panda, &options);
        let seconds = started.elapsed().as_secs_f64();
        match result {
            Ok(plan) => {
                let skills = plan
                    .steps
                    .iter()
                    .filter(|s| matches!(s.motion, Motion::Skill(_)))
                    .count();
                skill_steps += skills;
                times.push(seconds);
                searching.push((plan.stats.search_seconds, seed));
                println!(
                    "seed {seed:3}: planned in {:7.1} ms, {} actions, {skills} skill action(s); search {:.1} ms ({} searches, state search {:.1} ms), sampling {:.1} ms",
                    seconds * 1e3,
                    plan.steps.len(),
                    plan.stats.search_seconds * 1e3,
                    plan.stats.searches,
                    plan.stats.state_search_seconds * 1e3,
                    plan.stats.sample_seconds * 1e3,
                );
            }
            Err(e) => {
                println!("seed {seed:3}: no plan after {:.1} ms: {e}", seconds * 1e3);
                failures.push(seed);
            }
        }
    }
    times.sort_by(f64::total_cmp);
    searching.sort_by(|a, b| a.0.total_cmp(&b.0));
    let at = |q: f64| times[((q * (times.len() - 1) as f64).round()) as usize] * 1e3;
    let timing = if times.is_empty() {
        "no time to report".to_string()
    } else {
        let (slowest, slowest_seed) = searching[searching.len() - 1];
        format!(
            "time median {:.1} ms, p95 {:.1} ms, max {:.1} ms; search median {:.1} ms, max {:.1} ms (seed {slowest_seed})",
            at(0.5),
            at(0.95),
            at(1.0),
            searching[searching.len() / 2].0 * 1e3,
            slowest * 1e3,
        )
    };
    println!(
        "{}: planned {} of {count} (seeds {first}..{}); {timing}; {skill_steps} skill actions; failed seeds {failures:?}",
        args.scenario.display(),
        times.len(),
        first + count - 1,
    );
    Ok(())
}
