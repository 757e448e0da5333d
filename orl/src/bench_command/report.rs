//! `orl bench report`: the paper's comparison (section IV, Figs. 8 to 10) from `orl bench`
//! folders. Per problem and method: planning time (mean and standard deviation, as the
//! paper draws it, with the median and 95th percentile beside), planning success ratio and
//! execution success ratio, as three PNG figures and a Markdown report; and what the
//! paper's figures lack: where planning time went (search, streams, the skills' streams)
//! and the execution success ORL's plans predicted (the product of their η) beside what the
//! arm achieved.
//!
//! Nothing is computed twice: every figure comes from the runs' own reports
//! (`seed-N.json`), the same files `orl bench` tallies.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use orl_domain::method::Method;
use orl_plot::plotters::prelude::*;
use orl_plot::plotters::style::text_anchor::{HPos, Pos, VPos};
use orl_plot::{COLORS, FONT, PlotError, font_available, save_png, titled_chart};

use crate::run_command::outcome::RunReport;

#[derive(clap::Args)]
pub struct ReportArgs {
    /// `orl bench` output folders; default: every folder under out/bench with reports.
    pub(super) dirs: Vec<PathBuf>,
    /// The Markdown report written.
    #[arg(long, default_value = "docs/comparison.md")]
    pub(super) out: PathBuf,
    /// Folder of its three figures (PNG); default: `<report folder>/comparison`.
    #[arg(long)]
    pub(super) figures: Option<PathBuf>,
    /// A line on how the benches were run (their command, a quick mode's limits), written
    /// into the report.
    #[arg(long)]
    pub(super) note: Option<String>,
}

/// The paper's problems, in its order; other scenarios follow by name.
const PROBLEMS: [&str; 4] = ["retrieve", "multi-retrieve", "edge-push", "serving"];

/// What the runs of one problem and method add up to.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub problem: String,
    pub method: Method,
    pub runs: usize,
    /// Runs whose first task plan was found.
    pub planned: usize,
    /// Runs that reached the goal.
    pub reached: usize,
    /// Planner time over the whole run (task plan, skill steps, refinements, SRL's plans
    /// after each trial) of the runs whose first plan was found, s, sorted.
    pub times: Vec<f64>,
    /// The first task plan's time of those runs, s, sorted.
    pub first_times: Vec<f64>,
    /// Means over the planned runs that report them: search, streams, skill streams, s.
    pub split: Option<[f64; 3]>,
    /// Mean of the first plans' predicted execution success.
    pub predicted: Option<f64>,
    /// Seeds covered, and the planner's time limits the runs had.
    pub seeds: (u64, u64),
    pub limits: Vec<f64>,
}

/// Nearest-rank quantile `q` of sorted `v`.
fn quantile(v: &[f64], q: f64) -> Option<f64> {
    let n = v.len();
    (n > 0).then(|| v[((q * n as f64).ceil() as usize).clamp(1, n) - 1])
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

impl Cell {
    fn of(problem: &str, method: Method, reports: &[&RunReport]) -> Self {
        let planned = || reports.iter().filter(|r| r.first_plan_s.is_some());
        let mut times: Vec<f64> = planned().filter_map(|r| r.planning_time_s).collect();
        times.sort_by(f64::total_cmp);
        let mut first_times: Vec<f64> = planned().filter_map(|r| r.first_plan_s).collect();
        first_times.sort_by(f64::total_cmp);
        let splits: Vec<[f64; 3]> = reports
            .iter()
            .filter_map(|r| r.first_plan_split)
            .map(|s| [s.search_s, s.streams_s, s.skill_streams_s])
            .collect();
        let split = (!splits.is_empty()).then(|| {
            let n = splits.len() as f64;
            [0, 1, 2].map(|i| splits.iter().map(|s| s[i]).sum::<f64>() / n)
        });
        let predicted: Vec<f64> = reports.iter().filter_map(|r| r.predicted_success).collect();
        let mut limits: Vec<f64> = reports.iter().filter_map(|r| r.time_limit_s).collect();
        limits.sort_by(f64::total_cmp);
        limits.dedup();
        let seeds = (
            reports.iter().map(|r| r.seed).min().unwrap_or(0),
            reports.iter().map(|r| r.seed).max().unwrap_or(0),
        );
        Self {
            problem: problem.to_owned(),
            method,
            runs: reports.len(),
            planned: planned().count(),
            reached: reports.iter().filter(|r| r.succeeded()).count(),
            times,
            first_times,
            split,
            predicted: mean(&predicted),
            seeds,
            limits,
        }
    }

    pub fn planning_ratio(&self) -> f64 {
        self.planned as f64 / self.runs.max(1) as f64
    }

    pub fn execution_ratio(&self) -> f64 {
        self.reached as f64 / self.runs.max(1) as f64
    }

    /// Mean and (sample) standard deviation of the planning times.
    pub fn time_mean_sd(&self) -> Option<(f64, f64)> {
        let m = mean(&self.times)?;
        let n = self.times.len();
        let var = if n > 1 {
            self.times.iter().map(|t| (t - m) * (t - m)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Some((m, var.sqrt()))
    }

    /// Nearest-rank quantile `q` of the planning times.
    pub fn time_quantile(&self, q: f64) -> Option<f64> {
        quantile(&self.times, q)
    }

    /// Median of the first task plans' times.
    pub fn first_plan_median(&self) -> Option<f64> {
        quantile(&self.first_times, 0.5)
    }
}

/// Every report of `dirs`, grouped by problem (paper order) and method (`Method::ALL`
/// order). A folder without reports is refused, naming it.
pub fn cells(dirs: &[PathBuf]) -> anyhow::Result<Vec<Cell>> {
    let mut reports: Vec<RunReport> = Vec::new();
    for dir in dirs {
        let before = reports.len();
        let entries =
            std::fs::read_dir(dir).with_context(|| format!("{}: cannot read", dir.display()))?;
        let mut files: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("seed-") && n.ends_with(".json"))
            })
            .collect();
        files.sort();
        for f in files {
            let text = std::fs::read_to_string(&f)
                .with_context(|| format!("{}: cannot read", f.display()))?;
            let r: RunReport = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a run report", f.display()))?;
            reports.push(r);
        }
        anyhow::ensure!(
            reports.len() > before,
            "{}: no run report (seed-N.json) in it; is it an `orl bench` folder?",
            dir.display()
        );
    }
    let mut groups: BTreeMap<(usize, String, usize), Vec<&RunReport>> = BTreeMap::new();
    for r in &reports {
        let rank = PROBLEMS
            .iter()
            .position(|p| *p == r.scenario)
            .unwrap_or(PROBLEMS.len());
        let m = Method::ALL
            .iter()
            .position(|m| *m == r.method)
            .expect("every method is in ALL");
        groups
            .entry((rank, r.scenario.clone(), m))
            .or_default()
            .push(r);
    }
    Ok(groups
        .into_iter()
        .map(|((_, problem, m), rs)| Cell::of(&problem, Method::ALL[m], &rs))
        .collect())
}

fn problems(cells: &[Cell]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for c in cells {
        if !out.contains(&c.problem) {
            out.push(c.problem.clone());
        }
    }
    out
}

fn methods(cells: &[Cell]) -> Vec<Method> {
    Method::ALL
        .into_iter()
        .filter(|m| cells.iter().any(|c| c.method == *m))
        .collect()
}

fn find<'a>(cells: &'a [Cell], problem: &str, method: Method) -> Option<&'a Cell> {
    cells
        .iter()
        .find(|c| c.problem == problem && c.method == method)
}

/// The Markdown report: tables of every figure, the machine and date, and the notes.
pub fn markdown(cells: &[Cell], note: Option<&str>, figures: &Path, command: &str) -> String {
    let problems = problems(cells);
    let methods = methods(cells);
    let mut out = String::from("# ORL against its baselines\n\n");
    let _ = writeln!(
        out,
        "The paper's comparison (section IV, Figs. 8 to 10) reproduced with `orl bench`: every \
         run planned by the method named and, where a plan was found, executed in the \
         simulation backend through every process, the scene from perception.\n"
    );
    let _ = writeln!(out, "- Written by `{command}` on {}.", today());
    let _ = writeln!(out, "- Machine: {}.", machine());
    if let Some(note) = note {
        let _ = writeln!(out, "- {note}");
    }
    out.push_str(
        "- Runs per problem and method, seeds and the planner's time limit per request:\n\n",
    );
    out.push_str("| problem | method | runs | seeds | time limit, s |\n|---|---|---|---|---|\n");
    for c in cells {
        let limits: Vec<String> = c.limits.iter().map(|l| format!("{l:.0}")).collect();
        let _ = writeln!(
            out,
            "| {} | {} | {} | {}-{} | {} |",
            c.problem,
            c.method.name().to_uppercase(),
            c.runs,
            c.seeds.0,
            c.seeds.1,
            if limits.is_empty() {
                "?".into()
            } else {
                limits.join(", ")
            }
        );
    }
    let header = |out: &mut String, first: &str| {
        let _ = write!(out, "\n| {first} |");
        for m in &methods {
            let _ = write!(out, " {} |", m.name().to_uppercase());
        }
        let _ = write!(out, "\n|---|");
        for _ in &methods {
            out.push_str("---|");
        }
        out.push('\n');
    };
    let table = |out: &mut String, title: &str, first: &str, f: &dyn Fn(&Cell) -> String| {
        let _ = writeln!(out, "\n## {title}");
        header(out, first);
        for p in &problems {
            let _ = write!(out, "| {p} |");
            for m in &methods {
                let v = find(cells, p, *m).map_or("not run".to_owned(), f);
                let _ = write!(out, " {v} |");
            }
            out.push('\n');
        }
    };
    let png = |name: &str| figures.join(name).display().to_string();
    table(&mut out, "Planning success ratio", "problem", &|c| {
        format!("{:.2} ({}/{})", c.planning_ratio(), c.planned, c.runs)
    });
    let _ = writeln!(
        out,
        "\n![planning success]({})",
        png("planning_success.png")
    );
    table(
        &mut out,
        "Execution success ratio (goal reached, of all runs)",
        "problem",
        &|c| format!("{:.2} ({}/{})", c.execution_ratio(), c.reached, c.runs),
    );
    let _ = writeln!(
        out,
        "\n![execution success]({})",
        png("execution_success.png")
    );
    table(
        &mut out,
        "Planning time per run, s: mean ± sd (median, p95; median of the first plan alone), \
         runs that found a plan",
        "problem",
        &|c| match (
            c.time_mean_sd(),
            c.time_quantile(0.5),
            c.time_quantile(0.95),
            c.first_plan_median(),
        ) {
            (Some((m, sd)), Some(p50), Some(p95), Some(first)) => {
                format!("{m:.2} ± {sd:.2} ({p50:.2}, {p95:.2}; {first:.3})")
            }
            _ => "no plan".into(),
        },
    );
    out.push_str(
        "\nA run's planning time is the planner's over the whole run: the task plan, each \
         skill step, each refinement, and for SRL each plan after a skill trial (its first \
         reply is often the trial itself, planned in milliseconds).\n",
    );
    let _ = writeln!(out, "\n![planning time]({})", png("planning_time.png"));
    table(
        &mut out,
        "Where the first plan's time went, s (means: search / all streams / skill streams)",
        "problem",
        &|c| match c.split {
            // SRL's first reply hands over to a skill trial: nothing was planned for it.
            _ if c.method == Method::Srl => "n/a".into(),
            Some([s, st, sk]) => format!("{:.3} / {:.3} / {:.3}", s + 0.0, st + 0.0, sk.max(0.0)),
            None => "no plan".into(),
        },
    );
    out.push_str(
        "\nSearch: optimistic instantiation, grounding and the symbolic searches. Streams: \
         every sampler and test (motions, grasps, IK, placements, the skills'). Skill \
         streams: Θ and σ for ORL, the heuristic push for HB, the simulated samples for SB.\n",
    );
    table(
        &mut out,
        "Predicted against measured execution success (planned runs)",
        "problem",
        &|c| match c.predicted {
            _ if c.method == Method::Srl => "n/a".into(),
            Some(p) => format!(
                "{p:.2} predicted, {:.2} reached",
                c.reached as f64 / c.planned.max(1) as f64
            ),
            None => "no plan".into(),
        },
    );
    out.push_str(
        "\nPredicted: the mean over runs of the product of the η of the first plan's skill \
         calls (HB and SB take every effect as certain: 1; SRL plans no skill: n/a). Reached: \
         goal reached among the runs that found a plan.\n",
    );
    out
}

pub(crate) fn today() -> String {
    let out = std::process::Command::new("date")
        .arg("+%Y-%m-%d")
        .output()
        .ok()
        .filter(|o| o.status.success());
    out.map_or("an unknown date".into(), |o| {
        String::from_utf8_lossy(&o.stdout).trim().to_owned()
    })
}

/// The CPU model and count, from /proc/cpuinfo.
pub(crate) fn machine() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = info
        .lines()
        .find_map(|l| l.strip_prefix("model name"))
        .and_then(|l| l.split(':').nth(1))
        .map_or("unknown CPU".to_owned(), |m| m.trim().to_owned());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{model}, {cores} cores available")
}

const SIZE: (u32, u32) = (1000, 450);

/// Grouped bars: per problem, one bar per method (`value` of its cell, `error` above and
/// below it when given); a method that found no plan for a problem gets a cross.
fn bars(
    path: &Path,
    cells: &[Cell],
    title: &str,
    y_label: &str,
    value: &dyn Fn(&Cell) -> Option<f64>,
    error: &dyn Fn(&Cell) -> Option<f64>,
) -> Result<(), PlotError> {
    let problems = problems(cells);
    let methods = methods(cells);
    let text = font_available();
    let top = cells
        .iter()
        .filter_map(|c| value(c).map(|v| v + error(c).unwrap_or(0.0)))
        .fold(0.0f64, f64::max)
        .max(1e-3)
        // Room above the tallest bar for its value and the legend.
        * 1.3;
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| PlotError::at(path, e))?;
        let mut builder = titled_chart(&root, title);
        let n = problems.len().max(1) as f64;
        let mut chart = builder
            .build_cartesian_2d(0.0..n, 0.0..top)
            .map_err(|e| PlotError::at(path, e))?;
        let mut mesh = chart.configure_mesh();
        mesh.disable_x_mesh();
        let names = problems.clone();
        let label = move |x: &f64| {
            let i = x.floor() as usize;
            if (x - x.floor() - 0.5).abs() < 1e-6 {
                names.get(i).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        if text {
            mesh.y_desc(y_label)
                .label_style((FONT, 14))
                .x_labels(2 * problems.len() + 1)
                .x_label_formatter(&label);
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(|e| PlotError::at(path, e))?;
        let width = 0.8 / methods.len().max(1) as f64;
        // A value stands on its bar.
        let label_style = (FONT, 12)
            .into_font()
            .into_text_style(&root)
            .pos(Pos::new(HPos::Left, VPos::Bottom));
        for (k, m) in methods.iter().enumerate() {
            let color = COLORS[k % COLORS.len()];
            let mut rects = Vec::new();
            let mut whiskers = Vec::new();
            let mut crosses = Vec::new();
            // Each bar's value over it: a method's seconds may be a thousandth of another's.
            let mut values = Vec::new();
            for (i, p) in problems.iter().enumerate() {
                let Some(c) = find(cells, p, *m) else {
                    continue;
                };
                let x0 = i as f64 + 0.1 + k as f64 * width;
                let x1 = x0 + width * 0.9;
                match value(c) {
                    Some(v) => {
                        rects.push(Rectangle::new([(x0, 0.0), (x1, v)], color.filled()));
                        values.push(((x0, v + top * 0.01), format_value(v)));
                        if let Some(e) = error(c) {
                            let xm = 0.5 * (x0 + x1);
                            whiskers.push(PathElement::new(
                                vec![(xm, (v - e).max(0.0)), (xm, v + e)],
                                BLACK.stroke_width(2),
                            ));
                        }
                    }
                    None => crosses.push(Cross::new(
                        (0.5 * (x0 + x1), top * 0.03),
                        6,
                        color.stroke_width(3),
                    )),
                }
            }
            let drawn = chart
                .draw_series(rects)
                .map_err(|e| PlotError::at(path, e))?;
            if text {
                let name = m.name().to_uppercase();
                drawn.label(name).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 15, y + 5)], color.filled())
                });
            }
            chart
                .draw_series(whiskers)
                .map_err(|e| PlotError::at(path, e))?;
            chart
                .draw_series(crosses)
                .map_err(|e| PlotError::at(path, e))?;
            if text {
                chart
                    .draw_series(
                        values
                            .into_iter()
                            .map(|(at, v)| Text::new(v, at, label_style.clone())),
                    )
                    .map_err(|e| PlotError::at(path, e))?;
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font((FONT, 14))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| PlotError::at(path, e))?;
        }
        root.present().map_err(|e| PlotError::at(path, e))?;
    }
    save_png(path, SIZE, &rgb)
}

/// Three significant digits, without an exponent for the values of these figures.
fn format_value(v: f64) -> String {
    match v.abs() {
        a if a >= 100.0 => format!("{v:.0}"),
        a if a >= 10.0 => format!("{v:.1}"),
        a if a >= 1.0 => format!("{v:.2}"),
        _ => format!("{v:.3}"),
    }
}

/// Writes the three figures into `dir`.
pub fn figures(cells: &[Cell], dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    bars(
        &dir.join("planning_time.png"),
        cells,
        "Planning time per run (mean, sd)",
        "s",
        &|c| c.time_mean_sd().map(|(m, _)| m),
        &|c| c.time_mean_sd().map(|(_, sd)| sd),
    )?;
    bars(
        &dir.join("planning_success.png"),
        cells,
        "Planning success ratio",
        "plans found / runs",
        &|c| (c.planned > 0).then(|| c.planning_ratio()),
        &|_| None,
    )?;
    bars(
        &dir.join("execution_success.png"),
        cells,
        "Execution success ratio",
        "goal reached / runs",
        &|c| (c.planned > 0).then(|| c.execution_ratio()),
        &|_| None,
    )?;
    Ok(())
}

pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let dirs = if args.dirs.is_empty() {
        let root = Path::new("out/bench");
        let mut found: Vec<PathBuf> = std::fs::read_dir(root)
            .with_context(|| {
                format!(
                    "{}: cannot read (run `orl bench` first, or name its folders)",
                    root.display()
                )
            })?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.join("summary.json").is_file())
            .collect();
        found.sort();
        found
    } else {
        args.dirs.clone()
    };
    anyhow::ensure!(!dirs.is_empty(), "no bench folder to report on");
    let cells = cells(&dirs)?;
    let figures_dir = args.figures.clone().unwrap_or_else(|| {
        args.out
            .parent()
            .unwrap_or(Path::new("."))
            .join("comparison")
    });
    figures(&cells, &figures_dir)?;
    // The figures are linked relative to the report.
    let relative = args
        .out
        .parent()
        .and_then(|p| figures_dir.strip_prefix(p).ok())
        .map_or(figures_dir.clone(), Path::to_path_buf);
    // The command as given, the note (printed below it) left out.
    let mut words = std::env::args().skip(1);
    let mut command = String::from("orl");
    while let Some(w) = words.next() {
        if w == "--note" {
            words.next();
            command += " --note …";
        } else if !w.starts_with("--note=") {
            command = command + " " + &w;
        }
    }
    let text = markdown(&cells, args.note.as_deref(), &relative, &command);
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("{}: cannot create", parent.display()))?;
    }
    std::fs::write(&args.out, &text)
        .with_context(|| format!("{}: cannot write", args.out.display()))?;
    println!("{text}");
    println!(
        "written: {} and the figures in {}",
        args.out.display(),
        figures_dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_command::outcome::{FailureCause, RunFailure, TimeSplit};

    fn report(
        problem: &str,
        method: Method,
        seed: u64,
        plan: Option<f64>,
        reached: bool,
    ) -> RunReport {
        let mut r = RunReport::new(problem, seed, "sim");
        r.method = method;
        r.time_limit_s = Some(150.0);
        r.first_plan_s = plan;
        r.planning_time_s = plan.map(|t| t + 0.5);
        if let Some(t) = plan {
            r.first_plan_split = Some(TimeSplit {
                search_s: 0.5 * t,
                streams_s: 0.5 * t,
                skill_streams_s: 0.1,
            });
            r.predicted_success = Some(0.8);
        }
        if !reached {
            r.failure = Some(RunFailure::new(
                if plan.is_some() {
                    FailureCause::GoalMissed
                } else {
                    FailureCause::NoPlan
                },
                "x",
            ));
        }
        r
    }

    fn bench(dir: &Path, reports: &[RunReport]) {
        std::fs::create_dir_all(dir).unwrap();
        for r in reports {
            let path = dir.join(format!("seed-{}.json", r.seed));
            std::fs::write(path, serde_json::to_string(r).unwrap()).unwrap();
        }
    }

    #[test]
    fn cells_count_plans_goals_and_times_per_problem_and_method_in_the_papers_order() {
        let root = std::env::temp_dir().join(format!("orl-bench-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        bench(
            &root.join("serving-orl"),
            &[
                report("serving", Method::Orl, 1, Some(1.0), true),
                report("serving", Method::Orl, 2, Some(3.0), false),
                report("serving", Method::Orl, 3, None, false),
            ],
        );
        bench(
            &root.join("retrieve-hb"),
            &[report("retrieve", Method::Hb, 1, None, false)],
        );
        let cells = cells(&[root.join("serving-orl"), root.join("retrieve-hb")]).unwrap();
        assert_eq!(cells.len(), 2);
        // Retrieve comes before serving, as in the paper.
        assert_eq!(
            (cells[0].problem.as_str(), cells[0].method),
            ("retrieve", Method::Hb)
        );
        let s = &cells[1];
        assert_eq!((s.runs, s.planned, s.reached), (3, 2, 1));
        assert!((s.planning_ratio() - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.execution_ratio() - 1.0 / 3.0).abs() < 1e-12);
        let (m, sd) = s.time_mean_sd().unwrap();
        assert!((m - 2.5).abs() < 1e-12 && (sd - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.time_quantile(0.95), Some(3.5));
        assert_eq!(s.first_plan_median(), Some(1.0));
        assert_eq!(s.split, Some([1.0, 1.0, 0.1]));
        assert_eq!(s.predicted, Some(0.8));
        assert_eq!(cells[0].time_mean_sd(), None);

        let text = markdown(
            &cells,
            Some("quick mode"),
            Path::new("comparison"),
            "orl bench report",
        );
        assert!(text.contains("| serving | 0.67 (2/3) |"), "{text}");
        assert!(text.contains("| retrieve | not run | no plan |"), "{text}");
        assert!(text.contains("quick mode"));
        figures(&cells, &root.join("figures")).unwrap();
        for f in [
            "planning_time.png",
            "planning_success.png",
            "execution_success.png",
        ] {
            let bytes = std::fs::read(root.join("figures").join(f)).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{f}");
        }
        // A folder with no report in it is refused, naming it.
        std::fs::create_dir_all(root.join("empty")).unwrap();
        let e = cells_err(&root.join("empty"));
        assert!(e.contains("empty") && e.contains("no run report"), "{e}");
        std::fs::remove_dir_all(&root).unwrap();
    }

    fn cells_err(dir: &Path) -> String {
        format!("{:#}", cells(&[dir.to_path_buf()]).unwrap_err())
    }
}
