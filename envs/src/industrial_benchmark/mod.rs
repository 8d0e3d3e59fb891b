//! The Industrial Benchmark (Hein et al. 2017), exactly as the reference Python package 2.0
//! (spec: industrial-benchmark.md). `Ids` is the dynamics (`IDS.py`); `IndustrialBenchmark`
//! is the env in the Gymnasium shape (`IBGym`'s options: setpoint, continuous or 27 discrete
//! actions, classic or delta reward, 1,000-step episodes as truncation; plus the variable
//! setpoint that only `IDS` offers).
//!
//! Action rule, the reference's own: each continuous delta is clipped to [−1, 1]. NaN or ±inf
//! and a wrong length are errors. The observation is `[p, v, g, h, f, c]` (f32); `state()`
//! is the full Markov state:
//! `[p, v, g, h, o0..o9 (oldest first), hv, hg, domain, response, phi, seq_len, seq_step, seq_rate]`.

pub mod dynamics;
pub mod goldstone;
pub mod random;

use dynamics::Ids;
use random::{IbRandom, SeededIbRandom};

use crate::core::{
    Action, Env, EnvError, EpisodeClock, Space, Step, check_continuous, check_state,
    discrete_action,
};

/// The action space (IBGym's `action_type`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IbActions {
    /// Three deltas (Δv, Δg, Δh), each clipped to [−1, 1] (IBGym's default).
    Continuous,
    /// 27 actions: index k -> (⌊k/9⌋ − 1, ⌊k/3⌋ mod 3 − 1, k mod 3 − 1).
    Discrete,
}

/// The reward IBGym reports (`reward_type`, industrial-benchmark.md §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IbReward {
    /// −(c + 3f)
    Classic,
    /// reward_t − reward_{t−1}
    Delta,
}

/// Settings of [`IndustrialBenchmark`]; the default is IBGym's: setpoint 50, stationary,
/// continuous actions, classic reward, 1,000 steps.
#[derive(Clone, Debug)]
pub struct IbConfig {
    /// Setpoint p ∈ [0, 100] (the initial one in the variable mode); default 50.
    pub setpoint: f64,
    /// false: the variable setpoint of §3.1 (IDS only in the reference).
    pub stationary: bool,
    /// Continuous deltas or 27 discrete actions (default continuous).
    pub actions: IbActions,
    /// Classic or delta reward (default classic).
    pub reward: IbReward,
    /// Time limit, reported as truncation (default 1,000).
    pub max_episode_steps: Option<usize>,
}

impl Default for IbConfig {
    fn default() -> Self {
        IbConfig {
            setpoint: 50.0,
            stationary: true,
            actions: IbActions::Continuous,
            reward: IbReward::Classic,
            max_episode_steps: Some(1000),
        }
    }
}

/// The deltas of discrete action `k` (§3.2).
pub fn discrete_delta(k: usize) -> [f64; 3] {
    [
        (k / 9) as f64 - 1.0,
        ((k / 3) % 3) as f64 - 1.0,
        (k % 3) as f64 - 1.0,
    ]
}

/// The Industrial Benchmark as an [`Env`] (module docs): observation `[p, v, g, h, f, c]`,
/// no termination, a reset builds a new `IDS` from the env's generator.
pub struct IndustrialBenchmark {
    cfg: IbConfig,
    ids: Ids,
    rng: Box<dyn IbRandom>,
    prev_reward: f64,
    clock: EpisodeClock,
}

impl IndustrialBenchmark {
    /// Builds the env with the seed-0 generator; it must be reset before the first step. Errors
    /// if the setpoint is outside [0, 100].
    pub fn new(cfg: IbConfig) -> Result<Self, EnvError> {
        if !(0.0..=100.0).contains(&cfg.setpoint) {
            return Err(EnvError::InvalidConfig {
                env: "IndustrialBenchmark".into(),
                message: format!("setpoint must be in [0, 100], got {}", cfg.setpoint),
            });
        }
        let mut rng: Box<dyn IbRandom> = Box::new(SeededIbRandom::new(0));
        let ids = Ids::new(cfg.setpoint, cfg.stationary, rng.as_mut());
        let clock = EpisodeClock::new(cfg.max_episode_steps);
        Ok(IndustrialBenchmark {
            prev_reward: ids.state.reward,
            cfg,
            ids,
            rng,
            clock,
        })
    }
    /// Replaces the random source (e.g. a replay of the reference's logged draws) and rebuilds
    /// the dynamics from it, as a reset does.
    pub fn with_random(mut self, rng: Box<dyn IbRandom>) -> Self {
        self.rng = rng;
        self.ids = Ids::new(self.cfg.setpoint, self.cfg.stationary, self.rng.as_mut());
        self.prev_reward = self.ids.state.reward;
        self.clock.reset();
        self
    }
    /// The dynamics and their full state, outputs included.
    pub fn ids(&self) -> &Ids {
        &self.ids
    }
    /// Mutable access to the dynamics, to set state fields directly (the step counter and the
    /// delta reward's previous reward are left as they are).
    pub fn ids_mut(&mut self) -> &mut Ids {
        &mut self.ids
    }
    fn observe(&self) -> Vec<f32> {
        let s = &self.ids.state;
        [s.p, s.v, s.g, s.h, s.f, s.c]
            .iter()
            .map(|&x| x as f32)
            .collect()
    }
}

impl Env for IndustrialBenchmark {
    fn name(&self) -> &str {
        "IndustrialBenchmark"
    }
    /// The declared box [0..100]⁴ × [0..1000]² (not enforced by the reference either).
    /// IBGym declares [0, 100]⁴ × [0, 1000]², but the consumption goes above 1000 at high
    /// p, v and g (industrial-benchmark.md, "the declared box is not enforced"), so its
    /// upper bound here is +∞: every observation lies in the space.
    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![0.0; 6],
            high: vec![100.0, 100.0, 100.0, 100.0, 1000.0, f64::INFINITY],
        }
    }
    fn action_space(&self) -> Space {
        match self.cfg.actions {
            IbActions::Continuous => Space::Box {
                low: vec![-1.0; 3],
                high: vec![1.0; 3],
            },
            IbActions::Discrete => Space::Discrete(27),
        }
    }
    /// Builds a new `IDS` (its construction draws from the env's generator, §7).
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Box::new(SeededIbRandom::new(s));
        }
        self.ids = Ids::new(self.cfg.setpoint, self.cfg.stationary, self.rng.as_mut());
        self.prev_reward = self.ids.state.reward;
        self.clock.reset();
        self.observe()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check("IndustrialBenchmark")?;
        let delta = match self.cfg.actions {
            IbActions::Discrete => {
                discrete_delta(discrete_action("IndustrialBenchmark", action, 27)?)
            }
            IbActions::Continuous => {
                check_continuous("IndustrialBenchmark", action, 3)?;
                let a = action.to_f64();
                [a[0], a[1], a[2]]
            }
        };
        self.ids.step(delta, self.rng.as_mut());
        let r = self.ids.state.reward;
        let reward = match self.cfg.reward {
            IbReward::Classic => r,
            IbReward::Delta => r - self.prev_reward,
        };
        self.prev_reward = r;
        let truncated = self.clock.tick(false);
        Ok(Step {
            obs: self.observe(),
            reward,
            terminated: false,
            truncated,
        })
    }
    fn state(&self) -> Vec<f64> {
        let s = &self.ids.state;
        let mut v = vec![s.p, s.v, s.g, s.h];
        v.extend(s.o);
        v.extend([
            s.hv,
            s.hg,
            s.gs.domain as f64,
            s.gs.response as f64,
            s.gs.phi as f64,
            s.seq_len as f64,
            s.seq_step as f64,
            s.seq_rate,
        ]);
        v
    }
    fn set_state(&mut self, x: &[f64]) -> Result<(), EnvError> {
        check_state("IndustrialBenchmark", x, 22)?;
        let bad = |m: &str| {
            Err(EnvError::InvalidState {
                env: "IndustrialBenchmark".into(),
                message: m.into(),
            })
        };
        let int = |v: f64| v == v.trunc();
        if !(x[16].abs() == 1.0
            && x[17].abs() == 1.0
            && int(x[18])
            && x[18].abs() <= 6.0
            && int(x[19])
            && int(x[20]))
        {
            return bad(
                "domain and response must be ±1, phi an integer in −6..6, seq_len and seq_step integers",
            );
        }
        let s = &mut self.ids.state;
        (s.p, s.v, s.g, s.h) = (x[0], x[1], x[2], x[3]);
        s.o.copy_from_slice(&x[4..14]);
        (s.hv, s.hg) = (x[14], x[15]);
        s.gs = goldstone::Goldstone {
            domain: x[16] as i32,
            response: x[17] as i32,
            phi: x[18] as i32,
        };
        (s.seq_len, s.seq_step, s.seq_rate) = (x[19] as i64, x[20] as i64, x[21]);
        s.init = false;
        self.prev_reward = s.reward;
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.cfg.max_episode_steps
    }
    /// The zero delta (continuous) or index 13 (discrete).
    fn noop_action(&self) -> Option<Action> {
        Some(match self.cfg.actions {
            IbActions::Continuous => Action::F32(vec![0.0; 3]),
            IbActions::Discrete => Action::Discrete(13),
        })
    }
}
