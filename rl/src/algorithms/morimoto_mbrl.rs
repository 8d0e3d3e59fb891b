//! Morimoto, Cheng, Atkeson & Zeglin 2004 — model-based RL on a learned Poincaré map
//! ("A simple reinforcement learning algorithm for biped walking", ICRA 2004; algorithms.md
//! §18, the bipeds of walkers.md §11).
//!
//! The walking controller (phase oscillator, frequency adaptation, phase resetting, PD servos,
//! swing plans) lives in the env (`morimoto3`, `morimoto5`); one env step runs from one
//! Poincaré section (φ = π/2, 3π/2) to the next. The learner chooses the foot placement u at
//! each section from the section state x = (d, ḋ):
//!
//! ```text
//! model  x_{k+1} = f̂(x_k, u_k), r̂(x_k, u_k), p̂_fall(x_k, u_k)   memory-based LWR (§18 "Model")
//! value  V(x), a normalised Gaussian RBF network on (d, ḋ)        TD(0) (§18 "Value")
//! lookahead  Q̂(x, u) = (1 − p̂)(r̂ + γ V(x̂′)) + p̂ · r_fall
//! policy u_k = argmax_u [Q̂(x_k, u) − c (u − u_nom)²] over a grid of the action box,
//!        refined by a parabola through the best grid point and its neighbours (§18
//!        "Policy"), + N(0, σ²) exploration noise in training, clipped to the box
//! per trial (episode; `Clock::step` counts trials, as the paper counts them):
//!   reset the env with the trial's seed
//!   at every section k: act; observe (r_k, x_{k+1}) or a fall
//!       store the transition in the model's memory (f̂, r̂ from survived steps; p̂ from all)
//!       V(x_k) += α [y_k − V(x_k)] φ(x_k),  y_k = r_fall on a fall, r_k + γ V(x_{k+1}) else
//!   then `value_sweeps` TD(0) sweeps over the whole memory, in storage order (or, with
//!   `sweep = "model"`, backups V(x_i) ← max_u Q̂(x_i, u) through the model)
//! every `eval_every` trials: `eval_episodes` greedy episodes (no noise), and the learned
//!   closed-loop map x ↦ f̂(x, π(x)): its fixed point and the eigenvalues of its Jacobian
//! ```
//!
//! Deviations from the paper, on purpose (it gives no code):
//! - The model is Atkeson's memory-based locally weighted regression (a Gaussian kernel over
//!   (x, u) scaled by `kernel_widths`, a weighted ridge-regularised linear fit at each query),
//!   not Schaal & Atkeson's incremental RFWR: with a few thousand points it is exact, cheap
//!   and deterministic. It sits behind the [`MapModel`] trait. A transition joins the memory
//!   only while fewer than `max_density` kernel-weighted neighbours already cover it (a
//!   walking gait repeats the same section state; the memory stays small and fast).
//! - Besides x̂′ the model predicts the reward and the probability of falling (the paper's
//!   reward is a fall penalty; the env's is walkers.md §11.5's velocity-and-height reward
//!   with −1 on a fall), so the lookahead weighs the two outcomes; p̂ is a locally constant
//!   kernel average of the fall indicators (a linear fit of a 0/1 target extrapolates far
//!   falls into the walking band). With no data near a query the fits fall back to their
//!   priors: x̂′ = x, r̂ = 0, p̂ = `fall_prior` (a pseudo-count `prior_weight`).
//! - The placement cost c (u − u_nom)² (`action_cost`, centred on the nominal 0.3 rad) is
//!   ours. Without it the argmax jumps between the box's ends wherever the lookahead is
//!   nearly flat in u (the placement moves ḋ′ by only ~0.1 m/s per rad, less than the
//!   model's error from the section state's hidden parts: ω̂, the swing leg, the trunk); the
//!   erratic steps drag ω̂ down and the robot falls after ~15 steps. With c = 50 the eight
//!   seeds we ran all walked within 23 trials (docs/learning.md).
//! - The argmax is refined by a parabola through the best grid point and its neighbours:
//!   this makes the policy continuous in x, so the Jacobian of the closed-loop map exists.
//! - Before any transition is stored (the first trial's first decision) the policy plays the
//!   env's nominal placement (`nominal_action`, walkers.md §11.4's u = 0.3) plus noise.
//!
//! Determinism: every random number comes from the run's one `Xoshiro256PlusPlus`; the
//! evaluation episodes run in parallel with a greedy policy that draws none, and their results
//! are gathered in episode order, so a seed gives the same bits whatever the thread count.

use std::path::Path;

use envs::{Action, AgentView, EnvSpec, Space};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::checkpoint::{load_json_checked, save_json};
use crate::learner::{
    Clock, Evaluation, Event, Learner, Mode, Policy, episode_seed, eval_seed, report_evaluation,
};
use crate::registry::{Actions, Algorithm, DelayKind, Validate, resolve_typed, typed};
use crate::return_map::{Linearisation, linearise};
use crate::trainer::agent_dims;

// ---- settings ----------------------------------------------------------------------------

/// The learner's settings (`[agent]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MorimotoMbrlConfig {
    /// γ of the lookahead and of TD(0).
    pub gamma: f64,
    /// The return of a fall in the lookahead and the TD target (the env's fall reward).
    pub fall_reward: f64,
    /// Points of the action grid over the action box (≥ 3).
    pub action_grid: usize,
    /// σ of the Gaussian exploration noise (rad) added in training.
    pub exploration_noise: f64,
    /// The placement played before the model holds any transition (walkers.md §11.4: 0.3).
    pub nominal_action: f64,
    /// c of the placement cost c (u − nominal)² subtracted from Q̂ in the argmax: where the
    /// lookahead is nearly indifferent (the model's u-effect is small next to its error) it
    /// keeps the placements near the nominal instead of jumping between the box's ends.
    pub action_cost: f64,
    /// LWR kernel widths, one per state component then one for the action (d, ḋ, u).
    pub kernel_widths: Vec<f64>,
    /// Ridge on the local slopes (in kernel-width units).
    pub ridge: f64,
    /// Pseudo-count of the fits' priors (x̂′ = x, r̂ = 0, p̂ = `fall_prior`).
    pub prior_weight: f64,
    /// p̂ where the memory has no data.
    pub fall_prior: f64,
    /// A transition joins the memory only while the kernel weights of the points already
    /// there sum to less than this.
    pub max_density: f64,
    /// The memory's capacity (later points are dropped, falls included).
    pub memory: usize,
    /// The value network's centres per state component (a grid).
    pub value_centres: Vec<usize>,
    /// The grid's lower corner.
    pub value_low: Vec<f64>,
    /// The grid's upper corner.
    pub value_high: Vec<f64>,
    /// The RBF width in units of the grid spacing.
    pub value_width: f64,
    /// α of TD(0).
    pub value_rate: f64,
    /// Sweeps over the memory after each trial.
    pub value_sweeps: usize,
    /// What a sweep backs up: `"td"` replays TD(0) on the stored transitions, `"model"`
    /// backs up max_u Q̂ through the learned model at the stored states.
    pub sweep: Sweep,
}

/// The target of the value sweeps after a trial.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sweep {
    /// r + γ V(x′) (r_fall on a fall) of the stored transition.
    Td,
    /// max_u Q̂(x, u), the lookahead through the model.
    Model,
}

impl Default for MorimotoMbrlConfig {
    /// Our choices, from a small search on `morimoto3` seeds 1–4 (docs/learning.md): γ 0.98,
    /// 31 actions, σ 0.02 rad, kernel widths (0.01 m, 0.03 m/s, 0.2 rad), a 16 × 22 value
    /// grid over d ∈ [−0.1, 0.05] m, ḋ ∈ [−0.1, 0.6] m/s (the walking band is narrow: the
    /// safe ḋ at the section spans about 0.08–0.17 m/s), 20 replayed TD(0) sweeps per trial.
    fn default() -> Self {
        MorimotoMbrlConfig {
            gamma: 0.98,
            fall_reward: -1.0,
            action_grid: 31,
            exploration_noise: 0.01,
            nominal_action: 0.3,
            action_cost: 50.0,
            kernel_widths: vec![0.01, 0.03, 0.2],
            ridge: 1e-3,
            prior_weight: 0.3,
            fall_prior: 0.5,
            max_density: 200.0,
            memory: 5000,
            value_centres: vec![16, 22],
            value_low: vec![-0.1, -0.1],
            value_high: vec![0.05, 0.6],
            value_width: 1.0,
            value_rate: 0.2,
            value_sweeps: 20,
            sweep: Sweep::Td,
        }
    }
}

fn positive(x: f64) -> bool {
    x > 0.0 && x.is_finite()
}

impl Validate for MorimotoMbrlConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: String| Err(RlError::config(format!("agent.{key}: {why}")));
        if !(0.0..1.0).contains(&self.gamma) {
            return bad("gamma", format!("{} must be in [0, 1)", self.gamma));
        }
        if !self.fall_reward.is_finite() {
            return bad("fall_reward", format!("{} is not finite", self.fall_reward));
        }
        if self.action_grid < 3 {
            return bad("action_grid", format!("{} must be >= 3", self.action_grid));
        }
        if !(self.exploration_noise >= 0.0 && self.exploration_noise.is_finite()) {
            return bad(
                "exploration_noise",
                format!("{} must be >= 0", self.exploration_noise),
            );
        }
        if !(self.action_cost >= 0.0 && self.action_cost.is_finite()) {
            return bad("action_cost", format!("{} must be >= 0", self.action_cost));
        }
        if !self.nominal_action.is_finite() {
            return bad(
                "nominal_action",
                format!("{} is not finite", self.nominal_action),
            );
        }
        if let Some(w) = self.kernel_widths.iter().find(|&&w| !positive(w)) {
            return bad("kernel_widths", format!("{w} must be > 0"));
        }
        for (key, v) in [("ridge", self.ridge), ("prior_weight", self.prior_weight)] {
            if !positive(v) {
                return bad(key, format!("{v} must be > 0"));
            }
        }
        if !(0.0..=1.0).contains(&self.fall_prior) {
            return bad(
                "fall_prior",
                format!("{} must be in [0, 1]", self.fall_prior),
            );
        }
        if !positive(self.max_density) {
            return bad("max_density", format!("{} must be > 0", self.max_density));
        }
        if self.memory == 0 {
            return bad("memory", "must be >= 1".into());
        }
        if self.value_centres.iter().any(|&n| n < 2) {
            return bad("value_centres", "every count must be >= 2".into());
        }
        let dims = self.value_centres.len();
        if self.value_low.len() != dims || self.value_high.len() != dims {
            return bad(
                "value_low",
                format!(
                    "value_low and value_high need {dims} entries (one per agent.value_centres)"
                ),
            );
        }
        if let Some((lo, hi)) = self
            .value_low
            .iter()
            .zip(&self.value_high)
            .find(|(lo, hi)| !(lo.is_finite() && hi.is_finite() && lo < hi))
        {
            return bad("value_high", format!("{hi} must be above value_low {lo}"));
        }
        if !positive(self.value_width) {
            return bad("value_width", format!("{} must be > 0", self.value_width));
        }
        if !(self.value_rate > 0.0 && self.value_rate <= 1.0) {
            return bad(
                "value_rate",
                format!("{} must be in (0, 1]", self.value_rate),
            );
        }
        Ok(())
    }
}

/// The loop's settings (`[trainer]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MorimotoLoopConfig {
    /// Trials (training episodes) to run.
    pub total_steps: u64,
    /// Trials between evaluations.
    pub eval_every: u64,
    /// Greedy episodes per evaluation.
    pub eval_episodes: usize,
    /// Seeds the exploration noise and every trial's env seed (default 1).
    pub seed: u64,
}

impl Default for MorimotoLoopConfig {
    fn default() -> Self {
        MorimotoLoopConfig {
            total_steps: 40,
            eval_every: 5,
            eval_episodes: 5,
            seed: 1,
        }
    }
}

impl Validate for MorimotoLoopConfig {
    fn validate(&self) -> Result<(), RlError> {
        for (key, v) in [
            ("total_steps", self.total_steps),
            ("eval_every", self.eval_every),
            ("eval_episodes", self.eval_episodes as u64),
        ] {
            if v == 0 {
                return Err(RlError::config(format!("trainer.{key}: must be >= 1")));
            }
        }
        Ok(())
    }
}

// ---- the model of the Poincaré map -------------------------------------------------------

/// What a section transition led to: the next section state and the reward, or a fall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The reward r_k of the step.
    pub reward: f64,
    /// x_{k+1}; `None` when the step ended in a fall.
    pub next: Option<Vec<f64>>,
}

/// A model's prediction at (x, u).
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// x̂′, the next section state if the robot does not fall.
    pub next: Vec<f64>,
    /// r̂, the reward if it does not fall.
    pub reward: f64,
    /// p̂, the probability of falling, in [0, 1].
    pub fall: f64,
}

/// A learned half-cycle map (x, u) → (x′, r, fall) (algorithms.md §18 "Model": any
/// incremental regressor will do).
pub trait MapModel {
    /// Learns from one observed transition.
    fn update(&mut self, x: &[f64], u: f64, outcome: Outcome);
    /// The prediction at (x, u).
    fn predict(&self, x: &[f64], u: f64) -> Prediction;
    /// The predictions at x for every u of `us` (models that share work across actions
    /// override it); must equal `predict` action by action.
    fn predict_actions(&self, x: &[f64], us: &[f64]) -> Vec<Prediction> {
        us.iter().map(|&u| self.predict(x, u)).collect()
    }
}

/// One stored transition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MemoryPoint {
    /// x_k.
    pub x: Vec<f64>,
    /// u_k.
    pub u: f64,
    /// What followed.
    pub outcome: Outcome,
}

/// Memory-based locally weighted regression (Atkeson, Moore & Schaal 1997): at a query q =
/// (x, u), weights w_i = exp(−½ Σ_j ((z_ij − q_j)/h_j)²) and a weighted linear fit of the
/// targets on (z_i − q)/h with a ridge on the slopes and a prior on the intercept; the
/// prediction is the intercept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lwr {
    /// h: one width per state component, then the action's.
    pub widths: Vec<f64>,
    /// λ on the slopes.
    pub ridge: f64,
    /// The priors' pseudo-count.
    pub prior_weight: f64,
    /// p̂ with no data.
    pub fall_prior: f64,
    /// Points join only while the density at them is below this.
    pub max_density: f64,
    /// Capacity.
    pub capacity: usize,
    /// The stored transitions, in arrival order.
    pub points: Vec<MemoryPoint>,
}

/// Solves the SPD system A β = B (n × n, m right-hand sides, row-major) by Cholesky; None if
/// A is not numerically positive definite.
fn solve_spd(a: &mut [f64], b: &mut [f64], n: usize, m: usize) -> Option<()> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for c in 0..m {
        // L y = b, then Lᵀ β = y
        for i in 0..n {
            let mut s = b[i * m + c];
            for k in 0..i {
                s -= a[i * n + k] * b[k * m + c];
            }
            b[i * m + c] = s / a[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i * m + c];
            for k in i + 1..n {
                s -= a[k * n + i] * b[k * m + c];
            }
            b[i * m + c] = s / a[i * n + i];
        }
    }
    Some(())
}

impl Lwr {
    /// An empty memory with the config's kernel and priors.
    pub fn new(cfg: &MorimotoMbrlConfig) -> Self {
        Lwr {
            widths: cfg.kernel_widths.clone(),
            ridge: cfg.ridge,
            prior_weight: cfg.prior_weight,
            fall_prior: cfg.fall_prior,
            max_density: cfg.max_density,
            capacity: cfg.memory,
            points: Vec::new(),
        }
    }

    /// exp(−½ ‖(x_i − x)/h‖²) of every point's state part.
    fn state_weights(&self, x: &[f64]) -> Vec<f64> {
        self.points
            .iter()
            .map(|p| {
                let e: f64 =
                    p.x.iter()
                        .zip(x)
                        .zip(&self.widths)
                        .map(|((a, b), h)| ((a - b) / h).powi(2))
                        .sum();
                (-0.5 * e).exp()
            })
            .collect()
    }

    /// Σ_i w_i at (x, u): how many points already cover the query.
    pub fn density(&self, x: &[f64], u: f64) -> f64 {
        self.density_of(x, u, false)
    }

    /// Σ_i w_i at (x, u) over the survived points only.
    pub fn survived_density(&self, x: &[f64], u: f64) -> f64 {
        self.density_of(x, u, true)
    }

    fn density_of(&self, x: &[f64], u: f64, survived_only: bool) -> f64 {
        let hu = self.widths[x.len()];
        self.state_weights(x)
            .iter()
            .zip(&self.points)
            .filter(|(_, p)| !survived_only || p.outcome.next.is_some())
            .map(|(ws, p)| ws * (-0.5 * ((p.u - u) / hu).powi(2)).exp())
            .sum()
    }

    /// The fits at (x, u) given the state weights of the points (those below 1e-12 skipped):
    /// (x̂′, r̂) linear on the survived points, p̂ locally constant on all.
    fn fit(&self, x: &[f64], u: f64, state_w: &[(usize, f64)]) -> Prediction {
        let dx = x.len();
        let n = dx + 2; // [1, (x − q)/h, (u − q_u)/h_u]
        let hu = self.widths[dx];
        let m = dx + 1; // x′ then r
        let mut a_s = vec![0.0; n * n];
        let mut b_s = vec![0.0; n * m];
        // p̂: a kernel-weighted mean of the fall indicators (locally constant: a linear fit
        // of a 0/1 target extrapolates the far falls into the safe region)
        let (mut w_all, mut w_fell) = (0.0, 0.0);
        let mut phi = vec![0.0; n];
        for &(i, ws) in state_w {
            let p = &self.points[i];
            let w = ws * (-0.5 * ((p.u - u) / hu).powi(2)).exp();
            if w < 1e-12 {
                continue;
            }
            phi[0] = 1.0;
            for j in 0..dx {
                phi[1 + j] = (p.x[j] - x[j]) / self.widths[j];
            }
            phi[n - 1] = (p.u - u) / hu;
            let fell = p.outcome.next.is_none();
            w_all += w;
            if fell {
                w_fell += w;
            }
            for r in 0..n {
                let wr = w * phi[r];
                if let Some(next) = &p.outcome.next {
                    for c in 0..n {
                        a_s[r * n + c] += wr * phi[c];
                    }
                    for (t, y) in next.iter().chain([&p.outcome.reward]).enumerate() {
                        b_s[r * m + t] += wr * y;
                    }
                }
            }
        }
        // priors: a pseudo-count on the intercept towards (x, 0, fall_prior), ridge on slopes
        a_s[0] += self.prior_weight;
        for j in 1..n {
            a_s[j * n + j] += self.ridge;
        }
        for (t, &xt) in x.iter().enumerate() {
            b_s[t] += self.prior_weight * xt;
        }
        let survived = solve_spd(&mut a_s, &mut b_s, n, m);
        let fall = (w_fell + self.prior_weight * self.fall_prior) / (w_all + self.prior_weight);
        let (next, reward) = match survived {
            Some(()) => (b_s[..dx].to_vec(), b_s[dx]),
            None => (x.to_vec(), 0.0),
        };
        Prediction { next, reward, fall }
    }

    fn relevant(&self, x: &[f64]) -> Vec<(usize, f64)> {
        self.state_weights(x)
            .into_iter()
            .enumerate()
            .filter(|&(_, w)| w >= 1e-12)
            .collect()
    }
}

impl MapModel for Lwr {
    fn update(&mut self, x: &[f64], u: f64, outcome: Outcome) {
        if self.points.len() >= self.capacity {
            return;
        }
        // falls are thinned like the survived steps: keeping every fall would inflate p̂
        // wherever the survived points are thinned
        if self.density(x, u) >= self.max_density {
            return;
        }
        self.points.push(MemoryPoint {
            x: x.to_vec(),
            u,
            outcome,
        });
    }
    fn predict(&self, x: &[f64], u: f64) -> Prediction {
        self.fit(x, u, &self.relevant(x))
    }
    fn predict_actions(&self, x: &[f64], us: &[f64]) -> Vec<Prediction> {
        // the state part of the kernel is shared by every action
        let relevant = self.relevant(x);
        us.iter().map(|&u| self.fit(x, u, &relevant)).collect()
    }
}

// ---- the value function over the sections ------------------------------------------------

/// A normalised Gaussian RBF network V(x) = Σ_i w_i φ_i(x), φ_i = g_i / Σ_j g_j, centres on
/// a grid (Morimoto & Doya's usual value approximator).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RbfValue {
    /// Centres per component.
    pub counts: Vec<usize>,
    /// The grid's lower corner.
    pub low: Vec<f64>,
    /// The grid's upper corner.
    pub high: Vec<f64>,
    /// Width per component (grid spacing × `value_width`).
    pub widths: Vec<f64>,
    /// One weight per centre, the last component fastest.
    pub weights: Vec<f64>,
}

impl RbfValue {
    /// V ≡ 0 on the config's grid.
    pub fn new(cfg: &MorimotoMbrlConfig) -> Self {
        let widths = cfg
            .value_centres
            .iter()
            .zip(cfg.value_low.iter().zip(&cfg.value_high))
            .map(|(&n, (lo, hi))| (hi - lo) / (n - 1) as f64 * cfg.value_width)
            .collect();
        RbfValue {
            counts: cfg.value_centres.clone(),
            low: cfg.value_low.clone(),
            high: cfg.value_high.clone(),
            widths,
            weights: vec![0.0; cfg.value_centres.iter().product()],
        }
    }

    /// φ(x), normalised (the exponents shifted by their maximum, so a far x still gets the
    /// nearest centres' features instead of 0/0).
    pub fn features(&self, x: &[f64]) -> Vec<f64> {
        let mut logs = vec![0.0; self.weights.len()];
        for (i, l) in logs.iter_mut().enumerate() {
            let mut rest = i;
            let mut e = 0.0;
            for j in (0..self.counts.len()).rev() {
                let k = rest % self.counts[j];
                rest /= self.counts[j];
                let c = self.low[j]
                    + (self.high[j] - self.low[j]) * k as f64 / (self.counts[j] - 1) as f64;
                e += ((x[j] - c) / self.widths[j]).powi(2);
            }
            *l = -0.5 * e;
        }
        let max = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let g: Vec<f64> = logs.iter().map(|l| (l - max).exp()).collect();
        let sum: f64 = g.iter().sum();
        g.into_iter().map(|g| g / sum).collect()
    }

    /// V(x).
    pub fn value(&self, x: &[f64]) -> f64 {
        self.features(x)
            .iter()
            .zip(&self.weights)
            .map(|(f, w)| f * w)
            .sum()
    }

    /// TD(0): w += α (target − V(x)) φ(x).
    pub fn td_update(&mut self, x: &[f64], target: f64, rate: f64) {
        let phi = self.features(x);
        let v: f64 = phi.iter().zip(&self.weights).map(|(f, w)| f * w).sum();
        let delta = target - v;
        for (w, f) in self.weights.iter_mut().zip(&phi) {
            *w += rate * delta * f;
        }
    }
}

// ---- the lookahead policy ----------------------------------------------------------------

/// Q̂(x, u) = (1 − p̂)(r̂ + γ V(x̂′)) + p̂ · r_fall.
pub fn lookahead_value(
    p: &Prediction,
    value: &dyn Fn(&[f64]) -> f64,
    gamma: f64,
    r_fall: f64,
) -> f64 {
    (1.0 - p.fall) * (p.reward + gamma * value(&p.next)) + p.fall * r_fall
}

/// argmax_u Q̂(x, u) over the grid `us` (evenly spaced, ascending), refined by the vertex of
/// the parabola through the best point and its two neighbours (kept within half a grid step);
/// ties go to the smallest u. Returns (u*, Q̂ at the best grid point).
pub fn best_action(
    model: &dyn MapModel,
    value: &dyn Fn(&[f64]) -> f64,
    x: &[f64],
    us: &[f64],
    gamma: f64,
    r_fall: f64,
) -> (f64, f64) {
    best_action_with_cost(model, value, x, us, gamma, r_fall, &|_| 0.0)
}

/// [`best_action`] maximising Q̂(x, u) − cost(u).
pub fn best_action_with_cost(
    model: &dyn MapModel,
    value: &dyn Fn(&[f64]) -> f64,
    x: &[f64],
    us: &[f64],
    gamma: f64,
    r_fall: f64,
    cost: &dyn Fn(f64) -> f64,
) -> (f64, f64) {
    let q: Vec<f64> = model
        .predict_actions(x, us)
        .iter()
        .zip(us)
        .map(|(p, &u)| lookahead_value(p, value, gamma, r_fall) - cost(u))
        .collect();
    let mut k = 0;
    for (i, &qi) in q.iter().enumerate() {
        if qi > q[k] {
            k = i;
        }
    }
    let mut u = us[k];
    if k > 0 && k + 1 < us.len() {
        let step = us[k + 1] - us[k];
        let curvature = q[k - 1] - 2.0 * q[k] + q[k + 1];
        if curvature < 0.0 {
            let offset = 0.5 * (q[k - 1] - q[k + 1]) / curvature;
            u += offset.clamp(-0.5, 0.5) * step;
        }
    }
    (u, q[k])
}

/// How the policy acts: the action grid and the lookahead's constants.
#[derive(Clone, Debug)]
pub struct Acting {
    /// The action grid.
    pub grid: Vec<f64>,
    /// The action box.
    pub low: f64,
    /// The action box.
    pub high: f64,
    /// γ.
    pub gamma: f64,
    /// r_fall.
    pub fall_reward: f64,
    /// The placement before any data, and the centre of the placement cost.
    pub nominal: f64,
    /// c of the placement cost c (u − nominal)².
    pub action_cost: f64,
}

/// The learned policy: the model, the value and how it acts.
#[derive(Clone, Debug)]
pub struct MbrlPolicy {
    /// f̂, r̂, p̂.
    pub model: Lwr,
    /// V.
    pub value: RbfValue,
    /// The grid and constants.
    pub acting: Acting,
}

/// π(x) of `model` and `value`: the greedy placement (the nominal one while the memory is
/// empty).
fn greedy_action(model: &Lwr, value: &RbfValue, acting: &Acting, x: &[f64]) -> f64 {
    if model.points.is_empty() {
        return acting.nominal.clamp(acting.low, acting.high);
    }
    let v = |x: &[f64]| value.value(x);
    let cost = |u: f64| acting.action_cost * (u - acting.nominal).powi(2);
    best_action_with_cost(
        model,
        &v,
        x,
        &acting.grid,
        acting.gamma,
        acting.fall_reward,
        &cost,
    )
    .0
    .clamp(acting.low, acting.high)
}

impl MbrlPolicy {
    /// π(x): the greedy placement (the nominal one while the memory is empty).
    pub fn greedy(&self, x: &[f64]) -> f64 {
        greedy_action(&self.model, &self.value, &self.acting, x)
    }
}

fn to_f64(x: &[f32]) -> Vec<f64> {
    x.iter().map(|&v| f64::from(v)).collect()
}

impl Policy for MbrlPolicy {
    fn act(&mut self, view: &AgentView, _: Mode, _: Clock, _: &mut Xoshiro256PlusPlus) -> Action {
        // evaluation and render: greedy; training adds its noise in the loop
        Action::F64(vec![self.greedy(&to_f64(&view.augmented()))])
    }
}

// ---- the learned map at its fixed point --------------------------------------------------

impl MbrlPolicy {
    /// The learned closed-loop map's fixed point and Jacobian eigenvalues, searched from the
    /// component-wise median of the memory's survived next states (where the gait has been
    /// most); None if the search finds no fixed point where the memory has survived steps.
    pub fn analyse(&self) -> Option<Linearisation> {
        let survived: Vec<&Vec<f64>> = self
            .model
            .points
            .iter()
            .filter_map(|p| p.outcome.next.as_ref())
            .collect();
        if survived.is_empty() || survived[0].len() != 2 {
            return None;
        }
        let x0: Vec<f64> = (0..2)
            .map(|j| {
                let mut c: Vec<f64> = survived.iter().map(|x| x[j]).collect();
                c.sort_by(f64::total_cmp);
                c[c.len() / 2]
            })
            .collect();
        let map = |x: &[f64]| {
            let next = self.model.predict(x, self.greedy(x)).next;
            next.iter().all(|v| v.is_finite()).then_some(next)
        };
        // differences of 1e-3 kernel widths: small against the model's curvature, large
        // against the rounding of the fits
        let h: Vec<f64> = self.model.widths[..2].iter().map(|w| 1e-3 * w).collect();
        let a = linearise(&map, &x0, 200, 1e-9, &h)?;
        // far from the data the fits return their prior x̂′ = x, a spurious fixed point with
        // eigenvalues 1: only a fixed point covered by survived steps (kernel weights summing
        // to at least 1) counts
        let x = &a.fixed_point;
        (self.model.survived_density(x, self.greedy(x)) >= 1.0).then_some(a)
    }
}

// ---- the run -----------------------------------------------------------------------------

/// One greedy evaluation episode's result.
#[derive(Clone, Copy, Debug)]
struct EvalEpisode {
    ret: f64,
    decisions: u64,
    fell: bool,
}

/// Everything a checkpoint holds: with the config, the run continues bit-exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct MbrlState {
    clock: Clock,
    evals: Vec<Evaluation>,
    rng: Xoshiro256PlusPlus,
    model: Lwr,
    value: RbfValue,
    /// Decisions survived in each trial, and whether it fell.
    trials: Vec<(u64, bool)>,
    /// The first trial (1-based) that walked the whole episode without falling.
    first_walk: Option<u64>,
}

/// A Morimoto model-based run.
pub struct MorimotoMbrl {
    spec: EnvSpec,
    cfg: MorimotoMbrlConfig,
    loop_cfg: MorimotoLoopConfig,
    state: MbrlState,
    policy: MbrlPolicy,
}

impl MorimotoMbrl {
    /// A run on `spec`'s env; errors unless the actions are a 1-D box and the observation has
    /// as many components as `value_centres` and one fewer than `kernel_widths`.
    pub fn new(
        spec: &EnvSpec,
        loop_cfg: MorimotoLoopConfig,
        cfg: MorimotoMbrlConfig,
    ) -> Result<Self, RlError> {
        let dims = agent_dims(spec)?;
        let (low, high) = match &dims.space {
            Space::Box { low, high } if low.len() == 1 => (low[0], high[0]),
            _ => {
                return Err(RlError::config(format!(
                    "morimoto-mbrl: {} needs one continuous action (the foot placement)",
                    spec.name
                )));
            }
        };
        let x_dim = dims.view_dim;
        if cfg.value_centres.len() != x_dim || cfg.kernel_widths.len() != x_dim + 1 {
            return Err(RlError::config(format!(
                "agent.value_centres: {} observes {x_dim} components; value_centres needs {x_dim} entries and kernel_widths {} (the paper's section state is (d, ḋ): use extended=false)",
                spec.name,
                x_dim + 1
            )));
        }
        let n = cfg.action_grid;
        let grid = (0..n)
            .map(|i| low + (high - low) * i as f64 / (n - 1) as f64)
            .collect();
        let state = MbrlState {
            clock: Clock::default(),
            evals: Vec::new(),
            rng: Xoshiro256PlusPlus::seed_from_u64(loop_cfg.seed ^ 0x4D0B_2004),
            model: Lwr::new(&cfg),
            value: RbfValue::new(&cfg),
            trials: Vec::new(),
            first_walk: None,
        };
        let policy = MbrlPolicy {
            model: state.model.clone(),
            value: state.value.clone(),
            acting: Acting {
                grid,
                low,
                high,
                gamma: cfg.gamma,
                fall_reward: cfg.fall_reward,
                nominal: cfg.nominal_action,
                action_cost: cfg.action_cost,
            },
        };
        Ok(MorimotoMbrl {
            spec: spec.clone(),
            cfg,
            loop_cfg,
            state,
            policy,
        })
    }

    /// The current greedy policy (model, value, grid).
    pub fn mbrl_policy(&self) -> &MbrlPolicy {
        &self.policy
    }

    /// Decisions survived in each trial so far, and whether it fell.
    pub fn trials(&self) -> &[(u64, bool)] {
        &self.state.trials
    }

    /// The first trial (1-based) that walked the whole episode without a fall.
    pub fn first_walk(&self) -> Option<u64> {
        self.state.first_walk
    }

    fn td_target(&self, outcome: &Outcome) -> f64 {
        match &outcome.next {
            None => self.cfg.fall_reward,
            Some(next) => outcome.reward + self.cfg.gamma * self.state.value.value(next),
        }
    }

    /// One trial: decide at every section, learn from every transition, then sweep.
    fn trial(&mut self) -> Result<(f64, u64, bool), RlError> {
        let mut env = self.spec.build_agent_env()?;
        let seed = episode_seed(self.loop_cfg.seed, self.state.clock.episode);
        let mut x = to_f64(&env.reset(Some(seed)).augmented());
        let (mut ret, mut decisions) = (0.0, 0u64);
        let fell = loop {
            // the policy reads the model and value as they are now (updated every step)
            let acting = &self.policy.acting;
            let greedy = greedy_action(&self.state.model, &self.state.value, acting, &x);
            let noise: f64 = StandardNormal.sample(&mut self.state.rng);
            let u = (greedy + self.cfg.exploration_noise * noise).clamp(acting.low, acting.high);
            let (view, reward, terminated, truncated) = env.step(&Action::F64(vec![u]))?;
            ret += reward;
            decisions += 1;
            let next = to_f64(&view.augmented());
            let outcome = Outcome {
                reward,
                next: (!terminated).then(|| next.clone()),
            };
            let target = self.td_target(&outcome);
            self.state.value.td_update(&x, target, self.cfg.value_rate);
            self.state.model.update(&x, u, outcome);
            x = next;
            if terminated || truncated {
                break terminated;
            }
        };
        // sweeps over the memory's states, in storage order: replayed TD(0) on the stored
        // transitions, or backups through the model, V(x_i) ← max_u Q̂(x_i, u)
        for _ in 0..self.cfg.value_sweeps {
            for i in 0..self.state.model.points.len() {
                let p = &self.state.model.points[i];
                let target = match self.cfg.sweep {
                    Sweep::Td => self.td_target(&p.outcome),
                    Sweep::Model => {
                        let v = |x: &[f64]| self.state.value.value(x);
                        let acting = &self.policy.acting;
                        best_action(
                            &self.state.model,
                            &v,
                            &p.x,
                            &acting.grid,
                            acting.gamma,
                            acting.fall_reward,
                        )
                        .1
                    }
                };
                let x = p.x.clone();
                self.state.value.td_update(&x, target, self.cfg.value_rate);
            }
        }
        self.sync_policy();
        Ok((ret, decisions, fell))
    }

    fn sync_policy(&mut self) {
        self.policy.model.clone_from(&self.state.model);
        self.policy.value.clone_from(&self.state.value);
    }

    /// `eval_episodes` greedy episodes in parallel, gathered in episode order.
    fn evaluate(&self) -> Result<Vec<EvalEpisode>, RlError> {
        let base = eval_seed(self.loop_cfg.seed).wrapping_add(self.state.clock.step << 20);
        (0..self.loop_cfg.eval_episodes)
            .into_par_iter()
            .map(|ep| {
                let mut env = self.spec.build_agent_env()?;
                let mut view = env.reset(Some(base.wrapping_add(ep as u64)));
                let (mut ret, mut decisions) = (0.0, 0);
                loop {
                    let u = self.policy.greedy(&to_f64(&view.augmented()));
                    let (next, reward, terminated, truncated) = env.step(&Action::F64(vec![u]))?;
                    ret += reward;
                    decisions += 1;
                    view = next;
                    if terminated || truncated {
                        return Ok(EvalEpisode {
                            ret,
                            decisions,
                            fell: terminated,
                        });
                    }
                }
            })
            .collect()
    }
}

impl Learner for MorimotoMbrl {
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
            let (ret, decisions, fell) = self.trial()?;
            let st = &mut self.state;
            st.clock.step += 1;
            st.clock.episode += 1;
            st.trials.push((decisions, fell));
            if !fell && st.first_walk.is_none() {
                st.first_walk = Some(st.clock.episode);
            }
            let episode = st.clock.episode;
            on_event(
                self,
                Event::Episode {
                    episode,
                    ret,
                    length: decisions,
                },
            )?;
            on_event(self, Event::Step)?;
            let step = self.state.clock.step;
            if step.is_multiple_of(self.loop_cfg.eval_every) || step >= self.loop_cfg.total_steps {
                let episodes = self.evaluate()?;
                let n = episodes.len() as f64;
                self.state.evals.push(Evaluation::of(
                    step,
                    episodes.iter().map(|e| e.ret).collect(),
                ));
                let mut updates = vec![
                    (
                        "eval_decisions".to_string(),
                        episodes.iter().map(|e| e.decisions as f64).sum::<f64>() / n,
                    ),
                    (
                        "eval_walked".to_string(),
                        episodes.iter().filter(|e| !e.fell).count() as f64 / n,
                    ),
                    (
                        "model_points".to_string(),
                        self.state.model.points.len() as f64,
                    ),
                    (
                        "trials_walked".to_string(),
                        self.state.trials.iter().filter(|t| !t.1).count() as f64,
                    ),
                ];
                if let Some(first) = self.state.first_walk {
                    updates.push(("first_walk_trial".to_string(), first as f64));
                }
                if let Some(a) = self.policy.analyse() {
                    updates.push(("largest_modulus".to_string(), a.largest_modulus));
                    updates.push(("fixed_point_d".to_string(), a.fixed_point[0]));
                    updates.push(("fixed_point_ddot".to_string(), a.fixed_point[1]));
                }
                report_evaluation(self, &updates, on_event)?;
            }
        }
        Ok(())
    }
    fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError> {
        save_json(&self.state, &dir.join("morimoto_mbrl.json"))
    }
    fn restore(&mut self, dir: &Path) -> Result<(), RlError> {
        let (centres, widths) = (self.state.value.weights.len(), &self.state.model.widths);
        let state = load_json_checked(&dir.join("morimoto_mbrl.json"), |s: &MbrlState| {
            (s.value.weights.len() != centres || &s.model.widths != widths).then(|| {
                format!(
                    "the value network has {} centres and the kernel widths are {:?}; this run has {centres} and {widths:?}",
                    s.value.weights.len(),
                    s.model.widths
                )
            })
        })?;
        self.state = state;
        self.sync_policy();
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
    let loop_cfg: MorimotoLoopConfig = typed(trainer, "[trainer]")?;
    let cfg: MorimotoMbrlConfig = typed(agent, "[agent]")?;
    Ok(Box::new(MorimotoMbrl::new(spec, loop_cfg, cfg)?))
}

/// The registry entry `morimoto-mbrl`.
pub static MORIMOTO_MBRL: Algorithm = Algorithm {
    name: "morimoto-mbrl",
    paper: "Morimoto, Cheng, Atkeson & Zeglin 2004, A simple reinforcement learning algorithm for biped walking (ICRA; algorithms.md §18)",
    summary: "model-based RL on a learned Poincaré map: LWR model of (section state, foot placement) → next section state, reward and fall; RBF value by TD(0); argmax of the one-step lookahead; trials as steps",
    actions: Actions::Continuous,
    delays: &[DelayKind::Undelayed],
    envs: &["morimoto3", "morimoto5"],
    resolve: resolve_typed::<MorimotoLoopConfig, MorimotoMbrlConfig>,
    build,
};
