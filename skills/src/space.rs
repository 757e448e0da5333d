//! Box spaces of a skill (state, goal, observation, action): a shape and per-element bounds.

/// A box: a tensor shape (without the batch dimension) and inclusive bounds per element,
/// flattened in row-major order.
#[derive(Debug, Clone, PartialEq)]
pub struct Space {
    shape: Vec<usize>,
    low: Vec<f64>,
    high: Vec<f64>,
}

impl Space {
    /// A space of `shape` with bounds of one value per element. Bounds may be infinite;
    /// `low <= high` element-wise.
    pub fn new(shape: Vec<usize>, low: Vec<f64>, high: Vec<f64>) -> Result<Self, String> {
        if shape.is_empty() || shape.contains(&0) {
            return Err(format!(
                "shape {shape:?} must have at least one dimension, each at least 1"
            ));
        }
        let len: usize = shape.iter().product();
        for (name, bound) in [("low", &low), ("high", &high)] {
            if bound.len() != len {
                return Err(format!(
                    "{name} has {} values; shape {shape:?} has {len} elements",
                    bound.len()
                ));
            }
            if let Some(i) = bound.iter().position(|v| v.is_nan()) {
                return Err(format!("{name}[{i}] is NaN"));
            }
        }
        if let Some(i) = (0..len).find(|&i| low[i] > high[i]) {
            return Err(format!(
                "high[{i}] = {} is below low[{i}] = {}",
                high[i], low[i]
            ));
        }
        Ok(Self { shape, low, high })
    }

    /// The tensor shape, without the batch dimension.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Number of elements (product of the shape).
    pub fn len(&self) -> usize {
        self.low.len()
    }

    /// Always false: a space has at least one element.
    pub fn is_empty(&self) -> bool {
        self.low.is_empty()
    }

    /// Lower bounds, one per element.
    pub fn low(&self) -> &[f64] {
        &self.low
    }

    /// Upper bounds, one per element.
    pub fn high(&self) -> &[f64] {
        &self.high
    }

    /// Whether every bound is finite.
    pub fn is_bounded(&self) -> bool {
        self.low.iter().chain(&self.high).all(|v| v.is_finite())
    }
}
