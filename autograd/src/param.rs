//! Persistent parameters: a tensor with a process-unique id, borrowed by each step's graph.

use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use crate::{Float, Tensor};

static NEXT_PARAM_ID: AtomicU64 = AtomicU64::new(1);

/// Identity of a parameter within this process. Clones and deserialised copies get fresh ids,
/// so a target network can never be confused with its online network in a gradient map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParamId(u64);

impl ParamId {
    /// A new, never-used id.
    pub fn fresh() -> Self {
        ParamId(NEXT_PARAM_ID.fetch_add(1, Ordering::Relaxed))
    }
}

/// A trainable tensor. Modules own their `Param`s; `Graph::param` borrows them zero-copy.
#[derive(Debug, Serialize, Deserialize)]
#[serde(bound(serialize = "", deserialize = ""))]
pub struct Param<T: Float = f32> {
    #[serde(skip, default = "ParamId::fresh")]
    id: ParamId,
    /// The current values; optimisers update them in place between steps.
    pub value: Tensor<T>,
}

impl<T: Float> Param<T> {
    /// Wraps `value` as a new parameter with a fresh [`ParamId`].
    pub fn new(value: Tensor<T>) -> Self {
        Param {
            id: ParamId::fresh(),
            value,
        }
    }
    /// This parameter's process-unique id (a clone has a different one).
    pub fn id(&self) -> ParamId {
        self.id
    }
}

/// A clone is a different parameter: same values, fresh id.
impl<T: Float> Clone for Param<T> {
    fn clone(&self) -> Self {
        Param::new(self.value.clone())
    }
}
