//! What the planner knows for real: the object table, the certified facts with their
//! complexity, every stream instance with its call history, and per-stream statistics.

use std::collections::{BTreeMap, HashMap};
use std::time::Instant;

use indexmap::IndexMap;

use super::interface::{StreamInfo, StreamMap};
use super::value::{Fact, Value, ValueKey};
use super::{SetupError, StreamProblem};
use crate::pddl::{Atom, GroundAtom, Term};

/// A real object (index into the object table) or an optimistic placeholder of one
/// optimistic round.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum ObjRef {
    Real(u32),
    Opt(u32),
}

/// A fact over object references.
pub(crate) type Key = (String, Vec<ObjRef>);

/// Term of a compiled stream atom.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum STerm {
    Var(usize),
    Obj(ObjRef),
}

#[derive(Clone, Debug)]
pub(crate) struct SAtom {
    pub predicate: String,
    pub args: Vec<STerm>,
}

impl SAtom {
    pub fn instantiate(&self, binding: &[ObjRef]) -> Key {
        let args = self
            .args
            .iter()
            .map(|t| match t {
                STerm::Var(v) => binding[*v],
                STerm::Obj(o) => *o,
            })
            .collect();
        (self.predicate.clone(), args)
    }
}

/// A stream or function schema with variables numbered: inputs first, then outputs.
#[derive(Clone, Debug)]
pub(crate) struct CompiledStream {
    pub name: String,
    pub num_inputs: usize,
    pub num_outputs: usize,
    pub domain: Vec<SAtom>,
    pub certified: Vec<SAtom>,
    /// Predicates of the state a fluent stream reads; empty for the others.
    pub fluents: Vec<String>,
    pub info: StreamInfo,
}

impl CompiledStream {
    pub fn is_fluent(&self) -> bool {
        !self.fluents.is_empty()
    }
}

/// A fact over real objects.
pub(crate) type RealFact = (String, Vec<u32>);

/// A stream applied to real inputs, in a state: the index of the fluent facts it was given
/// in [`Store::states`] (0, no facts, for a stream that reads none).
pub(crate) type InstanceKey = (usize, Vec<u32>, u32);

/// Call history of one real stream instance (a stream applied to real inputs).
#[derive(Clone, Debug, Default)]
pub(crate) struct Instance {
    pub num_calls: u32,
    pub exhausted: bool,
    /// Until the next complexity increase, no optimistic result is offered for it.
    pub disabled: bool,
    pub outputs: Vec<Vec<u32>>,
}

/// Calls, successes and time of one stream or function.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StreamStats {
    pub calls: u64,
    /// Calls that yielded at least one new output (a test that held; a defined function).
    pub successes: u64,
    pub outputs: u64,
    pub seconds: f64,
}

impl StreamStats {
    /// Success probability, smoothed towards the prior with the weight of one call.
    pub fn p_success(&self, prior: f64) -> f64 {
        (self.successes as f64 + prior) / (self.calls as f64 + 1.0)
    }
}

pub(crate) struct Store {
    pub names: Vec<String>,
    pub values: Vec<Value>,
    index: HashMap<ValueKey, u32>,
    pub by_name: HashMap<String, u32>,
    pub facts: IndexMap<Key, u32>,
    pub streams: Vec<CompiledStream>,
    pub functions: Vec<CompiledStream>,
    pub instances: IndexMap<InstanceKey, Instance>,
    /// The fluent facts fluent-stream instances were given, each set sorted; 0 is empty.
    pub states: indexmap::IndexSet<Vec<RealFact>>,
    /// Calls of each fluent stream on each input tuple, whatever the state: what raises the
    /// complexity of its next optimistic result.
    pub fluent_calls: HashMap<(usize, Vec<u32>), u32>,
    /// Fluent streams' input tuples that came back empty in some state: offered no
    /// optimistic result until the next complexity increase (PDDLStream blocks a fluent
    /// instance by its inputs the same way, since the optimistic problem has no states).
    pub fluent_disabled: std::collections::HashSet<(usize, Vec<u32>)>,
    pub function_cache: IndexMap<(usize, Vec<u32>), Option<f64>>,
    pub stats: BTreeMap<String, StreamStats>,
    pub calls_made: u64,
}

fn compile_atom(
    a: &Atom,
    vars: &[String],
    constants: &HashMap<String, u32>,
    what: &str,
) -> Result<SAtom, SetupError> {
    let mut args = Vec::new();
    for t in &a.args {
        args.push(match t {
            Term::Var(v) => {
                STerm::Var(
                    vars.iter()
                        .position(|x| x == v)
                        .ok_or_else(|| SetupError::Stream {
                            stream: what.to_string(),
                            message: format!("variable {v} in {a} is not declared"),
                        })?,
                )
            }
            Term::Const(c) => STerm::Obj(ObjRef::Real(*constants.get(c).ok_or_else(|| {
                SetupError::Stream {
                    stream: what.to_string(),
                    message: format!("constant {c} in {a} is not a domain constant"),
                }
            })?)),
        });
    }
    Ok(SAtom {
        predicate: a.predicate.clone(),
        args,
    })
}

impl Store {
    pub fn new(problem: &StreamProblem, map: &StreamMap) -> Result<Store, SetupError> {
        let mut store = Store {
            names: Vec::new(),
            values: Vec::new(),
            index: HashMap::new(),
            by_name: HashMap::new(),
            facts: IndexMap::new(),
            streams: Vec::new(),
            functions: Vec::new(),
            instances: IndexMap::new(),
            states: std::iter::once(Vec::new()).collect(),
            fluent_calls: HashMap::new(),
            fluent_disabled: Default::default(),
            function_cache: IndexMap::new(),
            stats: BTreeMap::new(),
            calls_made: 0,
        };
        let d = &problem.domain;
        for c in &d.constants {
            store.intern(&Value::name(&c.name));
        }
        let constants = store.by_name.clone();
        let arity = |p: &str| {
            d.predicates
                .iter()
                .find(|x| x.name == p)
                .map(|x| x.params.len())
        };
        let sf = &problem.streams;
        for s in &sf.streams {
            if !map.streams.contains_key(&s.name) {
                return Err(SetupError::MissingImplementation(s.name.clone()));
            }
            let vars: Vec<String> = s.inputs.iter().chain(&s.outputs).cloned().collect();
            for a in s.domain.iter().chain(&s.certified) {
                if arity(&a.predicate) != Some(a.args.len()) {
                    return Err(SetupError::UndeclaredPredicate {
                        file: sf.file.clone(),
                        line: s.line,
                        atom: a.to_string(),
                    });
                }
            }
            for v in &s.inputs {
                if !s
                    .domain
                    .iter()
                    .any(|a| a.args.contains(&Term::Var(v.clone())))
                {
                    return Err(SetupError::Stream {
                        stream: s.name.clone(),
                        message: format!(
                            "input {v} appears in no :domain fact, so it cannot be bound"
                        ),
                    });
                }
            }
            for f in &s.fluents {
                if arity(f).is_none() {
                    return Err(SetupError::Stream {
                        stream: s.name.clone(),
                        message: format!("fluent {f} is not a predicate of the domain"),
                    });
                }
            }
            let reads = map.streams[&s.name].reads_fluents();
            let declared = !s.fluents.is_empty();
            if reads != declared {
                return Err(SetupError::Stream {
                    stream: s.name.clone(),
                    message: if reads {
                        "its implementation reads the state, but the stream file declares no :fluents".into()
                    } else {
                        "the stream file declares :fluents, but its implementation does not read them (register it as a FluentStream)".into()
                    },
                });
            }
            store.streams.push(CompiledStream {
                name: s.name.clone(),
                num_inputs: s.inputs.len(),
                num_outputs: s.outputs.len(),
                domain: s
                    .domain
                    .iter()
                    .map(|a| compile_atom(a, &vars, &constants, &s.name))
                    .collect::<Result<_, _>>()?,
                certified: s
                    .certified
                    .iter()
                    .map(|a| compile_atom(a, &vars, &constants, &s.name))
                    .collect::<Result<_, _>>()?,
                fluents: s.fluents.clone(),
                info: map.info_of(&s.name),
            });
            store.stats.insert(s.name.clone(), StreamStats::default());
        }
        // A fluent stream's outputs hold only in the state it was given, so no other stream
        // may take them as inputs: nothing would tell it in which state they hold.
        for fs in store.streams.iter().filter(|s| s.is_fluent()) {
            let first_output = fs.num_inputs;
            for c in &fs.certified {
                let mentions_output = c
                    .args
                    .iter()
                    .any(|t| matches!(t, STerm::Var(v) if *v >= first_output));
                let used = store
                    .streams
                    .iter()
                    .flat_map(|s| &s.domain)
                    .any(|a| a.predicate == c.predicate);
                if mentions_output && used {
                    return Err(SetupError::Stream {
                        stream: fs.name.clone(),
                        message: format!(
                            "it reads the state, so its output in ({} ..) cannot be the input of another stream",
                            c.predicate
                        ),
                    });
                }
            }
        }
        for f in &sf.functions {
            if !map.functions.contains_key(&f.name) {
                return Err(SetupError::MissingImplementation(f.name.clone()));
            }
            if !d
                .functions
                .iter()
                .any(|(n, k)| *n == f.name && *k == f.params.len())
            {
                return Err(SetupError::UndeclaredPredicate {
                    file: sf.file.clone(),
                    line: f.line,
                    atom: format!("({} ..)", f.name),
                });
            }
            store.functions.push(CompiledStream {
                name: f.name.clone(),
                num_inputs: f.params.len(),
                num_outputs: 0,
                domain: f
                    .domain
                    .iter()
                    .map(|a| compile_atom(a, &f.params, &constants, &f.name))
                    .collect::<Result<_, _>>()?,
                certified: Vec::new(),
                fluents: Vec::new(),
                info: map.info_of(&f.name),
            });
            store.stats.insert(f.name.clone(), StreamStats::default());
        }
        for fact in &problem.init {
            if arity(&fact.predicate) != Some(fact.args.len()) {
                return Err(SetupError::BadInitFact(fact.to_string()));
            }
            let key = store.real_key(fact);
            store.facts.insert(key, 0);
        }
        Ok(store)
    }

    pub fn intern(&mut self, v: &Value) -> u32 {
        let k = v.key();
        if let Some(&i) = self.index.get(&k) {
            return i;
        }
        let i = self.values.len() as u32;
        let name = match v {
            Value::Name(n) => n.to_string(),
            _ => format!("#v{i}"),
        };
        self.by_name.insert(name.clone(), i);
        self.names.push(name);
        self.values.push(v.clone());
        self.index.insert(k, i);
        i
    }

    pub fn real_key(&mut self, f: &Fact) -> Key {
        (
            f.predicate.clone(),
            f.args
                .iter()
                .map(|v| ObjRef::Real(self.intern(v)))
                .collect(),
        )
    }

    pub fn ground_atom(&self, k: &Key, opt_names: &[String]) -> GroundAtom {
        GroundAtom {
            predicate: k.0.clone(),
            args: k.1.iter().map(|o| self.ref_name(*o, opt_names)).collect(),
        }
    }

    pub fn ref_name(&self, o: ObjRef, opt_names: &[String]) -> String {
        match o {
            ObjRef::Real(i) => self.names[i as usize].clone(),
            ObjRef::Opt(i) => opt_names[i as usize].clone(),
        }
    }

    /// Largest complexity among real facts (`None` if one is missing).
    pub fn complexity_of(&self, keys: &[Key]) -> Option<u32> {
        keys.iter()
            .try_fold(0, |m, k| self.facts.get(k).map(|&c| m.max(c)))
    }

    fn add_fact(&mut self, k: Key, complexity: u32) {
        let e = self.facts.entry(k).or_insert(complexity);
        *e = (*e).min(complexity);
    }

    /// Calls a real instance once, in state `state` (an index into [`Self::states`]; 0 for
    /// a stream that reads none). Returns the indices (into its outputs) of new tuples.
    /// The facts a fluent stream certifies hold only in its state: they are not added to
    /// the real facts (see [`Self::certified_by`]).
    pub fn call(
        &mut self,
        map: &mut StreamMap,
        stream: usize,
        inputs: &[u32],
        state: u32,
    ) -> std::ops::Range<usize> {
        let key = (stream, inputs.to_vec(), state);
        let inst = self.instances.entry(key.clone()).or_default();
        let before = inst.outputs.len();
        if inst.exhausted {
            return before..before;
        }
        let s = &self.streams[stream];
        let values: Vec<Value> = inputs
            .iter()
            .map(|&i| self.values[i as usize].clone())
            .collect();
        let fluent = s.is_fluent();
        let fluents: Vec<Fact> = self.states[state as usize]
            .iter()
            .map(|(p, args)| Fact {
                predicate: p.clone(),
                args: args
                    .iter()
                    .map(|&i| self.values[i as usize].clone())
                    .collect(),
            })
            .collect();
        let imp = map.streams.get_mut(&s.name).expect("checked at setup");
        let t0 = Instant::now();
        let result = if fluent {
            imp.call_in_state(&values, &fluents)
        } else {
            imp.call(&values)
        };
        let dt = t0.elapsed().as_secs_f64();
        self.calls_made += 1;
        let binding_in: Vec<ObjRef> = inputs.iter().map(|&i| ObjRef::Real(i)).collect();
        let domain: Vec<Key> = s
            .domain
            .iter()
            .map(|a| a.instantiate(&binding_in))
            .collect();
        let dom_c = self.complexity_of(&domain).unwrap_or(0);
        let (num_outputs, certified, name) = (s.num_outputs, s.certified.clone(), s.name.clone());
        let call_index = self.instances[&key].num_calls;
        let complexity = dom_c + call_index + 1;
        let mut fresh = Vec::new();
        for tuple in &result.outputs {
            if tuple.len() != num_outputs {
                tracing::warn!(stream = %name, got = tuple.len(), expected = num_outputs, "stream returned a tuple of the wrong arity; ignored");
                continue;
            }
            let ids: Vec<u32> = tuple.iter().map(|v| self.intern(v)).collect();
            if self.instances[&key].outputs.contains(&ids) || fresh.contains(&ids) {
                continue;
            }
            fresh.push(ids);
        }
        if fluent {
            *self
                .fluent_calls
                .entry((stream, inputs.to_vec()))
                .or_default() += 1;
            if fresh.is_empty() {
                self.fluent_disabled.insert((stream, inputs.to_vec()));
            }
        } else {
            for ids in &fresh {
                let mut b = binding_in.clone();
                b.extend(ids.iter().map(|&i| ObjRef::Real(i)));
                for c in &certified {
                    let k = c.instantiate(&b);
                    self.add_fact(k, complexity);
                }
            }
        }
        let inst = self.instances.get_mut(&key).expect("inserted");
        inst.num_calls += 1;
        inst.exhausted |= result.exhausted;
        let n_new = fresh.len();
        inst.outputs.extend(fresh);
        let st = self.stats.get_mut(&name).expect("registered");
        st.calls += 1;
        st.successes += u64::from(n_new > 0);
        st.outputs += n_new as u64;
        st.seconds += dt;
        tracing::debug!(stream = %name, ?inputs, state, new = n_new, "stream call");
        before..before + n_new
    }

    /// The facts stream `stream` certifies for real `inputs` and `outputs`.
    pub fn certified_by(&self, stream: usize, inputs: &[u32], outputs: &[u32]) -> Vec<Key> {
        let b: Vec<ObjRef> = inputs
            .iter()
            .chain(outputs)
            .map(|&i| ObjRef::Real(i))
            .collect();
        self.streams[stream]
            .certified
            .iter()
            .map(|c| c.instantiate(&b))
            .collect()
    }

    /// The index of a set of fluent facts in [`Self::states`], added if new.
    pub fn state_id(&mut self, mut facts: Vec<RealFact>) -> u32 {
        facts.sort();
        facts.dedup();
        self.states.insert_full(facts).0 as u32
    }

    /// Value of a function on real inputs, evaluated once and cached.
    pub fn function_value(&mut self, map: &mut StreamMap, f: usize, inputs: &[u32]) -> Option<f64> {
        let key = (f, inputs.to_vec());
        if let Some(v) = self.function_cache.get(&key) {
            return *v;
        }
        let name = self.functions[f].name.clone();
        let values: Vec<Value> = inputs
            .iter()
            .map(|&i| self.values[i as usize].clone())
            .collect();
        let t0 = Instant::now();
        let v = map
            .functions
            .get_mut(&name)
            .expect("checked at setup")
            .evaluate(&values)
            .filter(|x| x.is_finite());
        let st = self.stats.get_mut(&name).expect("registered");
        st.calls += 1;
        st.successes += u64::from(v.is_some());
        st.seconds += t0.elapsed().as_secs_f64();
        self.calls_made += 1;
        self.function_cache.insert(key, v);
        v
    }

    /// Expected effort of one call of a stream: overhead over the estimated success rate.
    pub fn effort(&self, stream: &CompiledStream, unit: bool) -> f64 {
        if unit {
            return 1.0;
        }
        stream.info.overhead / self.p_success(stream).max(1e-3)
    }

    /// A stream's success rate so far, smoothed towards its prior.
    pub fn p_success(&self, stream: &CompiledStream) -> f64 {
        self.stats
            .get(&stream.name)
            .map_or(stream.info.p_success, |s| {
                s.p_success(stream.info.p_success)
            })
    }

    pub fn enable_all(&mut self) {
        for inst in self.instances.values_mut() {
            inst.disabled = false;
        }
        self.fluent_disabled.clear();
    }

    pub fn any_disabled(&self) -> bool {
        !self.fluent_disabled.is_empty()
            || self.instances.values().any(|i| i.disabled && !i.exhausted)
    }
}
