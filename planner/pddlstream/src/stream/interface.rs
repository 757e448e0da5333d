//! The sampler interface: streams (generators and tests) and cost functions, registered by
//! the names used in the stream file.

use std::collections::HashMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{Fact, Value};

/// What one call of a stream returned.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StreamResult {
    /// New output tuples (each of the stream's output arity; empty tuples for a test that holds).
    pub outputs: Vec<Vec<Value>>,
    /// No further call can produce anything new.
    pub exhausted: bool,
}

impl StreamResult {
    /// Output tuples, more may follow on later calls.
    pub fn some(outputs: Vec<Vec<Value>>) -> Self {
        Self {
            outputs,
            exhausted: false,
        }
    }
    /// The last output tuples: the stream is exhausted after them.
    pub fn last(outputs: Vec<Vec<Value>>) -> Self {
        Self {
            outputs,
            exhausted: true,
        }
    }
    /// Nothing this time; a later call may succeed.
    pub fn none() -> Self {
        Self::default()
    }
    /// Nothing now or ever.
    pub fn exhausted() -> Self {
        Self {
            outputs: Vec::new(),
            exhausted: true,
        }
    }
    /// A test's answer: one empty tuple when it holds; tests are exhausted after one call.
    pub fn test(holds: bool) -> Self {
        Self {
            outputs: if holds { vec![Vec::new()] } else { Vec::new() },
            exhausted: true,
        }
    }
}

/// A stream: called repeatedly with the same inputs, it yields more output tuples.
/// Tests (streams without outputs) answer with [`StreamResult::test`].
pub trait StreamFn: Send {
    fn call(&mut self, inputs: &[Value]) -> StreamResult;

    /// A call of a stream that reads the state (declared with `:fluents`): `fluents` are the
    /// facts of those predicates where the plan uses the result.
    fn call_in_state(&mut self, inputs: &[Value], _fluents: &[Fact]) -> StreamResult {
        self.call(inputs)
    }

    /// Whether [`Self::call_in_state`] reads its fluents; checked against the stream file.
    fn reads_fluents(&self) -> bool {
        false
    }

    /// Called once before planning with a seed derived from the planner's seed and the
    /// stream's name; samplers should restart their random source from it.
    fn reseed(&mut self, _seed: u64) {}
}

impl<F: FnMut(&[Value]) -> StreamResult + Send> StreamFn for F {
    fn call(&mut self, inputs: &[Value]) -> StreamResult {
        self(inputs)
    }
}

/// A sampler with its own seeded random source: `f(rng, inputs)`.
pub struct Sampler<F> {
    rng: ChaCha8Rng,
    f: F,
}

impl<F: FnMut(&mut ChaCha8Rng, &[Value]) -> StreamResult + Send> Sampler<F> {
    pub fn new(f: F) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(0),
            f,
        }
    }
}

impl<F: FnMut(&mut ChaCha8Rng, &[Value]) -> StreamResult + Send> StreamFn for Sampler<F> {
    fn call(&mut self, inputs: &[Value]) -> StreamResult {
        (self.f)(&mut self.rng, inputs)
    }
    fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }
}

/// A stream that reads the state: `f(inputs, fluents)` (see [`StreamFn::call_in_state`]).
pub struct FluentStream<F>(pub F);

impl<F: FnMut(&[Value], &[Fact]) -> StreamResult + Send> StreamFn for FluentStream<F> {
    fn call(&mut self, inputs: &[Value]) -> StreamResult {
        (self.0)(inputs, &[])
    }
    fn call_in_state(&mut self, inputs: &[Value], fluents: &[Fact]) -> StreamResult {
        (self.0)(inputs, fluents)
    }
    fn reads_fluents(&self) -> bool {
        true
    }
}

/// A `:function`: a cost for the given inputs, or `None` where it is undefined (the action
/// using it is then not possible for these arguments).
pub trait FunctionFn: Send {
    fn evaluate(&mut self, inputs: &[Value]) -> Option<f64>;
}

impl<F: FnMut(&[Value]) -> Option<f64> + Send> FunctionFn for F {
    fn evaluate(&mut self, inputs: &[Value]) -> Option<f64> {
        self(inputs)
    }
}

/// Planner-side knowledge about a stream.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StreamInfo {
    /// Prior probability that a call yields at least one output.
    pub p_success: f64,
    /// Prior cost of one call, in arbitrary effort units.
    pub overhead: f64,
    /// Value assumed for a `:function` before it can be evaluated (should be a lower bound).
    pub optimistic_value: f64,
    /// One optimistic object per output for all instances on the same named objects (the
    /// inputs that are names), whatever their other inputs: for a stream whose outputs feed
    /// its own inputs (a skill's effect pose, from which the skill could start again), so the
    /// optimistic problem does not grow by a level of new objects at every complexity step.
    #[serde(default)]
    pub optimistic_by_objects: bool,
    /// Called as soon as an instance has real inputs, while the optimistic problem is built,
    /// instead of being assumed to succeed (PDDLStream's `eager`): for a cheap stream that
    /// fails for most inputs, so that the search is not handed one failing choice after
    /// another, each costing a search of its own. Not for fluent streams (they are called
    /// in a plan's states), nor for costly ones (every real instance is called).
    #[serde(default)]
    pub eager: bool,
}

impl Default for StreamInfo {
    fn default() -> Self {
        Self {
            p_success: 1.0,
            overhead: 1.0,
            optimistic_value: 1.0,
            optimistic_by_objects: false,
            eager: false,
        }
    }
}

/// Implementations of the streams and functions of a stream file, by name.
#[derive(Default)]
pub struct StreamMap {
    pub(crate) streams: HashMap<String, Box<dyn StreamFn>>,
    pub(crate) functions: HashMap<String, Box<dyn FunctionFn>>,
    pub(crate) info: HashMap<String, StreamInfo>,
}

impl StreamMap {
    pub fn new() -> Self {
        Self::default()
    }

    /// Registers the stream (or test) declared as `name`.
    pub fn stream(mut self, name: &str, f: impl StreamFn + 'static) -> Self {
        self.streams.insert(name.to_lowercase(), Box::new(f));
        self
    }

    /// Registers the `:function` declared as `name`.
    pub fn function(mut self, name: &str, f: impl FunctionFn + 'static) -> Self {
        self.functions.insert(name.to_lowercase(), Box::new(f));
        self
    }

    /// Sets planner-side information for a stream or function.
    pub fn info(mut self, name: &str, info: StreamInfo) -> Self {
        self.info.insert(name.to_lowercase(), info);
        self
    }

    pub(crate) fn info_of(&self, name: &str) -> StreamInfo {
        self.info.get(name).cloned().unwrap_or_default()
    }
}
