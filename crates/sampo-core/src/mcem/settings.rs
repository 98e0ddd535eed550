//! [`McEmSettings`]: the optimizer's settings, with documented defaults and `validate`.

use crate::constraint::SampleHandling;
use crate::error::Result;
use crate::setting::check;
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
    /// Batches evaluated between two checks of the deadline (`>= 1`), run in parallel with
    /// the `parallel` feature; default 1 (the finest check: a step ends at most one batch after
    /// its deadline). Set it to the number of threads to keep them busy under a deadline. Only
    /// read with a deadline; where the deadline cuts depends on it, never on the thread count.
    pub batches_per_check: usize,
    /// What happens to a drawn sample before its rollout; default [`SampleHandling::Project`]
    /// (every sample is projected with [`Constraint::project`]; the paper's
    /// [`SampleHandling::AsDrawn`] leaves them as drawn and lets the dual penalise violations).
    pub sample_handling: SampleHandling,
}

impl Default for McEmSettings {
    /// `samples = 50`, `iterations = 5`, `cost_threshold = -inf`, `seed = 0`, `batch_size = 64`,
    /// `batches_per_check = 1`, `sample_handling = Project`.
    fn default() -> Self {
        Self {
            samples: 50,
            iterations: 5,
            cost_threshold: f64::NEG_INFINITY,
            seed: 0,
            batch_size: 64,
            batches_per_check: 1,
            sample_handling: SampleHandling::Project,
        }
    }
}

impl McEmSettings {
    /// The paper's optimizer: the defaults (`M_s = 50`, `M_I = 5`) with the samples rolled out
    /// as drawn ([`SampleHandling::AsDrawn`]); pair it with
    /// [`DualSettings::paper`](crate::DualSettings::paper) to reproduce Algorithm 1.
    pub fn paper() -> Self {
        Self {
            sample_handling: SampleHandling::AsDrawn,
            ..Self::default()
        }
    }

    /// Checks every field; one error per violated field.
    pub fn validate(&self) -> Result<()> {
        check::at_least("samples", self.samples, 2, "must be at least 2")?;
        check::at_most(
            "samples",
            self.samples,
            u32::MAX as usize,
            "must be at most 2^32 - 1 (the random streams' sample index)",
        )?;
        check::at_least("iterations", self.iterations, 1, "must be at least 1")?;
        check::not_nan("cost_threshold", self.cost_threshold)?;
        check::at_least("batch_size", self.batch_size, 1, "must be at least 1")?;
        check::at_least(
            "batches_per_check",
            self.batches_per_check,
            1,
            "must be at least 1",
        )?;
        Ok(())
    }
}
