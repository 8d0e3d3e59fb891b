//! Pure-Rust environments that match their reference implementations exactly, in the
//! Gymnasium API shape (see [`core`]).
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod acrobot;
pub mod adrl_toy;
pub mod check;
pub mod classic;
pub mod compass_gait;
pub mod contract;
pub mod core;
pub mod delay;
pub mod industrial_benchmark;
pub mod lqr;
pub mod math;
pub mod morimoto;
pub mod planar;
pub mod random_actions;
pub mod registry;
pub mod render;
pub mod stack;
pub mod vec_env;
pub mod walkers;

pub use acrobot::{Acrobot, AcrobotConfig, AcrobotVariant};
pub use adrl_toy::{AdrlToy, ToyKind};
pub use classic::cartpole::{CartPole, CartPoleConfig, Integrator};
pub use classic::pendulum::{Pendulum, PendulumConfig};
pub use compass_gait::{
    CompassGait, CompassGaitConfig, CompassGaitParams, CompassGaitReturnMap, ReturnMapConfig,
};
pub use core::{Action, Env, EnvError, Space, Step};
pub use delay::{
    AgentView, DelayConfig, DelayedEnv, DelayedStep, HindsightTransition, Privileged,
    PrivilegedView, Source, StartPolicy, StochasticDelay,
};
pub use delay::{RandomDelayConfig, RandomDelayEnv, RandomDelayStep};
pub use industrial_benchmark::{IbActions, IbConfig, IbReward, IndustrialBenchmark};
pub use lqr::{Lqr, LqrConfig, LqrSolution};
pub use morimoto::{Links, MorimotoBiped, MorimotoConfig};
pub use registry::{EnvSpec, catalogue};
pub use render::{Figure, Limb, Part};
pub use stack::FrameStack;
pub use vec_env::{VecEnv, VecStep};
