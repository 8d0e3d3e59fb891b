//! The MuJoCo locomotion tasks on the planar simulator, Gymnasium v4 definitions
//! (walkers.md §9): `hopper` (Hopper-v4), `walker2d` (Walker2d-v4), `halfcheetah`
//! (HalfCheetah-v4).
//!
//! - action: Box(−1, 1)^nu, applied for frame_skip simulation steps. Out-of-range values are
//!   clamped by the simulator (MuJoCo's ctrllimited), while the control cost uses the action
//!   as given, exactly as Gymnasium does.
//! - forward reward: (rootx after − rootx before) / dt, the torso frame, not the centre of mass.
//! - reward: Hopper/Walker2d x_velocity + 1 − 1e-3‖a‖² (the healthy +1 is paid on the
//!   terminating step too); HalfCheetah x_velocity − 0.1‖a‖².
//! - observation: qpos without rootx ++ qvel (clipped to ±10 for Hopper/Walker2d; the clip is
//!   only in the observation).
//! - termination (checked after the step): Hopper: any of qpos[2..], qvel outside (−100, 100),
//!   z ≤ 0.7 or |pitch| ≥ 0.2; Walker2d: z outside (0.8, 2) or |pitch| ≥ 1; HalfCheetah never.
//! - reset: qpos0 + U(±0.005) on every coordinate and U(±0.005) velocities; HalfCheetah
//!   qpos0 + U(±0.1) and 0.1·N(0, 1) velocities. 1,000-step limit (truncation).

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use crate::core::{
    Action, Env, EnvError, EpisodeClock, Space, Step, check_continuous, check_state,
};
use crate::planar::{InverseWeights, Model, robots};

/// Which of the three MuJoCo locomotion tasks (module docs; models in walkers.md §8).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WalkerKind {
    /// Hopper-v4: one leg, 3 actuators, terminates when unhealthy.
    Hopper,
    /// Walker2d-v4: two legs, 6 actuators, terminates when unhealthy.
    Walker2d,
    /// HalfCheetah-v4: two legs on a horizontal torso, 6 actuators, never terminates.
    HalfCheetah,
}

impl WalkerKind {
    /// The Gymnasium id, e.g. `Hopper-v4`; also the env's [`Env::name`].
    pub fn gym_name(self) -> &'static str {
        match self {
            WalkerKind::Hopper => "Hopper-v4",
            WalkerKind::Walker2d => "Walker2d-v4",
            WalkerKind::HalfCheetah => "HalfCheetah-v4",
        }
    }
    fn model(self) -> Model {
        match self {
            WalkerKind::Hopper => robots::hopper(),
            WalkerKind::Walker2d => robots::walker2d(),
            WalkerKind::HalfCheetah => robots::half_cheetah(),
        }
    }
}

/// What one step reports besides the Gymnasium tuple (Gymnasium's `info`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WalkerInfo {
    /// rootx after the step (m); after a reset, its reset value.
    pub x_position: f64,
    /// (rootx after − rootx before) / dt (m/s): the torso frame's forward velocity.
    pub x_velocity: f64,
    /// The forward term of the reward, equal to `x_velocity` (weight 1).
    pub reward_forward: f64,
    /// The control cost term, −w·‖a‖² with w = 1e-3 (Hopper, Walker2d) or 0.1 (HalfCheetah),
    /// of the action as given (before clamping).
    pub reward_ctrl: f64,
    /// The healthy bonus: 1 for Hopper and Walker2d (paid on the terminating step too), 0 for
    /// HalfCheetah.
    pub reward_healthy: f64,
}

/// A MuJoCo locomotion task on the planar simulator, as an [`Env`] (module docs).
pub struct Walker {
    kind: WalkerKind,
    model: Model,
    inv: InverseWeights,
    q: Vec<f64>,
    v: Vec<f64>,
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
    last_info: WalkerInfo,
}

impl Walker {
    /// Builds the task with its native model and time limit `max_episode_steps` (Gymnasium:
    /// 1,000); it must be reset before the first step.
    pub fn new(kind: WalkerKind, max_episode_steps: Option<usize>) -> Self {
        let model = kind.model();
        let inv = model.inverse_weights();
        Walker {
            kind,
            q: model.qpos0.clone(),
            v: vec![0.0; model.nv()],
            inv,
            model,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(max_episode_steps),
            last_info: WalkerInfo::default(),
        }
    }
    /// The robot model (bodies, dofs, actuators, simulation options).
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// Generalised positions q: rootx, rootz, rooty (pitch), then the hinges (rad).
    pub fn qpos(&self) -> &[f64] {
        &self.q
    }
    /// Generalised velocities q̇, in the order of `qpos`.
    pub fn qvel(&self) -> &[f64] {
        &self.v
    }
    /// The `info` of the latest step.
    pub fn info(&self) -> &WalkerInfo {
        &self.last_info
    }
    /// Control period dt = timestep · frame_skip.
    pub fn dt(&self) -> f64 {
        self.model.timestep * self.model.frame_skip as f64
    }

    fn observe(&self) -> Vec<f32> {
        let clip = self.kind != WalkerKind::HalfCheetah;
        self.q[1..]
            .iter()
            .copied()
            .chain(
                self.v
                    .iter()
                    .map(|&v| if clip { v.clamp(-10.0, 10.0) } else { v }),
            )
            .map(|x| x as f32)
            .collect()
    }

    /// Gymnasium's is_healthy (§9).
    fn healthy(&self) -> bool {
        let (z, pitch) = (self.q[1], self.q[2]);
        match self.kind {
            WalkerKind::Hopper => {
                self.q[2..].iter().chain(&self.v).all(|x| x.abs() < 100.0)
                    && z > 0.7
                    && pitch.abs() < 0.2
            }
            WalkerKind::Walker2d => z > 0.8 && z < 2.0 && pitch > -1.0 && pitch < 1.0,
            WalkerKind::HalfCheetah => true,
        }
    }
}

impl Env for Walker {
    fn name(&self) -> &str {
        self.kind.gym_name()
    }
    fn figure(&self) -> Option<crate::render::Figure> {
        Some(self.model.figure(&self.q))
    }
    fn observation_space(&self) -> Space {
        let n = 2 * self.model.nv() - 1;
        Space::Box {
            low: vec![f64::NEG_INFINITY; n],
            high: vec![f64::INFINITY; n],
        }
    }
    fn action_space(&self) -> Space {
        let nu = self.model.nu();
        Space::Box {
            low: vec![-1.0; nu],
            high: vec![1.0; nu],
        }
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        let (nq, nv) = (self.model.qpos0.len(), self.model.nv());
        match self.kind {
            WalkerKind::HalfCheetah => {
                self.q = (0..nq)
                    .map(|k| self.model.qpos0[k] + self.rng.random_range(-0.1..0.1))
                    .collect();
                self.v = (0..nv)
                    .map(|_| {
                        let z: f64 = StandardNormal.sample(&mut self.rng);
                        0.1 * z
                    })
                    .collect();
            }
            _ => {
                self.q = (0..nq)
                    .map(|k| self.model.qpos0[k] + self.rng.random_range(-0.005..0.005))
                    .collect();
                self.v = (0..nv)
                    .map(|_| self.rng.random_range(-0.005..0.005))
                    .collect();
            }
        }
        self.clock.reset();
        self.last_info = WalkerInfo {
            x_position: self.q[0],
            ..Default::default()
        };
        self.observe()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let name = self.kind.gym_name();
        self.clock.check(name)?;
        check_continuous(name, action, self.model.nu())?;
        let a = action.to_f64();
        let x_before = self.q[0];
        self.model
            .control_step(&mut self.q, &mut self.v, &a, &self.inv);
        if let Some((k, x)) = self
            .q
            .iter()
            .chain(&self.v)
            .enumerate()
            .find(|(_, x)| !x.is_finite())
        {
            return Err(EnvError::InvalidState {
                env: name.into(),
                message: format!("the simulation diverged (state component {k} is {x})"),
            });
        }
        let x_velocity = (self.q[0] - x_before) / self.dt();
        let norm2: f64 = a.iter().map(|u| u * u).sum();
        let (ctrl_weight, healthy_reward) = match self.kind {
            WalkerKind::HalfCheetah => (0.1, 0.0),
            _ => (1e-3, 1.0),
        };
        let reward_ctrl = -ctrl_weight * norm2;
        let terminated = !self.healthy();
        self.last_info = WalkerInfo {
            x_position: self.q[0],
            x_velocity,
            reward_forward: x_velocity,
            reward_ctrl,
            reward_healthy: healthy_reward,
        };
        let truncated = self.clock.tick(terminated);
        Ok(Step {
            obs: self.observe(),
            reward: x_velocity + healthy_reward + reward_ctrl,
            terminated,
            truncated,
        })
    }
    /// (qpos, qvel).
    fn state(&self) -> Vec<f64> {
        self.q.iter().chain(&self.v).copied().collect()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        let nv = self.model.nv();
        check_state(self.kind.gym_name(), state, 2 * nv)?;
        self.q = state[..nv].to_vec();
        self.v = state[nv..].to_vec();
        // the Env contract: a set state is a reset to it, the step counter restarts
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.clock.limit
    }
    fn noop_action(&self) -> Option<Action> {
        Some(Action::F64(vec![0.0; self.model.nu()]))
    }
}
