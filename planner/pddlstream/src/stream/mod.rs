//! PDDLStream over Rust streams: the adaptive algorithm and, for comparison, the
//! incremental one.
//!
//! A stream problem is a PDDL domain, a stream file declaring samplers (`:stream`), tests
//! (streams without outputs) and cost functions (`:function`), their implementations
//! ([`StreamMap`]), init facts over [`Value`]s, and a goal.
//!
//! **Adaptive** (Garrett, Lozano-Pérez and Kaelbling, ICAPS 2020) alternates two activities:
//! 1. *Optimistic search.* The streams that could apply are instantiated with placeholder
//!    outputs (the complexity limit bounds how deep they chain and how often one instance
//!    is retried; see [`OptimisticObjects`] for unique and shared placeholders), their
//!    certified facts are assumed, and the symbolic planner
//!    searches that optimistic problem. A plan found is traced back to the stream results
//!    it relies on (the *stream plan*); plan and stream plan form a *skeleton*.
//! 2. *Sampling.* The skeleton queue binds skeletons step by step with real stream outputs;
//!    a fully bound skeleton is checked against the real facts and returned.
//!
//! Time is split so that sampling gets `search_sample_ratio` times the time spent
//! searching (at least one stream call per round). When the optimistic search finds no new
//! skeleton, the complexity limit rises, which admits deeper chains of streams and instances
//! that were already called, and instances disabled for yielding nothing are enabled again.
//! The problem is reported infeasible only when no instance was held back by the limit, no
//! skeleton remains to bind and nothing is disabled; otherwise the search ends at `max_time`.
//!
//! **Fluent streams** (`:fluents (P ..)`, implemented as a [`FluentStream`]) read the state:
//! each call is given the facts of those predicates in every state where the plan relies on
//! the result (a motion planned among the objects where they stand then), so the domain needs
//! no collision test between each optimistic motion and each pose. Their certified facts hold
//! only for that plan and are not added to the real facts; their outputs may not feed other
//! streams. As in PDDLStream, one that comes back empty is withheld by its inputs until the
//! complexity limit rises, since the optimistic problem has no notion of the state.
//!
//! **Incremental** has no optimism: it calls every stream instance within the complexity
//! limit, level by level, searches the real facts, and raises the limit on failure.
//!
//! ```
//! use orl_pddlstream::stream::*;
//!
//! let domain = "(define (domain toy) (:predicates (Sample ?x) (Good ?x) (Have ?x))
//!   (:action take :parameters (?x) :precondition (and (Sample ?x) (Good ?x)) :effect (Have ?x)))";
//! let streams = "(define (stream toy)
//!   (:stream draw :outputs (?x) :certified (Sample ?x))
//!   (:stream is-even :inputs (?x) :domain (Sample ?x) :certified (Good ?x)))";
//! let problem = StreamProblem::parse(domain, "toy.pddl", streams, "toy-stream.pddl")
//!     .unwrap()
//!     .with_goal_text("(exists (?x) (Have ?x))")
//!     .unwrap();
//! let mut next = 0i64;
//! let mut map = StreamMap::new()
//!     .stream("draw", move |_: &[Value]| {
//!         next += 1;
//!         StreamResult::some(vec![vec![Value::Int(next)]])
//!     })
//!     .stream("is-even", |x: &[Value]| StreamResult::test(x[0].as_f64().unwrap() % 2.0 == 0.0));
//! let opts = AdaptiveOptions { initial_complexity: 0, ..AdaptiveOptions::default() };
//! let out = solve_adaptive(&problem, &mut map, &opts).unwrap();
//! assert_eq!(out.status, PlanStatus::Solved);
//! let plan = out.solution.unwrap();
//! assert_eq!(plan.actions[0].to_string(), "(take 2)");
//! ```

mod algorithm;
mod extraction;
mod interface;
mod optimistic;
mod skeleton;
mod solution;
mod store;
mod value;

use std::time::Duration;

pub use algorithm::{solve_adaptive, solve_incremental};
pub use interface::{
    FluentStream, FunctionFn, Sampler, StreamFn, StreamInfo, StreamMap, StreamResult,
};
pub use solution::{BoundAction, PlanOutcome, PlanStatus, PlanSummary, PlannerStats, Solution};
pub use store::StreamStats;
pub use value::{CustomValue, Fact, Value};

use crate::ground::GroundError;
use crate::pddl::{Domain, Formula, ParseError, StreamFile, parse_domain, parse_stream_file};
use crate::search::SearchConfig;

/// Problems found before planning starts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    #[error("stream or function `{0}` is declared in the stream file but has no implementation")]
    MissingImplementation(String),
    #[error(
        "{file}:{line}: {atom} uses a predicate or function the domain does not declare (or with another arity)"
    )]
    UndeclaredPredicate {
        file: String,
        line: usize,
        atom: String,
    },
    #[error("stream `{stream}`: {message}")]
    Stream { stream: String, message: String },
    #[error("init fact {0} uses an undeclared predicate or the wrong arity")]
    BadInitFact(String),
    #[error("goal names `{0}`, which is neither a domain constant nor a named value of the init")]
    UnknownGoalObject(String),
    #[error("grounding failed: {0}")]
    Ground(#[from] GroundError),
    #[error(transparent)]
    Parse(#[from] ParseError),
}

/// A PDDLStream problem.
#[derive(Debug, Clone)]
pub struct StreamProblem {
    pub domain: Domain,
    pub streams: StreamFile,
    pub init: Vec<Fact>,
    /// Goal formula; its constants name objects (`Value::Name`) of the init or the domain.
    pub goal: Formula,
    /// Further goal facts over any values, conjoined with `goal`.
    pub goal_facts: Vec<Fact>,
}

impl StreamProblem {
    pub fn new(domain: Domain, streams: StreamFile) -> Self {
        Self {
            domain,
            streams,
            init: Vec::new(),
            goal: Formula::True,
            goal_facts: Vec::new(),
        }
    }

    /// Parses a domain and a stream file.
    pub fn parse(
        domain: &str,
        domain_file: &str,
        streams: &str,
        stream_file: &str,
    ) -> Result<Self, ParseError> {
        Ok(Self::new(
            parse_domain(domain, domain_file)?,
            parse_stream_file(streams, stream_file)?,
        ))
    }

    pub fn with_init(mut self, facts: impl IntoIterator<Item = Fact>) -> Self {
        self.init.extend(facts);
        self
    }

    pub fn with_goal_facts(mut self, facts: impl IntoIterator<Item = Fact>) -> Self {
        self.goal_facts.extend(facts);
        self
    }

    /// Parses a goal formula such as `(and (On b1 r2) (not (Holding b1)))`.
    pub fn with_goal_text(mut self, goal: &str) -> Result<Self, ParseError> {
        self.goal = crate::pddl::parse_formula(goal, "goal")?;
        Ok(self)
    }
}

/// How stream outputs are represented in optimistic search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum OptimisticObjects {
    /// One placeholder per output of each stream instance.
    Unique,
    /// One placeholder per output position of each stream, whatever its inputs; a plan that
    /// would need two different samples for one placeholder is searched again with unique ones.
    Shared,
}

/// How the search/sampling split measures effort.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum TimeAccounting {
    /// Wall-clock seconds, as PDDLStream does.
    Wall,
    /// Heuristic evaluations against stream calls: reproducible run to run.
    Work,
}

/// Options of [`solve_adaptive`]. Defaults follow the authors' serving solver (REFERENCE §2):
/// initial complexity 5, ratio 1, `ff-wastar3`, unit efforts, 300 s.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdaptiveOptions {
    pub max_time: Duration,
    pub initial_complexity: u32,
    pub complexity_step: u32,
    pub search_sample_ratio: f64,
    /// At most this many skeletons are kept; beyond, only sampling continues.
    pub max_skeletons: usize,
    /// Seeds every stream's [`StreamFn::reseed`].
    pub seed: u64,
    pub search: SearchConfig,
    pub unit_efforts: bool,
    pub optimistic_objects: OptimisticObjects,
    pub time_accounting: TimeAccounting,
}

impl Default for AdaptiveOptions {
    fn default() -> Self {
        Self {
            max_time: Duration::from_secs(300),
            initial_complexity: 5,
            complexity_step: 1,
            search_sample_ratio: 1.0,
            max_skeletons: usize::MAX,
            seed: 0,
            search: SearchConfig::ff_wastar(3.0),
            unit_efforts: true,
            optimistic_objects: OptimisticObjects::Unique,
            time_accounting: TimeAccounting::Wall,
        }
    }
}

/// Options of [`solve_incremental`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IncrementalOptions {
    pub max_time: Duration,
    pub initial_complexity: u32,
    pub complexity_step: u32,
    pub seed: u64,
    pub search: SearchConfig,
}

impl Default for IncrementalOptions {
    fn default() -> Self {
        Self {
            max_time: Duration::from_secs(300),
            initial_complexity: 0,
            complexity_step: 1,
            seed: 0,
            search: SearchConfig::ff_wastar(3.0),
        }
    }
}
