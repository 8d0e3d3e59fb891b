//! ARS — Augmented Random Search (Mania, Guy & Recht, "Simple random search of static linear
//! policies is competitive for reinforcement learning", NeurIPS 2018; algorithms.md §7).
//!
//! A static linear policy, improved by finite differences along random directions:
//!
//! ```text
//! policy     V1: a = M x          V2: a = M diag(Σ)^(-1/2) (x − μ)      M ∈ R^{|A|×|x|}, M₀ = 0
//! per iteration j:
//!   1. N directions δ_k, i.i.d. N(0, 1) entries shaped like M (slices of a seeded noise table)
//!   2. one episode each with M + νδ_k and M − νδ_k: returns r⁺_k, r⁻_k, every step's reward
//!      minus `shift` (training only: it removes the alive bonus of the walkers)
//!   3. keep the b directions with the largest max(r⁺_k, r⁻_k)   (the "-t" variants; else b = N)
//!   4. σ_R = std of the 2b kept returns
//!   5. M ← M + α / (b σ_R) · Σ_kept (r⁺_k − r⁻_k) δ_k
//!   6. V2: merge the states of this iteration's rollouts into the running μ, Σ
//! every `eval_every` iterations: `eval_episodes` rollouts of M, no shift, no state updates
//! ```
//!
//! x is what the agent sees: the observation, or under a delay layer the augmented state
//! (observation and pending actions), which makes ARS a cheap delayed baseline.
//!
//! Determinism. The 2N rollouts of an iteration run in parallel (rayon), and the result of a
//! seed is the same bits whatever the thread count: the directions are slices of one noise
//! table at offsets drawn by the run's single RNG, every rollout has its own env seed, and
//! everything summed over rollouts (the update, the state statistics) is summed in direction
//! order after all of them return. Deviations from the reference code, on purpose:
//! - The V2 normaliser is frozen within an iteration: every rollout of iteration j uses the
//!   statistics of iterations < j. The reference's workers also update their local copy while
//!   they roll out, so a rollout there depends on which worker ran what before it.
//! - Until two states have been seen, V2 normalises with μ = 0, σ = 1 (the reference's empty
//!   filter maps every state to 0, so its first iteration has no signal).
//! - σ_R = 0 (every kept return equal) skips the update instead of dividing by zero.
//! - Actions are clipped to the action space's box (the walkers' MuJoCo models clamp them the
//!   same way; the LQR's box is unbounded). A rollout whose action is no longer finite (the
//!   state of an unstable M + νδ diverged) ends at that step.
//! - By default the two rollouts of a direction share their env seed (`common_seeds`).

use std::path::Path;

use envs::{Action, AgentView, EnvSpec, Space};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::checkpoint::{load_json_checked, save_json};
use crate::learner::{
    Clock, Evaluation, Event, Learner, Mode, Policy, episode_seed, eval_seed, evaluate_parallel,
    report_evaluation,
};
use crate::registry::{ALL_DELAYS, Actions, Algorithm, Validate, resolve_typed, typed};
use crate::trainer::agent_dims;

/// Which of the paper's four versions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Variant {
    /// a = M x, every direction.
    #[serde(rename = "v1")]
    V1,
    /// a = M x, the top b directions.
    #[serde(rename = "v1-t")]
    V1T,
    /// a = M diag(Σ)^(-1/2)(x − μ), every direction.
    #[serde(rename = "v2")]
    V2,
    /// Normalised, the top b directions.
    #[serde(rename = "v2-t")]
    V2T,
}

impl Variant {
    fn normalises(self) -> bool {
        matches!(self, Variant::V2 | Variant::V2T)
    }
    fn keeps_top(self) -> bool {
        matches!(self, Variant::V1T | Variant::V2T)
    }
}

/// ARS's settings (`[agent]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArsConfig {
    /// Which of the paper's four versions (default V2-t, normalised with the top b directions);
    /// TOML `"v1"`, `"v1-t"`, `"v2"` or `"v2-t"`.
    pub variant: Variant,
    /// α.
    pub step_size: f64,
    /// ν, the exploration noise.
    pub noise: f64,
    /// N.
    pub directions: usize,
    /// b ≤ N, used by the "-t" variants (the others keep all N). 8 by default (the README's
    /// N = b = 8), so a config that lowers `directions` below 8 sets it too; `None` (only from
    /// code: TOML has no null) keeps ⌈N/2⌉.
    pub top_directions: Option<usize>,
    /// Subtracted from every training reward (1 for hopper and walker2d in the reference).
    pub shift: f64,
    /// Entries of the N(0, 1) noise table the directions are sliced from.
    pub noise_table: usize,
    /// The two rollouts of a direction share their env seed (common random numbers), so
    /// r⁺ − r⁻ measures the perturbation rather than two episodes' different noise; false
    /// gives every rollout its own seed, as the reference's workers (unseeded episodes back
    /// to back).
    pub common_seeds: bool,
}

impl Default for ArsConfig {
    /// The reference README's example (HalfCheetah): α 0.02, ν 0.03, N = b = 8; V2-t.
    fn default() -> Self {
        ArsConfig {
            variant: Variant::V2T,
            step_size: 0.02,
            noise: 0.03,
            directions: 8,
            top_directions: Some(8),
            shift: 0.0,
            noise_table: 1 << 23,
            common_seeds: true,
        }
    }
}

impl ArsConfig {
    /// b: how many directions an update keeps.
    pub fn kept(&self) -> usize {
        if self.variant.keeps_top() {
            self.top_directions.unwrap_or(self.directions.div_ceil(2))
        } else {
            self.directions
        }
    }
}

impl Validate for ArsConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: String| Err(RlError::config(format!("agent.{key}: {why}")));
        if !(self.step_size > 0.0 && self.step_size.is_finite()) {
            return bad("step_size", format!("{} must be > 0", self.step_size));
        }
        if !(self.noise > 0.0 && self.noise.is_finite()) {
            return bad("noise", format!("{} must be > 0", self.noise));
        }
        if self.directions == 0 {
            return bad("directions", "must be >= 1".into());
        }
        if let Some(b) = self.top_directions
            && (b == 0 || b > self.directions)
        {
            return bad(
                "top_directions",
                format!("{b} must be in 1..={} (agent.directions)", self.directions),
            );
        }
        if !self.shift.is_finite() {
            return bad("shift", format!("{} is not finite", self.shift));
        }
        if self.noise_table < 1024 {
            return bad(
                "noise_table",
                format!("{} must be >= 1024", self.noise_table),
            );
        }
        Ok(())
    }
}

/// The loop's settings (`[trainer]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArsLoopConfig {
    /// Training env steps (timesteps over all rollouts); the run ends with the iteration
    /// that reaches it.
    pub total_steps: u64,
    /// Iterations between evaluations (the paper: 10).
    pub eval_every: u64,
    /// Rollouts per evaluation (the paper: 100).
    pub eval_episodes: usize,
    /// Seeds the noise table, the direction offsets and every rollout's env seed (default 1).
    pub seed: u64,
}

impl Default for ArsLoopConfig {
    fn default() -> Self {
        ArsLoopConfig {
            total_steps: 1_000_000,
            eval_every: 10,
            eval_episodes: 100,
            seed: 1,
        }
    }
}

impl Validate for ArsLoopConfig {
    fn validate(&self) -> Result<(), RlError> {
        if self.total_steps == 0 || self.eval_every == 0 || self.eval_episodes == 0 {
            return Err(RlError::config(
                "trainer.total_steps, trainer.eval_every and trainer.eval_episodes must be >= 1",
            ));
        }
        Ok(())
    }
}

/// Running mean and variance of the states seen in training (Welford, per component; two
/// sets merge exactly with Chan et al.'s formula).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateStats {
    /// The number of states merged in.
    pub count: u64,
    /// Per-component mean μ of the states.
    pub mean: Vec<f64>,
    /// Σ (x − mean)², per component.
    pub m2: Vec<f64>,
}

impl StateStats {
    /// Empty statistics (no states seen) for states of `dim` components.
    pub fn new(dim: usize) -> Self {
        StateStats {
            count: 0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
        }
    }
    /// Adds one state x to the statistics (Welford's update).
    pub fn push(&mut self, x: &[f32]) {
        self.count += 1;
        let n = self.count as f64;
        for ((m, s), &x) in self.mean.iter_mut().zip(&mut self.m2).zip(x) {
            let d = f64::from(x) - *m;
            *m += d / n;
            *s += d * (f64::from(x) - *m);
        }
    }
    /// Merges another set's statistics into this one exactly (Chan et al.'s parallel formula).
    pub fn merge(&mut self, other: &StateStats) {
        if other.count == 0 {
            return;
        }
        let (na, nb) = (self.count as f64, other.count as f64);
        let n = na + nb;
        for i in 0..self.mean.len() {
            let d = other.mean[i] - self.mean[i];
            self.mean[i] += d * nb / n;
            self.m2[i] += other.m2[i] + d * d * na * nb / n;
        }
        self.count += other.count;
    }
    /// (μ, diag(Σ)^(-1/2)) for the policy: a component whose variance is below 1e-8 gets
    /// weight 0 (the paper sets its σ to +∞); with fewer than two states, μ = 0 and σ = 1.
    fn normaliser(&self) -> (Vec<f64>, Vec<f64>) {
        let dim = self.mean.len();
        if self.count < 2 {
            return (vec![0.0; dim], vec![1.0; dim]);
        }
        let inv_std = self
            .m2
            .iter()
            .map(|&s| {
                let var = s / (self.count - 1) as f64;
                if var < 1e-8 { 0.0 } else { var.sqrt().recip() }
            })
            .collect();
        (self.mean.clone(), inv_std)
    }
}

/// π_M: a = clip(M · diag(w)(x − μ)), M row-major |A| × |x| (V1: μ = 0, w = 1).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearPolicy {
    /// M, row-major |A| × |x|.
    pub m: Vec<f64>,
    /// μ, subtracted from x (zeros for V1).
    pub mean: Vec<f64>,
    /// diag(Σ)^(-1/2) as one weight per component (ones for V1; 0 for a component of variance below
    /// 1e-8).
    pub inv_std: Vec<f64>,
    /// The action box's lower bounds, one per action dimension (the action is clipped to them).
    pub low: Vec<f64>,
    /// The action box's upper bounds, one per action dimension.
    pub high: Vec<f64>,
}

impl LinearPolicy {
    /// The action for the input x (the view's augmented state).
    pub fn action(&self, x: &[f32]) -> Vec<f64> {
        // z_j = (x_j − μ_j) w_j, recomputed per row rather than stored: no buffer per step
        let z = |j: usize| (f64::from(x[j]) - self.mean[j]) * self.inv_std[j];
        self.m
            .chunks_exact(x.len())
            .zip(self.low.iter().zip(&self.high))
            .map(|(row, (&lo, &hi))| {
                let a: f64 = row.iter().enumerate().map(|(j, m)| m * z(j)).sum();
                a.clamp(lo, hi)
            })
            .collect()
    }
}

impl Policy for LinearPolicy {
    fn act(&mut self, view: &AgentView, _: Mode, _: Clock, _: &mut Xoshiro256PlusPlus) -> Action {
        Action::F64(self.action(&view.augmented()))
    }
}

/// What one rollout returns.
struct Rollout {
    /// Σ (r − shift) (training) or Σ r.
    shifted_return: f64,
    /// Σ r.
    ret: f64,
    steps: u64,
    /// The states it saw (V2 only).
    states: Option<StateStats>,
}

/// One episode of `policy` on `spec` (its delay layer included) with env seed `seed`.
fn rollout(
    spec: &EnvSpec,
    policy: &LinearPolicy,
    seed: u64,
    shift: f64,
    record_states: bool,
) -> Result<Rollout, RlError> {
    let mut env = spec.build_agent_env()?;
    let mut view = env.reset(Some(seed));
    let mut states = record_states.then(|| StateStats::new(policy.mean.len()));
    let (mut shifted_return, mut ret, mut steps) = (0.0, 0.0, 0);
    loop {
        let x = view.augmented();
        if let Some(s) = &mut states {
            s.push(&x);
        }
        let a = policy.action(&x);
        if a.iter().any(|a| !a.is_finite()) {
            // the state diverged (an unstable M + νδ on the LQR): the episode ends here
            break;
        }
        let (next, reward, terminated, truncated) = env.step(&Action::F64(a))?;
        ret += reward;
        shifted_return += reward - shift;
        steps += 1;
        view = next;
        if terminated || truncated {
            break;
        }
    }
    Ok(Rollout {
        shifted_return,
        ret,
        steps,
        states,
    })
}

/// Everything a checkpoint holds: with the config, the run continues bit-exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct ArsState {
    clock: Clock,
    iteration: u64,
    evals: Vec<Evaluation>,
    rng: Xoshiro256PlusPlus,
    /// M, row-major |A| × |x|.
    m: Vec<f64>,
    stats: StateStats,
    /// The last iteration's σ_R and mean (unshifted) return, for the logs.
    last_sigma: f64,
    last_return: f64,
}

/// An ARS run.
pub struct Ars {
    spec: EnvSpec,
    cfg: ArsConfig,
    loop_cfg: ArsLoopConfig,
    /// N(0, 1) entries; direction k of an iteration is `noise[offset_k..offset_k + |M|]`.
    noise: Vec<f64>,
    low: Vec<f64>,
    high: Vec<f64>,
    state: ArsState,
    /// π_M with the current statistics (what evaluation, render and rollout act with).
    policy: LinearPolicy,
}

impl Ars {
    /// An ARS run on `spec`'s env (its delay layer included), M = 0; errors on a discrete action
    /// space or when a direction |A| × |x| does not fit into the noise table.
    pub fn new(spec: &EnvSpec, loop_cfg: ArsLoopConfig, cfg: ArsConfig) -> Result<Self, RlError> {
        let dims = agent_dims(spec)?;
        let (low, high) = match dims.space {
            Space::Box { low, high } => (low, high),
            Space::Discrete(_) => {
                return Err(RlError::config(format!(
                    "ars: {} has discrete actions; a linear policy needs a box",
                    spec.name
                )));
            }
        };
        // x: the view's augmented state
        let dim = dims.view_dim;
        let params = low.len() * dim;
        if params >= cfg.noise_table {
            return Err(RlError::config(format!(
                "agent.noise_table: {} entries cannot hold a direction of {params} (|A| × |x|)",
                cfg.noise_table
            )));
        }
        // the table's own stream: the same table for every run of this seed
        let mut table_rng = Xoshiro256PlusPlus::seed_from_u64(eval_seed(loop_cfg.seed ^ 0xA125));
        let noise = (0..cfg.noise_table)
            .map(|_| StandardNormal.sample(&mut table_rng))
            .collect();
        let state = ArsState {
            clock: Clock::default(),
            iteration: 0,
            evals: Vec::new(),
            rng: Xoshiro256PlusPlus::seed_from_u64(loop_cfg.seed ^ 0xA125_0000),
            m: vec![0.0; params],
            stats: StateStats::new(dim),
            last_sigma: 0.0,
            last_return: 0.0,
        };
        let mut ars = Ars {
            spec: spec.clone(),
            policy: LinearPolicy {
                m: Vec::new(),
                mean: Vec::new(),
                inv_std: Vec::new(),
                low: low.clone(),
                high: high.clone(),
            },
            cfg,
            loop_cfg,
            noise,
            low,
            high,
            state,
        };
        ars.refresh_policy();
        Ok(ars)
    }

    /// M, row-major |A| × |x|.
    pub fn weights(&self) -> &[f64] {
        &self.state.m
    }

    /// π_M with the current state statistics (V2) or none (V1).
    fn refresh_policy(&mut self) {
        let dim = self.state.stats.mean.len();
        let (mean, inv_std) = if self.cfg.variant.normalises() {
            self.state.stats.normaliser()
        } else {
            (vec![0.0; dim], vec![1.0; dim])
        };
        self.policy = LinearPolicy {
            m: self.state.m.clone(),
            mean,
            inv_std,
            low: self.low.clone(),
            high: self.high.clone(),
        };
    }

    /// One iteration (steps 1–6 of the module docs); returns its rollouts' unshifted returns
    /// and lengths, in direction order (+ then −).
    fn iteration(&mut self) -> Result<Vec<(f64, u64)>, RlError> {
        let cfg = &self.cfg;
        let st = &mut self.state;
        let n = st.m.len();
        // 1. N directions: slices of the table at offsets drawn in order by the run's RNG
        let offsets: Vec<usize> = (0..cfg.directions)
            .map(|_| st.rng.random_range(0..self.noise.len() - n))
            .collect();
        let direction = |k: usize| &self.noise[offsets[k]..offsets[k] + n];
        // 2. ± rollouts, in parallel; rollout 2k + s has the env seed of training episode
        //    (episodes so far) + 2k + s, or + 2k for both signs with `common_seeds`
        let first_episode = st.clock.episode;
        let (policy, spec, seed) = (&self.policy, &self.spec, self.loop_cfg.seed);
        let record = cfg.variant.normalises();
        let rollouts: Vec<Rollout> = (0..2 * cfg.directions)
            .into_par_iter()
            .map(|i| {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                let mut perturbed = policy.clone();
                for (m, d) in perturbed.m.iter_mut().zip(direction(i / 2)) {
                    *m += sign * cfg.noise * d;
                }
                let episode = if cfg.common_seeds { i & !1 } else { i };
                let env_seed = episode_seed(seed, first_episode + episode as u64);
                rollout(spec, &perturbed, env_seed, cfg.shift, record)
            })
            .collect::<Result<_, _>>()?;
        let r_plus = |k: usize| rollouts[2 * k].shifted_return;
        let r_minus = |k: usize| rollouts[2 * k + 1].shifted_return;
        // 3. the top b directions by max(r⁺, r⁻) (ties: the lower index first)
        let b = cfg.kept();
        let mut order: Vec<usize> = (0..cfg.directions).collect();
        order.sort_by(|&i, &j| {
            r_plus(j)
                .max(r_minus(j))
                .total_cmp(&r_plus(i).max(r_minus(i)))
        });
        let mut kept = order[..b].to_vec();
        kept.sort_unstable();
        // 4. σ_R over the 2b kept returns (population std, as numpy's)
        let kept_returns: Vec<f64> = kept.iter().flat_map(|&k| [r_plus(k), r_minus(k)]).collect();
        let mean = kept_returns.iter().sum::<f64>() / kept_returns.len() as f64;
        let sigma = (kept_returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>()
            / kept_returns.len() as f64)
            .sqrt();
        // 5. M ← M + α/(b σ_R) Σ (r⁺ − r⁻) δ_k, summed in direction order
        if sigma > 0.0 {
            let scale = cfg.step_size / (b as f64 * sigma);
            let mut step = vec![0.0; n];
            for &k in &kept {
                let diff = r_plus(k) - r_minus(k);
                for (s, d) in step.iter_mut().zip(direction(k)) {
                    *s += diff * d;
                }
            }
            for (m, s) in st.m.iter_mut().zip(&step) {
                *m += scale * s;
            }
        }
        // 6. V2: this iteration's states join the statistics, merged in rollout order
        for r in &rollouts {
            if let Some(s) = &r.states {
                st.stats.merge(s);
            }
        }
        let steps: u64 = rollouts.iter().map(|r| r.steps).sum();
        st.clock.step += steps;
        st.clock.episode += rollouts.len() as u64;
        st.iteration += 1;
        st.last_sigma = sigma;
        st.last_return = rollouts.iter().map(|r| r.ret).sum::<f64>() / rollouts.len() as f64;
        self.refresh_policy();
        Ok(rollouts.iter().map(|r| (r.ret, r.steps)).collect())
    }
}

impl Learner for Ars {
    fn clock(&self) -> Clock {
        self.state.clock
    }
    fn total_steps(&self) -> u64 {
        self.loop_cfg.total_steps
    }
    fn evaluations(&self) -> &[Evaluation] {
        &self.state.evals
    }
    fn run_until(
        &mut self,
        until: u64,
        on_event: &mut dyn FnMut(&dyn Learner, Event) -> Result<(), RlError>,
    ) -> Result<(), RlError> {
        let until = until.min(self.loop_cfg.total_steps);
        while self.state.clock.step < until {
            // the iteration's 2N episodes ran side by side: all are reported at its end, in
            // rollout order, numbered from the episodes before it
            let episodes = self.iteration()?;
            let before = self.state.clock.episode - episodes.len() as u64;
            for (k, (ret, length)) in episodes.into_iter().enumerate() {
                let episode = before + k as u64 + 1;
                on_event(
                    self,
                    Event::Episode {
                        episode,
                        ret,
                        length,
                    },
                )?;
            }
            on_event(self, Event::Step)?;
            let last = self.state.clock.step >= self.loop_cfg.total_steps;
            if self
                .state
                .iteration
                .is_multiple_of(self.loop_cfg.eval_every)
                || last
            {
                let clock = self.state.clock;
                let eval = evaluate_parallel(
                    &self.policy,
                    &self.spec,
                    self.loop_cfg.eval_episodes,
                    eval_seed(self.loop_cfg.seed).wrapping_add(self.state.iteration << 20),
                    clock,
                )?;
                self.state.evals.push(eval);
                let updates = vec![
                    ("iteration".to_string(), self.state.iteration as f64),
                    ("sigma_r".to_string(), self.state.last_sigma),
                    ("train_return".to_string(), self.state.last_return),
                ];
                report_evaluation(self, &updates, on_event)?;
            }
        }
        Ok(())
    }
    fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError> {
        save_json(&self.state, &dir.join("ars.json"))
    }
    fn restore(&mut self, dir: &Path) -> Result<(), RlError> {
        let (m, stats) = (self.state.m.len(), self.state.stats.mean.len());
        self.state = load_json_checked(&dir.join("ars.json"), |s: &ArsState| {
            (s.m.len() != m || s.stats.mean.len() != stats).then(|| {
                format!(
                    "M has {} entries and the statistics {}; this run needs {m} and {stats}",
                    s.m.len(),
                    s.stats.mean.len(),
                )
            })
        })?;
        self.refresh_policy();
        Ok(())
    }
    fn policy(&mut self) -> &mut dyn Policy {
        &mut self.policy
    }
    fn load_policy(&mut self, dir: &Path) -> Result<(), RlError> {
        self.restore(dir)
    }
}

fn build(
    spec: &EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn Learner>, RlError> {
    let loop_cfg: ArsLoopConfig = typed(trainer, "[trainer]")?;
    let cfg: ArsConfig = typed(agent, "[agent]")?;
    Ok(Box::new(Ars::new(spec, loop_cfg, cfg)?))
}

/// The registry entry `ars`.
pub static ARS: Algorithm = Algorithm {
    name: "ars",
    paper: "Mania, Guy & Recht 2018, Simple random search of static linear policies is competitive for reinforcement learning (NeurIPS; algorithms.md §7)",
    summary: "Augmented Random Search: a static linear policy from finite differences along random directions (agent.variant = v1 | v1-t | v2 | v2-t); rollouts in parallel, the same bits for any thread count",
    actions: Actions::Continuous,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: resolve_typed::<ArsLoopConfig, ArsConfig>,
    build,
};
