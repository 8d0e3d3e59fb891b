//! Gymnasium's classic-control tasks used as sanity checks: CartPole-v1 (DQN) and
//! Pendulum-v1 (SAC).

pub mod cartpole;
pub mod pendulum;
