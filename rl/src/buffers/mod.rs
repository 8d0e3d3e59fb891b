//! Experience replay: a struct-of-arrays ring buffer (uniform sampling), n-step returns that
//! never cross an episode boundary, and prioritised replay on sum/min trees
//! (algorithms.md §0.4 and §3).

pub mod nstep;
pub mod prioritized;
pub mod replay;
pub mod sum_tree;

pub use nstep::NStep;
pub use prioritized::{PrioritizedReplay, Priority};
pub use replay::{Batch, ReplayBuffer, Transition};
pub use sum_tree::{MinTree, SumTree};

use rand::Rng;

/// The replay an off-policy learner samples from: uniform or prioritised.
pub enum Replay {
    Uniform(ReplayBuffer),
    Prioritized(PrioritizedReplay),
}

impl Replay {
    pub fn len(&self) -> usize {
        match self {
            Replay::Uniform(b) => b.len(),
            Replay::Prioritized(p) => p.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn push(&mut self, t: &Transition) {
        match self {
            Replay::Uniform(b) => {
                b.push(t);
            }
            Replay::Prioritized(p) => {
                p.push(t);
            }
        }
    }
    /// A batch and, for prioritised replay, its importance weights `[B, 1]`.
    pub fn sample(
        &mut self,
        batch: usize,
        beta: f64,
        rng: &mut impl Rng,
    ) -> (Batch, Option<autograd::Tensor>) {
        match self {
            Replay::Uniform(b) => (b.sample(batch, rng), None),
            Replay::Prioritized(p) => {
                let (b, w) = p.sample(batch, beta, rng);
                (b, Some(w))
            }
        }
    }
    /// Writes back |δ| for prioritised replay; nothing for uniform.
    pub fn update_priorities(&mut self, indices: &[usize], td_errors: &[f64]) {
        if let Replay::Prioritized(p) = self {
            p.update(indices, td_errors);
        }
    }
    /// Saves the whole replay (contents, priorities) to an archive file.
    pub fn save(&self, path: &std::path::Path) -> Result<(), crate::RlError> {
        let mut ar = crate::checkpoint::Archive::new(serde_json::json!({}));
        match self {
            Replay::Uniform(b) => b.save_to(&mut ar),
            Replay::Prioritized(p) => p.save_to(&mut ar),
        }
        ar.save(path)
    }
    /// Replaces the contents with those saved at `path`, which must be a replay of the same
    /// kind, capacity and dimensions as `self`.
    pub fn restore(&mut self, path: &std::path::Path) -> Result<(), crate::RlError> {
        let mut ar = crate::checkpoint::Archive::load(path)?;
        *self = match self {
            Replay::Uniform(b) => Replay::Uniform(ReplayBuffer::load_from(
                &mut ar,
                b.capacity(),
                b.obs_dim(),
                b.act_dim(),
            )?),
            Replay::Prioritized(p) => {
                let b = &p.buffer;
                Replay::Prioritized(PrioritizedReplay::load_from(
                    &mut ar,
                    b.capacity(),
                    b.obs_dim(),
                    b.act_dim(),
                    p.alpha,
                    p.kind,
                )?)
            }
        };
        Ok(())
    }
}
