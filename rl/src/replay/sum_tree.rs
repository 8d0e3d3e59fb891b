//! Segment trees over a power-of-two number of leaves: sums with prefix search, and minima.
//! O(log N) update, O(log N) search, O(1) total.

use serde::{Deserialize, Serialize};

/// A binary tree of sums over a power-of-two number of non-negative leaves: the
/// proportional sampler of prioritized replay (leaf i is drawn with probability value(i) / total).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SumTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    /// Room for `capacity` values, all 0.
    pub fn new(capacity: usize) -> Self {
        let leaves = capacity.max(1).next_power_of_two();
        SumTree {
            leaves,
            nodes: vec![0.0; 2 * leaves],
        }
    }
    /// Sets leaf `i` to `value` and updates its ancestors' sums; O(log N).
    ///
    /// Panics if `value` is negative, NaN or infinite, or if `i` is beyond the leaves.
    #[track_caller]
    pub fn set(&mut self, i: usize, value: f64) {
        assert!(
            value >= 0.0 && value.is_finite(),
            "SumTree::set: value {value} must be finite and >= 0"
        );
        let mut k = i + self.leaves;
        self.nodes[k] = value;
        while k > 1 {
            k /= 2;
            self.nodes[k] = self.nodes[2 * k] + self.nodes[2 * k + 1];
        }
    }
    /// The value of leaf `i` (0 if never set).
    pub fn get(&self, i: usize) -> f64 {
        self.nodes[i + self.leaves]
    }
    /// The sum of all leaves, O(1).
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }
    /// The leaf i with prefix(i) ≤ mass < prefix(i) + value(i), i.e. sampling by mass.
    /// Leaves of value 0 are never returned for mass < total.
    pub fn find(&self, mass: f64) -> usize {
        let mut mass = mass.clamp(0.0, self.total());
        let mut k = 1;
        while k < self.leaves {
            let left = self.nodes[2 * k];
            if mass < left || self.nodes[2 * k + 1] == 0.0 {
                k *= 2;
            } else {
                mass -= left;
                k = 2 * k + 1;
            }
        }
        k - self.leaves
    }
}

/// A binary tree of minima over a power-of-two number of leaves: the smallest priority
/// of prioritized replay (for the largest importance weight). Unset leaves are +inf.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MinTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl MinTree {
    /// Room for `capacity` values, all +inf (empty).
    pub fn new(capacity: usize) -> Self {
        let leaves = capacity.max(1).next_power_of_two();
        MinTree {
            leaves,
            nodes: vec![f64::INFINITY; 2 * leaves],
        }
    }
    /// Sets leaf `i` to `value` (+inf empties it) and updates its ancestors' minima; O(log N).
    pub fn set(&mut self, i: usize, value: f64) {
        let mut k = i + self.leaves;
        self.nodes[k] = value;
        while k > 1 {
            k /= 2;
            self.nodes[k] = self.nodes[2 * k].min(self.nodes[2 * k + 1]);
        }
    }
    /// The smallest leaf, +inf if all are empty; O(1).
    pub fn min(&self) -> f64 {
        self.nodes[1]
    }
}
