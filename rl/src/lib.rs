//! Replay, the learner interface, the RL algorithms (the delayed-RL family among them), the
//! reproductions of published tables and the `delayrl` command line.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod algorithms;
pub mod belief;
pub mod checkpoint;
pub mod cli;
pub mod common;
pub mod dataset;
pub mod demo;
pub mod error;
pub mod learner;
pub mod offline;
pub mod plot;
pub mod registry;
pub mod render;
pub mod replay;
pub mod reproduce;
pub mod return_map;
pub mod rollout;
pub mod run;
pub mod schedule;
pub mod tensorboard;
pub mod trainer;

pub use error::RlError;
