//! [`McEmSettings`]: the optimizer's settings, with documented defaults and `validate`.

use crate::error::{Error, Result};
#[cfg(doc)]
use crate::{constraint::Constraint, dynamics::Dynamics};

/// Settings of the optimizer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McEmSettings {
    /// Samples per iteration `M_s >= 2`; default 50 (paper).
    pub samples: usize,
    /// Maximum iterations per control step `M_I >= 1`; default 5 (paper).
    pub iterations: usize,
    /// Stop early once the best (dual) cost is `<=` this; default `-inf` (never).
    pub cost_threshold: f64,
    /// Seed of all random streams; default 0.
    pub seed: u64,
    /// Samples per [`Dynamics::step_batch`] call and per parallel task (`>= 1`); default 64.
    /// Results do not depend on it.
    pub batch_size: usize,
    /// Project every sample with [`Constraint::project`] before its rollout; default `false`
    /// (the paper leaves the samples as drawn and lets the dual penalise violations).
    pub project_samples: bool,
}

impl Default for McEmSettings {
    /// `samples = 50`, `iterations = 5`, `cost_threshold = -inf`, `seed = 0`, `batch_size = 64`,
    /// `project_samples = false`.
    fn default() -> Self {
        Self {
            samples: 50,
            iterations: 5,
            cost_threshold: f64::NEG_INFINITY,
            seed: 0,
            batch_size: 64,
            project_samples: false,
        }
    }
}

impl McEmSettings {
    /// Checks every field; one error per violated field.
    pub fn validate(&self) -> Result<()> {
        if self.samples < 2 {
            return Err(Error::TooFewSamples {
                samples: self.samples,
            });
        }
        if self.samples > u32::MAX as usize {
            return Err(Error::TooManySamples {
                samples: self.samples,
            });
        }
        if self.iterations == 0 {
            return Err(Error::ZeroIterations);
        }
        if self.cost_threshold.is_nan() {
            return Err(Error::NanCostThreshold);
        }
        if self.batch_size == 0 {
            return Err(Error::ZeroBatchSize);
        }
        Ok(())
    }
}
