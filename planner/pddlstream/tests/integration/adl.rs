//! Conditional and universal effects: grounding, successor states, heuristics, search and
//! validation agree on their semantics (conditions read before the action, deletes before
//! adds, quantified variables ranging over their type).

use orl_pddlstream::ground::{AxiomEvaluator, GroundTask};
use orl_pddlstream::pddl::{Domain, Problem, parse_domain, parse_problem};
use orl_pddlstream::search::{HeuristicKind, RelaxedHeuristic, SearchConfig, SearchStatus, search};
use orl_pddlstream::validate::validate_plan;

fn task(domain: &str, problem: &str) -> (Domain, Problem, GroundTask) {
    let d = parse_domain(domain, "d.pddl").unwrap_or_else(|e| panic!("{e}"));
    let p = parse_problem(problem, "p.pddl").unwrap_or_else(|e| panic!("{e}"));
    let t = GroundTask::from_pddl(&d, &p).unwrap();
    (d, p, t)
}

/// Solves with `config`, validates, and returns the plan as labels.
fn solve(d: &Domain, p: &Problem, t: &GroundTask, config: &str) -> Vec<String> {
    let out = search(t, &SearchConfig::from_name(config).unwrap());
    assert_eq!(out.status, SearchStatus::Solved, "{config}");
    let plan = out.plan.unwrap();
    let cost = validate_plan(d, p, &t.plan_steps(&plan.actions))
        .unwrap_or_else(|e| panic!("{config}: {e}"));
    assert_eq!(cost, plan.cost, "{config}");
    plan.actions.iter().map(|&a| t.action_label(a)).collect()
}

fn fact(t: &GroundTask, pred: &str, args: &[&str]) -> usize {
    t.fact_index[&orl_pddlstream::pddl::GroundAtom {
        predicate: pred.into(),
        args: args.iter().map(|a| a.to_string()).collect(),
    }]
}

fn action(t: &GroundTask, label: &str) -> usize {
    (0..t.actions.len())
        .find(|&a| t.action_label(a) == label)
        .unwrap_or_else(|| panic!("no action {label}"))
}

const BRIEFCASE: &str = "(define (domain briefcase) (:requirements :adl)
  (:types loc obj)
  (:predicates (at-b ?l - loc) (at ?o - obj ?l - loc) (in ?o - obj))
  (:action move :parameters (?from ?to - loc)
    :precondition (and (at-b ?from) (not (= ?from ?to)))
    :effect (and (at-b ?to) (not (at-b ?from))
      (forall (?o - obj) (when (in ?o) (and (at ?o ?to) (not (at ?o ?from)))))))
  (:action put-in :parameters (?o - obj ?l - loc)
    :precondition (and (at ?o ?l) (at-b ?l) (not (in ?o))) :effect (in ?o))
  (:action take-out :parameters (?o - obj) :precondition (in ?o) :effect (not (in ?o))))";

const BRIEFCASE_P: &str = "(define (problem b1) (:domain briefcase)
  (:objects home office - loc d1 d2 - obj)
  (:init (at-b home) (at d1 home) (at d2 home))
  (:goal (and (at d1 office) (at d2 office) (at-b home)
              (forall (?o - obj) (not (in ?o))))))";

#[test]
fn universal_conditional_effects_carry_what_is_inside() {
    let (d, p, t) = task(BRIEFCASE, BRIEFCASE_P);
    let mv = action(&t, "move home office");
    // One conditional effect per object, nothing unconditional about the objects.
    assert_eq!(t.actions[mv].effects.len(), 2);
    let mut eval = AxiomEvaluator::new(&t);
    let s0 = t.initial_state(&mut eval);
    let s1 = t.successor(action(&t, "put-in d1 home"), &s0, &mut eval);
    let s2 = t.successor(mv, &s1, &mut eval);
    assert!(s2.contains(fact(&t, "at", &["d1", "office"])));
    assert!(!s2.contains(fact(&t, "at", &["d1", "home"])));
    assert!(
        s2.contains(fact(&t, "at", &["d2", "home"])),
        "d2 stays home"
    );
    for config in ["hmax-astar", "blind-astar"] {
        assert_eq!(solve(&d, &p, &t, config).len(), 6, "{config}");
    }
    for config in ["ff-astar", "ff-wastar3", "ff-gbfs", "ff-lazy-gbfs"] {
        let plan = solve(&d, &p, &t, config);
        assert!((6..=10).contains(&plan.len()), "{config}: {plan:?}");
    }
    // Moving without putting in leaves the documents behind.
    let s = |n: &str, a: &[&str]| (n.to_string(), a.iter().map(|x| x.to_string()).collect());
    let bad = [
        s("move", &["home", "office"]),
        s("move", &["office", "home"]),
    ];
    assert!(validate_plan(&d, &p, &bad).is_err());
}

#[test]
fn effect_conditions_are_read_before_the_action_and_adds_win() {
    let (d, p, t) = task(
        "(define (domain toggle)
           (:predicates (on) (c0) (c1) (c2) (keep) (q) (done))
           (:action flip :parameters ()
             :effect (and (when (on) (not (on))) (when (not (on)) (on))
                          (when (c0) (and (not (c0)) (c1)))
                          (when (c1) (and (not (c1)) (c2)))))
           (:action refresh :parameters () :precondition (c2)
             :effect (and (not (keep)) (when (q) (keep)) (done))))",
        "(define (problem t1) (:domain toggle) (:init (c0) (keep) (q))
           (:goal (and (c2) (not (on)) (keep) (done))))",
    );
    let mut eval = AxiomEvaluator::new(&t);
    let flip = action(&t, "flip");
    let s0 = t.initial_state(&mut eval);
    let s1 = t.successor(flip, &s0, &mut eval);
    // Read in the state before: c0 moves to c1 only, and `on` toggles once.
    assert!(s1.contains(fact(&t, "on", &[])));
    assert!(s1.contains(fact(&t, "c1", &[])));
    assert!(!s1.contains(fact(&t, "c2", &[])) && !s1.contains(fact(&t, "c0", &[])));
    let s2 = t.successor(flip, &s1, &mut eval);
    assert!(!s2.contains(fact(&t, "on", &[])));
    assert!(s2.contains(fact(&t, "c2", &[])));
    // Deleted and conditionally added: the add wins.
    let s3 = t.successor(action(&t, "refresh"), &s2, &mut eval);
    assert!(s3.contains(fact(&t, "keep", &[])));
    assert!(t.is_goal(&s3));
    assert_eq!(solve(&d, &p, &t, "hmax-astar"), ["flip", "flip", "refresh"]);
    assert_eq!(solve(&d, &p, &t, "ff-lazy-gbfs").len(), 3);
}

#[test]
fn shadowing_forall_variables_and_existential_conditions() {
    let (d, p, t) = task(
        "(define (domain sh) (:predicates (p ?x) (q ?x) (r ?x) (s) (go))
           (:action a :parameters (?x) :precondition (go)
             :effect (and (p ?x) (not (go)) (forall (?x) (q ?x))
                          (when (exists (?y) (r ?y)) (s)))))",
        "(define (problem sh1) (:domain sh) (:objects a b c) (:init (go) (r c))
           (:goal (and (p a) (q b) (q c) (s))))",
    );
    let plan = solve(&d, &p, &t, "hmax-astar");
    assert_eq!(plan, ["a a"]);
    let a = &t.actions[action(&t, "a a")];
    // `(r c)` is static, so the existential condition holds and its effect is unconditional.
    assert!(a.effects.is_empty());
    assert_eq!(a.add.len(), 5, "p a, q a, q b, q c, s");
}

#[test]
fn relaxed_heuristics_count_each_action_once_and_see_universal_conditions() {
    let (_, _, t) = task(
        "(define (domain h) (:types o) (:predicates (x) (y) (g1) (g2) (done ?o - o))
           (:action both :parameters () :effect (and (when (x) (g1)) (when (y) (g2))))
           (:action finish :parameters (?o - o) :precondition (and (g1) (g2)) :effect (done ?o)))",
        "(define (problem h1) (:domain h) (:objects o1 o2 o3 - o) (:init (x) (y))
           (:goal (forall (?o - o) (done ?o))))",
    );
    let mut eval = AxiomEvaluator::new(&t);
    let s0 = t.initial_state(&mut eval);
    let h = |kind| RelaxedHeuristic::new(&t, kind).evaluate(&t, &s0);
    // FF: `both` once for g1 and g2, then three `finish`. h_add counts `both` per effect
    // and per finish; h_max the longest chain. The forall goal is no longer free.
    let ff = h(HeuristicKind::Ff);
    assert_eq!(ff.h, 4.0);
    assert_eq!(ff.preferred, [action(&t, "both")]);
    assert_eq!(h(HeuristicKind::Add).h, 3.0 * 3.0);
    assert_eq!(h(HeuristicKind::Max).h, 2.0);
}

/// A grounding given a deadline that has passed gives up with `Deadline` instead of running
/// on (the planner's time limit reaches into grounding); without one it completes.
#[test]
fn grounding_stops_at_its_deadline() {
    use orl_pddlstream::ground::{FunctionValues, GroundError, TaskInput, ground, normalize};
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/domains/ipc/caldera-sat18-adl");
    let (d, p, _) = task(
        &std::fs::read_to_string(format!("{dir}/domain.pddl")).unwrap(),
        &std::fs::read_to_string(format!("{dir}/p01.pddl")).unwrap(),
    );
    let normal = normalize(&d, &p.goal);
    let mut objects = d.constants.clone();
    objects.extend(p.objects.iter().cloned());
    let values: FunctionValues = p.function_values.iter().cloned().collect();
    let input = |deadline| TaskInput {
        objects: &objects,
        init: &p.init,
        function_values: &values,
        keep: &[],
        deadline,
    };
    let passed = std::time::Instant::now();
    assert!(matches!(
        ground(&normal, &input(Some(passed))),
        Err(GroundError::Deadline)
    ));
    assert!(ground(&normal, &input(None)).is_ok());
}

#[test]
fn negative_conditions_on_basic_facts_are_reached_by_deletes() {
    // One token: making a or b needs it free. With the token taken, the relaxation must free
    // it first (as Fast Downward's value "not used"); dropping the condition made both free.
    // An action whose only effect is decided false at grounding changes nothing: left out.
    let (_, _, t) = task(
        "(define (domain tok) (:predicates (used) (a) (b) (never))
           (:action mk-a :parameters () :precondition (not (used)) :effect (and (a) (used)))
           (:action mk-b :parameters () :precondition (not (used)) :effect (and (b) (used)))
           (:action free :parameters () :precondition (used) :effect (not (used)))
           (:action idle :parameters () :effect (when (never) (a))))",
        "(define (problem tok1) (:domain tok) (:init (used)) (:goal (and (a) (b))))",
    );
    assert!(t.actions.iter().all(|a| a.name != "idle"));
    let mut eval = AxiomEvaluator::new(&t);
    let s0 = t.initial_state(&mut eval);
    let h = |kind| RelaxedHeuristic::new(&t, kind).evaluate(&t, &s0);
    let ff = h(HeuristicKind::Ff);
    assert_eq!(ff.h, 3.0, "free, mk-a, mk-b");
    assert_eq!(ff.preferred, [action(&t, "free")]);
    assert_eq!(h(HeuristicKind::Max).h, 2.0);
    let free = t.successor(action(&t, "free"), &s0, &mut eval);
    assert_eq!(
        RelaxedHeuristic::new(&t, HeuristicKind::Ff)
            .evaluate(&t, &free)
            .h,
        2.0
    );
}
