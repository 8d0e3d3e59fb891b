//! The off-policy training loop for discrete-action learners (DQN family): warm-up with
//! random actions, ε-greedy acting on the agent's view (the augmented state x_t of a delayed
//! env; Δ = 0 is the plain env), n-step transitions into uniform or prioritised replay, a
//! gradient step every `train_freq` env steps, and greedy evaluation on a separate env with
//! its own seed. Truncation is bootstrapped through, never treated as terminal.
//!
//! This is the first piece of the shared trainer; checkpoints, resume, logs and curves
//! arrive with the `train` command.

use autograd::Tensor;
use envs::{Action, EnvError, EnvSpec, Space};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::Serialize;

use crate::buffers::{Batch, NStep, PrioritizedReplay, Priority, Replay, ReplayBuffer, Transition};

/// What the loop needs from a learner. The algorithm's update stays in its own file.
pub trait OffPolicyAgent {
    /// Action for the agent's (augmented) observation; `explore` false = deterministic.
    fn act(
        &mut self,
        obs: &[f32],
        step: u64,
        explore: bool,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action;
    /// How an action is stored in replay: its values (continuous) or its index (discrete).
    fn encode_action(&self, a: &Action) -> Vec<f32>;
    fn action_dim(&self) -> usize;
    fn batch_size(&self) -> usize;
    fn gamma(&self) -> f64;
    /// One update on a batch (PER weights if any); returns |δ| per sample for priorities.
    fn update(
        &mut self,
        batch: &Batch,
        weights: Option<&Tensor>,
        step: u64,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64>;
    /// Called after every env step (hard target copies and the like).
    fn on_env_step(&mut self, _step: u64) {}
    /// Scales every learning rate to `fraction` of its configured value.
    fn set_lr_fraction(&mut self, _fraction: f64) {}
}
/// What a learner for `spec` is built for: the augmented observation size, the action
/// space, and the env's name (for messages).
pub fn agent_dims(spec: &EnvSpec) -> Result<(usize, Space, String), EnvError> {
    let env = spec.build_delayed()?;
    Ok((
        env.augmented_dim(),
        env.action_space().clone(),
        env.name().to_string(),
    ))
}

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

/// The evaluation env's seed stream for training seed `seed`: a SplitMix64 hash, so the
/// evaluation episodes (seeds `eval_seed(s) + i`) of different training seeds do not overlap.
/// (Offsetting the training seed instead made seeds 1–5 share most of their evaluation
/// starts, which correlated their evaluations.)
pub fn eval_seed(seed: u64) -> u64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Deterministic returns of `agent` over `episodes` episodes of `spec`, seeds `seed + i`.
pub fn evaluate<A: OffPolicyAgent>(
    agent: &mut A,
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
            let a = agent.act(&view.augmented(), step, false, &mut rng);
            let s = env.step(&a)?;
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

/// Trains `agent` on `spec`; returns every evaluation (the last one at `total_steps`).
/// Uniformly random actions until `learning_starts`, then the agent's own.
pub fn train<A: OffPolicyAgent>(
    spec: &EnvSpec,
    agent: &mut A,
    cfg: &OffPolicyConfig,
) -> Result<Vec<Evaluation>, EnvError> {
    let mut env = spec.build_delayed()?;
    let space: Space = env.action_space().clone();
    let obs_dim = env.augmented_dim();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x007E_570F_C0DE);
    let mut replay = match &cfg.per {
        None => Replay::Uniform(ReplayBuffer::new(
            cfg.buffer_size,
            obs_dim,
            agent.action_dim(),
        )),
        Some(p) => Replay::Prioritized(PrioritizedReplay::new(
            cfg.buffer_size,
            obs_dim,
            agent.action_dim(),
            p.alpha,
            p.priority,
        )),
    };
    let mut nstep = NStep::new(cfg.n_step, agent.gamma());
    let mut evals = Vec::new();
    let mut view = env.reset(Some(cfg.seed));
    for step in 1..=cfg.total_steps {
        let x = view.augmented();
        let a = if step <= cfg.learning_starts {
            space.sample(&mut rng)
        } else {
            agent.act(&x, step, true, &mut rng)
        };
        let s = env.step(&a)?;
        let t = Transition {
            obs: x,
            action: agent.encode_action(&a),
            reward: s.reward as f32,
            next_obs: s.view.augmented(),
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
            && replay.len() >= agent.batch_size()
        {
            // β anneals linearly to 1 over training (PER); the learning rate optionally decays
            let frac = step as f64 / cfg.total_steps as f64;
            let beta = cfg
                .per
                .as_ref()
                .map_or(1.0, |p| p.beta0 + (1.0 - p.beta0) * frac);
            agent.set_lr_fraction(1.0 - (1.0 - cfg.lr_final_fraction) * frac);
            let (batch, weights) = replay.sample(agent.batch_size(), beta, &mut rng);
            let td = agent.update(&batch, weights.as_ref(), step, &mut rng);
            replay.update_priorities(&batch.indices, &td);
        }
        agent.on_env_step(step);
        if step.is_multiple_of(cfg.eval_every) || step == cfg.total_steps {
            evals.push(evaluate(
                agent,
                spec,
                cfg.eval_episodes,
                eval_seed(cfg.seed),
                step,
            )?);
        }
    }
    Ok(evals)
}
