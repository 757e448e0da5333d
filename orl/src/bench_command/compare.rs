//! `orl bench compare`: the paper's comparison (section IV) in one command. Each problem with
//! each method is an `orl bench` of its own into `<root>/<problem>-<method>`, resumable as a
//! bench is (run the same command again after an interruption and it goes on), and
//! `orl bench report` then draws the comparison from all of them.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use orl_domain::method::Method;

use super::report::ReportArgs;
use super::{BenchArgs, bench};
use crate::run_command::Backend;

/// The paper's four problems (section IV-A), in its order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Problem {
    Retrieve,
    MultiRetrieve,
    EdgePush,
    Serving,
}

impl Problem {
    const ALL: [Problem; 4] = [
        Problem::Retrieve,
        Problem::MultiRetrieve,
        Problem::EdgePush,
        Problem::Serving,
    ];

    fn name(self) -> &'static str {
        match self {
            Problem::Retrieve => "retrieve",
            Problem::MultiRetrieve => "multi-retrieve",
            Problem::EdgePush => "edge-push",
            Problem::Serving => "serving",
        }
    }

    /// The skill bundles its skills come from.
    fn skills(self) -> &'static [&'static str] {
        match self {
            Problem::Retrieve | Problem::MultiRetrieve => &["models/retrieve-sweep"],
            Problem::EdgePush => &["models/edge-push"],
            Problem::Serving => &["models/edge-push", "models/retrieve-sweep"],
        }
    }

    /// The planner's limit per request, s: the paper's, or the quick mode's.
    fn time_limit(self, quick: bool) -> f64 {
        match (self, quick) {
            (Problem::Serving, false) => 350.0,
            (_, false) => 150.0,
            (Problem::Serving, true) => QUICK_LIMITS.1,
            (_, true) => QUICK_LIMITS.0,
        }
    }

    /// Longest run of one seed, s: the planner's limit is per request, and a run makes
    /// several (SRL one after each of its trials), besides a few minutes of motion.
    fn timeout(self, time_limit: f64) -> f64 {
        let motion = match self {
            Problem::Serving | Problem::MultiRetrieve => 600.0,
            Problem::Retrieve | Problem::EdgePush => 300.0,
        };
        motion + 2.0 * time_limit
    }
}

/// The quick mode's planner limits per request, s: the other problems, serving.
const QUICK_LIMITS: (f64, f64) = (30.0, 60.0);
/// The quick mode's seeds per problem and method.
const QUICK_SEEDS: u64 = 5;
/// The paper's runs per problem and method.
const PAPER_SEEDS: u64 = 50;

#[derive(clap::Args)]
pub struct CompareArgs {
    /// Quick mode: 5 seeds and a limit of 30 s per request (60 s for serving) instead of the
    /// paper's 50 seeds, 150 s and 350 s; the report says which.
    #[arg(long)]
    quick: bool,
    /// Problem to run (repeat for several); default: all four, in the paper's order.
    #[arg(long = "problem", value_enum)]
    problems: Vec<Problem>,
    /// Method to run (repeat for several); default: orl, hb, sb and srl.
    #[arg(long = "method")]
    methods: Vec<Method>,
    /// Seeds per problem and method, from --first-seed on; default 50 (5 in quick mode).
    #[arg(long)]
    seeds: Option<u64>,
    #[arg(long, default_value_t = 1)]
    first_seed: u64,
    /// The planner's limit per request for every problem, s; default: the paper's (or the
    /// quick mode's).
    #[arg(long)]
    time_limit: Option<f64>,
    /// Folder under which each problem and method gets its bench folder.
    #[arg(long, default_value = "out/bench")]
    root: PathBuf,
    /// The Markdown report written.
    #[arg(long, default_value = "docs/comparison.md")]
    out: PathBuf,
    /// Folder of the report's figures; default: `<report folder>/comparison`.
    #[arg(long)]
    figures: Option<PathBuf>,
    /// iceoryx2 service prefix: each bench's seeds run in `<prefix>-<problem>-<method>-seed<N>`.
    #[arg(long)]
    namespace: Option<String>,
}

pub fn run(args: CompareArgs, stop: &Arc<AtomicBool>) -> anyhow::Result<()> {
    let problems = match args.problems.is_empty() {
        true => Problem::ALL.to_vec(),
        false => args.problems.clone(),
    };
    let methods = match args.methods.is_empty() {
        true => Method::ALL.to_vec(),
        false => args.methods.clone(),
    };
    let seeds = args
        .seeds
        .unwrap_or(if args.quick { QUICK_SEEDS } else { PAPER_SEEDS });
    anyhow::ensure!(seeds > 0, "--seeds must be at least 1");
    if let Some(t) = args.time_limit {
        anyhow::ensure!(
            t.is_finite() && t > 0.0,
            "--time-limit must be a positive number of seconds, not {t}"
        );
    }
    // Every bench's input checked before the first run starts.
    let benches: Vec<BenchArgs> = problems
        .iter()
        .flat_map(|&problem| methods.iter().map(move |&method| (problem, method)))
        .map(|(problem, method)| {
            let time_limit = args
                .time_limit
                .unwrap_or_else(|| problem.time_limit(args.quick));
            BenchArgs {
                command: None,
                scenario: Some(PathBuf::from(format!("scenarios/{}.toml", problem.name()))),
                scenario_flag: None,
                method,
                seeds,
                first_seed: args.first_seed,
                out: Some(args.root.join(format!("{}-{method}", problem.name()))),
                backend: Backend::Sim,
                time_limit,
                timeout: problem.timeout(time_limit),
                fresh: false,
                namespace: args
                    .namespace
                    .as_ref()
                    .map(|ns| format!("{ns}-{}-{method}", problem.name())),
                skills: problem.skills().iter().map(PathBuf::from).collect(),
            }
        })
        .collect();
    for b in &benches {
        orl_scenario::Scenario::load(b.scenario_file())?;
        for skill in &b.skills {
            anyhow::ensure!(
                skill.join("skill.toml").is_file(),
                "{}: no skill bundle (skill.toml) there: run `orl bench compare` from the \
                 repository's root",
                skill.display()
            );
        }
    }
    let start = Instant::now();
    for (i, b) in benches.iter().enumerate() {
        println!(
            "[{}/{}] {} with {}: {seeds} seed(s), {} s per request",
            i + 1,
            benches.len(),
            b.scenario_file().display(),
            b.method,
            b.time_limit
        );
        bench(b, stop)?;
    }
    let minutes = start.elapsed().as_secs_f64() / 60.0;
    let mode = match (args.quick, args.time_limit) {
        (_, Some(t)) => format!("{seeds} seed(s) per problem and method, {t} s per request"),
        (true, None) => format!(
            "Quick mode: {seeds} seed(s) per problem and method, {} s per request ({} s serving), \
             not the paper's {PAPER_SEEDS} seeds, 150 s and 350 s",
            QUICK_LIMITS.0, QUICK_LIMITS.1
        ),
        (false, None) => format!(
            "The paper's limits: {seeds} seed(s) per problem and method, 150 s per request \
             (350 s serving)"
        ),
    };
    let note = format!(
        "{mode}. This call of the command ran for {minutes:.0} min (seeds already reported \
         are not run again)."
    );
    super::report::run(ReportArgs {
        dirs: benches.iter().filter_map(|b| b.out.clone()).collect(),
        out: args.out,
        figures: args.figures,
        note: Some(note),
    })
}
