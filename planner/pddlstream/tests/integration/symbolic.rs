//! Classic domains: plans are validated on the lifted domain; A* with h_max is optimal.

use orl_pddlstream::ground::GroundTask;
use orl_pddlstream::pddl::{Domain, Problem, parse_domain, parse_problem};
use orl_pddlstream::search::{SearchConfig, SearchStatus, search};
use orl_pddlstream::validate::validate_plan;

fn load(domain: &str, problem: &str) -> (Domain, Problem) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/domains/");
    let dpath = format!("{dir}{domain}/domain.pddl");
    let ppath = format!("{dir}{domain}/{problem}.pddl");
    let d = parse_domain(&std::fs::read_to_string(&dpath).unwrap(), &dpath).unwrap();
    let p = parse_problem(&std::fs::read_to_string(&ppath).unwrap(), &ppath).unwrap();
    (d, p)
}

/// Solves, validates, and returns the validated cost.
fn solve(domain: &str, problem: &str, config: &SearchConfig) -> f64 {
    let (d, p) = load(domain, problem);
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    let out = search(&task, config);
    assert_eq!(
        out.status,
        SearchStatus::Solved,
        "{domain}/{problem} with {config:?}"
    );
    let plan = out.plan.unwrap();
    let steps = task.plan_steps(&plan.actions);
    let cost = validate_plan(&d, &p, &steps)
        .unwrap_or_else(|e| panic!("{domain}/{problem}: {e}: {steps:?}"));
    assert!(
        (cost - plan.cost).abs() < 1e-9,
        "search cost {} vs validated {cost}",
        plan.cost
    );
    cost
}

const OPTIMA: &[(&str, &str, f64)] = &[
    ("blocks", "sussman", 6.0),
    ("blocks", "reverse4", 8.0),
    ("gripper", "balls2", 5.0),
    ("gripper", "balls3", 9.0),
    ("gripper", "balls4", 11.0),
    ("logistics", "packages1", 9.0),
    ("logistics", "packages2", 15.0),
    ("towers", "stack3", 2.0),
    ("towers", "unstack4", 4.0),
    ("travel", "diamond", 4.0),
];

#[test]
fn astar_with_hmax_is_optimal() {
    for &(d, p, opt) in OPTIMA {
        assert_eq!(solve(d, p, &SearchConfig::optimal()), opt, "{d}/{p}");
    }
}

#[test]
fn blind_uniform_cost_search_agrees_with_hmax() {
    for &(d, p, opt) in &OPTIMA[..4] {
        assert_eq!(
            solve(d, p, &SearchConfig::from_name("blind-astar").unwrap()),
            opt,
            "{d}/{p}"
        );
    }
}

#[test]
fn weighted_and_greedy_searches_find_valid_plans_close_to_optimal() {
    for name in [
        "ff-astar",
        "ff-wastar3",
        "ff-lazy-wastar3",
        "ff-gbfs",
        "ff-lazy-gbfs",
    ] {
        let cfg = SearchConfig::from_name(name).unwrap();
        for &(d, p, opt) in OPTIMA {
            let cost = solve(d, p, &cfg);
            assert!(
                cost >= opt,
                "{name} {d}/{p}: {cost} below the optimum {opt}"
            );
            assert!(
                cost <= 2.0 * opt + 2.0,
                "{name} {d}/{p}: cost {cost} far from {opt}"
            );
        }
    }
}

#[test]
fn larger_instances_solve_with_ff_wastar3() {
    let cfg = SearchConfig::ff_wastar(3.0);
    let g6 = solve("gripper", "balls6", &cfg);
    assert!((17.0..=25.0).contains(&g6), "gripper 6 balls cost {g6}");
    let s6 = solve("blocks", "shuffle6", &cfg);
    let s6_opt = solve("blocks", "shuffle6", &SearchConfig::optimal());
    assert!(
        s6 >= s6_opt && s6 <= 2.0 * s6_opt,
        "{s6} vs optimum {s6_opt}"
    );
}

#[test]
fn unsolvable_goal_is_reported() {
    let (d, mut p) = load("travel", "diamond");
    // Remove every road into d: unreachable, detected by relaxed reachability.
    p.init
        .retain(|f| !(f.predicate == "road" && f.args[1] == "d"));
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    assert_eq!(
        search(&task, &SearchConfig::ff_wastar(3.0)).status,
        SearchStatus::Unsolvable
    );
    // Reachable in the relaxation but not really: blocks with a contradictory goal.
    let (d, mut p) = load("blocks", "sussman");
    p.goal = orl_pddlstream::pddl::Formula::And(vec![
        orl_pddlstream::pddl::Formula::Atom(orl_pddlstream::pddl::Atom {
            predicate: "on".into(),
            args: vec![
                orl_pddlstream::pddl::Term::Const("a".into()),
                orl_pddlstream::pddl::Term::Const("b".into()),
            ],
        }),
        orl_pddlstream::pddl::Formula::Atom(orl_pddlstream::pddl::Atom {
            predicate: "on".into(),
            args: vec![
                orl_pddlstream::pddl::Term::Const("b".into()),
                orl_pddlstream::pddl::Term::Const("a".into()),
            ],
        }),
    ]);
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    assert_eq!(
        search(
            &task,
            &SearchConfig::ff_gbfs(orl_pddlstream::search::SearchAlgorithm::Eager)
        )
        .status,
        SearchStatus::Unsolvable
    );
}

#[test]
fn validator_rejects_bad_plans() {
    let (d, p) = load("blocks", "sussman");
    let s = |n: &str, a: &[&str]| {
        (
            n.to_string(),
            a.iter().map(|x| x.to_string()).collect::<Vec<_>>(),
        )
    };
    // b is not clear after stacking c on it... start: unstack c a is fine, stack a b needs holding a.
    assert!(validate_plan(&d, &p, &[s("stack", &["a", "b"])]).is_err());
    assert!(
        validate_plan(&d, &p, &[s("unstack", &["c", "a"]), s("put-down", &["c"])]).is_err(),
        "goal not reached"
    );
    assert!(validate_plan(&d, &p, &[s("fly", &["a"])]).is_err());
}

#[test]
fn existential_precondition_and_config_names() {
    let d = parse_domain(
        "(define (domain e) (:predicates (p ?x) (done))
           (:action finish :parameters () :precondition (and (exists (?x) (p ?x)) (not (done))) :effect (done)))",
        "e.pddl",
    )
    .unwrap();
    let p = parse_problem(
        "(define (problem e1) (:domain e) (:objects a b) (:init (p b)) (:goal (done)))",
        "e1.pddl",
    )
    .unwrap();
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    let out = search(&task, &SearchConfig::optimal());
    assert_eq!(out.plan.unwrap().actions.len(), 1);
    assert_eq!(
        SearchConfig::from_name("ff-wastar5").unwrap().weight,
        Some(5.0)
    );
    assert_eq!(
        SearchConfig::from_name("ff-lazy-wastar2")
            .unwrap()
            .algorithm,
        orl_pddlstream::search::SearchAlgorithm::Lazy
    );
    assert!(SearchConfig::from_name("ff-wastar0.5").is_err());
    assert!(SearchConfig::from_name("lama").is_err());
}

#[test]
fn unstratifiable_axioms_are_rejected() {
    let d = parse_domain(
        "(define (domain u) (:predicates (p) (q))
           (:derived (p) (not (p)))
           (:action a :parameters () :precondition (p) :effect (q)))",
        "u.pddl",
    )
    .unwrap();
    let p = parse_problem(
        "(define (problem u1) (:domain u) (:init) (:goal (q)))",
        "u1.pddl",
    )
    .unwrap();
    let err = GroundTask::from_pddl(&d, &p).unwrap_err();
    assert!(err.to_string().contains("stratified"), "{err}");
}

#[test]
fn ground_only_conditions_are_checked() {
    // `(not (= a a))` and a false static negation must block the action; `(= a a)` must not.
    let d = parse_domain(
        "(define (domain g) (:constants a) (:predicates (s) (t) (done) (other))
           (:action never :parameters () :precondition (not (= a a)) :effect (done))
           (:action blocked :parameters () :precondition (not (s)) :effect (done))
           (:action fine :parameters () :precondition (and (= a a) (not (t))) :effect (other)))",
        "g.pddl",
    )
    .unwrap();
    let p = parse_problem(
        "(define (problem g1) (:domain g) (:init (s)) (:goal (done)))",
        "g1.pddl",
    )
    .unwrap();
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    let names: Vec<&str> = task.actions.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, vec!["fine"]);
    assert_eq!(
        search(&task, &SearchConfig::optimal()).status,
        SearchStatus::Unsolvable
    );
}

#[test]
fn either_types_restrict_grounding_and_validation() {
    // truck < vehicle; cargo and fuel unrelated. `(either vehicle fuel)` admits trucks, vans,
    // fuel and an object declared (either van fuel), not cargo nor one declared (either van cargo).
    let d = parse_domain(
        "(define (domain ei) (:requirements :typing)
           (:types truck van - vehicle vehicle cargo fuel)
           (:constants depot - (either vehicle fuel))
           (:predicates (seen ?x - (either vehicle fuel)) (seen-vehicle ?v - vehicle))
           (:action look :parameters (?x - (EITHER fuel vehicle)) :precondition ()
              :effect (seen ?x))
           (:action look-vehicle :parameters (?v - vehicle) :precondition () :effect (seen-vehicle ?v)))",
        "ei.pddl",
    )
    .unwrap();
    assert_eq!(
        d.predicates[0].params[0].ty.as_deref(),
        Some("(either fuel vehicle)")
    );
    let p = parse_problem(
        "(define (problem ei1) (:domain ei)
           (:objects t1 - truck v1 - van c1 - cargo f1 - fuel
                     vf - (either van fuel) vc - (either van cargo) o1)
           (:init) (:goal (and (seen t1) (forall (?x - (either truck cargo)) (seen ?x)))))",
        "ei1.pddl",
    )
    .unwrap();
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    let labels = |name: &str| {
        let mut v: Vec<String> = (0..task.actions.len())
            .filter(|&a| task.actions[a].name == name)
            .map(|a| task.action_label(a))
            .collect();
        v.sort();
        v
    };
    assert_eq!(
        labels("look"),
        ["look depot", "look f1", "look t1", "look v1", "look vf"]
    );
    // `vf` may be fuel, so it is no vehicle; `depot` neither.
    assert_eq!(
        labels("look-vehicle"),
        ["look-vehicle t1", "look-vehicle v1"]
    );
    // The goal quantifies over (either truck cargo): c1 must be seen but cannot be.
    assert_eq!(
        search(&task, &SearchConfig::optimal()).status,
        SearchStatus::Unsolvable
    );
    let s = |a: &str| ("look".to_string(), vec![a.to_string()]);
    assert!(validate_plan(&d, &p, &[s("vf"), s("t1")]).is_err());
    let err = validate_plan(&d, &p, &[s("c1")]).unwrap_err();
    assert!(err.to_string().contains("`c1`"), "{err}");
    assert!(validate_plan(&d, &p, &[s("vc")]).is_err());
    // Without cargo in the union the goal is reachable, and the plan validates.
    let mut p2 = p.clone();
    p2.objects.retain(|o| o.name != "c1");
    let task = GroundTask::from_pddl(&d, &p2).unwrap();
    let plan = search(&task, &SearchConfig::optimal()).plan.unwrap();
    assert_eq!(task.plan_steps(&plan.actions), [s("t1")]);
    assert_eq!(validate_plan(&d, &p2, &[s("t1")]), Ok(1.0));
}

#[test]
fn either_is_refused_as_a_parent_type() {
    let e = parse_domain(
        "(define (domain ep)\n (:types a b\n c - (either a b)) (:predicates (p)))",
        "ep.pddl",
    )
    .unwrap_err();
    assert_eq!(e.line, 3);
    assert!(e.to_string().contains("ep.pddl:3"), "{e}");
}

#[test]
fn grounding_reaches_facts_that_need_several_new_facts_in_one_round() {
    // Edges appear by actions, paths by an axiom joining two paths: the fixpoint must find
    // bindings whose facts all came in the same round, or in different rounds.
    let d = parse_domain(
        "(define (domain chain) (:predicates (next ?x ?y) (edge ?x ?y) (path ?x ?y))
           (:derived (path ?x ?y)
             (or (edge ?x ?y) (exists (?z) (and (path ?x ?z) (path ?z ?y)))))
           (:action build :parameters (?x ?y) :precondition (next ?x ?y) :effect (edge ?x ?y)))",
        "chain.pddl",
    )
    .unwrap();
    let n = 9;
    let init: String = (0..n - 1)
        .map(|i| format!("(next n{i} n{})", i + 1))
        .collect();
    let objects: String = (0..n).map(|i| format!("n{i} ")).collect();
    let p = parse_problem(
        &format!(
            "(define (problem c1) (:domain chain) (:objects {objects}) (:init {init})
               (:goal (path n0 n{})))",
            n - 1
        ),
        "c1.pddl",
    )
    .unwrap();
    let task = GroundTask::from_pddl(&d, &p).unwrap();
    let paths = task.facts.iter().filter(|f| f.predicate == "path").count();
    assert_eq!(paths, n * (n - 1) / 2);
    let path_rules = task
        .axioms
        .iter()
        .filter(|a| task.facts[a.head].predicate == "path")
        .count();
    // One rule per edge, one per x < z < y.
    assert_eq!(path_rules, (n - 1) + n * (n - 1) * (n - 2) / 6);
    let out = search(
        &task,
        &SearchConfig::ff_gbfs(orl_pddlstream::search::SearchAlgorithm::Lazy),
    );
    assert_eq!(out.plan.unwrap().actions.len(), n - 1);
}
