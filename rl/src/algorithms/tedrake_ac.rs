//! Tedrake-AC — the stochastic policy-gradient actor-critic on the return map of Tedrake,
//! Zhang & Seung ("Stochastic policy gradient reinforcement learning on a simple 3D biped",
//! IROS 2004; algorithms.md §17).
//!
//! The learner sees a walker only at its Poincaré section: one decision per footstep, the
//! section state x̂(n) in, a parameter vector held for the whole step out. Any env whose step
//! is a return-map step serves (the `Env` trait *is* the return-map interface: reset → x̂(0),
//! step(u) → x̂(n+1), reward, fell); delayrl has `compass-gait-map` and Morimoto's bipeds.
//!
//! ```text
//! features   x̃ = (x̂ − μ) / s                μ, s: mean and std of the env's reset states
//!            φ(x̂) = ψ(x̂): multilinear tiles   a grid of k nodes per dimension on x̃ ∈ [−R, R]
//!                                            (clamped), 2^d active nodes, Σᵢ φᵢ = 1, φᵢ ≥ 0
//! policy     u(n) = clip( u₀ + Σᵢ (wᵢ + zᵢ(n)) φᵢ(x̂(n)) ),  z(n) ~ N(0, σ² I), held for the
//!            step; u₀ the env's nominal action (its no-op: zero torque on the compass gait,
//!            the nominal foot placement on Morimoto's bipeds), so w = 0 is the passive gait
//! value      J_v(x̂) = Σᵢ vᵢ ψᵢ(x̂)
//! cost       g(n) = −r(n)                    (compass-gait-map: ‖x̂(n+1) − x̂*‖², 10 for a fall)
//! per footstep n, after the step:
//!   δ(n)  = g(n) + γ J_v(x̂(n+1)) − J_v(x̂(n))    eq. 8; J_v = 0 after a fall, bootstrapped
//!                                                through the time limit
//!   eᵢ(n) = γ eᵢ(n−1) + bᵢ(n) zᵢ(n)              eq. 9, bᵢ(n) = φᵢ(x̂(n))
//!   Δwᵢ   = −η_w δ(n) eᵢ(n)                       eq. 10 (descends the cost)
//!   Δvᵢ   =  η_v δ(n) e^vᵢ(n),  e^v(n) = γλ e^v(n−1) + ψ(x̂(n))   eq. 11 (λ = 0: η_v δ ψ)
//! w starts at 0 (the passive gait), v at 0; both traces restart with every episode.
//! every `eval_every` footsteps (at the next episode's end): greedy episodes, z = 0
//! ```
//!
//! Why this is a policy gradient: for a small σ, δ(n) ≈ J(w) − J_v(x̂) + Σᵢ zᵢ φᵢ ∂J/∂u, so
//! E[δ zᵢ φᵢ] = σ² φᵢ² ∂J/∂u — for nonnegative features the sign of ∂J/∂wᵢ = φᵢ ∂J/∂u in
//! every component: Δw descends J with a diagonal, positive preconditioner, and the critic
//! removes the J − J_v term's variance (the "baseline" of the paper). bᵢ(n) is the feature's
//! activation during the step (Tedrake's bᵢ sums it over the step's control ticks; here the
//! torque is held, one tick); the characteristic eligibility z/σ² of algorithms.md §17 is the
//! same direction with the constant 1/σ² moved into η_w, which keeps the paper's η_w ≈ 0.1
//! meaningful (a fall's δ ≈ 10 moves w by η_w δ σ ≈ 0.05 N m, not by 20).
//!
//! Decisions where the paper is silent or the spec says "recalled": multilinear tiles (the
//! paper's "local basis functions", barycentric on a grid) for both the actor and the critic,
//! on coordinates normalised by `normaliser_resets` seeded resets, so that one η, σ and R mean
//! the same on every walker; a partition of unity keeps η_v ‖ψ‖² ≤ η_v, i.e. the TD step
//! stable for η_v < 2.
//!
//! `Clock::step` counts footsteps (training env steps); training runs whole episodes, so
//! evaluations, checkpoints and the end of the run fall between episodes (the run ends with
//! the episode that reaches `total_steps`), and a resumed run continues bit for bit.

use std::path::Path;

use envs::{Action, AgentView, EnvSpec, Space};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::checkpoint::{load_json_checked, save_json};
use crate::learner::{
    Clock, Evaluation, Event, Learner, MetricSums, Mode, Policy, episode_seed, eval_seed,
    evaluate_parallel, report_evaluation,
};
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYS, Validate, resolve_typed, typed};

/// The actor-critic's settings (`[agent]`). The paper's constants are recalled with low
/// confidence (algorithms.md §17: γ ≈ 0.2, η_w ≈ 0.1, η_v ≈ 0.2, σ ≈ 0.05); the defaults keep
/// γ, η_w and η_v and double σ, from a sweep on `compass-gait-map:slope_noise_deg=0.5`
/// (docs/learning.md): the drift of w grows with η_w σ², and η_w σ² ≈ 1e-3 learned where
/// 2.5e-4 (the recalled values) barely moved in 20k footsteps and 4e-3 fell more than the
/// passive walker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TedrakeConfig {
    /// γ, the discount of the TD error and of the actor's eligibility (the paper: best at
    /// 0 ≤ γ ≤ 0.2).
    pub gamma: f64,
    /// η_w, the actor's step size.
    pub actor_lr: f64,
    /// η_v, the critic's step size.
    pub critic_lr: f64,
    /// λ of the critic's trace (0: the paper's Δv = η_v δ ψ).
    pub lambda: f64,
    /// σ, the std of the parameter perturbation z.
    pub sigma: f64,
    /// k, the tile nodes per dimension (k^d features for a d-dimensional section state).
    pub tiles: usize,
    /// R: the tiles cover x̃ ∈ [−R, R] per dimension (states outside are clamped to it).
    pub tile_range: f64,
    /// Seeded resets whose states give the features' μ and s.
    pub normaliser_resets: usize,
}

impl Default for TedrakeConfig {
    fn default() -> Self {
        TedrakeConfig {
            gamma: 0.2,
            actor_lr: 0.1,
            critic_lr: 0.2,
            lambda: 0.0,
            sigma: 0.1,
            tiles: 3,
            tile_range: 2.0,
            normaliser_resets: 64,
        }
    }
}

impl Validate for TedrakeConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: String| Err(RlError::config(format!("agent.{key}: {why}")));
        if !(0.0..1.0).contains(&self.gamma) {
            return bad("gamma", format!("{} must be in [0, 1)", self.gamma));
        }
        for (key, v) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("sigma", self.sigma),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(key, format!("{v} must be > 0 and finite"));
            }
        }
        if !(0.0..=1.0).contains(&self.lambda) {
            return bad("lambda", format!("{} must be in [0, 1]", self.lambda));
        }
        if self.tiles < 2 {
            return bad("tiles", format!("{} must be >= 2", self.tiles));
        }
        if !(self.tile_range > 0.0 && self.tile_range.is_finite()) {
            return bad("tile_range", format!("{} must be > 0", self.tile_range));
        }
        if self.normaliser_resets < 2 {
            return bad(
                "normaliser_resets",
                format!("{} must be >= 2", self.normaliser_resets),
            );
        }
        Ok(())
    }
}

/// The loop's settings (`[trainer]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TedrakeLoopConfig {
    /// Training footsteps; the run ends with the episode that reaches it.
    pub total_steps: u64,
    /// Footsteps between evaluations (each at the end of the episode that reaches it).
    pub eval_every: u64,
    /// Greedy episodes per evaluation.
    pub eval_episodes: usize,
    /// Seeds the perturbations, the training episodes and the evaluations.
    pub seed: u64,
}

impl Default for TedrakeLoopConfig {
    fn default() -> Self {
        TedrakeLoopConfig {
            total_steps: 20_000,
            eval_every: 1_000,
            eval_episodes: 20,
            seed: 1,
        }
    }
}

impl Validate for TedrakeLoopConfig {
    fn validate(&self) -> Result<(), RlError> {
        if self.total_steps == 0 || self.eval_every == 0 || self.eval_episodes == 0 {
            return Err(RlError::config(
                "trainer.total_steps, trainer.eval_every and trainer.eval_episodes must be >= 1",
            ));
        }
        Ok(())
    }
}

/// x̃ = (x − μ)/s: the features' coordinates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normaliser {
    /// μ, per component.
    pub mean: Vec<f64>,
    /// 1/s, per component (1 where the resets do not vary).
    pub inv_scale: Vec<f64>,
}

impl Normaliser {
    /// μ and s of `states` (population std; a component that does not vary keeps s = 1).
    pub fn of(states: &[Vec<f64>]) -> Self {
        let (n, dim) = (states.len() as f64, states[0].len());
        let mean: Vec<f64> = (0..dim)
            .map(|j| states.iter().map(|x| x[j]).sum::<f64>() / n)
            .collect();
        let inv_scale = (0..dim)
            .map(|j| {
                let var = states.iter().map(|x| (x[j] - mean[j]).powi(2)).sum::<f64>() / n;
                if var > 1e-24 { 1.0 / var.sqrt() } else { 1.0 }
            })
            .collect();
        Normaliser { mean, inv_scale }
    }
    /// x̃ of `x`.
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(self.mean.iter().zip(&self.inv_scale))
            .map(|(x, (m, s))| (x - m) * s)
            .collect()
    }
}

/// Multilinear tiles on x̃ ∈ [−R, R]^d, k nodes per dimension: φ(x̂) and ψ(x̂).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tiles {
    /// The normaliser x̂ → x̃.
    pub normaliser: Normaliser,
    /// k, nodes per dimension.
    pub nodes: usize,
    /// R.
    pub range: f64,
}

impl Tiles {
    /// k^d, the number of features.
    pub fn features(&self) -> usize {
        self.nodes.pow(self.normaliser.mean.len() as u32)
    }
    /// The 2^d nonzero features at `x` as (index, φᵢ); the weights are ≥ 0 and sum to 1.
    pub fn active(&self, x: &[f64]) -> Vec<(usize, f64)> {
        let k = self.nodes;
        let mut active = vec![(0usize, 1.0f64)];
        let mut stride = 1;
        for x in self.normaliser.apply(x) {
            // position on the grid 0..k−1; the cell's lower node and the fraction past it
            let p = (x.clamp(-self.range, self.range) + self.range) / (2.0 * self.range)
                * (k - 1) as f64;
            let lower = (p.floor() as usize).min(k - 2);
            let f = p - lower as f64;
            active = active
                .into_iter()
                .flat_map(|(i, w)| {
                    [
                        (i + lower * stride, w * (1.0 - f)),
                        (i + (lower + 1) * stride, w * f),
                    ]
                })
                .collect();
            stride *= k;
        }
        active
    }
}

/// Σᵢ pᵢ φᵢ over the active features.
fn sum_active(params: &[f64], active: &[(usize, f64)]) -> f64 {
    active.iter().map(|&(i, phi)| params[i] * phi).sum()
}

/// The actor u = clip(u₀ + Σᵢ wᵢ φᵢ(x̂)), one row of `w` per action dimension.
#[derive(Clone, Debug, PartialEq)]
pub struct ReturnMapPolicy {
    /// W, row-major |A| × |φ| (zero: the passive walker).
    pub w: Vec<f64>,
    /// u₀, the env's nominal action.
    pub nominal: Vec<f64>,
    /// φ.
    pub tiles: Tiles,
    /// The action box.
    pub low: Vec<f64>,
    /// The action box.
    pub high: Vec<f64>,
}

impl ReturnMapPolicy {
    /// u = clip(u₀ + W φ(x̂)) for the section state `x`.
    pub fn action(&self, x: &[f64]) -> Vec<f64> {
        self.action_with(&self.w, &self.tiles.active(x))
    }
    /// u = clip(u₀ + W' φ) with other weights W' (W + z in training) at the active features.
    fn action_with(&self, w: &[f64], active: &[(usize, f64)]) -> Vec<f64> {
        w.chunks_exact(self.tiles.features())
            .zip(&self.nominal)
            .zip(self.low.iter().zip(&self.high))
            .map(|((row, u0), (&lo, &hi))| (u0 + sum_active(row, active)).clamp(lo, hi))
            .collect()
    }
}

fn view_state(view: &AgentView) -> Vec<f64> {
    view.augmented().iter().map(|&v| f64::from(v)).collect()
}

impl Policy for ReturnMapPolicy {
    /// The greedy actor (z = 0) in every mode: exploration is the loop's perturbation.
    fn act(&mut self, view: &AgentView, _: Mode, _: Clock, _: &mut Xoshiro256PlusPlus) -> Action {
        Action::F64(self.action(&view_state(view)))
    }
}

/// The eligibility traces e (actor, |W|) and e^v (critic, |v|); zero at an episode's start.
#[derive(Clone, Debug, PartialEq)]
pub struct Traces {
    /// e, the actor's.
    pub actor: Vec<f64>,
    /// e^v, the critic's.
    pub critic: Vec<f64>,
}

impl Traces {
    /// Zero traces for |W| = `actor` and |v| = `critic`.
    pub fn new(actor: usize, critic: usize) -> Self {
        Traces {
            actor: vec![0.0; actor],
            critic: vec![0.0; critic],
        }
    }
}

/// What one footstep n showed the learner.
pub struct Footstep<'a> {
    /// φ(x̂(n)) = ψ(x̂(n)): the active features at the step's start.
    pub active: &'a [(usize, f64)],
    /// ψ(x̂(n+1)).
    pub active_next: &'a [(usize, f64)],
    /// z(n), the perturbation the step was taken with (shaped like W).
    pub z: &'a [f64],
    /// g(n).
    pub cost: f64,
    /// The walker fell (J_v(x̂(n+1)) = 0).
    pub fell: bool,
}

/// The footstep's update, eqs. 8–11 of the module docs; returns δ(n).
pub fn footstep_update(
    cfg: &TedrakeConfig,
    w: &mut [f64],
    v: &mut [f64],
    traces: &mut Traces,
    step: &Footstep,
) -> f64 {
    // eq. 8: the TD error of the cost-to-go (nothing follows a fall)
    let v_next = if step.fell {
        0.0
    } else {
        sum_active(v, step.active_next)
    };
    let delta = step.cost + cfg.gamma * v_next - sum_active(v, step.active);
    // eq. 9: eᵢ = γ eᵢ + φᵢ zᵢ (every trace decays, the active features' perturbations add)
    let n_phi = v.len();
    for e in &mut traces.actor {
        *e *= cfg.gamma;
    }
    for row in 0..w.len() / n_phi {
        for &(i, phi) in step.active {
            traces.actor[row * n_phi + i] += phi * step.z[row * n_phi + i];
        }
    }
    // eq. 10: descend the cost
    for (w, e) in w.iter_mut().zip(&traces.actor) {
        *w -= cfg.actor_lr * delta * e;
    }
    // eq. 11: the critic's TD(λ) step
    for e in &mut traces.critic {
        *e *= cfg.gamma * cfg.lambda;
    }
    for &(i, psi) in step.active {
        traces.critic[i] += psi;
    }
    for (v, e) in v.iter_mut().zip(&traces.critic) {
        *v += cfg.critic_lr * delta * e;
    }
    delta
}

/// Everything a checkpoint holds: with the config, the run continues bit-exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct TedrakeState {
    clock: Clock,
    evals: Vec<Evaluation>,
    rng: Xoshiro256PlusPlus,
    /// W (actor).
    w: Vec<f64>,
    /// v (critic).
    v: Vec<f64>,
    /// The footstep at which the next evaluation is due.
    next_eval: u64,
    metrics: MetricSums,
}

/// A Tedrake-AC run.
pub struct TedrakeAc {
    spec: EnvSpec,
    cfg: TedrakeConfig,
    loop_cfg: TedrakeLoopConfig,
    state: TedrakeState,
    /// The greedy actor with the current W.
    policy: ReturnMapPolicy,
    /// The training env, built once (building the compass gait's finds its passive gait);
    /// every episode resets it with its own seed, which sets all of its state.
    env: envs::registry::AgentEnv,
}

impl TedrakeAc {
    /// A run on `spec`'s env (its delay layer included): W = 0, v = 0, the normaliser from
    /// `normaliser_resets` resets. Errors on a discrete action space.
    pub fn new(
        spec: &EnvSpec,
        loop_cfg: TedrakeLoopConfig,
        cfg: TedrakeConfig,
    ) -> Result<Self, RlError> {
        let inner = spec.build_env()?;
        let nominal = match inner.noop_action() {
            Some(a) => a.to_f64(),
            None => vec![0.0; inner.action_space().dim()],
        };
        let (low, high) = match inner.action_space() {
            Space::Box { low, high } => (low, high),
            Space::Discrete(_) => {
                return Err(RlError::config(format!(
                    "tedrake-ac: {} has discrete actions; the actor needs a box",
                    spec.name
                )));
            }
        };
        let mut env = spec.build_agent_env()?;
        let resets: Vec<Vec<f64>> = (0..cfg.normaliser_resets as u64)
            .map(|k| view_state(&env.reset(Some(eval_seed(loop_cfg.seed ^ 0x7ED) ^ k))))
            .collect();
        let tiles = Tiles {
            normaliser: Normaliser::of(&resets),
            nodes: cfg.tiles,
            range: cfg.tile_range,
        };
        let state = TedrakeState {
            clock: Clock::default(),
            evals: Vec::new(),
            rng: Xoshiro256PlusPlus::seed_from_u64(loop_cfg.seed ^ 0x7ED2_AC00),
            w: vec![0.0; low.len() * tiles.features()],
            v: vec![0.0; tiles.features()],
            next_eval: loop_cfg.eval_every,
            metrics: MetricSums::default(),
        };
        let policy = ReturnMapPolicy {
            w: state.w.clone(),
            nominal,
            tiles,
            low,
            high,
        };
        Ok(TedrakeAc {
            spec: spec.clone(),
            cfg,
            loop_cfg,
            state,
            policy,
            env,
        })
    }

    /// One training episode, one update per footstep (the module docs' loop); returns its
    /// return and length.
    fn episode(&mut self) -> Result<(f64, u64), RlError> {
        let cfg = &self.cfg;
        let st = &mut self.state;
        let env = &mut self.env;
        let x = view_state(&env.reset(Some(episode_seed(self.loop_cfg.seed, st.clock.episode))));
        let tiles = &self.policy.tiles;
        let mut traces = Traces::new(st.w.len(), st.v.len());
        let mut active = tiles.active(&x);
        let (mut ret, mut length) = (0.0, 0u64);
        loop {
            // z(n) ~ N(0, σ²I), held for the step
            let z: Vec<f64> = (0..st.w.len())
                .map(|_| {
                    let n: f64 = StandardNormal.sample(&mut st.rng);
                    cfg.sigma * n
                })
                .collect();
            let perturbed: Vec<f64> = st.w.iter().zip(&z).map(|(w, z)| w + z).collect();
            let u = self.policy.action_with(&perturbed, &active);
            let (next, reward, terminated, truncated) = env.step(&Action::F64(u))?;
            let x_next = view_state(&next);
            let active_next = tiles.active(&x_next);
            let g = -reward;
            let delta = footstep_update(
                cfg,
                &mut st.w,
                &mut st.v,
                &mut traces,
                &Footstep {
                    active: &active,
                    active_next: &active_next,
                    z: &z,
                    cost: g,
                    fell: terminated,
                },
            );
            st.metrics
                .add(vec![("td_error_sq", delta * delta), ("cost", g)]);
            ret += reward;
            length += 1;
            st.clock.step += 1;
            active = active_next;
            if terminated || truncated {
                break;
            }
        }
        st.clock.episode += 1;
        self.policy.w.clone_from(&st.w);
        if st.w.iter().chain(&st.v).any(|p| !p.is_finite()) {
            return Err(RlError::config(format!(
                "tedrake-ac: the parameters diverged at footstep {} (lower agent.actor_lr or agent.critic_lr)",
                st.clock.step
            )));
        }
        Ok((ret, length))
    }
}

impl Learner for TedrakeAc {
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
            let (ret, length) = self.episode()?;
            let episode = self.state.clock.episode;
            on_event(
                self,
                Event::Episode {
                    episode,
                    ret,
                    length,
                },
            )?;
            on_event(self, Event::Step)?;
            let last = self.state.clock.step >= self.loop_cfg.total_steps;
            if self.state.clock.step >= self.state.next_eval || last {
                let clock = self.state.clock;
                let eval = evaluate_parallel(
                    &self.policy,
                    &self.spec,
                    self.loop_cfg.eval_episodes,
                    eval_seed(self.loop_cfg.seed).wrapping_add(clock.episode << 20),
                    clock,
                )?;
                self.state.evals.push(eval);
                while self.state.next_eval <= self.state.clock.step {
                    self.state.next_eval += self.loop_cfg.eval_every;
                }
                let mut updates = self.state.metrics.take_means();
                let norm = self.state.w.iter().map(|w| w * w).sum::<f64>().sqrt();
                updates.push(("actor_norm".to_string(), norm));
                report_evaluation(self, &updates, on_event)?;
            }
        }
        Ok(())
    }
    fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError> {
        save_json(&self.state, &dir.join("tedrake_ac.json"))
    }
    fn restore(&mut self, dir: &Path) -> Result<(), RlError> {
        let (w, v) = (self.state.w.len(), self.state.v.len());
        self.state = load_json_checked(&dir.join("tedrake_ac.json"), |s: &TedrakeState| {
            (s.w.len() != w || s.v.len() != v).then(|| {
                format!(
                    "W has {} entries and v {}; this run needs {w} and {v}",
                    s.w.len(),
                    s.v.len()
                )
            })
        })?;
        self.policy.w.clone_from(&self.state.w);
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
    let loop_cfg: TedrakeLoopConfig = typed(trainer, "[trainer]")?;
    let cfg: TedrakeConfig = typed(agent, "[agent]")?;
    Ok(Box::new(TedrakeAc::new(spec, loop_cfg, cfg)?))
}

/// The registry entry `tedrake-ac`.
pub static TEDRAKE_AC: Algorithm = Algorithm {
    name: "tedrake-ac",
    paper: "Tedrake, Zhang & Seung 2004, Stochastic policy gradient reinforcement learning on a simple 3D biped (IROS; algorithms.md §17)",
    summary: "return-map actor-critic: one update per footstep, Gaussian parameter perturbation, eligibility z/σ², a quadratic TD critic as the baseline (envs whose step is a footstep: compass-gait-map, morimoto3/5)",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYS,
    envs: &[],
    resolve: resolve_typed::<TedrakeLoopConfig, TedrakeConfig>,
    build,
};
