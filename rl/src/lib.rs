//! Replay, RL algorithms, delayed-RL methods and the `delayrl` command line.
#![forbid(unsafe_code)]

pub mod buffers;
pub mod checkpoint;
pub mod demo;
pub mod dqn;
pub mod error;
pub mod plot;
pub mod render;
pub mod reproduce;
pub mod rollout;
pub mod run;
pub mod sac;
pub mod schedule;
pub mod trainer;

pub use error::RlError;
