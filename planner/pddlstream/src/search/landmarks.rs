//! Fact landmarks and the landmark-count heuristic, as LAMA uses them.
//!
//! Landmarks are found on the delete relaxation of the task from its initial state, by Zhu
//! and Givan's label propagation (the h^1 landmarks of Keyder, Richter and Helmert): a
//! fact's label is the set of facts every relaxed path to it passes through, itself
//! included; an operator's label is the union of its preconditions' and each fact takes the
//! intersection over its achievers, to a fixpoint. The goal's label holds every causal fact
//! landmark of the relaxation, so each is true at some point of every real plan. A landmark
//! `p` is greedy-necessarily ordered before `q` when every first achiever of `q` (one whose
//! preconditions can be reached without `q`) has `p` as a precondition.
//!
//! The heuristic is path-dependent: a landmark is reached once it was true in a state on the
//! path, and a state's value counts the landmarks not yet reached, plus the reached ones not
//! true now that are goals or greedy-necessary predecessors of an unreached one (they must
//! be made true again). Each counts 1 (plan length, as LAMA's `adapt_costs(one)`) or the
//! cheapest cost of its achievers.

use std::collections::VecDeque;

use fixedbitset::FixedBitSet;

use super::heuristic::RelaxedHeuristic;
use crate::ground::GroundTask;

/// The landmarks of a task and the orderings the heuristic reads.
#[derive(Debug, Clone)]
pub struct LandmarkGraph {
    /// Landmark facts (basic facts of the task), in fact order.
    pub facts: Vec<usize>,
    /// Per landmark, whether it is a goal fact.
    pub is_goal: Vec<bool>,
    /// Per landmark, the landmarks it is greedy-necessarily ordered before.
    pub gn_children: Vec<Vec<usize>>,
    /// Per landmark, what it counts when it is still to be achieved.
    pub cost: Vec<f64>,
}

impl LandmarkGraph {
    /// The fact landmarks of `task` from its initial state, through `relaxed`'s operators.
    pub fn new(task: &GroundTask, relaxed: &RelaxedHeuristic, unit_costs: bool) -> Self {
        let ops = relaxed.ops();
        let n = relaxed.num_nodes();
        let Some(goal) = task.goal else {
            return Self::empty();
        };
        let mut pre_of = vec![Vec::new(); n];
        let mut add_of = vec![Vec::new(); n];
        for (i, op) in ops.iter().enumerate() {
            for &p in &op.pre {
                pre_of[p].push(i);
            }
            for &a in &op.add {
                add_of[a].push(i);
            }
        }
        // None: not (yet) reached in the relaxation.
        let mut label: Vec<Option<FixedBitSet>> = vec![None; n];
        let mut unsat: Vec<usize> = ops.iter().map(|op| op.pre.len()).collect();
        let mut queued = FixedBitSet::with_capacity(ops.len());
        let mut queue = VecDeque::new();
        let mut changed = Vec::new();
        let mut eval = crate::ground::AxiomEvaluator::new(task);
        let init = task.initial_state(&mut eval);
        for (f, l) in label.iter_mut().enumerate() {
            if relaxed.holds(f, &init) {
                let mut own = FixedBitSet::with_capacity(n);
                own.insert(f);
                *l = Some(own);
                changed.push((f, true));
            }
        }
        for (i, op) in ops.iter().enumerate() {
            if op.pre.is_empty() {
                queued.insert(i);
                queue.push_back(i);
            }
        }
        let mut union = FixedBitSet::with_capacity(n);
        loop {
            // Notify the operators whose preconditions were reached or shrank.
            for (f, first) in changed.drain(..) {
                for &o in &pre_of[f] {
                    if first {
                        unsat[o] -= 1;
                    }
                    if unsat[o] == 0 && !queued.put(o) {
                        queue.push_back(o);
                    }
                }
            }
            let Some(o) = queue.pop_front() else { break };
            queued.set(o, false);
            union.clear();
            for &p in &ops[o].pre {
                union.union_with(label[p].as_ref().expect("reached precondition"));
            }
            for &a in &ops[o].add {
                match &mut label[a] {
                    None => {
                        let mut l = union.clone();
                        l.insert(a);
                        label[a] = Some(l);
                        changed.push((a, true));
                    }
                    Some(l) => {
                        // l ∩ (union ∪ {a}), and a is in l.
                        let before = l.count_ones(..);
                        l.intersect_with(&union);
                        l.insert(a);
                        if l.count_ones(..) != before {
                            changed.push((a, false));
                        }
                    }
                }
            }
        }
        let Some(goal_label) = &label[goal] else {
            return Self::empty();
        };
        let facts: Vec<usize> = goal_label
            .ones()
            .filter(|&f| f < task.num_facts() && f != goal && !task.derived.contains(f))
            .collect();
        let mut index = vec![usize::MAX; n];
        for (i, &f) in facts.iter().enumerate() {
            index[f] = i;
        }
        let goal_facts: Vec<usize> = add_of[goal]
            .iter()
            .flat_map(|&o| ops[o].pre.iter().copied())
            .collect();
        let mut gn_children = vec![Vec::new(); facts.len()];
        let mut cost = vec![1.0; facts.len()];
        for (q, &fq) in facts.iter().enumerate() {
            // First achievers: reached, and applicable before q is.
            let first: Vec<usize> = add_of[fq]
                .iter()
                .copied()
                .filter(|&o| {
                    ops[o]
                        .pre
                        .iter()
                        .all(|&p| label[p].as_ref().is_some_and(|l| !l.contains(fq)))
                })
                .collect();
            if !unit_costs {
                // The cheapest first achiever; for one true at the start (none needed), the
                // cheapest achiever, for when it is needed again.
                let cheapest = |os: &[usize]| {
                    os.iter()
                        .map(|&o| ops[o].cost)
                        .fold(f64::INFINITY, f64::min)
                };
                cost[q] = Some(cheapest(&first))
                    .filter(|c| c.is_finite())
                    .or_else(|| Some(cheapest(&add_of[fq])).filter(|c| c.is_finite()))
                    .unwrap_or(0.0);
            }
            if init.contains(fq) || first.is_empty() {
                continue;
            }
            let mut shared: Vec<usize> = ops[first[0]].pre.clone();
            for &o in &first[1..] {
                shared.retain(|p| ops[o].pre.contains(p));
            }
            for p in shared {
                if index[p] != usize::MAX && p != fq {
                    gn_children[index[p]].push(q);
                }
            }
        }
        let is_goal = facts.iter().map(|f| goal_facts.contains(f)).collect();
        Self {
            facts,
            is_goal,
            gn_children,
            cost,
        }
    }

    fn empty() -> Self {
        Self {
            facts: Vec::new(),
            is_goal: Vec::new(),
            gn_children: Vec::new(),
            cost: Vec::new(),
        }
    }

    pub fn len(&self) -> usize {
        self.facts.len()
    }

    pub fn is_empty(&self) -> bool {
        self.facts.is_empty()
    }

    /// The landmarks reached in `state` after a path that reached `parent` (the initial
    /// state: `None`): those reached before and those true now.
    pub fn reached(&self, parent: Option<&FixedBitSet>, state: &FixedBitSet) -> FixedBitSet {
        let mut r = parent
            .cloned()
            .unwrap_or_else(|| FixedBitSet::with_capacity(self.len()));
        for (i, &f) in self.facts.iter().enumerate() {
            if state.contains(f) {
                r.insert(i);
            }
        }
        r
    }

    /// The landmark count of `state` with landmarks `reached` on its path.
    pub fn count(&self, reached: &FixedBitSet, state: &FixedBitSet) -> f64 {
        let mut h = 0.0;
        for i in 0..self.len() {
            let needed = if !reached.contains(i) {
                true
            } else if state.contains(self.facts[i]) {
                false
            } else {
                self.is_goal[i] || self.gn_children[i].iter().any(|&j| !reached.contains(j))
            };
            if needed {
                h += self.cost[i];
            }
        }
        h
    }
}
