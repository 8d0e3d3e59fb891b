//! CartPole-v1, exactly as Gymnasium 1.4 (spec: classic-control.md Part A).
//!
//! Frictionless cart–pole of Barto, Sutton & Anderson (1983); push ±10 N, Euler step of
//! 0.02 s (or semi-implicit Euler); reward +1 on every step including the terminating one
//! (or the Sutton–Barto 0/−1 reward); terminates when |x| > 2.4 or |θ| > 12°; 500-step limit.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::core::{Action, Env, EnvError, EpisodeClock, Space, Step, check_state, discrete_action};
use crate::math;

const G: f64 = 9.8;
const TOTAL_MASS: f64 = 1.1; // m_c + m_p, equal to the f64 sum 1.0 + 0.1
const MASSPOLE: f64 = 0.1;
const LENGTH: f64 = 0.5; // half the pole length
const POLEMASS_LENGTH: f64 = 0.05; // m_p · l
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
const X_THRESHOLD: f64 = 2.4;
/// 12° as ((12·2)·π)/360; `12f64.to_radians()` is one ulp larger (classic-control.md §A2).
pub const THETA_THRESHOLD: f64 = 0.209_439_510_239_319_53;

/// How a CartPole step integrates the accelerations over 0.02 s (Gymnasium's
/// `kinematics_integrator`, classic-control.md §A5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// Explicit Euler: positions move with the old velocities (Gymnasium's default, `euler`).
    Euler,
    /// Semi-implicit Euler: velocities first, then positions with the new velocities
    /// (`semi-implicit`).
    SemiImplicitEuler,
}

/// Settings of [`CartPole`]; the default is CartPole-v1 (Euler, +1 reward, 500 steps).
#[derive(Clone, Debug)]
pub struct CartPoleConfig {
    /// Integration scheme (default [`Integrator::Euler`]).
    pub integrator: Integrator,
    /// 0 per step and −1 on termination instead of +1 per step.
    pub sutton_barto_reward: bool,
    /// Time limit (CartPole-v1: 500).
    pub max_episode_steps: Option<usize>,
}

impl Default for CartPoleConfig {
    fn default() -> Self {
        CartPoleConfig {
            integrator: Integrator::Euler,
            sutton_barto_reward: false,
            max_episode_steps: Some(500),
        }
    }
}

/// The CartPole environment: state and observation (x, ẋ, θ, θ̇), 2 discrete actions (push
/// −10 N, +10 N).
pub struct CartPole {
    cfg: CartPoleConfig,
    state: [f64; 4],
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
}

impl CartPole {
    /// Builds the env `CartPole-v1`; it must be reset before the first step.
    pub fn new(cfg: CartPoleConfig) -> Self {
        let limit = cfg.max_episode_steps;
        CartPole {
            cfg,
            state: [0.0; 4],
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(limit),
        }
    }
    fn observe(&self) -> Vec<f32> {
        self.state.iter().map(|&v| v as f32).collect()
    }
}

/// One step of the dynamics (classic-control.md §A4–A5), in the spec's evaluation order.
pub fn cartpole_step(s: [f64; 4], force: f64, integrator: Integrator) -> [f64; 4] {
    let [x, x_dot, theta, theta_dot] = s;
    let costheta = math::cos(theta);
    let sintheta = math::sin(theta);
    // squares first, then the products (§A9)
    let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
    let thetaacc = (G * sintheta - costheta * temp)
        / (LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS));
    let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
    match integrator {
        Integrator::Euler => [
            x + TAU * x_dot,
            x_dot + TAU * xacc,
            theta + TAU * theta_dot,
            theta_dot + TAU * thetaacc,
        ],
        Integrator::SemiImplicitEuler => {
            let x_dot = x_dot + TAU * xacc;
            let theta_dot = theta_dot + TAU * thetaacc;
            [x + TAU * x_dot, x_dot, theta + TAU * theta_dot, theta_dot]
        }
    }
}

/// Strict bounds on the f64 state; NaN is never terminal (§A6).
pub fn cartpole_terminal(s: &[f64; 4]) -> bool {
    s[0] < -X_THRESHOLD || s[0] > X_THRESHOLD || s[2] < -THETA_THRESHOLD || s[2] > THETA_THRESHOLD
}

impl Env for CartPole {
    fn name(&self) -> &str {
        "CartPole-v1"
    }
    fn observation_space(&self) -> Space {
        let high = vec![
            (2.0 * X_THRESHOLD) as f32 as f64,
            f64::INFINITY,
            (2.0 * THETA_THRESHOLD) as f32 as f64,
            f64::INFINITY,
        ];
        Space::Box {
            low: high.iter().map(|v| -v).collect(),
            high,
        }
    }
    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }
    /// Each component U(−0.05, 0.05), kept as f64 (§A8).
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        self.state = std::array::from_fn(|_| self.rng.random_range(-0.05..0.05));
        self.clock.reset();
        self.observe()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check("CartPole-v1")?;
        let a = discrete_action("CartPole-v1", action, 2)?;
        let force = if a == 1 { FORCE_MAG } else { -FORCE_MAG };
        self.state = cartpole_step(self.state, force, self.cfg.integrator);
        let terminated = cartpole_terminal(&self.state);
        let reward = match (self.cfg.sutton_barto_reward, terminated) {
            (false, _) => 1.0,
            (true, false) => 0.0,
            (true, true) => -1.0,
        };
        let truncated = self.clock.tick(terminated);
        Ok(Step {
            obs: self.observe(),
            reward,
            terminated,
            truncated,
        })
    }
    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state("CartPole-v1", state, 4)?;
        self.state.copy_from_slice(state);
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.cfg.max_episode_steps
    }
}
