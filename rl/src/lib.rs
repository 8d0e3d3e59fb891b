//! Replay, RL algorithms, delayed-RL methods and the `delayrl` command line.
#![forbid(unsafe_code)]

pub mod buffers;
pub mod demo;
pub mod dqn;
pub mod rollout;
pub mod sac;
pub mod schedule;
pub mod trainer;
