//! Soft Actor-Critic (Haarnoja et al. 2018) as the delayed-RL family's code has it (CleanRL;
//! algorithms.md §4 and §0.4), on the agent's view x. With a delay this is A-SAC, the
//! augmented-state baseline of AD-RL (§8): actor and critics on x_t, rewards paired with
//! their actions through hindsight; the input grows as |S| + Δ|A|, which is the point of
//! the baseline.
//!
//! ```text
//! critic  y = r^(n) + γ^n (1 − d) [min_j Q̄_j(x', ã') − α log π(ã'|x')],  ã' ~ π(·|x')
//!         L_Q = Σ_j mean w (Q_j(x, a) − y)²
//! actor   L_π = mean [α log π(ã|x) − min_j Q_j(x, ã)],  ã ~ π(·|x), critics frozen;
//!         every `policy_frequency` updates, that many actor (and α) steps
//! α       L_α = mean [−α (log π(ã|x) + H̄)], a fresh no-grad sample, H̄ = −|A|
//! targets θ̄ ← τθ + (1 − τ)θ̄ after every critic step
//! ```

use std::path::Path;

use envs::{Action, AgentView, Space};
use nn::Init;
use nn::heads::LogStd;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::common::sac::{SacCore, SacFamily, SacInputs};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::EnvDims;

/// Defaults: the delayed-RL family's (CleanRL) values, algorithms.md §4.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden sizes of the actor's trunk and of each critic (default `[256, 256]`).
    pub hidden: Vec<usize>,
    /// Adam's learning rate for the actor (default 3e-4).
    pub actor_lr: f64,
    /// Adam's learning rate for the twin critics (default 1e-3).
    pub critic_lr: f64,
    /// Adam's learning rate for log α (default 1e-3).
    pub alpha_lr: f64,
    /// γ, the discount factor in [0, 1] (default 0.99).
    pub gamma: f64,
    /// τ of the Polyak target update θ̄ ← τθ + (1 − τ)θ̄, in (0, 1] (default 0.005).
    pub tau: f64,
    /// Transitions per update (default 256).
    pub batch_size: usize,
    /// Actor and α: `policy_frequency` steps after every `policy_frequency`-th update
    /// (CleanRL's "policy frequency"; it counts updates, not env steps).
    pub policy_frequency: u64,
    /// Learn α (true) or keep it at `initial_alpha`.
    pub autotune: bool,
    /// α's starting value, positive (default 1).
    pub initial_alpha: f64,
    /// How the actor's raw log-std is bounded (default CleanRL's tanh squash onto [−5, 2]).
    pub log_std: LogStd,
    /// Weight initialisation of every layer (PyTorch's default; BPQL: orthogonal).
    pub init: Init,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            hidden: vec![256, 256],
            actor_lr: 3e-4,
            critic_lr: 1e-3,
            alpha_lr: 1e-3,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            policy_frequency: 2,
            autotune: true,
            initial_alpha: 1.0,
            log_std: LogStd::CLEANRL,
            init: Init::TorchDefault,
        }
    }
}

impl SacConfig {
    /// Every value in range, or the first one that is not, by its config key.
    pub fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("agent.{key}: {why}")));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", "needs at least one layer, every size >= 1");
        }
        for (key, lr) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("alpha_lr", self.alpha_lr),
        ] {
            if !(lr > 0.0 && lr.is_finite()) {
                return bad(key, "must be a positive number");
            }
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "must be in (0, 1]");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1");
        }
        if self.policy_frequency == 0 {
            return bad("policy_frequency", "must be >= 1");
        }
        if !(self.initial_alpha > 0.0 && self.initial_alpha.is_finite()) {
            return bad("initial_alpha", "must be a positive number");
        }
        Ok(())
    }

    /// The box bounds of a continuous env, or an error naming the algorithm.
    pub fn action_box(dims: &EnvDims, algo: &str) -> Result<(Vec<f64>, Vec<f64>), RlError> {
        match &dims.space {
            Space::Box { low, high } if low.iter().chain(high).all(|v| v.is_finite()) => {
                Ok((low.clone(), high.clone()))
            }
            Space::Box { .. } => Err(RlError::config(format!(
                "{}: {algo} needs a bounded action box (the tanh-Gaussian maps onto it)",
                dims.name
            ))),
            Space::Discrete(_) => Err(RlError::config(format!(
                "{}: {algo} needs a continuous (box) action space",
                dims.name
            ))),
        }
    }
}

/// SAC on the agent's view: the SAC core with the view for actor and critics alike.
pub struct Sac {
    /// The SAC core, built with the view's width for both actor and critic inputs.
    pub core: SacCore,
}

impl Sac {
    /// A SAC learner on `input`-wide views with the action box `low`..`high` (one bound per action
    /// dimension).
    pub fn new(
        input: usize,
        low: &[f64],
        high: &[f64],
        cfg: SacConfig,
        rng: &mut impl rand::Rng,
    ) -> Self {
        Sac {
            core: SacCore::new(input, input, low, high, cfg, rng),
        }
    }

    /// A learner for an env of `dims` (its action box and view), seeded.
    pub fn for_env(dims: &EnvDims, cfg: SacConfig, seed: u64) -> Result<Self, RlError> {
        let (low, high) = SacConfig::action_box(dims, "SAC")?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        Ok(Sac::new(dims.view_dim, &low, &high, cfg, &mut rng))
    }

    /// α, the current entropy weight.
    pub fn alpha(&self) -> f32 {
        self.core.alpha()
    }

    /// One update on `batch` (SAC's update as the module docs write it, on the view x);
    /// returns |Q1 − y| per sample for the priorities.
    pub fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut impl rand::Rng,
    ) -> Vec<f64> {
        self.core
            .update(batch, Self::inputs(batch), ctx.update, rng)
    }
}

impl Policy for Sac {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        Action::F32(self.core.act(&view.augmented(), mode == Mode::Explore, rng))
    }
}

/// SAC reads the view x everywhere.
impl SacFamily for Sac {
    const NAME: &'static str = "sac";
    const CRITICS_ON_VIEW: bool = true;
    fn input_dims(dims: &EnvDims) -> (usize, usize) {
        (dims.view_dim, dims.view_dim)
    }
    fn columns() -> Columns {
        Columns {
            view: true,
            ..Columns::default()
        }
    }
    fn inputs(batch: &Batch) -> SacInputs<'_> {
        let (x, x_next) = (batch.view(), batch.next_view());
        SacInputs {
            actor: x,
            actor_next: x_next,
            critic: x,
            critic_next: x_next,
        }
    }
}

impl OffPolicyLearner for Sac {
    fn columns(&self) -> Columns {
        <Self as SacFamily>::columns()
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Continuous {
            dim: self.core.head.action_dim(),
        }
    }
    fn gamma(&self) -> f64 {
        self.core.cfg.gamma
    }
    fn batch_size(&self) -> usize {
        self.core.cfg.batch_size
    }

    fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        Sac::learn(self, batch, ctx, rng)
    }

    fn set_lr_fraction(&mut self, f: f64) {
        self.core.set_lr_fraction(f);
    }
    fn metrics(&self, _clock: Clock) -> Vec<(&'static str, f64)> {
        self.core.metrics()
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        self.core.save(dir, "")
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        self.core.load(dir, "")
    }
}

impl crate::registry::Validate for SacConfig {
    fn validate(&self) -> Result<(), RlError> {
        SacConfig::validate(self)
    }
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    crate::registry::off_policy(spec, trainer, agent, |dims, cfg: SacConfig, seed| {
        Ok(Box::new(Sac::for_env(dims, cfg, seed)?))
    })
}

use crate::registry::{ALL_DELAYS, Actions, Algorithm, resolve_typed};
use crate::trainer::OffPolicyConfig;

/// The registry entry `sac`.
pub static SAC: Algorithm = Algorithm {
    name: "sac",
    paper: "Haarnoja et al. 2018, Soft actor-critic (CleanRL form; algorithms.md §4)",
    summary: "SAC: twin critics, tanh-Gaussian actor, auto-α, on the agent's view",
    actions: Actions::Continuous,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: resolve_typed::<OffPolicyConfig, SacConfig>,
    build,
};

/// The registry entry `a-sac`: the same learner, named for its role as the augmented-state baseline
/// under a delay.
pub static A_SAC: Algorithm = Algorithm {
    name: "a-sac",
    paper: "the augmented-state baseline of the delayed-RL literature (AD-RL, VDPO; algorithms.md §8)",
    summary: "A-SAC: SAC on the augmented state x = (s_{t-Δ}, a_{t-Δ..t-1}), rewards through hindsight",
    actions: Actions::Continuous,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: resolve_typed::<OffPolicyConfig, SacConfig>,
    build,
};
