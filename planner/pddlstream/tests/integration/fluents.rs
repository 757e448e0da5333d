//! Streams that read the state (`:fluents`): a route is planned among the blocks where
//! they stand in the state the plan drives it in; a route refused there gives way to
//! another plan, and a fluent stream is refused by the incremental algorithm or where its
//! declaration and implementation disagree.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use orl_pddlstream::stream::{
    AdaptiveOptions, Fact, FluentStream, IncrementalOptions, PlanStatus, SetupError, StreamMap,
    StreamProblem, StreamResult, Value, solve_adaptive, solve_incremental,
};

/// A corridor of spots s0..s3 with a block b on s2 and the robot on s0. `drive` follows a
/// route, which exists where no block stands strictly between its ends in the state the
/// plan drives it in; `hop` goes from s1 to s3 without one; in the second domain the robot
/// drives only once the block is lifted.
const DOMAIN: &str = "(define (domain corridor)
  (:requirements :strips :negative-preconditions)
  (:predicates (Spot ?s) (Block ?b) (At ?b ?s) (Lifted) (Robot ?s) (Hop ?a ?b)
               (Route ?a ?r ?b))
  (:action drive :parameters (?a ?b ?r)
    :precondition (and (Route ?a ?r ?b) (Robot ?a))
    :effect (and (Robot ?b) (not (Robot ?a))))
  (:action hop :parameters (?a ?b)
    :precondition (and (Hop ?a ?b) (Robot ?a))
    :effect (and (Robot ?b) (not (Robot ?a))))
  (:action lift :parameters (?x ?s)
    :precondition (and (Block ?x) (At ?x ?s))
    :effect (and (Lifted) (not (At ?x ?s)))))";

const STREAMS: &str = "(define (stream corridor)
  (:stream route :inputs (?a ?b) :domain (and (Spot ?a) (Spot ?b))
    :fluents (At) :outputs (?r) :certified (Route ?a ?r ?b)))";

fn spot(v: &Value) -> i64 {
    v.as_name().unwrap()[1..].parse().unwrap()
}

type Calls = Arc<Mutex<Vec<(String, Vec<String>)>>>;

/// The corridor problem on `domain`, its route stream recording each call's ends and
/// fluent facts.
fn corridor(domain: &str, calls: Calls) -> (StreamProblem, StreamMap) {
    let mut init: Vec<Fact> = (0..4)
        .map(|i| Fact::new("Spot", [Value::name(&format!("s{i}"))]))
        .collect();
    init.push(Fact::new("Block", [Value::name("b")]));
    init.push(Fact::new("At", [Value::name("b"), Value::name("s2")]));
    init.push(Fact::new("Robot", [Value::name("s0")]));
    init.push(Fact::new("Hop", [Value::name("s1"), Value::name("s3")]));
    let problem = StreamProblem::parse(domain, "corridor.pddl", STREAMS, "corridor-stream.pddl")
        .unwrap()
        .with_init(init)
        .with_goal_text("(Robot s3)")
        .unwrap();
    let map = StreamMap::new().stream(
        "route",
        FluentStream(move |inputs: &[Value], fluents: &[Fact]| {
            let (a, b) = (spot(&inputs[0]), spot(&inputs[1]));
            calls.lock().unwrap().push((
                format!("s{a} s{b}"),
                fluents.iter().map(|f| f.to_string()).collect(),
            ));
            let blocked = fluents
                .iter()
                .filter(|f| f.predicate == "at")
                .any(|f| spot(&f.args[1]) > a.min(b) && spot(&f.args[1]) < a.max(b));
            if blocked {
                StreamResult::exhausted()
            } else {
                StreamResult::last(vec![vec![Value::Int(10 * a + b)]])
            }
        }),
    );
    (problem, map)
}

fn solve(problem: &StreamProblem, map: &mut StreamMap) -> Vec<String> {
    let opts = AdaptiveOptions {
        max_time: Duration::from_secs(10),
        initial_complexity: 0,
        ..AdaptiveOptions::default()
    };
    let out = solve_adaptive(problem, map, &opts).unwrap();
    assert_eq!(out.status, PlanStatus::Solved, "{:?}", out.stats);
    out.solution
        .unwrap()
        .actions
        .iter()
        .map(|a| a.to_string())
        .collect()
}

#[test]
fn a_route_blocked_in_its_state_gives_way_to_another_plan() {
    let calls = Calls::default();
    let (problem, mut map) = corridor(DOMAIN, calls.clone());
    let plan = solve(&problem, &mut map);
    // Straight from s0 to s3 passes the block: the stream, given the state with the block
    // on s2, refuses, and the plan gets there another way, without lifting it.
    assert!(!plan.contains(&"(drive s0 s3 3)".to_string()), "{plan:?}");
    assert!(!plan.iter().any(|a| a.starts_with("(lift")), "{plan:?}");
    let calls = calls.lock().unwrap();
    let block = vec!["(at b s2)".to_string()];
    assert!(
        calls.contains(&("s0 s3".into(), block.clone())),
        "{calls:?}"
    );
    assert!(calls.iter().all(|(_, f)| *f == block), "{calls:?}");
}

#[test]
fn a_route_is_planned_in_the_state_after_the_actions_before_it() {
    let domain = DOMAIN.replace(
        ":precondition (and (Route ?a ?r ?b) (Robot ?a))",
        ":precondition (and (Route ?a ?r ?b) (Robot ?a) (Lifted))",
    );
    let calls = Calls::default();
    let (problem, mut map) = corridor(&domain, calls.clone());
    let plan = solve(&problem, &mut map);
    assert!(plan.contains(&"(lift b s2)".to_string()), "{plan:?}");
    // Every route was asked for where the block no longer stands.
    let calls = calls.lock().unwrap();
    assert!(
        !calls.is_empty() && calls.iter().all(|(_, f)| f.is_empty()),
        "{calls:?}"
    );
}

#[test]
fn fluent_declarations_and_implementations_must_agree() {
    let (problem, _) = corridor(DOMAIN, Calls::default());
    // Declared with :fluents, registered as a plain stream.
    let mut plain = StreamMap::new().stream("route", |_: &[Value]| StreamResult::exhausted());
    let e = solve_adaptive(&problem, &mut plain, &AdaptiveOptions::default()).unwrap_err();
    assert!(
        matches!(&e, SetupError::Stream { stream, message } if stream == "route" && message.contains("FluentStream")),
        "{e}"
    );
    // A fluent stream's output may not feed another stream.
    let streams = "(define (stream corridor)
      (:stream route :inputs (?a ?b) :domain (and (Spot ?a) (Spot ?b))
        :fluents (At) :outputs (?r) :certified (Route ?a ?r ?b))
      (:stream check :inputs (?a ?r ?b) :domain (Route ?a ?r ?b) :certified (Spot ?a)))";
    let problem2 = StreamProblem::parse(DOMAIN, "d.pddl", streams, "s.pddl")
        .unwrap()
        .with_goal_text("(Robot s3)")
        .unwrap();
    let (_, map) = corridor(DOMAIN, Calls::default());
    let mut map = map.stream("check", |_: &[Value]| StreamResult::test(true));
    let e = solve_adaptive(&problem2, &mut map, &AdaptiveOptions::default()).unwrap_err();
    assert!(
        e.to_string()
            .contains("cannot be the input of another stream"),
        "{e}"
    );
    // The incremental algorithm gives streams no state.
    let (problem, mut map) = corridor(DOMAIN, Calls::default());
    let e = solve_incremental(&problem, &mut map, &IncrementalOptions::default()).unwrap_err();
    assert!(e.to_string().contains("only the adaptive algorithm"), "{e}");
}
