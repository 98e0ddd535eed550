//! The closed-loop trial of the adaptive correction ([`Trial`]): the correction is applied only
//! while the controller's measured cost shows that it helps.
//!
//! A correction that predicts the one-step errors well can still make the closed loop worse:
//! where the actuator saturates, a model that predicts a larger disturbance makes a short-horizon
//! controller push harder into the bounds (measured on the inertial platform at high vibration
//! frequencies, where the correction removed half the one-step error energy and raised the
//! tracking error by half). The one-step error cannot see this; the controller's cost can. So
//! the trial compares the cost the controller incurs without the correction and with it, in
//! blocks of steps:
//!
//! 1. a warm-up block that is not scored (the controller settles, e.g. after a handover),
//!    then a block without the correction (the estimate keeps learning), a block with it and
//!    one without it again;
//! 2. the correction stays on if its block cost less than the mean of the two bracketing it
//!    (a linear trend of the cost cancels); then a block that costs more than
//!    [`TrialSettings::recheck_ratio`] times that winning cost (a change of the plant or the
//!    condition) starts a new comparison;
//! 3. if it lost, it stays off for [`TrialSettings::wait_blocks`] blocks, then is tried again for one block between the
//!    last of them and the next; each further loss doubles the wait, up to
//!    [`TrialSettings::max_wait_blocks`].
//!
//! The first [`TrialSettings::settle_steps`] of every block are not scored (the previous
//! block's inputs still act). A reset (new condition) starts over.

#[cfg(test)]
use crate::compensation::error::CompensationError;
use crate::compensation::error::CompensationResult;

/// Settings of the closed-loop [`Trial`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrialSettings {
    /// Scored steps per block (`> settle_steps`); default 25.
    pub block_steps: usize,
    /// Steps at the start of each block that are not scored; default 5.
    pub settle_steps: usize,
    /// A block with the correction that costs more than this times the cost with which it won
    /// starts a new comparison (`> 1`, infinite: never); default 2.
    pub recheck_ratio: f64,
    /// The wait, in blocks, before a lost correction is tried again (`>= 1`); default 8 (4 s at 50 Hz with the default blocks). Each
    /// further loss doubles it.
    pub wait_blocks: usize,
    /// The longest wait, in blocks (`>= wait_blocks`); default 32.
    pub max_wait_blocks: usize,
}

impl Default for TrialSettings {
    /// `block_steps = 25`, `settle_steps = 5`, `recheck_ratio = 2`, `wait_blocks = 8`,
    /// `max_wait_blocks = 32`.
    fn default() -> Self {
        Self {
            block_steps: 25,
            settle_steps: 5,
            recheck_ratio: 2.0,
            wait_blocks: 8,
            max_wait_blocks: 32,
        }
    }
}

impl TrialSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`CompensationError::InvalidSetting`](crate::compensation::CompensationError::InvalidSetting)
    /// naming the field.
    pub fn validate(&self) -> CompensationResult<()> {
        use crate::setting::check;
        let within = |e: crate::setting::InvalidSetting| e.within("trial");
        check::rule(
            "block_steps",
            self.block_steps,
            self.block_steps > self.settle_steps,
            "must be > trial.settle_steps",
        )
        .map_err(|e| within(e.involving("settle_steps")))?;
        check::rule(
            "recheck_ratio",
            self.recheck_ratio,
            self.recheck_ratio > 1.0,
            "must be > 1 (infinite allowed)",
        )
        .map_err(within)?;
        check::at_least("wait_blocks", self.wait_blocks, 1, "must be >= 1").map_err(within)?;
        check::rule(
            "max_wait_blocks",
            self.max_wait_blocks,
            self.max_wait_blocks >= self.wait_blocks,
            "must be >= trial.wait_blocks",
        )
        .map_err(|e| within(e.involving("wait_blocks")))?;
        Ok(())
    }
}

/// What the current block of a [`Trial`] is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrialPhase {
    /// Without the correction and not scored: the controller settles (e.g. after a handover).
    Warmup,
    /// Without the correction, the reference before the candidate block.
    Before,
    /// With the correction.
    Candidate,
    /// Without the correction, the reference after the candidate block; the comparison ends
    /// with it.
    After,
    /// The correction won and is on.
    On,
    /// The correction lost and is off for the given number of blocks (the last of them is the
    /// next comparison's reference before).
    Off {
        /// Blocks left before the next candidate block.
        remaining: usize,
    },
}

/// The state of the closed-loop trial (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Trial {
    settings: TrialSettings,
    phase: TrialPhase,
    /// Steps into the current block.
    step: usize,
    /// Sum of the scored costs of the current block.
    sum: f64,
    /// Mean cost of the reference block before the candidate.
    before: f64,
    /// Mean cost of the candidate block.
    candidate: f64,
    /// Mean cost with which the correction won.
    winning: f64,
    /// The wait after the next loss.
    wait: usize,
    /// Comparisons the correction won and lost (diagnostics).
    wins: u64,
    losses: u64,
}

impl Trial {
    /// A trial that starts with a warm-up block.
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(settings: TrialSettings) -> CompensationResult<Self> {
        settings.validate()?;
        let mut out = Self {
            settings,
            phase: TrialPhase::Warmup,
            step: 0,
            sum: 0.0,
            before: f64::NAN,
            candidate: f64::NAN,
            winning: f64::NAN,
            wait: settings.wait_blocks,
            wins: 0,
            losses: 0,
        };
        out.reset();
        Ok(out)
    }

    /// The settings.
    pub fn settings(&self) -> &TrialSettings {
        &self.settings
    }

    /// Starts over with a warm-up block (the counts of wins and losses are kept).
    pub fn reset(&mut self) {
        self.phase = TrialPhase::Warmup;
        self.step = 0;
        self.sum = 0.0;
        self.before = f64::NAN;
        self.candidate = f64::NAN;
        self.winning = f64::NAN;
        self.wait = self.settings.wait_blocks;
    }

    /// The current phase.
    pub fn phase(&self) -> TrialPhase {
        self.phase
    }

    /// Whether the correction is applied in the current block.
    #[inline]
    pub fn applies(&self) -> bool {
        matches!(self.phase, TrialPhase::Candidate | TrialPhase::On)
    }

    /// Comparisons the correction won and lost since construction.
    pub fn record(&self) -> (u64, u64) {
        (self.wins, self.losses)
    }

    /// Scores one control step's cost (`>= 0`, e.g. the squared tracking error, of a step on
    /// which the correction could act); a non-finite or negative cost is skipped.
    pub fn score(&mut self, cost: f64) {
        if !(cost.is_finite() && cost >= 0.0) {
            return;
        }
        self.step += 1;
        if self.step <= self.settings.settle_steps {
            return;
        }
        self.sum += cost;
        if self.step < self.settings.block_steps {
            return;
        }
        let mean = self.sum / (self.settings.block_steps - self.settings.settle_steps) as f64;
        self.step = 0;
        self.sum = 0.0;
        self.phase = self.next(mean);
    }

    /// The phase after a block of mean cost `mean`.
    fn next(&mut self, mean: f64) -> TrialPhase {
        match self.phase {
            TrialPhase::Warmup => TrialPhase::Before,
            TrialPhase::Before => {
                self.before = mean;
                TrialPhase::Candidate
            }
            TrialPhase::Candidate => {
                self.candidate = mean;
                TrialPhase::After
            }
            // The references bracket the candidate, so a linear trend of the cost (the
            // controller still settling, a slow drift) does not decide the comparison.
            TrialPhase::After if self.candidate < 0.5 * (self.before + mean) => {
                self.wins += 1;
                self.winning = self.candidate;
                self.wait = self.settings.wait_blocks;
                TrialPhase::On
            }
            TrialPhase::After => {
                self.losses += 1;
                self.before = mean;
                let remaining = self.wait;
                self.wait = (self.wait * 2).min(self.settings.max_wait_blocks);
                TrialPhase::Off { remaining }
            }
            TrialPhase::On if mean > self.settings.recheck_ratio * self.winning => {
                TrialPhase::Before
            }
            TrialPhase::On => TrialPhase::On,
            TrialPhase::Off { remaining } => {
                self.before = mean;
                if remaining > 1 {
                    TrialPhase::Off {
                        remaining: remaining - 1,
                    }
                } else {
                    TrialPhase::Candidate
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(trial: &mut Trial, blocks: usize, cost: impl Fn(bool) -> f64) -> Vec<bool> {
        let mut applied = Vec::new();
        for _ in 0..blocks {
            applied.push(trial.applies());
            for _ in 0..trial.settings().block_steps {
                let c = cost(trial.applies());
                trial.score(c);
            }
        }
        applied
    }

    #[test]
    fn a_correction_that_helps_stays_on_after_one_comparison() {
        let mut t = Trial::new(TrialSettings::default()).unwrap();
        let applied = run(&mut t, 7, |on| if on { 1.0 } else { 2.0 });
        // Warm-up, before, candidate, after, then on.
        assert_eq!(applied, [false, false, true, false, true, true, true]);
        assert_eq!(t.record(), (1, 0));
    }

    #[test]
    fn a_correction_that_hurts_is_tried_again_with_doubling_waits() {
        let mut t = Trial::new(TrialSettings::default()).unwrap();
        let applied = run(&mut t, 16, |on| if on { 3.0 } else { 2.0 });
        // Warm-up, before, candidate, after (loses), off 8, candidate, after, off 16, ...
        let on = [2, 12];
        let expected: Vec<bool> = (0..16).map(|b| on.contains(&b)).collect();
        assert_eq!(applied, expected);
        assert_eq!(t.record(), (0, 2));
    }

    #[test]
    fn a_rise_of_the_winning_cost_starts_a_new_comparison_and_reset_starts_over() {
        let mut t = Trial::new(TrialSettings::default()).unwrap();
        run(&mut t, 4, |on| if on { 1.0 } else { 2.0 });
        assert_eq!(t.phase(), TrialPhase::On);
        // The plant changed: with the correction it now costs 5 (> 2 x 1), without it 4.
        let applied = run(&mut t, 5, |on| if on { 5.0 } else { 4.0 });
        assert_eq!(applied, [true, false, true, false, false]);
        assert_eq!(t.record(), (1, 1));
        t.reset();
        assert_eq!((t.phase(), t.applies()), (TrialPhase::Warmup, false));
        // Settling steps and invalid costs are not scored.
        t.score(f64::NAN);
        t.score(-1.0);
        assert_eq!(t.step, 0);
    }

    #[test]
    fn invalid_settings_name_the_field() {
        for (s, field) in [
            (
                TrialSettings {
                    block_steps: 5,
                    ..TrialSettings::default()
                },
                "trial.block_steps",
            ),
            (
                TrialSettings {
                    recheck_ratio: 1.0,
                    ..TrialSettings::default()
                },
                "trial.recheck_ratio",
            ),
            (
                TrialSettings {
                    max_wait_blocks: 7,
                    ..TrialSettings::default()
                },
                "trial.max_wait_blocks",
            ),
            (
                TrialSettings {
                    wait_blocks: 0,
                    ..TrialSettings::default()
                },
                "trial.wait_blocks",
            ),
        ] {
            match Trial::new(s) {
                Err(CompensationError::InvalidSetting(e)) => assert_eq!(e.field(), field),
                other => panic!("{other:?}"),
            }
        }
    }
}
