//! SUNRISE's three ingredients (Lee, Laskin, Srinivas & Abbeel 2021; algorithms.md §5–6),
//! shared by its SAC and DQN versions: bootstrap masks (drawn by the replay when a row is
//! stored, `replay::BootstrapMasks`), the weighted Bellman backup, and UCB exploration.
//!
//! ```text
//! weight    w(s') = sigmoid(−σ̂(s') · T) + 0.5 ∈ [0.5, 1],  σ̂ the std of the ensemble's
//!           target estimates at s' (population std: the mean is over all of them)
//! member i  L_i = Σ_b m_bi w_b ℓ_bi / Z_i,  Z_i = Σ_b m_bi (default: the mean over the
//!           member's own samples) or Σ_b m_bi + 1 (the reference code; §20 row 11)
//! UCB       a = argmax_j  mean_k Q_k(s, a_j) + λ · std_k Q_k(s, a_j)
//!           (λ = 0: one member, drawn per episode, acts alone)
//! ```
//!
//! The ablations of the paper are options: `weighting = none` (w = 1), `random`
//! (w ~ U[0.5, 1] per sample), `ucb_lambda = 0`, and the ensemble size N.

use autograd::Tensor;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::replay::BootstrapMasks;

/// How the Bellman backups are weighted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// w = sigmoid(−σ̂ T) + 0.5 (SUNRISE).
    Sunrise,
    /// w = 1 (the "no weighted backup" ablation).
    None,
    /// w ~ U[0.5, 1] per sample (the "random weights" ablation).
    Random,
}

/// What a member's masked loss is divided by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Normalise {
    /// Σ_b m_bi: the mean over the samples the member trains on.
    Mean,
    /// Σ_b m_bi + 1, as the reference code divides (biased low by 1/(Σ m + 1)).
    MaskSumPlusOne,
}

/// SUNRISE's settings (`[agent.ensemble]`), algorithms.md §5's table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SunriseConfig {
    /// Ensemble size N.
    pub members: usize,
    /// β of the Bernoulli(β) bootstrap masks (1: every member trains on every row).
    pub bootstrap: f64,
    /// T of the backup weight.
    pub temperature: f64,
    /// λ of UCB exploration (0: one random member per episode).
    pub ucb_lambda: f64,
    /// How the Bellman backups are weighted: SUNRISE's uncertainty weight (default) or an ablation.
    pub weighting: Weighting,
    /// What each member's masked loss is divided by (default: the mean over its own samples).
    pub normalise: Normalise,
}

impl Default for SunriseConfig {
    fn default() -> Self {
        SunriseConfig {
            members: 5,
            bootstrap: 0.5,
            temperature: 20.0,
            ucb_lambda: 1.0,
            weighting: Weighting::Sunrise,
            normalise: Normalise::Mean,
        }
    }
}

impl SunriseConfig {
    /// Every value in range, or the first one that is not, by its config key.
    pub fn validate(&self) -> Result<(), RlError> {
        let bad =
            |key: &str, why: &str| Err(RlError::config(format!("agent.ensemble.{key}: {why}")));
        if !(1..=64).contains(&self.members) {
            return bad("members", "must be in 1..=64");
        }
        if !(self.bootstrap > 0.0 && self.bootstrap <= 1.0) {
            return bad("bootstrap", "must be in (0, 1]");
        }
        if !(self.temperature >= 0.0 && self.temperature.is_finite()) {
            return bad("temperature", "must be a number >= 0");
        }
        if !(self.ucb_lambda >= 0.0 && self.ucb_lambda.is_finite()) {
            return bad("ucb_lambda", "must be a number >= 0");
        }
        Ok(())
    }

    /// The replay column of the masks.
    pub fn masks(&self) -> BootstrapMasks {
        BootstrapMasks {
            members: self.members,
            p: self.bootstrap,
        }
    }
}

impl crate::registry::Validate for SunriseConfig {
    fn validate(&self) -> Result<(), RlError> {
        SunriseConfig::validate(self)
    }
}

/// w = sigmoid(−σ̂ T) + 0.5.
pub fn backup_weight(sigma: f64, temperature: f64) -> f64 {
    1.0 / (1.0 + (sigma * temperature).exp()) + 0.5
}

/// The population standard deviation sqrt(mean (v − mean v)²).
pub fn population_std(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// The backup weight of each of `batch` samples from its `k` target estimates:
/// `estimates[j * batch + b]` is estimate j of sample b (j over members, or over members
/// and their twin critics), as an `[N, B, 1]`-shaped tensor's data lays them out.
pub fn backup_weights(
    estimates: &[&[f32]],
    batch: usize,
    cfg: &SunriseConfig,
    rng: &mut impl Rng,
) -> Vec<f32> {
    match cfg.weighting {
        Weighting::None => vec![1.0; batch],
        Weighting::Random => (0..batch).map(|_| rng.random_range(0.5f32..=1.0)).collect(),
        Weighting::Sunrise => {
            let k = estimates.iter().map(|e| e.len() / batch).sum::<usize>();
            let mut v = Vec::with_capacity(k);
            (0..batch)
                .map(|b| {
                    v.clear();
                    for e in estimates {
                        v.extend((0..e.len() / batch).map(|j| e[j * batch + b] as f64));
                    }
                    backup_weight(population_std(&v), cfg.temperature) as f32
                })
                .collect()
        }
    }
}

/// W `[N, B, 1]` with W_ib = m_bi · w_b · is_b / Z_i: the bootstrap masks `[B, N]`, the
/// backup weights w (None: 1), PER's importance weights is `[B, 1]` (None: 1), Z_i the
/// member's normaliser. A member without a sample in the batch gets W = 0 (no update).
pub fn member_weights(
    masks: &Tensor,
    backup: Option<&[f32]>,
    importance: Option<&Tensor>,
    normalise: Normalise,
) -> Tensor {
    let (b, n) = (masks.dims()[0], masks.dims()[1]);
    let m = masks.data();
    let mut w = vec![0f32; n * b];
    for i in 0..n {
        let count: f32 = (0..b).map(|s| m[s * n + i]).sum();
        let z = match normalise {
            Normalise::Mean => count.max(1.0),
            Normalise::MaskSumPlusOne => count + 1.0,
        };
        for s in 0..b {
            let mut v = m[s * n + i] / z;
            if let Some(bw) = backup {
                v *= bw[s];
            }
            if let Some(is) = importance {
                v *= is.data()[s];
            }
            w[i * b + s] = v;
        }
    }
    Tensor::from_vec([n, b, 1], w)
}

/// mean + λ · std (population) of each proposal's estimates: `estimates[j][p]` is estimate
/// j (a critic) of proposal p.
pub fn ucb_scores(estimates: &[Vec<f32>], lambda: f64) -> Vec<f64> {
    let proposals = estimates[0].len();
    (0..proposals)
        .map(|p| {
            let v: Vec<f64> = estimates.iter().map(|e| e[p] as f64).collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            mean + lambda * population_std(&v)
        })
        .collect()
}

/// The index of the largest score (the first of equal ones).
pub fn argmax(scores: &[f64]) -> usize {
    let mut best = 0;
    for (j, &s) in scores.iter().enumerate() {
        if s > scores[best] {
            best = j;
        }
    }
    best
}

/// The member that acts alone in training episode `episode` when λ = 0: a hash of the run's
/// `seed` and the episode number, so a resumed run draws the same members without state.
pub fn episode_member(seed: u64, episode: u64, members: usize) -> usize {
    // splitmix64 of seed ⊕ episode
    let mut z =
        (seed ^ episode.wrapping_mul(0x9E37_79B9_7F4A_7C15)).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z % members as u64) as usize
}
