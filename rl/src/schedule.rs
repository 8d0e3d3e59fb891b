//! Schedules of a scalar over training steps (ε-greedy exploration, PER's β).

use serde::{Deserialize, Serialize};

/// From `start` at step 0 to `end` at step `steps`, constant after.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Linear {
    /// The value at step 0.
    pub start: f64,
    /// The value from step `steps` on.
    pub end: f64,
    /// The number of steps of the ramp; 0 means `end` from step 0.
    pub steps: u64,
}

impl Linear {
    /// The value at training step `step`: linear interpolation, clamped at `end` after `steps`.
    pub fn at(&self, step: u64) -> f64 {
        let frac = if self.steps == 0 {
            1.0
        } else {
            (step as f64 / self.steps as f64).min(1.0)
        };
        self.start + (self.end - self.start) * frac
    }
}
