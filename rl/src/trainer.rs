//! The off-policy training loop for discrete-action learners (DQN family): warm-up with
//! random actions, ε-greedy acting on the agent's view (the augmented state x_t of a delayed
//! env; Δ = 0 is the plain env), n-step transitions into uniform or prioritised replay, a
//! gradient step every `train_freq` env steps, and greedy evaluation on a separate env with
//! its own seed. Truncation is bootstrapped through, never treated as terminal.
//!
//! This is the first piece of the shared trainer; checkpoints, resume, logs and curves
//! arrive with the `train` command.

use envs::{Action, EnvError, EnvSpec, Space};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

use crate::buffers::{NStep, PrioritizedReplay, Priority, Replay, ReplayBuffer, Transition};
use crate::dqn::{Dqn, DqnConfig};
use crate::schedule::Linear;

#[derive(Clone, Debug)]
pub struct PerConfig {
    pub alpha: f64,
    pub beta0: f64,
    pub priority: Priority,
}

#[derive(Clone, Debug)]
pub struct OffPolicyConfig {
    pub total_steps: u64,
    pub learning_starts: u64,
    pub train_freq: u64,
    pub buffer_size: usize,
    pub n_step: usize,
    pub epsilon: Linear,
    pub per: Option<PerConfig>,
    pub eval_every: u64,
    pub eval_episodes: usize,
    pub seed: u64,
    /// Anneal the learning rate linearly from its initial value to this fraction of it by
    /// the last step (1.0: constant). A decaying rate keeps the final greedy policy from
    /// oscillating, which fixed-step thresholds measure.
    pub lr_final_fraction: f64,
}

impl Default for OffPolicyConfig {
    /// algorithms.md §21's verified CartPole settings.
    fn default() -> Self {
        OffPolicyConfig {
            total_steps: 100_000,
            learning_starts: 1_000,
            train_freq: 4,
            buffer_size: 100_000,
            n_step: 1,
            epsilon: Linear {
                start: 1.0,
                end: 0.05,
                steps: 10_000,
            },
            per: None,
            eval_every: 10_000,
            eval_episodes: 10,
            seed: 1,
            lr_final_fraction: 1.0,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    pub step: u64,
    pub mean: f64,
    pub median: f64,
    pub std: f64,
}

fn stats(step: u64, returns: &mut [f64]) -> Evaluation {
    let n = returns.len() as f64;
    let mean = returns.iter().sum::<f64>() / n;
    returns.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let m = returns.len();
    let median = if m % 2 == 1 {
        returns[m / 2]
    } else {
        0.5 * (returns[m / 2 - 1] + returns[m / 2])
    };
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    Evaluation {
        step,
        mean,
        median,
        std,
    }
}

/// Greedy returns of `agent` over `episodes` episodes of `spec`, seeds `seed + i`.
pub fn evaluate(
    agent: &Dqn,
    spec: &EnvSpec,
    episodes: usize,
    seed: u64,
    step: u64,
) -> Result<Evaluation, EnvError> {
    let mut env = spec.build_delayed()?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut returns = Vec::with_capacity(episodes);
    for ep in 0..episodes {
        let mut view = env.reset(Some(seed.wrapping_add(ep as u64)));
        let mut ret = 0.0;
        loop {
            let a = agent.act(&view.augmented(), 0.0, &mut rng);
            let s = env.step(&Action::Discrete(a))?;
            ret += s.reward;
            view = s.view;
            if s.terminated || s.truncated {
                break;
            }
        }
        returns.push(ret);
    }
    Ok(stats(step, &mut returns))
}

/// Trains a DQN / Double DQN agent on `spec`; returns the agent and every evaluation
/// (the last one at `total_steps`).
pub fn train_dqn(
    spec: &EnvSpec,
    dqn: DqnConfig,
    cfg: &OffPolicyConfig,
) -> Result<(Dqn, Vec<Evaluation>), EnvError> {
    let mut env = spec.build_delayed()?;
    let actions = match env.action_space() {
        Space::Discrete(n) => *n,
        Space::Box { .. } => {
            return Err(EnvError::InvalidConfig {
                env: env.name().into(),
                message: "DQN needs a discrete action space".into(),
            });
        }
    };
    let obs_dim = env.augmented_dim();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
    let mut agent = Dqn::new(obs_dim, actions, dqn, &mut rng);
    let mut replay = match &cfg.per {
        None => Replay::Uniform(ReplayBuffer::new(cfg.buffer_size, obs_dim, 1)),
        Some(p) => Replay::Prioritized(PrioritizedReplay::new(
            cfg.buffer_size,
            obs_dim,
            1,
            p.alpha,
            p.priority,
        )),
    };
    let gamma = agent.cfg.gamma;
    let mut nstep = NStep::new(cfg.n_step, gamma);
    let mut evals = Vec::new();
    let mut view = env.reset(Some(cfg.seed));
    for step in 1..=cfg.total_steps {
        let x = view.augmented();
        let a = if step <= cfg.learning_starts {
            rng.random_range(0..actions)
        } else {
            agent.act(&x, cfg.epsilon.at(step), &mut rng)
        };
        let s = env.step(&Action::Discrete(a))?;
        let next = s.view.augmented();
        let t = Transition {
            obs: x,
            action: vec![a as f32],
            reward: s.reward as f32,
            next_obs: next,
            terminated: s.terminated,
            discount: 0.0,
        };
        for nt in nstep.push(t, s.terminated || s.truncated) {
            replay.push(&nt);
        }
        view = if s.terminated || s.truncated {
            env.reset(None)
        } else {
            s.view
        };
        if step > cfg.learning_starts
            && step.is_multiple_of(cfg.train_freq)
            && replay.len() >= agent.cfg.batch_size
        {
            // β anneals linearly to 1 over training (PER)
            let beta = cfg.per.as_ref().map_or(1.0, |p| {
                p.beta0 + (1.0 - p.beta0) * step as f64 / cfg.total_steps as f64
            });
            let frac = step as f64 / cfg.total_steps as f64;
            let lr = agent.cfg.lr * (1.0 - (1.0 - cfg.lr_final_fraction) * frac);
            nn::Optimizer::set_lr(&mut agent.opt, lr);
            let (batch, weights) = replay.sample(agent.cfg.batch_size, beta, &mut rng);
            let st = agent.update(&batch, weights.as_ref());
            replay.update_priorities(&batch.indices, &st.td_errors);
        }
        agent.on_env_step(step);
        if step.is_multiple_of(cfg.eval_every) || step == cfg.total_steps {
            evals.push(evaluate(
                &agent,
                spec,
                cfg.eval_episodes,
                cfg.seed.wrapping_add(1_000_003),
                step,
            )?);
        }
    }
    Ok((agent, evals))
}
