//! Fixed-policy rollouts and their return statistics (`delayrl rollout`): the random-policy
//! return Ret_rand of normalised scores, and a statistical check of an environment.

use envs::{Action, EnvError, EnvSpec, Space};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::Serialize;

/// The policy of a fixed-policy rollout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixedPolicy {
    /// The zero action: zeros for a box, the env's no-op for a discrete space.
    Zero,
    /// Uniform over the action space (each box dimension uniform in its bounds).
    Random,
}

/// The return statistics of [`run_fixed_policy`], printed by `delayrl rollout` (serialised as JSON).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReturnStats {
    /// The name of the agent's environment (delay wrapper included).
    pub env: String,
    /// `"zero"` or `"random"`.
    pub policy: String,
    /// The number of episodes rolled out.
    pub episodes: usize,
    /// The base seed: episode i resets with `seed + i`.
    pub seed: u64,
    /// The mean undiscounted episode return.
    pub return_mean: f64,
    /// The sample standard deviation of the returns (n − 1 in the denominator; 0 for one episode).
    pub return_std: f64,
    /// The smallest episode return.
    pub return_min: f64,
    /// The largest episode return.
    pub return_max: f64,
    /// The mean episode length, in agent steps.
    pub length_mean: f64,
}

/// Runs `episodes` episodes of `policy` on `spec` (delays included), each at most
/// `max_steps` agent steps if given; episode i resets with seed `seed + i`.
pub fn run_fixed_policy(
    spec: &EnvSpec,
    policy: FixedPolicy,
    episodes: usize,
    max_steps: Option<usize>,
    seed: u64,
) -> Result<ReturnStats, EnvError> {
    let inner = spec.build_env()?;
    let (space, noop) = (inner.action_space(), inner.noop_action());
    let mut env = spec.build_agent_env()?;
    let zero = match (&space, noop) {
        (_, Some(a)) => Some(a),
        (Space::Box { low, .. }, None) => Some(Action::F32(vec![0.0; low.len()])),
        (Space::Discrete(_), None) => None,
    };
    if policy == FixedPolicy::Zero && zero.is_none() {
        return Err(EnvError::InvalidConfig {
            env: inner.name().into(),
            message: "has no zero (no-op) action; use --policy random".into(),
        });
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x0005_EED0_FA11);
    let (mut returns, mut lengths) = (Vec::with_capacity(episodes), Vec::with_capacity(episodes));
    for ep in 0..episodes {
        env.reset(Some(seed.wrapping_add(ep as u64)));
        let (mut ret, mut len) = (0.0, 0usize);
        loop {
            let a = match policy {
                FixedPolicy::Zero => zero.clone().unwrap(),
                FixedPolicy::Random => space.sample(&mut rng),
            };
            let (_, reward, terminated, truncated) = env.step(&a)?;
            ret += reward;
            len += 1;
            if terminated || truncated || max_steps.is_some_and(|m| len >= m) {
                break;
            }
        }
        returns.push(ret);
        lengths.push(len as f64);
    }
    let n = returns.len().max(1) as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let var = if returns.len() > 1 {
        returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    Ok(ReturnStats {
        env: env.name().to_string(),
        policy: match policy {
            FixedPolicy::Zero => "zero".into(),
            FixedPolicy::Random => "random".into(),
        },
        episodes,
        seed,
        return_mean: mean,
        return_std: var.sqrt(),
        return_min: returns.iter().cloned().fold(f64::INFINITY, f64::min),
        return_max: returns.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        length_mean: lengths.iter().sum::<f64>() / n,
    })
}
