//! Acrobot-v1, exactly as Gymnasium 1.4 (spec: shared docs `acrobot.md`).
//!
//! Two links hanging from a pivot, torque on the middle joint; one RK4 step of 0.2 s per
//! action, angles wrapped and velocities clipped after the step; reward −1 per step until the
//! tip rises above one link length over the pivot. The "book" equations are the default and
//! "nips" leaves out the ω1² term. `torque_noise_max > 0` adds U(±max) to the torque, drawn
//! from the env's generator: the stochastic Acrobot of the AD-RL experiments.
//!
//! Numerical notes: formulas are evaluated in the spec's order (§3–§5); squares are `x*x`
//! rather than the C library's `pow(x, 2)` (differences ≤ 1e-14 per step, spec §9); sin/cos
//! are [`crate::math`]'s (the platform libm's).

use std::f64::consts::PI;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::core::{Action, Env, EnvError, EpisodeClock, Space, Step, check_state, discrete_action};
use crate::math;

const M1: f64 = 1.0;
const M2: f64 = 1.0;
const L1: f64 = 1.0;
const LC1: f64 = 0.5;
const LC2: f64 = 0.5;
const I1: f64 = 1.0;
const I2: f64 = 1.0;
const G: f64 = 9.8;
const DT: f64 = 0.2;
/// Velocity bound of the first joint, ω1 ∈ [−4π, 4π] rad/s: ω1 is clipped to it after each
/// step (acrobot.md §5) and it bounds the observation space.
pub const MAX_VEL_1: f64 = 4.0 * PI;
/// Velocity bound of the second joint, ω2 ∈ [−9π, 9π] rad/s, clipped like [`MAX_VEL_1`].
pub const MAX_VEL_2: f64 = 9.0 * PI;
const TORQUES: [f64; 3] = [-1.0, 0.0, 1.0];

/// Which equations of motion (acrobot.md §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AcrobotVariant {
    /// Sutton & Barto's book (Gymnasium's default).
    Book,
    /// The 1996 NIPS paper: without the ω1² term.
    Nips,
}

/// Settings of [`Acrobot`]; the default is Gymnasium's Acrobot-v1 (book equations, no torque
/// noise, 500 steps).
#[derive(Clone, Debug)]
pub struct AcrobotConfig {
    /// Equations of motion (default [`AcrobotVariant::Book`]).
    pub variant: AcrobotVariant,
    /// Torque noise U(±max) added on every step; 0 = deterministic (Acrobot-v1).
    pub torque_noise_max: f64,
    /// Time limit (Acrobot-v1: 500).
    pub max_episode_steps: Option<usize>,
}

impl Default for AcrobotConfig {
    fn default() -> Self {
        AcrobotConfig {
            variant: AcrobotVariant::Book,
            torque_noise_max: 0.0,
            max_episode_steps: Some(500),
        }
    }
}

/// The Acrobot environment: observation [cos θ1, sin θ1, cos θ2, sin θ2, ω1, ω2], 3 discrete
/// actions (torque −1, 0, +1 on the middle joint), state (θ1, θ2, ω1, ω2).
pub struct Acrobot {
    cfg: AcrobotConfig,
    name: String,
    state: [f64; 4],
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
}

/// ds/dt of (θ1, θ2, ω1, ω2) under torque `tau` (acrobot.md §3, evaluated left to right).
pub fn derivatives(s: [f64; 4], tau: f64, variant: AcrobotVariant) -> [f64; 4] {
    let [theta1, theta2, dtheta1, dtheta2] = s;
    let cos2 = math::cos(theta2);
    let sin2 = math::sin(theta2);
    let d1 = M1 * LC1 * LC1 + M2 * (L1 * L1 + LC2 * LC2 + 2.0 * L1 * LC2 * cos2) + I1 + I2;
    let d2 = M2 * (LC2 * LC2 + L1 * LC2 * cos2) + I2;
    // the gravity terms are sines written as cosines; computed literally for bit agreement
    let phi2 = M2 * LC2 * G * math::cos(theta1 + theta2 - PI / 2.0);
    let phi1 = -M2 * L1 * LC2 * math::pow2(dtheta2) * sin2
        - 2.0 * M2 * L1 * LC2 * dtheta2 * dtheta1 * sin2
        + (M1 * LC1 + M2 * L1) * G * math::cos(theta1 - PI / 2.0)
        + phi2;
    let ddtheta2 = match variant {
        AcrobotVariant::Book => {
            (tau + d2 / d1 * phi1 - M2 * L1 * LC2 * math::pow2(dtheta1) * sin2 - phi2)
                / (M2 * LC2 * LC2 + I2 - math::pow2(d2) / d1)
        }
        AcrobotVariant::Nips => {
            (tau + d2 / d1 * phi1 - phi2) / (M2 * LC2 * LC2 + I2 - math::pow2(d2) / d1)
        }
    };
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2]
}

/// One RK4 step of length DT (acrobot.md §4), no wrapping or clipping inside the stages.
fn rk4(s: [f64; 4], tau: f64, variant: AcrobotVariant) -> [f64; 4] {
    let add = |y: [f64; 4], k: [f64; 4], h: f64| std::array::from_fn(|i| y[i] + h * k[i]);
    let k1 = derivatives(s, tau, variant);
    let k2 = derivatives(add(s, k1, DT / 2.0), tau, variant);
    let k3 = derivatives(add(s, k2, DT / 2.0), tau, variant);
    let k4 = derivatives(add(s, k3, DT), tau, variant);
    let h6 = DT / 6.0;
    std::array::from_fn(|i| s[i] + h6 * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i]))
}

/// Wraps into [−π, π] by repeated subtraction/addition of 2π = π − (−π) (acrobot.md §5).
fn wrap(mut x: f64) -> f64 {
    let diff = PI - (-PI);
    while x > PI {
        x -= diff;
    }
    while x < -PI {
        x += diff;
    }
    x
}

impl Acrobot {
    /// Builds the env named `Acrobot-v1` (or `Acrobot-v1 (nips)`); it must be reset before the
    /// first step. Errors if `torque_noise_max` is negative or not finite.
    pub fn new(cfg: AcrobotConfig) -> Result<Self, EnvError> {
        let name = match cfg.variant {
            AcrobotVariant::Book => "Acrobot-v1",
            AcrobotVariant::Nips => "Acrobot-v1 (nips)",
        }
        .to_string();
        if !(cfg.torque_noise_max >= 0.0 && cfg.torque_noise_max.is_finite()) {
            return Err(EnvError::InvalidConfig {
                env: name,
                message: format!(
                    "torque_noise_max must be >= 0, got {}",
                    cfg.torque_noise_max
                ),
            });
        }
        let limit = cfg.max_episode_steps;
        Ok(Acrobot {
            cfg,
            name,
            state: [0.0; 4],
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(limit),
        })
    }
    fn observe(&self) -> Vec<f32> {
        let [t1, t2, w1, w2] = self.state;
        [
            math::cos(t1),
            math::sin(t1),
            math::cos(t2),
            math::sin(t2),
            w1,
            w2,
        ]
        .iter()
        .map(|&v| v as f32)
        .collect()
    }
    /// Tip height above the pivot (> 1 terminates).
    fn terminal(s: &[f64; 4]) -> bool {
        -math::cos(s[0]) - math::cos(s[1] + s[0]) > 1.0
    }
}

impl Env for Acrobot {
    fn name(&self) -> &str {
        &self.name
    }
    fn observation_space(&self) -> Space {
        let high = vec![
            1.0,
            1.0,
            1.0,
            1.0,
            MAX_VEL_1 as f32 as f64,
            MAX_VEL_2 as f32 as f64,
        ];
        Space::Box {
            low: high.iter().map(|v| -v).collect(),
            high,
        }
    }
    fn action_space(&self) -> Space {
        Space::Discrete(3)
    }
    /// Each component U(−0.1, 0.1), rounded to f32 as Gymnasium keeps it (acrobot.md §8).
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        self.state = std::array::from_fn(|_| self.rng.random_range(-0.1..0.1f64) as f32 as f64);
        self.clock.reset();
        self.observe()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check(&self.name)?;
        let a = discrete_action(&self.name, action, 3)?;
        let mut tau = TORQUES[a];
        if self.cfg.torque_noise_max > 0.0 {
            let m = self.cfg.torque_noise_max;
            tau += self.rng.random_range(-m..m);
        }
        let s = rk4(self.state, tau, self.cfg.variant);
        self.state = [
            wrap(s[0]),
            wrap(s[1]),
            s[2].clamp(-MAX_VEL_1, MAX_VEL_1),
            s[3].clamp(-MAX_VEL_2, MAX_VEL_2),
        ];
        let terminated = Self::terminal(&self.state);
        let truncated = self.clock.tick(terminated);
        Ok(Step {
            obs: self.observe(),
            reward: if terminated { 0.0 } else { -1.0 },
            terminated,
            truncated,
        })
    }
    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.name, state, 4)?;
        self.state.copy_from_slice(state);
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.cfg.max_episode_steps
    }
    /// Action 1: zero torque.
    fn noop_action(&self) -> Option<Action> {
        Some(Action::Discrete(1))
    }
}
