//! From an optimistic action plan to a stream plan: the optimistic results whose certified
//! facts the plan relies on, ordered so that every input is produced before it is used.
//!
//! The plan is replayed in the ground task; at each step the static preconditions of the
//! action, and of the axioms that derived its derived preconditions (and finally the goal),
//! are the facts it relies on. Those not already known for real are traced back to the
//! cheapest optimistic result certifying them, and that result's own domain facts are
//! traced in turn.

use std::collections::{BTreeSet, HashMap, HashSet};
use std::fmt::Write;

use fixedbitset::FixedBitSet;

use super::optimistic::{OptResult, OptimisticWorld};
use super::store::{Key, ObjRef, Store};
use crate::ground::GroundTask;

/// Where an action's cost comes from once its arguments are real.
#[derive(Clone, Debug)]
pub(crate) enum CostSource {
    Fixed(f64),
    Function(usize, Vec<ObjRef>),
}

#[derive(Clone, Debug)]
pub(crate) struct SkeletonAction {
    pub name: String,
    pub args: Vec<ObjRef>,
    pub cost: CostSource,
}

/// One step of a stream plan.
#[derive(Clone, Debug)]
pub(crate) enum Step {
    Stream {
        stream: usize,
        inputs: Vec<ObjRef>,
        outputs: Vec<ObjRef>,
        /// For a stream that reads the state, the facts of its fluent predicates in every
        /// state where the plan relies on the result (a motion then avoids the objects
        /// wherever they stand in any of them).
        fluents: Vec<Key>,
    },
    Function {
        function: usize,
        inputs: Vec<ObjRef>,
    },
}

/// An action plan over optimistic objects with the stream plan that would make it real.
#[derive(Clone, Debug)]
pub(crate) struct Skeleton {
    pub steps: Vec<Step>,
    pub actions: Vec<SkeletonAction>,
    pub opt_cost: f64,
    pub signature: String,
    /// Effort of each step, for binding priorities.
    pub step_effort: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum ExtractError {
    /// A shared optimistic object would need to be two different samples.
    SharedConflict,
    /// An action argument is an optimistic object no stream in the plan produces.
    Unproduced,
}

/// Facts that keep the true derived fact `f` true: its supporting rule's conditions, traced.
fn trace_fact(
    task: &GroundTask,
    state: &FixedBitSet,
    support: &[Option<usize>],
    f: usize,
    out: &mut BTreeSet<usize>,
    seen: &mut BTreeSet<usize>,
) {
    if !seen.insert(f) {
        return;
    }
    if let Some(ax) = support[f] {
        let ax = &task.axioms[ax];
        out.extend(ax.static_pre.iter().copied());
        out.extend(ax.pre.iter().copied());
        for &p in &ax.pre {
            if task.derived.contains(p) {
                trace_fact(task, state, support, p, out, seen);
            }
        }
        for &n in &ax.pre_neg {
            if task.derived.contains(n) {
                keep_false(task, state, support, n, out, seen);
            }
        }
    }
}

/// Facts that keep the false derived fact `f` false: every rule for it that would fire
/// but for a negative condition relies on that condition's fact being true (for example a
/// collision test that held). With fewer real facts than optimistic ones such a rule could
/// otherwise fire for real.
fn keep_false(
    task: &GroundTask,
    state: &FixedBitSet,
    support: &[Option<usize>],
    f: usize,
    out: &mut BTreeSet<usize>,
    seen: &mut BTreeSet<usize>,
) {
    if !seen.insert(f) {
        return;
    }
    for ax in task.axioms.iter().filter(|a| a.head == f) {
        if let Some(&p) = ax.pre.iter().find(|&&p| !state.contains(p)) {
            if task.derived.contains(p) {
                keep_false(task, state, support, p, out, seen);
            }
            continue;
        }
        if let Some(&n) = ax.pre_neg.iter().find(|&&n| state.contains(n)) {
            out.insert(n);
            if task.derived.contains(n) {
                trace_fact(task, state, support, n, out, seen);
            }
        }
    }
}

pub(crate) fn extract(
    store: &Store,
    world: &OptimisticWorld,
    task: &GroundTask,
    plan: &[usize],
    unit_efforts: bool,
) -> Result<Skeleton, ExtractError> {
    let name_to_ref: HashMap<&str, ObjRef> = store
        .names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), ObjRef::Real(i as u32)))
        .chain(
            world
                .opt_names
                .iter()
                .enumerate()
                .map(|(i, n)| (n.as_str(), ObjRef::Opt(i as u32))),
        )
        .collect();
    let to_key = |f: &crate::pddl::GroundAtom| -> Key {
        (
            f.predicate.clone(),
            f.args.iter().map(|a| name_to_ref[a.as_str()]).collect(),
        )
    };
    // Facts the plan relies on, and at which step (the goal last) in which state.
    let mut needed_ids: BTreeSet<usize> = BTreeSet::new();
    let mut needed_at: Vec<(BTreeSet<usize>, FixedBitSet)> = Vec::new();
    let mut state = task.init.clone();
    let mut actions = Vec::new();
    let mut opt_cost = 0.0;
    let mut needed_functions = Vec::new();
    for &a in plan {
        let mut here = BTreeSet::new();
        let (full, support) = task.derive_with_support(&state);
        let act = &task.actions[a];
        // The action's conditions and those of its conditional effects that fire.
        let mut conditions = vec![(&act.pre, &act.pre_neg, &act.static_pre)];
        for i in task.fired_effects(a, &full) {
            let e = &act.effects[i];
            conditions.push((&e.pre, &e.pre_neg, &e.static_pre));
        }
        for (pre, pre_neg, static_pre) in conditions {
            here.extend(static_pre.iter().copied());
            here.extend(pre.iter().copied());
            let mut seen = BTreeSet::new();
            for &p in pre {
                if task.derived.contains(p) {
                    trace_fact(task, &full, &support, p, &mut here, &mut seen);
                }
            }
            let mut seen = BTreeSet::new();
            for &n in pre_neg {
                if task.derived.contains(n) {
                    keep_false(task, &full, &support, n, &mut here, &mut seen);
                }
            }
        }
        let cost = match &act.cost_term {
            Some(t) => {
                let k = to_key(t);
                match world.opt_functions.get(&k) {
                    Some(of) => {
                        needed_functions.push(k.clone());
                        CostSource::Function(of.function, of.inputs.clone())
                    }
                    None => CostSource::Fixed(act.cost),
                }
            }
            None => CostSource::Fixed(act.cost),
        };
        opt_cost += act.cost;
        let args = act
            .args
            .iter()
            .map(|&o| name_to_ref[task.objects[o as usize].as_str()])
            .collect();
        actions.push(SkeletonAction {
            name: act.name.clone(),
            args,
            cost,
        });
        needed_ids.extend(&here);
        needed_at.push((here, state.clone()));
        state = task.successor_basic(a, &full);
    }
    let (full, support) = task.derive_with_support(&state);
    if let Some(g) = task.goal {
        let mut here = BTreeSet::new();
        trace_fact(task, &full, &support, g, &mut here, &mut BTreeSet::new());
        needed_ids.extend(&here);
        needed_at.push((here, state));
    }
    // Trace optimistic facts back to results.
    let mut chosen: Vec<usize> = Vec::new();
    let mut work: Vec<Key> = needed_ids.iter().map(|&f| to_key(&task.facts[f])).collect();
    for k in &needed_functions {
        work.extend(world.opt_functions[k].domain.iter().cloned());
    }
    // A fact several results certify (outputs shared by instances on the same objects) is
    // settled last, by a result already chosen where there is one, so that one optimistic
    // object keeps one producer.
    let mut visited: BTreeSet<Key> = BTreeSet::new();
    let mut deferred: Vec<Key> = Vec::new();
    loop {
        let (k, settle) = match work.pop() {
            Some(k) => (k, false),
            None => match deferred.pop() {
                Some(k) => (k, true),
                None => break,
            },
        };
        if store.facts.contains_key(&k) || (!settle && visited.contains(&k)) {
            continue;
        }
        let Some(prods) = world.producers.get(&k) else {
            continue;
        };
        if prods.iter().any(|r| chosen.contains(r)) {
            visited.insert(k);
            continue;
        }
        if prods.len() > 1 && !settle {
            if visited.insert(k.clone()) {
                deferred.push(k);
            }
            continue;
        }
        visited.insert(k);
        let best = *prods
            .iter()
            .min_by_key(|&&r| (world.results[r].complexity, r))
            .expect("non-empty");
        chosen.push(best);
        work.extend(world.results[best].domain.iter().cloned());
    }
    // Which chosen result produces each optimistic object.
    let mut producer_of: HashMap<ObjRef, usize> = HashMap::new();
    for &r in &chosen {
        for &o in &world.results[r].outputs {
            if producer_of.insert(o, r).is_some() {
                return Err(ExtractError::SharedConflict);
            }
        }
    }
    for a in &actions {
        if a.args
            .iter()
            .any(|o| matches!(o, ObjRef::Opt(_)) && !producer_of.contains_key(o))
        {
            return Err(ExtractError::Unproduced);
        }
    }
    // A result of a stream that reads the state is given the fluent facts of every state
    // in which the plan relies on a fact it certifies.
    let mut fluents_of: HashMap<usize, Vec<Key>> = HashMap::new();
    for &r in &chosen {
        let res = &world.results[r];
        let stream = &store.streams[res.stream];
        if !stream.is_fluent() {
            continue;
        }
        let mut full = res.inputs.clone();
        full.extend(res.outputs.iter().copied());
        let certified: HashSet<Key> = stream
            .certified
            .iter()
            .map(|c| c.instantiate(&full))
            .collect();
        let mut facts = BTreeSet::new();
        for (needed, state) in &needed_at {
            if needed
                .iter()
                .any(|&f| certified.contains(&to_key(&task.facts[f])))
            {
                facts.extend(
                    state
                        .ones()
                        .map(|f| to_key(&task.facts[f]))
                        .filter(|k| stream.fluents.contains(&k.0)),
                );
            }
        }
        fluents_of.insert(r, facts.into_iter().collect());
    }
    // Order: a result after the producers of its inputs (and of the objects in its fluent
    // facts), and among those ready, tests first, then the one likeliest to fail for its cost (for
    // independent checks of cost c and success p, ascending c / (1 - p) minimises the expected
    // cost of finding the one that fails): a step that cannot succeed dooms the skeleton
    // before samplers ahead of it have multiplied its bindings. A step is led to by the
    // results that produce its inputs, so each result ranks by the best of itself and of
    // what it leads to: the sampler a failing check waits for goes first.
    let inputs_of: HashMap<usize, Vec<ObjRef>> = chosen
        .iter()
        .map(|&r| {
            let fluent_objects = fluents_of.get(&r).into_iter().flatten().flat_map(|k| &k.1);
            let ins = world.results[r]
                .inputs
                .iter()
                .chain(fluent_objects)
                .copied()
                .collect();
            (r, ins)
        })
        .collect();
    let fail_first: HashMap<usize, f64> = chosen
        .iter()
        .map(|&r| (r, fail_first_key(store, &world.results[r], unit_efforts)))
        .collect();
    let mut consumers: HashMap<usize, Vec<usize>> = HashMap::new();
    for &r in &chosen {
        for o in &inputs_of[&r] {
            if let Some(&p) = producer_of.get(o)
                && p != r
            {
                consumers.entry(p).or_default().push(r);
            }
        }
    }
    let mut lead: HashMap<usize, f64> = HashMap::new();
    fn best_led(
        r: usize,
        own: &HashMap<usize, f64>,
        consumers: &HashMap<usize, Vec<usize>>,
        memo: &mut HashMap<usize, f64>,
    ) -> f64 {
        if let Some(&v) = memo.get(&r) {
            return v;
        }
        // Placeholder against cycles (there are none among producers; this is defensive).
        memo.insert(r, own[&r]);
        let mut v = own[&r];
        for &c in consumers.get(&r).into_iter().flatten() {
            v = v.min(best_led(c, own, consumers, memo));
        }
        memo.insert(r, v);
        v
    }
    for &r in &chosen {
        best_led(r, &fail_first, &consumers, &mut lead);
    }
    let mut steps = Vec::new();
    let mut step_effort = Vec::new();
    let mut placed: BTreeSet<usize> = BTreeSet::new();
    let mut remaining: Vec<usize> = chosen.clone();
    remaining.sort_unstable();
    while !remaining.is_empty() {
        let ready = |r: usize| {
            inputs_of[&r].iter().all(|o| match o {
                ObjRef::Opt(_) => producer_of.get(o).is_some_and(|p| placed.contains(p)),
                ObjRef::Real(_) => true,
            })
        };
        let pick = remaining
            .iter()
            .copied()
            .filter(|&r| ready(r))
            .min_by(|&a, &b| {
                let test = |r: usize| store.streams[world.results[r].stream].num_outputs == 0;
                // Tests first: they are cheap, and a motion planned among objects a test
                // would have found overlapping fails at once in every state it is asked in,
                // which its statistics would otherwise read as a check worth running early.
                test(b)
                    .cmp(&test(a))
                    .then(lead[&a].total_cmp(&lead[&b]))
                    .then(fail_first[&a].total_cmp(&fail_first[&b]))
                    .then(a.cmp(&b))
            })
            .ok_or(ExtractError::Unproduced)?;
        remaining.retain(|&r| r != pick);
        placed.insert(pick);
        let res = &world.results[pick];
        step_effort.push(store.effort(&store.streams[res.stream], unit_efforts));
        steps.push(Step::Stream {
            stream: res.stream,
            inputs: res.inputs.clone(),
            outputs: res.outputs.clone(),
            fluents: fluents_of.remove(&pick).unwrap_or_default(),
        });
    }
    for k in &needed_functions {
        let of = &world.opt_functions[k];
        if of
            .inputs
            .iter()
            .any(|o| matches!(o, ObjRef::Opt(_)) && !producer_of.contains_key(o))
        {
            return Err(ExtractError::Unproduced);
        }
        step_effort.push(store.effort(&store.functions[of.function], unit_efforts));
        steps.push(Step::Function {
            function: of.function,
            inputs: of.inputs.clone(),
        });
    }
    // Signature with optimistic objects numbered by first appearance.
    let mut canon: HashMap<ObjRef, usize> = HashMap::new();
    let mut sig = String::new();
    let name = |o: &ObjRef, canon: &mut HashMap<ObjRef, usize>| match o {
        ObjRef::Real(i) => format!("r{i}"),
        ObjRef::Opt(_) => {
            let n = canon.len();
            format!("o{}", canon.entry(*o).or_insert(n))
        }
    };
    for a in &actions {
        let _ = write!(sig, "({}", a.name);
        for o in &a.args {
            let _ = write!(sig, " {}", name(o, &mut canon));
        }
        sig.push(')');
    }
    for s in &steps {
        match s {
            Step::Stream {
                stream,
                inputs,
                outputs,
                fluents,
            } => {
                let _ = write!(sig, "[s{stream}");
                for o in inputs.iter().chain(outputs) {
                    let _ = write!(sig, " {}", name(o, &mut canon));
                }
                for (p, args) in fluents {
                    let _ = write!(sig, " ({p}");
                    for o in args {
                        let _ = write!(sig, " {}", name(o, &mut canon));
                    }
                    sig.push(')');
                }
            }
            Step::Function { function, inputs } => {
                let _ = write!(sig, "[f{function}");
                for o in inputs {
                    let _ = write!(sig, " {}", name(o, &mut canon));
                }
            }
        }
        sig.push(']');
    }
    Ok(Skeleton {
        steps,
        actions,
        opt_cost,
        signature: sig,
        step_effort,
    })
}

/// A result's cost over its chance of failing, `cost / (1 - p)`: low for a step likely to
/// fail cheaply. The cost is the stream's mean time per call so far (tests take microseconds,
/// motions milliseconds), before any call its `overhead` read as milliseconds; 1 under unit
/// efforts. `p` is what the store knows of the instance where its inputs are real (an
/// instance exhausted without output fails for certain; one that gave outputs succeeds), else
/// the stream's success rate so far, smoothed towards its prior.
fn fail_first_key(store: &Store, res: &OptResult, unit: bool) -> f64 {
    let stream = &store.streams[res.stream];
    let stats = store.stats.get(&stream.name).filter(|s| s.calls > 0);
    let cost = match stats {
        _ if unit => 1.0,
        Some(s) => s.seconds / s.calls as f64,
        None => stream.info.overhead * 1e-3,
    };
    let known = (!stream.is_fluent())
        .then(|| {
            let ids: Option<Vec<u32>> = res
                .inputs
                .iter()
                .map(|o| match o {
                    ObjRef::Real(i) => Some(*i),
                    ObjRef::Opt(_) => None,
                })
                .collect();
            store.instances.get(&(res.stream, ids?, 0))
        })
        .flatten()
        .and_then(|inst| {
            if !inst.outputs.is_empty() {
                Some(1.0)
            } else if inst.exhausted {
                Some(0.0)
            } else {
                None
            }
        });
    let p = known.unwrap_or_else(|| store.p_success(stream));
    cost / (1.0 - p).max(1e-3)
}
