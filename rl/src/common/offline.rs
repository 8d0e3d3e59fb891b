//! What an offline learner reads (algorithms.md §15, "Baselines"): one choice shared by BC,
//! CQL and IQL, so each algorithm file is written once and its three delayed versions differ
//! only in their input.
//!
//! | input | trains on | acts on, in the delayed env |
//! |---|---|---|
//! | `State` (`bc`, `cql`, `iql`) | the true s_k | the newest state that arrived, s_{t−Δ} (the naive deployment) |
//! | `Augmented` (`aug-*`) | x_k = (s_{k−Δ}, a_{k−Δ..k−1}) from dataset windows | the view x_t |
//! | `Belief` (`belief-*`) | ŝ_k = b(x_k), a frozen pretrained belief | ŝ_t = b(x_t) |
//!
//! States (and the state part of x) are normalised by the dataset's per-dimension mean and
//! std (CORL's `normalize`); the normaliser is saved with the learner.

use std::path::Path;

use autograd::Tensor;
use envs::AgentView;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::belief::{Belief, view_input};
use crate::replay::{Batch, Columns};
use crate::trainer::EnvDims;

/// Which input (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputKind {
    /// The true state s_k to train on, the newest arrived state s_{t−Δ} to act on (`bc`, `cql`,
    /// `iql`).
    State,
    /// The augmented state x = (s_{k−Δ}, a_{k−Δ..k−1}), from dataset windows and the view
    /// (`aug-*`).
    Augmented,
    /// A frozen pretrained belief's forecast ŝ = b(x) (`belief-*`).
    Belief,
}

impl InputKind {
    /// The registry name's prefix: `aug-cql`, `belief-cql`.
    pub fn prefix(self) -> &'static str {
        match self {
            InputKind::State => "",
            InputKind::Augmented => "aug-",
            InputKind::Belief => "belief-",
        }
    }
}

/// Per-dimension state statistics: inputs see (s − mean) / std.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateNorm {
    /// Per-dimension mean of the dataset's states, length |S| (zeros with `normalize_states` off).
    pub mean: Vec<f32>,
    /// Per-dimension std of the dataset's states, length |S| (ones with `normalize_states` off).
    pub std: Vec<f32>,
}

impl StateNorm {
    fn apply_in_place(&self, s: &mut [f32]) {
        for ((v, m), d) in s.iter_mut().zip(&self.mean).zip(&self.std) {
            *v = (*v - m) / d;
        }
    }
}

/// An offline learner's input: its kind, the normaliser and (Belief) the frozen belief.
#[derive(Clone, Debug)]
pub struct Input {
    /// Which of the three inputs the learner reads.
    pub kind: InputKind,
    /// The dataset's state statistics, applied to the state part of every input.
    pub norm: StateNorm,
    /// The frozen belief b; `Some` exactly for [`InputKind::Belief`].
    pub belief: Option<Belief>,
    state_dim: usize,
    view_dim: usize,
}

impl Input {
    /// `belief` is required for (and only taken by) `InputKind::Belief`.
    pub fn new(
        kind: InputKind,
        dims: &EnvDims,
        norm: StateNorm,
        belief: Option<Belief>,
    ) -> Result<Self, RlError> {
        if (kind == InputKind::Belief) != belief.is_some() {
            return Err(RlError::config(
                "agent.belief: a belief-* learner needs a belief, the others take none",
            ));
        }
        Ok(Input {
            kind,
            norm,
            belief,
            state_dim: dims.state_dim,
            view_dim: dims.view_dim,
        })
    }

    /// The width of what the networks read.
    pub fn dim(&self) -> usize {
        match self.kind {
            InputKind::State | InputKind::Belief => self.state_dim,
            InputKind::Augmented => self.view_dim,
        }
    }

    /// The replay columns the input comes from.
    pub fn columns(&self) -> Columns {
        match self.kind {
            InputKind::State => Columns {
                state: true,
                ..Columns::default()
            },
            InputKind::Augmented => Columns {
                view: true,
                ..Columns::default()
            },
            InputKind::Belief => Columns {
                features: Some(self.state_dim),
                ..Columns::default()
            },
        }
    }

    /// Normalises the state part (the first |S| values) of every row of `t` `[B, d]`.
    fn normalise(&self, t: &Tensor) -> Tensor {
        let d = t.dims()[1];
        let mut v = t.data().to_vec();
        for row in v.chunks_exact_mut(d) {
            self.norm.apply_in_place(&mut row[..self.state_dim]);
        }
        Tensor::from_vec([t.dims()[0], d], v)
    }

    /// The inputs at a batch's samples and at their bootstrap decisions, normalised.
    pub fn batch(&self, batch: &Batch) -> (Tensor, Tensor) {
        let (x, x_next) = match self.kind {
            InputKind::State => (batch.state(), batch.next_state()),
            InputKind::Augmented => (batch.view(), batch.next_view()),
            InputKind::Belief => (batch.features(), batch.next_features()),
        };
        (self.normalise(x), self.normalise(x_next))
    }

    /// The input at one decision of the delayed agent, from its view alone.
    pub fn act_input(&self, view: &AgentView) -> Vec<f32> {
        let mut x = match self.kind {
            // the freshest state that has arrived (under i.i.d. staleness s_{t−Δ_t})
            InputKind::State => view_input(view, 0).0.to_vec(),
            InputKind::Augmented => view.augmented(),
            InputKind::Belief => self.belief.as_ref().expect("checked").current_state(view),
        };
        self.norm.apply_in_place(&mut x[..self.state_dim]);
        x
    }

    /// The features the replay stores per decision (Belief: ŝ = b(x), unnormalised).
    pub fn features(&self, views: &[AgentView]) -> Vec<Vec<f32>> {
        match &self.belief {
            Some(b) => b.current_states(views),
            None => vec![Vec::new(); views.len()],
        }
    }

    /// Writes the normaliser (and the frozen belief) into `dir`.
    pub fn save(&self, dir: &Path) -> Result<(), RlError> {
        crate::checkpoint::save_json(&self.norm, &dir.join("state_norm.json"))?;
        match &self.belief {
            Some(b) => b.save(&dir.join("belief.safetensors"), &[]),
            None => Ok(()),
        }
    }

    /// Reads what `save` wrote, checking the sizes.
    pub fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        let path = dir.join("state_norm.json");
        let norm: StateNorm = crate::checkpoint::load_json(&path)?;
        if norm.mean.len() != self.state_dim || norm.std.len() != self.state_dim {
            return Err(RlError::Checkpoint {
                path: path.display().to_string(),
                message: format!(
                    "a normaliser of size {}, the env's states have {}",
                    norm.mean.len(),
                    self.state_dim
                ),
            });
        }
        self.norm = norm;
        if self.belief.is_some() {
            self.belief = Some(Belief::load(&dir.join("belief.safetensors"))?);
        }
        Ok(())
    }
}

/// The typed round trip of an offline algorithm's tables: `[trainer]` is the offline loop's
/// (`OfflineConfig`), `[agent]` the algorithm's `C`, plus — with `BELIEF` — `belief`, the
/// path of the frozen belief model (`delayrl belief train`).
pub fn resolve<C, const BELIEF: bool>(
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<(toml::Table, toml::Table), RlError>
where
    C: serde::de::DeserializeOwned + Serialize + crate::registry::Validate,
{
    let mut own = agent.clone();
    let belief = match own.remove("belief") {
        None => None,
        Some(toml::Value::String(p)) if BELIEF => Some(p),
        Some(other) if BELIEF => {
            return Err(RlError::config(format!(
                "agent.belief = {other}: the path of a belief model file (a string)"
            )));
        }
        Some(_) => {
            return Err(RlError::config(
                "agent.belief: only the belief-* learners and dtcorl read a belief",
            ));
        }
    };
    let (trainer, mut agent) =
        crate::registry::resolve_typed::<crate::offline::OfflineConfig, C>(trainer, &own)?;
    if BELIEF {
        agent.insert(
            "belief".into(),
            toml::Value::String(belief.unwrap_or_default()),
        );
    }
    Ok((trainer, agent))
}

/// The frozen belief an agent table names (`agent.belief`), checked against the env and
/// its delay.
pub fn load_belief(
    agent: &toml::Table,
    spec: &envs::EnvSpec,
    dims: &EnvDims,
    algo: &str,
) -> Result<Belief, RlError> {
    let path = match agent.get("belief") {
        Some(toml::Value::String(p)) if !p.is_empty() => p.clone(),
        _ => {
            return Err(RlError::config(format!(
                "agent.belief: {algo} needs a trained belief (`delayrl belief train --dataset FILE`); set agent.belief = \"FILE\""
            )));
        }
    };
    if !Path::new(&path).is_file() {
        return Err(RlError::config(format!(
            "agent.belief = {path}: no such file (train one with `delayrl belief train`)"
        )));
    }
    let belief = Belief::load(Path::new(&path))?;
    let act_dim = match &dims.space {
        envs::Space::Box { low, .. } => low.len(),
        envs::Space::Discrete(n) => *n,
    };
    belief.check_fits(
        dims.state_dim,
        act_dim,
        spec.delay.obs_delay,
        &format!("agent.belief = {path}"),
    )?;
    Ok(belief)
}

/// The registry `build` of an offline learner with input `kind`: the offline loop around
/// the learner `make` builds from the env's sizes, its config and its input.
pub fn build<C, F>(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
    kind: InputKind,
    algo: &str,
    make: F,
) -> Result<Box<dyn crate::learner::Learner>, RlError>
where
    C: serde::de::DeserializeOwned,
    F: FnOnce(
        &EnvDims,
        C,
        Input,
        &crate::offline::OfflineConfig,
    ) -> Result<crate::trainer::OffPolicyLearnerBox, RlError>,
{
    let mut own = agent.clone();
    let belief = match kind {
        InputKind::Belief => Some(load_belief(
            agent,
            spec,
            &crate::trainer::agent_dims(spec)?,
            algo,
        )?),
        _ => None,
    };
    own.remove("belief");
    crate::offline::build(spec, trainer, &own, |dims, c: C, data, cfg| {
        let norm = StateNorm {
            mean: data.state_mean.clone(),
            std: data.state_std.clone(),
        };
        make(dims, c, Input::new(kind, dims, norm, belief)?, cfg)
    })
}

/// Registers an offline learner's input variants (the module docs' table): one `Algorithm`
/// static each, built by `$make(dims, config, input, offline config)` inside the offline loop.
///
/// ```text
/// offline_family! { CqlConfig, |dims, c: CqlConfig, input, cfg| Ok(Box::new(Cql::new(..)?));
///     CQL: State, "cql", "paper", "summary";
///     AUG_CQL: Augmented, "aug-cql", "paper", "summary"; }
/// ```
#[macro_export]
macro_rules! offline_family {
    ($config:ty, $make:expr; $($stat:ident: $kind:ident, $name:literal, $paper:literal, $summary:literal;)*) => {
        $(
            #[doc = concat!("The registry entry `", $name, "` (", $paper, "): ", $summary, ".")]
            pub static $stat: $crate::registry::Algorithm = $crate::registry::Algorithm {
                name: $name,
                paper: $paper,
                summary: $summary,
                actions: $crate::registry::Actions::Continuous,
                delays: $crate::registry::CONSTANT_DELAYS,
                envs: &[],
                resolve: $crate::common::offline::resolve::<
                    $config,
                    {
                        matches!(
                            $crate::common::offline::InputKind::$kind,
                            $crate::common::offline::InputKind::Belief
                        )
                    },
                >,
                build: {
                    fn build(
                        s: &envs::EnvSpec,
                        t: &toml::Table,
                        a: &toml::Table,
                    ) -> Result<Box<dyn $crate::learner::Learner>, $crate::RlError> {
                        $crate::common::offline::build(
                            s,
                            t,
                            a,
                            $crate::common::offline::InputKind::$kind,
                            $name,
                            $make,
                        )
                    }
                    build
                },
            };
        )*
    };
}
