//! Learning-rate schedules: `opt.set_lr(schedule.at(step))` before each step.

use serde::{Deserialize, Serialize};

/// A learning rate as a function of the step count.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum LrSchedule {
    /// The same rate at every step.
    Constant(f64),
    /// From `start` at step 0 to `end` at step `steps`, constant after.
    Linear {
        /// Rate at step 0.
        start: f64,
        /// Rate at step `steps` and after.
        end: f64,
        /// Length of the ramp in steps; 0 gives `end` from step 0.
        steps: u64,
    },
}

impl LrSchedule {
    /// The learning rate at step `step` (counted from 0).
    pub fn at(&self, step: u64) -> f64 {
        match *self {
            LrSchedule::Constant(lr) => lr,
            LrSchedule::Linear { start, end, steps } => {
                let frac = if steps == 0 {
                    1.0
                } else {
                    (step as f64 / steps as f64).min(1.0)
                };
                start + (end - start) * frac
            }
        }
    }
}
