//! Beliefs over the unseen states of a delayed agent: models that map what the agent knows
//! at decision t — the last state that arrived, s_{t−Δ}, and the actions sent since,
//! a_{t−Δ}, …, a_{t−1} — to forecasts ŝ_{t−Δ+1}, …, ŝ_t of the states it has not seen
//! (algorithms.md §14, §16).
//!
//! Two forecasters, the comparison DFBT is about:
//! - [`direct::DirectForecaster`] (DFBT, §14): a causal transformer that outputs all Δ
//!   forecasts in **one** pass, each from the observed state and the actions up to it;
//! - [`recursive::RecursiveForecaster`] (D-SAC's model, §16): a one-step latent model
//!   ẑ_{i+1} = f(ẑ_i, a_i) trained on single transitions and unrolled Δ times, so its
//!   errors compound.
//!
//! Both encode states with the same bias-free autoencoder and work on states normalised by
//! the training dataset's per-dimension mean and std (stored in the model file). Both are
//! causal: the forecast at position i reads the actions a_{t−Δ}..a_{t−Δ+i} only, so one
//! model serves every delay up to its Δ — which is how i.i.d. staleness U(1, k) and the
//! masked start (fewer than Δ real actions) are served: [`Belief::current_state`] forecasts
//! from the freshest state the view holds, over exactly the real actions after it.
//!
//! **Firewall.** DFBT's reference tokens also carry the rewards r_{t−Δ+i}; under an
//! observation delay those travel with s_{t−Δ+i+1} and have not arrived at decision t, so
//! our tokens carry no rewards (algorithms.md §0.2: acting uses the view only).
//!
//! Training (`train`) is offline, on windows of a dataset that never cross an episode
//! (`Dataset::window_starts`): the direct model on the masked MSE of all Δ forecasts, the
//! recursive one on one-step pairs plus reconstruction. Held-out episodes measure the
//! forecast error per horizon, beside two model-free references: zero-order hold (ŝ = s_{t−Δ})
//! and constant-velocity extrapolation. Models are saved as `.safetensors` with their config
//! and normaliser in the metadata.

pub mod direct;
pub mod gru;
pub mod recursive;

use std::path::Path;

use autograd::{Float, Graph, Param, Tensor, Var};
use envs::AgentView;
use nn::{AdamConfig, Module, Optimizer, TensorFile};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::dataset::Dataset;
pub use direct::DirectForecaster;
pub use gru::GruForecaster;
pub use recursive::RecursiveForecaster;

/// Which forecaster.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeliefKind {
    /// DFBT's direct transformer (§14).
    Transformer,
    /// D-SAC's recursive one-step latent model (§16).
    Recursive,
    /// A GRU over the actions from the observed state's latent, trained unrolled (DT-CORL's
    /// GRU baseline).
    Gru,
}

impl BeliefKind {
    /// The kind's TOML name: `"transformer"`, `"recursive"` or `"gru"`.
    pub fn name(self) -> &'static str {
        match self {
            BeliefKind::Transformer => "transformer",
            BeliefKind::Recursive => "recursive",
            BeliefKind::Gru => "gru",
        }
    }
}

/// A belief's shape. Defaults: DFBT's published model (§14: latent 256, 10 blocks, 4 heads,
/// width 256, dropout 0.1); the presets and tests use smaller ones and say so.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeliefConfig {
    /// Which forecaster (default: DFBT's transformer).
    pub kind: BeliefKind,
    /// Δ: the longest forecast (the number of tokens).
    pub delay: usize,
    /// |S|, the state size; filled from the dataset when training (`delayrl belief train`).
    pub state_dim: usize,
    /// |A|, the action size (values per action); filled from the dataset when training.
    pub action_dim: usize,
    /// Autoencoder: s → hidden → latent (ReLU, no biases) and back.
    pub ae_hidden: usize,
    /// The autoencoder's latent size; also the GRU's hidden size and the recursive model's state
    /// (default 256).
    pub latent: usize,
    /// Transformer: the token width (default 256; also the width of DFBT's action
    /// embedding).
    pub d_model: usize,
    /// Transformer: the number of pre-LN blocks (default 10).
    pub layers: usize,
    /// Transformer: attention heads per block, dividing `d_model` (default 4).
    pub heads: usize,
    /// Transformer: the feed-forward width inside each block (default 256).
    pub d_ff: usize,
    /// Transformer: the dropout rate in [0, 1) on the tokens and inside the blocks (default 0.1).
    pub dropout: f64,
    /// Recursive model: hidden sizes of f(z, a).
    pub dynamics_hidden: Vec<usize>,
}

impl Default for BeliefConfig {
    fn default() -> Self {
        BeliefConfig {
            kind: BeliefKind::Transformer,
            delay: 128,
            state_dim: 0,
            action_dim: 0,
            ae_hidden: 256,
            latent: 256,
            d_model: 256,
            layers: 10,
            heads: 4,
            d_ff: 256,
            dropout: 0.1,
            dynamics_hidden: vec![256, 256],
        }
    }
}

impl BeliefConfig {
    /// Checks the sizes: Δ in 1..=1024, every size positive, `heads` dividing `d_model`
    /// (transformer), dropout in [0, 1).
    pub fn validate(&self) -> Result<(), RlError> {
        let bad = |k: &str, m: String| Err(RlError::config(format!("belief.{k}: {m}")));
        if !(1..=1024).contains(&self.delay) {
            return bad("delay", format!("{} is not in 1..=1024", self.delay));
        }
        for (k, v) in [
            ("state_dim", self.state_dim),
            ("action_dim", self.action_dim),
            ("ae_hidden", self.ae_hidden),
            ("latent", self.latent),
            ("d_model", self.d_model),
            ("heads", self.heads),
            ("d_ff", self.d_ff),
        ] {
            if v == 0 {
                return bad(k, "must be positive".into());
            }
        }
        if self.kind == BeliefKind::Transformer {
            if self.layers == 0 {
                return bad("layers", "must be positive".into());
            }
            if !self.d_model.is_multiple_of(self.heads) {
                return bad(
                    "heads",
                    format!("{} does not divide d_model {}", self.heads, self.d_model),
                );
            }
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout", format!("{} is not in [0, 1)", self.dropout));
        }
        Ok(())
    }
}

/// Per-dimension state statistics of the training data: the model sees (s − mean) / std.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normaliser {
    /// Per-dimension mean of the training states, length |S|.
    pub mean: Vec<f32>,
    /// Per-dimension std of the training states, length |S|, every value positive.
    pub std: Vec<f32>,
}

impl Normaliser {
    /// The normaliser that changes nothing (mean 0, std 1) for states of size `dim`.
    pub fn identity(dim: usize) -> Self {
        Normaliser {
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
        }
    }
    /// Appends (s − mean) / std of `s` to `out`.
    pub fn apply(&self, s: &[f32], out: &mut Vec<f32>) {
        out.extend(
            s.iter()
                .zip(&self.mean)
                .zip(&self.std)
                .map(|((v, m), d)| (v - m) / d),
        );
    }
    /// The state (z · std + mean) of normalised values `z`.
    pub fn invert(&self, z: &[f32]) -> Vec<f32> {
        z.iter()
            .zip(&self.mean)
            .zip(&self.std)
            .map(|((v, m), d)| v * d + m)
            .collect()
    }
}

/// One of the three forecasters (a `Module` either way).
#[derive(Clone, Debug)]
pub enum Forecaster<T: Float = f32> {
    /// DFBT's direct transformer ([`BeliefKind::Transformer`]).
    Direct(Box<DirectForecaster<T>>),
    /// D-SAC's recursive one-step model ([`BeliefKind::Recursive`]).
    Recursive(Box<RecursiveForecaster<T>>),
    /// The GRU baseline ([`BeliefKind::Gru`]).
    Gru(Box<GruForecaster<T>>),
}

impl<T: Float> Module<T> for Forecaster<T> {
    fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s Param<T>)) {
        match self {
            Forecaster::Direct(m) => m.visit(f),
            Forecaster::Recursive(m) => m.visit(f),
            Forecaster::Gru(m) => m.visit(f),
        }
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param<T>)) {
        match self {
            Forecaster::Direct(m) => m.visit_mut(f),
            Forecaster::Recursive(m) => m.visit_mut(f),
            Forecaster::Gru(m) => m.visit_mut(f),
        }
    }
    fn visit_named<'s>(&'s self, prefix: &str, f: &mut dyn FnMut(&str, &'s Param<T>)) {
        match self {
            Forecaster::Direct(m) => m.visit_named(prefix, f),
            Forecaster::Recursive(m) => m.visit_named(prefix, f),
            Forecaster::Gru(m) => m.visit_named(prefix, f),
        }
    }
}

impl<T: Float> Forecaster<T> {
    /// A freshly initialised forecaster of `cfg.kind` and `cfg`'s sizes.
    pub fn new(cfg: &BeliefConfig, rng: &mut impl rand::Rng) -> Self {
        match cfg.kind {
            BeliefKind::Transformer => {
                Forecaster::Direct(Box::new(DirectForecaster::new(cfg, rng)))
            }
            BeliefKind::Recursive => {
                Forecaster::Recursive(Box::new(RecursiveForecaster::new(cfg, rng)))
            }
            BeliefKind::Gru => Forecaster::Gru(Box::new(GruForecaster::new(cfg, rng))),
        }
    }
    /// Normalised forecasts `[B, T, |S|]` from normalised states `s0` `[B, |S|]` and actions
    /// `[B, T, |A|]`, T ≤ Δ; position i depends on a_0..a_i only.
    pub fn forecast<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        s0: Var,
        actions: Var,
        train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        match self {
            Forecaster::Direct(m) => m.forecast(g, s0, actions, train_rng),
            Forecaster::Recursive(m) => m.forecast(g, s0, actions),
            Forecaster::Gru(m) => m.forecast(g, s0, actions),
        }
    }
    /// The training loss on a batch of windows: the direct model's masked MSE over all
    /// positions (eq. of §14); the recursive model's one-step MSE plus its autoencoder's
    /// reconstruction (§16: trained on single transitions); the GRU's masked MSE like the
    /// direct model's.
    pub fn loss<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        batch: &Windows<T>,
        train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        match self {
            Forecaster::Direct(m) => {
                let (s0, a) = (
                    g.constant(batch.s0.clone()),
                    g.constant(batch.actions.clone()),
                );
                let pred = m.forecast(g, s0, a, train_rng);
                masked_mse(g, pred, &batch.targets, &batch.mask)
            }
            Forecaster::Recursive(m) => m.one_step_loss(g, batch),
            Forecaster::Gru(m) => {
                let (s0, a) = (
                    g.constant(batch.s0.clone()),
                    g.constant(batch.actions.clone()),
                );
                let pred = m.forecast(g, s0, a);
                masked_mse(g, pred, &batch.targets, &batch.mask)
            }
        }
    }
}

/// Σ mask (ŝ − s)² / Σ mask: the mean squared error over the valid positions and every
/// state dimension (`mask` `[B, T, |S|]` of 0/1).
pub fn masked_mse<T: Float>(
    g: &mut Graph<'_, T>,
    pred: Var,
    targets: &Tensor<T>,
    mask: &Tensor<T>,
) -> Var {
    let count = mask.data().iter().map(|m| m.to_f64()).sum::<f64>().max(1.0);
    let y = g.constant(targets.clone());
    let m = g.constant(mask.clone());
    let d = g.sub(pred, y);
    let d2 = g.square(d);
    let masked = g.mul(d2, m);
    let total = g.sum(masked);
    g.mul_scalar(total, T::from_f64(1.0 / count))
}

/// A batch of dataset windows, normalised: the observed state s_i, the previous state
/// s_{i−1} (s_i itself at an episode start; constant-velocity's input), the actions
/// a_i..a_{i+Δ−1} (zeros past the window's end), the targets s_{i+1}..s_{i+Δ}, and the mask
/// of valid positions (broadcast over the state dimensions).
#[derive(Clone, Debug)]
pub struct Windows<T: Float = f32> {
    /// The normalised observed states s_i, `[B, |S|]`.
    pub s0: Tensor<T>,
    /// The normalised previous states s_{i−1}, `[B, |S|]` (s_i at an episode start).
    pub prev: Tensor<T>,
    /// The actions a_i..a_{i+Δ−1}, `[B, Δ, |A|]`, zeros past the window's end (not normalised).
    pub actions: Tensor<T>,
    /// The normalised targets s_{i+1}..s_{i+Δ}, `[B, Δ, |S|]`.
    pub targets: Tensor<T>,
    /// 1 at the valid positions and 0 past the window's end, `[B, Δ, |S|]`.
    pub mask: Tensor<T>,
    /// Valid positions per window.
    pub lengths: Vec<usize>,
}

/// Windows of `data` starting at `starts`, `delay` positions each: a window is cut where
/// its episode ends (the mask).
pub fn windows<T: Float>(
    data: &Dataset,
    norm: &Normaliser,
    starts: &[usize],
    delay: usize,
) -> Windows<T> {
    let (b, sd, ad) = (starts.len(), data.obs_dim, data.act_dim);
    let mut s0 = Vec::with_capacity(b * sd);
    let mut prev = Vec::with_capacity(b * sd);
    let mut actions = vec![0.0f32; b * delay * ad];
    let mut targets = vec![0.0f32; b * delay * sd];
    let mut mask = vec![0.0f32; b * delay * sd];
    let mut lengths = Vec::with_capacity(b);
    let mut scratch = Vec::with_capacity(sd);
    for (w, &i) in starts.iter().enumerate() {
        norm.apply(data.observation(i), &mut s0);
        let p = if data.episode_starts[i] { i } else { i - 1 };
        norm.apply(data.observation(p), &mut prev);
        let mut m = 0;
        while m < delay {
            let row = i + m;
            let a = data.action(row);
            actions[(w * delay + m) * ad..(w * delay + m + 1) * ad].copy_from_slice(a);
            scratch.clear();
            norm.apply(data.next_observation(row), &mut scratch);
            let at = (w * delay + m) * sd;
            targets[at..at + sd].copy_from_slice(&scratch);
            mask[at..at + sd].iter_mut().for_each(|v| *v = 1.0);
            m += 1;
            let ends = data.terminals[row] || data.timeouts[row];
            if ends || row + 1 >= data.len() || data.episode_starts[row + 1] {
                break;
            }
        }
        lengths.push(m);
    }
    let cast = |v: Vec<f32>| v.into_iter().map(|x| T::from_f64(x as f64)).collect();
    Windows {
        s0: Tensor::from_vec([b, sd], cast(s0)),
        prev: Tensor::from_vec([b, sd], cast(prev)),
        actions: Tensor::from_vec([b, delay, ad], cast(actions)),
        targets: Tensor::from_vec([b, delay, sd], cast(targets)),
        mask: Tensor::from_vec([b, delay, sd], cast(mask)),
        lengths,
    }
}

/// What a view holds for a forecast: the freshest state that arrived and the real actions
/// sent after it (`action_dim` values each) — under i.i.d. staleness s_{t−Δ_t} and the last
/// Δ_t actions, under the masked start the actions that are not padding.
pub fn view_input(view: &AgentView, action_dim: usize) -> (&[f32], &[f32]) {
    let all = &view.actions;
    match &view.fresh {
        Some((d, s)) => (s, &all[all.len() - d * action_dim..]),
        None => {
            let real = view.mask.iter().filter(|&&m| m).count();
            (&view.observed, &all[all.len() - real * action_dim..])
        }
    }
}

/// A trained belief: its config, the dataset's normaliser and the forecaster.
#[derive(Clone, Debug)]
pub struct Belief {
    /// The model's shape (its `delay` Δ is the longest forecast it makes).
    pub cfg: BeliefConfig,
    /// The training dataset's state statistics: the model reads and predicts normalised states.
    pub norm: Normaliser,
    /// The network from (s_{t−Δ}, actions in flight) to the forecasts, in normalised units.
    pub model: Forecaster,
}

/// The format tag of a belief file's metadata.
pub const BELIEF_FORMAT: &str = "delayrl-belief";

impl Belief {
    /// A freshly initialised belief of `cfg`'s shape seeded by `seed`; errors when `cfg` is out of
    /// range ([`BeliefConfig::validate`]).
    pub fn new(cfg: BeliefConfig, norm: Normaliser, seed: u64) -> Result<Self, RlError> {
        cfg.validate()?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        Ok(Belief {
            model: Forecaster::new(&cfg, &mut rng),
            cfg,
            norm,
        })
    }

    /// ŝ_t: the forecast of the current state from the view alone (the view's own state
    /// when no action is in flight).
    pub fn current_state(&self, view: &AgentView) -> Vec<f32> {
        let (s, actions) = view_input(view, self.cfg.action_dim);
        let t = actions.len() / self.cfg.action_dim;
        if t == 0 {
            return s.to_vec();
        }
        assert!(
            t <= self.cfg.delay,
            "belief: {t} actions in flight, the model forecasts at most {}",
            self.cfg.delay
        );
        let mut s0 = Vec::with_capacity(s.len());
        self.norm.apply(s, &mut s0);
        let mut g = Graph::inference();
        let s0 = g.constant(Tensor::from_vec([1, s.len()], s0));
        let a = g.constant(Tensor::from_vec(
            [1, t, self.cfg.action_dim],
            actions.to_vec(),
        ));
        let pred = self.model.forecast(&mut g, s0, a, None);
        let last = g.narrow(pred, 1, t - 1, 1);
        let z: Vec<f32> = g.data(last).to_vec();
        self.norm.invert(&z)
    }

    /// `current_state` of many views, batched (chunks of 512). The model is causal, so
    /// each view's real actions are padded with zeros to the longest count in its chunk and
    /// its forecast is read at its own last position: what the padding adds cannot reach it.
    pub fn current_states(&self, views: &[AgentView]) -> Vec<Vec<f32>> {
        let (sd, ad) = (self.cfg.state_dim, self.cfg.action_dim);
        let mut out = Vec::with_capacity(views.len());
        for chunk in views.chunks(512) {
            let inputs: Vec<(&[f32], &[f32])> = chunk.iter().map(|v| view_input(v, ad)).collect();
            let t_max = inputs.iter().map(|(_, a)| a.len() / ad).max().unwrap_or(0);
            assert!(
                t_max <= self.cfg.delay,
                "belief: {t_max} actions in flight, the model forecasts at most {}",
                self.cfg.delay
            );
            if t_max == 0 {
                out.extend(inputs.iter().map(|(s, _)| s.to_vec()));
                continue;
            }
            let b = chunk.len();
            let mut s0 = Vec::with_capacity(b * sd);
            let mut actions = vec![0.0f32; b * t_max * ad];
            for (i, (s, a)) in inputs.iter().enumerate() {
                self.norm.apply(s, &mut s0);
                actions[i * t_max * ad..i * t_max * ad + a.len()].copy_from_slice(a);
            }
            let mut g = Graph::inference();
            let s0 = g.constant(Tensor::from_vec([b, sd], s0));
            let a = g.constant(Tensor::from_vec([b, t_max, ad], actions));
            let pred = self.model.forecast(&mut g, s0, a, None);
            let p = g.data(pred);
            for (i, (s, a)) in inputs.iter().enumerate() {
                let t = a.len() / ad;
                if t == 0 {
                    out.push(s.to_vec());
                } else {
                    let at = (i * t_max + t - 1) * sd;
                    out.push(self.norm.invert(&p[at..at + sd]));
                }
            }
        }
        out
    }

    /// Normalised forecasts of a batch of windows (evaluation mode).
    pub fn forecast_windows(&self, w: &Windows) -> Tensor {
        let mut g = Graph::inference();
        let (s0, a) = (g.constant_ref(&w.s0), g.constant_ref(&w.actions));
        let pred = self.model.forecast(&mut g, s0, a, None);
        g.value(pred).to_tensor()
    }

    /// Saves the model, its config and normaliser as `.safetensors` (atomic).
    pub fn save(&self, path: &Path, extra: &[(&str, String)]) -> Result<(), RlError> {
        let mut meta = vec![
            ("belief_format", BELIEF_FORMAT.to_string()),
            (
                "belief_config",
                serde_json::to_string(&self.cfg).expect("config serialises"),
            ),
            (
                "normaliser",
                serde_json::to_string(&self.norm).expect("normaliser serialises"),
            ),
        ];
        meta.extend(extra.iter().map(|(k, v)| (*k, v.clone())));
        nn::save_module_safetensors(&self.model, path, &meta)?;
        Ok(())
    }

    /// Loads a belief file: its metadata builds the model, then every parameter is checked
    /// by name and shape. A file of another kind, or not a belief, is a one-line error.
    pub fn load(path: &Path) -> Result<Belief, RlError> {
        let p = path.display().to_string();
        let file = TensorFile::load(path)?;
        let bad = |m: String| RlError::config(format!("belief {p}: {m}"));
        if file.meta("belief_format") != Some(BELIEF_FORMAT) {
            return Err(bad(
                "not a belief model (train one with `delayrl belief train`)".into(),
            ));
        }
        let cfg: BeliefConfig = serde_json::from_str(file.meta("belief_config").unwrap_or(""))
            .map_err(|e| bad(format!("belief_config: {e}")))?;
        cfg.validate().map_err(|e| bad(e.to_string()))?;
        let norm: Normaliser = serde_json::from_str(file.meta("normaliser").unwrap_or(""))
            .map_err(|e| bad(format!("normaliser: {e}")))?;
        if norm.mean.len() != cfg.state_dim
            || norm.std.len() != cfg.state_dim
            || !norm.std.iter().all(|s| s.is_finite() && *s > 0.0)
            || !norm.mean.iter().all(|m| m.is_finite())
        {
            return Err(bad(format!(
                "the normaliser does not fit |S| = {} (or holds a non-positive std)",
                cfg.state_dim
            )));
        }
        let mut b = Belief::new(cfg, norm, 0)?;
        nn::load_module_from(&mut b.model, &file, &p)?;
        Ok(b)
    }

    /// Checks that the belief fits an env's state and action sizes and the delay it will
    /// forecast over.
    pub fn check_fits(
        &self,
        state_dim: usize,
        action_dim: usize,
        delay: usize,
        what: &str,
    ) -> Result<(), RlError> {
        let c = &self.cfg;
        if (c.state_dim, c.action_dim) != (state_dim, action_dim) {
            return Err(RlError::config(format!(
                "{what}: the belief is for |S| = {}, |A| = {}; the env has |S| = {state_dim}, |A| = {action_dim}",
                c.state_dim, c.action_dim
            )));
        }
        if delay > c.delay {
            return Err(RlError::config(format!(
                "{what}: the belief forecasts at most {} steps, the env's delay is {delay}",
                c.delay
            )));
        }
        Ok(())
    }
}

/// Belief training settings (§14: AdamW 1e-4, weight decay 1e-4, batch 256).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Gradient steps (an epoch of a 1M-transition dataset at batch 256 is ~3,900).
    pub steps: usize,
    /// Windows per gradient step (default 256).
    pub batch_size: usize,
    /// AdamW's learning rate (default 1e-4).
    pub lr: f64,
    /// AdamW's decoupled weight decay (default 1e-4).
    pub weight_decay: f64,
    /// Held-out error every this many steps.
    pub eval_every: usize,
    /// Every this-th episode of the dataset is held out.
    pub holdout_every: usize,
    /// Held-out windows evaluated (a fixed sample).
    pub eval_windows: usize,
    /// Seeds the initialisation, the batches, dropout and the held-out sample (default 0).
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            steps: 20_000,
            batch_size: 256,
            lr: 1e-4,
            weight_decay: 1e-4,
            eval_every: 1_000,
            holdout_every: 10,
            eval_windows: 2_000,
            seed: 0,
        }
    }
}

/// Forecast error on held-out windows: the MSE (normalised units) per horizon 1..Δ and
/// overall, of the model and of the two model-free references.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForecastError {
    /// The training step the error was measured at.
    pub step: usize,
    /// The model's MSE over every valid position and horizon.
    pub model: f64,
    /// The MSE of zero-order hold, ŝ_{i+h} = s_i.
    pub zero_order_hold: f64,
    /// The MSE of constant-velocity extrapolation, ŝ_{i+h} = s_i + h (s_i − s_{i−1}).
    pub constant_velocity: f64,
    /// The model's MSE at each horizon h = 1..Δ (entry h − 1).
    pub model_by_horizon: Vec<f64>,
}

/// Splits `data`'s window starts into training and held-out ones by episode.
pub fn split(data: &Dataset, holdout_every: usize) -> (Vec<usize>, Vec<usize>) {
    let episodes = data.episodes();
    let mut train = Vec::new();
    let mut held = Vec::new();
    for (k, ep) in episodes.iter().enumerate() {
        // every start of a window of ≥ 1 row (windows are cut at the episode's end)
        let dst = if holdout_every > 0 && k % holdout_every == holdout_every - 1 {
            &mut held
        } else {
            &mut train
        };
        dst.extend(ep.clone());
    }
    (train, held)
}

/// The masked per-horizon MSE of forecasts `pred` against the windows' targets.
fn horizon_errors(pred: &Tensor, w: &Windows, delay: usize, sd: usize) -> (f64, Vec<f64>) {
    let (mut sum, mut count) = (vec![0.0f64; delay], vec![0usize; delay]);
    let (p, y, m) = (pred.data(), w.targets.data(), w.mask.data());
    for k in 0..p.len() {
        if m[k] > 0.0 {
            let h = (k / sd) % delay;
            sum[h] += ((p[k] - y[k]) as f64).powi(2);
            count[h] += 1;
        }
    }
    let total = sum.iter().sum::<f64>() / count.iter().sum::<usize>().max(1) as f64;
    let by = sum
        .iter()
        .zip(&count)
        .map(|(s, &c)| s / c.max(1) as f64)
        .collect();
    (total, by)
}

/// Model-free forecasts of the windows: zero-order hold, or constant velocity
/// ŝ_{i+h} = s_i + h (s_i − s_{i−1}).
fn reference_forecast(w: &Windows, delay: usize, sd: usize, velocity: bool) -> Tensor {
    let b = w.lengths.len();
    let (s0, prev) = (w.s0.data(), w.prev.data());
    Tensor::from_fn([b, delay, sd], |k| {
        let (i, h, j) = (k / (delay * sd), (k / sd) % delay, k % sd);
        let (s, p) = (s0[i * sd + j], prev[i * sd + j]);
        if velocity {
            s + (h + 1) as f32 * (s - p)
        } else {
            s
        }
    })
}

/// Held-out forecast error of `belief` (and the references) on windows `w`.
pub fn forecast_error(belief: &Belief, w: &Windows, step: usize) -> ForecastError {
    let (delay, sd) = (belief.cfg.delay, belief.cfg.state_dim);
    let (model, model_by_horizon) = horizon_errors(&belief.forecast_windows(w), w, delay, sd);
    ForecastError {
        step,
        model,
        zero_order_hold: horizon_errors(&reference_forecast(w, delay, sd, false), w, delay, sd).0,
        constant_velocity: horizon_errors(&reference_forecast(w, delay, sd, true), w, delay, sd).0,
        model_by_horizon,
    }
}

/// The fixed held-out windows `train` evaluates on.
pub fn heldout_windows(
    data: &Dataset,
    norm: &Normaliser,
    delay: usize,
    cfg: &TrainConfig,
) -> Windows {
    let (_, held) = split(data, cfg.holdout_every);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x0004_E1D0_u64);
    let n = cfg.eval_windows.min(held.len());
    let picks: Vec<usize> = (0..n)
        .map(|_| held[rng.random_range(0..held.len())])
        .collect();
    windows(data, norm, &picks, delay)
}

/// Trains `belief` on `data` (its normaliser must be the data's); reports the held-out
/// error every `eval_every` steps (and at the end) to `on_eval`.
pub fn train(
    belief: &mut Belief,
    data: &Dataset,
    cfg: &TrainConfig,
    on_eval: &mut dyn FnMut(&ForecastError),
) -> Result<Vec<ForecastError>, RlError> {
    belief.check_fits(data.obs_dim, data.act_dim, 1, "belief training")?;
    let delay = belief.cfg.delay;
    let (train_starts, held) = split(data, cfg.holdout_every);
    if train_starts.is_empty() || held.is_empty() {
        return Err(RlError::config(format!(
            "belief training: the dataset's {} episodes leave no training or no held-out episode (holdout_every = {})",
            data.episodes().len(),
            cfg.holdout_every
        )));
    }
    let eval = heldout_windows(data, &belief.norm, delay, cfg);
    let mut opt = nn::Adam::new(&belief.model, AdamConfig::adamw(cfg.lr, cfg.weight_decay));
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
    let mut out = Vec::new();
    for step in 1..=cfg.steps {
        let picks: Vec<usize> = (0..cfg.batch_size)
            .map(|_| train_starts[rng.random_range(0..train_starts.len())])
            .collect();
        let batch = windows::<f32>(data, &belief.norm, &picks, delay);
        let grads = {
            let mut g = Graph::new();
            let loss = belief.model.loss(&mut g, &batch, Some(&mut rng));
            g.backward(loss)
        };
        opt.step(&mut belief.model, &grads);
        if step % cfg.eval_every.max(1) == 0 || step == cfg.steps {
            let e = forecast_error(belief, &eval, step);
            on_eval(&e);
            out.push(e);
        }
    }
    Ok(out)
}

/// `delayrl belief train`'s settings file: `[belief]` (a `BeliefConfig`) and `[train]` (a
/// `TrainConfig`), each optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeliefFile {
    /// The belief's shape (`[belief]`; its sizes are overwritten from the dataset).
    pub belief: BeliefConfig,
    /// The training settings (`[train]`).
    pub train: TrainConfig,
}

impl BeliefFile {
    /// Parses a settings file's text; `what` names it in errors.
    pub fn parse(text: &str, what: &str) -> Result<Self, RlError> {
        toml::from_str(text).map_err(|e: toml::de::Error| {
            RlError::config(format!("{what}: {}", e.message().trim()))
        })
    }
}

/// Trains a belief of `file`'s shape on `data` (its sizes filled from the data) and writes
/// it to `out`; `on_eval` sees each held-out evaluation.
pub fn train_file(
    data: &Dataset,
    data_path: &Path,
    mut file: BeliefFile,
    out: &Path,
    on_eval: &mut dyn FnMut(&ForecastError),
) -> Result<(Belief, Vec<ForecastError>), RlError> {
    file.belief.state_dim = data.obs_dim;
    file.belief.action_dim = data.act_dim;
    let (mean, std) = data.observation_stats();
    let mut belief = Belief::new(
        file.belief.clone(),
        Normaliser { mean, std },
        file.train.seed,
    )?;
    let errors = train(&mut belief, data, &file.train, on_eval)?;
    let last = errors.last().expect("at least the final evaluation");
    belief.save(
        out,
        &[
            ("dataset", data_path.display().to_string()),
            ("dataset_env", data.info.env.clone()),
            (
                "train_config",
                serde_json::to_string(&file.train).expect("serialises"),
            ),
            ("heldout_mse", format!("{}", last.model)),
        ],
    )?;
    Ok((belief, errors))
}
