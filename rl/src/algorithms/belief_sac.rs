//! SAC on a frozen belief: DFBT-SAC (algorithms.md §14) and D-SAC (§16), one algorithm with
//! two beliefs — the direct transformer and the recursive one-step model — so the two
//! differ only in how ŝ_t is forecast, as the papers' comparison requires ("the same SAC
//! core and the same budgets").
//!
//! The actor acts on ŝ_t = b(x_t), the belief's forecast of the current state from the view
//! (computed once per decision and stored with its replay row: the features column); the
//! critics learn on the **true** states hindsight supplies.
//!
//! ```text
//! stored   s_k, ŝ_k, a_k, R^(m), γ^m, s_{k+m}, ŝ_{k+m}, d     m ~ U{1..n}, n ≤ Δ (multi-step)
//! critic   y = R^(m) + (1 − d) γ^m [min_j Q̄_j(s_{k+m}, ã′) − α log π(ã′|ŝ_{k+m})],  ã′ ~ π(·|ŝ_{k+m})
//!          L_Q = Σ_j mean (Q_j(s_k, a_k) − y)²
//! actor    L_π = mean [α log π(ã|ŝ_k) − min_j Q_j(s_k, ã)],  ã ~ π(·|ŝ_k), critics frozen;
//!          every `policy_frequency` updates, that many actor (and α) steps
//! α        L_α = mean [−α (log π(ã|ŝ_k) + H̄)], a fresh no-grad sample
//! targets  θ̄ ← τθ + (1 − τ)θ̄
//! ```
//!
//! DFBT's multi-step bootstrapping stores, after each step, the transitions from each of the
//! last n starts to the newest state; sampling the length m uniformly from 1..n
//! (`trainer.n_step_uniform`) draws from the same set.

use std::path::Path;

use envs::{Action, AgentView};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use toml::{Table, Value};

use crate::RlError;
use crate::algorithms::sac::SacConfig;
use crate::belief::{Belief, BeliefKind};
use crate::common::sac::{SacCore, SacInputs};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYED, resolve_typed};
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::{EnvDims, OffPolicyConfig};

/// SAC on a frozen belief (DFBT-SAC with a transformer belief, D-SAC with a recursive one; the
/// module docs' updates).
pub struct BeliefSac {
    /// The frozen belief b(x) → ŝ_t.
    pub belief: Belief,
    /// π(a|ŝ) on the forecast state; Q(s, a) and its target on the true state.
    pub core: SacCore,
    /// The last view forecast and its ŝ (the loop asks for a decision's features right
    /// before it acts on the same view).
    memo: Option<(AgentView, Vec<f32>)>,
}

impl BeliefSac {
    /// A learner for an env of `dims` (a bounded action box) on `belief`, seeded: actor and critics
    /// both read |S| values (the forecast ŝ and the true s).
    pub fn for_env(
        dims: &EnvDims,
        cfg: SacConfig,
        belief: Belief,
        seed: u64,
    ) -> Result<Self, RlError> {
        let (low, high) = SacConfig::action_box(dims, "belief SAC")?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let s = dims.state_dim;
        Ok(BeliefSac {
            core: SacCore::new(s, s, &low, &high, cfg, &mut rng),
            belief,
            memo: None,
        })
    }

    /// ŝ_t = b(x_t), memoised for the view the loop just asked about.
    pub fn forecast(&mut self, view: &AgentView) -> Vec<f32> {
        if let Some((seen, s_hat)) = &self.memo
            && seen == view
        {
            return s_hat.clone();
        }
        let s_hat = self.belief.current_state(view);
        self.memo = Some((view.clone(), s_hat.clone()));
        s_hat
    }

    /// One update on `batch` (the module docs' steps): the actor on the stored forecasts ŝ,
    /// the critics on the true states s; returns |Q1 − y|.
    pub fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut impl rand::Rng,
    ) -> Vec<f64> {
        let inputs = SacInputs {
            actor: batch.features(),
            actor_next: batch.next_features(),
            critic: batch.state(),
            critic_next: batch.next_state(),
        };
        self.core.update(batch, inputs, ctx.update, rng)
    }
}

impl Policy for BeliefSac {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let s_hat = self.forecast(view);
        Action::F32(self.core.act(&s_hat, mode == Mode::Explore, rng))
    }
}

impl OffPolicyLearner for BeliefSac {
    fn columns(&self) -> Columns {
        Columns {
            state: true,
            features: Some(self.belief.cfg.state_dim),
            ..Columns::default()
        }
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
    fn features(&mut self, view: &AgentView) -> Vec<f32> {
        self.forecast(view)
    }
    fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        BeliefSac::learn(self, batch, ctx, rng)
    }
    fn set_lr_fraction(&mut self, f: f64) {
        self.core.set_lr_fraction(f);
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        self.core.metrics()
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        self.core.save(dir, "")?;
        // the frozen belief travels with the checkpoint (render and rollout read it there)
        self.belief.save(&dir.join("belief.safetensors"), &[])
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        self.core.load(dir, "")?;
        self.belief = Belief::load(&dir.join("belief.safetensors"))?;
        self.memo = None;
        Ok(())
    }
}

/// `[agent]` is SAC's table plus `belief`, the model file (`delayrl belief train`).
fn resolve(trainer: &Table, agent: &Table) -> Result<(Table, Table), RlError> {
    let mut sac = agent.clone();
    let belief = match sac.remove("belief") {
        None => String::new(),
        Some(Value::String(p)) => p,
        Some(other) => {
            return Err(RlError::config(format!(
                "agent.belief = {other}: the path of a belief model file (a string)"
            )));
        }
    };
    let (trainer, mut agent) = resolve_typed::<OffPolicyConfig, SacConfig>(trainer, &sac)?;
    agent.insert("belief".into(), Value::String(belief));
    Ok((trainer, agent))
}

fn build_with(
    spec: &envs::EnvSpec,
    trainer: &Table,
    agent: &Table,
    kind: BeliefKind,
    algo: &'static str,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    let mut sac = agent.clone();
    let path = match sac.remove("belief") {
        Some(Value::String(p)) if !p.is_empty() => p,
        _ => {
            return Err(RlError::config(format!(
                "agent.belief: {algo} needs a trained {} belief (`delayrl belief train --kind {}`); set agent.belief = \"FILE\"",
                kind.name(),
                kind.name()
            )));
        }
    };
    let cfg: OffPolicyConfig = crate::registry::typed(trainer, "[trainer]")?;
    if cfg.n_step > spec.delay.total().max(1) {
        return Err(RlError::config(format!(
            "trainer.n_step = {}: {algo}'s multi-step bootstrapping needs n ≤ Δ = {} (the forecast supplies only Δ intermediate states)",
            cfg.n_step,
            spec.delay.total()
        )));
    }
    if !Path::new(&path).is_file() {
        return Err(RlError::config(format!(
            "agent.belief = {path}: no such file (train one with `delayrl belief train`)"
        )));
    }
    let belief = Belief::load(Path::new(&path))?;
    if belief.cfg.kind != kind {
        return Err(RlError::config(format!(
            "agent.belief = {path}: a {} belief; {algo} uses a {} one",
            belief.cfg.kind.name(),
            kind.name()
        )));
    }
    let dims = crate::trainer::agent_dims(spec)?;
    let act_dim = match &dims.space {
        envs::Space::Box { low, .. } => low.len(),
        envs::Space::Discrete(n) => *n,
    };
    belief.check_fits(
        dims.state_dim,
        act_dim,
        spec.delay.total(),
        &format!("agent.belief = {path}"),
    )?;
    crate::registry::off_policy(spec, trainer, &sac, |dims, cfg: SacConfig, seed| {
        Ok(Box::new(BeliefSac::for_env(dims, cfg, belief, seed)?))
    })
}

fn build_dfbt(
    spec: &envs::EnvSpec,
    trainer: &Table,
    agent: &Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    build_with(spec, trainer, agent, BeliefKind::Transformer, "dfbt-sac")
}

fn build_dsac(
    spec: &envs::EnvSpec,
    trainer: &Table,
    agent: &Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    build_with(spec, trainer, agent, BeliefKind::Recursive, "d-sac")
}

/// The registry entry `dfbt-sac` (a transformer belief in `agent.belief`).
pub static DFBT_SAC: Algorithm = Algorithm {
    name: "dfbt-sac",
    paper: "Zhan et al., directly forecasting belief transformer + SAC (algorithms.md §14)",
    summary: "DFBT-SAC: the actor on a frozen transformer's one-pass forecast ŝ_t, the critic on true states, multi-step bootstrapping",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYED,
    envs: &[],
    resolve,
    build: build_dfbt,
};

/// The registry entry `d-sac` (a recursive belief in `agent.belief`).
pub static D_SAC: Algorithm = Algorithm {
    name: "d-sac",
    paper: "the recursive-forecast belief baseline of the DFBT comparison (algorithms.md §16)",
    summary: "D-SAC: DFBT-SAC's core on a recursive one-step latent model unrolled Δ times",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYED,
    envs: &[],
    resolve,
    build: build_dsac,
};
