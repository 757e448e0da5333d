//! Landmarks: every landmark found is true in some state of every plan, the expected ones
//! are found with their greedy-necessary orderings, and LAMA's search (`lama-first`) solves
//! what FF alone struggles with.

use fixedbitset::FixedBitSet;
use orl_pddlstream::ground::{AxiomEvaluator, GroundTask};
use orl_pddlstream::pddl::{parse_domain, parse_problem};
use orl_pddlstream::search::{
    HeuristicKind, LandmarkGraph, RelaxedHeuristic, SearchConfig, SearchStatus, search,
};
use orl_pddlstream::validate::validate_plan;

fn task(
    path: &str,
    problem: &str,
) -> (
    GroundTask,
    orl_pddlstream::pddl::Domain,
    orl_pddlstream::pddl::Problem,
) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/domains/");
    let dpath = format!("{dir}{path}/domain.pddl");
    let ppath = format!("{dir}{path}/{problem}.pddl");
    let d = parse_domain(&std::fs::read_to_string(&dpath).unwrap(), &dpath).unwrap();
    let p = parse_problem(&std::fs::read_to_string(&ppath).unwrap(), &ppath).unwrap();
    (GroundTask::from_pddl(&d, &p).unwrap(), d, p)
}

fn graph(t: &GroundTask) -> LandmarkGraph {
    LandmarkGraph::new(t, &RelaxedHeuristic::new(t, HeuristicKind::Ff), true)
}

fn fact(t: &GroundTask, i: usize) -> String {
    let f = &t.facts[i];
    format!("({} {})", f.predicate, f.args.join(" "))
}

/// The states a plan passes through, the initial one included.
fn trajectory(t: &GroundTask, plan: &[usize]) -> Vec<FixedBitSet> {
    let mut eval = AxiomEvaluator::new(t);
    let mut states = vec![t.initial_state(&mut eval)];
    for &a in plan {
        let next = t.successor(a, states.last().unwrap(), &mut eval);
        states.push(next);
    }
    states
}

#[test]
fn sussman_landmarks_and_orderings() {
    let (t, _, _) = task("blocks", "sussman");
    let g = graph(&t);
    let names: Vec<String> = g.facts.iter().map(|&f| fact(&t, f)).collect();
    for want in [
        "(on a b)",
        "(on b c)",
        "(holding a)",
        "(holding b)",
        "(clear a)",
    ] {
        assert!(names.contains(&want.to_string()), "{want} in {names:?}");
    }
    let at = |n: &str| names.iter().position(|m| m == n).unwrap();
    // stack a b is the only achiever of (on a b) and needs (holding a).
    assert!(g.gn_children[at("(holding a)")].contains(&at("(on a b)")));
    assert!(g.is_goal[at("(on a b)")] && !g.is_goal[at("(holding a)")]);
    // Nothing but a goal fact is ordered before a fact it does not precede.
    assert!(!g.gn_children[at("(on a b)")].contains(&at("(holding a)")));
}

#[test]
fn every_landmark_is_true_somewhere_on_every_plan() {
    let cases = [
        ("blocks", "sussman"),
        ("blocks", "reverse4"),
        ("logistics", "packages2"),
        ("gripper", "balls4"),
        ("ipc/depot", "p03"),
        ("ipc/assembly", "prob01"),
        ("ipc/airport-adl", "p01-airport1-p1"),
    ];
    for (d, p) in cases {
        let (t, _, _) = task(d, p);
        let g = graph(&t);
        assert!(!g.is_empty(), "{d}/{p}");
        for config in ["ff-lazy-gbfs", "ff-wastar3", "lama-first"] {
            let out = search(&t, &SearchConfig::from_name(config).unwrap());
            assert_eq!(out.status, SearchStatus::Solved, "{d}/{p} {config}");
            let states = trajectory(&t, &out.plan.unwrap().actions);
            for &f in &g.facts {
                assert!(
                    states.iter().any(|s| s.contains(f)),
                    "{d}/{p} {config}: landmark {} never true",
                    fact(&t, f)
                );
            }
        }
    }
}

#[test]
fn landmark_count_is_zero_at_the_goal_and_counts_open_landmarks() {
    let (t, _, _) = task("blocks", "sussman");
    let g = graph(&t);
    let out = search(&t, &SearchConfig::optimal());
    let states = trajectory(&t, &out.plan.unwrap().actions);
    let mut reached = g.reached(None, &states[0]);
    let initially_true = g.facts.iter().filter(|&&f| states[0].contains(f)).count();
    // At the start every landmark not true is still to be reached (none is needed again yet).
    assert_eq!(
        g.count(&reached, &states[0]),
        (g.len() - initially_true) as f64
    );
    for s in &states[1..] {
        reached = g.reached(Some(&reached), s);
    }
    assert_eq!(g.count(&reached, states.last().unwrap()), 0.0);
}

#[test]
fn lama_first_solves_visitall_quickly() {
    // visitall problem12: lazy GBFS with FF needs about 21,000 expansions; with the landmark
    // count beside it (every unvisited cell is a landmark) 374, as Fast Downward's
    // lama-first (399).
    let (t, d, p) = task("ipc/visitall-sat11-strips", "problem12");
    let mut config = SearchConfig::from_name("lama-first").unwrap();
    config.max_expansions = Some(2_000);
    let out = search(&t, &config);
    assert_eq!(out.status, SearchStatus::Solved, "{:?}", out.stats);
    let plan = out.plan.unwrap();
    let cost = validate_plan(&d, &p, &t.plan_steps(&plan.actions)).unwrap();
    assert_eq!(cost, plan.cost);
}

#[test]
fn a_goal_landmark_needed_again_counts_its_cheapest_achiever() {
    // (at-a) holds at the start and is a goal: after go-b it is needed again. It has no first
    // achiever (it was never to be reached), so with real costs it counts go-a's 5.
    let d = parse_domain(
        "(define (domain ab) (:requirements :action-costs)
           (:predicates (at-a) (at-b) (seen-b)) (:functions (total-cost))
           (:action go-b :parameters () :precondition (at-a)
             :effect (and (at-b) (seen-b) (not (at-a)) (increase (total-cost) 2)))
           (:action go-a :parameters () :precondition (at-b)
             :effect (and (at-a) (not (at-b)) (increase (total-cost) 5))))",
        "ab.pddl",
    )
    .unwrap();
    let p = parse_problem(
        "(define (problem ab1) (:domain ab) (:init (at-a) (= (total-cost) 0))
           (:goal (and (at-a) (seen-b))) (:metric minimize (total-cost)))",
        "ab1.pddl",
    )
    .unwrap();
    let t = GroundTask::from_pddl(&d, &p).unwrap();
    let go_b = (0..t.actions.len())
        .find(|&a| t.actions[a].name == "go-b")
        .unwrap();
    let mut eval = AxiomEvaluator::new(&t);
    let s0 = t.initial_state(&mut eval);
    let s1 = t.successor(go_b, &s0, &mut eval);
    for (unit, want) in [(false, 5.0), (true, 1.0)] {
        let g = LandmarkGraph::new(&t, &RelaxedHeuristic::new(&t, HeuristicKind::Ff), unit);
        let r1 = g.reached(Some(&g.reached(None, &s0)), &s1);
        assert_eq!(g.count(&r1, &s1), want, "unit costs {unit}");
    }
}
