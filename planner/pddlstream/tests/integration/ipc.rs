//! IPC instances copied into `domains/ipc/` (see its SOURCE.md): they load, ground, solve,
//! and every plan validates on the lifted domain with the cost the search reported.

use orl_pddlstream::ground::{AxiomEvaluator, GroundTask};
use orl_pddlstream::pddl::{Atom, Domain, Formula, Problem, Term, parse_domain, parse_problem};
use orl_pddlstream::search::{SearchConfig, SearchStatus, search};
use orl_pddlstream::validate::validate_plan;

fn load(domain: &str, problem: &str) -> (Domain, Problem) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/domains/ipc/");
    let dpath = format!("{dir}{domain}/domain.pddl");
    let ppath = format!("{dir}{domain}/{problem}.pddl");
    let d = parse_domain(&std::fs::read_to_string(&dpath).unwrap(), &dpath)
        .unwrap_or_else(|e| panic!("{e}"));
    let p = parse_problem(&std::fs::read_to_string(&ppath).unwrap(), &ppath)
        .unwrap_or_else(|e| panic!("{e}"));
    (d, p)
}

/// Solves with `config`, checks the plan on the lifted domain and returns its cost.
fn solve(domain: &str, problem: &str, config: &str) -> f64 {
    let (d, p) = load(domain, problem);
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    let out = search(&task, &SearchConfig::from_name(config).unwrap());
    assert_eq!(
        out.status,
        SearchStatus::Solved,
        "{domain}/{problem} {config}"
    );
    let plan = out.plan.unwrap();
    let steps = task.plan_steps(&plan.actions);
    let cost = validate_plan(&d, &p, &steps)
        .unwrap_or_else(|e| panic!("{domain}/{problem} {config}: {e}: {steps:?}"));
    assert!(
        (cost - plan.cost).abs() < 1e-9,
        "{domain}/{problem} {config}: reported cost {} but the plan costs {cost}",
        plan.cost
    );
    cost
}

#[test]
fn zenotravel_with_glued_variables_loads_and_solves() {
    // The domain writes `(aircraft?a)`; read as one symbol it was an undeclared predicate.
    let (d, _) = load("zenotravel", "p01");
    let refuel = d.actions.iter().find(|a| a.name == "refuel").unwrap();
    let Formula::And(parts) = &refuel.precondition else {
        panic!("{:?}", refuel.precondition)
    };
    let want = Formula::Atom(Atom {
        predicate: "aircraft".into(),
        args: vec![Term::Var("?a".into())],
    });
    assert!(parts.contains(&want), "{parts:?}");
    for p in ["p01", "p02"] {
        assert!(solve("zenotravel", p, "ff-lazy-gbfs") > 0.0);
    }
}

#[test]
fn adl_domains_solve_and_validate() {
    let cases = [
        ("airport-adl", "p01-airport1-p1"),
        ("assembly", "prob01"),
        ("caldera-sat18-adl", "p01"),
        ("citycar-sat14-adl", "p3-2-2-0-1"),
    ];
    for (d, p) in cases {
        let (dom, prob) = load(d, p);
        let task = GroundTask::from_pddl(&dom, &prob).unwrap();
        assert!(
            task.actions.iter().any(|a| !a.effects.is_empty()),
            "{d}/{p} grounds with conditional effects"
        );
        // CityCar with real costs: FF's relaxation needs a built road destroyed before its
        // name is built again (`(not (in_place ?r))`), and greedy search with it wanders for
        // longer than a test should take, as Fast Downward's lazy and eager GBFS with FF do
        // (neither solves p3-2-2-0-1 in 10 s); counting actions 1, lama-first solves it.
        let configs: &[&str] = if d == "citycar-sat14-adl" {
            &["lama-first"]
        } else {
            &["ff-lazy-gbfs", "ff-gbfs", "ff-wastar3", "lama-first"]
        };
        for config in configs {
            assert!(solve(d, p, config) > 0.0, "{d}/{p} {config}");
        }
    }
    // The largest: 14,000 conditional effects.
    assert!(solve("settlers-sat18-adl", "p01", "ff-lazy-gbfs") > 0.0);
}

/// The cost of `plan` replayed in the ground task, each step checked applicable and the
/// last state checked a goal state.
fn replay(task: &GroundTask, plan: &[usize]) -> f64 {
    let mut eval = AxiomEvaluator::new(task);
    let mut state = task.initial_state(&mut eval);
    let mut cost = 0.0;
    for (i, &a) in plan.iter().enumerate() {
        assert!(task.is_applicable(a, &state), "step {i} not applicable");
        state = task.successor(a, &state, &mut eval);
        cost += task.actions[a].cost;
    }
    assert!(task.is_goal(&state), "plan does not reach the goal");
    cost
}

#[test]
fn reported_plan_costs_are_the_replayed_costs() {
    // Searches reopen states (before greedy search stopped reopening, depot p04 and
    // assembly prob08 with lazy GBFS reported 43 for a 37 plan and 69 for 61, eager GBFS on
    // depot p05 156 for 148; weighted A* still reopens): the cost of every plan found must
    // be what replaying it costs.
    let mut cases: Vec<(&str, &str, &str)> = Vec::new();
    for p in ["p01", "p02", "p03", "p04"] {
        for c in [
            "ff-lazy-gbfs",
            "ff-lazy-wastar3",
            "ff-gbfs",
            "ff-wastar3",
            "lama-first",
        ] {
            cases.push(("depot", p, c));
        }
    }
    // The rest of the searches offered, where they finish quickly.
    for c in [
        "ff-astar",
        "hmax-astar",
        "blind-astar",
        "ff-lazy-wastar2",
        "ff-wastar5",
    ] {
        cases.push(("depot", "p01", c));
    }
    cases.push(("assembly", "prob08", "lama-first"));
    cases.push(("citycar-sat14-adl", "p3-2-2-0-1", "lama-first"));
    cases.push(("settlers-sat18-adl", "p01", "lama-first"));
    cases.push(("depot", "p05", "ff-lazy-wastar3"));
    cases.push(("depot", "p05", "ff-gbfs"));
    cases.push(("assembly", "prob08", "ff-lazy-gbfs"));
    cases.push(("assembly", "prob08", "ff-lazy-wastar3"));
    for (d, p, c) in cases {
        let (dom, prob) = load(d, p);
        let task = GroundTask::from_pddl(&dom, &prob).unwrap();
        let out = search(&task, &SearchConfig::from_name(c).unwrap());
        assert_eq!(out.status, SearchStatus::Solved, "{d}/{p} {c}");
        let plan = out.plan.unwrap();
        let replayed = replay(&task, &plan.actions);
        assert_eq!(plan.cost, replayed, "{d}/{p} {c}");
        let steps = task.plan_steps(&plan.actions);
        let valid =
            validate_plan(&dom, &prob, &steps).unwrap_or_else(|e| panic!("{d}/{p} {c}: {e}"));
        assert_eq!(valid, replayed, "{d}/{p} {c}");
    }
}

/// The first problem of each ADL domain of the whole IPC selection (the workspace's
/// `shared/ipc/`) solves within 60 s and validates. It is outside the repository, so
/// ignored: `ORL_IPC_DIR=.../shared/ipc cargo test -p orl-pddlstream --test integration --
/// ipc:: --ignored`.
#[test]
#[ignore]
fn adl_first_problems_of_the_ipc_selection_solve_within_a_minute() {
    let dir = std::env::var("ORL_IPC_DIR").expect("ORL_IPC_DIR names the IPC selection");
    let domains = [
        "airport-adl",
        "assembly",
        "caldera-sat18-adl",
        "citycar-sat14-adl",
        "settlers-sat18-adl",
    ];
    for name in domains {
        let folder = std::path::Path::new(&dir).join(name);
        let mut problems: Vec<_> = std::fs::read_dir(&folder)
            .unwrap_or_else(|e| panic!("{}: {e}", folder.display()))
            .map(|f| f.unwrap().path())
            .filter(|p| p.file_name().is_some_and(|n| n != "domain.pddl"))
            .collect();
        problems.sort();
        let read = |p: &std::path::Path| std::fs::read_to_string(p).unwrap();
        let dpath = folder.join("domain.pddl");
        let d = parse_domain(&read(&dpath), &dpath.display().to_string()).unwrap();
        let p = parse_problem(&read(&problems[0]), &problems[0].display().to_string()).unwrap();
        let start = std::time::Instant::now();
        let task = GroundTask::from_pddl(&d, &p).unwrap();
        let mut config = SearchConfig::from_name("ff-lazy-gbfs").unwrap();
        config.max_time = Some(std::time::Duration::from_secs(60));
        let out = search(&task, &config);
        assert_eq!(out.status, SearchStatus::Solved, "{name}");
        assert!(start.elapsed().as_secs_f64() < 60.0, "{name}");
        let plan = out.plan.unwrap();
        let cost = validate_plan(&d, &p, &task.plan_steps(&plan.actions))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(cost, plan.cost, "{name}");
    }
}

#[test]
fn ff_breaks_ties_among_achievers_as_fast_downward_does() {
    // visitall: every cell at distance d+1 has several achievers at distance d. Taking the
    // first to reach a fact in Fast Downward's exploration order (the last pushed among
    // equal costs) solves problem12 with lazy GBFS in about 21,000 expansions (Fast
    // Downward's own FF: 8,531); the lowest-numbered fact first left it unsolved after
    // 250,000.
    let (d, p) = load("visitall-sat11-strips", "problem12");
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    let mut config = SearchConfig::from_name("ff-lazy-gbfs").unwrap();
    config.max_expansions = Some(60_000);
    let out = search(&task, &config);
    assert_eq!(out.status, SearchStatus::Solved, "{:?}", out.stats);
    let plan = out.plan.unwrap();
    let cost = validate_plan(&d, &p, &task.plan_steps(&plan.actions)).unwrap();
    assert_eq!(cost, plan.cost);
}
