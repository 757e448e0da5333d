//! Delete-relaxation heuristics: h_max, h_add and FF with preferred operators.
//!
//! Actions and axioms become relaxed operators (axioms cost 0). A negative condition on a
//! basic fact `d` becomes a node "d is false", true in states where `d` is false and reached
//! by the operators that delete `d`, as Fast Downward's value "not d" of `d`'s variable: an
//! action needing `(not (created ?f))` is unusable in the relaxation once `?f` is created
//! (caldera). Any real plan that makes `d` false deletes it, so h_max stays admissible.
//! Each conditional effect
//! is an operator of its own, with the action's preconditions plus the effect's condition
//! and the action's cost. Costs propagate from the state's true facts by a Dijkstra-like
//! sweep. FF takes h_add's best supporters, extracts a relaxed plan from the goal backwards,
//! and returns the cost of the actions it uses (each once, however many of its effects it
//! uses); those whose used operator is applicable in the state are the preferred operators.
//!
//! A negative condition on a derived fact `d` (what a `forall` or `not exists` compiles to)
//! is not dropped but becomes a node "d is false" of its own, reached when every rule for
//! `d` has a negative body literal whose fact is reached (rules with a positive body
//! literal can be falsified for free in the relaxation; a rule with an empty body never).
//! Without it, `(forall (?p) (incorporated ?p ?w))` in a condition would be free, and the
//! heuristic blind to it (assembly). It stays a relaxation: in any real state where `d` is
//! false each rule has a false literal, so h_max stays admissible.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use fixedbitset::FixedBitSet;

use crate::ground::GroundTask;

/// Which heuristic guides the search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum HeuristicKind {
    /// 0 everywhere (uniform-cost / Dijkstra when weight is 1).
    Blind,
    /// Admissible h_max.
    Max,
    Add,
    /// FF relaxed-plan cost, with preferred operators.
    Ff,
}

/// An exploration queue entry: cost, push order, relaxed node. The cheapest pops first and,
/// among equal costs, the one pushed last: Fast Downward's bucket queue (a stack per cost),
/// whose order decides which of equally cheap achievers becomes a fact's best supporter.
#[derive(Clone, Copy)]
struct Entry(f64, u64, usize);
impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(self.1.cmp(&o.1))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// A relaxed operator: an action (Some index) or an axiom.
pub(super) struct RelaxedOp {
    pub(super) action: Option<usize>,
    pub(super) pre: Vec<usize>,
    pub(super) add: Vec<usize>,
    pub(super) cost: f64,
}

/// Heuristic evaluator for one task, with reusable buffers.
pub struct RelaxedHeuristic {
    kind: HeuristicKind,
    ops: Vec<RelaxedOp>,
    pre_of: Vec<Vec<usize>>,
    no_pre: Vec<usize>,
    fact_cost: Vec<f64>,
    supporter: Vec<usize>,
    unsat: Vec<u32>,
    op_cost: Vec<f64>,
    heap: BinaryHeap<Entry>,
    pushes: u64,
    /// Whether one operator alone reaches the goal: then the goal's cost is final as soon as
    /// that operator is reached, and the exploration stops there (Fast Downward stops once
    /// every goal fact is reached).
    one_goal_rule: bool,
    goal_reached: bool,
    marked_fact: FixedBitSet,
    marked_op: FixedBitSet,
    marked_action: FixedBitSet,
    /// (derived fact, node of its negation), by node.
    negated: Vec<(usize, usize)>,
    n_facts: usize,
}

/// A heuristic value and the preferred operators (FF only).
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    pub h: f64,
    pub preferred: Vec<usize>,
}

impl RelaxedHeuristic {
    /// The heuristic over the actions' costs.
    pub fn new(task: &GroundTask, kind: HeuristicKind) -> Self {
        Self::with_costs(task, kind, false)
    }

    /// The heuristic with every action costing 1 where `unit_costs` (plan length, as Fast
    /// Downward's `adapt_costs(one)`), else over the actions' costs.
    pub fn with_costs(task: &GroundTask, kind: HeuristicKind, unit_costs: bool) -> Self {
        let cost_of = |a: &crate::ground::GroundAction| if unit_costs { 1.0 } else { a.cost };
        let mut ops = Vec::new();
        // Each operator's negative conditions and deletes, in step with `ops`.
        let mut neg_pre: Vec<Vec<usize>> = Vec::new();
        let mut dels: Vec<Vec<usize>> = Vec::new();
        for (i, a) in task.actions.iter().enumerate() {
            // An action with only conditional effects still counts through its effects.
            if !a.add.is_empty() || !a.delete.is_empty() || a.effects.is_empty() {
                ops.push(RelaxedOp {
                    action: Some(i),
                    pre: a.pre.clone(),
                    add: a.add.clone(),
                    cost: cost_of(a),
                });
                neg_pre.push(a.pre_neg.clone());
                dels.push(a.delete.clone());
            }
            for e in a
                .effects
                .iter()
                .filter(|e| !e.add.is_empty() || !e.delete.is_empty())
            {
                let mut pre = a.pre.clone();
                pre.extend(e.pre.iter().copied());
                ops.push(RelaxedOp {
                    action: Some(i),
                    pre,
                    add: e.add.clone(),
                    cost: cost_of(a),
                });
                let mut neg = a.pre_neg.clone();
                neg.extend(e.pre_neg.iter().copied());
                neg_pre.push(neg);
                dels.push(e.delete.clone());
            }
        }
        for ax in &task.axioms {
            ops.push(RelaxedOp {
                action: None,
                pre: ax.pre.clone(),
                add: vec![ax.head],
                cost: 0.0,
            });
            neg_pre.push(ax.pre_neg.clone());
            dels.push(Vec::new());
        }
        // "Fact d is false" nodes (ids from num_facts on) for the facts some condition needs
        // false: a basic fact's is reached by the operators that delete it (Fast Downward's
        // value "not d" of d's variable), a derived fact's by its rules' clause nodes.
        let n_facts = task.num_facts();
        let mut negated: Vec<(usize, usize)> = Vec::new();
        let mut node_of: rustc_hash::FxHashMap<usize, usize> = Default::default();
        let mut next = n_facts;
        for (op, negs) in ops.iter_mut().zip(&neg_pre) {
            for &d in negs {
                let node = *node_of.entry(d).or_insert_with(|| {
                    negated.push((d, next));
                    next += 1;
                    next - 1
                });
                op.pre.push(node);
            }
        }
        for (op, del) in ops.iter_mut().zip(&dels) {
            op.add
                .extend(del.iter().filter_map(|d| node_of.get(d).copied()));
        }
        let mut rules_of: Vec<Vec<usize>> = vec![Vec::new(); n_facts];
        for (i, ax) in task.axioms.iter().enumerate() {
            rules_of[ax.head].push(i);
        }
        for &(d, node) in negated.iter().filter(|&&(d, _)| task.derived.contains(d)) {
            let mut pre = Vec::new();
            for &r in &rules_of[d] {
                let ax = &task.axioms[r];
                if !ax.pre.is_empty() {
                    continue; // falsified for free in the relaxation
                }
                match ax.pre_neg.as_slice() {
                    [b] => pre.push(*b),
                    alternatives => {
                        // A clause node, reached by any alternative; none: never reached.
                        let clause = next;
                        next += 1;
                        pre.push(clause);
                        for &b in alternatives {
                            ops.push(RelaxedOp {
                                action: None,
                                pre: vec![b],
                                add: vec![clause],
                                cost: 0.0,
                            });
                        }
                    }
                }
            }
            ops.push(RelaxedOp {
                action: None,
                pre,
                add: vec![node],
                cost: 0.0,
            });
        }
        let n = next;
        let mut pre_of = vec![Vec::new(); n];
        let mut no_pre = Vec::new();
        for (i, op) in ops.iter_mut().enumerate() {
            op.pre.sort_unstable();
            op.pre.dedup();
            if op.pre.is_empty() {
                no_pre.push(i);
            }
            for &p in &op.pre {
                pre_of[p].push(i);
            }
        }
        let m = ops.len();
        let one_goal_rule = task
            .goal
            .is_some_and(|g| ops.iter().filter(|op| op.add.contains(&g)).count() == 1);
        Self {
            kind,
            ops,
            pre_of,
            no_pre,
            fact_cost: vec![f64::INFINITY; n],
            supporter: vec![usize::MAX; n],
            unsat: vec![0; m],
            op_cost: vec![0.0; m],
            heap: BinaryHeap::new(),
            pushes: 0,
            one_goal_rule,
            goal_reached: false,
            marked_fact: FixedBitSet::with_capacity(n),
            marked_op: FixedBitSet::with_capacity(m),
            marked_action: FixedBitSet::with_capacity(task.actions.len()),
            negated,
            n_facts,
        }
    }

    /// The relaxed operators: actions' and conditional effects', then axioms and the
    /// rules of derived facts' negations.
    pub(super) fn ops(&self) -> &[RelaxedOp] {
        &self.ops
    }

    /// Relaxed nodes: the task's facts, then derived facts' negations and their clauses.
    pub(super) fn num_nodes(&self) -> usize {
        self.fact_cost.len()
    }

    /// Whether relaxed node `f` holds in `state`: a fact, or a derived fact's negation.
    pub(super) fn holds(&self, f: usize, state: &FixedBitSet) -> bool {
        if f < self.n_facts {
            return state.contains(f);
        }
        self.negated
            .binary_search_by_key(&f, |&(_, node)| node)
            .is_ok_and(|k| !state.contains(self.negated[k].0))
    }

    pub fn kind(&self) -> HeuristicKind {
        self.kind
    }

    /// h_max or h_add costs from `state`, in Fast Downward's order: operators without
    /// preconditions first, then the state's facts; the cheapest entry pops first, the last
    /// pushed among equal costs, and a fact's supporter is the first operator that reaches
    /// it at its final cost.
    fn propagate(&mut self, state: &FixedBitSet, goal: usize, use_max: bool) {
        self.fact_cost.iter_mut().for_each(|c| *c = f64::INFINITY);
        self.heap.clear();
        self.pushes = 0;
        self.goal_reached = false;
        for (i, op) in self.ops.iter().enumerate() {
            self.unsat[i] = op.pre.len() as u32;
            self.op_cost[i] = 0.0;
        }
        for k in 0..self.no_pre.len() {
            let o = self.no_pre[k];
            self.enqueue_op_effects(o, 0.0, goal);
        }
        for f in state.ones() {
            self.reach(f, 0.0, usize::MAX);
        }
        for k in 0..self.negated.len() {
            let (d, node) = self.negated[k];
            if !state.contains(d) {
                self.reach(node, 0.0, usize::MAX);
            }
        }
        while let Some(Entry(c, _, f)) = self.heap.pop() {
            if self.goal_reached || f == goal {
                break;
            }
            if c > self.fact_cost[f] {
                continue;
            }
            for k in 0..self.pre_of[f].len() {
                let o = self.pre_of[f][k];
                self.op_cost[o] = if use_max {
                    self.op_cost[o].max(c)
                } else {
                    self.op_cost[o] + c
                };
                self.unsat[o] -= 1;
                if self.unsat[o] == 0 {
                    let base = self.op_cost[o];
                    self.enqueue_op_effects(o, base, goal);
                }
            }
        }
    }

    /// Lowers `f`'s cost to `c` through `supporter` if that is cheaper than what it has.
    fn reach(&mut self, f: usize, c: f64, supporter: usize) {
        if c < self.fact_cost[f] {
            self.fact_cost[f] = c;
            self.supporter[f] = supporter;
            self.pushes += 1;
            self.heap.push(Entry(c, self.pushes, f));
        }
    }

    fn enqueue_op_effects(&mut self, o: usize, base: f64, goal: usize) {
        let c = base + self.ops[o].cost;
        for k in 0..self.ops[o].add.len() {
            let a = self.ops[o].add[k];
            self.reach(a, c, o);
            if a == goal && self.one_goal_rule {
                self.goal_reached = true;
            }
        }
    }

    /// Evaluates `state` (which has derived facts evaluated). `h` is infinite at dead ends.
    pub fn evaluate(&mut self, task: &GroundTask, state: &FixedBitSet) -> Evaluation {
        let Some(goal) = task.goal else {
            return Evaluation {
                h: f64::INFINITY,
                preferred: Vec::new(),
            };
        };
        if self.kind == HeuristicKind::Blind {
            return Evaluation {
                h: 0.0,
                preferred: Vec::new(),
            };
        }
        self.propagate(state, goal, self.kind == HeuristicKind::Max);
        let h = self.fact_cost[goal];
        if self.kind != HeuristicKind::Ff || !h.is_finite() {
            return Evaluation {
                h,
                preferred: Vec::new(),
            };
        }
        // Relaxed plan extraction from best supporters.
        self.marked_fact.clear();
        self.marked_op.clear();
        self.marked_action.clear();
        let mut stack = vec![goal];
        let mut cost = 0.0;
        let mut preferred = Vec::new();
        while let Some(f) = stack.pop() {
            if self.marked_fact.contains(f) || self.holds(f, state) {
                continue;
            }
            self.marked_fact.insert(f);
            let o = self.supporter[f];
            if o == usize::MAX || self.marked_op.contains(o) {
                continue;
            }
            self.marked_op.insert(o);
            let op = &self.ops[o];
            if let Some(a) = op.action {
                if !self.marked_action.put(a) {
                    cost += op.cost;
                }
                // Preferred where this operator is applicable: an effect's condition too.
                if task.is_applicable(a, state) && op.pre.iter().all(|&p| self.holds(p, state)) {
                    preferred.push(a);
                }
            }
            stack.extend(op.pre.iter().copied());
        }
        preferred.sort_unstable();
        preferred.dedup();
        Evaluation { h: cost, preferred }
    }
}
