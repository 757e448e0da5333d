//! `orl pddl` run as its users run it: the built binary on shipped instances, its plan file
//! read back and validated on the lifted domain, and each way a run can end with its exit code.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use orl_pddlstream::pddl::{parse_domain, parse_problem};
use orl_pddlstream::validate::validate_plan;

fn domains() -> PathBuf {
    orl_test_support::workspace_root().join("planner/pddlstream/domains")
}

fn scratch(test: &str) -> PathBuf {
    orl_test_support::scratch(
        Path::new(env!("CARGO_TARGET_TMPDIR")),
        &format!("pddl-{test}"),
    )
}

struct Ended {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    took: Duration,
}

fn orl_pddl(args: &[&str]) -> Ended {
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_orl"))
        .arg("pddl")
        .args(args)
        .output()
        .expect("orl runs");
    Ended {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        took: t0.elapsed(),
    }
}

/// Reads an IPC plan file: its steps, and the cost and cost kind of its last line.
fn read_plan(path: &Path) -> (Vec<(String, Vec<String>)>, f64, String) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut steps = Vec::new();
    let mut cost = None;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("; cost = ") {
            let (n, kind) = rest.split_once(' ').expect("`; cost = N (kind)`");
            cost = Some((n.parse().unwrap(), kind.to_string()));
            continue;
        }
        let inner = line
            .strip_prefix('(')
            .and_then(|l| l.strip_suffix(')'))
            .unwrap_or_else(|| panic!("not a plan step: {line:?}"));
        let mut words = inner.split(' ').map(str::to_string);
        let name = words.next().unwrap();
        steps.push((name, words.collect()));
    }
    let (cost, kind) = cost.expect("a cost line");
    (steps, cost, kind)
}

/// Solves `domain`/`problem` with `search` and validates the plan file it wrote; returns
/// the plan's cost and its cost kind.
fn solve_and_validate(domain: &Path, problem: &Path, search: &str, test: &str) -> (f64, String) {
    let plan_file = scratch(test).join("sas_plan");
    let run = orl_pddl(&[
        domain.to_str().unwrap(),
        problem.to_str().unwrap(),
        "--search",
        search,
        "--plan-file",
        plan_file.to_str().unwrap(),
        "--time-limit",
        "60",
    ]);
    assert_eq!(run.code, Some(0), "{}{}", run.stdout, run.stderr);
    for part in ["grounded in", "expanded", "validated; written to"] {
        assert!(run.stdout.contains(part), "{}", run.stdout);
    }
    let (steps, cost, kind) = read_plan(&plan_file);
    let d = parse_domain(&std::fs::read_to_string(domain).unwrap(), "domain").unwrap();
    let p = parse_problem(&std::fs::read_to_string(problem).unwrap(), "problem").unwrap();
    let replayed = validate_plan(&d, &p, &steps).unwrap_or_else(|e| panic!("{e}: {steps:?}"));
    assert_eq!(replayed, cost, "the plan file's cost line");
    assert!(
        run.stdout
            .contains(&format!("plan: {} steps, cost {cost} {kind}", steps.len())),
        "{}",
        run.stdout
    );
    (cost, kind)
}

#[test]
fn shipped_instances_are_solved_and_their_plan_files_validate() {
    let ipc = domains().join("ipc");
    let (cost, kind) = solve_and_validate(
        &ipc.join("depot/domain.pddl"),
        &ipc.join("depot/p01.pddl"),
        "lama-first",
        "depot",
    );
    assert!(cost > 0.0);
    assert_eq!(kind, "(unit cost)");
    // Action costs: an ADL domain with `total-cost`, and a small one solved optimally.
    let (_, kind) = solve_and_validate(
        &ipc.join("citycar-sat14-adl/domain.pddl"),
        &ipc.join("citycar-sat14-adl/p3-2-2-0-1.pddl"),
        "lama-first",
        "citycar",
    );
    assert_eq!(kind, "(general cost)");
    let travel = domains().join("travel");
    let (cost, _) = solve_and_validate(
        &travel.join("domain.pddl"),
        &travel.join("diamond.pddl"),
        "hmax-astar",
        "travel",
    );
    assert_eq!(cost, 4.0, "diamond's cheapest route");
}

/// Blind A* on depot p05 runs for minutes, its memory growing by about 100 MB a second.
fn hard_instance() -> [String; 2] {
    let depot = domains().join("ipc/depot");
    ["domain.pddl", "p05.pddl"].map(|f| depot.join(f).display().to_string())
}

#[test]
fn the_time_limit_ends_the_search_with_code_23_and_no_plan() {
    let plan_file = scratch("time").join("sas_plan");
    std::fs::write(&plan_file, "(stale)\n; cost = 1 (unit cost)\n").unwrap();
    let [d, p] = hard_instance();
    let run = orl_pddl(&[
        &d,
        &p,
        "--search",
        "blind-astar",
        "--time-limit",
        "0.5",
        "--plan-file",
        plan_file.to_str().unwrap(),
    ]);
    assert_eq!(run.code, Some(23), "{}{}", run.stdout, run.stderr);
    assert!(
        run.stderr
            .contains("out of time: --time-limit 0.5 s reached while searching"),
        "{}",
        run.stderr
    );
    assert!(run.took < Duration::from_secs(10), "took {:?}", run.took);
    assert!(!plan_file.exists(), "an earlier run's plan was left behind");
}

#[test]
fn the_memory_limit_ends_the_search_with_code_22() {
    let [d, p] = hard_instance();
    let plan_file = scratch("memory").join("sas_plan");
    let run = orl_pddl(&[
        &d,
        &p,
        "--search",
        "blind-astar",
        "--memory-limit",
        "100",
        "--time-limit",
        "60",
        "--plan-file",
        plan_file.to_str().unwrap(),
    ]);
    assert_eq!(run.code, Some(22), "{}{}", run.stdout, run.stderr);
    assert!(
        run.stderr
            .contains("out of memory: --memory-limit 100 MB reached while searching"),
        "{}",
        run.stderr
    );
    assert!(!plan_file.exists());
}

#[test]
fn an_unsolvable_problem_ends_with_code_11() {
    let dir = scratch("unsolvable");
    let domain = dir.join("domain.pddl");
    let problem = dir.join("problem.pddl");
    // `flip` trades `a` for `b`: the goal of both is relaxed-reachable, so the search has to
    // exhaust the two states to prove it unsolvable.
    std::fs::write(
        &domain,
        "(define (domain swap) (:predicates (a) (b))\n\
         (:action flip :parameters () :precondition (a) :effect (and (b) (not (a)))))\n",
    )
    .unwrap();
    std::fs::write(
        &problem,
        "(define (problem both) (:domain swap) (:init (a)) (:goal (and (a) (b))))\n",
    )
    .unwrap();
    let plan_file = dir.join("sas_plan");
    let run = orl_pddl(&[
        domain.to_str().unwrap(),
        problem.to_str().unwrap(),
        "--plan-file",
        plan_file.to_str().unwrap(),
    ]);
    assert_eq!(run.code, Some(11), "{}{}", run.stdout, run.stderr);
    assert!(run.stderr.contains("unsolvable"), "{}", run.stderr);
    assert!(!plan_file.exists());
}

#[test]
fn bad_files_are_refused_with_code_2_naming_file_line_and_form() {
    let dir = scratch("bad");
    let [d, p] = hard_instance();
    let missing = dir.join("no-such.pddl");
    let run = orl_pddl(&[&d, missing.to_str().unwrap()]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.stderr
            .contains(&format!("{}: cannot read", missing.display())),
        "{}",
        run.stderr
    );
    let durative = dir.join("durative.pddl");
    std::fs::write(
        &durative,
        "(define (domain d)\n  (:predicates (p))\n  (:durative-action a :parameters ()\n    :duration (= ?duration 1)))\n",
    )
    .unwrap();
    let run = orl_pddl(&[durative.to_str().unwrap(), &p]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.stderr.contains(&format!(
            "{}:3: unknown domain section in `(:durative-action a",
            durative.display()
        )),
        "{}",
        run.stderr
    );
    let unclosed = dir.join("unclosed.pddl");
    std::fs::write(&unclosed, "(define (problem q) (:domain d)\n  (:init (p)\n").unwrap();
    let run = orl_pddl(&[&d, unclosed.to_str().unwrap()]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.stderr.contains(&format!("{}:", unclosed.display()))
            && run.stderr.contains("unclosed parenthesis"),
        "{}",
        run.stderr
    );
    let run = orl_pddl(&[&d, &p, "--search", "best-guess"]);
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(
        run.stderr
            .contains("unknown planner configuration `best-guess`"),
        "{}",
        run.stderr
    );
}
