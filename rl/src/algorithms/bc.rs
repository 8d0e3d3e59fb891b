//! Behaviour cloning (CORL's `any_percent_bc`; the Augmented-BC baseline of DT-CORL,
//! algorithms.md §15): a deterministic actor regressed onto the dataset's actions.
//!
//! ```text
//! π(x) = c · tanh(MLP(x)) + b            (the action box's scale c and centre b)
//! L_π  = mean_{b, j} (π(x_b)_j − a_{b,j})²
//! ```
//!
//! x is the learner's input (`common::offline`): the state (`bc`), the augmented state built
//! from dataset windows (`aug-bc`) or a frozen belief's forecast (`belief-bc`).

use std::path::Path;

use autograd::{Float, Graph, Tensor, Var};
use envs::{Action, AgentView};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, Init, Mlp, MlpConfig};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::common::offline::Input;
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::Validate;
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::EnvDims;

/// Behaviour cloning's settings (`[agent]` of `bc`, `aug-bc`, `belief-bc`); defaults: CORL's
/// any_percent_bc.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BcConfig {
    /// Hidden sizes of the actor MLP (default `[256, 256]`).
    pub hidden: Vec<usize>,
    /// Adam's learning rate (default 3e-4).
    pub lr: f64,
    /// Dataset transitions per update (default 256).
    pub batch_size: usize,
    /// Unused by the loss; the replay's n-step discount needs one.
    pub gamma: f64,
}

impl Default for BcConfig {
    /// CORL's any_percent_bc: 256-256, Adam 3e-4, batch 256.
    fn default() -> Self {
        BcConfig {
            hidden: vec![256, 256],
            lr: 3e-4,
            batch_size: 256,
            gamma: 0.99,
        }
    }
}

impl Validate for BcConfig {
    fn validate(&self) -> Result<(), RlError> {
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err(RlError::config("agent.hidden: one or more positive widths"));
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(RlError::config("agent.lr: must be a positive number"));
        }
        if self.batch_size == 0 {
            return Err(RlError::config("agent.batch_size: must be >= 1"));
        }
        Ok(())
    }
}

/// c · tanh(MLP(x)) + b: the deterministic actor on `x` `[B, d]`.
pub fn bc_action<'a, T: Float>(
    g: &mut Graph<'a, T>,
    actor: &'a Mlp<T>,
    scale: &[f64],
    bias: &[f64],
    x: Var,
) -> Var {
    let y = actor.forward(g, x);
    let a = scale.len();
    let c = g.constant(Tensor::from_fn([a], |j| T::from_f64(scale[j])));
    let b = g.constant(Tensor::from_fn([a], |j| T::from_f64(bias[j])));
    let s = g.mul(y, c);
    g.add(s, b)
}

/// L_π = mean (π(x) − a)² over the batch and the action's dimensions.
pub fn bc_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    actor: &'a Mlp<T>,
    scale: &[f64],
    bias: &[f64],
    x: Var,
    actions: Var,
) -> Var {
    let pi = bc_action(g, actor, scale, bias, x);
    let d = g.sub(pi, actions);
    let d2 = g.square(d);
    g.mean(d2)
}

/// The behaviour-cloning learner: the deterministic actor c · tanh(MLP(x)) + b on the offline input
/// x.
pub struct Bc {
    /// The hyper-parameters it was built with.
    pub cfg: BcConfig,
    /// What the actor reads (state, augmented state or belief forecast) and its normaliser.
    pub input: Input,
    /// The MLP x → `hidden` → |A| with ReLU hidden layers and a tanh output, before the scale c and
    /// centre b.
    pub actor: Mlp,
    /// Adam on the actor.
    pub opt: Adam,
    scale: Vec<f64>,
    bias: Vec<f64>,
    last_loss: Option<f32>,
}

impl Bc {
    /// A learner for an env of `dims` (a bounded action box) reading `input`, seeded; errors on an
    /// action space that is not a bounded box.
    pub fn new(dims: &EnvDims, cfg: BcConfig, input: Input, seed: u64) -> Result<Self, RlError> {
        let (low, high) = crate::algorithms::sac::SacConfig::action_box(dims, "bc")?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let sizes: Vec<usize> = std::iter::once(input.dim())
            .chain(cfg.hidden.iter().copied())
            .chain([low.len()])
            .collect();
        let actor: Mlp = MlpConfig::new(&sizes)
            .hidden(Activation::Relu)
            .output(Activation::Tanh)
            .init(Init::TorchDefault)
            .build(&mut rng);
        Ok(Bc {
            opt: Adam::new(&actor, AdamConfig::lr(cfg.lr)),
            scale: low.iter().zip(&high).map(|(l, h)| 0.5 * (h - l)).collect(),
            bias: low.iter().zip(&high).map(|(l, h)| 0.5 * (h + l)).collect(),
            cfg,
            input,
            actor,
            last_loss: None,
        })
    }
}

impl Policy for Bc {
    fn act(&mut self, view: &AgentView, _: Mode, _: Clock, _: &mut Xoshiro256PlusPlus) -> Action {
        let x = self.input.act_input(view);
        let mut g = Graph::inference();
        let xv = g.constant(Tensor::from_vec([1, x.len()], x));
        let a = bc_action(&mut g, &self.actor, &self.scale, &self.bias, xv);
        Action::F32(g.data(a).to_vec())
    }
}

impl OffPolicyLearner for Bc {
    fn columns(&self) -> Columns {
        self.input.columns()
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Continuous {
            dim: self.scale.len(),
        }
    }
    fn gamma(&self) -> f64 {
        self.cfg.gamma
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn features_batch(&mut self, views: &[AgentView]) -> Vec<Vec<f32>> {
        self.input.features(views)
    }
    fn learn(&mut self, batch: &Batch, _: UpdateContext, _: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        let (x, _) = self.input.batch(batch);
        let (grads, loss) = {
            let mut g = Graph::new();
            let (xv, av) = (g.constant(x), g.constant_ref(&batch.actions));
            let loss = bc_loss(&mut g, &self.actor, &self.scale, &self.bias, xv, av);
            let l = g.item(loss);
            (g.backward(loss), l)
        };
        self.opt.step(&mut self.actor, &grads);
        self.last_loss = Some(loss);
        Vec::new()
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        self.last_loss
            .map(|l| vec![("bc_loss", l as f64)])
            .unwrap_or_default()
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "actor", &self.actor)?;
        save_opt(dir, "actor_opt", &self.opt)?;
        self.input.save(dir)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "actor", &mut self.actor)?;
        self.opt = load_opt(dir, "actor_opt", &self.actor)?;
        self.input.load(dir)
    }
}

crate::offline_family! {
    BcConfig,
    |dims, c: BcConfig, input, cfg| {
        Ok(Box::new(Bc::new(dims, c, input, cfg.seed)?))
    };
    BC: State,
        "bc",
        "behaviour cloning, CORL's any-percent BC (offline; algorithms.md §15)",
        "BC from a dataset (--dataset): trains on true states, acts on the newest state that arrived";
    AUG_BC: Augmented,
        "aug-bc",
        "Augmented-BC, the DT-CORL baseline (algorithms.md §15)",
        "BC on augmented states x = (s_{t-Δ}, a_{t-Δ..t-1}) built from dataset windows";
    BELIEF_BC: Belief,
        "belief-bc",
        "BC on a frozen belief's forecast (the Belief-* baselines of DT-CORL, algorithms.md §15)",
        "BC on ŝ_t = b(x_t), a frozen pretrained belief (agent.belief)";
}
