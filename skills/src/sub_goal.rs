//! The sub-goal generator σ: k nearest initial states in the dataset, their successful
//! records, and the candidate substitutions κ = (x_g, {x̂_g}) with their optimism.
//!
//! Distances are Euclidean in bounds-normalised state coordinates, `(x - low) / (high - low)`
//! per element, so metres and radians weigh alike. Pairs that share an initial state x0
//! exactly are one neighbour: k counts distinct initial states, as in the paper.
//!
//! Following the paper, a substitution is a pair (x0, x_g) with at least one successful episode,
//! and its effect states are those of its successful episodes; the optimism of x_g given x is
//! the share of those effect states that satisfy the caller's predicate:
//! η(x_g | x) = Σ p(x̂_g^i) / n.

use std::cmp::Ordering;
use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::manifest::MAX_STATE_DIM;
use crate::{SkillError, Space, SubGoalDataset};

macro_rules! kd_trees {
    ($($k:literal => $variant:ident),* $(,)?) => {
        /// kiddo's trees take their dimension as a const generic; one variant per dimension.
        enum KdTree {
            $($variant(ImmutableKdTree<f64, $k>),)*
        }

        impl KdTree {
            fn build(points: &[f64], dim: usize) -> Result<Self, String> {
                match dim {
                    $($k => {
                        let points: Vec<[f64; $k]> = points
                            .chunks_exact($k)
                            .map(|c| c.try_into().expect("chunk of the tree's dimension"))
                            .collect();
                        ImmutableKdTree::new_from_slice(&points)
                            .map(KdTree::$variant)
                            .map_err(|e| e.to_string())
                    })*
                    _ => Err(format!("state dimension {dim} is not 1 to {MAX_STATE_DIM}")),
                }
            }

            /// The `k` nearest points to `query` as (squared distance, index), nearest first.
            fn nearest(&self, query: &[f64], k: NonZero<usize>, out: &mut Vec<(f64, u32)>) {
                match self {
                    $(KdTree::$variant(tree) => {
                        let query: &[f64; $k] = query.try_into().expect("query of the tree's dimension");
                        out.extend(
                            tree.query(query)
                                .nearest_n::<SquaredEuclidean<f64>>(k)
                                .execute()
                                .into_iter()
                                .map(|r| (r.distance, r.item)),
                        );
                    })*
                }
            }
        }
    };
}

kd_trees!(
    1 => D1, 2 => D2, 3 => D3, 4 => D4, 5 => D5, 6 => D6, 7 => D7, 8 => D8,
    9 => D9, 10 => D10, 11 => D11, 12 => D12, 13 => D13, 14 => D14, 15 => D15, 16 => D16,
);

/// σ over one skill's dataset.
pub struct SubGoalGenerator {
    data: SubGoalDataset,
    low: Vec<f64>,
    inverse_range: Vec<f64>,
    tree: KdTree,
    /// Pairs grouped by initial state: group g holds `pair_order[group_start[g]..group_start[g + 1]]`.
    group_start: Vec<u32>,
    pair_order: Vec<u32>,
}

impl std::fmt::Debug for SubGoalGenerator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SubGoalGenerator")
            .field("pairs", &self.data.pairs())
            .field("initial_states", &(self.group_start.len() - 1))
            .finish()
    }
}

/// One of the k nearest initial states.
#[derive(Debug, Clone, PartialEq)]
pub struct NearInitialState<'a> {
    /// x0 as stored.
    pub state: &'a [f64],
    /// Distance from the query, in bounds-normalised units.
    pub distance: f64,
    /// The dataset pairs that start from it.
    pub pairs: &'a [u32],
}

/// A candidate substitution κ = (x_g, {x̂_g}): a pair with at least one successful episode.
#[derive(Debug, Clone, Copy)]
pub struct Substitution<'a> {
    data: &'a SubGoalDataset,
    /// Index of the pair in the dataset.
    pub pair: usize,
    /// Distance of its initial state from the query, in bounds-normalised units.
    pub distance: f64,
    /// Its successful episodes (at least one).
    pub successes: usize,
}

impl<'a> Substitution<'a> {
    /// x0 of the pair.
    pub fn initial_state(&self) -> &'a [f64] {
        self.data.initial_state(self.pair)
    }

    /// x_g, the sub-goal to ground.
    pub fn sub_goal(&self) -> &'a [f64] {
        self.data.sub_goal(self.pair)
    }

    /// The effect states x̂_g of the successful episodes, the set optimism is measured on.
    pub fn effect_states(&self) -> impl Iterator<Item = &'a [f64]> + 'a {
        let (data, pair) = (self.data, self.pair);
        (0..data.shape().effects_per_pair)
            .filter(move |&e| data.success(pair, e))
            .map(move |e| data.effect_state(pair, e))
    }

    /// Share of the pair's n episodes that succeeded.
    pub fn success_rate(&self) -> f64 {
        self.successes as f64 / self.data.shape().effects_per_pair as f64
    }
}

/// What σ(x) finds: the k nearest initial states and the candidate substitutions among their
/// pairs, nearest first (ties by pair index).
#[derive(Debug, Clone)]
pub struct Neighbourhood<'a> {
    /// The k nearest initial states (fewer when the dataset holds fewer), nearest first.
    pub initial_states: Vec<NearInitialState<'a>>,
    /// Pairs of those states with at least one successful episode.
    pub substitutions: Vec<Substitution<'a>>,
}

/// The substitution of highest optimism.
#[derive(Debug, Clone, Copy)]
pub struct OptimisticSubstitution<'a> {
    /// The substitution.
    pub substitution: Substitution<'a>,
    /// η(x_g | x) in [0, 1].
    pub optimism: f64,
    /// Effect states that satisfied the predicate (numerator of η).
    pub satisfied: usize,
}

impl SubGoalGenerator {
    /// Builds σ over `data`, whose states live in `state_space` (bounded, of the data's
    /// state dimension).
    pub fn new(data: SubGoalDataset, state_space: &Space) -> Result<Self, SkillError> {
        let dim = data.shape().state_dim;
        if state_space.len() != dim || state_space.shape().len() != 1 {
            return Err(SkillError::input(
                "state space",
                format!(
                    "shape {:?} does not match the dataset's state dimension {dim}",
                    state_space.shape()
                ),
            ));
        }
        if !state_space.is_bounded() {
            return Err(SkillError::input(
                "state space",
                "bounds must be finite to normalise distances",
            ));
        }
        if data.pairs() == 0 {
            return Err(SkillError::input("dataset", "holds no pairs"));
        }
        if data.pairs() >= u32::MAX as usize {
            return Err(SkillError::input(
                "dataset",
                "too many pairs for u32 indices",
            ));
        }
        let low = state_space.low().to_vec();
        // A degenerate (constant) element contributes nothing to distances.
        let inverse_range = state_space
            .low()
            .iter()
            .zip(state_space.high())
            .map(|(l, h)| if h > l { 1.0 / (h - l) } else { 0.0 })
            .collect::<Vec<_>>();

        // Group pairs by identical initial state (bit-exact), in order of first appearance.
        let mut order: Vec<u32> = (0..data.pairs() as u32).collect();
        let key = |p: u32| -> Vec<u64> {
            data.initial_state(p as usize)
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        order.sort_by_cached_key(|&p| (key(p), p));
        let mut group_start = vec![0u32];
        let mut points = Vec::new();
        for (i, &p) in order.iter().enumerate() {
            if i > 0 && key(order[i - 1]) != key(p) {
                group_start.push(i as u32);
            }
            if group_start.last() == Some(&(i as u32)) {
                let x0 = data.initial_state(p as usize);
                points.extend(
                    x0.iter()
                        .zip(&low)
                        .zip(&inverse_range)
                        .map(|((x, l), s)| (x - l) * s),
                );
            }
        }
        group_start.push(order.len() as u32);
        let tree = KdTree::build(&points, dim)
            .map_err(|e| SkillError::input("dataset", format!("KD-tree: {e}")))?;
        Ok(Self {
            data,
            low,
            inverse_range,
            tree,
            group_start,
            pair_order: order,
        })
    }

    /// The dataset searched.
    pub fn dataset(&self) -> &SubGoalDataset {
        &self.data
    }

    /// Number of distinct initial states in the tree.
    pub fn initial_states(&self) -> usize {
        self.group_start.len() - 1
    }

    /// σ(x): the `k` nearest initial states to `state` and the candidate substitutions.
    pub fn query(&self, state: &[f64], k: usize) -> Result<Neighbourhood<'_>, SkillError> {
        let dim = self.low.len();
        if state.len() != dim {
            return Err(SkillError::input(
                "state",
                format!("{} values, the dataset's states have {dim}", state.len()),
            ));
        }
        if let Some(i) = state.iter().position(|v| !v.is_finite()) {
            return Err(SkillError::input(
                "state",
                format!("element {i} is {}", state[i]),
            ));
        }
        let k = NonZero::new(k).ok_or_else(|| SkillError::input("k", "must be at least 1"))?;
        let mut query = [0.0; MAX_STATE_DIM];
        for (i, q) in query[..dim].iter_mut().enumerate() {
            *q = (state[i] - self.low[i]) * self.inverse_range[i];
        }
        let mut nearest = Vec::with_capacity(k.get());
        self.tree.nearest(&query[..dim], k, &mut nearest);

        let n = self.data.shape().effects_per_pair;
        let mut initial_states = Vec::with_capacity(nearest.len());
        let mut substitutions = Vec::new();
        for &(squared, group) in &nearest {
            let group = group as usize;
            let pairs = &self.pair_order
                [self.group_start[group] as usize..self.group_start[group + 1] as usize];
            let distance = squared.sqrt();
            initial_states.push(NearInitialState {
                state: self.data.initial_state(pairs[0] as usize),
                distance,
                pairs,
            });
            for &pair in pairs {
                let pair = pair as usize;
                let successes = (0..n).filter(|&e| self.data.success(pair, e)).count();
                if successes > 0 {
                    substitutions.push(Substitution {
                        data: &self.data,
                        pair,
                        distance,
                        successes,
                    });
                }
            }
        }
        substitutions.sort_by(|a, b| a.distance.total_cmp(&b.distance).then(a.pair.cmp(&b.pair)));
        Ok(Neighbourhood {
            initial_states,
            substitutions,
        })
    }

    /// x*_g(x) = argmax η(x_g | x) over σ(x) with `k` neighbours, `predicate` judging each
    /// effect state (e.g. IK of the next Pick). `None` when no nearby pair ever succeeded.
    ///
    /// Ties are broken by the higher success rate, then the nearer initial state, then the
    /// lower pair index, so the answer is deterministic. Optimism is compared exactly (as
    /// fractions), not in floating point.
    pub fn most_optimistic<'s>(
        &'s self,
        state: &[f64],
        k: usize,
        mut predicate: impl FnMut(&[f64]) -> bool,
    ) -> Result<Option<OptimisticSubstitution<'s>>, SkillError> {
        let neighbourhood = self.query(state, k)?;
        let mut best: Option<OptimisticSubstitution<'s>> = None;
        for substitution in neighbourhood.substitutions {
            let satisfied = substitution
                .effect_states()
                .filter(|x| predicate(x))
                .count();
            let candidate = OptimisticSubstitution {
                substitution,
                optimism: satisfied as f64 / substitution.successes as f64,
                satisfied,
            };
            if best.is_none_or(|b| better(&candidate, &b) == Ordering::Greater) {
                best = Some(candidate);
            }
        }
        Ok(best)
    }
}

impl SubGoalGenerator {
    /// Share of every episode from the `k` nearest initial states (failed pairs and
    /// failed episodes included) that succeeded with an effect state satisfying
    /// `predicate`: what to expect of a skill whose policy cannot be steered to a chosen
    /// sub-goal (EdgePush's takes none), where the argmax of
    /// [`SubGoalGenerator::most_optimistic`] would overstate it by its selection over
    /// candidates. `None` when the neighbourhood holds no episode.
    pub fn neighbourhood_share(
        &self,
        state: &[f64],
        k: usize,
        mut predicate: impl FnMut(&[f64]) -> bool,
    ) -> Result<Option<f64>, SkillError> {
        let neighbourhood = self.query(state, k)?;
        let episodes = self.episodes_in(&neighbourhood);
        let satisfied: usize = neighbourhood
            .substitutions
            .iter()
            .map(|s| s.effect_states().filter(|x| predicate(x)).count())
            .sum();
        Ok((episodes > 0).then(|| satisfied as f64 / episodes as f64))
    }
}

impl SubGoalGenerator {
    /// Every episode of `neighbourhood`'s initial states, failed pairs and failed episodes
    /// included: the denominator of [`SubGoalGenerator::neighbourhood_share`].
    pub fn episodes_in(&self, neighbourhood: &Neighbourhood<'_>) -> usize {
        neighbourhood
            .initial_states
            .iter()
            .map(|s| s.pairs.len())
            .sum::<usize>()
            * self.data.shape().effects_per_pair
    }
}

/// Orders two candidates: higher optimism, then success rate, then nearer, then lower index.
fn better(a: &OptimisticSubstitution, b: &OptimisticSubstitution) -> Ordering {
    let (sa, sb) = (a.substitution, b.substitution);
    // satisfied_a / successes_a vs satisfied_b / successes_b, cross-multiplied.
    (a.satisfied * sb.successes)
        .cmp(&(b.satisfied * sa.successes))
        .then(sa.successes.cmp(&sb.successes))
        .then(sb.distance.total_cmp(&sa.distance))
        .then(sb.pair.cmp(&sa.pair))
}
