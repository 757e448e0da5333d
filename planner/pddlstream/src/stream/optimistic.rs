//! Optimistic instantiation: which facts the streams could certify, with placeholder
//! objects standing for outputs not yet sampled.
//!
//! Starting from the real facts of complexity at most the limit `C`, every stream whose
//! domain is satisfied gets an optimistic result: its outputs are optimistic objects and
//! its certified facts are assumed true. A result's complexity is the largest complexity of
//! its domain facts plus, for a real instance, the number of times it was already called;
//! only results of complexity at most `C` are made, and the facts they certify have one more.
//! So `C` bounds both how deep streams chain on optimistic outputs and how often one
//! instance is tried again. Unique optimistic objects stand for one output of one instance;
//! shared ones stand for one output position of a stream, whatever its inputs, which keeps
//! the optimistic problem small at the price of plans that may need re-planning.

use std::collections::{HashMap, HashSet};

use indexmap::IndexMap;

use super::store::{Key, ObjRef, SAtom, STerm, Store};
use super::{OptimisticObjects, StreamMap};

/// One optimistic stream result.
#[derive(Clone, Debug)]
pub(crate) struct OptResult {
    pub stream: usize,
    pub inputs: Vec<ObjRef>,
    pub outputs: Vec<ObjRef>,
    pub domain: Vec<Key>,
    pub complexity: u32,
}

/// A function term on optimistic arguments, with the value assumed for it.
#[derive(Clone, Debug)]
pub(crate) struct OptFunction {
    pub function: usize,
    pub inputs: Vec<ObjRef>,
    pub domain: Vec<Key>,
}

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum OptKey {
    Unique(usize, Vec<ObjRef>, usize),
    Shared(usize, usize),
    /// Stream, the inputs that are names, output.
    ByObjects(usize, Vec<u32>, usize),
}

/// The optimistic problem of one round.
pub(crate) struct OptimisticWorld {
    pub opt_names: Vec<String>,
    /// Real facts within the limit plus optimistic facts, with complexities.
    pub facts: IndexMap<Key, u32>,
    pub results: Vec<OptResult>,
    /// For each optimistic fact, the results certifying it.
    pub producers: HashMap<Key, Vec<usize>>,
    /// Function terms (by name) with their real or optimistic values.
    pub function_values: IndexMap<Key, f64>,
    pub opt_functions: HashMap<Key, OptFunction>,
    /// Some instance was left out only because of the complexity limit (or was disabled):
    /// raising the limit could change the answer.
    pub pruned: bool,
}

type Index = HashMap<String, Vec<Vec<ObjRef>>>;

fn join(
    atoms: &[SAtom],
    k: usize,
    binding: &mut Vec<Option<ObjRef>>,
    index: &Index,
    out: &mut Vec<Vec<ObjRef>>,
) {
    if k == atoms.len() {
        if let Some(b) = binding.iter().copied().collect::<Option<Vec<_>>>() {
            out.push(b);
        }
        return;
    }
    let a = &atoms[k];
    let Some(rows) = index.get(&a.predicate) else {
        return;
    };
    for row in rows {
        let mut newly = Vec::new();
        let mut ok = true;
        for (t, o) in a.args.iter().zip(row) {
            match *t {
                STerm::Obj(c) => ok &= c == *o,
                STerm::Var(v) => match binding[v] {
                    Some(b) => ok &= b == *o,
                    None => {
                        binding[v] = Some(*o);
                        newly.push(v);
                    }
                },
            }
            if !ok {
                break;
            }
        }
        if ok {
            join(atoms, k + 1, binding, index, out);
        }
        for v in newly {
            binding[v] = None;
        }
    }
}

/// All bindings of `n` input variables satisfying `atoms` over `index`.
pub(crate) fn bindings(atoms: &[SAtom], n: usize, index: &Index) -> Vec<Vec<ObjRef>> {
    let mut out = Vec::new();
    let mut b = vec![None; n];
    join(atoms, 0, &mut b, index, &mut out);
    out.sort();
    out.dedup();
    out
}

pub(crate) fn index_of<'a>(facts: impl Iterator<Item = &'a Key>) -> Index {
    let mut index: Index = HashMap::new();
    for (p, args) in facts {
        index.entry(p.clone()).or_default().push(args.clone());
    }
    index
}

fn real_ids(refs: &[ObjRef]) -> Option<Vec<u32>> {
    refs.iter()
        .map(|r| match r {
            ObjRef::Real(i) => Some(*i),
            ObjRef::Opt(_) => None,
        })
        .collect()
}

/// Builds the optimistic problem at complexity limit `limit`.
pub(crate) fn instantiate(
    store: &mut Store,
    map: &mut StreamMap,
    limit: u32,
    mode: OptimisticObjects,
) -> OptimisticWorld {
    let mut w = OptimisticWorld {
        opt_names: Vec::new(),
        facts: store
            .facts
            .iter()
            .filter(|(_, c)| **c <= limit)
            .map(|(k, c)| (k.clone(), *c))
            .collect(),
        results: Vec::new(),
        producers: HashMap::new(),
        function_values: IndexMap::new(),
        opt_functions: HashMap::new(),
        pruned: store.facts.values().any(|c| *c > limit),
    };
    let mut opt_keys: HashMap<OptKey, u32> = HashMap::new();
    let mut done: HashSet<(usize, Vec<ObjRef>)> = HashSet::new();
    loop {
        let index = index_of(w.facts.keys());
        let mut changed = false;
        for s in 0..store.streams.len() {
            let stream = store.streams[s].clone();
            for inputs in bindings(&stream.domain, stream.num_inputs, &index) {
                if done.contains(&(s, inputs.clone())) {
                    continue;
                }
                let domain: Vec<Key> = stream
                    .domain
                    .iter()
                    .map(|a| a.instantiate(&inputs))
                    .collect();
                let dom_c = domain.iter().map(|k| w.facts[k]).max().unwrap_or(0);
                let complexity = match real_ids(&inputs) {
                    // A fluent stream may succeed in another state whatever it did in
                    // earlier ones: its calls raise the complexity, and a failure withholds
                    // it until the limit rises.
                    Some(ids) if stream.is_fluent() => {
                        let key = (s, ids);
                        if store.fluent_disabled.contains(&key) {
                            w.pruned = true;
                            continue;
                        }
                        dom_c + store.fluent_calls.get(&key).copied().unwrap_or(0)
                    }
                    Some(ids) => match store.instances.get(&(s, ids.clone(), 0)) {
                        // An eager stream is called now, once; what it certifies is real
                        // from here on and is picked up when the facts are indexed again.
                        None if stream.info.eager && dom_c < limit => {
                            let before = store.facts.len();
                            store.call(map, s, &ids, 0);
                            for (k, c) in store.facts.iter().skip(before) {
                                if *c <= limit {
                                    w.facts.entry(k.clone()).or_insert(*c);
                                }
                            }
                            changed = true;
                            let inst = &store.instances[&(s, ids, 0)];
                            if inst.exhausted {
                                done.insert((s, inputs));
                                continue;
                            }
                            dom_c + inst.num_calls
                        }
                        Some(inst) if inst.exhausted => {
                            done.insert((s, inputs));
                            continue;
                        }
                        Some(inst) if inst.disabled => {
                            w.pruned = true;
                            continue;
                        }
                        Some(inst) => dom_c + inst.num_calls,
                        None => dom_c,
                    },
                    None => dom_c,
                };
                if complexity > limit {
                    w.pruned = true;
                    continue;
                }
                done.insert((s, inputs.clone()));
                let mut outputs = Vec::new();
                for o in 0..stream.num_outputs {
                    let key = match mode {
                        _ if stream.info.optimistic_by_objects => {
                            let names = inputs
                                .iter()
                                .filter_map(|i| match *i {
                                    ObjRef::Real(v)
                                        if store.values[v as usize].as_name().is_some() =>
                                    {
                                        Some(v)
                                    }
                                    _ => None,
                                })
                                .collect();
                            OptKey::ByObjects(s, names, o)
                        }
                        OptimisticObjects::Unique => OptKey::Unique(s, inputs.clone(), o),
                        OptimisticObjects::Shared => OptKey::Shared(s, o),
                    };
                    let next = opt_keys.len() as u32;
                    let id = *opt_keys.entry(key).or_insert_with(|| {
                        w.opt_names.push(format!("#o{next}"));
                        next
                    });
                    outputs.push(ObjRef::Opt(id));
                }
                let mut full = inputs.clone();
                full.extend(outputs.iter().copied());
                let r = w.results.len();
                for c in &stream.certified {
                    let k = c.instantiate(&full);
                    if store.facts.get(&k).is_some_and(|&rc| rc <= limit) {
                        continue; // already known for real
                    }
                    w.producers.entry(k.clone()).or_default().push(r);
                    let e = w.facts.entry(k).or_insert(complexity + 1);
                    *e = (*e).min(complexity + 1);
                }
                w.results.push(OptResult {
                    stream: s,
                    inputs,
                    outputs,
                    domain,
                    complexity,
                });
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    // Function terms: evaluated now where the inputs are real, assumed otherwise.
    let index = index_of(w.facts.keys());
    for f in 0..store.functions.len() {
        let func = store.functions[f].clone();
        for inputs in bindings(&func.domain, func.num_inputs, &index) {
            let term: Key = (func.name.clone(), inputs.clone());
            match real_ids(&inputs) {
                Some(ids) => {
                    if let Some(v) = store.function_value(map, f, &ids) {
                        w.function_values.insert(term, v);
                    }
                }
                None => {
                    w.function_values
                        .insert(term.clone(), func.info.optimistic_value);
                    let domain = func.domain.iter().map(|a| a.instantiate(&inputs)).collect();
                    w.opt_functions.insert(
                        term,
                        OptFunction {
                            function: f,
                            inputs,
                            domain,
                        },
                    );
                }
            }
        }
    }
    w
}
