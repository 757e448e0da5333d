//! Heuristic state-space search over a ground task.
//!
//! Two best-first schemes in the manner of Fast Downward:
//! - eager: successors are evaluated when generated; the open list is ordered by
//!   `g + w*h` (A* at weight 1, greedy when no weight is given), ties broken by lower `h`
//!   and then first in; closed states are reopened when reached more cheaply, so A* with an
//!   admissible heuristic returns optimal plans;
//! - lazy: successors enter the open list with their parent's value and are evaluated only
//!   when popped, which saves heuristic calls where branching is high.
//!
//! Greedy search (no weight) never reopens a state: its order ignores g, and reopening only
//! re-expands what was expanded, as Fast Downward's greedy searches do by default.
//!
//! With preferred operators, a second open list holds only successors reached by them. With
//! landmarks (LAMA), the landmark count orders two more lists of its own (all successors,
//! preferred ones). The lists take turns, the one used least first (the first on ties), and
//! the preferred ones get a boost of 1000 turns whenever a heuristic finds a new best value.
//! `lama-first` is Fast Downward's alias of that name: lazy greedy search with FF and the
//! landmark count, FF's preferred operators, every action counted 1 (`cost_type=one`).

mod heuristic;
mod landmarks;

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

use fixedbitset::FixedBitSet;
use rustc_hash::FxHashMap;

pub use heuristic::{Evaluation, HeuristicKind, RelaxedHeuristic};
pub use landmarks::LandmarkGraph;

use crate::ground::{AxiomEvaluator, GroundTask};

/// Eager or lazy evaluation of successors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SearchAlgorithm {
    Eager,
    Lazy,
}

/// Search configuration. See [`SearchConfig::from_name`] for the Fast Downward-style aliases.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SearchConfig {
    pub algorithm: SearchAlgorithm,
    pub heuristic: HeuristicKind,
    /// `f = g + weight * h`; `None` orders by `h` alone (greedy best-first).
    pub weight: Option<f64>,
    pub preferred_operators: bool,
    /// Also guide by the landmark count (its own open lists beside the heuristic's).
    #[serde(default)]
    pub landmarks: bool,
    /// Heuristics and `g` count every action 1 (plan length); plans still report their
    /// real cost.
    #[serde(default)]
    pub unit_costs: bool,
    pub max_expansions: Option<usize>,
    pub max_time: Option<Duration>,
}

/// Why [`SearchConfig::from_name`] rejected a name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown planner configuration `{0}` (expected lama-first, ff-astar, ff-wastarN, ff-lazy-wastarN, ff-gbfs, ff-lazy-gbfs, hmax-astar or blind-astar)"
)]
pub struct UnknownConfig(pub String);

impl SearchConfig {
    /// Eager A* with FF (not admissible; what PDDLStream calls `ff-astar`).
    pub fn ff_astar() -> Self {
        Self::ff_wastar(1.0)
    }

    /// Eager weighted A* with FF and preferred operators (`ff-wastarW`).
    pub fn ff_wastar(weight: f64) -> Self {
        Self {
            algorithm: SearchAlgorithm::Eager,
            heuristic: HeuristicKind::Ff,
            weight: Some(weight),
            preferred_operators: weight > 1.0,
            landmarks: false,
            unit_costs: false,
            max_expansions: None,
            max_time: None,
        }
    }

    /// Lazy weighted A* with FF and preferred operators.
    pub fn ff_lazy_wastar(weight: f64) -> Self {
        Self {
            algorithm: SearchAlgorithm::Lazy,
            preferred_operators: true,
            ..Self::ff_wastar(weight)
        }
    }

    /// Greedy best-first search with FF and preferred operators.
    pub fn ff_gbfs(algorithm: SearchAlgorithm) -> Self {
        Self {
            algorithm,
            weight: None,
            preferred_operators: true,
            ..Self::ff_wastar(1.0)
        }
    }

    /// Optimal: eager A* with the admissible h_max.
    pub fn optimal() -> Self {
        Self {
            heuristic: HeuristicKind::Max,
            preferred_operators: false,
            ..Self::ff_wastar(1.0)
        }
    }

    /// LAMA's first iteration (Fast Downward's `lama-first`): lazy greedy best-first search
    /// with FF and the landmark count, FF's preferred operators, every action counted 1.
    pub fn lama_first() -> Self {
        Self {
            landmarks: true,
            unit_costs: true,
            ..Self::ff_gbfs(SearchAlgorithm::Lazy)
        }
    }

    /// Parses `lama-first`, `ff-astar`, `ff-wastar3`, `ff-lazy-wastar2`, `ff-gbfs`,
    /// `ff-lazy-gbfs`, `hmax-astar`, `blind-astar`.
    pub fn from_name(name: &str) -> Result<Self, UnknownConfig> {
        let bad = || UnknownConfig(name.to_string());
        let weight = |rest: &str| -> Result<f64, UnknownConfig> {
            let w: f64 = rest.parse().map_err(|_| bad())?;
            if w >= 1.0 && w.is_finite() {
                Ok(w)
            } else {
                Err(bad())
            }
        };
        Ok(match name {
            "lama-first" => Self::lama_first(),
            "ff-astar" => Self::ff_astar(),
            "ff-gbfs" | "ff-eager" => Self::ff_gbfs(SearchAlgorithm::Eager),
            "ff-lazy-gbfs" | "ff-lazy" => Self::ff_gbfs(SearchAlgorithm::Lazy),
            "hmax-astar" => Self::optimal(),
            "blind-astar" => Self {
                heuristic: HeuristicKind::Blind,
                ..Self::optimal()
            },
            n if n.starts_with("ff-lazy-wastar") => {
                Self::ff_lazy_wastar(weight(&n["ff-lazy-wastar".len()..])?)
            }
            n if n.starts_with("ff-wastar") => Self::ff_wastar(weight(&n["ff-wastar".len()..])?),
            _ => return Err(bad()),
        })
    }
}

/// How a search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SearchStatus {
    Solved,
    /// The whole reachable space was searched (or the goal is relaxed-unreachable).
    Unsolvable,
    /// Expansion or time limit reached.
    LimitReached,
}

/// Counters of one search.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SearchStats {
    pub expanded: usize,
    pub evaluated: usize,
    pub generated: usize,
    pub seconds: f64,
}

/// A plan as ground action indices, with its cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub actions: Vec<usize>,
    pub cost: f64,
}

/// Result of [`search`].
#[derive(Debug, Clone)]
pub struct SearchOutcome {
    pub status: SearchStatus,
    pub plan: Option<Plan>,
    pub stats: SearchStats,
}

#[derive(Clone, Copy)]
struct OpenEntry {
    f: f64,
    h: f64,
    order: u64,
    node: usize,
    /// Lazy search: the action to apply to `node` (usize::MAX: `node` itself).
    action: usize,
    g: f64,
}
impl PartialEq for OpenEntry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for OpenEntry {}
impl Ord for OpenEntry {
    fn cmp(&self, o: &Self) -> Ordering {
        // BinaryHeap is a max-heap: reverse so the smallest (f, h, order) pops first.
        o.f.total_cmp(&self.f)
            .then(o.h.total_cmp(&self.h))
            .then(o.order.cmp(&self.order))
    }
}
impl PartialOrd for OpenEntry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Open lists taking turns: per heuristic (the relaxed one, then the landmark count), one
/// of all entries and, with preferred operators, one of the preferred ones only.
struct OpenLists {
    lists: Vec<BinaryHeap<OpenEntry>>,
    /// Per list: which heuristic orders it (0 relaxed, 1 landmarks), and preferred only.
    kinds: Vec<(usize, bool)>,
    priority: Vec<i64>,
    counter: u64,
}

impl OpenLists {
    fn new(use_preferred: bool, landmarks: bool) -> Self {
        let mut kinds = Vec::new();
        for h in 0..if landmarks { 2 } else { 1 } {
            kinds.push((h, false));
            if use_preferred {
                kinds.push((h, true));
            }
        }
        Self {
            lists: kinds.iter().map(|_| BinaryHeap::new()).collect(),
            priority: vec![0; kinds.len()],
            kinds,
            counter: 0,
        }
    }
    /// Pushes `e` into every list it belongs to, keyed by `keys[h]` = (f, h) of heuristic h.
    fn push(&mut self, mut e: OpenEntry, keys: [(f64, f64); 2], preferred: bool) {
        self.counter += 1;
        e.order = self.counter;
        for (list, &(h, only_preferred)) in self.lists.iter_mut().zip(&self.kinds) {
            if preferred || !only_preferred {
                (e.f, e.h) = keys[h];
                list.push(e);
            }
        }
    }
    fn pop(&mut self) -> Option<OpenEntry> {
        let mut best: Option<usize> = None;
        for i in 0..self.lists.len() {
            if !self.lists[i].is_empty() && best.is_none_or(|b| self.priority[i] < self.priority[b])
            {
                best = Some(i);
            }
        }
        let b = best?;
        self.priority[b] += 1;
        self.lists[b].pop()
    }
    fn boost_preferred(&mut self) {
        for (p, &(_, only_preferred)) in self.priority.iter_mut().zip(&self.kinds) {
            if only_preferred {
                *p -= 1000;
            }
        }
    }
}

/// Successor generation indexed by each action's first precondition.
struct Applicable {
    by_first: Vec<Vec<usize>>,
    always: Vec<usize>,
}

impl Applicable {
    fn new(task: &GroundTask) -> Self {
        let mut by_first = vec![Vec::new(); task.num_facts()];
        let mut always = Vec::new();
        for (i, a) in task.actions.iter().enumerate() {
            match a.pre.first() {
                Some(&f) => by_first[f].push(i),
                None => always.push(i),
            }
        }
        Self { by_first, always }
    }
    fn collect(&self, task: &GroundTask, state: &FixedBitSet, out: &mut Vec<usize>) {
        out.clear();
        out.extend(
            self.always
                .iter()
                .copied()
                .filter(|&a| task.is_applicable(a, state)),
        );
        for f in state.ones() {
            out.extend(
                self.by_first[f]
                    .iter()
                    .copied()
                    .filter(|&a| task.is_applicable(a, state)),
            );
        }
        // Deterministic order regardless of bit order within facts.
        out.sort_unstable();
    }
}

struct Node {
    parent: usize,
    action: usize,
    /// Cost of the path by parent links, as the search counts it (1 an action with
    /// `unit_costs`).
    g: f64,
    h: f64,
    /// Landmark count (0 without landmarks).
    lm: f64,
}

struct Space {
    states: Vec<FixedBitSet>,
    index: FxHashMap<FixedBitSet, usize>,
    nodes: Vec<Node>,
    /// Per node, the landmarks reached on its path (empty without landmarks).
    reached: Vec<FixedBitSet>,
}

impl Space {
    /// The path to `n` by parent links. Its cost is summed along that path, not read from
    /// `n`'s g: when an ancestor is reached more cheaply later, its parent link and g change
    /// while the g of descendants already generated keeps the old value.
    fn plan(&self, task: &GroundTask, mut n: usize) -> Plan {
        let mut actions = Vec::new();
        while self.nodes[n].parent != usize::MAX {
            actions.push(self.nodes[n].action);
            n = self.nodes[n].parent;
        }
        actions.reverse();
        let cost = actions.iter().map(|&a| task.actions[a].cost).sum();
        Plan { actions, cost }
    }
    fn insert(&mut self, s: FixedBitSet, node: Node, reached: FixedBitSet) -> usize {
        let id = self.nodes.len();
        self.index.insert(s.clone(), id);
        self.states.push(s);
        self.nodes.push(node);
        self.reached.push(reached);
        id
    }
}

fn priority(cfg: &SearchConfig, g: f64, h: f64) -> f64 {
    match cfg.weight {
        Some(w) => g + w * h,
        None => h,
    }
}

/// What guides a search: the relaxed heuristic and, with landmarks, the landmark count.
struct Guidance {
    heur: RelaxedHeuristic,
    landmarks: Option<LandmarkGraph>,
}

/// One state's values: the relaxed heuristic's evaluation, the landmark count and the
/// landmarks reached on the path that evaluated it.
struct Values {
    ev: Evaluation,
    lm: f64,
    reached: FixedBitSet,
}

impl Guidance {
    fn evaluate(
        &mut self,
        task: &GroundTask,
        state: &FixedBitSet,
        parent_reached: Option<&FixedBitSet>,
    ) -> Values {
        let ev = self.heur.evaluate(task, state);
        let (lm, reached) = match &self.landmarks {
            Some(g) => {
                let r = g.reached(parent_reached, state);
                (g.count(&r, state), r)
            }
            None => (0.0, FixedBitSet::new()),
        };
        Values { ev, lm, reached }
    }
}

/// Searches `task` for a plan from its init to its goal.
pub fn search(task: &GroundTask, config: &SearchConfig) -> SearchOutcome {
    let start = Instant::now();
    let mut stats = SearchStats::default();
    let finish = |status, plan, mut stats: SearchStats| {
        stats.seconds = start.elapsed().as_secs_f64();
        SearchOutcome {
            status,
            plan,
            stats,
        }
    };
    if task.goal.is_none() {
        return finish(SearchStatus::Unsolvable, None, stats);
    }
    let mut axioms = AxiomEvaluator::new(task);
    let heur = RelaxedHeuristic::with_costs(task, config.heuristic, config.unit_costs);
    let landmarks = config
        .landmarks
        .then(|| LandmarkGraph::new(task, &heur, config.unit_costs));
    let mut guide = Guidance { heur, landmarks };
    let step_cost = |a: usize| {
        if config.unit_costs {
            1.0
        } else {
            task.actions[a].cost
        }
    };
    let applicable = Applicable::new(task);
    let init = task.initial_state(&mut axioms);
    let v0 = guide.evaluate(task, &init, None);
    stats.evaluated += 1;
    if !v0.ev.h.is_finite() {
        return finish(SearchStatus::Unsolvable, None, stats);
    }
    let mut space = Space {
        states: Vec::new(),
        index: FxHashMap::default(),
        nodes: Vec::new(),
        reached: Vec::new(),
    };
    let root = space.insert(
        init,
        Node {
            parent: usize::MAX,
            action: usize::MAX,
            g: 0.0,
            h: v0.ev.h,
            lm: v0.lm,
        },
        v0.reached,
    );
    let mut preferred_of: FxHashMap<usize, Vec<usize>> = FxHashMap::default();
    preferred_of.insert(root, v0.ev.preferred);
    let mut open = OpenLists::new(
        config.preferred_operators && config.heuristic == HeuristicKind::Ff,
        config.landmarks,
    );
    // Best values seen of each heuristic: a new best of either boosts the preferred lists.
    let mut best = [space.nodes[root].h, space.nodes[root].lm];
    let mut progress = |h: f64, lm: f64| {
        let better = h < best[0] || lm < best[1];
        best = [best[0].min(h), best[1].min(lm)];
        better
    };
    let keys =
        |g: f64, h: f64, lm: f64| [(priority(config, g, h), h), (priority(config, g, lm), lm)];
    let mut succ = Vec::new();
    let lazy = config.algorithm == SearchAlgorithm::Lazy;
    // A state reached again more cheaply is reopened by (weighted) A*, not by greedy search,
    // whose order ignores g (Fast Downward's defaults: reopen_closed only for A* variants).
    let reopen = config.weight.is_some();
    let limit_hit = |stats: &SearchStats| {
        config.max_expansions.is_some_and(|m| stats.expanded >= m)
            // Every expansion: one evaluation can take milliseconds where there are
            // 100,000 actions (caldera), and a clock read costs tens of nanoseconds.
            || config.max_time.is_some_and(|t| start.elapsed() >= t)
    };
    // Expands `node`: pushes its successors unevaluated, with the parent's values.
    macro_rules! expand_lazy {
        ($node:expr) => {{
            let n = $node;
            let prefs = preferred_of.remove(&n).unwrap_or_default();
            applicable.collect(task, &space.states[n], &mut succ);
            let Node { g, h, lm, .. } = space.nodes[n];
            for &a in &succ {
                let g2 = g + step_cost(a);
                stats.generated += 1;
                let e = OpenEntry {
                    f: 0.0,
                    h: 0.0,
                    order: 0,
                    node: n,
                    action: a,
                    g: g2,
                };
                open.push(e, keys(g2, h, lm), prefs.contains(&a));
            }
        }};
    }
    if lazy {
        if task.is_goal(&space.states[root]) {
            return finish(SearchStatus::Solved, Some(space.plan(task, root)), stats);
        }
        stats.expanded += 1;
        expand_lazy!(root);
        while let Some(e) = open.pop() {
            if limit_hit(&stats) {
                return finish(SearchStatus::LimitReached, None, stats);
            }
            let s = task.successor(e.action, &space.states[e.node], &mut axioms);
            // The parent's g now, not when the entry was queued: it may have been reached
            // more cheaply since.
            let g = space.nodes[e.node].g + step_cost(e.action);
            let id = match space.index.get(&s) {
                Some(&m) if !reopen || space.nodes[m].g <= g => continue,
                Some(&m) => {
                    space.nodes[m].parent = e.node;
                    space.nodes[m].action = e.action;
                    space.nodes[m].g = g;
                    if let Some(lg) = &guide.landmarks {
                        // Reached on every path that got here: the new path's and the old.
                        let mut r = lg.reached(Some(&space.reached[e.node]), &space.states[m]);
                        r.intersect_with(&space.reached[m]);
                        space.nodes[m].lm = lg.count(&r, &space.states[m]);
                        space.reached[m] = r;
                    }
                    m
                }
                None => {
                    let v = guide.evaluate(task, &s, Some(&space.reached[e.node]));
                    stats.evaluated += 1;
                    let id = space.insert(
                        s,
                        Node {
                            parent: e.node,
                            action: e.action,
                            g,
                            h: v.ev.h,
                            lm: v.lm,
                        },
                        v.reached,
                    );
                    preferred_of.insert(id, v.ev.preferred);
                    id
                }
            };
            let Node { h, lm, .. } = space.nodes[id];
            if !h.is_finite() {
                continue;
            }
            if task.is_goal(&space.states[id]) {
                return finish(SearchStatus::Solved, Some(space.plan(task, id)), stats);
            }
            if progress(h, lm) {
                open.boost_preferred();
            }
            stats.expanded += 1;
            expand_lazy!(id);
        }
        return finish(SearchStatus::Unsolvable, None, stats);
    }
    open.push(
        OpenEntry {
            f: 0.0,
            h: 0.0,
            order: 0,
            node: root,
            action: usize::MAX,
            g: 0.0,
        },
        keys(0.0, space.nodes[root].h, space.nodes[root].lm),
        false,
    );
    while let Some(e) = open.pop() {
        let n = e.node;
        if e.g > space.nodes[n].g {
            continue; // stale entry: reached more cheaply since
        }
        if task.is_goal(&space.states[n]) {
            return finish(SearchStatus::Solved, Some(space.plan(task, n)), stats);
        }
        if limit_hit(&stats) {
            return finish(SearchStatus::LimitReached, None, stats);
        }
        stats.expanded += 1;
        let prefs = preferred_of.remove(&n).unwrap_or_default();
        applicable.collect(task, &space.states[n], &mut succ);
        let g = space.nodes[n].g;
        for &a in &succ {
            let g2 = g + step_cost(a);
            let s = task.successor(a, &space.states[n], &mut axioms);
            stats.generated += 1;
            let id = match space.index.get(&s) {
                Some(&m) if !reopen || space.nodes[m].g <= g2 => continue,
                Some(&m) => {
                    space.nodes[m].parent = n;
                    space.nodes[m].action = a;
                    space.nodes[m].g = g2;
                    if !space.nodes[m].h.is_finite() {
                        continue;
                    }
                    if let Some(lg) = &guide.landmarks {
                        let mut r = lg.reached(Some(&space.reached[n]), &space.states[m]);
                        r.intersect_with(&space.reached[m]);
                        space.nodes[m].lm = lg.count(&r, &space.states[m]);
                        space.reached[m] = r;
                    }
                    m
                }
                None => {
                    let v = guide.evaluate(task, &s, Some(&space.reached[n]));
                    stats.evaluated += 1;
                    let finite = v.ev.h.is_finite();
                    let id = space.insert(
                        s,
                        Node {
                            parent: n,
                            action: a,
                            g: g2,
                            h: v.ev.h,
                            lm: v.lm,
                        },
                        v.reached,
                    );
                    if !finite {
                        continue;
                    }
                    preferred_of.insert(id, v.ev.preferred);
                    id
                }
            };
            let Node { h, lm, .. } = space.nodes[id];
            if progress(h, lm) {
                open.boost_preferred();
            }
            open.push(
                OpenEntry {
                    f: 0.0,
                    h: 0.0,
                    order: 0,
                    node: id,
                    action: usize::MAX,
                    g: g2,
                },
                keys(g2, h, lm),
                prefs.contains(&a),
            );
        }
    }
    finish(SearchStatus::Unsolvable, None, stats)
}
