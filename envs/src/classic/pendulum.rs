//! Pendulum-v1, exactly as Gymnasium 1.4 (spec: classic-control.md Part B).
//!
//! Torque-limited swing-up; θ = 0 is upright and is never wrapped in the state; the cost of
//! a step uses the state *before* it; the velocity is clipped to ±8 before it moves the
//! angle; every episode lasts 200 steps (no termination).
//!
//! Action rule, as Gymnasium documents it: a finite torque outside [−2, 2] is **clipped**
//! (agents rely on it, e.g. exploration noise on a ±2 action). Unlike Gymnasium, NaN or ±inf
//! and a wrong number of components are errors. An f32 action computes the two torque terms in
//! f32, as NumPy does for an f32 array (§B5); an f64 action computes in f64 (§B4).

use std::f64::consts::PI;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::core::{
    Action, Env, EnvError, EpisodeClock, Space, Step, check_continuous, check_state,
};
use crate::math::{self, pow2, pow2f};

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
const DT: f64 = 0.05;

/// Settings of [`Pendulum`]; the default is Pendulum-v1 (g = 10, 200 steps).
#[derive(Clone, Debug)]
pub struct PendulumConfig {
    /// Gravity (Pendulum-v1: 10.0).
    pub g: f64,
    /// Time limit (Pendulum-v1: 200); the only way an episode ends.
    pub max_episode_steps: Option<usize>,
}

impl Default for PendulumConfig {
    fn default() -> Self {
        PendulumConfig {
            g: 10.0,
            max_episode_steps: Some(200),
        }
    }
}

/// The Pendulum swing-up environment: state (θ, θ̇), observation [cos θ, sin θ, θ̇], one
/// continuous torque in [−2, 2] N·m, reward −(θ² + 0.1·θ̇² + 0.001·u²) with θ normalised.
pub struct Pendulum {
    cfg: PendulumConfig,
    state: [f64; 2],
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
}

/// The torque terms of the cost and the acceleration, (0.001·u², 3·u), in the action's
/// precision, and the clipped torque.
fn torque_terms(action: &Action) -> (f64, f64, f64) {
    match action {
        Action::F32(a) => {
            let u = a[0].clamp(-(MAX_TORQUE as f32), MAX_TORQUE as f32);
            let cost_u = 0.001f32 * pow2f(u);
            (u as f64, cost_u as f64, (3.0f32 * u) as f64)
        }
        _ => {
            let u = action.to_f64()[0].clamp(-MAX_TORQUE, MAX_TORQUE);
            (u, 0.001 * pow2(u), 3.0 * u)
        }
    }
}

/// θ folded into [−π, π] with the floored modulo of §B4.
fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    /// Builds the env `Pendulum-v1`; it must be reset before the first step. Errors if `g` is not
    /// finite.
    pub fn new(cfg: PendulumConfig) -> Result<Self, EnvError> {
        if !(cfg.g.is_finite()) {
            return Err(EnvError::InvalidConfig {
                env: "Pendulum-v1".into(),
                message: format!("g must be finite, got {}", cfg.g),
            });
        }
        let limit = cfg.max_episode_steps;
        Ok(Pendulum {
            cfg,
            state: [0.0; 2],
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(limit),
        })
    }
    fn observe(&self) -> Vec<f32> {
        let [th, thdot] = self.state;
        vec![math::cos(th) as f32, math::sin(th) as f32, thdot as f32]
    }
    /// The torque actually applied for `action` (after validation and clipping).
    pub fn applied_torque(action: &Action) -> f64 {
        torque_terms(action).0
    }
}

impl Env for Pendulum {
    fn name(&self) -> &str {
        "Pendulum-v1"
    }
    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![-1.0, -1.0, -MAX_SPEED],
            high: vec![1.0, 1.0, MAX_SPEED],
        }
    }
    fn action_space(&self) -> Space {
        Space::Box {
            low: vec![-MAX_TORQUE],
            high: vec![MAX_TORQUE],
        }
    }
    /// θ ~ U(−π, π), θ̇ ~ U(−1, 1), kept as f64 (§B7).
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        self.state = [
            self.rng.random_range(-PI..PI),
            self.rng.random_range(-1.0..1.0),
        ];
        self.clock.reset();
        self.observe()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check("Pendulum-v1")?;
        check_continuous("Pendulum-v1", action, 1)?;
        let (_, cost_u, acc_u) = torque_terms(action);
        let [th, thdot] = self.state;
        let g = self.cfg.g;
        // (3g)/(2l) with l = 1; the torque coefficient 3/(m·l²) = 3 is inside `acc_u`
        let k_sin = 3.0 * g / 2.0;
        let cost = (pow2(angle_normalize(th)) + 0.1 * pow2(thdot)) + cost_u;
        let new_thdot = (thdot + (k_sin * math::sin(th) + acc_u) * DT).clamp(-MAX_SPEED, MAX_SPEED);
        let new_th = th + new_thdot * DT;
        self.state = [new_th, new_thdot];
        let truncated = self.clock.tick(false);
        Ok(Step {
            obs: self.observe(),
            reward: -cost,
            terminated: false,
            truncated,
        })
    }
    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state("Pendulum-v1", state, 2)?;
        self.state.copy_from_slice(state);
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.cfg.max_episode_steps
    }
}
