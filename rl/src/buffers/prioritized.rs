//! Prioritised experience replay (Schaul et al. 2016; algorithms.md §3).
//!
//! P(i) = p_i^α / Σ_k p_k^α with p_i = |δ_i| + ε (proportional) or p_i = 1/rank(i) (rank-based,
//! rank 1 = largest |δ|). Sampling is stratified: the total mass is cut into B equal segments
//! and one sample is drawn uniformly in each. Importance weights
//! w_i = (N·P(i))^{−β} / max_j w_j, where max_j w_j = (N·P_min)^{−β} comes from the min-tree.
//! New transitions get the largest priority seen so far.
//!
//! Powers use the pure-Rust `libm::pow` (see rl/Cargo.toml for why not glibc's).
//!
//! Rank-based priorities depend on every |δ|, so the ranks are recomputed (a sort, O(N log N))
//! before a sample whenever priorities have changed since the last one.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::checkpoint::Archive;
use crate::error::RlError;

use super::replay::{Batch, ReplayBuffer, Transition};
use super::sum_tree::{MinTree, SumTree};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Priority {
    /// p = |δ| + eps
    Proportional { eps: f64 },
    /// p = 1 / rank(|δ|)
    RankBased,
}

pub struct PrioritizedReplay {
    pub buffer: ReplayBuffer,
    pub alpha: f64,
    pub kind: Priority,
    sums: SumTree,
    mins: MinTree,
    /// |δ| (or the initial max priority) per slot, before the α power.
    raw: Vec<f64>,
    max_raw: f64,
    ranks_stale: bool,
}

impl PrioritizedReplay {
    pub fn new(
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
        alpha: f64,
        kind: Priority,
    ) -> Self {
        PrioritizedReplay {
            buffer: ReplayBuffer::new(capacity, obs_dim, act_dim),
            alpha,
            kind,
            sums: SumTree::new(capacity),
            mins: MinTree::new(capacity),
            raw: vec![0.0; capacity],
            max_raw: 1.0,
            ranks_stale: false,
        }
    }
    pub fn len(&self) -> usize {
        self.buffer.len()
    }
    pub fn is_empty(&self) -> bool {
        self.buffer.is_empty()
    }
    fn set_leaf(&mut self, i: usize, p: f64) {
        let v = libm::pow(p, self.alpha);
        self.sums.set(i, v);
        self.mins.set(i, v);
    }
    /// Stores `t` with the current maximum priority.
    pub fn push(&mut self, t: &Transition) -> usize {
        let i = self.buffer.push(t);
        self.raw[i] = self.max_raw;
        match self.kind {
            Priority::Proportional { eps } => self.set_leaf(i, self.max_raw + eps),
            Priority::RankBased => self.ranks_stale = true,
        }
        i
    }
    /// Writes back |δ| for the sampled slots.
    pub fn update(&mut self, indices: &[usize], td_errors: &[f64]) {
        for (&i, &d) in indices.iter().zip(td_errors) {
            let d = d.abs();
            self.raw[i] = d;
            self.max_raw = self.max_raw.max(d);
            match self.kind {
                Priority::Proportional { eps } => self.set_leaf(i, d + eps),
                Priority::RankBased => self.ranks_stale = true,
            }
        }
    }
    fn refresh_ranks(&mut self) {
        if !self.ranks_stale {
            return;
        }
        let n = self.buffer.len();
        let mut order: Vec<usize> = (0..n).collect();
        // rank 1 = largest |δ|; ties broken by slot for determinism
        order.sort_by(|&a, &b| {
            self.raw[b]
                .partial_cmp(&self.raw[a])
                .unwrap()
                .then(a.cmp(&b))
        });
        for (rank, &i) in order.iter().enumerate() {
            self.set_leaf(i, 1.0 / (rank + 1) as f64);
        }
        self.ranks_stale = false;
    }
    /// P(i) for slot i (exact, from the trees).
    pub fn probability(&mut self, i: usize) -> f64 {
        self.refresh_ranks();
        self.sums.get(i) / self.sums.total()
    }
    /// A stratified prioritised batch and its importance weights `[B, 1]`.
    #[track_caller]
    pub fn sample(
        &mut self,
        batch: usize,
        beta: f64,
        rng: &mut impl Rng,
    ) -> (Batch, autograd::Tensor) {
        assert!(
            !self.is_empty(),
            "PrioritizedReplay::sample: the buffer is empty"
        );
        self.refresh_ranks();
        let total = self.sums.total();
        let segment = total / batch as f64;
        let n = self.buffer.len() as f64;
        let max_w = libm::pow(n * self.mins.min() / total, -beta);
        let mut idx = Vec::with_capacity(batch);
        let mut w = Vec::with_capacity(batch);
        for k in 0..batch {
            let mass = segment * (k as f64 + rng.random::<f64>());
            let i = self.sums.find(mass).min(self.buffer.len() - 1);
            let p = self.sums.get(i) / total;
            idx.push(i);
            w.push((libm::pow(n * p, -beta) / max_w) as f32);
        }
        let weights = autograd::Tensor::from_vec([batch, 1], w);
        (self.buffer.gather(idx), weights)
    }

    /// Stores the buffer, the raw priorities and the tree leaves (the trees' inner nodes are
    /// a function of their leaves, so rebuilding them gives identical values).
    pub fn save_to(&self, ar: &mut Archive) {
        self.buffer.save_to(ar);
        let n = self.buffer.len();
        ar.meta["priorities"] = serde_json::json!({
            "alpha": self.alpha, "kind": self.kind, "max_raw": self.max_raw,
            "ranks_stale": self.ranks_stale,
        });
        ar.put_f64("raw_priorities", &self.raw[..n]);
        let leaves: Vec<f64> = (0..n).map(|i| self.sums.get(i)).collect();
        ar.put_f64("tree_leaves", &leaves);
    }
    pub fn load_from(
        ar: &mut Archive,
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
        alpha: f64,
        kind: Priority,
    ) -> Result<Self, RlError> {
        #[derive(Deserialize)]
        struct Meta {
            alpha: f64,
            kind: Priority,
            max_raw: f64,
            ranks_stale: bool,
        }
        let m: Meta = ar.meta_field("priorities")?;
        if m.alpha != alpha || m.kind != kind {
            return Err(RlError::config(format!(
                "the checkpoint's prioritised replay has alpha {} and {:?}, this run wants {alpha} and {kind:?}",
                m.alpha, m.kind
            )));
        }
        let buffer = ReplayBuffer::load_from(ar, capacity, obs_dim, act_dim)?;
        let n = buffer.len();
        let mut p = PrioritizedReplay::new(capacity, obs_dim, act_dim, alpha, kind);
        p.buffer = buffer;
        p.raw[..n].copy_from_slice(&ar.take_f64("raw_priorities", n)?);
        for (i, v) in ar.take_f64("tree_leaves", n)?.into_iter().enumerate() {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(RlError::config(format!(
                    "the checkpoint's priority {v} at slot {i} is not a finite non-negative number"
                )));
            }
            p.sums.set(i, v);
            p.mins.set(i, v);
        }
        p.max_raw = m.max_raw;
        p.ranks_stale = m.ranks_stale;
        Ok(p)
    }
}
