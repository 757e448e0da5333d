//! The planning loops of the adaptive and incremental algorithms.

use std::time::{Duration, Instant};

use super::extraction::{CostSource, ExtractError, Skeleton, Step, extract};
use super::optimistic::{bindings, index_of, instantiate};
use super::skeleton::{Processed, SkeletonQueue};
use super::solution::{BoundAction, PlanOutcome, PlanStatus, PlannerStats, Solution};
use super::store::{Key, ObjRef, Store};
use super::{
    AdaptiveOptions, IncrementalOptions, OptimisticObjects, SetupError, StreamMap, StreamProblem,
    TimeAccounting,
};
use crate::ground::{GroundError, GroundTask, NormalDomain, TaskInput, ground, normalize};
use crate::pddl::{Atom, Formula, GroundAtom, Term, TypedName};
use crate::search::{SearchConfig, SearchStatus, search};

/// Stable 64-bit FNV-1a, to derive per-stream seeds that do not depend on the Rust version.
fn fnv(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

struct Context {
    store: Store,
    normal: NormalDomain,
    start: Instant,
    max_time: Duration,
    stats: PlannerStats,
    /// Heuristic evaluations of all searches: the search side of [`TimeAccounting::Work`].
    evaluations: u64,
    /// Predicates certified by streams.
    certified: Vec<String>,
    /// The goal's facts, as the grounded tasks name them.
    goal_atoms: Vec<GroundAtom>,
}

enum Round {
    Skeleton(Skeleton),
    NoPlan { pruned: bool },
    TimedOut,
}

fn goal_formula(problem: &StreamProblem, store: &mut Store) -> Result<Formula, SetupError> {
    let mut parts = vec![problem.goal.clone()];
    for f in &problem.goal_facts {
        let args = f
            .args
            .iter()
            .map(|v| {
                let id = store.intern(v);
                Term::Const(store.names[id as usize].clone())
            })
            .collect();
        parts.push(Formula::Atom(Atom {
            predicate: f.predicate.clone(),
            args,
        }));
    }
    let goal = Formula::And(parts);
    fn check(f: &Formula, store: &Store) -> Result<(), SetupError> {
        let term = |t: &Term| match t {
            Term::Const(c) if !store.by_name.contains_key(c) => {
                Err(SetupError::UnknownGoalObject(c.clone()))
            }
            _ => Ok(()),
        };
        match f {
            Formula::True => Ok(()),
            Formula::Atom(a) => a.args.iter().try_for_each(term),
            Formula::Equal(a, b) => term(a).and(term(b)),
            Formula::Not(x) | Formula::Exists(_, x) | Formula::Forall(_, x) => check(x, store),
            Formula::And(xs) | Formula::Or(xs) => xs.iter().try_for_each(|x| check(x, store)),
        }
    }
    check(&goal, store)?;
    Ok(goal)
}

impl Context {
    fn new(
        problem: &StreamProblem,
        map: &mut StreamMap,
        seed: u64,
        max_time: Duration,
    ) -> Result<Self, SetupError> {
        let start = Instant::now();
        let mut store = Store::new(problem, map)?;
        let goal = goal_formula(problem, &mut store)?;
        let normal = normalize(&problem.domain, &goal);
        let mut names: Vec<&String> = map.streams.keys().collect();
        names.sort();
        let names: Vec<String> = names.into_iter().cloned().collect();
        for n in names {
            map.streams
                .get_mut(&n)
                .expect("listed")
                .reseed(seed ^ fnv(&n));
        }
        let mut certified: Vec<String> = store
            .streams
            .iter()
            .flat_map(|s| s.certified.iter().map(|a| a.predicate.clone()))
            .collect();
        certified.sort();
        certified.dedup();
        let goal_atoms = problem
            .goal_facts
            .iter()
            .map(|f| GroundAtom {
                predicate: f.predicate.to_lowercase(),
                args: f
                    .args
                    .iter()
                    .map(|v| {
                        let id = store.intern(v);
                        store.names[id as usize].clone()
                    })
                    .collect(),
            })
            .collect();
        Ok(Self {
            store,
            normal,
            start,
            max_time,
            stats: PlannerStats::default(),
            evaluations: 0,
            certified,
            goal_atoms,
        })
    }

    fn remaining(&self) -> Duration {
        self.max_time.saturating_sub(self.start.elapsed())
    }

    /// When the time limit runs out.
    fn deadline(&self) -> Instant {
        self.start + self.max_time
    }

    /// Grounds and searches a task whose facts are `facts` (real and optimistic).
    fn search<'a>(
        &mut self,
        facts: impl Iterator<Item = &'a Key>,
        function_values: impl Iterator<Item = (&'a Key, f64)>,
        opt_names: &[String],
        config: &SearchConfig,
    ) -> Result<(GroundTask, crate::search::SearchOutcome), SetupError> {
        let objects: Vec<TypedName> = self
            .store
            .names
            .iter()
            .chain(opt_names)
            .map(|n| TypedName {
                name: n.clone(),
                ty: None,
            })
            .collect();
        let init: Vec<GroundAtom> = facts
            .map(|k| self.store.ground_atom(k, opt_names))
            .collect();
        let values = function_values
            .map(|(k, v)| (self.store.ground_atom(k, opt_names), v))
            .collect();
        let t0 = Instant::now();
        let task = ground(
            &self.normal,
            &TaskInput {
                objects: &objects,
                init: &init,
                function_values: &values,
                keep: &self.certified,
                deadline: Some(self.deadline()),
            },
        )?;
        let t1 = Instant::now();
        self.stats.ground_seconds += (t1 - t0).as_secs_f64();
        let mut cfg = config.clone();
        cfg.max_time = Some(self.remaining());
        let out = search(&task, &cfg);
        self.stats.state_search_seconds += t1.elapsed().as_secs_f64();
        self.evaluations += out.stats.evaluated as u64;
        // The goal facts no action reaches even optimistically (grounding keeps only what a
        // relaxed plan reaches): the reason a failed search gives.
        self.stats.unreached_goals = if out.plan.is_none() {
            self.goal_atoms
                .iter()
                .filter(|a| !task.fact_index.contains_key(*a))
                .map(|a| format!("({} {})", a.predicate, a.args.join(" ")))
                .collect()
        } else {
            Vec::new()
        };
        // Progress a person can follow: one line per search.
        tracing::info!(
            search = self.stats.searches + 1,
            elapsed_s = format!("{:.2}", self.start.elapsed().as_secs_f64()),
            facts = task.facts.len(),
            actions = task.actions.len(),
            axioms = task.axioms.len(),
            expanded = out.stats.expanded,
            found = out.plan.is_some(),
            "search"
        );
        Ok((task, out))
    }

    fn optimistic_round(
        &mut self,
        map: &mut StreamMap,
        complexity: u32,
        opts: &AdaptiveOptions,
    ) -> Result<Round, SetupError> {
        let mut mode = opts.optimistic_objects;
        loop {
            let t0 = Instant::now();
            let world = instantiate(&mut self.store, map, complexity, mode);
            self.stats.instantiate_seconds += t0.elapsed().as_secs_f64();
            if tracing::enabled!(tracing::Level::DEBUG) {
                let mut per_stream: std::collections::BTreeMap<&str, usize> = Default::default();
                for r in &world.results {
                    *per_stream
                        .entry(self.store.streams[r.stream].name.as_str())
                        .or_default() += 1;
                }
                tracing::debug!(
                    complexity,
                    facts = world.facts.len(),
                    results = world.results.len(),
                    ?per_stream,
                    "optimistic instantiation"
                );
            }
            let (task, out) = self.search(
                world.facts.keys(),
                world.function_values.iter().map(|(k, v)| (k, *v)),
                &world.opt_names,
                &opts.search,
            )?;
            self.stats.searches += 1;
            let Some(plan) = out.plan else {
                return Ok(match out.status {
                    SearchStatus::LimitReached => Round::TimedOut,
                    _ => Round::NoPlan {
                        pruned: world.pruned,
                    },
                });
            };
            match extract(&self.store, &world, &task, &plan.actions, opts.unit_efforts) {
                Ok(sk) => return Ok(Round::Skeleton(sk)),
                Err(ExtractError::SharedConflict) if mode == OptimisticObjects::Shared => {
                    mode = OptimisticObjects::Unique
                }
                Err(e) => {
                    tracing::warn!(?e, "optimistic plan has no usable stream plan");
                    return Ok(Round::NoPlan { pruned: true });
                }
            }
        }
    }

    /// Checks a fully bound skeleton against the real facts and returns it as a solution.
    fn realize(
        &mut self,
        map: &mut StreamMap,
        sk: &Skeleton,
        mapping: &std::collections::HashMap<u32, u32>,
    ) -> Result<Option<Solution>, SetupError> {
        // Every optimistic object of a complete binding is mapped (extraction checks that each
        // is produced by a step); a missing one would be a bug, reported as an unbound plan.
        let bound = |o: &ObjRef| match o {
            ObjRef::Real(_) => true,
            ObjRef::Opt(i) => mapping.contains_key(i),
        };
        let all_bound = sk.actions.iter().all(|a| {
            a.args.iter().all(bound)
                && match &a.cost {
                    CostSource::Function(_, inputs) => inputs.iter().all(bound),
                    CostSource::Fixed(_) => true,
                }
        });
        if !all_bound {
            tracing::error!("complete binding leaves an optimistic object unbound");
            return Ok(None);
        }
        let real = |o: &ObjRef| match o {
            ObjRef::Real(i) => *i,
            ObjRef::Opt(i) => mapping[i],
        };
        let steps: Vec<(String, Vec<u32>, Option<f64>)> = sk
            .actions
            .iter()
            .map(|a| {
                let args: Vec<u32> = a.args.iter().map(real).collect();
                let cost = match &a.cost {
                    CostSource::Fixed(c) => Some(*c),
                    CostSource::Function(f, inputs) => {
                        let ids: Vec<u32> = inputs.iter().map(real).collect();
                        self.store.function_value(map, *f, &ids)
                    }
                };
                (a.name.clone(), args, cost)
            })
            .collect();
        if steps.iter().any(|s| s.2.is_none()) {
            return Ok(None);
        }
        // What the skeleton's fluent results certify holds in the states it was planned
        // for, which are this plan's: true for this replay, not among the real facts.
        let mut in_state = Vec::new();
        for step in &sk.steps {
            if let Step::Stream {
                stream,
                inputs,
                outputs,
                ..
            } = step
                && self.store.streams[*stream].is_fluent()
            {
                let ins: Vec<u32> = inputs.iter().map(real).collect();
                let outs: Vec<u32> = outputs.iter().map(real).collect();
                in_state.extend(self.store.certified_by(*stream, &ins, &outs));
            }
        }
        self.check_real_plan(
            &steps
                .iter()
                .map(|(n, a, _)| (n.clone(), a.clone()))
                .collect::<Vec<_>>(),
            &in_state,
        )
    }

    /// Replays a plan over real objects in the ground task of all real facts.
    fn check_real_plan(
        &self,
        steps: &[(String, Vec<u32>)],
        in_state: &[Key],
    ) -> Result<Option<Solution>, SetupError> {
        let values: Vec<(Key, f64)> = self
            .store
            .function_cache
            .iter()
            .filter_map(|((f, ids), v)| {
                v.map(|v| {
                    (
                        (
                            self.store.functions[*f].name.clone(),
                            ids.iter().map(|&i| ObjRef::Real(i)).collect(),
                        ),
                        v,
                    )
                })
            })
            .collect();
        let (task, _) = self.search_free_task(values.iter().map(|(k, v)| (k, *v)), in_state)?;
        let mut axioms = crate::ground::AxiomEvaluator::new(&task);
        let mut state = task.initial_state(&mut axioms);
        let mut cost = 0.0;
        for (name, args) in steps {
            let Some(a) = (0..task.actions.len()).find(|&i| {
                task.actions[i].name == *name
                    && task.actions[i].args == *args
                    && task.is_applicable(i, &state)
            }) else {
                tracing::debug!(%name, ?args, "bound plan step not applicable on real facts");
                return Ok(None);
            };
            cost += task.actions[a].cost;
            state = task.successor(a, &state, &mut axioms);
        }
        if !task.is_goal(&state) {
            return Ok(None);
        }
        let actions = steps
            .iter()
            .map(|(n, args)| BoundAction {
                name: n.clone(),
                args: args
                    .iter()
                    .map(|&i| self.store.values[i as usize].clone())
                    .collect(),
            })
            .collect();
        Ok(Some(Solution { actions, cost }))
    }

    /// Grounds the task of all real facts (no search).
    fn search_free_task<'a>(
        &self,
        values: impl Iterator<Item = (&'a Key, f64)>,
        extra: &[Key],
    ) -> Result<(GroundTask, ()), SetupError> {
        let objects: Vec<TypedName> = self
            .store
            .names
            .iter()
            .map(|n| TypedName {
                name: n.clone(),
                ty: None,
            })
            .collect();
        let init: Vec<GroundAtom> = self
            .store
            .facts
            .keys()
            .chain(extra)
            .map(|k| self.store.ground_atom(k, &[]))
            .collect();
        let fv = values
            .map(|(k, v)| (self.store.ground_atom(k, &[]), v))
            .collect();
        Ok((
            ground(
                &self.normal,
                &TaskInput {
                    objects: &objects,
                    init: &init,
                    function_values: &fv,
                    keep: &self.certified,
                    deadline: Some(self.deadline()),
                },
            )?,
            (),
        ))
    }

    fn finish(
        mut self,
        status: PlanStatus,
        solution: Option<Solution>,
        complexity: u32,
    ) -> PlanOutcome {
        self.stats.total_seconds = self.start.elapsed().as_secs_f64();
        self.stats.final_complexity = complexity;
        self.stats.streams = self.store.stats.clone();
        tracing::info!(
            ?status,
            seconds = self.stats.total_seconds,
            "stream planning finished"
        );
        PlanOutcome {
            status,
            solution,
            stats: self.stats,
        }
    }
}

/// A grounding that ran past the time limit ends the solve as a timeout, not as an error.
fn within_time<T>(r: Result<T, SetupError>) -> Result<Option<T>, SetupError> {
    match r {
        Err(SetupError::Ground(GroundError::Deadline)) => Ok(None),
        r => r.map(Some),
    }
}

/// Solves a stream problem with the adaptive algorithm.
pub fn solve_adaptive(
    problem: &StreamProblem,
    map: &mut StreamMap,
    opts: &AdaptiveOptions,
) -> Result<PlanOutcome, SetupError> {
    let mut ctx = Context::new(problem, map, opts.seed, opts.max_time)?;
    let mut queue = SkeletonQueue::default();
    let mut complexity = opts.initial_complexity;
    loop {
        if ctx.remaining().is_zero() {
            return Ok(ctx.finish(PlanStatus::Timeout, None, complexity));
        }
        let searching = queue.skeletons.len() < opts.max_skeletons;
        if searching {
            let t0 = Instant::now();
            let Some(round) = within_time(ctx.optimistic_round(map, complexity, opts))? else {
                return Ok(ctx.finish(PlanStatus::Timeout, None, complexity));
            };
            ctx.stats.search_seconds += t0.elapsed().as_secs_f64();
            match round {
                Round::TimedOut => return Ok(ctx.finish(PlanStatus::Timeout, None, complexity)),
                Round::Skeleton(sk) if !queue.contains(&sk.signature) => {
                    if tracing::enabled!(tracing::Level::DEBUG) {
                        let streams: Vec<&str> = sk
                            .steps
                            .iter()
                            .filter_map(|s| match s {
                                Step::Stream { stream, .. } => {
                                    Some(ctx.store.streams[*stream].name.as_str())
                                }
                                Step::Function { .. } => None,
                            })
                            .collect();
                        let actions: Vec<&str> =
                            sk.actions.iter().map(|a| a.name.as_str()).collect();
                        tracing::debug!(complexity, ?actions, ?streams, "new skeleton");
                    }
                    queue.add(sk);
                    ctx.stats.skeletons += 1;
                }
                Round::Skeleton(_) | Round::NoPlan { pruned: true } => {
                    complexity += opts.complexity_step;
                    ctx.store.enable_all();
                }
                Round::NoPlan { pruned: false } => {
                    if queue.is_empty() && !ctx.store.any_disabled() {
                        return Ok(ctx.finish(PlanStatus::Infeasible, None, complexity));
                    }
                    complexity += opts.complexity_step;
                    ctx.store.enable_all();
                }
            }
        } else if queue.is_empty() {
            return Ok(ctx.finish(PlanStatus::Infeasible, None, complexity));
        }
        // Sampling, within the share of time the ratio allows (unbounded once no more
        // skeletons may be added), at least one step.
        loop {
            let t0 = Instant::now();
            let processed = queue.process_one(&mut ctx.store, map);
            if let Processed::Complete(b) = &processed {
                let sk = queue.skeletons[b.skeleton].clone();
                let Some(realized) = within_time(ctx.realize(map, &sk, &b.mapping))? else {
                    return Ok(ctx.finish(PlanStatus::Timeout, None, complexity));
                };
                if let Some(sol) = realized {
                    ctx.stats.sample_seconds += t0.elapsed().as_secs_f64();
                    return Ok(ctx.finish(PlanStatus::Solved, Some(sol), complexity));
                }
            }
            ctx.stats.sample_seconds += t0.elapsed().as_secs_f64();
            if matches!(processed, Processed::Empty) || ctx.remaining().is_zero() {
                break;
            }
            let over = match opts.time_accounting {
                TimeAccounting::Wall => {
                    ctx.stats.sample_seconds >= opts.search_sample_ratio * ctx.stats.search_seconds
                }
                TimeAccounting::Work => {
                    ctx.store.calls_made as f64 >= opts.search_sample_ratio * ctx.evaluations as f64
                }
            };
            if searching && over {
                break;
            }
        }
    }
}

/// Solves a stream problem with the incremental algorithm (no optimistic planning).
pub fn solve_incremental(
    problem: &StreamProblem,
    map: &mut StreamMap,
    opts: &IncrementalOptions,
) -> Result<PlanOutcome, SetupError> {
    let mut ctx = Context::new(problem, map, opts.seed, opts.max_time)?;
    if let Some(s) = ctx.store.streams.iter().find(|s| s.is_fluent()) {
        return Err(SetupError::Stream {
            stream: s.name.clone(),
            message: "it reads the state (:fluents), which only the adaptive algorithm gives it"
                .into(),
        });
    }
    let mut complexity = opts.initial_complexity;
    loop {
        let mut pruned = false;
        // Call every instance whose complexity is within the limit, until none is left.
        loop {
            if ctx.remaining().is_zero() {
                return Ok(ctx.finish(PlanStatus::Timeout, None, complexity));
            }
            let t0 = Instant::now();
            let index = index_of(
                ctx.store
                    .facts
                    .iter()
                    .filter(|(_, c)| **c <= complexity)
                    .map(|(k, _)| k),
            );
            let mut called = false;
            for s in 0..ctx.store.streams.len() {
                let stream = ctx.store.streams[s].clone();
                for inputs in bindings(&stream.domain, stream.num_inputs, &index) {
                    let ids: Vec<u32> = inputs
                        .iter()
                        .map(|o| match o {
                            ObjRef::Real(i) => *i,
                            ObjRef::Opt(_) => unreachable!("only real facts here"),
                        })
                        .collect();
                    let inst = ctx.store.instances.get(&(s, ids.clone(), 0));
                    if inst.is_some_and(|i| i.exhausted) {
                        continue;
                    }
                    let domain: Vec<Key> = stream
                        .domain
                        .iter()
                        .map(|a| a.instantiate(&inputs))
                        .collect();
                    let c = ctx.store.complexity_of(&domain).unwrap_or(0)
                        + inst.map_or(0, |i| i.num_calls);
                    if c > complexity {
                        pruned = true;
                        continue;
                    }
                    ctx.store.call(map, s, &ids, 0);
                    called = true;
                }
            }
            ctx.stats.sample_seconds += t0.elapsed().as_secs_f64();
            if !called {
                break;
            }
        }
        // Functions on all real arguments.
        let index = index_of(ctx.store.facts.keys());
        let mut values: Vec<(Key, f64)> = Vec::new();
        for f in 0..ctx.store.functions.len() {
            let func = ctx.store.functions[f].clone();
            for inputs in bindings(&func.domain, func.num_inputs, &index) {
                let ids: Vec<u32> = inputs
                    .iter()
                    .map(|o| {
                        if let ObjRef::Real(i) = o {
                            *i
                        } else {
                            unreachable!()
                        }
                    })
                    .collect();
                if let Some(v) = ctx.store.function_value(map, f, &ids) {
                    values.push(((func.name.clone(), inputs), v));
                }
            }
        }
        let t0 = Instant::now();
        let facts: Vec<Key> = ctx.store.facts.keys().cloned().collect();
        let Some((task, out)) = within_time(ctx.search(
            facts.iter(),
            values.iter().map(|(k, v)| (k, *v)),
            &[],
            &opts.search,
        ))?
        else {
            return Ok(ctx.finish(PlanStatus::Timeout, None, complexity));
        };
        ctx.stats.search_seconds += t0.elapsed().as_secs_f64();
        ctx.stats.searches += 1;
        match out.plan {
            Some(plan) => {
                let steps: Vec<(String, Vec<u32>)> = plan
                    .actions
                    .iter()
                    .map(|&a| (task.actions[a].name.clone(), task.actions[a].args.clone()))
                    .collect();
                let Some(checked) = within_time(ctx.check_real_plan(&steps, &[]))? else {
                    return Ok(ctx.finish(PlanStatus::Timeout, None, complexity));
                };
                match checked {
                    Some(sol) => return Ok(ctx.finish(PlanStatus::Solved, Some(sol), complexity)),
                    // Cannot happen for a plan found on the real facts; keep going rather than panic.
                    None => {
                        tracing::error!(
                            "plan found on real facts does not replay; raising complexity"
                        );
                        complexity += opts.complexity_step;
                    }
                }
            }
            None if out.status == SearchStatus::LimitReached => {
                return Ok(ctx.finish(PlanStatus::Timeout, None, complexity));
            }
            None if !pruned => return Ok(ctx.finish(PlanStatus::Infeasible, None, complexity)),
            None => complexity += opts.complexity_step,
        }
    }
}
