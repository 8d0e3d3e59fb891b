//! The learner interface every algorithm stands on (rl-design.md, "Three traits, one
//! registry"):
//!
//! - [`Policy`] acts on the [`AgentView`] alone: the information firewall is in the types,
//!   since nothing fresher reaches `act`. Training, evaluation, `render` and `rollout` all act
//!   through it.
//! - [`PrivilegedPolicy`] is the one explicit door to fresher information (DIDA's expert,
//!   the reference codes' AD-RL / VDPO acting). It takes an `envs::PrivilegedView`, which
//!   only a loop holding an `envs::Privileged` token can read, and the loops grant one only
//!   when the run's config names the protocol.
//! - [`OffPolicyLearner`] is what the off-policy loop trains: the replay columns it wants and
//!   an `update` that samples its own batches (SB3's split: the loop collects, the algorithm
//!   samples).
//! - [`Learner`] is a whole run (run until a step, evaluate, save, restore): the off-policy
//!   loop is one; DIDA's DAgger rounds and the tabular AD-RL loop are others. `run::execute`
//!   drives any of them with the same logs, curves, checkpoints and resume.

use std::path::Path;

use envs::{Action, AgentView, EnvError, EnvSpec, PrivilegedView};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::replay::{ActionCoding, Batch, Columns, Replay};

/// Where training stands: env steps taken and episodes completed so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// Steps taken so far in the loop's unit: agent steps (env steps of the delayed env, warm-up
    /// included) online, gradient steps offline, episodes in the tabular AD-QL loop.
    pub step: u64,
    /// Training episodes completed so far.
    pub episode: u64,
}

/// How a policy acts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Training: sample, ε-greedy, ….
    Explore,
    /// Evaluation: the deterministic action.
    Greedy,
}

/// Acting on what the delayed agent may see at decision t, and nothing else.
pub trait Policy {
    /// The action for decision t, from the agent's view alone. `Greedy` must not explore;
    /// `rng` is the loop's (or the evaluation's) stream, for the policies that sample.
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action;

    /// The greedy (evaluation) action at `view`, the one-call form for using a trained
    /// policy (SB3's `predict(obs, deterministic=True)`): `act` in [`Mode::Greedy`] with a
    /// fixed RNG, which a deterministic greedy action does not draw from.
    fn predict(&mut self, view: &AgentView) -> Action {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        self.act(view, Mode::Greedy, Clock::default(), &mut rng)
    }
}

/// A privileged acting protocol (see the module docs). `mode()` names it; a run records the
/// name in its summary.
pub trait PrivilegedPolicy {
    /// The protocol's name (e.g. DIDA's expert acting), recorded as the run's firewall mode.
    fn mode(&self) -> &'static str;
    /// [`Policy::act`] with the fresher information of `privileged` as well: acting a
    /// protocol the run's config named, never the default.
    fn act_privileged(
        &mut self,
        view: &AgentView,
        privileged: &PrivilegedView,
        mode: Mode,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action;
}

/// What an update knows about where the run stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateContext {
    /// Where the run stood at the update (steps in the loop's unit, episodes).
    pub clock: Clock,
    /// Updates done before this one (policy delays count these, not env steps).
    pub update: u64,
}

/// An off-policy learner (DQN family, SAC family, the delayed methods).
pub trait OffPolicyLearner: Policy {
    /// The replay columns its updates sample.
    fn columns(&self) -> Columns;
    /// How its actions are stored.
    fn action_coding(&self) -> ActionCoding;
    /// The discount γ of its targets; the replay uses it for its n-step returns.
    fn gamma(&self) -> f64;
    /// Samples one update needs available in the replay.
    fn batch_size(&self) -> usize;
    /// One update on a sampled batch (the algorithm's update, read top to bottom in its
    /// file); returns the per-sample |δ| that prioritised replay stores.
    fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64>;
    /// One update: sample `batch_size` rows, learn, write back the priorities (learners that
    /// sample otherwise, e.g. DC/AC's sub-trajectories, replace this).
    fn update(&mut self, replay: &mut Replay, ctx: UpdateContext, rng: &mut Xoshiro256PlusPlus) {
        let batch = replay.sample(self.batch_size(), rng);
        let td = self.learn(&batch, ctx, rng);
        replay.update_priorities(&batch.slots, &td);
    }
    /// With `Columns::features`: the features the replay stores for the decision at `view`
    /// (a frozen belief's forecast ŝ_t), computed from the view alone. The loop calls it
    /// once per decision, warm-up steps included, right after the view arrives.
    fn features(&mut self, _view: &AgentView) -> Vec<f32> {
        Vec::new()
    }
    /// `features` of many views at once (the offline loop computes a whole dataset's):
    /// learners whose features come from a network batch them; the result must equal
    /// `features` view by view.
    fn features_batch(&mut self, views: &[AgentView]) -> Vec<Vec<f32>> {
        views.iter().map(|v| self.features(v)).collect()
    }
    /// Called after every env step (hard target copies and the like); `episode_ended` after
    /// the step that ended an episode (`clock.episode` already counts it).
    fn after_step(&mut self, _clock: Clock, _episode_ended: bool) {}
    /// Scales every learning rate to `fraction` of its configured value.
    fn set_lr_fraction(&mut self, _fraction: f64) {}
    /// Scalars of the latest update worth logging (losses, mean Q, α, ε, ...): only what that
    /// update computed (the logs average each over the updates that report it).
    fn metrics(&self, _clock: Clock) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// Writes networks and optimiser states into the (fresh) folder `dir`.
    fn save(&self, dir: &Path) -> Result<(), RlError>;
    /// Reads what `save` wrote, checking every name and shape; on error the learner may be
    /// partly loaded and must not be used.
    fn load(&mut self, dir: &Path) -> Result<(), RlError>;
    /// The privileged protocol it offers, if any (used only when the run enables it).
    fn privileged(&mut self) -> Option<&mut dyn PrivilegedPolicy> {
        None
    }
}

impl<T: Policy + ?Sized> Policy for Box<T> {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        (**self).act(view, mode, clock, rng)
    }
}

impl<T: OffPolicyLearner + ?Sized> OffPolicyLearner for Box<T> {
    fn columns(&self) -> Columns {
        (**self).columns()
    }
    fn action_coding(&self) -> ActionCoding {
        (**self).action_coding()
    }
    fn gamma(&self) -> f64 {
        (**self).gamma()
    }
    fn batch_size(&self) -> usize {
        (**self).batch_size()
    }
    fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        (**self).learn(batch, ctx, rng)
    }
    fn update(&mut self, replay: &mut Replay, ctx: UpdateContext, rng: &mut Xoshiro256PlusPlus) {
        (**self).update(replay, ctx, rng)
    }
    fn features(&mut self, view: &AgentView) -> Vec<f32> {
        (**self).features(view)
    }
    fn features_batch(&mut self, views: &[AgentView]) -> Vec<Vec<f32>> {
        (**self).features_batch(views)
    }
    fn after_step(&mut self, clock: Clock, episode_ended: bool) {
        (**self).after_step(clock, episode_ended)
    }
    fn set_lr_fraction(&mut self, fraction: f64) {
        (**self).set_lr_fraction(fraction)
    }
    fn metrics(&self, clock: Clock) -> Vec<(&'static str, f64)> {
        (**self).metrics(clock)
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        (**self).save(dir)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        (**self).load(dir)
    }
    fn privileged(&mut self) -> Option<&mut dyn PrivilegedPolicy> {
        (**self).privileged()
    }
}

/// One evaluation: deterministic returns of the policy over separately seeded episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The training step (`Clock::step`, in the loop's unit) at which the evaluation ran.
    pub step: u64,
    /// The mean episode return.
    pub mean: f64,
    /// The median episode return (mean of the two middle ones for an even count).
    pub median: f64,
    /// The population standard deviation of the returns (divided by n).
    pub std: f64,
    /// The smallest episode return.
    pub min: f64,
    /// The largest episode return.
    pub max: f64,
    /// Every episode's return, in episode order.
    pub returns: Vec<f64>,
}

impl Evaluation {
    /// Mean, median, (population) standard deviation, min and max of `returns`.
    ///
    /// # Panics
    /// On an empty `returns`: its callers evaluate at least one episode (`eval_episodes >= 1`
    /// is checked with the config), and an empty list has no statistics to report.
    pub fn of(step: u64, returns: Vec<f64>) -> Self {
        assert!(
            !returns.is_empty(),
            "Evaluation::of at step {step}: no returns"
        );
        let n = returns.len() as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let mut sorted = returns.clone();
        sorted.sort_by(f64::total_cmp);
        let m = sorted.len();
        let median = if m % 2 == 1 {
            sorted[m / 2]
        } else {
            0.5 * (sorted[m / 2 - 1] + sorted[m / 2])
        };
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        Evaluation {
            step,
            mean,
            median,
            std,
            min: sorted[0],
            max: sorted[m - 1],
            returns,
        }
    }
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The evaluation env's seed stream for training seed `seed`: a SplitMix64 hash, so the
/// evaluation episodes (seeds `eval_seed(s) + i`) of different training seeds do not overlap.
/// (Offsetting the training seed instead made seeds 1–5 share most of their evaluation
/// starts, which correlated their evaluations.)
pub fn eval_seed(seed: u64) -> u64 {
    splitmix64(seed)
}

/// The env seed of training episode `episode` (0-based) of training seed `seed`: another
/// hashed stream, disjoint in practice from every evaluation stream.
pub fn episode_seed(seed: u64, episode: u64) -> u64 {
    splitmix64(seed ^ 0x7EA1_5EED_0000_0000).wrapping_add(episode)
}

/// [`evaluate`] with the episodes in parallel (rayon), each acting with its own copy of
/// `policy` and an RNG seeded by its episode: for a policy whose greedy action uses no
/// randomness (a deterministic linear or network policy) the returns equal `evaluate`'s, in
/// the same order, whatever the thread count.
pub fn evaluate_parallel<P: Policy + Clone + Send + Sync>(
    policy: &P,
    spec: &EnvSpec,
    episodes: usize,
    seed: u64,
    clock: Clock,
) -> Result<Evaluation, EnvError> {
    use rayon::prelude::*;
    let returns = (0..episodes)
        .into_par_iter()
        .map(|ep| {
            let (mut policy, mut env) = (policy.clone(), spec.build_agent_env()?);
            let episode_seed = seed.wrapping_add(ep as u64);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(episode_seed);
            greedy_return(&mut policy, &mut env, episode_seed, clock, &mut rng)
        })
        .collect::<Result<Vec<f64>, EnvError>>()?;
    Ok(Evaluation::of(clock.step, returns))
}

/// Deterministic returns of `policy` over `episodes` episodes of `spec` (its delay layer
/// included), seeds `seed + i`. The policy sees only the agent's views.
pub fn evaluate(
    policy: &mut dyn Policy,
    spec: &EnvSpec,
    episodes: usize,
    seed: u64,
    clock: Clock,
) -> Result<Evaluation, EnvError> {
    let mut env = spec.build_agent_env()?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut returns = Vec::with_capacity(episodes);
    for ep in 0..episodes {
        let ret = greedy_return(
            policy,
            &mut env,
            seed.wrapping_add(ep as u64),
            clock,
            &mut rng,
        )?;
        returns.push(ret);
    }
    Ok(Evaluation::of(clock.step, returns))
}

/// The return of one greedy episode of `policy` on `env` reset with `seed`.
fn greedy_return(
    policy: &mut dyn Policy,
    env: &mut envs::registry::AgentEnv,
    seed: u64,
    clock: Clock,
    rng: &mut Xoshiro256PlusPlus,
) -> Result<f64, EnvError> {
    let mut view = env.reset(Some(seed));
    let mut ret = 0.0;
    loop {
        let a = policy.act(&view, Mode::Greedy, clock, rng);
        let (next, reward, terminated, truncated) = env.step(&a)?;
        ret += reward;
        view = next;
        if terminated || truncated {
            return Ok(ret);
        }
    }
}

/// What a run reports as it goes (to logs, progress bars and checkpointing).
#[derive(Debug)]
pub enum Event<'a> {
    /// An env step was taken (`clock.step` is its number).
    Step,
    /// A training episode ended.
    Episode {
        /// The episode's number, 1-based (`clock.episode` once it is counted).
        episode: u64,
        /// The episode's undiscounted return.
        ret: f64,
        /// The episode's length in agent steps.
        length: u64,
    },
    /// An evaluation ran; `updates` are the means of the learner's metrics since the last one.
    Evaluation {
        /// The evaluation just run.
        eval: &'a Evaluation,
        /// The means of the learner's update metrics since the previous evaluation, by name.
        updates: &'a [(String, f64)],
    },
}

/// Reports `learner`'s latest evaluation (the last of `evaluations()`) with the means of its
/// update metrics since the one before: what every loop does right after it evaluates.
pub fn report_evaluation(
    learner: &dyn Learner,
    updates: &[(String, f64)],
    on_event: &mut dyn FnMut(&dyn Learner, Event) -> Result<(), RlError>,
) -> Result<(), RlError> {
    let eval = learner
        .evaluations()
        .last()
        .expect("report_evaluation follows an evaluation");
    on_event(learner, Event::Evaluation { eval, updates })
}

/// A whole training run, whatever its loop.
pub trait Learner {
    /// Where the run stands (steps in the loop's unit, and episodes done).
    fn clock(&self) -> Clock;
    /// The run's length in `Clock::step` units, from its config (`trainer.total_steps`).
    fn total_steps(&self) -> u64;
    /// Every evaluation so far (the last one at `total_steps`).
    fn evaluations(&self) -> &[Evaluation];
    /// Runs to step `until` (at most `total_steps`), reporting events to `on_event`; an
    /// error from it stops the run.
    fn run_until(
        &mut self,
        until: u64,
        on_event: &mut dyn FnMut(&dyn Learner, Event) -> Result<(), RlError>,
    ) -> Result<(), RlError>;
    /// Writes everything needed to continue bit-exactly into the fresh folder `dir`.
    fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError>;
    /// Continues from a checkpoint of the same configuration (`total_steps` may differ).
    fn restore(&mut self, dir: &Path) -> Result<(), RlError>;
    /// The trained policy, acting on views (render, rollout, evaluation).
    fn policy(&mut self) -> &mut dyn Policy;
    /// Loads only the policy's parameters from a checkpoint folder (render).
    fn load_policy(&mut self, dir: &Path) -> Result<(), RlError>;
    /// The replay buffer, for loops that keep one (`dataset make --kind medium-replay`).
    fn replay(&self) -> Option<&Replay> {
        None
    }
    /// Should the run folder's checkpoint and curves be rewritten at this evaluation? (Loops
    /// that evaluate very often thin them; the last evaluation always writes them.)
    fn checkpoint_due(&self) -> bool {
        true
    }
    /// The firewall mode that produced the numbers: "on", or the privileged protocol's name.
    fn firewall(&self) -> String {
        "on".into()
    }
    /// A return as a normalised score, where the run has references for one (an offline
    /// run's dataset records D4RL's random and expert returns, §0.3).
    fn normalised_score(&self, _ret: f64) -> Option<f64> {
        None
    }
}

/// Means of named metrics accumulated between evaluations.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricSums(pub Vec<(String, f64, u64)>);

impl MetricSums {
    /// Adds one update's metrics to the sums; each name is averaged over the updates that report it.
    pub fn add(&mut self, metrics: Vec<(&'static str, f64)>) {
        for (k, v) in metrics {
            match self.0.iter_mut().find(|(name, ..)| name == k) {
                Some(entry) => {
                    entry.1 += v;
                    entry.2 += 1;
                }
                None => self.0.push((k.to_string(), v, 1)),
            }
        }
    }
    /// The means, emptying the sums.
    pub fn take_means(&mut self) -> Vec<(String, f64)> {
        std::mem::take(&mut self.0)
            .into_iter()
            .map(|(k, sum, n)| (k, sum / n as f64))
            .collect()
    }
}
