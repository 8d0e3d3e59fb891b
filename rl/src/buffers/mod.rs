//! Experience replay: a struct-of-arrays ring buffer (uniform sampling), n-step returns that
//! never cross an episode boundary, and prioritised replay on sum/min trees
//! (algorithms.md §0.4 and §3).

pub mod nstep;
pub mod prioritized;
pub mod replay;
pub mod sum_tree;

pub use nstep::NStep;
pub use prioritized::{PrioritizedReplay, Priority};
pub use replay::{Batch, ReplayBuffer, Transition};
pub use sum_tree::{MinTree, SumTree};
