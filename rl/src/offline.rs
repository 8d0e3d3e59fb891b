//! The offline loop (algorithms.md §15, §0.3): gradient steps over a fixed dataset, no env
//! stepping, evaluation in the **delayed** env every `eval_every` gradient steps — the same
//! run-level [`Learner`] as online training, so `run::execute` gives it the same logs,
//! curves, checkpoints and exact resume.
//!
//! The dataset is delay-free (D4RL's layout, `dataset.rs`); the deployment delay comes from
//! the env spec. The loop loads the dataset into the ordinary replay buffer with the
//! deployment's view layout, so a learner declares its columns exactly as online:
//!
//! - `state`: the true s_k (plain BC / CQL / IQL, DT-CORL's real half);
//! - `view`: the augmented state x_k = (s_{k−Δ}, a_{k−Δ}, …, a_{k−1}) built from the
//!   dataset's own windows, with the episode's start actions before its first action
//!   (uniform random for `start=random`, padding for `start=masked`): the Aug-* baselines;
//! - `features`: what the learner computes from the view of each decision (a frozen belief's
//!   ŝ_k: the Belief-* baselines), computed once when the dataset is loaded, for every row
//!   and for the decision after it. Under `stochastic=iid` each decision's staleness Δ_k is
//!   drawn from U{1..k} (a seeded stream), as the deployed agent meets it.
//!
//! Nothing here reads fresher information than the delayed agent at deployment: evaluation
//! acts through `Policy::act` on the delayed env's `AgentView`s.
//!
//! Two things make a run resumable without saving the data: the replay is rebuilt from the
//! dataset file (its CRC-32 is checked against the checkpoint's) with the same seeded start
//! actions and staleness draws, and the loop's sampling RNG is saved.

use std::path::Path;
use std::sync::Arc;

use envs::{AgentView, EnvSpec, Space, StartPolicy, StochasticDelay};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::checkpoint::{load_json, save_json};
use crate::dataset::Dataset;
use crate::learner::{
    Clock, Evaluation, Event, Learner, MetricSums, OffPolicyLearner, Policy, UpdateContext,
    eval_seed, evaluate, report_evaluation,
};
use crate::replay::{Replay, ReplayConfig, Row, ViewLayout};
use crate::trainer::{EnvDims, OffPolicyLearnerBox, agent_dims};

/// The offline loop's settings (`[trainer]` of an offline algorithm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OfflineConfig {
    /// The dataset file (`delayrl dataset make`, or a converted D4RL file).
    pub dataset: String,
    /// Gradient steps (CORL: 1e6).
    pub total_steps: u64,
    /// Evaluate every this many gradient steps (§0.3: 1e4) ...
    pub eval_every: u64,
    /// ... on this many episodes of the delayed env (§0.3: 10).
    pub eval_episodes: usize,
    /// The run's seed (default 1): it draws the data subset, the views' start actions and
    /// staleness, the sampling stream and the evaluation episodes.
    pub seed: u64,
    /// Keep this fraction of the dataset's episodes, a seeded random subset (DT-CORL's
    /// data-availability ablation, Table 4: 0.25, 0.5, 0.75, 1).
    pub data_fraction: f64,
    /// Rewards are multiplied by 1000 / (max − min episode return) before learning
    /// (CORL's IQL on locomotion); evaluations report the env's own rewards.
    pub normalize_reward: bool,
    /// Inputs are states normalised by the dataset's per-dimension mean and std (CORL's
    /// `normalize`); the normaliser travels with the learner's checkpoint.
    pub normalize_states: bool,
    /// The n of n-step returns over the dataset's consecutive transitions (default 1; in 1..=1000).
    pub n_step: usize,
}

impl Default for OfflineConfig {
    fn default() -> Self {
        OfflineConfig {
            dataset: String::new(),
            total_steps: 1_000_000,
            eval_every: 10_000,
            eval_episodes: 10,
            seed: 1,
            data_fraction: 1.0,
            normalize_reward: false,
            normalize_states: true,
            n_step: 1,
        }
    }
}

impl crate::registry::Validate for OfflineConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("trainer.{key}: {why}")));
        if self.total_steps == 0 {
            return bad("total_steps", "must be >= 1");
        }
        if self.eval_every == 0 {
            return bad("eval_every", "must be >= 1");
        }
        if self.eval_episodes == 0 {
            return bad("eval_episodes", "must be >= 1");
        }
        if !(self.data_fraction > 0.0 && self.data_fraction <= 1.0) {
            return bad("data_fraction", "must be in (0, 1]");
        }
        if self.n_step == 0 || self.n_step > 1_000 {
            return bad("n_step", "must be in 1..=1000");
        }
        Ok(())
    }
}

/// The dataset as an offline run uses it: loaded and checked (`Dataset::load`), fitted to
/// the env, cut to `data_fraction` of its episodes, with its rewards scaled.
pub struct OfflineData {
    /// The dataset after fitting, subsetting and reward scaling (what the replay is built from).
    pub data: Dataset,
    /// The file's checksum (a resume checks it).
    pub checksum: u32,
    /// What the learner's rewards were multiplied by.
    pub reward_scale: f64,
    /// Per-dimension mean and std of its states (identity without `normalize_states`).
    pub state_mean: Vec<f32>,
    /// Per-dimension std of its states (ones without `normalize_states`).
    pub state_std: Vec<f32>,
}

impl OfflineData {
    /// Loads `cfg.dataset`, checks it against `spec`'s (delay-free) observation and action
    /// sizes, keeps `data_fraction` of its episodes and applies `normalize_reward` and
    /// `normalize_states`.
    ///
    /// Errors if no dataset is named or the file is missing or invalid, if the env's actions are
    /// discrete, if the sizes differ, or if `normalize_reward` finds all episode returns equal.
    pub fn load(cfg: &OfflineConfig, spec: &EnvSpec) -> Result<Arc<OfflineData>, RlError> {
        if cfg.dataset.is_empty() {
            return Err(RlError::config(
                "trainer.dataset: an offline algorithm needs a dataset (`--dataset FILE`, made by `delayrl dataset make`)",
            ));
        }
        let path = Path::new(&cfg.dataset);
        if !path.is_file() {
            return Err(RlError::config(format!(
                "--dataset {}: no such file",
                cfg.dataset
            )));
        }
        let full = Dataset::load(path)?;
        let inner = spec.build_env()?;
        let act_dim = match inner.action_space() {
            Space::Box { low, .. } => low.len(),
            Space::Discrete(_) => {
                return Err(RlError::config(format!(
                    "--env {}: the offline learners take continuous actions",
                    spec.name
                )));
            }
        };
        full.check_dims(inner.observation_space().dim(), act_dim, &spec.name)
            .map_err(|e| RlError::config(format!("--dataset {}: {e}", cfg.dataset)))?;
        let checksum = full.checksum();
        let mut data = subset(&full, cfg.data_fraction, cfg.seed);
        let reward_scale = if cfg.normalize_reward {
            let r = data.returns();
            let range = r.max - r.min;
            if range <= 0.0 || range.is_nan() {
                return Err(RlError::config(format!(
                    "trainer.normalize_reward: the dataset's episode returns all equal {} (no range to scale by)",
                    r.max
                )));
            }
            1000.0 / range
        } else {
            1.0
        };
        if reward_scale != 1.0 {
            data.rewards
                .iter_mut()
                .for_each(|r| *r = (*r as f64 * reward_scale) as f32);
        }
        let (state_mean, state_std) = if cfg.normalize_states {
            data.observation_stats()
        } else {
            (vec![0.0; data.obs_dim], vec![1.0; data.obs_dim])
        };
        Ok(Arc::new(OfflineData {
            data,
            checksum,
            reward_scale,
            state_mean,
            state_std,
        }))
    }
}

/// A seeded random `fraction` of `data`'s episodes (at least one), kept in their order.
fn subset(data: &Dataset, fraction: f64, seed: u64) -> Dataset {
    if fraction >= 1.0 {
        return data.clone();
    }
    let episodes = data.episodes();
    let keep = ((episodes.len() as f64 * fraction).round() as usize).max(1);
    let mut order: Vec<usize> = (0..episodes.len()).collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x00DA_7AF8_AC71_0000);
    // a partial Fisher–Yates: the first `keep` are a uniform subset
    for i in 0..keep {
        let j = rng.random_range(i..order.len());
        order.swap(i, j);
    }
    let mut chosen = order[..keep].to_vec();
    chosen.sort_unstable();
    let mut out = Dataset::new(data.obs_dim, data.act_dim, data.info.clone());
    out.info.source = format!(
        "{} ({} of {} episodes, seed {seed})",
        data.info.source,
        keep,
        episodes.len()
    );
    for e in chosen {
        for i in episodes[e].clone() {
            out.push(
                data.observation(i),
                data.action(i),
                data.rewards[i],
                data.next_observation(i),
                data.terminals[i],
                data.timeouts[i],
                data.episode_starts[i],
            );
        }
    }
    out
}

/// The deployment's view layout, or why offline training cannot serve it.
fn offline_layout(spec: &EnvSpec, dims: &EnvDims) -> Result<(usize, bool), RlError> {
    if spec.random_delay.is_some() {
        return Err(RlError::config(format!(
            "--env {}: offline training serves constant delays and stochastic=iid, not monotone random delays",
            spec.name
        )));
    }
    let ViewLayout::Constant {
        obs_delay,
        action_delay,
    } = dims.layout
    else {
        unreachable!("no random delay")
    };
    if action_delay > 0 {
        return Err(RlError::config(format!(
            "--env {}: offline training serves observation delays (delay=N, stochastic=iid); action_delay={action_delay} is not supported",
            spec.name
        )));
    }
    if spec.delay.start == StartPolicy::NoOpWarmup && obs_delay > 0 {
        return Err(RlError::config(format!(
            "--env {}: start=noop has no counterpart in a dataset (its episodes act from their first step); use start=random or start=masked",
            spec.name
        )));
    }
    Ok((
        obs_delay,
        spec.delay.stochastic == StochasticDelay::IidStaleness,
    ))
}

/// The views of every decision of one episode of `data` (rows `rows`), and of the decision
/// after its last row: x_j = (s_{max(0, j−Δ)}, a_{j−Δ}, …, a_{j−1}) with `start` before
/// the first action; under i.i.d. staleness also the fresher s_{j−Δ_j}.
fn episode_views(
    data: &Dataset,
    rows: std::ops::Range<usize>,
    delay: usize,
    start: &[f32],
    masked: bool,
    staleness: Option<&mut Xoshiro256PlusPlus>,
) -> Vec<AgentView> {
    let ad = data.act_dim;
    let first = rows.start;
    let len = rows.len();
    // s_j of decision j: the row's state, and after the last row its next state
    let state = |j: usize| -> &[f32] {
        if j < len {
            data.observation(first + j)
        } else {
            data.next_observation(first + len - 1)
        }
    };
    let mut staleness = staleness;
    (0..=len)
        .map(|j| {
            let mut actions = Vec::with_capacity(delay * ad);
            let mut mask = Vec::with_capacity(delay);
            for i in j as isize - delay as isize..j as isize {
                if i < 0 {
                    let p = (i + delay as isize) as usize;
                    actions.extend_from_slice(&start[p * ad..(p + 1) * ad]);
                    mask.push(!masked);
                } else {
                    actions.extend_from_slice(data.action(first + i as usize));
                    mask.push(true);
                }
            }
            let fresh = staleness.as_deref_mut().map(|rng| {
                let d = rng.random_range(1..=delay).min(j);
                (d, state(j - d).to_vec())
            });
            AgentView {
                t: j,
                observed: state(j.saturating_sub(delay)).to_vec(),
                actions,
                mask,
                delay,
                fresh,
                kappa_beta: None,
            }
        })
        .collect()
}

/// The replay of an offline run: every row of the dataset, in its episodes, with the
/// deployment's layout and the learner's columns (features computed by `agent`).
pub fn offline_replay(
    od: &OfflineData,
    spec: &EnvSpec,
    agent: &mut dyn OffPolicyLearner,
    cfg: &OfflineConfig,
) -> Result<Replay, RlError> {
    let dims = agent_dims(spec)?;
    let (delay, iid) = offline_layout(spec, &dims)?;
    let data = &od.data;
    let columns = agent.columns();
    let mut replay = Replay::new(ReplayConfig {
        capacity: data.len().max(1),
        state_dim: data.obs_dim,
        action: agent.action_coding(),
        layout: ViewLayout::Constant {
            obs_delay: delay,
            action_delay: 0,
        },
        n_step: cfg.n_step,
        n_step_uniform: false,
        gamma: agent.gamma(),
        columns,
        prioritized: None,
        seed: cfg.seed,
    });
    let Space::Box { low, high } = &dims.space else {
        unreachable!("checked when the data was loaded")
    };
    let masked = spec.delay.start == StartPolicy::Masked;
    // the start actions and staleness draws of every episode, one seeded stream each
    let mut start_rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x0057_A127_AC71_0000);
    let mut stale_rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x0057_A1E0_0000_0000);
    let ad = data.act_dim;
    for rows in data.episodes() {
        let start: Vec<f32> = if masked {
            vec![0.0; delay * ad]
        } else {
            (0..delay * ad)
                .map(|k| {
                    let (lo, hi) = (low[k % ad], high[k % ad]);
                    start_rng.random_range(lo..=hi) as f32
                })
                .collect()
        };
        let features = if columns.features.is_some() {
            let views = episode_views(
                data,
                rows.clone(),
                delay,
                &start,
                masked,
                iid.then_some(&mut stale_rng),
            );
            agent.features_batch(&views)
        } else {
            Vec::new()
        };
        replay.begin_episode(start, masked);
        for (j, i) in rows.clone().enumerate() {
            let (f, f_next): (&[f32], &[f32]) = if features.is_empty() {
                (&[], &[])
            } else {
                (&features[j], &features[j + 1])
            };
            replay.push(&Row {
                state: data.observation(i),
                action: data.action(i),
                reward: data.rewards[i],
                next_state: data.next_observation(i),
                terminated: data.terminals[i],
                truncated: data.timeouts[i],
                sampleable: true,
                delays: [0; 3],
                next_delays: [0; 3],
                features: f,
                next_features: f_next,
            });
        }
        replay.end_episode();
    }
    Ok(replay)
}

/// The loop's state (everything but the learner and the data).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct OfflineState {
    clock: Clock,
    rng: Xoshiro256PlusPlus,
    evals: Vec<Evaluation>,
    metric_sums: MetricSums,
}

const OFFLINE_FORMAT: &str = "delayrl-offline";
const OFFLINE_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct OfflineFile {
    format: String,
    version: u32,
    dataset: String,
    dataset_checksum: u32,
    state: OfflineState,
}

/// One offline run: the data as a replay, the learner and the loop state.
pub struct OfflineTrainer<A: OffPolicyLearner> {
    /// The env spec evaluations run on (the deployment delay included).
    pub spec: EnvSpec,
    /// The loop's settings, as validated by [`OfflineTrainer::new`].
    pub cfg: OfflineConfig,
    /// The learner being trained.
    pub agent: A,
    /// The dataset, shared (an `Arc`) with the learner built from it (its state normaliser,
    /// DT-CORL's belief training).
    pub data: Arc<OfflineData>,
    replay: Replay,
    state: OfflineState,
}

impl<A: OffPolicyLearner> OfflineTrainer<A> {
    /// A fresh run at gradient step 0: the dataset loaded into a replay with the deployment's
    /// view layout and the learner's columns (features computed once here).
    ///
    /// Errors on an invalid `cfg`, or if no transition of the data can start a sample.
    pub fn new(
        spec: &EnvSpec,
        mut agent: A,
        cfg: &OfflineConfig,
        data: Arc<OfflineData>,
    ) -> Result<Self, RlError> {
        crate::registry::Validate::validate(cfg)?;
        let replay = offline_replay(&data, spec, &mut agent, cfg)?;
        if replay.available() == 0 {
            return Err(RlError::config(format!(
                "--dataset {}: no transition to learn from",
                cfg.dataset
            )));
        }
        Ok(OfflineTrainer {
            spec: spec.clone(),
            cfg: cfg.clone(),
            agent,
            data,
            replay,
            state: OfflineState {
                clock: Clock::default(),
                rng: Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x0FF1_13E0_C0DE),
                evals: Vec::new(),
                metric_sums: MetricSums::default(),
            },
        })
    }

    /// The replay buffer holding the dataset.
    pub fn replay(&self) -> &Replay {
        &self.replay
    }

    fn update(&mut self) {
        let st = &mut self.state;
        let ctx = UpdateContext {
            clock: st.clock,
            update: st.clock.step,
        };
        self.agent.update(&mut self.replay, ctx, &mut st.rng);
        st.clock.step += 1;
        st.metric_sums.add(self.agent.metrics(st.clock));
    }
}

impl<A: OffPolicyLearner> Learner for OfflineTrainer<A> {
    fn clock(&self) -> Clock {
        self.state.clock
    }
    fn total_steps(&self) -> u64 {
        self.cfg.total_steps
    }
    fn evaluations(&self) -> &[Evaluation] {
        &self.state.evals
    }

    fn run_until(
        &mut self,
        until: u64,
        on_event: &mut dyn FnMut(&dyn Learner, Event) -> Result<(), RlError>,
    ) -> Result<(), RlError> {
        let until = until.min(self.cfg.total_steps);
        while self.state.clock.step < until {
            self.update();
            on_event(self, Event::Step)?;
            let step = self.state.clock.step;
            if step.is_multiple_of(self.cfg.eval_every) || step == self.cfg.total_steps {
                let eval = evaluate(
                    &mut self.agent,
                    &self.spec,
                    self.cfg.eval_episodes,
                    eval_seed(self.cfg.seed),
                    self.state.clock,
                )?;
                let updates = self.state.metric_sums.take_means();
                self.state.evals.push(eval);
                report_evaluation(self, &updates, on_event)?;
            }
        }
        Ok(())
    }

    fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError> {
        let agent_dir = dir.join("agent");
        std::fs::create_dir_all(&agent_dir).map_err(|e| RlError::io(&agent_dir, e))?;
        self.agent.save(&agent_dir)?;
        save_json(
            &OfflineFile {
                format: OFFLINE_FORMAT.into(),
                version: OFFLINE_VERSION,
                dataset: self.cfg.dataset.clone(),
                dataset_checksum: self.data.checksum,
                state: self.state.clone(),
            },
            &dir.join("offline.json"),
        )
    }

    fn restore(&mut self, dir: &Path) -> Result<(), RlError> {
        let path = dir.join("offline.json");
        let file: OfflineFile = load_json(&path)?;
        let bad = |message: String| RlError::Checkpoint {
            path: path.display().to_string(),
            message,
        };
        if file.format != OFFLINE_FORMAT || file.version != OFFLINE_VERSION {
            return Err(bad(format!(
                "format {} version {} (this build reads {OFFLINE_FORMAT} version {OFFLINE_VERSION})",
                file.format, file.version
            )));
        }
        if file.dataset_checksum != self.data.checksum {
            return Err(bad(format!(
                "written for dataset {} (checksum {:08x}); {} has checksum {:08x}",
                file.dataset, file.dataset_checksum, self.cfg.dataset, self.data.checksum
            )));
        }
        if file.state.clock.step > self.cfg.total_steps {
            return Err(bad(format!(
                "already at step {}, beyond total_steps {}",
                file.state.clock.step, self.cfg.total_steps
            )));
        }
        self.agent.load(&dir.join("agent"))?;
        self.state = file.state;
        Ok(())
    }

    fn policy(&mut self) -> &mut dyn Policy {
        &mut self.agent
    }

    fn load_policy(&mut self, dir: &Path) -> Result<(), RlError> {
        self.agent.load(&dir.join("agent"))
    }

    fn normalised_score(&self, ret: f64) -> Option<f64> {
        self.data.data.normalised_score(ret)
    }
}

/// Builds the offline loop around the learner `make` builds for the env, the data and the
/// agent config (an offline algorithm's registry `build`).
pub fn build<C, F>(
    spec: &EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
    make: F,
) -> Result<Box<dyn Learner>, RlError>
where
    C: serde::de::DeserializeOwned,
    F: FnOnce(
        &EnvDims,
        C,
        &Arc<OfflineData>,
        &OfflineConfig,
    ) -> Result<OffPolicyLearnerBox, RlError>,
{
    let cfg: OfflineConfig = crate::registry::typed(trainer, "[trainer]")?;
    let c: C = crate::registry::typed(agent, "[agent]")?;
    let dims = agent_dims(spec)?;
    offline_layout(spec, &dims)?;
    let data = OfflineData::load(&cfg, spec)?;
    let learner = make(&dims, c, &data, &cfg)?;
    Ok(Box::new(OfflineTrainer::new(spec, learner, &cfg, data)?))
}
