//! The uniform replay buffer: a ring of fixed capacity, one flat f32 array per field.

use autograd::Tensor;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::checkpoint::Archive;
use crate::error::RlError;

/// One (possibly n-step) transition as stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    pub obs: Vec<f32>,
    /// Continuous components, or the index of a discrete action as one value.
    pub action: Vec<f32>,
    /// The (n-step) return Σ_{k<m} γ^k r_{t+k}.
    pub reward: f32,
    pub next_obs: Vec<f32>,
    /// A true terminal state: the target does not bootstrap.
    pub terminated: bool,
    /// γ^m, the bootstrap discount of this sample (m ≤ n steps).
    pub discount: f32,
}

/// A mini-batch as tensors: obs `[B, obs_dim]`, actions `[B, act_dim]`, rewards, dones
/// (terminated) and discounts `[B, 1]`; `indices` locate the samples (for PER updates).
#[derive(Clone, Debug)]
pub struct Batch {
    pub obs: Tensor,
    pub actions: Tensor,
    pub rewards: Tensor,
    pub next_obs: Tensor,
    pub dones: Tensor,
    pub discounts: Tensor,
    pub indices: Vec<usize>,
}

impl Batch {
    /// The discrete actions as indices (the single action column, rounded).
    pub fn discrete_actions(&self) -> Vec<usize> {
        self.actions
            .data()
            .iter()
            .map(|&a| a.round() as usize)
            .collect()
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    dones: Vec<f32>,
    discounts: Vec<f32>,
    /// Next slot to write.
    head: usize,
    len: usize,
}

impl ReplayBuffer {
    #[track_caller]
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        assert!(capacity > 0, "ReplayBuffer: capacity must be > 0");
        ReplayBuffer {
            capacity,
            obs_dim,
            act_dim,
            obs: vec![0.0; capacity * obs_dim],
            actions: vec![0.0; capacity * act_dim],
            rewards: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            dones: vec![0.0; capacity],
            discounts: vec![0.0; capacity],
            head: 0,
            len: 0,
        }
    }
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }
    /// Stores `t`, overwriting the oldest entry when full; returns its slot.
    #[track_caller]
    pub fn push(&mut self, t: &Transition) -> usize {
        assert!(
            t.obs.len() == self.obs_dim
                && t.next_obs.len() == self.obs_dim
                && t.action.len() == self.act_dim,
            "ReplayBuffer::push: obs {} / next_obs {} / action {} vs dims {} and {}",
            t.obs.len(),
            t.next_obs.len(),
            t.action.len(),
            self.obs_dim,
            self.act_dim
        );
        let i = self.head;
        let (o, a) = (self.obs_dim, self.act_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(&t.obs);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(&t.next_obs);
        self.actions[i * a..(i + 1) * a].copy_from_slice(&t.action);
        self.rewards[i] = t.reward;
        self.dones[i] = if t.terminated { 1.0 } else { 0.0 };
        self.discounts[i] = t.discount;
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        i
    }
    /// The transition in slot `i`.
    pub fn get(&self, i: usize) -> Transition {
        let (o, a) = (self.obs_dim, self.act_dim);
        Transition {
            obs: self.obs[i * o..(i + 1) * o].to_vec(),
            action: self.actions[i * a..(i + 1) * a].to_vec(),
            reward: self.rewards[i],
            next_obs: self.next_obs[i * o..(i + 1) * o].to_vec(),
            terminated: self.dones[i] != 0.0,
            discount: self.discounts[i],
        }
    }
    /// `batch` slots uniformly with replacement.
    #[track_caller]
    pub fn sample(&self, batch: usize, rng: &mut impl Rng) -> Batch {
        assert!(self.len > 0, "ReplayBuffer::sample: the buffer is empty");
        let idx: Vec<usize> = (0..batch).map(|_| rng.random_range(0..self.len)).collect();
        self.gather(idx)
    }
    /// The slots `indices` as a batch.
    pub fn gather(&self, indices: Vec<usize>) -> Batch {
        let b = indices.len();
        let (o, a) = (self.obs_dim, self.act_dim);
        let rows = |src: &[f32], w: usize| {
            let mut out = Vec::with_capacity(b * w);
            for &i in &indices {
                out.extend_from_slice(&src[i * w..(i + 1) * w]);
            }
            out
        };
        Batch {
            obs: Tensor::from_vec([b, o], rows(&self.obs, o)),
            actions: Tensor::from_vec([b, a], rows(&self.actions, a)),
            rewards: Tensor::from_vec([b, 1], rows(&self.rewards, 1)),
            next_obs: Tensor::from_vec([b, o], rows(&self.next_obs, o)),
            dones: Tensor::from_vec([b, 1], rows(&self.dones, 1)),
            discounts: Tensor::from_vec([b, 1], rows(&self.discounts, 1)),
            indices,
        }
    }

    /// Stores the filled rows (the first `len` slots: a ring fills from slot 0) in `ar`.
    pub fn save_to(&self, ar: &mut Archive) {
        ar.meta["buffer"] = serde_json::json!({
            "capacity": self.capacity, "obs_dim": self.obs_dim, "act_dim": self.act_dim,
            "head": self.head, "len": self.len,
        });
        let (n, o, a) = (self.len, self.obs_dim, self.act_dim);
        ar.put_f32("obs", &self.obs[..n * o]);
        ar.put_f32("actions", &self.actions[..n * a]);
        ar.put_f32("rewards", &self.rewards[..n]);
        ar.put_f32("next_obs", &self.next_obs[..n * o]);
        ar.put_f32("dones", &self.dones[..n]);
        ar.put_f32("discounts", &self.discounts[..n]);
    }
    /// The buffer saved by `save_to`, which must have this capacity and these dimensions.
    pub fn load_from(
        ar: &mut Archive,
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
    ) -> Result<Self, RlError> {
        #[derive(Deserialize)]
        struct Meta {
            capacity: usize,
            obs_dim: usize,
            act_dim: usize,
            head: usize,
            len: usize,
        }
        let m: Meta = ar.meta_field("buffer")?;
        if (m.capacity, m.obs_dim, m.act_dim) != (capacity, obs_dim, act_dim) {
            return Err(RlError::config(format!(
                "the checkpoint's replay holds capacity {} obs {} act {}, this run wants {capacity}, {obs_dim}, {act_dim}",
                m.capacity, m.obs_dim, m.act_dim
            )));
        }
        if m.len > capacity || m.head >= capacity || (m.len < capacity && m.head != m.len) {
            return Err(RlError::config(format!(
                "the checkpoint's replay is inconsistent (len {}, head {}, capacity {capacity})",
                m.len, m.head
            )));
        }
        let mut b = ReplayBuffer::new(capacity, obs_dim, act_dim);
        let n = m.len;
        b.obs[..n * obs_dim].copy_from_slice(&ar.take_f32("obs", n * obs_dim)?);
        b.actions[..n * act_dim].copy_from_slice(&ar.take_f32("actions", n * act_dim)?);
        b.rewards[..n].copy_from_slice(&ar.take_f32("rewards", n)?);
        b.next_obs[..n * obs_dim].copy_from_slice(&ar.take_f32("next_obs", n * obs_dim)?);
        b.dones[..n].copy_from_slice(&ar.take_f32("dones", n)?);
        b.discounts[..n].copy_from_slice(&ar.take_f32("discounts", n)?);
        b.head = m.head;
        b.len = n;
        Ok(b)
    }
}
