//! What a stream planner returns: the bound plan, its cost and where the time went.

use std::collections::BTreeMap;
use std::fmt;

use super::Value;
use super::store::StreamStats;

/// An action with every argument bound to a real value.
#[derive(Debug, Clone, PartialEq)]
pub struct BoundAction {
    pub name: String,
    pub args: Vec<Value>,
}

impl fmt::Display for BoundAction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}", self.name)?;
        for a in &self.args {
            write!(f, " {a}")?;
        }
        write!(f, ")")
    }
}

/// A plan that holds on the real (sampled and tested) facts.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub actions: Vec<BoundAction>,
    pub cost: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PlanStatus {
    Solved,
    /// Nothing is left to try: no instance is held back by the complexity limit, none is
    /// disabled and no skeleton remains to bind. Without a skeleton cap this proves the
    /// problem unsolvable for the given streams; with `max_skeletons` reached it only means
    /// the kept skeletons all failed.
    Infeasible,
    /// `max_time` ran out.
    Timeout,
}

/// Counters of one planning run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlannerStats {
    pub total_seconds: f64,
    pub search_seconds: f64,
    pub sample_seconds: f64,
    pub searches: usize,
    /// Of `search_seconds`: optimistic instantiation (the facts a search is given).
    #[serde(default)]
    pub instantiate_seconds: f64,
    /// Of `search_seconds`: grounding the searched tasks.
    #[serde(default)]
    pub ground_seconds: f64,
    /// Of `search_seconds`: the state-space searches themselves (heuristics included).
    #[serde(default)]
    pub state_search_seconds: f64,
    pub skeletons: usize,
    pub final_complexity: u32,
    pub streams: BTreeMap<String, StreamStats>,
    /// Goal facts the last search without a plan could not reach even optimistically.
    #[serde(default)]
    pub unreached_goals: Vec<String>,
}

impl PlannerStats {
    /// Adds the counters of a later run on the same task (a plan made in parts): times,
    /// searches and stream calls add up, the complexity is the highest reached, and the
    /// unreached goals are the later run's.
    pub fn add(&mut self, later: &PlannerStats) {
        self.total_seconds += later.total_seconds;
        self.search_seconds += later.search_seconds;
        self.sample_seconds += later.sample_seconds;
        self.searches += later.searches;
        self.instantiate_seconds += later.instantiate_seconds;
        self.ground_seconds += later.ground_seconds;
        self.state_search_seconds += later.state_search_seconds;
        self.skeletons += later.skeletons;
        self.final_complexity = self.final_complexity.max(later.final_complexity);
        for (name, s) in &later.streams {
            let mine = self.streams.entry(name.clone()).or_default();
            mine.calls += s.calls;
            mine.successes += s.successes;
            mine.outputs += s.outputs;
            mine.seconds += s.seconds;
        }
        self.unreached_goals = later.unreached_goals.clone();
    }
}

/// Status, solution (when solved) and statistics.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    pub status: PlanStatus,
    pub solution: Option<Solution>,
    pub stats: PlannerStats,
}

/// Serialisable summary of a [`PlanOutcome`]; values are shown by their `Display`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanSummary {
    pub status: PlanStatus,
    pub cost: Option<f64>,
    pub actions: Vec<String>,
    pub stats: PlannerStats,
}

impl PlanOutcome {
    pub fn summary(&self) -> PlanSummary {
        PlanSummary {
            status: self.status,
            cost: self.solution.as_ref().map(|s| s.cost),
            actions: self
                .solution
                .iter()
                .flat_map(|s| s.actions.iter().map(|a| a.to_string()))
                .collect(),
            stats: self.stats.clone(),
        }
    }
}

impl fmt::Display for PlanOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.stats;
        writeln!(
            f,
            "{:?} in {:.3} s (search {:.3} s, sampling {:.3} s, {} searches, {} skeletons, complexity {})",
            self.status,
            s.total_seconds,
            s.search_seconds,
            s.sample_seconds,
            s.searches,
            s.skeletons,
            s.final_complexity
        )?;
        if let Some(sol) = &self.solution {
            writeln!(
                f,
                "plan of {} actions, cost {}:",
                sol.actions.len(),
                sol.cost
            )?;
            for (i, a) in sol.actions.iter().enumerate() {
                writeln!(f, "  {i:>3}: {a}")?;
            }
        }
        for (name, st) in &s.streams {
            writeln!(
                f,
                "  stream {name}: {} calls, {} successes, {} outputs, {:.4} s",
                st.calls, st.successes, st.outputs, st.seconds
            )?;
        }
        Ok(())
    }
}
