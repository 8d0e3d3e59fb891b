//! Offline datasets in D4RL's layout (datasets.md), stored as `.safetensors`.
//!
//! A dataset is struct-of-arrays over N transitions, each array little-endian in one
//! `.safetensors` file (numpy reads it with `safetensors.numpy.load_file`):
//!
//! | tensor | dtype | shape | meaning |
//! |---|---|---|---|
//! | `observations` | F32 | [N, \|S\|] | s_i |
//! | `actions` | F32 | [N, \|A\|] | a_i (a discrete action as its index) |
//! | `rewards` | F32 | \[N\] | r_i = r(s_i, a_i) |
//! | `next_observations` | F32 | [N, \|S\|] | s_{i+1} |
//! | `terminals` | U8 | \[N\] | a true termination after a_i: no bootstrap |
//! | `timeouts` | U8 | \[N\] | the time limit (or the recording's end) after a_i: a truncation |
//! | `episode_starts` | U8 | \[N\] | s_i is an episode's first state |
//!
//! and string metadata: `format = delayrl-dataset`, `version`, `env` (the env spec),
//! `kind` (random, medium, …), `source` (how it was collected: the run folder and its seed),
//! `seed`, `random_return` and `expert_return` (the reference returns of normalised scores,
//! recorded with the data: ours are measured on our envs, D4RL's belong to MuJoCo v2), and
//! `checksum`, the CRC-32 (IEEE, as Python's `zlib.crc32`) of the arrays' bytes in the
//! order of the table above.
//!
//! Loading checks everything before returning: the header (by the `safetensors` crate: no
//! allocation beyond the file's size), every array's presence, dtype and shape, equal
//! lengths, finite values, 0/1 flags, an episode start at row 0 and after every terminal or
//! timeout, and the checksum. A failed check is one line naming the file and the value.
//! Saving is atomic.

use std::ops::Range;
use std::path::Path;

use nn::{RawTensor, TensorFile};
use serde::Serialize;

use crate::RlError;

/// The `format` metadata value that marks a delayrl dataset file.
pub const DATASET_FORMAT: &str = "delayrl-dataset";
/// The file-format version this build writes and reads (loading rejects any other).
pub const DATASET_VERSION: &str = "1";

/// The arrays, in checksum order.
const ARRAYS: [&str; 7] = [
    "observations",
    "actions",
    "rewards",
    "next_observations",
    "terminals",
    "timeouts",
    "episode_starts",
];

/// What a dataset records about itself.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DatasetInfo {
    /// The env spec the data was recorded on (delay-free).
    pub env: String,
    /// random | medium | medium-replay | expert | medium-expert | d4rl | …
    pub kind: String,
    /// How it was collected (the policy's run folder and seed, or the D4RL file).
    pub source: String,
    /// The seed `dataset make` was given (a recording's episodes reset with
    /// `episode_seed(seed, i)`).
    pub seed: u64,
    /// Mean return of the uniform random policy on `env` (normalised scores' 0).
    pub random_return: Option<f64>,
    /// Final evaluation return of the expert run (normalised scores' 100).
    pub expert_return: Option<f64>,
}

/// N transitions, struct-of-arrays (see the module docs).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    /// |S|, values per observation.
    pub obs_dim: usize,
    /// Values per stored action (1 for a discrete action, stored as its index).
    pub act_dim: usize,
    /// `[N, obs_dim]` row-major: s_i.
    pub observations: Vec<f32>,
    /// `[N, act_dim]` row-major: a_i.
    pub actions: Vec<f32>,
    /// `[N]`: r_i = r(s_i, a_i).
    pub rewards: Vec<f32>,
    /// `[N, obs_dim]` row-major: s_{i+1}.
    pub next_observations: Vec<f32>,
    /// `[N]`: a true termination after a_i (no bootstrap).
    pub terminals: Vec<bool>,
    /// `[N]`: a time limit (or the recording's end) after a_i: a truncation.
    pub timeouts: Vec<bool>,
    /// `[N]`: s_i is an episode's first state.
    pub episode_starts: Vec<bool>,
    /// The string metadata recorded with the arrays.
    pub info: DatasetInfo,
}

/// CRC-32 (IEEE 802.3, reflected, as zlib) continued from `crc`.
pub fn crc32(mut crc: u32, bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    crc = !crc;
    for &b in bytes {
        crc = TABLE[((crc ^ b as u32) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

/// Per-episode return statistics of a dataset.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReturnSummary {
    /// Episodes, as split by `episode_starts` (the last may be cut by the recording).
    pub episodes: usize,
    /// The mean undiscounted episode return.
    pub mean: f64,
    /// The population standard deviation of the episode returns.
    pub std: f64,
    /// The smallest episode return (+inf for an empty dataset).
    pub min: f64,
    /// The largest episode return (−inf for an empty dataset).
    pub max: f64,
    /// Transitions per episode, on average.
    pub mean_length: f64,
}

impl Dataset {
    /// An empty dataset for observations of `obs_dim` and stored actions of `act_dim` values.
    pub fn new(obs_dim: usize, act_dim: usize, info: DatasetInfo) -> Self {
        Dataset {
            obs_dim,
            act_dim,
            info,
            ..Dataset::default()
        }
    }
    /// N, the number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }
    /// True if it holds no transition.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
    /// Appends one transition; `start` marks s as an episode's first state.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        s: &[f32],
        a: &[f32],
        r: f32,
        s_next: &[f32],
        terminal: bool,
        timeout: bool,
        start: bool,
    ) {
        debug_assert_eq!((s.len(), a.len()), (self.obs_dim, self.act_dim));
        self.observations.extend_from_slice(s);
        self.actions.extend_from_slice(a);
        self.rewards.push(r);
        self.next_observations.extend_from_slice(s_next);
        self.terminals.push(terminal);
        self.timeouts.push(timeout);
        self.episode_starts.push(start);
    }
    /// s_i, the observation of transition `i` (`obs_dim` values).
    pub fn observation(&self, i: usize) -> &[f32] {
        &self.observations[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// s_{i+1}, the next observation of transition `i`.
    pub fn next_observation(&self, i: usize) -> &[f32] {
        &self.next_observations[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// a_i, the stored action of transition `i` (`act_dim` values).
    pub fn action(&self, i: usize) -> &[f32] {
        &self.actions[i * self.act_dim..(i + 1) * self.act_dim]
    }

    /// The episodes as row ranges: a new one at every `episode_starts` flag.
    pub fn episodes(&self) -> Vec<Range<usize>> {
        let mut out = Vec::new();
        let mut start = 0;
        for i in 1..self.len() {
            if self.episode_starts[i] {
                out.push(start..i);
                start = i;
            }
        }
        if !self.is_empty() {
            out.push(start..self.len());
        }
        out
    }

    /// Every start index i of a window of `len` consecutive transitions i..i+len inside one
    /// episode (windows never cross an episode boundary: datasets.md, algorithms.md §14).
    pub fn window_starts(&self, len: usize) -> Vec<usize> {
        self.episodes()
            .into_iter()
            .flat_map(|ep| {
                let end = ep.end.saturating_sub(len.saturating_sub(1));
                ep.start..end.max(ep.start)
            })
            .filter(|&i| i + len <= self.len())
            .collect()
    }

    /// Return statistics over the episodes.
    pub fn returns(&self) -> ReturnSummary {
        let eps = self.episodes();
        let rets: Vec<f64> = eps
            .iter()
            .map(|r| r.clone().map(|i| self.rewards[i] as f64).sum())
            .collect();
        let n = rets.len().max(1) as f64;
        let mean = rets.iter().sum::<f64>() / n;
        let std = (rets.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        ReturnSummary {
            episodes: rets.len(),
            mean,
            std,
            min: rets.iter().cloned().fold(f64::INFINITY, f64::min),
            max: rets.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            mean_length: self.len() as f64 / n,
        }
    }

    /// D4RL's normalised score 100 (R − R_random) / (R_expert − R_random), when the file
    /// records both references.
    pub fn normalised_score(&self, ret: f64) -> Option<f64> {
        let (lo, hi) = (self.info.random_return?, self.info.expert_return?);
        Some(100.0 * (ret - lo) / (hi - lo))
    }

    /// Per-dimension mean and std of the observations (methods that normalise states use
    /// these, never statistics of the evaluation env; datasets.md).
    pub fn observation_stats(&self) -> (Vec<f32>, Vec<f32>) {
        let (n, d) = (self.len().max(1) as f64, self.obs_dim);
        let mut mean = vec![0.0f64; d];
        for row in self.observations.chunks_exact(d) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += v as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut var = vec![0.0f64; d];
        for row in self.observations.chunks_exact(d) {
            for ((s, &v), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (v as f64 - m).powi(2);
            }
        }
        (
            mean.iter().map(|&m| m as f32).collect(),
            var.iter()
                .map(|&s| ((s / n).sqrt().max(1e-3)) as f32)
                .collect(),
        )
    }

    /// `a` then `b` (medium-expert), episode boundaries kept; the metadata of `a` with
    /// `kind` and `source` describing both.
    pub fn concat(a: &Dataset, b: &Dataset, kind: &str) -> Result<Dataset, RlError> {
        if (a.obs_dim, a.act_dim) != (b.obs_dim, b.act_dim) || a.info.env != b.info.env {
            return Err(RlError::config(format!(
                "cannot concatenate datasets of {} (|S| {}, |A| {}) and {} (|S| {}, |A| {})",
                a.info.env, a.obs_dim, a.act_dim, b.info.env, b.obs_dim, b.act_dim
            )));
        }
        let mut out = a.clone();
        out.observations.extend_from_slice(&b.observations);
        out.actions.extend_from_slice(&b.actions);
        out.rewards.extend_from_slice(&b.rewards);
        out.next_observations
            .extend_from_slice(&b.next_observations);
        out.terminals.extend_from_slice(&b.terminals);
        out.timeouts.extend_from_slice(&b.timeouts);
        out.episode_starts.extend_from_slice(&b.episode_starts);
        // a's recording may end mid-episode: that cut is a timeout, and b starts afresh
        if let Some(t) = out.timeouts.get_mut(a.len().wrapping_sub(1))
            && !a.terminals[a.len() - 1]
        {
            *t = true;
        }
        out.info.kind = kind.into();
        out.info.source = format!(
            "{} ({}) + {} ({})",
            a.info.kind, a.info.source, b.info.kind, b.info.source
        );
        out.info.expert_return = a.info.expert_return.or(b.info.expert_return);
        out.info.random_return = a.info.random_return.or(b.info.random_return);
        Ok(out)
    }

    fn tensor_file(&self) -> TensorFile {
        let n = self.len();
        let mut f = TensorFile::new();
        f.insert(
            "observations",
            RawTensor::f32(&[n, self.obs_dim], &self.observations),
        );
        f.insert("actions", RawTensor::f32(&[n, self.act_dim], &self.actions));
        f.insert("rewards", RawTensor::f32(&[n], &self.rewards));
        f.insert(
            "next_observations",
            RawTensor::f32(&[n, self.obs_dim], &self.next_observations),
        );
        f.insert("terminals", RawTensor::flags(&self.terminals));
        f.insert("timeouts", RawTensor::flags(&self.timeouts));
        f.insert("episode_starts", RawTensor::flags(&self.episode_starts));
        let checksum = Self::checksum_of(&f);
        f.set_meta("format", DATASET_FORMAT);
        f.set_meta("version", DATASET_VERSION);
        f.set_meta("env", self.info.env.clone());
        f.set_meta("kind", self.info.kind.clone());
        f.set_meta("source", self.info.source.clone());
        f.set_meta("seed", self.info.seed.to_string());
        if let Some(r) = self.info.random_return {
            f.set_meta("random_return", format!("{r}"));
        }
        if let Some(r) = self.info.expert_return {
            f.set_meta("expert_return", format!("{r}"));
        }
        f.set_meta("checksum", format!("{checksum:08x}"));
        f
    }

    fn checksum_of(f: &TensorFile) -> u32 {
        ARRAYS.iter().fold(0u32, |c, name| {
            crc32(c, &f.get(name).expect("inserted").bytes)
        })
    }

    /// The CRC-32 of the arrays (the `checksum` a saved file records).
    pub fn checksum(&self) -> u32 {
        Self::checksum_of(&self.tensor_file())
    }

    /// Writes the dataset to `path` atomically (checked first: nothing invalid is written).
    pub fn save(&self, path: &Path) -> Result<(), RlError> {
        self.validate(&path.display().to_string())?;
        Ok(self.tensor_file().save(path)?)
    }

    /// Reads and checks a dataset file (see the module docs).
    pub fn load(path: &Path) -> Result<Dataset, RlError> {
        let p = path.display().to_string();
        let file = TensorFile::load(path)?;
        let bad = |message: String| RlError::config(format!("dataset {p}: {message}"));
        match file.meta("format") {
            Some(DATASET_FORMAT) => {}
            Some(other) => {
                return Err(bad(format!(
                    "format `{other}`, not a delayrl dataset (`{DATASET_FORMAT}`)"
                )));
            }
            None => {
                return Err(bad(
                    "no `format` metadata: not a delayrl dataset (convert D4RL files with scripts/d4rl_to_delayrl.py)".into()
                ));
            }
        }
        if file.meta("version") != Some(DATASET_VERSION) {
            return Err(bad(format!(
                "version {:?}, this build reads version {DATASET_VERSION}",
                file.meta("version")
            )));
        }
        for name in ARRAYS {
            if file.get(name).is_none() {
                return Err(bad(format!("has no `{name}` array")));
            }
        }
        if let Some((extra, _)) = file
            .tensors
            .iter()
            .find(|(n, _)| !ARRAYS.contains(&n.as_str()))
        {
            return Err(bad(format!("unexpected array `{extra}`")));
        }
        let want = file.meta("checksum").unwrap_or("");
        let got = ARRAYS.iter().fold(0u32, |c, name| {
            crc32(c, &file.get(name).expect("checked").bytes)
        });
        if want != format!("{got:08x}") {
            return Err(bad(format!(
                "checksum {got:08x} does not match the recorded `{want}`: the file is corrupt"
            )));
        }
        let (os, observations) = file.f32("observations", &p)?;
        let (a_s, actions) = file.f32("actions", &p)?;
        let (rs, rewards) = file.f32("rewards", &p)?;
        let (ns, next_observations) = file.f32("next_observations", &p)?;
        if os.len() != 2 || a_s.len() != 2 || rs.len() != 1 || ns != os {
            return Err(bad(format!(
                "shapes observations {os:?}, actions {a_s:?}, rewards {rs:?}, next_observations {ns:?}: expected [N, |S|], [N, |A|], [N], [N, |S|]"
            )));
        }
        let num = |key: &str| -> Result<Option<f64>, RlError> {
            file.meta(key)
                .map(|v| {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| {
                            bad(format!("metadata {key} = `{v}` is not a finite number"))
                        })
                })
                .transpose()
        };
        let d = Dataset {
            obs_dim: os[1],
            act_dim: a_s[1],
            observations,
            actions,
            rewards,
            next_observations,
            terminals: file.flags("terminals", &p)?,
            timeouts: file.flags("timeouts", &p)?,
            episode_starts: file.flags("episode_starts", &p)?,
            info: DatasetInfo {
                env: file.meta("env").unwrap_or("").into(),
                kind: file.meta("kind").unwrap_or("").into(),
                source: file.meta("source").unwrap_or("").into(),
                seed: file.meta("seed").unwrap_or("0").parse().map_err(|_| {
                    bad(format!(
                        "metadata seed = `{}` is not an integer",
                        file.meta("seed").unwrap_or("")
                    ))
                })?,
                random_return: num("random_return")?,
                expert_return: num("expert_return")?,
            },
        };
        d.validate(&p)?;
        Ok(d)
    }

    /// The invariants of the module docs.
    pub fn validate(&self, path: &str) -> Result<(), RlError> {
        let bad = |message: String| RlError::config(format!("dataset {path}: {message}"));
        let n = self.len();
        if n == 0 {
            return Err(bad("holds no transitions".into()));
        }
        if self.obs_dim == 0 || self.act_dim == 0 {
            return Err(bad(format!(
                "|S| = {}, |A| = {}: both must be positive",
                self.obs_dim, self.act_dim
            )));
        }
        let lens = [
            ("observations", self.observations.len(), n * self.obs_dim),
            ("actions", self.actions.len(), n * self.act_dim),
            (
                "next_observations",
                self.next_observations.len(),
                n * self.obs_dim,
            ),
            ("terminals", self.terminals.len(), n),
            ("timeouts", self.timeouts.len(), n),
            ("episode_starts", self.episode_starts.len(), n),
        ];
        for (name, got, want) in lens {
            if got != want {
                return Err(bad(format!(
                    "`{name}` has {got} values, {want} expected for {n} transitions"
                )));
            }
        }
        for (name, v) in [
            ("observations", &self.observations),
            ("actions", &self.actions),
            ("rewards", &self.rewards),
            ("next_observations", &self.next_observations),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(bad(format!("`{name}`[{i}] = {} is not finite", v[i])));
            }
        }
        if !self.episode_starts[0] {
            return Err(bad("row 0 is not an episode start".into()));
        }
        for i in 0..n - 1 {
            if (self.terminals[i] || self.timeouts[i]) && !self.episode_starts[i + 1] {
                return Err(bad(format!(
                    "row {i} ends an episode (terminal or timeout) but row {} is not an episode start",
                    i + 1
                )));
            }
            if self.episode_starts[i + 1] && !(self.terminals[i] || self.timeouts[i]) {
                return Err(bad(format!(
                    "row {} starts an episode but row {i} neither terminates nor times out",
                    i + 1
                )));
            }
        }
        Ok(())
    }

    /// Checks that the dataset fits an env's observation and action sizes.
    pub fn check_dims(&self, obs_dim: usize, act_dim: usize, env: &str) -> Result<(), RlError> {
        if (self.obs_dim, self.act_dim) != (obs_dim, act_dim) {
            return Err(RlError::config(format!(
                "dataset of {} has |S| = {}, |A| = {}; {env} has |S| = {obs_dim}, |A| = {act_dim}",
                self.info.env, self.obs_dim, self.act_dim
            )));
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------
// Recording (`delayrl dataset make`, D4RL's recipe on our envs: datasets.md)
// ---------------------------------------------------------------------------------------

/// Who acts while a dataset is recorded.
pub enum Recorder<'a> {
    /// Uniform over the action space (D4RL's "random").
    Random,
    /// A trained policy, sampling its own exploration noise (D4RL recorded the policy's
    /// stochastic actions): `Mode::Explore` on the delay-free view.
    Policy(&'a mut dyn crate::learner::Policy),
}

/// The delay-free env of `spec`, or a one-line error: datasets are recorded without delay
/// (the delay is applied when an offline learner is evaluated).
pub fn delay_free_env(spec: &envs::EnvSpec) -> Result<Box<dyn envs::Env>, RlError> {
    if spec.delay.obs_delay + spec.delay.action_delay > 0 || spec.random_delay.is_some() {
        return Err(RlError::config(format!(
            "--env {}: datasets are recorded delay-free; drop the delay options (offline learners apply the delay at evaluation)",
            spec.name
        )));
    }
    Ok(spec.build_env()?)
}

/// Records `steps` transitions of `who` on `spec` (delay-free); episode i resets with
/// `learner::episode_seed(seed, i)`. The recording's last transition, if its episode is still
/// running, is marked a timeout.
pub fn record(
    spec: &envs::EnvSpec,
    who: Recorder,
    steps: usize,
    seed: u64,
    info: DatasetInfo,
) -> Result<Dataset, RlError> {
    use rand::SeedableRng;
    let mut env = delay_free_env(spec)?;
    let space = env.action_space();
    let obs_dim = env.observation_space().dim();
    let coding = match space {
        envs::Space::Discrete(n) => crate::replay::ActionCoding::Discrete { n },
        envs::Space::Box { ref low, .. } => {
            crate::replay::ActionCoding::Continuous { dim: low.len() }
        }
    };
    let mut data = Dataset::new(obs_dim, coding.stored_dim(), info);
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x0DA7_A5E7);
    let mut who = who;
    let mut episode = 0u64;
    while data.len() < steps {
        let mut s = env.reset(Some(crate::learner::episode_seed(seed, episode)));
        let mut start = true;
        let mut t = 0usize;
        loop {
            let a = match &mut who {
                Recorder::Random => space.sample(&mut rng),
                Recorder::Policy(p) => {
                    let mut view = envs::AgentView::of_state(&s);
                    view.t = t;
                    p.act(
                        &view,
                        crate::learner::Mode::Explore,
                        crate::learner::Clock::default(),
                        &mut rng,
                    )
                }
            };
            let step = env.step(&a)?;
            let last = data.len() + 1 == steps;
            let stored = coding.store(&a);
            data.push(
                &s,
                &stored,
                step.reward as f32,
                &step.obs,
                step.terminated,
                step.truncated || (last && !step.terminated),
                start,
            );
            start = false;
            t += 1;
            if step.terminated || step.truncated || last {
                break;
            }
            s = step.obs;
        }
        episode += 1;
    }
    Ok(data)
}

/// A replay buffer's rows as a dataset (`--kind medium-replay`: the whole buffer of the run
/// the medium policy was taken from).
pub fn from_replay(replay: &crate::replay::Replay, info: DatasetInfo) -> Dataset {
    let cfg = replay.config();
    let mut data = Dataset::new(cfg.state_dim, cfg.action.stored_dim(), info);
    let rows = replay.export_rows();
    for (i, r) in rows.iter().enumerate() {
        // a row cut off from its successor by the buffer's wrap is a recording end
        let next_starts = rows.get(i + 1).is_none_or(|n| n.start);
        data.push(
            r.state,
            r.action,
            r.reward,
            r.next_state,
            r.terminated,
            (r.truncated || next_starts) && !r.terminated,
            r.start,
        );
    }
    data
}

/// D4RL's dataset kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Transitions of the uniform random policy.
    Random,
    /// A partially trained policy acting with its own exploration noise.
    Medium,
    /// The whole replay buffer of the run the medium policy comes from.
    MediumReplay,
    /// A fully trained policy acting with its own exploration noise.
    Expert,
    /// A medium and an expert dataset concatenated, in that order (D4RL's medium-expert).
    MediumExpert,
    /// Any files concatenated (DFBT trains its belief on random + medium + expert).
    Mixed,
}

impl Kind {
    /// The name used on the command line and in the `kind` metadata (`medium-replay`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Kind::Random => "random",
            Kind::Medium => "medium",
            Kind::MediumReplay => "medium-replay",
            Kind::Expert => "expert",
            Kind::MediumExpert => "medium-expert",
            Kind::Mixed => "mixed",
        }
    }
}

/// What `delayrl dataset make` was asked for.
#[derive(Clone, Debug)]
pub struct MakeArgs {
    /// Which dataset to record.
    pub kind: Kind,
    /// The env (required for random; defaults to the run's env otherwise).
    pub env: Option<String>,
    /// The run folder whose policy acts (medium, expert) or whose replay is exported
    /// (medium-replay).
    pub run: Option<std::path::PathBuf>,
    /// The expert run, whose final evaluation is recorded as `expert_return` (an expert
    /// dataset's own run by default).
    pub expert_run: Option<std::path::PathBuf>,
    /// medium-expert: the medium and the expert dataset files.
    pub from: Vec<std::path::PathBuf>,
    /// Transitions to record (≥ 1); medium-replay exports the whole buffer instead, and
    /// medium-expert and mixed concatenate files.
    pub steps: usize,
    /// The collection's seed: episodes reset with `episode_seed(seed, i)`, and the random
    /// policy's return is measured with it.
    pub seed: u64,
}

/// The final evaluation mean a run folder's summary.json reports.
fn final_return(run: &Path) -> Result<f64, RlError> {
    let path = run.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        RlError::config(format!(
            "--run {}: no summary.json ({e}): is it a finished `delayrl train` run?",
            run.display()
        ))
    })?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| RlError::config(format!("{}: {e}", path.display())))?;
    v.get("final_eval_mean")
        .and_then(|x| x.as_f64())
        .ok_or_else(|| RlError::config(format!("{}: no final_eval_mean", path.display())))
}

/// The uniform random policy's mean return over 100 episodes (normalised scores' 0).
pub fn random_return(spec: &envs::EnvSpec, seed: u64) -> Result<f64, RlError> {
    let stats = crate::rollout::run_fixed_policy(
        spec,
        crate::rollout::FixedPolicy::Random,
        100,
        None,
        seed,
    )?;
    Ok(stats.return_mean)
}

/// Records the dataset `args` asks for (nothing is written here).
pub fn make(args: &MakeArgs) -> Result<Dataset, RlError> {
    let need_run = || {
        args.run.as_ref().ok_or_else(|| {
            RlError::config(format!(
                "--kind {} needs --run DIR (a `delayrl train` run folder)",
                args.kind.name()
            ))
        })
    };
    let expert_return = match (&args.expert_run, args.kind) {
        (Some(dir), _) => Some(final_return(dir)?),
        (None, Kind::Expert) => Some(final_return(need_run()?)?),
        (None, _) => None,
    };
    if args.kind == Kind::Mixed {
        if args.from.len() < 2 {
            return Err(RlError::config(
                "--kind mixed needs two or more --from FILE (concatenated in that order)",
            ));
        }
        let mut out = Dataset::load(&args.from[0])?;
        for f in &args.from[1..] {
            out = Dataset::concat(&out, &Dataset::load(f)?, "mixed")?;
        }
        if expert_return.is_some() {
            out.info.expert_return = expert_return;
        }
        return Ok(out);
    }
    if args.kind == Kind::MediumExpert {
        let [medium, expert] = args.from.as_slice() else {
            return Err(RlError::config(
                "--kind medium-expert needs --from MEDIUM_FILE --from EXPERT_FILE",
            ));
        };
        let (m, e) = (Dataset::load(medium)?, Dataset::load(expert)?);
        let mut out = Dataset::concat(&m, &e, "medium-expert")?;
        if expert_return.is_some() {
            out.info.expert_return = expert_return;
        }
        return Ok(out);
    }
    if args.steps == 0 {
        return Err(RlError::config(
            "--steps 0: a dataset needs at least one transition",
        ));
    }
    let (spec_text, run_cfg) = match (args.kind, &args.env, &args.run) {
        (Kind::Random, Some(env), _) => (env.clone(), None),
        (Kind::Random, None, _) => {
            return Err(RlError::config("--kind random needs --env SPEC"));
        }
        (_, env, _) => {
            let run = need_run()?;
            let (cfg, learner) = crate::render::load_agent(run)?;
            if let Some(e) = env
                && envs::EnvSpec::parse(e)? != envs::EnvSpec::parse(&cfg.env)?
            {
                return Err(RlError::config(format!(
                    "--env {e}: the run {} was trained on {}",
                    run.display(),
                    cfg.env
                )));
            }
            (cfg.env.clone(), Some((cfg, learner, run.clone())))
        }
    };
    let spec = envs::EnvSpec::parse(&spec_text)?;
    delay_free_env(&spec)?;
    let mut info = DatasetInfo {
        env: spec_text.clone(),
        kind: args.kind.name().into(),
        source: String::new(),
        seed: args.seed,
        random_return: Some(random_return(&spec, args.seed)?),
        expert_return,
    };
    match (args.kind, run_cfg) {
        (Kind::Random, _) => {
            info.source = "uniform random policy".into();
            record(&spec, Recorder::Random, args.steps, args.seed, info)
        }
        (Kind::MediumReplay, Some((cfg, _, run))) => {
            info.source = format!("replay of run {} (seed {})", run.display(), cfg.seed());
            let mut learner = cfg.build()?;
            let checkpoint =
                crate::checkpoint::resolve(&run.join("checkpoint")).ok_or_else(|| {
                    RlError::config(format!("--run {}: no checkpoint", run.display()))
                })?;
            learner.restore(&checkpoint)?;
            let replay = learner.replay().ok_or_else(|| {
                RlError::config(format!(
                    "--run {}: algorithm {} keeps no replay buffer",
                    run.display(),
                    cfg.algo
                ))
            })?;
            let mut data = from_replay(replay, info);
            data.info.env = spec_text;
            Ok(data)
        }
        (_, Some((cfg, mut learner, run))) => {
            info.source = format!(
                "{} policy of run {} (seed {}), its own exploration noise",
                cfg.algo,
                run.display(),
                cfg.seed()
            );
            record(
                &spec,
                Recorder::Policy(learner.policy()),
                args.steps,
                args.seed,
                info,
            )
        }
        (_, None) => unreachable!("a run was required above"),
    }
}
