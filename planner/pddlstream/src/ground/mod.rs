//! Grounding: from a normalised lifted domain and a set of objects and init facts to a
//! ground task over numbered facts.
//!
//! Grounding is relaxed reachability: starting from the init facts, every action variant,
//! conditional effect (with its action's conditions and its own) and axiom rule is
//! instantiated for each binding that satisfies its positive conditions over the facts
//! reached so far (negative conditions are only checked on static predicates, whose truth
//! never changes), and their effects are added, until nothing new is reached. Only facts
//! that can change stay in ground conditions. Each ground action then gets the ground
//! instances of its conditional effects whose conditions can hold.

pub mod normalize;
mod state;

use std::cell::Cell;
use std::collections::{BTreeMap, HashMap};
use std::time::Instant;

use fixedbitset::FixedBitSet;
use rustc_hash::{FxHashMap, FxHashSet};

pub use normalize::{
    GOAL_PREDICATE, Literal, NormalAction, NormalAxiom, NormalDomain, normalize, type_predicate,
};
pub use state::AxiomEvaluator;

use crate::pddl::{CostExpr, Domain, Formula, GroundAtom, Problem, Term, TypedName};

/// Why a task could not be grounded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GroundError {
    #[error("derived predicates cannot be stratified: `{0}` depends negatively on itself")]
    NotStratifiable(String),
    #[error("derived predicate `{0}` appears in the init or in an action effect")]
    DerivedNotBasic(String),
    #[error("object `{0}` is declared twice")]
    DuplicateObject(String),
    #[error("init fact {0} names an undeclared object")]
    UnknownObjectInInit(String),
    /// The caller's deadline passed while the task was being grounded.
    #[error("grounding passed its deadline")]
    Deadline,
}

/// A ground action. `args` are object indices for the action's declared parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundAction {
    pub name: String,
    pub args: Vec<u32>,
    pub pre: Vec<usize>,
    pub pre_neg: Vec<usize>,
    pub add: Vec<usize>,
    pub delete: Vec<usize>,
    /// Conditional effects, whose conditions are read in the state before the action.
    pub effects: Vec<GroundEffect>,
    pub cost: f64,
    /// Static positive conditions (true in the init, never changed): kept out of `pre` but
    /// needed to know which certified facts a plan relies on.
    pub static_pre: Vec<usize>,
    /// The function term that gave `cost`, if any.
    pub cost_term: Option<GroundAtom>,
}

/// A ground conditional effect: when `pre` holds and no `pre_neg` fact does in the state
/// before the action, `delete` and `add` apply. Effects whose conditions are static are
/// decided at grounding: they are dropped or become the action's unconditional effects.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundEffect {
    pub pre: Vec<usize>,
    pub pre_neg: Vec<usize>,
    pub add: Vec<usize>,
    pub delete: Vec<usize>,
    /// Static positive conditions, as for [`GroundAction::static_pre`].
    pub static_pre: Vec<usize>,
}

/// A ground axiom rule `head :- pre, not pre_neg`.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundAxiom {
    pub head: usize,
    pub pre: Vec<usize>,
    pub pre_neg: Vec<usize>,
    pub layer: usize,
    pub static_pre: Vec<usize>,
}

/// A fully ground task. States are bitsets over `facts`.
#[derive(Debug, Clone)]
pub struct GroundTask {
    pub objects: Vec<String>,
    pub facts: Vec<GroundAtom>,
    pub fact_index: FxHashMap<GroundAtom, usize>,
    /// Bits of derived facts (recomputed in every state).
    pub derived: FixedBitSet,
    /// Init state, basic facts only.
    pub init: FixedBitSet,
    pub actions: Vec<GroundAction>,
    pub axioms: Vec<GroundAxiom>,
    pub num_layers: usize,
    /// The `(@goal)` fact; `None` when the goal is not even relaxed-reachable.
    pub goal: Option<usize>,
}

/// Values of numeric functions used as action costs, by ground term.
pub type FunctionValues = HashMap<GroundAtom, f64>;

#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
enum CTerm {
    Var(usize),
    Obj(u32),
    /// A constant that is not an object: matches nothing.
    Missing,
}

#[derive(Clone, Debug)]
struct CAtom {
    pred: u32,
    args: Vec<CTerm>,
}

#[derive(Clone, Debug)]
enum Check {
    /// Negative literal on a static predicate.
    StaticAbsent(CAtom),
    Equal(bool, CTerm, CTerm),
}

/// Which facts a join atom ranges over in a semi-naive round: those known before the last
/// round, those the last round added, or both.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Range {
    All,
    Old,
    Delta,
}

/// A rule (action variant or axiom) compiled for joining.
struct CompiledRule {
    num_vars: usize,
    /// Positive atoms in join order.
    joins: Vec<CAtom>,
    /// The facts each join ranges over (all [`Range::All`] outside the fixpoint).
    ranges: Vec<Range>,
    /// Joins whose arguments are all bound when reached: looked up, not scanned.
    probes: Vec<bool>,
    /// checks[i] run once joins[..i] are bound (index joins.len() = after free variables too).
    checks: Vec<Vec<Check>>,
    /// Variables not bound by any positive atom: range over all objects.
    free: Vec<usize>,
    fluent_pos: Vec<CAtom>,
    static_pos: Vec<CAtom>,
    fluent_neg: Vec<CAtom>,
    heads: Vec<CAtom>,
    deletes: Vec<CAtom>,
}

struct FactStore {
    facts: Vec<(u32, Vec<u32>)>,
    index: FxHashMap<(u32, Vec<u32>), usize>,
    by_pred: Vec<Vec<usize>>,
    /// Ids of the facts of a predicate with a given object at a given argument position,
    /// in insertion order: a join with a bound argument scans only those.
    by_arg: FxHashMap<(u32, u32, u32), Vec<usize>>,
}

impl FactStore {
    fn insert(&mut self, pred: u32, args: Vec<u32>) -> bool {
        let key = (pred, args);
        if self.index.contains_key(&key) {
            return false;
        }
        let id = self.facts.len();
        self.by_pred[pred as usize].push(id);
        for (pos, &o) in key.1.iter().enumerate() {
            self.by_arg
                .entry((pred, pos as u32, o))
                .or_default()
                .push(id);
        }
        self.facts.push(key.clone());
        self.index.insert(key, id);
        true
    }
    fn get(&self, pred: u32, args: &[u32]) -> Option<usize> {
        self.index.get(&(pred, args.to_vec())).copied()
    }
}

fn instantiate(a: &CAtom, binding: &[u32]) -> Option<Vec<u32>> {
    a.args
        .iter()
        .map(|t| match t {
            CTerm::Var(v) => Some(binding[*v]),
            CTerm::Obj(o) => Some(*o),
            CTerm::Missing => None,
        })
        .collect()
}

/// The deadline of one grounding, looked at every few thousand join steps: a join over many
/// certified facts can take minutes, and a planner must end within its time limit.
struct Budget {
    deadline: Option<Instant>,
    steps: Cell<u32>,
    spent: Cell<bool>,
}

impl Budget {
    fn new(deadline: Option<Instant>) -> Self {
        Self {
            deadline,
            steps: Cell::new(0),
            spent: Cell::new(false),
        }
    }

    /// True once the deadline has passed (then every join unwinds at once).
    fn spent(&self) -> bool {
        if self.spent.get() {
            return true;
        }
        let Some(deadline) = self.deadline else {
            return false;
        };
        let n = self.steps.get().wrapping_add(1);
        self.steps.set(n);
        if n.is_multiple_of(4096) && Instant::now() >= deadline {
            self.spent.set(true);
        }
        self.spent.get()
    }

    fn check(&self) -> Result<(), GroundError> {
        if self.spent.get() {
            Err(GroundError::Deadline)
        } else {
            Ok(())
        }
    }
}

struct Joiner<'a> {
    rule: &'a CompiledRule,
    budget: &'a Budget,
    store: &'a FactStore,
    init_static: &'a FxHashSet<(u32, Vec<u32>)>,
    num_objects: u32,
    /// Fact ids below `old_end` are old, those in `old_end..delta_end` the last round's.
    old_end: usize,
    delta_end: usize,
}

impl Joiner<'_> {
    fn value(&self, t: CTerm, binding: &[Option<u32>]) -> Option<u32> {
        match t {
            CTerm::Var(v) => binding[v],
            CTerm::Obj(o) => Some(o),
            CTerm::Missing => None,
        }
    }

    fn checks_pass(&self, i: usize, binding: &[Option<u32>]) -> bool {
        self.rule.checks[i].iter().all(|c| match c {
            Check::Equal(pos, l, r) => {
                let (l, r) = (self.value(*l, binding), self.value(*r, binding));
                let eq = l.is_some() && l == r;
                eq == *pos
            }
            Check::StaticAbsent(a) => {
                let args: Option<Vec<u32>> =
                    a.args.iter().map(|t| self.value(*t, binding)).collect();
                match args {
                    Some(args) => !self.init_static.contains(&(a.pred, args)),
                    None => true,
                }
            }
        })
    }

    fn run(&self, i: usize, binding: &mut Vec<Option<u32>>, out: &mut dyn FnMut(&[u32])) {
        if self.budget.spent() {
            return;
        }
        if i == self.rule.joins.len() {
            self.run_free(0, binding, out);
            return;
        }
        let atom = &self.rule.joins[i];
        let (lo, hi) = match self.rule.ranges[i] {
            Range::All => (0, self.delta_end),
            Range::Old => (0, self.old_end),
            Range::Delta => (self.old_end, self.delta_end),
        };
        if self.rule.probes[i] {
            let args: Option<Vec<u32>> =
                atom.args.iter().map(|t| self.value(*t, binding)).collect();
            let found = args.and_then(|args| self.store.get(atom.pred, &args));
            if found.is_some_and(|f| (lo..hi).contains(&f)) && self.checks_pass(i + 1, binding) {
                self.run(i + 1, binding, out);
            }
            return;
        }
        // The shortest list of facts that agree on one bound argument, if any is bound.
        let mut ids: &[usize] = &self.store.by_pred[atom.pred as usize];
        for (pos, t) in atom.args.iter().enumerate() {
            if let Some(o) = self.value(*t, binding) {
                let list = self
                    .store
                    .by_arg
                    .get(&(atom.pred, pos as u32, o))
                    .map_or(&[][..], |l| l.as_slice());
                if list.len() < ids.len() {
                    ids = list;
                }
            }
        }
        // Ids are listed in insertion order, so a range is a slice.
        let from = ids.partition_point(|&f| f < lo);
        let to = ids.partition_point(|&f| f < hi);
        for &fid in &ids[from..to] {
            let args = &self.store.facts[fid].1;
            let mut newly = Vec::new();
            let mut ok = true;
            for (t, &o) in atom.args.iter().zip(args) {
                match *t {
                    CTerm::Var(v) => match binding[v] {
                        Some(b) if b != o => {
                            ok = false;
                            break;
                        }
                        Some(_) => {}
                        None => {
                            binding[v] = Some(o);
                            newly.push(v);
                        }
                    },
                    CTerm::Obj(c) if c != o => {
                        ok = false;
                        break;
                    }
                    CTerm::Obj(_) => {}
                    CTerm::Missing => {
                        ok = false;
                        break;
                    }
                }
            }
            if ok && self.checks_pass(i + 1, binding) {
                self.run(i + 1, binding, out);
            }
            for v in newly {
                binding[v] = None;
            }
        }
    }

    fn run_free(&self, k: usize, binding: &mut Vec<Option<u32>>, out: &mut dyn FnMut(&[u32])) {
        if k == self.rule.free.len() {
            if self.checks_pass(self.rule.joins.len() + 1, binding) {
                let b: Vec<u32> = binding
                    .iter()
                    .map(|x| x.expect("all variables bound"))
                    .collect();
                out(&b);
            }
            return;
        }
        let v = self.rule.free[k];
        for o in 0..self.num_objects {
            binding[v] = Some(o);
            self.run_free(k + 1, binding, out);
        }
        binding[v] = None;
    }
}

/// What a grounding needs besides the domain: objects, init facts and cost function values.
pub struct TaskInput<'a> {
    pub objects: &'a [TypedName],
    pub init: &'a [GroundAtom],
    pub function_values: &'a FunctionValues,
    /// Predicates kept in ground conditions even though no action changes them (PDDLStream
    /// keeps certified facts, so that a plan can be traced back to them, negations included).
    pub keep: &'a [String],
    /// Grounding gives up with [`GroundError::Deadline`] once this has passed.
    pub deadline: Option<Instant>,
}

struct Interner {
    preds: FxHashMap<String, u32>,
    names: Vec<String>,
}

impl Interner {
    fn id(&mut self, p: &str) -> u32 {
        if let Some(&i) = self.preds.get(p) {
            return i;
        }
        let i = self.names.len() as u32;
        self.names.push(p.to_string());
        self.preds.insert(p.to_string(), i);
        i
    }
}

/// Layer of each derived predicate such that negative dependencies point to lower layers.
fn stratify(domain: &NormalDomain) -> Result<BTreeMap<String, usize>, GroundError> {
    let mut layer: BTreeMap<String, usize> =
        domain.derived.iter().map(|d| (d.clone(), 0)).collect();
    let limit = domain.derived.len() + 1;
    loop {
        let mut changed = false;
        for ax in &domain.axioms {
            let h = ax.head.predicate.clone();
            for c in &ax.conditions {
                let Literal::Atom { positive, atom } = c else {
                    continue;
                };
                let Some(&lp) = layer.get(&atom.predicate) else {
                    continue;
                };
                let need = if *positive { lp } else { lp + 1 };
                if layer[&h] < need {
                    if need > limit {
                        return Err(GroundError::NotStratifiable(h));
                    }
                    layer.insert(h.clone(), need);
                    changed = true;
                }
            }
        }
        if !changed {
            return Ok(layer);
        }
    }
}

/// Grounds `domain` for the given objects and init.
pub fn ground(domain: &NormalDomain, input: &TaskInput) -> Result<GroundTask, GroundError> {
    let layers = stratify(domain)?;
    let budget = Budget::new(input.deadline);
    let mut objects: Vec<String> = Vec::new();
    let mut object_ids: FxHashMap<String, u32> = FxHashMap::default();
    let mut interner = Interner {
        preds: FxHashMap::default(),
        names: Vec::new(),
    };
    let mut type_facts: Vec<GroundAtom> = Vec::new();
    for o in input.objects {
        if object_ids.contains_key(&o.name) {
            return Err(GroundError::DuplicateObject(o.name.clone()));
        }
        object_ids.insert(o.name.clone(), objects.len() as u32);
        objects.push(o.name.clone());
        if let Some(ty) = o.ty.as_deref() {
            for t in domain.object_types(ty) {
                type_facts.push(GroundAtom {
                    predicate: type_predicate(&t),
                    args: vec![o.name.clone()],
                });
            }
        }
    }
    // Predicates whose truth can change.
    let mut fluent: FxHashSet<String> = domain.derived.iter().cloned().collect();
    fluent.extend(input.keep.iter().cloned());
    for a in &domain.actions {
        let effects = a.effects.iter().flat_map(|e| e.add.iter().chain(&e.delete));
        for x in a.add.iter().chain(&a.delete).chain(effects) {
            if domain.derived.contains(&x.predicate) {
                return Err(GroundError::DerivedNotBasic(x.predicate.clone()));
            }
            fluent.insert(x.predicate.clone());
        }
    }
    let compile_term = |t: &Term, vars: &[String]| match t {
        Term::Var(v) => CTerm::Var(
            vars.iter()
                .position(|x| x == v)
                .expect("variable collected"),
        ),
        Term::Const(c) => object_ids
            .get(c)
            .map(|&o| CTerm::Obj(o))
            .unwrap_or(CTerm::Missing),
    };
    // `vars[..prebound]` are bound before the join starts (an effect's action variables).
    // With `delta: Some(d)`, the rule is the semi-naive variant in which the d-th positive
    // atom ranges over the last round's facts, those before it over older facts and those
    // after it over all: every new binding uses some new fact, and is found exactly once.
    let mut compile = |vars: &[String],
                       prebound: usize,
                       conds: &[Literal],
                       heads: &[crate::pddl::Atom],
                       deletes: &[crate::pddl::Atom],
                       delta: Option<usize>| {
        let interner_atom = |a: &crate::pddl::Atom, interner: &mut Interner| CAtom {
            pred: interner.id(&a.predicate),
            args: a.args.iter().map(|t| compile_term(t, vars)).collect(),
        };
        let mut pos = Vec::new();
        let mut fluent_pos = Vec::new();
        let mut static_pos = Vec::new();
        let mut fluent_neg = Vec::new();
        let mut checks_raw = Vec::new();
        for c in conds {
            match c {
                Literal::Atom {
                    positive: true,
                    atom,
                } => {
                    let ca = interner_atom(atom, &mut interner);
                    if fluent.contains(&atom.predicate) {
                        fluent_pos.push(ca.clone());
                    } else {
                        static_pos.push(ca.clone());
                    }
                    let range = match delta {
                        None => Range::All,
                        Some(d) if pos.len() < d => Range::Old,
                        Some(d) if pos.len() == d => Range::Delta,
                        Some(_) => Range::All,
                    };
                    pos.push((ca, range));
                }
                Literal::Atom {
                    positive: false,
                    atom,
                } => {
                    let ca = interner_atom(atom, &mut interner);
                    if fluent.contains(&atom.predicate) {
                        fluent_neg.push(ca);
                    } else {
                        checks_raw.push(Check::StaticAbsent(ca));
                    }
                }
                Literal::Equal {
                    positive,
                    left,
                    right,
                } => checks_raw.push(Check::Equal(
                    *positive,
                    compile_term(left, vars),
                    compile_term(right, vars),
                )),
            }
        }
        // Greedy join order: the atom sharing most variables with those already bound.
        let mut bound: Vec<bool> = (0..vars.len()).map(|v| v < prebound).collect();
        let mut joins = Vec::new();
        let mut ranges = Vec::new();
        let mut probes = Vec::new();
        // Atoms without variables (a goal's, typically: hundreds in visitall) are membership
        // tests: first, and left out of the quadratic greedy ordering below.
        let (mut ground, mut pos): (Vec<_>, Vec<_>) = pos
            .into_iter()
            .partition(|(a, _)| !a.args.iter().any(|t| matches!(t, CTerm::Var(_))));
        ground.sort_by_key(|(_, r)| *r != Range::Delta);
        for (a, range) in ground {
            joins.push(a);
            ranges.push(range);
            probes.push(true);
        }
        while !pos.is_empty() {
            let score = |a: &CAtom| {
                let shared = a
                    .args
                    .iter()
                    .filter(|t| matches!(t, CTerm::Var(v) if bound[*v]))
                    .count();
                let consts = a
                    .args
                    .iter()
                    .filter(|t| !matches!(t, CTerm::Var(_)))
                    .count();
                (shared + consts) as isize * 4 - a.args.len() as isize
            };
            // The last round's facts are few: join them first.
            let best = (0..pos.len())
                .max_by_key(|&i| (pos[i].1 == Range::Delta, score(&pos[i].0)))
                .expect("non-empty");
            let (a, range) = pos.swap_remove(best);
            probes.push(
                a.args
                    .iter()
                    .all(|t| !matches!(t, CTerm::Var(v) if !bound[*v])),
            );
            for t in &a.args {
                if let CTerm::Var(v) = t {
                    bound[*v] = true;
                }
            }
            joins.push(a);
            ranges.push(range);
        }
        let free: Vec<usize> = (0..vars.len()).filter(|v| !bound[*v]).collect();
        // Place each check right after the join that binds its last variable.
        let mut checks = vec![Vec::new(); joins.len() + 2];
        let bound_after = |v: usize| {
            if v < prebound {
                return Some(0);
            }
            joins
                .iter()
                .position(|j| j.args.contains(&CTerm::Var(v)))
                .map(|p| p + 1)
        };
        for c in checks_raw {
            let ts: Vec<CTerm> = match &c {
                Check::Equal(_, l, r) => vec![*l, *r],
                Check::StaticAbsent(a) => a.args.clone(),
            };
            let mut at = 0;
            for t in ts {
                if let CTerm::Var(v) = t {
                    at = at.max(bound_after(v).unwrap_or(joins.len() + 1));
                }
            }
            // Checks without variables go after the first join (or at the very end).
            checks[at.max(1)].push(c);
        }
        CompiledRule {
            num_vars: vars.len(),
            joins,
            ranges,
            probes,
            checks,
            free,
            fluent_pos,
            static_pos,
            fluent_neg,
            heads: heads
                .iter()
                .map(|a| interner_atom(a, &mut interner))
                .collect(),
            deletes: deletes
                .iter()
                .map(|a| interner_atom(a, &mut interner))
                .collect(),
        }
    };
    let mut action_rules = Vec::new();
    // Rules of the reachability fixpoint: (variables, conditions, heads). Each conditional
    // effect is one, with its action's conditions and its own, relaxed like an action.
    let mut reach: Vec<(Vec<String>, Vec<Literal>, Vec<crate::pddl::Atom>)> = Vec::new();
    // Per action variant, its effects compiled to be instantiated once the action's
    // variables are bound.
    let mut effect_rules: Vec<Vec<CompiledRule>> = Vec::new();
    for a in &domain.actions {
        let mut vars = a.params.clone();
        vars.extend(a.extra_vars.iter().cloned());
        action_rules.push(compile(&vars, 0, &a.conditions, &a.add, &a.delete, None));
        reach.push((vars.clone(), a.conditions.clone(), a.add.clone()));
        let mut inst = Vec::new();
        for e in &a.effects {
            let mut evars = vars.clone();
            evars.extend(e.vars.iter().cloned());
            let mut conds = a.conditions.clone();
            conds.extend(e.conditions.iter().cloned());
            reach.push((evars.clone(), conds, e.add.clone()));
            inst.push(compile(
                &evars,
                vars.len(),
                &e.conditions,
                &e.add,
                &e.delete,
                None,
            ));
        }
        effect_rules.push(inst);
    }
    let mut axiom_rules = Vec::new();
    for ax in &domain.axioms {
        axiom_rules.push(compile(
            &ax.vars,
            0,
            &ax.conditions,
            std::slice::from_ref(&ax.head),
            &[],
            None,
        ));
        reach.push((
            ax.vars.clone(),
            ax.conditions.clone(),
            vec![ax.head.clone()],
        ));
    }
    // Semi-naive variants: one per positive atom, taking the last round's facts there. A
    // rule without positive atoms does not depend on facts and runs in the first round only.
    let mut delta_rules: Vec<CompiledRule> = Vec::new();
    let mut first_round_rules: Vec<CompiledRule> = Vec::new();
    for (vars, conds, heads) in &reach {
        if heads.is_empty() {
            continue;
        }
        let positive = conds
            .iter()
            .filter(|c| matches!(c, Literal::Atom { positive: true, .. }))
            .count();
        if positive == 0 {
            first_round_rules.push(compile(vars, 0, conds, heads, &[], None));
        }
        for d in 0..positive {
            delta_rules.push(compile(vars, 0, conds, heads, &[], Some(d)));
        }
    }
    let mut store = FactStore {
        facts: Vec::new(),
        index: FxHashMap::default(),
        by_pred: Vec::new(),
        by_arg: FxHashMap::default(),
    };
    let mut init_static: FxHashSet<(u32, Vec<u32>)> = FxHashSet::default();
    let mut init_ids = Vec::new();
    for f in input.init.iter().chain(&type_facts) {
        if domain.derived.contains(&f.predicate) {
            return Err(GroundError::DerivedNotBasic(f.predicate.clone()));
        }
        let pred = interner.id(&f.predicate);
        let args: Option<Vec<u32>> = f.args.iter().map(|a| object_ids.get(a).copied()).collect();
        let Some(args) = args else {
            return Err(GroundError::UnknownObjectInInit(format!("{f:?}")));
        };
        while store.by_pred.len() < interner.names.len() {
            store.by_pred.push(Vec::new());
        }
        if !fluent.contains(&f.predicate) {
            init_static.insert((pred, args.clone()));
        }
        store.insert(pred, args.clone());
        init_ids.push(store.get(pred, &args).expect("inserted"));
    }
    while store.by_pred.len() < interner.names.len() {
        store.by_pred.push(Vec::new());
    }
    let num_objects = objects.len() as u32;
    // Semi-naive fixpoint: each round joins only bindings that use a fact the last round
    // added (in the first round, every init fact is new).
    let mut old_end = 0;
    let mut first = true;
    while store.facts.len() > old_end {
        let delta_end = store.facts.len();
        let rules = delta_rules
            .iter()
            .chain(first_round_rules.iter().filter(|_| first));
        for rule in rules {
            if let Some(k) = rule.ranges.iter().position(|r| *r == Range::Delta) {
                let ids = &store.by_pred[rule.joins[k].pred as usize];
                if ids.last().is_none_or(|&f| f < old_end) {
                    continue; // nothing new for the atom that must be new
                }
            }
            let mut new_facts = Vec::new();
            {
                let j = Joiner {
                    rule,
                    budget: &budget,
                    store: &store,
                    init_static: &init_static,
                    num_objects,
                    old_end,
                    delta_end,
                };
                let mut binding = vec![None; rule.num_vars];
                j.run(0, &mut binding, &mut |b| {
                    for h in &rule.heads {
                        if let Some(args) =
                            instantiate(h, b).filter(|args| store.get(h.pred, args).is_none())
                        {
                            new_facts.push((h.pred, args));
                        }
                    }
                });
            }
            for (p, a) in new_facts {
                store.insert(p, a);
            }
        }
        old_end = delta_end;
        first = false;
        budget.check()?;
    }
    let total = store.facts.len();
    let lookup = |a: &CAtom, b: &[u32]| instantiate(a, b).and_then(|args| store.get(a.pred, &args));
    let mut actions = Vec::new();
    let unit = !domain.uses_total_cost;
    for ((na, rule), erules) in domain.actions.iter().zip(&action_rules).zip(&effect_rules) {
        let j = Joiner {
            rule,
            budget: &budget,
            store: &store,
            init_static: &init_static,
            num_objects,
            old_end: total,
            delta_end: total,
        };
        let mut binding = vec![None; rule.num_vars];
        j.run(0, &mut binding, &mut |b| {
            let pre: Option<Vec<usize>> = rule.fluent_pos.iter().map(|a| lookup(a, b)).collect();
            let Some(pre) = pre else { return };
            let args: Vec<u32> = b[..na.params.len()].to_vec();
            let mut cost_term = None;
            let cost = if unit {
                1.0
            } else {
                match &na.cost {
                    None => 0.0,
                    Some(CostExpr::Number(c)) => *c,
                    Some(CostExpr::Function(f)) => {
                        let vars: Vec<String> =
                            na.params.iter().chain(&na.extra_vars).cloned().collect();
                        let term = GroundAtom {
                            predicate: f.predicate.clone(),
                            args: f
                                .args
                                .iter()
                                .map(|t| match t {
                                    Term::Var(v) => objects[b
                                        [vars.iter().position(|x| x == v).expect("bound")]
                                        as usize]
                                        .clone(),
                                    Term::Const(c) => c.clone(),
                                })
                                .collect(),
                        };
                        let value = input.function_values.get(&term).copied();
                        cost_term = Some(term);
                        match value {
                            Some(v) => v,
                            // An undefined cost means the action does not exist for these arguments.
                            None => return,
                        }
                    }
                }
            };
            let mut effects = Vec::new();
            for er in erules {
                let j = Joiner {
                    rule: er,
                    budget: &budget,
                    store: &store,
                    init_static: &init_static,
                    num_objects,
                    old_end: total,
                    delta_end: total,
                };
                let mut eb: Vec<Option<u32>> = vec![None; er.num_vars];
                for (slot, &o) in eb.iter_mut().zip(b) {
                    *slot = Some(o);
                }
                j.run(0, &mut eb, &mut |e| {
                    let pre: Option<Vec<usize>> =
                        er.fluent_pos.iter().map(|a| lookup(a, e)).collect();
                    // A condition fact that is never reached: the effect never fires.
                    let Some(pre) = pre else { return };
                    effects.push(GroundEffect {
                        pre,
                        pre_neg: er.fluent_neg.iter().filter_map(|a| lookup(a, e)).collect(),
                        add: er.heads.iter().filter_map(|a| lookup(a, e)).collect(),
                        delete: er.deletes.iter().filter_map(|a| lookup(a, e)).collect(),
                        static_pre: er.static_pos.iter().filter_map(|a| lookup(a, e)).collect(),
                    });
                });
            }
            let mut action = GroundAction {
                name: na.name.clone(),
                args,
                pre,
                pre_neg: rule
                    .fluent_neg
                    .iter()
                    .filter_map(|a| lookup(a, b))
                    .collect(),
                add: rule.heads.iter().filter_map(|a| lookup(a, b)).collect(),
                delete: rule.deletes.iter().filter_map(|a| lookup(a, b)).collect(),
                effects: Vec::new(),
                cost,
                static_pre: rule
                    .static_pos
                    .iter()
                    .filter_map(|a| lookup(a, b))
                    .collect(),
                cost_term: cost_term.clone(),
            };
            action.set_effects(effects);
            // Without effects (every conditional effect decided false at grounding) it can
            // change no state: as Fast Downward's translator, leave it out.
            if !(action.add.is_empty() && action.delete.is_empty() && action.effects.is_empty()) {
                actions.push(action);
            }
        });
        budget.check()?;
    }
    let mut axioms = Vec::new();
    for (nx, rule) in domain.axioms.iter().zip(&axiom_rules) {
        let layer = layers[&nx.head.predicate];
        let j = Joiner {
            rule,
            budget: &budget,
            store: &store,
            init_static: &init_static,
            num_objects,
            old_end: total,
            delta_end: total,
        };
        let mut binding = vec![None; rule.num_vars];
        j.run(0, &mut binding, &mut |b| {
            let pre: Option<Vec<usize>> = rule.fluent_pos.iter().map(|a| lookup(a, b)).collect();
            let (Some(pre), Some(head)) = (pre, lookup(&rule.heads[0], b)) else {
                return;
            };
            axioms.push(GroundAxiom {
                head,
                pre,
                pre_neg: rule
                    .fluent_neg
                    .iter()
                    .filter_map(|a| lookup(a, b))
                    .collect(),
                layer,
                static_pre: rule
                    .static_pos
                    .iter()
                    .filter_map(|a| lookup(a, b))
                    .collect(),
            });
        });
        budget.check()?;
    }
    let n = store.facts.len();
    let mut derived = FixedBitSet::with_capacity(n);
    let facts: Vec<GroundAtom> = store
        .facts
        .iter()
        .enumerate()
        .map(|(i, (p, args))| {
            let name = interner.names[*p as usize].clone();
            if domain.derived.contains(&name) {
                derived.insert(i);
            }
            GroundAtom {
                predicate: name,
                args: args.iter().map(|&o| objects[o as usize].clone()).collect(),
            }
        })
        .collect();
    let mut init = FixedBitSet::with_capacity(n);
    for i in init_ids {
        init.insert(i);
    }
    let goal = interner
        .preds
        .get(GOAL_PREDICATE)
        .and_then(|&p| store.get(p, &[]));
    let fact_index = facts
        .iter()
        .enumerate()
        .map(|(i, f)| (f.clone(), i))
        .collect();
    let num_layers = layers.values().copied().max().map_or(0, |m| m + 1);
    Ok(GroundTask {
        objects,
        facts,
        fact_index,
        derived,
        init,
        actions,
        axioms,
        num_layers,
        goal,
    })
}

impl GroundEffect {
    /// Whether the effect's condition holds in `state` (the state before its action).
    pub fn fires(&self, state: &FixedBitSet) -> bool {
        self.pre.iter().all(|&f| state.contains(f))
            && !self.pre_neg.iter().any(|&f| state.contains(f))
    }
}

impl GroundAction {
    /// Installs conditional effects, simplified against the action's own conditions: effects
    /// that cannot fire when the action applies are dropped, those with nothing left to test
    /// become unconditional, and those with equal conditions are merged.
    fn set_effects(&mut self, raw: Vec<GroundEffect>) {
        let mut groups: FxHashMap<(Vec<usize>, Vec<usize>), usize> = FxHashMap::default();
        let mut effects: Vec<GroundEffect> = Vec::new();
        for mut e in raw {
            e.pre.retain(|f| !self.pre.contains(f));
            e.pre_neg.retain(|f| !self.pre_neg.contains(f));
            e.pre.sort_unstable();
            e.pre.dedup();
            e.pre_neg.sort_unstable();
            e.pre_neg.dedup();
            let contradicts = e.pre.iter().any(|f| self.pre_neg.contains(f))
                || e.pre_neg
                    .iter()
                    .any(|f| self.pre.contains(f) || e.pre.contains(f));
            if contradicts || (e.add.is_empty() && e.delete.is_empty()) {
                continue;
            }
            if e.pre.is_empty() && e.pre_neg.is_empty() {
                self.add.extend(e.add);
                self.delete.extend(e.delete);
                self.static_pre.extend(e.static_pre);
                continue;
            }
            match groups.entry((e.pre.clone(), e.pre_neg.clone())) {
                std::collections::hash_map::Entry::Occupied(o) => {
                    let g = &mut effects[*o.get()];
                    g.add.extend(e.add);
                    g.delete.extend(e.delete);
                    g.static_pre.extend(e.static_pre);
                }
                std::collections::hash_map::Entry::Vacant(v) => {
                    v.insert(effects.len());
                    effects.push(e);
                }
            }
        }
        let tidy = |v: &mut Vec<usize>| {
            v.sort_unstable();
            v.dedup();
        };
        tidy(&mut self.add);
        tidy(&mut self.delete);
        tidy(&mut self.static_pre);
        for e in &mut effects {
            tidy(&mut e.add);
            tidy(&mut e.delete);
            tidy(&mut e.static_pre);
        }
        self.effects = effects;
    }
}

impl GroundTask {
    /// Grounds a parsed domain and problem.
    pub fn from_pddl(domain: &Domain, problem: &Problem) -> Result<GroundTask, GroundError> {
        Self::from_pddl_until(domain, problem, None)
    }

    /// [`Self::from_pddl`], giving up with [`GroundError::Deadline`] past `deadline`.
    pub fn from_pddl_until(
        domain: &Domain,
        problem: &Problem,
        deadline: Option<Instant>,
    ) -> Result<GroundTask, GroundError> {
        let normal = normalize(domain, &problem.goal);
        let mut objects = domain.constants.clone();
        objects.extend(problem.objects.iter().cloned());
        let values: FunctionValues = problem.function_values.iter().cloned().collect();
        ground(
            &normal,
            &TaskInput {
                objects: &objects,
                init: &problem.init,
                function_values: &values,
                keep: &[],
                deadline,
            },
        )
    }

    /// Normalises and grounds a domain for the given objects, init and goal.
    pub fn build(
        domain: &Domain,
        objects: &[TypedName],
        init: &[GroundAtom],
        function_values: &FunctionValues,
        goal: &Formula,
    ) -> Result<GroundTask, GroundError> {
        let normal = normalize(domain, goal);
        ground(
            &normal,
            &TaskInput {
                objects,
                init,
                function_values,
                keep: &[],
                deadline: None,
            },
        )
    }

    pub fn num_facts(&self) -> usize {
        self.facts.len()
    }

    /// `name arg1 arg2` of an action, with object names.
    pub fn action_label(&self, a: usize) -> String {
        let act = &self.actions[a];
        let mut s = act.name.clone();
        for &o in &act.args {
            s.push(' ');
            s.push_str(&self.objects[o as usize]);
        }
        s
    }
}

impl GroundTask {
    /// A plan as `(action name, object names)` steps.
    pub fn plan_steps(&self, actions: &[usize]) -> Vec<(String, Vec<String>)> {
        actions
            .iter()
            .map(|&a| {
                let act = &self.actions[a];
                (
                    act.name.clone(),
                    act.args
                        .iter()
                        .map(|&o| self.objects[o as usize].clone())
                        .collect(),
                )
            })
            .collect()
    }
}
