//! The skeleton queue: partial bindings of stream plans, refined one stream call at a time.
//!
//! A binding is a skeleton, how many of its stream-plan steps are bound, and the real
//! values chosen so far for its optimistic objects. Processing a binding takes the next
//! output of the next step's real instance (calling the stream only when no unused output
//! is left) and queues a child binding one step further; the binding itself goes back into
//! the queue to try another output later, unless the instance is exhausted. Bindings are
//! ordered by how often they were already retried, then by the expected effort of their
//! remaining steps, so fresh and nearly complete bindings go first and failing ones fade.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use super::StreamMap;
use super::extraction::{Skeleton, Step};
use super::store::{ObjRef, Store};

#[derive(Clone, Debug)]
pub(crate) struct Binding {
    pub skeleton: usize,
    pub index: usize,
    pub mapping: HashMap<u32, u32>,
    cursor: usize,
    attempts: u32,
}

struct Queued {
    key: (u32, f64, f64, u64),
    binding: Binding,
}

impl PartialEq for Queued {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Queued {}
impl Ord for Queued {
    fn cmp(&self, o: &Self) -> Ordering {
        let (a, b) = (&self.key, &o.key);
        b.0.cmp(&a.0)
            .then(b.1.total_cmp(&a.1))
            .then(b.2.total_cmp(&a.2))
            .then(b.3.cmp(&a.3))
    }
}
impl PartialOrd for Queued {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// What processing one binding produced.
pub(crate) enum Processed {
    /// Every step is bound: the caller checks and reports the plan.
    Complete(Binding),
    Progress,
    Empty,
}

#[derive(Default)]
pub(crate) struct SkeletonQueue {
    pub skeletons: Vec<Skeleton>,
    /// Skeletons no binding can complete (see [`SkeletonQueue::doomed`]): their bindings are
    /// dropped when popped.
    dead: Vec<bool>,
    heap: BinaryHeap<Queued>,
    seq: u64,
}

/// Most input tuples [`SkeletonQueue::doomed`] enumerates for one step.
const MAX_TUPLES: usize = 256;

impl SkeletonQueue {
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    pub fn contains(&self, signature: &str) -> bool {
        self.skeletons.iter().any(|s| s.signature == signature)
    }

    pub fn add(&mut self, sk: Skeleton) {
        self.skeletons.push(sk);
        self.dead.push(false);
        let b = Binding {
            skeleton: self.skeletons.len() - 1,
            index: 0,
            mapping: HashMap::new(),
            cursor: 0,
            attempts: 0,
        };
        self.push(b);
    }

    fn push(&mut self, b: Binding) {
        let sk = &self.skeletons[b.skeleton];
        let remaining: f64 = sk.step_effort[b.index.min(sk.step_effort.len())..]
            .iter()
            .sum();
        self.seq += 1;
        self.heap.push(Queued {
            key: (b.attempts, remaining, sk.opt_cost, self.seq),
            binding: b,
        });
    }

    fn real(b: &Binding, o: ObjRef) -> Option<u32> {
        match o {
            ObjRef::Real(i) => Some(i),
            ObjRef::Opt(i) => b.mapping.get(&i).copied(),
        }
    }

    /// Every real value optimistic object `o` of skeleton `sk` can take, when that set is
    /// final: its producer's instances for every possible input are exhausted. `None` when
    /// some instance may still produce more (or was never called).
    fn final_values(sk: &Skeleton, o: ObjRef, store: &Store) -> Option<Vec<u32>> {
        if let ObjRef::Real(i) = o {
            return Some(vec![i]);
        }
        let (stream, inputs, position) = sk.steps.iter().find_map(|s| match s {
            // A fluent stream's values depend on the state as well: never final.
            Step::Stream { fluents, .. } if !fluents.is_empty() => None,
            Step::Stream {
                stream,
                inputs,
                outputs,
                ..
            } => outputs
                .iter()
                .position(|x| *x == o)
                .map(|p| (*stream, inputs, p)),
            Step::Function { .. } => None,
        })?;
        let mut values = Vec::new();
        for ids in Self::tuples(sk, inputs, store)? {
            let inst = store.instances.get(&(stream, ids, 0))?;
            if !inst.exhausted {
                return None;
            }
            values.extend(inst.outputs.iter().map(|t| t[position]));
        }
        values.sort_unstable();
        values.dedup();
        Some(values)
    }

    /// The input tuples `inputs` can take (see [`Self::final_values`]), at most [`MAX_TUPLES`].
    fn tuples(sk: &Skeleton, inputs: &[ObjRef], store: &Store) -> Option<Vec<Vec<u32>>> {
        let mut tuples = vec![Vec::new()];
        for &i in inputs {
            let values = Self::final_values(sk, i, store)?;
            if tuples.len() * values.len() > MAX_TUPLES {
                return None;
            }
            tuples = tuples
                .iter()
                .flat_map(|t| {
                    values.iter().map(move |&v| {
                        let mut t = t.clone();
                        t.push(v);
                        t
                    })
                })
                .collect();
        }
        Some(tuples)
    }

    /// True when step `j` of `sk` fails whatever the bindings: for every input tuple it can
    /// be given, its instance was called, is exhausted and produced nothing. Retrying the
    /// earlier steps of such a skeleton (sampling placement after placement for a pick whose
    /// inverse kinematics has no solution) could only waste the sampling budget and fill the
    /// next search with useless objects.
    fn doomed(sk: &Skeleton, j: usize, store: &Store) -> bool {
        let Step::Stream {
            stream,
            inputs,
            fluents,
            ..
        } = &sk.steps[j]
        else {
            return false;
        };
        if !fluents.is_empty() {
            return false;
        }
        Self::tuples(sk, inputs, store).is_some_and(|tuples| {
            tuples.iter().all(|ids| {
                store
                    .instances
                    .get(&(*stream, ids.clone(), 0))
                    .is_some_and(|inst| inst.exhausted && inst.outputs.is_empty())
            })
        })
    }

    /// True when a later step of `b` whose inputs `b` already binds failed for good: its
    /// instance on those inputs is exhausted and produced nothing, so no binding grown from
    /// `b` can complete. Dropping `b` then stops the loop in which each retry samples one
    /// more placement for a pick whose inverse kinematics (inputs bound before the
    /// placement's) never had a solution, each new placement's binding dying at that pick.
    fn dead_ahead(sk: &Skeleton, b: &Binding, store: &Store) -> bool {
        sk.steps[b.index + 1..].iter().any(|step| {
            let Step::Stream {
                stream,
                inputs,
                fluents,
                ..
            } = step
            else {
                return false;
            };
            if !fluents.is_empty() {
                return false;
            }
            let Some(ids) = inputs
                .iter()
                .map(|&o| Self::real(b, o))
                .collect::<Option<Vec<_>>>()
            else {
                return false;
            };
            store
                .instances
                .get(&(*stream, ids, 0))
                .is_some_and(|inst| inst.exhausted && inst.outputs.is_empty())
        })
    }

    /// Processes the best binding.
    pub fn process_one(&mut self, store: &mut Store, map: &mut StreamMap) -> Processed {
        let Some(Queued { binding: mut b, .. }) = self.heap.pop() else {
            return Processed::Empty;
        };
        if self.dead[b.skeleton] {
            return Processed::Progress;
        }
        let sk = &self.skeletons[b.skeleton];
        if b.index == sk.steps.len() {
            return Processed::Complete(b);
        }
        if Self::dead_ahead(sk, &b, store) {
            return Processed::Progress;
        }
        match sk.steps[b.index].clone() {
            Step::Function { function, inputs } => {
                let Some(ids) = inputs
                    .iter()
                    .map(|&o| Self::real(&b, o))
                    .collect::<Option<Vec<_>>>()
                else {
                    return Processed::Progress;
                };
                if store.function_value(map, function, &ids).is_some() {
                    b.index += 1;
                    b.attempts = 0;
                    self.push(b);
                }
            }
            Step::Stream {
                stream,
                inputs,
                outputs,
                fluents,
            } => {
                let Some(ids) = inputs
                    .iter()
                    .map(|&o| Self::real(&b, o))
                    .collect::<Option<Vec<_>>>()
                else {
                    return Processed::Progress;
                };
                let Some(facts) = fluents
                    .iter()
                    .map(|(p, args)| {
                        let args = args
                            .iter()
                            .map(|&o| Self::real(&b, o))
                            .collect::<Option<Vec<_>>>()?;
                        Some((p.clone(), args))
                    })
                    .collect::<Option<Vec<_>>>()
                else {
                    return Processed::Progress;
                };
                let state = if facts.is_empty() {
                    0
                } else {
                    store.state_id(facts)
                };
                let key = (stream, ids.clone(), state);
                let have = store.instances.get(&key).map_or(0, |i| i.outputs.len());
                if b.cursor >= have {
                    let new = store.call(map, stream, &ids, state);
                    if new.is_empty() {
                        let inst = store.instances.get_mut(&key).expect("called");
                        if !inst.exhausted {
                            inst.disabled = true;
                        }
                    }
                }
                let inst = &store.instances[&key];
                if b.cursor < inst.outputs.len() {
                    let tuple = inst.outputs[b.cursor].clone();
                    let mut child = b.clone();
                    child.index += 1;
                    child.cursor = 0;
                    child.attempts = 0;
                    let mut consistent = true;
                    for (o, v) in outputs.iter().zip(&tuple) {
                        let ObjRef::Opt(i) = o else { continue };
                        if let Some(prev) = child.mapping.insert(*i, *v) {
                            consistent &= prev == *v;
                        }
                    }
                    if consistent {
                        self.push(child);
                    }
                    b.cursor += 1;
                }
                let inst = &store.instances[&key];
                if inst.exhausted && inst.outputs.is_empty() {
                    if Self::doomed(&self.skeletons[b.skeleton], b.index, store) {
                        tracing::debug!(
                            skeleton = b.skeleton,
                            step = b.index,
                            "skeleton dropped: a step fails for every binding"
                        );
                        self.dead[b.skeleton] = true;
                    }
                    return Processed::Progress;
                }
                if !(inst.exhausted && b.cursor >= inst.outputs.len()) {
                    b.attempts += 1;
                    self.push(b);
                }
            }
        }
        Processed::Progress
    }
}
