//! `orl bench`: a scenario run over many seeds through all processes, each seed an `orl run` of
//! its own (a run that crashes cannot take the tally with it), and the outcomes tallied by
//! cause: what a lab does before it trusts a change.
//!
//! Each seed leaves `seed-N.json` (its [`RunReport`]) and `seed-N.log` (every process's log)
//! in the output folder; seeds with a report (but an interrupted one) are not run again, so an
//! interrupted bench goes on where it stopped. `summary.json`, `runs.csv` (a row per seed)
//! and the printed table cover every report there.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use orl_domain::method::Method;

use crate::run_command::Backend;
use crate::run_command::outcome::{FailureCause, RunReport};

pub mod compare;
pub mod report;

#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// The comparison of the methods (the paper's Figs. 8 to 10) from bench folders: three
    /// PNG figures and a Markdown report with the tables, the machine and the date.
    Report(report::ReportArgs),
    /// The whole comparison in one command: each of the paper's problems with each method
    /// (an `orl bench` into out/bench/<problem>-<method>, resumable), then `orl bench report`.
    Compare(compare::CompareArgs),
}

#[derive(clap::Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: Option<BenchCommand>,
    /// Scenario file (or give it as --scenario).
    #[arg(
        required_unless_present = "scenario_flag",
        conflicts_with = "scenario_flag"
    )]
    scenario: Option<PathBuf>,
    #[arg(long = "scenario", value_name = "SCENARIO")]
    scenario_flag: Option<PathBuf>,
    /// How the runs plan: orl (the paper's method: skills inside the planner, Observe and
    /// refinement), hb (the heuristic baseline), sb (uniformly sampled skill actions, their
    /// effects simulated) or srl (TAMP without skills, which are tried in turn wherever it
    /// finds no plan), each a configuration of the same planner.
    #[arg(long, default_value = "orl")]
    method: Method,
    /// How many seeds, from --first-seed on.
    #[arg(long, default_value_t = 50)]
    seeds: u64,
    #[arg(long, default_value_t = 1)]
    first_seed: u64,
    /// Folder of the reports and logs; default out/bench/<scenario file stem>.
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// The planner's time budget per request, s (the paper's: 150, and 350 for serving).
    #[arg(long, default_value_t = 150.0)]
    time_limit: f64,
    /// Longest run of one seed, s.
    #[arg(long, default_value_t = 900.0)]
    timeout: f64,
    /// Run every seed again, even those with a report in the folder.
    #[arg(long)]
    fresh: bool,
    /// iceoryx2 service prefix: seed N runs in `<prefix>-seed<N>`; default: each `orl run`'s
    /// own (orl-run-<pid>).
    #[arg(long)]
    namespace: Option<String>,
    /// Skill bundle folder passed to every `orl run` (repeat for several).
    #[arg(long = "skill")]
    skills: Vec<PathBuf>,
}

fn report_path(dir: &Path, seed: u64) -> PathBuf {
    dir.join(format!("seed-{seed}.json"))
}

/// Runs one seed as `orl run`, its output into `seed-N.log`.
fn run_seed(args: &BenchArgs, dir: &Path, seed: u64) -> anyhow::Result<RunReport> {
    let exe = std::env::current_exe().context("locating the orl executable")?;
    let report = report_path(dir, seed);
    let mut command = Command::new(exe);
    command.arg("run").arg(args.scenario_file());
    if let Some(prefix) = &args.namespace {
        command.args(["--namespace", &format!("{prefix}-seed{seed}")]);
    }
    for skill in &args.skills {
        command.arg("--skill").arg(skill);
    }
    command
        .args(["--seed", &seed.to_string()])
        .args(["--method", args.method.name()])
        .args(["--backend", args.backend.name()])
        .args(["--time-limit", &args.time_limit.to_string()])
        .args(["--timeout", &args.timeout.to_string()]);
    let mut blank = RunReport::new(
        &args.scenario_file().display().to_string(),
        seed,
        args.backend.name(),
    );
    blank.method = args.method;
    blank.time_limit_s = Some(args.time_limit);
    let log = dir.join(format!("seed-{seed}.log"));
    let r = crate::run_command::run_child(command, &report, &log, blank)?;
    // No report: `orl run` refused its input (exit 2 cannot happen here: the bench checked the
    // scenario) or died itself. Recorded as a failure of the seed.
    if !report.is_file() {
        std::fs::write(&report, serde_json::to_string_pretty(&r)? + "\n")?;
    }
    Ok(r)
}

/// Whether a report found in the folder stands for its seed: a run cut short by an
/// interruption says nothing about it, so that seed runs again.
fn settles_the_seed(report: &RunReport) -> bool {
    report
        .failure
        .as_ref()
        .is_none_or(|f| f.cause != FailureCause::Interrupted)
}

/// Median, 95th percentile and largest of some values.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Spread {
    pub median: f64,
    /// Nearest rank: the smallest value at least 95 % of them do not exceed.
    pub p95: f64,
    pub max: f64,
}

fn spread(mut v: Vec<f64>) -> Option<Spread> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    let rank = (0.95 * n as f64).ceil() as usize;
    Some(Spread {
        median,
        p95: v[rank.clamp(1, n) - 1],
        max: v[n - 1],
    })
}

/// What the reports of a bench add up to.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Tally {
    pub scenario: String,
    pub method: Method,
    pub runs: usize,
    /// Runs whose first task plan was found.
    pub plans_found: usize,
    /// Runs that reached the goal.
    pub successes: usize,
    /// Seeds of each failure cause.
    pub failures: BTreeMap<FailureCause, Vec<u64>>,
    pub wall_s: Option<Spread>,
    /// The first task plan's planning time, of the runs that found one.
    pub first_plan_s: Option<Spread>,
    /// Every request of a run together (task, skill steps, refinements).
    pub planning_time_s: Option<Spread>,
    /// Refinements after a skill and grasps planned again, per run.
    pub replans: Option<Spread>,
    pub ticks_lost: Option<Spread>,
    pub longest_period_ms: Option<Spread>,
    /// Runs that missed their goal by how much (m), worst fact of each.
    pub goal_miss_m: Option<Spread>,
    /// Seeds whose run planned a missed grasp again (reached the goal or not).
    pub grasp_replanned: Vec<u64>,
}

impl Tally {
    pub fn of(scenario: &str, method: Method, reports: &[RunReport]) -> Self {
        let mut failures: BTreeMap<FailureCause, Vec<u64>> = BTreeMap::new();
        for r in reports {
            if let Some(f) = &r.failure {
                failures.entry(f.cause).or_default().push(r.seed);
            }
        }
        let of =
            |f: &dyn Fn(&RunReport) -> Option<f64>| spread(reports.iter().filter_map(f).collect());
        Self {
            scenario: scenario.to_owned(),
            method,
            runs: reports.len(),
            plans_found: reports.iter().filter(|r| r.first_plan_s.is_some()).count(),
            successes: reports.iter().filter(|r| r.succeeded()).count(),
            failures,
            wall_s: of(&|r| Some(r.wall_s)),
            first_plan_s: of(&|r| r.first_plan_s),
            planning_time_s: of(&|r| r.planning_time_s),
            replans: of(&|r| Some(f64::from(r.refinements + r.grasp_replans))),
            ticks_lost: of(&|r| r.ticks_lost.map(|t| t as f64)),
            longest_period_ms: of(&|r| r.longest_period_us.map(|t| t as f64 * 1e-3)),
            goal_miss_m: of(&|r| {
                r.failure
                    .as_ref()
                    .filter(|f| f.cause == FailureCause::GoalMissed)
                    .and(r.worst_miss_m())
            }),
            grasp_replanned: reports
                .iter()
                .filter(|r| r.grasp_replans > 0)
                .map(|r| r.seed)
                .collect(),
        }
    }

    /// The table `orl bench` prints.
    pub fn table(&self) -> String {
        let mut out = format!(
            "{} ({}): {} of {} runs reached the goal, {} found a plan\n\n\
             | outcome | runs | seeds |\n|---|---|---|\n",
            self.scenario,
            self.method.name(),
            self.successes,
            self.runs,
            self.plans_found
        );
        out += &format!("| goal reached | {} | |\n", self.successes);
        for cause in FailureCause::ALL {
            if let Some(seeds) = self.failures.get(&cause) {
                let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
                out += &format!(
                    "| {} | {} | {} |\n",
                    cause.name(),
                    seeds.len(),
                    list.join(" ")
                );
            }
        }
        if !self.grasp_replanned.is_empty() {
            let list: Vec<String> = self.grasp_replanned.iter().map(u64::to_string).collect();
            out += &format!(
                "\n{} run(s) planned a missed grasp again: seeds {}\n",
                list.len(),
                list.join(" ")
            );
        }
        out += "\n| measure | median | p95 | max |\n|---|---|---|---|\n";
        let row = |name: &str, s: &Option<Spread>, digits: usize| match s {
            Some(s) => format!(
                "| {name} | {:.*} | {:.*} | {:.*} |\n",
                digits, s.median, digits, s.p95, digits, s.max
            ),
            None => String::new(),
        };
        out += &row("wall time per run, s", &self.wall_s, 1);
        out += &row("first plan, s", &self.first_plan_s, 3);
        out += &row("planning time per run, s", &self.planning_time_s, 3);
        out += &row("refinements and grasp re-plans per run", &self.replans, 0);
        out += &row("orl-sim ticks lost per run", &self.ticks_lost, 0);
        out += &row("orl-sim longest period, ms", &self.longest_period_ms, 1);
        out += &row("goal missed by, m", &self.goal_miss_m, 3);
        out
    }
}

/// One seed's row of `runs.csv`.
#[derive(Serialize)]
struct CsvRow<'a> {
    scenario: &'a str,
    method: &'static str,
    seed: u64,
    plan_found: bool,
    goal_reached: bool,
    failure: Option<FailureCause>,
    first_plan_s: Option<f64>,
    planning_time_s: Option<f64>,
    execution_s: Option<f64>,
    wall_s: f64,
    skill_steps: u32,
    refinements: u32,
    grasp_replans: u32,
    surveys: u32,
    task_reorders: u32,
    ticks_lost: Option<u64>,
}

/// `runs.csv`: a row per report, in seed order.
fn write_csv(path: &Path, tally: &Tally, reports: &[RunReport]) -> anyhow::Result<()> {
    let mut out = csv::Writer::from_path(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    for r in reports {
        out.serialize(CsvRow {
            scenario: &tally.scenario,
            method: tally.method.name(),
            seed: r.seed,
            plan_found: r.first_plan_s.is_some(),
            goal_reached: r.succeeded(),
            failure: r.failure.as_ref().map(|f| f.cause),
            first_plan_s: r.first_plan_s,
            planning_time_s: r.planning_time_s,
            execution_s: r.execution_s,
            wall_s: r.wall_s,
            skill_steps: r.skill_steps,
            refinements: r.refinements,
            grasp_replans: r.grasp_replans,
            surveys: r.surveys,
            task_reorders: r.task_reorders,
            ticks_lost: r.ticks_lost,
        })
        .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    out.flush()
        .with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}

impl BenchArgs {
    fn scenario_file(&self) -> &Path {
        self.scenario
            .as_deref()
            .or(self.scenario_flag.as_deref())
            .expect("clap requires one of them")
    }
}

pub fn run(mut args: BenchArgs) -> anyhow::Result<()> {
    let command = match args.command.take() {
        Some(BenchCommand::Report(report)) => return report::run(report),
        Some(BenchCommand::Compare(compare)) => Some(compare),
        None => None,
    };
    let stop = Arc::new(AtomicBool::new(false));
    {
        // Ctrl-C reaches the running `orl run` too (same process group), which stops its graph
        // in order; the bench then stops before the next seed.
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the SIGINT/SIGTERM handler")?;
    }
    match command {
        Some(compare) => compare::run(compare, &stop),
        None => bench(&args, &stop),
    }
}

/// Runs the seeds of one bench that have no report yet, then tallies every report of its
/// folder; stops before the next seed once `stop` is set.
fn bench(args: &BenchArgs, stop: &AtomicBool) -> anyhow::Result<()> {
    anyhow::ensure!(args.seeds > 0, "--seeds must be at least 1");
    // Bad input is refused here, before any run starts.
    let scenario = orl_scenario::Scenario::load(args.scenario_file())?;
    let name = scenario.name.clone();
    let dir = args.out.clone().unwrap_or_else(|| {
        let stem = args
            .scenario_file()
            .file_stem()
            .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("out/bench").join(format!("{stem}-{}", args.method))
    });
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("{}: cannot create the output folder", dir.display()))?;
    let seeds: Vec<u64> = (args.first_seed..args.first_seed + args.seeds).collect();
    let bar = ProgressBar::new(seeds.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} seeds, {elapsed} (eta {eta}) {msg}")
            .expect("a valid template"),
    );
    let mut reports = Vec::new();
    let (mut ran, mut ok) = (0usize, 0usize);
    let start = Instant::now();
    for &seed in &seeds {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let path = report_path(&dir, seed);
        let done = if !args.fresh && path.is_file() {
            let r = RunReport::read(&path)?;
            anyhow::ensure!(
                r.method == args.method,
                "{}: a report of --method {}, and this bench is of --method {}: give another \
                 --out (or --fresh to run the folder's seeds again)",
                path.display(),
                r.method,
                args.method
            );
            Some(r).filter(settles_the_seed)
        } else {
            None
        };
        let report = if let Some(r) = done {
            r
        } else {
            ran += 1;
            let r = run_seed(args, &dir, seed)?;
            match &r.failure {
                None => bar.println(format!("seed {seed}: goal reached in {:.0} s", r.wall_s)),
                Some(f) => bar.println(format!("seed {seed}: {}: {}", f.cause.name(), f.message)),
            }
            r
        };
        ok += usize::from(report.succeeded());
        reports.push(report);
        bar.set_message(format!("{ok} reached"));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let tally = Tally::of(&name, args.method, &reports);
    let summary = dir.join("summary.json");
    std::fs::write(&summary, serde_json::to_string_pretty(&tally)? + "\n")
        .with_context(|| format!("{}: cannot write", summary.display()))?;
    write_csv(&dir.join("runs.csv"), &tally, &reports)?;
    println!("{}", tally.table());
    println!(
        "{ran} seed(s) run now in {:.0} s; reports, logs, summary.json and runs.csv in {}",
        start.elapsed().as_secs_f64(),
        dir.display()
    );
    if stop.load(Ordering::Relaxed) {
        bail!(
            "interrupted after {} of {} seeds: run the same command again to go on",
            reports.len(),
            seeds.len()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_command::outcome::RunFailure;

    fn report(seed: u64, failure: Option<FailureCause>, ticks: u64) -> RunReport {
        let mut r = RunReport::new("pick-place", seed, "sim");
        r.wall_s = seed as f64;
        r.ticks_lost = Some(ticks);
        r.failure = failure.map(|c| RunFailure::new(c, "x"));
        r
    }

    #[test]
    fn a_tally_counts_each_cause_with_its_seeds() {
        let reports = [
            report(1, None, 10),
            report(2, Some(FailureCause::Grasp), 30),
            report(3, None, 20),
            report(4, Some(FailureCause::Grasp), 0),
            report(5, Some(FailureCause::ProcessDied), 500),
        ];
        let t = Tally::of("pick-place", Method::Orl, &reports);
        assert_eq!((t.runs, t.successes), (5, 2));
        assert_eq!(t.failures[&FailureCause::Grasp], [2, 4]);
        assert_eq!(t.failures[&FailureCause::ProcessDied], [5]);
        assert_eq!(
            t.ticks_lost,
            Some(Spread {
                median: 20.0,
                p95: 500.0,
                max: 500.0
            })
        );
        let table = t.table();
        assert!(
            table.starts_with("pick-place (orl): 2 of 5 runs reached the goal, 0 found a plan"),
            "{table}"
        );
        assert!(table.contains("| grasp | 2 | 2 4 |"), "{table}");
    }

    #[test]
    fn only_an_interrupted_run_is_run_again() {
        assert!(settles_the_seed(&report(1, None, 0)));
        assert!(settles_the_seed(&report(2, Some(FailureCause::Grasp), 0)));
        assert!(!settles_the_seed(&report(
            3,
            Some(FailureCause::Interrupted),
            0
        )));
    }

    #[test]
    fn spreads_take_the_middle_of_an_even_count_and_the_nearest_rank_for_p95() {
        assert_eq!(spread(vec![4.0, 1.0, 3.0, 2.0]).unwrap().median, 2.5);
        assert!(spread(vec![]).is_none());
        let fifty: Vec<f64> = (1..=50).map(f64::from).collect();
        let s = spread(fifty).unwrap();
        assert_eq!((s.median, s.p95, s.max), (25.5, 48.0, 50.0));
        assert_eq!(spread(vec![7.0]).unwrap().p95, 7.0);
    }

    #[test]
    fn runs_csv_has_a_row_per_seed_with_plan_and_goal() {
        let mut planned = report(1, None, 3);
        planned.first_plan_s = Some(0.25);
        planned.refinements = 2;
        let reports = [planned, report(2, Some(FailureCause::NoPlan), 0)];
        let t = Tally::of("serving", Method::Orl, &reports);
        assert_eq!(t.plans_found, 1);
        assert_eq!(t.replans.unwrap().max, 2.0);
        let dir = std::env::temp_dir().join(format!("orl-bench-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("runs.csv");
        write_csv(&path, &t, &reports).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text}");
        assert!(lines[0].starts_with("scenario,method,seed,plan_found,goal_reached,failure"));
        assert!(
            lines[1].starts_with("serving,orl,1,true,true,,0.25,"),
            "{text}"
        );
        assert!(
            lines[2].starts_with("serving,orl,2,false,false,no-plan,,"),
            "{text}"
        );
    }
}
