//! Gymnasium's `Discrete` and `Box` spaces, as far as the env needs them.

use serde::Serialize;

/// `Discrete(n)`: the integers 0..n.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Discrete {
    /// The number of values.
    pub n: usize,
}

impl Discrete {
    /// Whether `a` is one of 0..n.
    pub fn contains(&self, a: usize) -> bool {
        a < self.n
    }
}

/// `Box(low, high, shape, float32)` with one bound for every element.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoxSpace {
    /// C × H × W.
    pub shape: Vec<usize>,
    /// Lower bound of every element.
    pub low: f32,
    /// Upper bound of every element.
    pub high: f32,
}

impl BoxSpace {
    /// Elements in the space (the product of `shape`).
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the space has no element.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Right length, every value finite and within the bounds.
    pub fn contains(&self, x: &[f32]) -> bool {
        x.len() == self.len() && x.iter().all(|v| v.is_finite() && *v >= self.low && *v <= self.high)
    }
}
