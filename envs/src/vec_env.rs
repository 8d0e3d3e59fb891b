//! N copies of an environment stepped together, in parallel with rayon when it pays.
//! Each copy has its own generator (seeded `seed + i`), so results do not depend on the
//! thread count. A copy whose episode ends is reset at once ("same-step" autoreset, as
//! Stable-Baselines3): its `Step` keeps the final observation and `reset_obs` holds the new one.

use rayon::prelude::*;

use crate::core::{Action, Env, EnvError, Step};

/// Below this many copies, stepping sequentially is cheaper than rayon's dispatch.
const PARALLEL_MIN_COPIES: usize = 8;

/// N environments stepped together with same-step autoreset (module docs); stepped in
/// parallel from 8 copies on unless [`VecEnv::sequential`].
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    parallel: bool,
}

/// One copy's step and, if its episode ended, the next episode's first observation.
type CopyResult = Result<(Step, Option<Vec<f32>>), EnvError>;

/// The result of stepping every copy.
#[derive(Clone, Debug, PartialEq)]
pub struct VecStep {
    /// Each copy's step, in copy order; an ended episode's `Step` keeps its final observation.
    pub steps: Vec<Step>,
    /// For copies whose episode ended on this step: the first observation of the next one.
    pub reset_obs: Vec<Option<Vec<f32>>>,
}

impl VecEnv {
    /// `n` copies built by `make(i)`.
    pub fn new(n: usize, make: impl Fn(usize) -> Box<dyn Env>) -> Self {
        VecEnv {
            envs: (0..n).map(make).collect(),
            parallel: true,
        }
    }
    /// Forces sequential stepping (for timing comparisons; results are identical).
    pub fn sequential(mut self) -> Self {
        self.parallel = false;
        self
    }
    /// Number of copies.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    /// True when there are no copies.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    /// Copy `i` (panics if `i` is out of range).
    pub fn env(&self, i: usize) -> &dyn Env {
        self.envs[i].as_ref()
    }
    /// Resets copy i with seed `seed + i`.
    pub fn reset(&mut self, seed: u64) -> Vec<Vec<f32>> {
        self.envs
            .iter_mut()
            .enumerate()
            .map(|(i, e)| e.reset(Some(seed.wrapping_add(i as u64))))
            .collect()
    }
    /// Steps copy i with `actions[i]`; the first error (by copy index) is returned.
    pub fn step(&mut self, actions: &[Action]) -> Result<VecStep, EnvError> {
        if actions.len() != self.envs.len() {
            let name = self
                .envs
                .first()
                .map_or("VecEnv".to_string(), |e| e.name().to_string());
            return Err(EnvError::InvalidAction {
                env: name,
                message: format!("{} actions for {} copies", actions.len(), self.envs.len()),
            });
        }
        let one =
            |(e, a): (&mut Box<dyn Env>, &Action)| -> Result<(Step, Option<Vec<f32>>), EnvError> {
                let s = e.step(a)?;
                let r = (s.terminated || s.truncated).then(|| e.reset(None));
                Ok((s, r))
            };
        let results: Vec<CopyResult> = if self.parallel && self.envs.len() >= PARALLEL_MIN_COPIES {
            self.envs
                .par_iter_mut()
                .zip(actions.par_iter())
                .map(one)
                .collect()
        } else {
            self.envs.iter_mut().zip(actions).map(one).collect()
        };
        let mut out = VecStep {
            steps: Vec::with_capacity(results.len()),
            reset_obs: Vec::with_capacity(results.len()),
        };
        for r in results {
            let (s, o) = r?;
            out.steps.push(s);
            out.reset_obs.push(o);
        }
        Ok(out)
    }
}
