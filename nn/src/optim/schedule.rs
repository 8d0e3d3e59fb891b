//! Learning-rate schedules: `opt.set_lr(schedule.at(step))` before each step.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum LrSchedule {
    Constant(f64),
    /// From `start` at step 0 to `end` at step `steps`, constant after.
    Linear {
        start: f64,
        end: f64,
        steps: u64,
    },
}

impl LrSchedule {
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
