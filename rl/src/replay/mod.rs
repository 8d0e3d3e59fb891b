//! Experience replay for delayed RL (rl-design.md, "Replay as declared columns").
//!
//! **Rows are env steps; views are built from indices.** A row holds one true transition as
//! the delay layer releases it in hindsight (`envs::HindsightTransition`): the state s_k the
//! action met, the action, the reward of that pair, the next state and the flags. An episode
//! keeps its rows in order plus its Δ start actions, and the agent's augmented state of
//! decision d = k − Δa is rebuilt when a batch is sampled, the way Atari buffers build frame
//! stacks:
//!
//! ```text
//! x_d = (s_{max(0, k−Δ)}, a_{d−Δ}, …, a_{d−1}),   a_i = start action i + Δ   (i < 0)
//!                                                   a_i = action of row i + Δa (i ≥ 0)
//! ```
//!
//! (AD-RL's auxiliary view x^τ_d is the same with Δτ in place of Δ.) So a row costs the same
//! at Δ = 5 and at Δ = 128: memory does not grow with the delay.
//!
//! With random delays (`ViewLayout::Random`, DC/AC) a row is an agent step instead: the
//! observation it received, its delays, the action it sent and the reward it received; views
//! append the last K sent actions the same way.
//!
//! **n-step returns are computed when sampling**, over consecutive rows of one episode:
//! R = Σ_{i<m} γ^i r_{k+i}, bootstrap discount γ^m and the terminal flag of the window's last
//! row, m = min(n, rows left in the episode). A row becomes sampleable once its window is
//! complete (or its episode has ended), and stops being sampleable once the oldest row its
//! views need has been overwritten.
//!
//! **Columns.** A learner declares what it samples (`Columns`): views, true states,
//! auxiliary views, bootstrap masks; the buffer builds exactly those. Prioritised replay
//! (Schaul et al.; algorithms.md §3) is a sampling strategy of the same buffer.
//!
//! Everything is struct-of-arrays and checkpointed bit-exactly (`save` / `restore`).

pub mod sum_tree;

use std::collections::VecDeque;
use std::path::Path;

use autograd::Tensor;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

pub use sum_tree::{MinTree, SumTree};

use crate::checkpoint::Archive;
use crate::error::RlError;

/// How actions are stored in a row and written into views.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ActionCoding {
    /// `n` actions: stored as the index (one value), one-hot in views.
    Discrete {
        /// The number of actions |A|.
        n: usize,
    },
    /// `dim` real values, stored and viewed as they are.
    Continuous {
        /// The action's dimension.
        dim: usize,
    },
}

impl ActionCoding {
    /// Values per stored action.
    pub fn stored_dim(self) -> usize {
        match self {
            ActionCoding::Discrete { .. } => 1,
            ActionCoding::Continuous { dim } => dim,
        }
    }
    /// Values per action in a view.
    pub fn view_dim(self) -> usize {
        match self {
            ActionCoding::Discrete { n } => n,
            ActionCoding::Continuous { dim } => dim,
        }
    }
    /// A stored action as a view writes it.
    fn write(self, stored: &[f32], out: &mut Vec<f32>) {
        match self {
            ActionCoding::Discrete { n } => {
                let a = stored[0] as usize;
                out.extend((0..n).map(|i| if i == a { 1.0 } else { 0.0 }));
            }
            ActionCoding::Continuous { .. } => out.extend_from_slice(stored),
        }
    }
    /// How an env action is stored.
    pub fn store(self, a: &envs::Action) -> Vec<f32> {
        match a {
            envs::Action::Discrete(i) => vec![*i as f32],
            other => other.to_f64().iter().map(|&v| v as f32).collect(),
        }
    }
}

/// Where a view's parts come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ViewLayout {
    /// Constant delays (and i.i.d. staleness at its bound k): rows are env steps,
    /// x_d = (s_{max(0, k−Δ)}, a_{d−Δ}, …, a_{d−1}) with Δ = Δo + Δa, d = k − Δa.
    Constant {
        /// Δo, the observation delay in steps.
        obs_delay: usize,
        /// Δa, the action delay in steps.
        action_delay: usize,
    },
    /// Random delays with monotone arrival: rows are agent steps t with their received
    /// observation o_t and delays; x_t = (o_t, a_{t−K}, …, a_{t−1}).
    Random {
        /// K, the number of sent actions a view keeps (the delay buffer's length).
        buffer_len: usize,
    },
}

impl ViewLayout {
    /// Actions in a view (Δ, or K).
    pub fn actions_in_view(self) -> usize {
        match self {
            ViewLayout::Constant {
                obs_delay,
                action_delay,
            } => obs_delay + action_delay,
            ViewLayout::Random { buffer_len } => buffer_len,
        }
    }
    /// How many rows back a row's views reach.
    fn history(self) -> u64 {
        self.actions_in_view() as u64
    }
}

/// SUNRISE's bootstrap masks (algorithms.md §5): one Bernoulli(p) bit per ensemble member,
/// drawn when a row is stored (at least one bit set).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BootstrapMasks {
    /// Ensemble members, one mask bit each (1 to 64).
    pub members: usize,
    /// The probability that a member's bit is set (each member trains on a row with probability p).
    pub p: f64,
}

/// What a learner samples. Rewards, actions, flags and discounts always come.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Columns {
    /// The agent's augmented views x_d and x_{d+m}.
    pub view: bool,
    /// The true states ŝ_d and ŝ_{d+m} (hindsight; BPQL's critic, VDPO's reference, …).
    pub state: bool,
    /// AD-RL's auxiliary views x^τ_d and x^τ_{d+m} with this shorter delay Δτ.
    pub aux_view: Option<usize>,
    /// SUNRISE's per-member bootstrap masks, stored with every row (`Batch::masks`).
    pub bootstrap: Option<BootstrapMasks>,
    /// DC/AC's sub-trajectories of K consecutive rows (`Replay::sample_windows`): a row can
    /// start a sample once K rows follow it in its episode (or the episode has ended).
    pub window: Option<usize>,
    /// Features of this width that the learner computed from the view of each decision when
    /// it acted (a frozen belief's forecast ŝ_d: DFBT-SAC, D-SAC), stored with the row, and
    /// those of the next decision: a sample gets f_d and f_{d+m}.
    #[serde(default)]
    pub features: Option<usize>,
    /// The true states the view x_d has not seen, s_{k−c+1}, …, s_k (c = min(k, Δ) actions
    /// in flight), left-aligned in `[B, Δ, |S|]` with their count c per sample: the targets
    /// of a belief over the view (VDPO's belief head, §13) and the states at which each of
    /// its positions is cloned. Constant observation delays only (no action delay).
    #[serde(default)]
    pub unseen_states: bool,
}

/// Prioritised replay's priority of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Priority {
    /// p = |δ| + eps
    Proportional {
        /// Added to |δ| so that no row's priority is 0 (default 1e-6).
        eps: f64,
    },
    /// p = 1 / rank(|δ|)
    RankBased,
}

/// A replay's shape and sampling settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayConfig {
    /// Rows kept (older ones are overwritten).
    pub capacity: usize,
    /// Size of a row's state (the true state, or the observation under random delays).
    pub state_dim: usize,
    /// How actions are stored and written into views.
    pub action: ActionCoding,
    /// How views are rebuilt from rows (constant or random delays).
    pub layout: ViewLayout,
    /// The n of n-step returns (≥ 1): a sample sums up to n consecutive rewards.
    pub n_step: usize,
    /// Draw each sample's length m uniformly from 1..=n instead of m = n (DFBT-SAC's
    /// multi-step bootstrapping, algorithms.md §14: every start stores windows of lengths
    /// 1..n, which uniform sampling over (start, length) is).
    #[serde(default)]
    pub n_step_uniform: bool,
    /// The discount γ of the n-step returns and of the bootstrap discount γ^m.
    pub gamma: f64,
    /// The columns a batch carries (declared by the learner).
    pub columns: Columns,
    /// Prioritised sampling: α and the priority rule (None: uniform).
    pub prioritized: Option<(f64, Priority)>,
    /// Seeds the bootstrap-mask draws.
    pub seed: u64,
}

/// One row as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct Row<'a> {
    /// The state s_k the action met (under random delays: the observation the agent received).
    pub state: &'a [f32],
    /// As `ActionCoding::store` gives it.
    pub action: &'a [f32],
    /// The reward of the (state, action) pair, as the loop stores it (scaled, possibly noised).
    pub reward: f32,
    /// The state s_{k+1} after the step.
    pub next_state: &'a [f32],
    /// A true terminal: no bootstrap through it.
    pub terminated: bool,
    /// The episode ended after this step by a time limit (or the recording's end): it bootstraps,
    /// unless the loop stores truncations as terminal.
    pub truncated: bool,
    /// May this row start a sample (false for start and warm-up steps)?
    pub sampleable: bool,
    /// Random layout: the (α, κ, β) of this step's view and of the next one.
    pub delays: [u16; 3],
    /// Random layout: the (α, κ, β) of the next step's view.
    pub next_delays: [u16; 3],
    /// With `Columns::features`: the features of this row's decision and of the next one
    /// (empty otherwise).
    pub features: &'a [f32],
    /// With `Columns::features`: the features of the next decision.
    pub next_features: &'a [f32],
}

/// A sampled batch: the columns the learner declared, as tensors with one row per sample.
#[derive(Clone, Debug)]
pub struct Batch {
    /// Buffer slots of the samples (for priority updates).
    pub slots: Vec<usize>,
    /// `[B, stored action dim]` (a discrete action as its index).
    pub actions: Tensor,
    /// R^(m) `[B, 1]`.
    pub rewards: Tensor,
    /// Terminal flag of the window's last row, `[B, 1]`.
    pub dones: Tensor,
    /// γ^m `[B, 1]`.
    pub discounts: Tensor,
    /// Prioritised replay's importance weights `[B, 1]`.
    pub weights: Option<Tensor>,
    /// `Columns::view`: the augmented views x_d, `[B, view_len]`.
    pub view: Option<Tensor>,
    /// `Columns::view`: the views x_{d+m} bootstrapped from, `[B, view_len]`.
    pub next_view: Option<Tensor>,
    /// `Columns::state`: the true states s_d, `[B, |S|]`.
    pub state: Option<Tensor>,
    /// `Columns::state`: the true states s_{d+m}, `[B, |S|]`.
    pub next_state: Option<Tensor>,
    /// `Columns::aux_view`: AD-RL's auxiliary views x^τ_d, `[B, aux view len]`.
    pub aux_view: Option<Tensor>,
    /// `Columns::aux_view`: the auxiliary views x^τ_{d+m}.
    pub next_aux_view: Option<Tensor>,
    /// Random layout: (α, κ, β) of x and of the next view.
    pub delays: Option<Vec<[u16; 3]>>,
    /// Random layout: (α, κ, β) of the view bootstrapped from.
    pub next_delays: Option<Vec<[u16; 3]>>,
    /// Bootstrap masks `[B, members]` of 0/1.
    pub masks: Option<Tensor>,
    /// `Columns::features`: f_d and f_{d+m} `[B, width]`.
    pub features: Option<Tensor>,
    /// `Columns::features`: the next decision's features f_{d+m}, `[B, width]`.
    pub next_features: Option<Tensor>,
    /// `Columns::unseen_states`: `[B, Δ, |S|]`, zeros past each sample's count.
    pub unseen_states: Option<Tensor>,
    /// How many of a sample's unseen states are real (c = min(k, Δ)).
    pub unseen_counts: Option<Vec<usize>>,
}

macro_rules! column {
    ($name:ident, $what:literal) => {
        #[doc = concat!(
            "The batch's ",
            $what,
            " (the field of the same name); panics if the learner did not declare that column."
        )]
        #[track_caller]
        pub fn $name(&self) -> &Tensor {
            self.$name.as_ref().unwrap_or_else(|| {
                panic!(concat!(
                    "the batch has no ",
                    $what,
                    ": the learner did not declare that column"
                ))
            })
        }
    };
}

impl Batch {
    column!(view, "view");
    column!(next_view, "next view");
    column!(state, "true state");
    column!(next_state, "next true state");
    column!(aux_view, "auxiliary view");
    column!(next_aux_view, "next auxiliary view");
    column!(features, "features column");
    column!(next_features, "next features column");
    column!(unseen_states, "unseen-states column");
    /// The number of samples B.
    pub fn len(&self) -> usize {
        self.slots.len()
    }
    /// True for a batch of no samples.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }
    /// The discrete actions as indices.
    pub fn discrete_actions(&self) -> Vec<usize> {
        self.actions
            .data()
            .iter()
            .map(|&a| a.round() as usize)
            .collect()
    }
}

/// One stored row as a true transition (`Replay::export_rows`).
#[derive(Clone, Debug, PartialEq)]
pub struct ExportedRow<'a> {
    /// The state s_k the action met.
    pub state: &'a [f32],
    /// The action as stored (a discrete action as its index).
    pub action: &'a [f32],
    /// The reward of the (state, action) pair, as it was stored.
    pub reward: f32,
    /// The state s_{k+1} after the step.
    pub next_state: &'a [f32],
    /// A true terminal after this step.
    pub terminated: bool,
    /// A time-limit truncation after this step.
    pub truncated: bool,
    /// The first row of its episode (or the oldest row kept).
    pub start: bool,
}

/// Sampled sub-trajectories (DC/AC): x_0 … x_K, a_0 … a_{K−1} and the rewards r_1 … r_K
/// received after them; past a window's end its last view (and zero rewards) repeat.
#[derive(Clone, Debug)]
pub struct Windows {
    /// Buffer slots of the windows' first rows.
    pub slots: Vec<usize>,
    /// K + 1 tensors `[B, view]`: x_i of every sample.
    pub views: Vec<Tensor>,
    /// K tensors `[B, stored action]`.
    pub actions: Vec<Tensor>,
    /// K vectors of B rewards: the reward row i of the window received (0 past its end).
    pub rewards: Vec<Vec<f32>>,
    /// K + 1 vectors of B (α, κ, β): the delays of x_i (constant delays: (Δo, 0, Δa)).
    pub delays: Vec<Vec<[u16; 3]>>,
    /// Rows in each window, m ≤ K (shorter only where the episode ended).
    pub lengths: Vec<usize>,
    /// Is a window's last row a true terminal?
    pub dones: Vec<bool>,
}

const TERMINATED: u8 = 1;
const TRUNCATED: u8 = 2;
const SAMPLEABLE: u8 = 4;
const AVAILABLE: u8 = 8;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Episode {
    serial: u64,
    /// Logical index of its first row.
    first: u64,
    rows: u64,
    ended: bool,
    /// The views' Δ (or K) start actions, view-encoded.
    start_actions: Vec<f32>,
    masked: bool,
}

impl Episode {
    fn last(&self) -> u64 {
        self.first + self.rows - 1
    }
}

struct Per {
    alpha: f64,
    kind: Priority,
    sums: SumTree,
    mins: MinTree,
    /// |δ| (or the initial max priority) per slot, before the α power.
    raw: Vec<f64>,
    max_raw: f64,
    ranks_stale: bool,
}

/// The replay buffer (see the module docs).
pub struct Replay {
    cfg: ReplayConfig,
    states: Vec<f32>,
    next_states: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    flags: Vec<u8>,
    episode_of: Vec<u64>,
    /// Random layout only: 3 per row.
    delays: Vec<u16>,
    next_delays: Vec<u16>,
    /// Bootstrap masks only.
    masks: Vec<u64>,
    /// Features only: f_d and f_{d+1} per row.
    features: Vec<f32>,
    next_features: Vec<f32>,
    /// Rows ever written; the oldest kept row is `written − len`.
    written: u64,
    len: usize,
    episodes: VecDeque<Episode>,
    next_serial: u64,
    available: usize,
    per: Option<Per>,
    /// PER's β for the next sample.
    beta: f64,
    mask_rng: Xoshiro256PlusPlus,
}

impl Replay {
    /// An empty buffer with room for `cfg.capacity` rows, all arrays allocated up front.
    ///
    /// Panics if the capacity or `n_step` is 0, with more than 64 bootstrap members, or with the
    /// unseen-states column on anything but a constant observation delay without action delay.
    #[track_caller]
    pub fn new(cfg: ReplayConfig) -> Self {
        assert!(cfg.capacity > 0, "Replay: capacity must be > 0");
        assert!(cfg.n_step >= 1, "Replay: n_step must be >= 1");
        if let Some(m) = cfg.columns.bootstrap {
            assert!(
                (1..=64).contains(&m.members),
                "Replay: 1 to 64 bootstrap members"
            );
        }
        let c = cfg.capacity;
        let random = matches!(cfg.layout, ViewLayout::Random { .. });
        assert!(
            !cfg.columns.unseen_states
                || matches!(cfg.layout, ViewLayout::Constant { action_delay: 0, obs_delay } if obs_delay > 0),
            "Replay: the unseen-states column needs a constant observation delay and no action delay"
        );
        let per = cfg.prioritized.map(|(alpha, kind)| Per {
            alpha,
            kind,
            sums: SumTree::new(c),
            mins: MinTree::new(c),
            raw: vec![0.0; c],
            max_raw: 1.0,
            ranks_stale: false,
        });
        Replay {
            states: vec![0.0; c * cfg.state_dim],
            next_states: vec![0.0; c * cfg.state_dim],
            actions: vec![0.0; c * cfg.action.stored_dim()],
            rewards: vec![0.0; c],
            flags: vec![0; c],
            episode_of: vec![0; c],
            delays: if random { vec![0; 3 * c] } else { Vec::new() },
            next_delays: if random { vec![0; 3 * c] } else { Vec::new() },
            masks: if cfg.columns.bootstrap.is_some() {
                vec![0; c]
            } else {
                Vec::new()
            },
            features: vec![0.0; c * cfg.columns.features.unwrap_or(0)],
            next_features: vec![0.0; c * cfg.columns.features.unwrap_or(0)],
            written: 0,
            len: 0,
            episodes: VecDeque::new(),
            next_serial: 0,
            available: 0,
            per,
            beta: 1.0,
            mask_rng: Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0xB007_57A9),
            cfg,
        }
    }

    /// The configuration the buffer was built with.
    pub fn config(&self) -> &ReplayConfig {
        &self.cfg
    }
    /// Rows stored.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True if no row is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The most rows the buffer keeps (`ReplayConfig::capacity`).
    pub fn capacity(&self) -> usize {
        self.cfg.capacity
    }
    /// Rows a sample can start at now.
    pub fn available(&self) -> usize {
        self.available
    }
    /// Bytes the buffer holds per row (every per-row array; episodes' start actions are
    /// extra, Δ actions per episode).
    pub fn bytes_per_row(&self) -> usize {
        let c = self.cfg.capacity;
        let per_row = 4 * (self.states.len() + self.next_states.len() + self.actions.len())
            + 4 * self.rewards.len()
            + self.flags.len()
            + 8 * self.episode_of.len()
            + 2 * (self.delays.len() + self.next_delays.len())
            + 8 * self.masks.len()
            + 4 * (self.features.len() + self.next_features.len())
            + self.per.as_ref().map_or(0, |p| 8 * p.raw.len() + 16 * c);
        per_row / c
    }
    /// Bytes of the episodes' start actions currently kept.
    pub fn episode_bytes(&self) -> usize {
        self.episodes
            .iter()
            .map(|e| 4 * e.start_actions.len() + std::mem::size_of::<Episode>())
            .sum()
    }
    /// Values in a view x (with `ViewLayout::Random`, the delays' one-hots included).
    pub fn view_len(&self) -> usize {
        let k = self.cfg.layout.actions_in_view();
        let extra = match self.cfg.layout {
            ViewLayout::Constant { .. } => 0,
            ViewLayout::Random { .. } => 2 * k,
        };
        self.cfg.state_dim + k * self.cfg.action.view_dim() + extra
    }
    /// Sets prioritised replay's β for the next samples.
    pub fn set_beta(&mut self, beta: f64) {
        self.beta = beta;
    }

    fn oldest(&self) -> u64 {
        self.written - self.len as u64
    }
    fn slot(&self, l: u64) -> usize {
        (l % self.cfg.capacity as u64) as usize
    }
    fn episode(&self, serial: u64) -> &Episode {
        let front = self
            .episodes
            .front()
            .expect("a stored row has its episode")
            .serial;
        &self.episodes[(serial - front) as usize]
    }

    /// Starts an episode whose views begin with `start_actions` (Δ or K view-encoded
    /// actions; `masked`: they are padding). An episode still open is closed first.
    #[track_caller]
    pub fn begin_episode(&mut self, start_actions: Vec<f32>, masked: bool) {
        let want = self.cfg.layout.actions_in_view() * self.cfg.action.view_dim();
        assert_eq!(
            start_actions.len(),
            want,
            "Replay::begin_episode: {} start-action values, the layout needs {want}",
            start_actions.len()
        );
        self.end_episode();
        self.episodes.push_back(Episode {
            serial: self.next_serial,
            first: self.written,
            rows: 0,
            ended: false,
            start_actions,
            masked,
        });
        self.next_serial += 1;
    }

    /// Closes the current episode: its last rows' shorter windows become sampleable.
    pub fn end_episode(&mut self) {
        let Some(e) = self.episodes.back_mut() else {
            return;
        };
        if e.ended {
            return;
        }
        e.ended = true;
        if e.rows == 0 {
            self.episodes.pop_back();
            return;
        }
        let (first, last) = (e.first, e.last());
        let n = self.horizon();
        let start = first
            .max((last + 1).saturating_sub(n - 1))
            .max(self.oldest());
        for l in start..=last {
            self.refresh(l);
        }
    }

    /// Appends a row to the current episode (overwriting the oldest row when full).
    #[track_caller]
    pub fn push(&mut self, row: &Row) {
        let (sd, ad) = (self.cfg.state_dim, self.cfg.action.stored_dim());
        assert!(
            row.state.len() == sd && row.next_state.len() == sd && row.action.len() == ad,
            "Replay::push: state {} / next state {} / action {} values, the buffer holds {sd} and {ad}",
            row.state.len(),
            row.next_state.len(),
            row.action.len()
        );
        let open = self.episodes.back().is_some_and(|e| !e.ended);
        assert!(open, "Replay::push: no open episode (call begin_episode)");
        let l = self.written;
        let slot = self.slot(l);
        // the oldest row goes: it and every row whose views reach back to it stop being
        // sampleable
        let evicted = (self.len == self.cfg.capacity).then(|| {
            let o = self.oldest();
            self.set_available(o, false);
            (o, self.episode_of[slot])
        });
        self.states[slot * sd..(slot + 1) * sd].copy_from_slice(row.state);
        self.next_states[slot * sd..(slot + 1) * sd].copy_from_slice(row.next_state);
        self.actions[slot * ad..(slot + 1) * ad].copy_from_slice(row.action);
        self.rewards[slot] = row.reward;
        self.flags[slot] = (if row.terminated { TERMINATED } else { 0 })
            | (if row.truncated { TRUNCATED } else { 0 })
            | (if row.sampleable { SAMPLEABLE } else { 0 });
        let serial = self.episodes.back().unwrap().serial;
        self.episode_of[slot] = serial;
        if !self.delays.is_empty() {
            self.delays[3 * slot..3 * slot + 3].copy_from_slice(&row.delays);
            self.next_delays[3 * slot..3 * slot + 3].copy_from_slice(&row.next_delays);
        }
        if let Some(w) = self.cfg.columns.features {
            assert!(
                row.features.len() == w && row.next_features.len() == w,
                "Replay::push: {} / {} feature values, the features column is {w} wide",
                row.features.len(),
                row.next_features.len()
            );
            self.features[slot * w..(slot + 1) * w].copy_from_slice(row.features);
            self.next_features[slot * w..(slot + 1) * w].copy_from_slice(row.next_features);
        }
        if let Some(m) = self.cfg.columns.bootstrap {
            let mut bits = 0u64;
            for i in 0..m.members {
                if self.mask_rng.random_bool(m.p) {
                    bits |= 1 << i;
                }
            }
            if bits == 0 {
                bits = 1 << self.mask_rng.random_range(0..m.members);
            }
            self.masks[slot] = bits;
        }
        self.written += 1;
        self.len = (self.len + 1).min(self.cfg.capacity);
        self.episodes.back_mut().unwrap().rows += 1;
        if let Some((o, serial_o)) = evicted {
            let (first, last, ended) = {
                let e = self.episode(serial_o);
                (e.first, e.last(), e.ended)
            };
            for l2 in (o + 1)..=(o + self.cfg.layout.history()).min(last) {
                self.refresh(l2);
            }
            if last == o && ended && first <= o {
                self.episodes.pop_front();
            }
        }
        // the row whose n-step window (or sub-trajectory) this row completes
        let n = self.horizon();
        let first = self.episodes.back().unwrap().first;
        if l + 1 >= n && l + 1 - n >= first {
            self.refresh(l + 1 - n);
        }
    }

    /// Can a sample start at logical row `l` now?
    fn can_start(&self, l: u64) -> bool {
        if l < self.oldest() || l >= self.written {
            return false;
        }
        let slot = self.slot(l);
        if self.flags[slot] & SAMPLEABLE == 0 {
            return false;
        }
        let e = self.episode(self.episode_of[slot]);
        let complete = e.ended || l + self.horizon() - 1 <= e.last();
        let history = e.first.max(l.saturating_sub(self.cfg.layout.history()));
        complete && history >= self.oldest()
    }

    /// Rows a sample spans at most: the n-step window or the declared sub-trajectory.
    fn horizon(&self) -> u64 {
        self.cfg.n_step.max(self.cfg.columns.window.unwrap_or(1)) as u64
    }

    fn refresh(&mut self, l: u64) {
        let ok = self.can_start(l);
        self.set_available(l, ok);
    }

    fn set_available(&mut self, l: u64, on: bool) {
        let slot = self.slot(l);
        let was = self.flags[slot] & AVAILABLE != 0;
        if was == on {
            return;
        }
        if on {
            self.flags[slot] |= AVAILABLE;
            self.available += 1;
        } else {
            self.flags[slot] &= !AVAILABLE;
            self.available -= 1;
        }
        if let Some(per) = &mut self.per {
            if on {
                per.raw[slot] = per.max_raw;
                match per.kind {
                    Priority::Proportional { eps } => {
                        let v = libm::pow(per.max_raw + eps, per.alpha);
                        per.sums.set(slot, v);
                        per.mins.set(slot, v);
                    }
                    Priority::RankBased => per.ranks_stale = true,
                }
            } else {
                per.sums.set(slot, 0.0);
                per.mins.set(slot, f64::INFINITY);
                if per.kind == Priority::RankBased {
                    per.ranks_stale = true;
                }
            }
        }
    }

    /// Draws `batch` samples: uniformly over the available rows, or by priority.
    #[track_caller]
    pub fn sample(&mut self, batch: usize, rng: &mut impl Rng) -> Batch {
        assert!(
            self.available > 0,
            "Replay::sample: no row is available yet"
        );
        let (slots, weights) = match self.per.is_some() {
            false => {
                let (lo, n) = (self.oldest(), self.len as u64);
                let mut slots = Vec::with_capacity(batch);
                while slots.len() < batch {
                    let l = lo + rng.random_range(0..n);
                    let slot = self.slot(l);
                    if self.flags[slot] & AVAILABLE != 0 {
                        slots.push(slot);
                    }
                }
                (slots, None)
            }
            true => {
                let (slots, w) = self.sample_prioritized(batch, rng);
                (slots, Some(w))
            }
        };
        let lengths = self.cfg.n_step_uniform.then(|| {
            (0..slots.len())
                .map(|_| 1 + rng.random_range(0..self.cfg.n_step as u64))
                .collect::<Vec<_>>()
        });
        let mut b = self.gather_lengths(&slots, lengths.as_deref());
        b.weights = weights;
        b
    }

    /// "Sequential state" sampling (Kumar 2020, the IB thesis's Tables 4.17/4.18: training on
    /// k consecutive transitions): `windows` windows of `k` consecutive rows of one episode,
    /// concatenated window by window (so up to `windows · k` samples, each with the declared
    /// columns and its own n-step return, as [`Replay::sample`] gives them).
    ///
    /// A window's start is drawn uniformly among the available rows, as `sample` draws; the
    /// window is then the `k` available rows of that episode from there, shifted back where
    /// fewer than `k` follow: start = max(first, min(l, last − k + 1)) over the run of
    /// available rows [first, last] around the drawn row l. It is shorter than `k` only when
    /// that run is. Windows therefore never cross an episode's end, a row still waiting for
    /// its n-step window (the write head) or a row whose history was overwritten.
    ///
    /// Panics with no available row, `k` = 0 or under prioritised replay (whose priorities
    /// and weights are per row; run configs refuse the combination).
    #[track_caller]
    pub fn sample_sequences(&mut self, windows: usize, k: usize, rng: &mut impl Rng) -> Batch {
        assert!(k >= 1, "Replay::sample_sequences: windows need k >= 1 rows");
        assert!(
            self.per.is_none(),
            "Replay::sample_sequences: prioritised replay samples rows, not windows"
        );
        assert!(
            self.available > 0,
            "Replay::sample_sequences: no row is available yet"
        );
        let (lo, n) = (self.oldest(), self.len as u64);
        let k = k as u64;
        let available = |l: u64| self.flags[self.slot(l)] & AVAILABLE != 0;
        let mut slots = Vec::with_capacity(windows * k as usize);
        let mut drawn = 0;
        while drawn < windows {
            let l = lo + rng.random_range(0..n);
            if !available(l) {
                continue;
            }
            drawn += 1;
            let e = self.episode(self.episode_of[self.slot(l)]);
            // forwards up to k rows within the episode's available run, then backwards
            // for the rest (never before the episode's first row or the oldest kept one)
            let mut last = l;
            while last - l + 1 < k && last < e.last() && available(last + 1) {
                last += 1;
            }
            let mut first = l;
            while last - first + 1 < k && first > e.first.max(lo) && available(first - 1) {
                first -= 1;
            }
            slots.extend((first..=last).map(|r| self.slot(r)));
        }
        let lengths = self.cfg.n_step_uniform.then(|| {
            (0..slots.len())
                .map(|_| 1 + rng.random_range(0..self.cfg.n_step as u64))
                .collect::<Vec<_>>()
        });
        self.gather_lengths(&slots, lengths.as_deref())
    }

    fn refresh_ranks(&mut self) {
        let flags = &self.flags;
        let per = self.per.as_mut().expect("prioritised");
        if !per.ranks_stale {
            return;
        }
        let mut order: Vec<usize> = (0..flags.len())
            .filter(|&i| flags[i] & AVAILABLE != 0)
            .collect();
        // rank 1 = largest |δ|; ties broken by slot for determinism
        order.sort_by(|&a, &b| per.raw[b].total_cmp(&per.raw[a]).then(a.cmp(&b)));
        for (rank, &i) in order.iter().enumerate() {
            let v = libm::pow(1.0 / (rank + 1) as f64, per.alpha);
            per.sums.set(i, v);
            per.mins.set(i, v);
        }
        per.ranks_stale = false;
    }

    /// P(slot) under prioritised replay (exact, from the trees).
    pub fn probability(&mut self, slot: usize) -> f64 {
        self.refresh_ranks();
        let per = self.per.as_ref().expect("prioritised replay");
        per.sums.get(slot) / per.sums.total()
    }

    fn sample_prioritized(&mut self, batch: usize, rng: &mut impl Rng) -> (Vec<usize>, Tensor) {
        self.refresh_ranks();
        let n = self.available as f64;
        let beta = self.beta;
        let per = self.per.as_ref().unwrap();
        let total = per.sums.total();
        let segment = total / batch as f64;
        let max_w = libm::pow(n * per.mins.min() / total, -beta);
        let mut slots = Vec::with_capacity(batch);
        let mut w = Vec::with_capacity(batch);
        for k in 0..batch {
            let mass = segment * (k as f64 + rng.random::<f64>());
            let i = per.sums.find(mass);
            let p = per.sums.get(i) / total;
            slots.push(i);
            w.push((libm::pow(n * p, -beta) / max_w) as f32);
        }
        (slots, Tensor::from_vec([batch, 1], w))
    }

    /// Writes back |δ| of sampled slots (prioritised replay; nothing for uniform).
    pub fn update_priorities(&mut self, slots: &[usize], td_errors: &[f64]) {
        let flags = &self.flags;
        let Some(per) = &mut self.per else {
            return;
        };
        for (&i, &d) in slots.iter().zip(td_errors) {
            let d = d.abs();
            per.raw[i] = d;
            per.max_raw = per.max_raw.max(d);
            if flags[i] & AVAILABLE == 0 {
                continue;
            }
            match per.kind {
                Priority::Proportional { eps } => {
                    let v = libm::pow(d + eps, per.alpha);
                    per.sums.set(i, v);
                    per.mins.set(i, v);
                }
                Priority::RankBased => per.ranks_stale = true,
            }
        }
    }

    /// The state at episode step `j` (0 ≤ j ≤ rows: row j's state, or the last row's next
    /// state).
    fn state_at(&self, e: &Episode, j: u64) -> &[f32] {
        let sd = self.cfg.state_dim;
        if j < e.rows {
            let s = self.slot(e.first + j);
            &self.states[s * sd..(s + 1) * sd]
        } else {
            let s = self.slot(e.last());
            &self.next_states[s * sd..(s + 1) * sd]
        }
    }

    /// The actions of decisions `from..to` of episode `e` in view encoding: start actions for
    /// decisions < 0, then the actions of rows `i + row_offset`, copied as whole runs of the
    /// ring (an episode's rows are contiguous but at the wrap).
    fn write_actions(&self, e: &Episode, from: i64, to: i64, row_offset: i64, out: &mut Vec<f32>) {
        let vd = self.cfg.action.view_dim();
        let starts = self.cfg.layout.actions_in_view() as i64;
        if from < 0 {
            // (a start step's own views, d < 0, reach before the start actions: they are
            // never sampled, and padded with the first start action here)
            let below = (-starts - from).clamp(0, to - from) as usize;
            for _ in 0..below {
                out.extend_from_slice(&e.start_actions[..vd]);
            }
            let a = (from + starts).max(0) as usize;
            let b = (to.min(0) + starts).max(0) as usize;
            out.extend_from_slice(&e.start_actions[a * vd..b.max(a) * vd]);
        }
        let from = from.max(0);
        if from >= to {
            return;
        }
        let ad = self.cfg.action.stored_dim();
        let cap = self.cfg.capacity;
        let mut l = e.first + (from + row_offset) as u64;
        let mut n = (to - from) as usize;
        while n > 0 {
            let s = self.slot(l);
            let run = n.min(cap - s);
            let rows = &self.actions[s * ad..(s + run) * ad];
            match self.cfg.action {
                ActionCoding::Continuous { .. } => out.extend_from_slice(rows),
                ActionCoding::Discrete { .. } => {
                    for a in rows.chunks_exact(ad) {
                        self.cfg.action.write(a, out);
                    }
                }
            }
            l += run as u64;
            n -= run;
        }
    }

    /// The view with delay `delay` at episode step `k` (constant layout: k = env step of
    /// decision d = k − Δa; random layout: agent step k).
    fn write_view(&self, e: &Episode, k: u64, delay: usize, out: &mut Vec<f32>) {
        match self.cfg.layout {
            ViewLayout::Constant { action_delay, .. } => {
                out.extend_from_slice(self.state_at(e, k.saturating_sub(delay as u64)));
                let d = k as i64 - action_delay as i64;
                self.write_actions(e, d - delay as i64, d, action_delay as i64, out);
            }
            ViewLayout::Random { buffer_len } => {
                out.extend_from_slice(self.state_at(e, k));
                let t = k as i64;
                self.write_actions(e, t - buffer_len as i64, t, 0, out);
                // one-hot(α) and one-hot(κ) of length K, as `AgentView::augmented` has them
                let [alpha, kappa, _] = self.delays_at(e, k);
                let one_hot = |v: u16, out: &mut Vec<f32>| {
                    out.extend((0..buffer_len).map(|i| if i == v as usize { 1.0 } else { 0.0 }))
                };
                one_hot(alpha, out);
                one_hot(kappa, out);
            }
        }
    }

    fn delays_at(&self, e: &Episode, j: u64) -> [u16; 3] {
        let (s, src) = if j < e.rows {
            (self.slot(e.first + j), &self.delays)
        } else {
            (self.slot(e.last()), &self.next_delays)
        };
        [src[3 * s], src[3 * s + 1], src[3 * s + 2]]
    }

    /// The samples starting at `slots`, with the declared columns.
    #[track_caller]
    pub fn gather(&self, slots: &[usize]) -> Batch {
        self.gather_lengths(slots, None)
    }

    /// As `gather`, each sample at most `lengths[i]` rows long (else n).
    #[track_caller]
    fn gather_lengths(&self, slots: &[usize], lengths: Option<&[u64]>) -> Batch {
        let b = slots.len();
        let cols = self.cfg.columns;
        let (sd, ad) = (self.cfg.state_dim, self.cfg.action.stored_dim());
        let n = self.cfg.n_step as u64;
        let oldest = self.oldest();
        let cap = self.cfg.capacity as u64;
        let view_len = self.view_len();
        let mut actions = Vec::with_capacity(b * ad);
        let (mut rewards, mut dones, mut discounts) = (
            Vec::with_capacity(b),
            Vec::with_capacity(b),
            Vec::with_capacity(b),
        );
        let cap_of = |on: bool, w: usize| Vec::with_capacity(if on { b * w } else { 0 });
        let (mut view, mut next_view) = (cap_of(cols.view, view_len), cap_of(cols.view, view_len));
        let (mut state, mut next_state) = (cap_of(cols.state, sd), cap_of(cols.state, sd));
        let aux_len = cols
            .aux_view
            .map_or(0, |tau| sd + tau * self.cfg.action.view_dim());
        let (mut aux, mut next_aux) = (
            cap_of(cols.aux_view.is_some(), aux_len),
            cap_of(cols.aux_view.is_some(), aux_len),
        );
        let random = matches!(self.cfg.layout, ViewLayout::Random { .. });
        let (mut delays, mut next_delays) = (Vec::new(), Vec::new());
        let mut masks = Vec::new();
        let fw = cols.features.unwrap_or(0);
        let (mut feats, mut next_feats) = (cap_of(fw > 0, fw), cap_of(fw > 0, fw));
        let obs_delay = match self.cfg.layout {
            ViewLayout::Constant { obs_delay, .. } => obs_delay,
            ViewLayout::Random { .. } => 0,
        };
        let mut unseen = cap_of(cols.unseen_states, obs_delay * sd);
        let mut unseen_counts = Vec::new();
        let delta = self.cfg.layout.actions_in_view();
        for (i, &slot) in slots.iter().enumerate() {
            let n = lengths.map_or(n, |ls| ls[i]);
            // the logical index of this slot
            let base = oldest - oldest % cap + slot as u64;
            let l = if base < oldest { base + cap } else { base };
            assert!(l < self.written, "Replay::gather: slot {slot} holds no row");
            let e = self.episode(self.episode_of[slot]);
            let k = l - e.first;
            let m = n.min(e.last() - l + 1);
            let mut ret = 0.0f64;
            let mut g = 1.0f64;
            for i in 0..m {
                ret += g * self.rewards[self.slot(l + i)] as f64;
                g *= self.cfg.gamma;
            }
            let end = self.slot(l + m - 1);
            rewards.push(ret as f32);
            dones.push(if self.flags[end] & TERMINATED != 0 {
                1.0
            } else {
                0.0
            });
            discounts.push(g as f32);
            actions.extend_from_slice(&self.actions[slot * ad..(slot + 1) * ad]);
            if cols.view {
                self.write_view(e, k, delta, &mut view);
                self.write_view(e, k + m, delta, &mut next_view);
            }
            if cols.state {
                state.extend_from_slice(self.state_at(e, k));
                next_state.extend_from_slice(self.state_at(e, k + m));
            }
            if let Some(tau) = cols.aux_view {
                self.write_view(e, k, tau, &mut aux);
                self.write_view(e, k + m, tau, &mut next_aux);
            }
            if random {
                delays.push(self.delays_at(e, k));
                next_delays.push(self.delays_at(e, k + m));
            }
            if let Some(bm) = cols.bootstrap {
                let bits = self.masks[slot];
                masks.extend((0..bm.members).map(|i| ((bits >> i) & 1) as f32));
            }
            if cols.unseen_states {
                // x_d saw s_{k−c}; the actions in flight lead to s_{k−c+1}, …, s_k
                let c = (k as usize).min(obs_delay);
                for i in 0..c as u64 {
                    unseen.extend_from_slice(self.state_at(e, k - c as u64 + 1 + i));
                }
                unseen.resize(unseen.len() + (obs_delay - c) * sd, 0.0);
                unseen_counts.push(c);
            }
            if fw > 0 {
                feats.extend_from_slice(&self.features[slot * fw..(slot + 1) * fw]);
                next_feats.extend_from_slice(&self.next_features[end * fw..(end + 1) * fw]);
            }
        }
        let t = |v: Vec<f32>, w: usize| Tensor::from_vec([b, w], v);
        Batch {
            slots: slots.to_vec(),
            actions: t(actions, ad),
            rewards: t(rewards, 1),
            dones: t(dones, 1),
            discounts: t(discounts, 1),
            weights: None,
            view: cols.view.then(|| t(view, view_len)),
            next_view: cols.view.then(|| t(next_view, view_len)),
            state: cols.state.then(|| t(state, sd)),
            next_state: cols.state.then(|| t(next_state, sd)),
            aux_view: cols.aux_view.map(|_| t(std::mem::take(&mut aux), aux_len)),
            next_aux_view: cols
                .aux_view
                .map(|_| t(std::mem::take(&mut next_aux), aux_len)),
            delays: random.then_some(delays),
            next_delays: random.then_some(next_delays),
            masks: cols
                .bootstrap
                .map(|bm| t(std::mem::take(&mut masks), bm.members)),
            features: cols.features.map(|_| t(std::mem::take(&mut feats), fw)),
            next_features: cols
                .features
                .map(|_| t(std::mem::take(&mut next_feats), fw)),
            unseen_states: cols
                .unseen_states
                .then(|| Tensor::from_vec([b, obs_delay, sd], std::mem::take(&mut unseen))),
            unseen_counts: cols.unseen_states.then_some(unseen_counts),
        }
    }

    /// DC/AC's sub-trajectories (algorithms.md §9): `batch` windows of up to K consecutive
    /// rows of one episode (K = `Columns::window`), starting at available rows drawn
    /// uniformly; a window is shorter than K only where its episode ended.
    #[track_caller]
    pub fn sample_windows(&mut self, batch: usize, rng: &mut impl Rng) -> Windows {
        let k = self
            .cfg
            .columns
            .window
            .expect("Replay::sample_windows: the learner declared no window column");
        assert!(
            self.available > 0,
            "Replay::sample_windows: no row is available yet"
        );
        let (lo, n) = (self.oldest(), self.len as u64);
        let mut starts = Vec::with_capacity(batch);
        while starts.len() < batch {
            let l = lo + rng.random_range(0..n);
            if self.flags[self.slot(l)] & AVAILABLE != 0 {
                starts.push(l);
            }
        }
        let view_len = self.view_len();
        let ad = self.cfg.action.stored_dim();
        let delta = self.cfg.layout.actions_in_view();
        let mut views = vec![Vec::with_capacity(batch * view_len); k + 1];
        let mut actions = vec![Vec::with_capacity(batch * ad); k];
        let mut rewards = vec![Vec::with_capacity(batch); k];
        let mut delays = vec![Vec::with_capacity(batch); k + 1];
        let (mut lengths, mut dones) = (Vec::with_capacity(batch), Vec::with_capacity(batch));
        let constant = match self.cfg.layout {
            // under constant delays the observation of every view was produced by the action
            // Δ slots back: α + β = Δo + Δa
            ViewLayout::Constant {
                obs_delay,
                action_delay,
            } => Some([obs_delay as u16, 0, action_delay as u16]),
            ViewLayout::Random { .. } => None,
        };
        for &l in &starts {
            let e = self.episode(self.episode_of[self.slot(l)]);
            let k0 = l - e.first;
            let m = (k as u64).min(e.last() - l + 1);
            for i in 0..=k as u64 {
                let j = i.min(m);
                self.write_view(e, k0 + j, delta, &mut views[i as usize]);
                delays[i as usize].push(constant.unwrap_or_else(|| self.delays_at(e, k0 + j)));
                if i < k as u64 {
                    let s = self.slot(l + i.min(m - 1));
                    actions[i as usize].extend_from_slice(&self.actions[s * ad..(s + 1) * ad]);
                    rewards[i as usize].push(if i < m { self.rewards[s] } else { 0.0 });
                }
            }
            lengths.push(m as usize);
            dones.push(self.flags[self.slot(l + m - 1)] & TERMINATED != 0);
        }
        let t = |v: Vec<f32>, w: usize| Tensor::from_vec([batch, w], v);
        Windows {
            slots: starts.iter().map(|&l| self.slot(l)).collect(),
            views: views.into_iter().map(|v| t(v, view_len)).collect(),
            actions: actions.into_iter().map(|v| t(v, ad)).collect(),
            rewards,
            delays,
            lengths,
            dones,
        }
    }

    /// The slots of the stored rows, oldest first (for tests and tools).
    pub fn slots_in_order(&self) -> Vec<usize> {
        (self.oldest()..self.written)
            .map(|l| self.slot(l))
            .collect()
    }
    /// Every stored row, oldest first, as true transitions (`dataset make --kind
    /// medium-replay`): (state, stored action, reward, next state, terminated, truncated,
    /// episode start). A row is an episode start when it is its episode's first row or the
    /// oldest row kept; the newest row of a still open episode is marked truncated (the
    /// recording stops there).
    pub fn export_rows(&self) -> Vec<ExportedRow<'_>> {
        let (sd, ad) = (self.cfg.state_dim, self.cfg.action.stored_dim());
        let mut out: Vec<ExportedRow> = Vec::with_capacity(self.len);
        for l in self.oldest()..self.written {
            let slot = self.slot(l);
            let e = self.episode(self.episode_of[slot]);
            let f = self.flags[slot];
            let open_end = !e.ended && l == e.last();
            out.push(ExportedRow {
                state: &self.states[slot * sd..(slot + 1) * sd],
                action: &self.actions[slot * ad..(slot + 1) * ad],
                reward: self.rewards[slot],
                next_state: &self.next_states[slot * sd..(slot + 1) * sd],
                terminated: f & TERMINATED != 0,
                truncated: f & TRUNCATED != 0 || open_end,
                start: l == e.first || l == self.oldest(),
            });
        }
        out
    }
    /// Can a sample start at `slot` now?
    pub fn is_available(&self, slot: usize) -> bool {
        self.flags[slot] & AVAILABLE != 0
    }

    /// Saves the whole buffer (rows, episodes, availability, priorities, the mask stream).
    pub fn save(&self, path: &Path) -> Result<(), RlError> {
        let mut ar = Archive::new(serde_json::json!({
            "config": self.cfg,
            "written": self.written,
            "len": self.len,
            "next_serial": self.next_serial,
            "available": self.available,
            "beta": self.beta,
            "episodes": self.episodes,
            "mask_rng": self.mask_rng,
        }));
        // the stored rows, oldest first (a ring restored from them is the same ring)
        let order = self.slots_in_order();
        let rows = |src: &[f32], w: usize| -> Vec<f32> {
            order
                .iter()
                .flat_map(|&s| src[s * w..(s + 1) * w].iter().copied())
                .collect()
        };
        let (sd, ad) = (self.cfg.state_dim, self.cfg.action.stored_dim());
        ar.put_f32("states", &rows(&self.states, sd));
        ar.put_f32("next_states", &rows(&self.next_states, sd));
        ar.put_f32("actions", &rows(&self.actions, ad));
        ar.put_f32("rewards", &rows(&self.rewards, 1));
        ar.put_u8(
            "flags",
            &order.iter().map(|&s| self.flags[s]).collect::<Vec<_>>(),
        );
        ar.put_u64(
            "episode_of",
            &order
                .iter()
                .map(|&s| self.episode_of[s])
                .collect::<Vec<_>>(),
        );
        if !self.delays.is_empty() {
            let tri = |src: &[u16]| -> Vec<u16> {
                order
                    .iter()
                    .flat_map(|&s| src[3 * s..3 * s + 3].iter().copied())
                    .collect()
            };
            ar.put_u16("delays", &tri(&self.delays));
            ar.put_u16("next_delays", &tri(&self.next_delays));
        }
        if let Some(w) = self.cfg.columns.features {
            ar.put_f32("features", &rows(&self.features, w));
            ar.put_f32("next_features", &rows(&self.next_features, w));
        }
        if !self.masks.is_empty() {
            ar.put_u64(
                "masks",
                &order.iter().map(|&s| self.masks[s]).collect::<Vec<_>>(),
            );
        }
        if let Some(per) = &self.per {
            ar.meta["per"] = serde_json::json!({
                "max_raw": per.max_raw, "ranks_stale": per.ranks_stale,
            });
            ar.put_f64(
                "raw_priorities",
                &order.iter().map(|&s| per.raw[s]).collect::<Vec<_>>(),
            );
            ar.put_f64(
                "tree_leaves",
                &order.iter().map(|&s| per.sums.get(s)).collect::<Vec<_>>(),
            );
        }
        ar.save(path)
    }

    /// Replaces the contents with those saved at `path`, which must be a replay of the same
    /// configuration.
    pub fn restore(&mut self, path: &Path) -> Result<(), RlError> {
        let mut ar = Archive::load(path)?;
        let bad = |m: String| RlError::Checkpoint {
            path: path.display().to_string(),
            message: m,
        };
        let saved: ReplayConfig = ar.meta_field("config")?;
        if saved != self.cfg {
            return Err(bad(format!(
                "the replay was saved with {saved:?}; this run has {:?}",
                self.cfg
            )));
        }
        let written: u64 = ar.meta_field("written")?;
        let len: usize = ar.meta_field("len")?;
        let episodes: VecDeque<Episode> = ar.meta_field("episodes")?;
        if len > self.cfg.capacity || len as u64 > written {
            return Err(bad(format!(
                "inconsistent replay: {len} rows of {written} written, capacity {}",
                self.cfg.capacity
            )));
        }
        let mut r = Replay::new(self.cfg.clone());
        r.written = written;
        r.len = len;
        r.next_serial = ar.meta_field("next_serial")?;
        r.available = ar.meta_field("available")?;
        r.beta = ar.meta_field("beta")?;
        r.mask_rng = ar.meta_field("mask_rng")?;
        r.episodes = episodes;
        let order = r.slots_in_order();
        let (sd, ad) = (self.cfg.state_dim, self.cfg.action.stored_dim());
        let fill = |dst: &mut [f32], src: Vec<f32>, w: usize| {
            for (k, &s) in order.iter().enumerate() {
                dst[s * w..(s + 1) * w].copy_from_slice(&src[k * w..(k + 1) * w]);
            }
        };
        fill(&mut r.states, ar.take_f32("states", len * sd)?, sd);
        fill(
            &mut r.next_states,
            ar.take_f32("next_states", len * sd)?,
            sd,
        );
        fill(&mut r.actions, ar.take_f32("actions", len * ad)?, ad);
        fill(&mut r.rewards, ar.take_f32("rewards", len)?, 1);
        let flags = ar.take_u8("flags", len)?;
        let episode_of = ar.take_u64("episode_of", len)?;
        for (k, &s) in order.iter().enumerate() {
            r.flags[s] = flags[k];
            r.episode_of[s] = episode_of[k];
        }
        if !r.delays.is_empty() {
            let d = ar.take_u16("delays", 3 * len)?;
            let nd = ar.take_u16("next_delays", 3 * len)?;
            for (k, &s) in order.iter().enumerate() {
                r.delays[3 * s..3 * s + 3].copy_from_slice(&d[3 * k..3 * k + 3]);
                r.next_delays[3 * s..3 * s + 3].copy_from_slice(&nd[3 * k..3 * k + 3]);
            }
        }
        if let Some(w) = self.cfg.columns.features {
            fill(&mut r.features, ar.take_f32("features", len * w)?, w);
            fill(
                &mut r.next_features,
                ar.take_f32("next_features", len * w)?,
                w,
            );
        }
        if !r.masks.is_empty() {
            let m = ar.take_u64("masks", len)?;
            for (k, &s) in order.iter().enumerate() {
                r.masks[s] = m[k];
            }
        }
        // every stored row must belong to a kept episode
        let (lo, hi) = (
            r.episodes.front().map_or(0, |e| e.serial),
            r.episodes.back().map_or(0, |e| e.serial),
        );
        if order
            .iter()
            .any(|&s| r.episodes.is_empty() || r.episode_of[s] < lo || r.episode_of[s] > hi)
        {
            return Err(bad("a row refers to an episode that is not kept".into()));
        }
        let counted = order
            .iter()
            .filter(|&&s| r.flags[s] & AVAILABLE != 0)
            .count();
        if counted != r.available {
            return Err(bad(format!(
                "{counted} rows are flagged available, the header says {}",
                r.available
            )));
        }
        if let Some(per) = &mut r.per {
            #[derive(Deserialize)]
            struct PerMeta {
                max_raw: f64,
                ranks_stale: bool,
            }
            let m: PerMeta = ar.meta_field("per")?;
            per.max_raw = m.max_raw;
            per.ranks_stale = m.ranks_stale;
            let raw = ar.take_f64("raw_priorities", len)?;
            let leaves = ar.take_f64("tree_leaves", len)?;
            for (k, &s) in order.iter().enumerate() {
                let v = leaves[k];
                if !(v >= 0.0 && v.is_finite()) {
                    return Err(bad(format!(
                        "priority {v} of row {k} is not a finite non-negative number"
                    )));
                }
                per.raw[s] = raw[k];
                per.sums.set(s, v);
                if r.flags[s] & AVAILABLE != 0 {
                    per.mins.set(s, v);
                }
            }
        }
        *self = r;
        Ok(())
    }
}
