//! Coverage and time on IPC instances, optionally beside Fast Downward.
//!
//! `cargo run --release -p orl-pddlstream --example ipc -- [--search NAME] [--time SECS]
//! [--fd "PYTHON DRIVER" [--fd-alias ALIAS]] PATH..`: each PATH is a problem file, a domain
//! folder (its problems beside its `domain.pddl`) or a folder of domain folders. Searches are
//! [`SearchConfig::from_name`]'s (default `lama-first`); the limit (default 60 s) bounds each
//! problem's search. Every plan is validated on the lifted domain and its reported cost
//! checked against the replayed one; a plan that fails either counts as unsolved and is
//! printed as `INVALID`. With `--fd`, Fast Downward (the `up-fast-downward` wheel's
//! `fast-downward.py`, run by the given interpreter) solves the same problem under the same
//! limit (`--overall-time-limit`, on CPU time; a plan it finds past the wall limit counts as
//! unsolved), default alias `lama-first`; `scripts/fast-downward` installs the wheel into a
//! folder of its own and prints the driver command (`--fd "$(scripts/fast-downward)"`).
//!
//! One line a problem (solved or why not, wall time for parse, grounding and search, expanded
//! states, plan cost), then per domain and in all: problems solved and the median wall time,
//! an unsolved problem counted at the limit.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use orl_pddlstream::ground::GroundTask;
use orl_pddlstream::pddl::{parse_domain, parse_problem};
use orl_pddlstream::search::{SearchConfig, SearchStatus, search};
use orl_pddlstream::validate::validate_plan;

/// One planner's result on one problem.
struct Run {
    solved: bool,
    seconds: f64,
    cost: Option<f64>,
    expanded: Option<usize>,
    note: String,
}

fn ours(problem: &Path, config: &SearchConfig) -> Run {
    let t0 = Instant::now();
    let fail = |note: String, expanded: Option<usize>| Run {
        solved: false,
        seconds: t0.elapsed().as_secs_f64(),
        cost: None,
        expanded,
        note,
    };
    let domain = problem.with_file_name("domain.pddl");
    let read = |p: &Path| std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()));
    let parsed = read(&domain).and_then(|dt| {
        let pt = read(problem)?;
        let d = parse_domain(&dt, &domain.display().to_string()).map_err(|e| e.to_string())?;
        let p = parse_problem(&pt, &problem.display().to_string()).map_err(|e| e.to_string())?;
        Ok((d, p))
    });
    let (d, p) = match parsed {
        Ok(dp) => dp,
        Err(e) => return fail(format!("LOAD {e}"), None),
    };
    let task = match GroundTask::from_pddl(&d, &p) {
        Ok(t) => t,
        Err(e) => return fail(format!("GROUND {e}"), None),
    };
    let t_ground = t0.elapsed().as_secs_f64();
    let out = search(&task, config);
    let expanded = Some(out.stats.expanded);
    let Some(plan) = out.plan.filter(|_| out.status == SearchStatus::Solved) else {
        return fail(format!("{:?}", out.status), expanded);
    };
    let seconds = t0.elapsed().as_secs_f64();
    let note = format!("ground {t_ground:.3}s, {} steps", plan.actions.len());
    match validate_plan(&d, &p, &task.plan_steps(&plan.actions)) {
        Err(e) => fail(format!("INVALID {e}"), expanded),
        Ok(cost) if (cost - plan.cost).abs() > 1e-9 => fail(
            format!("INVALID reported cost {} replays to {cost}", plan.cost),
            expanded,
        ),
        Ok(cost) => Run {
            solved: true,
            seconds,
            cost: Some(cost),
            expanded,
            note,
        },
    }
}

/// Fast Downward on `problem` in a scratch folder of its own (it writes `output.sas` and
/// `sas_plan` where it runs).
fn fast_downward(fd: &[String], alias: &str, problem: &Path, limit: f64) -> Run {
    let scratch = std::env::temp_dir().join(format!("orl-ipc-fd-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).expect("scratch folder");
    let domain = problem.with_file_name("domain.pddl");
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let t0 = Instant::now();
    let out = Command::new(&fd[0])
        .args(&fd[1..])
        .arg("--overall-time-limit")
        .arg(format!("{}s", limit.ceil() as u64))
        .args(["--alias", alias])
        .arg(abs(&domain))
        .arg(abs(problem))
        .current_dir(&scratch)
        .output();
    let seconds = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&scratch);
    let text = match out {
        Ok(o) => String::from_utf8_lossy(&o.stdout).into_owned(),
        Err(e) => {
            return Run {
                solved: false,
                seconds,
                cost: None,
                expanded: None,
                note: format!("cannot run {}: {e}", fd[0]),
            };
        }
    };
    // The search's own report: "Plan cost: N", "Expanded N state(s)." (the last of each).
    let last_number = |key: &str| {
        text.lines()
            .rev()
            .find_map(|l| l.split_once(key).map(|(_, r)| r.trim().to_string()))
            .and_then(|r| r.split_whitespace().next().map(str::to_string))
    };
    let cost = last_number("Plan cost:").and_then(|c| c.parse().ok());
    let expanded = last_number("] Expanded ").and_then(|c| c.parse().ok());
    let found = text.contains("Solution found.") && cost.is_some();
    // Its limit is on CPU time: on a loaded machine it can find a plan past the wall limit
    // that ours is held to, which counts as unsolved here too.
    let late = found && seconds > limit;
    Run {
        solved: found && !late,
        seconds,
        cost,
        expanded,
        note: if late {
            format!("fd past the limit ({seconds:.1} s wall)")
        } else {
            String::new()
        },
    }
}

/// The problems under `path`: the file itself, a domain folder's problems, or those of each
/// domain folder in it, in name order.
fn problems(path: &Path) -> Vec<PathBuf> {
    if path.is_file() {
        return vec![path.to_path_buf()];
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    if path.join("domain.pddl").is_file() {
        entries
            .into_iter()
            .filter(|p| {
                p.extension().is_some_and(|e| e == "pddl")
                    && p.file_name().is_some_and(|n| n != "domain.pddl")
            })
            .collect()
    } else {
        entries
            .into_iter()
            .filter(|p| p.is_dir())
            .flat_map(|p| problems(&p))
            .collect()
    }
}

fn median(mut xs: Vec<f64>) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

fn cell(r: &Run) -> String {
    let exp = r.expanded.map_or("-".to_string(), |e| e.to_string());
    match (r.solved, r.cost) {
        (true, Some(c)) => format!("solved {:>8.3}s {exp:>9} exp cost {c}", r.seconds),
        _ => format!("------ {:>8.3}s {exp:>9} exp", r.seconds),
    }
}

/// Solved count and median wall time, unsolved problems counted at the limit.
fn summary(runs: &[&Run], limit: f64) -> String {
    let solved = runs.iter().filter(|r| r.solved).count();
    let times = runs
        .iter()
        .map(|r| if r.solved { r.seconds } else { limit })
        .collect();
    format!(
        "{solved:>3}/{:<3} median {:>7.3}s",
        runs.len(),
        median(times)
    )
}

fn main() {
    let mut name = "lama-first".to_string();
    let mut limit = 60.0;
    let mut fd: Option<Vec<String>> = None;
    let mut alias = "lama-first".to_string();
    let mut paths = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |flag: &str| {
            args.next()
                .unwrap_or_else(|| panic!("{flag} needs a value"))
        };
        match a.as_str() {
            "--search" => name = value("--search"),
            "--time" => limit = value("--time").parse().expect("--time SECS"),
            "--fd" => fd = Some(value("--fd").split_whitespace().map(String::from).collect()),
            "--fd-alias" => alias = value("--fd-alias"),
            _ => paths.push(PathBuf::from(a)),
        }
    }
    let mut config = SearchConfig::from_name(&name).unwrap_or_else(|e| panic!("{e}"));
    config.max_time = Some(Duration::from_secs_f64(limit));
    let fd = fd.filter(|c| !c.is_empty());
    println!(
        "search {name}, limit {limit} s{}",
        fd.as_ref().map_or(String::new(), |c| format!(
            "; Fast Downward {alias} ({})",
            c.join(" ")
        ))
    );
    // (domain, ours, Fast Downward's)
    let mut results: Vec<(String, Run, Option<Run>)> = Vec::new();
    for problem in paths.iter().flat_map(|p| problems(p)) {
        let domain = problem
            .parent()
            .and_then(Path::file_name)
            .map_or(String::new(), |n| n.to_string_lossy().into_owned());
        let file = problem.file_name().expect("file").to_string_lossy();
        let r = ours(&problem, &config);
        let theirs = fd
            .as_ref()
            .map(|c| fast_downward(c, &alias, &problem, limit));
        let fd_cell = theirs
            .as_ref()
            .map_or(String::new(), |t| format!(" | fd {}", cell(t)));
        let fd_note = theirs.as_ref().map_or("", |t| t.note.as_str());
        println!(
            "{domain:<24} {file:<28} {}{fd_cell}  {} {fd_note}",
            cell(&r),
            r.note
        );
        results.push((domain, r, theirs));
    }
    println!();
    let mut domains: Vec<&str> = results.iter().map(|(d, _, _)| d.as_str()).collect();
    domains.dedup();
    let groups = domains
        .iter()
        .map(|&d| {
            (
                d.to_string(),
                results.iter().filter(|r| r.0 == d).collect::<Vec<_>>(),
            )
        })
        .chain(std::iter::once((
            "all".to_string(),
            results.iter().collect(),
        )));
    for (d, rs) in groups {
        let ours: Vec<&Run> = rs.iter().map(|r| &r.1).collect();
        let theirs: Vec<&Run> = rs.iter().filter_map(|r| r.2.as_ref()).collect();
        let fd_part = if theirs.is_empty() {
            String::new()
        } else {
            format!(" | fd {}", summary(&theirs, limit))
        };
        println!("{d:<24} {}{fd_part}", summary(&ours, limit));
    }
}
