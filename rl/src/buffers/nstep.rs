//! n-step returns (algorithms.md §0.4): R^(m)_t = Σ_{k<m} γ^k r_{t+k} with bootstrap factor
//! γ^m (1 − d_{t+m−1}), m = n inside an episode and shorter at its end. Never crosses an
//! episode boundary; truncation flushes the window but is not terminal (the targets bootstrap
//! through it).

use std::collections::VecDeque;

use super::replay::Transition;

/// Turns a stream of 1-step transitions into n-step ones.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct NStep {
    n: usize,
    gamma: f64,
    window: VecDeque<Transition>,
}

impl NStep {
    #[track_caller]
    pub fn new(n: usize, gamma: f64) -> Self {
        assert!(n >= 1, "NStep: n must be >= 1");
        NStep {
            n,
            gamma,
            window: VecDeque::with_capacity(n),
        }
    }
    /// The m-step transition starting at the oldest window entry, over its first m entries.
    fn emit(&self, m: usize) -> Transition {
        let first = &self.window[0];
        let last = &self.window[m - 1];
        let mut ret = 0.0f64;
        for (k, t) in self.window.iter().take(m).enumerate() {
            ret += self.gamma.powi(k as i32) * t.reward as f64;
        }
        Transition {
            obs: first.obs.clone(),
            action: first.action.clone(),
            reward: ret as f32,
            next_obs: last.next_obs.clone(),
            terminated: last.terminated,
            discount: self.gamma.powi(m as i32) as f32,
        }
    }
    /// Adds one step (its `reward` the 1-step reward, `terminated` its flag, `discount` unused)
    /// and returns the n-step transitions that became complete. `episode_end` is
    /// terminated || truncated: the window is flushed with shorter returns.
    pub fn push(&mut self, step: Transition, episode_end: bool) -> Vec<Transition> {
        let mut out = Vec::new();
        self.window.push_back(step);
        if episode_end {
            while !self.window.is_empty() {
                out.push(self.emit(self.window.len()));
                self.window.pop_front();
            }
        } else if self.window.len() == self.n {
            out.push(self.emit(self.n));
            self.window.pop_front();
        }
        out
    }
    /// Drops a partial window (e.g. when an episode is abandoned without an end flag).
    pub fn clear(&mut self) {
        self.window.clear();
    }
}
