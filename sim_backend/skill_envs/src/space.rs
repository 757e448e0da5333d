//! Box-shaped observation and action spaces: a shape, and per-element bounds.

use serde::{Deserialize, Serialize};

use crate::env::EnvError;

/// A box of `f32` vectors, flattened row-major: element `i` lies in `[low[i], high[i]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    /// Logical shape, outermost first (`[8]` for a vector, `[48, 64]` for an image of
    /// 48 rows and 64 columns). The flat length is the product.
    pub shape: Vec<usize>,
    /// Lower bound of every element.
    pub low: Vec<f32>,
    /// Upper bound of every element.
    pub high: Vec<f32>,
}

impl BoxSpace {
    /// A space of `shape` whose every element lies in `[low, high]`.
    pub fn uniform(shape: Vec<usize>, low: f32, high: f32) -> Self {
        let n = shape.iter().product();
        Self {
            shape,
            low: vec![low; n],
            high: vec![high; n],
        }
    }

    /// A flat vector space with one `(low, high)` pair per element.
    pub fn vector(bounds: &[(f32, f32)]) -> Self {
        Self {
            shape: vec![bounds.len()],
            low: bounds.iter().map(|b| b.0).collect(),
            high: bounds.iter().map(|b| b.1).collect(),
        }
    }

    /// Number of elements of the flat vector.
    pub fn len(&self) -> usize {
        self.low.len()
    }

    /// True for a space of no elements.
    pub fn is_empty(&self) -> bool {
        self.low.is_empty()
    }

    /// True when `x` has the space's length and every element is within its bounds.
    pub fn contains(&self, x: &[f32]) -> bool {
        x.len() == self.len()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }

    /// Clamps each element of `x` into its bounds (observations of states past the bounds,
    /// such as an object on the floor beyond the table).
    pub fn clamp(&self, x: &mut [f32]) {
        for (v, (lo, hi)) in x.iter_mut().zip(self.low.iter().zip(&self.high)) {
            *v = v.clamp(*lo, *hi);
        }
    }

    /// Refuses an action of the wrong length, or with an element that is not finite or lies
    /// outside its bounds, naming the element.
    pub fn check_action(&self, action: &[f32]) -> Result<(), EnvError> {
        if action.len() != self.len() {
            return Err(EnvError::ActionLength {
                expected: self.len(),
                got: action.len(),
            });
        }
        for (index, (v, (lo, hi))) in action
            .iter()
            .zip(self.low.iter().zip(&self.high))
            .enumerate()
        {
            if !(v.is_finite() && *v >= *lo && *v <= *hi) {
                return Err(EnvError::ActionOutOfBounds {
                    index,
                    value: *v,
                    low: *lo,
                    high: *hi,
                });
            }
        }
        Ok(())
    }
}
