//! # Writing a new algorithm: TD3 and its augmented-state variant, outside `rl/src`
//!
//! TD3 (Fujimoto, van Hoof & Meger, ICML 2018, "Addressing function approximation error in
//! actor-critic methods") is not in delayrl. This file adds it using the public API only —
//! the shared twin critics and losses of `rl::common::sac`, the off-policy loop of
//! `rl::trainer`, the registry — and gets everything the built-in methods have: `train --algo
//! td3`, logs, the learning curve, checkpoints and bit-exact `--resume`, `delayrl list`,
//! presets, reproduction cells. Under a delay the same code is **A-TD3**, the augmented-state
//! baseline: the view x = (s_{t−Δ}, a_{t−Δ…t−1}) is what the agent may see, and the replay
//! pairs each action with the reward it caused (hindsight), so nothing else changes.
//!
//! ```text
//! explore  a = clip(π(x) + ε, low, high),                ε ~ N(0, (σ·c)²)
//! target   ã' = clip(π̄(x') + clip(ε', −ĉ, ĉ)·c, low, high),  ε' ~ N(0, σ̃²)  (smoothing, §5.3)
//!          y = r^(n) + γ^n (1 − d) min_j Q̄_j(x', ã')           (clipped double Q, eq. 10)
//! critics  L_Q = Σ_j mean (Q_j(x, a) − y)²
//! every d updates (delayed policy updates, §5.2):
//! actor    L_π = −mean Q_1(x, π(x)),  critics frozen
//! targets  θ̄ ← τθ + (1 − τ)θ̄ for actor and critics
//! ```
//! with π(x) = c·tanh(f(x)) + b mapping onto the action box (c the half-width, b the centre).
//!
//! Run it (the program is the `delayrl` command line with TD3 registered):
//!
//! ```sh
//! cargo run --release --example new_algorithm -- train --algo td3 --env pendulum --steps 30000 --out runs/td3
//! cargo run --release --example new_algorithm -- train --algo a-td3 --env pendulum:delay=4 --steps 30000 --out runs/a-td3
//! cargo run --release --example new_algorithm -- list          # td3 and a-td3 are listed
//! cargo run --release --example new_algorithm                  # A-TD3, Δ = 4, 30k steps
//! ```
//!
//! The demonstration reached −184 (seed 1; TD3 without delay: −185 in the same 30k steps; a
//! random policy scores about −1,230). `cargo test --release --example new_algorithm` (CI
//! does) checks the actor loss's gradient in f64 and trains, checkpoints and resumes a short
//! A-TD3 run bit-exactly.

use std::path::Path;
use std::process::ExitCode;

use autograd::{Float, Graph, Tensor, Var};
use envs::{Action, AgentView, EnvSpec};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, Init, Mlp, MlpConfig};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
use rl::RlError;
use rl::common::sac::{TwinCritic, bellman_target, critic_step};
use rl::common::{load_net, load_opt, save_net, save_opt};
use rl::learner::{Clock, Learner, Mode, OffPolicyLearner, Policy, UpdateContext};
use rl::registry::{ALL_DELAYS, Actions, Algorithm, Validate, off_policy, resolve_typed};
use rl::replay::{ActionCoding, Batch, Columns};
use rl::trainer::{EnvDims, OffPolicyConfig};
use serde::{Deserialize, Serialize};

// ---------------------------------------------------------------------------------------
// 1. The settings: `[agent]` in a config file. `deny_unknown_fields` makes a typo an error
//    naming the key; `validate` rejects values out of range before anything runs.
// ---------------------------------------------------------------------------------------

/// TD3's settings; defaults are the paper's (Table 3) with CleanRL's learning rate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Td3Config {
    /// Hidden layer sizes of the actor and each critic.
    pub hidden: Vec<usize>,
    /// Adam learning rate of the actor and of the critics.
    pub lr: f64,
    /// Discount γ.
    pub gamma: f64,
    /// Target-network averaging τ.
    pub tau: f64,
    /// Minibatch size.
    pub batch_size: usize,
    /// Policy (and target) update every `policy_delay` critic updates (d, §5.2).
    pub policy_delay: u64,
    /// Exploration noise σ, as a fraction of the action box's half-width.
    pub exploration_noise: f64,
    /// Target policy smoothing noise σ̃ (§5.3), a fraction of the half-width...
    pub policy_noise: f64,
    /// ... clipped to ±ĉ.
    pub noise_clip: f64,
}

impl Default for Td3Config {
    fn default() -> Self {
        Td3Config {
            hidden: vec![256, 256],
            lr: 3e-4,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            policy_delay: 2,
            exploration_noise: 0.1,
            policy_noise: 0.2,
            noise_clip: 0.5,
        }
    }
}

impl Validate for Td3Config {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("agent.{key}: {why}")));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", "needs at least one layer, every size >= 1");
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr", "must be a positive number");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "must be in (0, 1]");
        }
        if self.batch_size == 0 || self.policy_delay == 0 {
            return bad("batch_size / policy_delay", "must be >= 1");
        }
        for (key, v) in [
            ("exploration_noise", self.exploration_noise),
            ("policy_noise", self.policy_noise),
            ("noise_clip", self.noise_clip),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(key, "must be a number >= 0");
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------
// 2. The losses, generic over the float type: the learner runs them in f32, the gradient
//    check (at the bottom) in f64.
// ---------------------------------------------------------------------------------------

/// The deterministic actor π(x) = c·tanh(f(x)) + b; `half_width` c and `centre` b are
/// `[1, A]` constants broadcast over the batch.
fn actor_action<'a, T: Float>(
    g: &mut Graph<'a, T>,
    actor: &'a Mlp<T>,
    x: Var,
    half_width: Var,
    centre: Var,
) -> Var {
    let squashed = actor.forward(g, x); // the output layer is tanh
    let scaled = g.mul(squashed, half_width);
    g.add(scaled, centre)
}

/// L_π = −mean Q_1(x, π(x)): the critic is frozen, so the gradient reaches the actor's
/// parameters through the action only (the deterministic policy gradient, eq. 6 of TD3).
fn actor_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    actor: &'a Mlp<T>,
    critic: &'a TwinCritic<T>,
    x: Var,
    half_width: Var,
    centre: Var,
) -> Var {
    let a = actor_action(g, actor, x, half_width, centre);
    let q1 = g.frozen(|g| {
        let xa = g.concat_last(&[x, a]);
        critic.q1.forward(g, xa)
    });
    let m = g.mean(q1);
    g.neg(m)
}

// ---------------------------------------------------------------------------------------
// 3. The learner: networks, optimisers, and TD3's update read top to bottom.
// ---------------------------------------------------------------------------------------

/// TD3 on the agent's view x (A-TD3 under a delay).
pub struct Td3 {
    cfg: Td3Config,
    actor: Mlp,
    target_actor: Mlp,
    critic: TwinCritic,
    target_critic: TwinCritic,
    actor_opt: Adam,
    critic_opt: Adam,
    low: Vec<f32>,
    high: Vec<f32>,
    /// The box's half-width c and centre b, `[1, A]`.
    half_width: Tensor,
    centre: Tensor,
    /// What the latest update computed, for the logs.
    last: Vec<(&'static str, f64)>,
}

impl Td3 {
    /// A learner for an env of `dims` (its view size and action box), seeded.
    pub fn for_env(dims: &EnvDims, cfg: Td3Config, seed: u64) -> Result<Self, RlError> {
        // the SAC family's check of a bounded box, shared
        let (low, high) = rl::algorithms::sac::SacConfig::action_box(dims, "TD3")?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let sizes: Vec<usize> = std::iter::once(dims.view_dim)
            .chain(cfg.hidden.iter().copied())
            .chain([low.len()])
            .collect();
        let actor: Mlp = MlpConfig::new(&sizes)
            .hidden(Activation::Relu)
            .output(Activation::Tanh)
            .build(&mut rng);
        let critic = TwinCritic::new(
            dims.view_dim,
            low.len(),
            &cfg.hidden,
            Init::TorchDefault,
            &mut rng,
        );
        let adam = AdamConfig {
            lr: cfg.lr,
            ..AdamConfig::default()
        };
        let a = low.len();
        let half: Vec<f64> = low.iter().zip(&high).map(|(l, h)| (h - l) / 2.0).collect();
        let mid: Vec<f64> = low.iter().zip(&high).map(|(l, h)| (h + l) / 2.0).collect();
        Ok(Td3 {
            target_actor: actor.clone(),
            target_critic: critic.clone(),
            actor_opt: Adam::new(&actor, adam),
            critic_opt: Adam::new(&critic, adam),
            actor,
            critic,
            low: low.iter().map(|&v| v as f32).collect(),
            high: high.iter().map(|&v| v as f32).collect(),
            half_width: Tensor::from_f64([1, a], &half),
            centre: Tensor::from_f64([1, a], &mid),
            cfg,
            last: Vec::new(),
        })
    }

    /// Gaussian noise N(0, (σ·c)²) per action dimension, clipped to ±clip·c if given.
    fn noise(
        &self,
        rows: usize,
        sigma: f64,
        clip: Option<f64>,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f32> {
        let c = self.half_width.data();
        (0..rows * c.len())
            .map(|i| {
                let z: f64 = StandardNormal.sample(rng);
                let z = clip.map_or(z * sigma, |k| (z * sigma).clamp(-k, k));
                z as f32 * c[i % c.len()]
            })
            .collect()
    }

    /// π(x) at `x` `[B, d]` with `net` (the actor or its target), no gradient.
    fn action_of(&self, net: &Mlp, x: &Tensor) -> Tensor {
        let mut g = Graph::inference();
        let (xv, c, b) = (
            g.constant_ref(x),
            g.constant_ref(&self.half_width),
            g.constant_ref(&self.centre),
        );
        let a = actor_action(&mut g, net, xv, c, b);
        g.value(a).to_tensor()
    }

    /// a + noise, clipped to the box, row by row.
    fn clip_to_box(&self, mut a: Tensor, noise: &[f32]) -> Tensor {
        let dim = self.low.len();
        for (i, v) in a.data_mut().iter_mut().enumerate() {
            *v = (*v + noise[i]).clamp(self.low[i % dim], self.high[i % dim]);
        }
        a
    }
}

impl OffPolicyLearner for Td3 {
    fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        let (x, x_next) = (batch.view(), batch.next_view());
        let rows = batch.len();

        // target policy smoothing: ã' = clip(π̄(x') + clip(ε', −ĉ, ĉ)·c, low, high)
        let next_action = self.action_of(&self.target_actor, x_next);
        let eps = self.noise(rows, self.cfg.policy_noise, Some(self.cfg.noise_clip), rng);
        let next_action = self.clip_to_box(next_action, &eps);

        // clipped double-Q target: y = r + γ^n (1 − d) min_j Q̄_j(x', ã')
        let y = {
            let mut g = Graph::inference();
            let (xn, an) = (g.constant_ref(x_next), g.constant(next_action));
            let next_q = self.target_critic.min(&mut g, xn, an);
            let (r, d, disc) = (
                g.constant_ref(&batch.rewards),
                g.constant_ref(&batch.dones),
                g.constant_ref(&batch.discounts),
            );
            let y = bellman_target(&mut g, r, d, disc, next_q);
            g.value(y).to_tensor()
        };

        // both critics regress on y (the shared SAC-family step; weights: prioritised replay)
        let critic = critic_step(
            &mut self.critic,
            &mut self.critic_opt,
            x,
            &batch.actions,
            &y,
            batch.weights.as_ref(),
        );
        self.last = vec![
            ("critic_loss", critic.loss as f64),
            ("mean_q", critic.mean_q as f64),
        ];

        // delayed policy updates: the actor and both targets move every d-th update
        if ctx.update.is_multiple_of(self.cfg.policy_delay) {
            let (grads, loss) = {
                let mut g = Graph::new();
                let (xv, c, b) = (
                    g.constant_ref(x),
                    g.constant_ref(&self.half_width),
                    g.constant_ref(&self.centre),
                );
                let loss = actor_loss(&mut g, &self.actor, &self.critic, xv, c, b);
                let value = g.item(loss);
                (g.backward(loss), value)
            };
            self.actor_opt.step(&mut self.actor, &grads);
            nn::soft_update(&mut self.target_actor, &self.actor, self.cfg.tau);
            nn::soft_update(&mut self.target_critic, &self.critic, self.cfg.tau);
            self.last.push(("actor_loss", loss as f64));
        }
        critic.td
    }

    fn columns(&self) -> Columns {
        // the view x and the next view: the replay rebuilds them from hindsight rows
        Columns {
            view: true,
            ..Columns::default()
        }
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Continuous {
            dim: self.low.len(),
        }
    }
    fn gamma(&self) -> f64 {
        self.cfg.gamma
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn set_lr_fraction(&mut self, fraction: f64) {
        self.actor_opt.set_lr(self.cfg.lr * fraction);
        self.critic_opt.set_lr(self.cfg.lr * fraction);
    }
    fn metrics(&self, _clock: Clock) -> Vec<(&'static str, f64)> {
        self.last.clone()
    }
    // every network and optimiser state, so that --resume continues bit-exactly
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "actor", &self.actor)?;
        save_net(dir, "target_actor", &self.target_actor)?;
        save_net(dir, "critic", &self.critic)?;
        save_net(dir, "target_critic", &self.target_critic)?;
        save_opt(dir, "actor_opt", &self.actor_opt)?;
        save_opt(dir, "critic_opt", &self.critic_opt)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "actor", &mut self.actor)?;
        load_net(dir, "target_actor", &mut self.target_actor)?;
        load_net(dir, "critic", &mut self.critic)?;
        load_net(dir, "target_critic", &mut self.target_critic)?;
        self.actor_opt = load_opt(dir, "actor_opt", &self.actor)?;
        self.critic_opt = load_opt(dir, "critic_opt", &self.critic)?;
        Ok(())
    }
}

/// Acting sees the `AgentView` and nothing else: the firewall is in the type.
impl Policy for Td3 {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let x = view.augmented(); // (s_{t−Δ}, a_{t−Δ…t−1}); the state itself when undelayed
        let x = Tensor::from_vec([1, x.len()], x);
        let a = self.action_of(&self.actor, &x);
        let a = match mode {
            Mode::Greedy => a,
            Mode::Explore => {
                let eps = self.noise(1, self.cfg.exploration_noise, None, rng);
                self.clip_to_box(a, &eps)
            }
        };
        Action::F32(a.data().to_vec())
    }
}

// ---------------------------------------------------------------------------------------
// 4. Registration: one `Algorithm` value per name. The off-policy loop (`[trainer]`:
//    warm-up, replay, update cadence, evaluation, checkpoints) is the shared one.
// ---------------------------------------------------------------------------------------

fn build(
    spec: &EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn Learner>, RlError> {
    off_policy(spec, trainer, agent, |dims, cfg: Td3Config, seed| {
        Ok(Box::new(Td3::for_env(dims, cfg, seed)?))
    })
}

static TD3: Algorithm = Algorithm {
    name: "td3",
    paper: "Fujimoto, van Hoof & Meger 2018, Addressing function approximation error in actor-critic methods",
    summary: "TD3 (examples/new_algorithm.rs): clipped double Q, delayed policy updates, target smoothing",
    actions: Actions::Continuous,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: resolve_typed::<OffPolicyConfig, Td3Config>,
    build,
};

static A_TD3: Algorithm = Algorithm {
    name: "a-td3",
    paper: "the augmented-state baseline (AD-RL, VDPO; algorithms.md §8) on TD3",
    summary: "A-TD3 (examples/new_algorithm.rs): TD3 on the augmented state x, rewards through hindsight",
    ..TD3
};

/// The loop's settings for TD3, as a `rl/presets/td3/default.toml` file would hold them:
/// SAC's preset loop (the paper's 25k-step uniform warm-up is 5k here, as for SAC, so that
/// short runs learn), one update per env step.
const PRESET: &str = "
[trainer]
total_steps = 1_000_000
random_steps = 5_000
update_after = 5_000
train_freq = 1
buffer_size = 1_000_000
eval_every = 10_000
";

/// Registers `td3` and `a-td3` with their presets (once per process).
fn register() -> Result<(), RlError> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        let all = || -> Result<(), RlError> {
            rl::registry::register(&TD3)?;
            rl::registry::register(&A_TD3)?;
            rl::registry::register_preset("td3", "default", PRESET)?;
            rl::registry::register_preset("a-td3", "default", PRESET)
        };
        all().map_err(|e| e.to_string())
    })
    .clone()
    .map_err(RlError::config)
}

fn main() -> ExitCode {
    if let Err(e) = register() {
        eprintln!("new_algorithm: {e}");
        return ExitCode::from(2);
    }
    let args: Vec<String> = std::env::args().collect();
    if args.len() > 1 {
        // the delayrl command line, TD3 included
        return rl::cli::run(args);
    }
    // no arguments: a short A-TD3 run on Pendulum with a 4-step observation delay
    let out = std::env::temp_dir().join("delayrl-example-a-td3");
    println!(
        "training a-td3 on pendulum:delay=4 for 30k steps into {}",
        out.display()
    );
    rl::cli::run([
        "new_algorithm",
        "train",
        "--algo",
        "a-td3",
        "--env",
        "pendulum:delay=4",
        "--steps",
        "30000",
        "--seed",
        "1",
        "--force",
        "--out",
        out.to_str().unwrap(),
    ])
}

// ---------------------------------------------------------------------------------------
// 5. Tests: the actor loss's gradient in f64, and a short run that checkpoints and resumes.
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;
    use nn::gradcheck::{check_module, rng, uniform};

    /// The actor with the critic it does not own: only the actor's parameters are visited,
    /// so the check moves the actor alone, with the critic fixed.
    struct ActorVsCritic {
        actor: Mlp<f64>,
        critic: TwinCritic<f64>,
    }
    nn::impl_module!(f64: ActorVsCritic { actor });

    /// Every algorithm's loss has a finite-difference check: L_π through the actor's
    /// parameters (5 random directions) and its input, the critic frozen, in f64.
    #[test]
    fn the_actor_loss_gradient_is_right() {
        let mut r = rng(5);
        let mut nets = ActorVsCritic {
            actor: MlpConfig::new(&[3, 8, 2])
                .hidden(Activation::Relu)
                .output(Activation::Tanh)
                .build(&mut r),
            critic: TwinCritic::new(3, 2, &[8], Init::TorchDefault, &mut r),
        };
        let x = uniform(&mut r, &[6, 3], -1.0, 1.0);
        let c = Tensor::from_f64([1, 2], &[2.0, 0.5]);
        let b = Tensor::from_f64([1, 2], &[0.0, 0.5]);
        check_module(
            "td3 actor loss",
            &mut nets,
            |m, g, xs| {
                let (cv, bv) = (g.constant(c.clone()), g.constant(b.clone()));
                actor_loss(g, &m.actor, &m.critic, xs[0], cv, bv)
            },
            &[x],
        );
    }

    /// `train --algo a-td3` on a 2-step-delayed Pendulum with small networks, through the
    /// command line the example registers TD3 with.
    fn train(out: &Path, steps: u64, resume: bool) -> ExitCode {
        let config = out.with_extension("toml");
        std::fs::write(
            &config,
            "[trainer]\nrandom_steps = 500\nupdate_after = 500\neval_every = 500\neval_episodes = 2\n\
             [agent]\nhidden = [64, 64]\nbatch_size = 64\n",
        )
        .unwrap();
        let steps = steps.to_string();
        let (out, config) = (out.to_str().unwrap(), config.to_str().unwrap());
        let mut args = vec![
            "new_algorithm",
            "train",
            "--steps",
            &steps,
            "--quiet",
            "--out",
            out,
        ];
        if resume {
            args.push("--resume");
        } else {
            args.extend([
                "--algo",
                "a-td3",
                "--env",
                "pendulum:delay=2",
                "--seed",
                "3",
            ]);
            args.extend(["--config", config]);
        }
        rl::cli::run(args)
    }

    /// Every file under `dir` with its bytes, by relative path.
    fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut files = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for entry in std::fs::read_dir(&d).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                } else {
                    let name = path.strip_prefix(dir).unwrap().display().to_string();
                    files.push((name, std::fs::read(&path).unwrap()));
                }
            }
        }
        files.sort();
        files
    }

    /// A run of the registered algorithm through the command line: it writes its run
    /// folder, and a run stopped at 1,000 steps and resumed to 2,000 holds the same bits as
    /// one that ran straight through (all but the timings in summary.json).
    #[test]
    fn a_td3_trains_checkpoints_and_resumes_bit_exactly() {
        register().unwrap();
        assert_eq!(rl::registry::algorithm("a-td3").unwrap().name, "a-td3");
        let root = std::env::temp_dir().join(format!("delayrl-example-td3-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let (straight, split) = (root.join("straight"), root.join("split"));
        assert_eq!(train(&straight, 2_000, false), ExitCode::SUCCESS);
        assert_eq!(train(&split, 1_000, false), ExitCode::SUCCESS);
        assert_eq!(train(&split, 2_000, true), ExitCode::SUCCESS);
        let (a, b) = (tree(&straight), tree(&split));
        let names = |t: &[(String, Vec<u8>)]| t.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
        assert_eq!(names(&a), names(&b));
        for file in [
            "config.toml",
            "metrics.jsonl",
            "curve.csv",
            "curve.svg",
            "checkpoint",
        ] {
            assert!(a.iter().any(|f| f.0.starts_with(file)), "{file} missing");
        }
        let differ: Vec<&String> = a
            .iter()
            .zip(&b)
            .filter(|(x, y)| x.1 != y.1 && x.0 != "summary.json" && !x.0.ends_with("run.json"))
            .map(|(x, _)| &x.0)
            .collect();
        assert!(differ.is_empty(), "the resumed run differs in {differ:?}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
