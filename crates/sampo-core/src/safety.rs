//! The hard safety net of the controller: [`SafetyNet`], and how the output is moved into the
//! constraint set and the hard bounds (see [`SafetyNet`]).

use crate::constraint::{Constraint, InputBounds};
use crate::dual::total_violation;
use crate::error::{Error, Result};
use crate::setting::InvalidSetting;

/// The hard safety net: every input leaving the controller is finite and inside `bounds`; when
/// nothing better is available it is the previous input or `neutral`.
///
/// With a constraint that includes a box ([`Constraint::bounds`], e.g. [`BoxRate`](crate::BoxRate)),
/// take the bounds from it ([`SafetyNet::from_constraint`]); the controller rejects a safety net
/// whose bounds differ from the constraint's.
///
/// # How the output lands
/// The controller moves the policy mean (the whole sequence) into the constraint set and the
/// box, then applies its first input. The constraint's projection comes first. A point it left
/// outside the box is clamped and projected again, alternating (8 rounds at most): the clamp
/// never moves a point that is already in the box, so it cannot undo a projection that reached
/// the intersection. Should the alternation end outside the constraint set (alternating
/// projections can approach an intersection without reaching it), the sequence moves along the
/// segment towards a feasible anchor (the previous input or the neutral one, repeated over the
/// horizon, as they are or projected) to the last feasible point of a bisection. The output is
/// always inside the box; [`StepReport::output_violation`](crate::StepReport) is the remaining
/// violation (0 in the constraint set), and a projection that writes a non-finite value makes
/// the step fall back with [`Status::NumericalError`](crate::Status).
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyNet {
    bounds: InputBounds,
    neutral: Vec<f64>,
}

/// Rounds of "clamp into the box, re-project" before the output falls back to the segment
/// towards a feasible anchor (see [`SafetyNet::land`]).
const LANDING_ROUNDS: usize = 8;

/// Bisection steps on that segment: the feasible end moves to within `2^-48` of the
/// alternation's point.
const BISECTION_STEPS: usize = 48;

impl SafetyNet {
    /// A safety net with the hard `bounds` and a `neutral` input inside them.
    pub fn new(bounds: InputBounds, neutral: Vec<f64>) -> Result<Self> {
        if neutral.len() != bounds.dim() {
            return Err(Error::DimensionMismatch {
                field: "neutral_input",
                expected: bounds.dim(),
                found: neutral.len(),
            });
        }
        for (index, &value) in neutral.iter().enumerate() {
            if !(value.is_finite()
                && value >= bounds.lower()[index]
                && value <= bounds.upper()[index])
            {
                return Err(InvalidSetting::element(
                    "neutral_input",
                    index,
                    value,
                    "must be finite and inside the hard bounds",
                )
                .involving("bounds")
                .into());
            }
        }
        Ok(Self { bounds, neutral })
    }

    /// A safety net with the box the constraint declares ([`Constraint::bounds`]) and a
    /// `neutral` input inside it; [`Error::ConstraintWithoutBounds`] if it declares none.
    pub fn from_constraint<K: Constraint + ?Sized>(
        constraint: &K,
        neutral: Vec<f64>,
    ) -> Result<Self> {
        let bounds = constraint
            .bounds()
            .ok_or(Error::ConstraintWithoutBounds)?
            .clone();
        Self::new(bounds, neutral)
    }

    /// The hard bounds.
    pub fn bounds(&self) -> &InputBounds {
        &self.bounds
    }

    /// The neutral input.
    pub fn neutral(&self) -> &[f64] {
        &self.neutral
    }

    /// `Ok` unless the constraint declares a box that differs from the hard bounds
    /// ([`Error::BoundsDisagree`] naming the first input that differs).
    pub fn check_agrees<K: Constraint + ?Sized>(&self, constraint: &K) -> Result<()> {
        match constraint.bounds() {
            Some(b) => match self.bounds.first_difference(b) {
                Some(index) => Err(Error::BoundsDisagree { index }),
                None => Ok(()),
            },
            None => Ok(()),
        }
    }

    /// Moves the input sequence `inputs` (`horizon x n_u`) into the constraint set and the hard
    /// bounds as described in the [type docs](SafetyNet), and reports how it went. `values`
    /// (the constraint's components) and `scratch` (`2 * inputs.len()`) are scratch.
    pub(crate) fn land<K: Constraint + ?Sized>(
        &self,
        constraint: &K,
        inputs: &mut [f64],
        previous: Option<&[f64]>,
        values: &mut [f64],
        scratch: &mut [f64],
    ) -> Landing {
        let violation_of = |u: &[f64], values: &mut [f64]| {
            constraint.evaluate(u, previous, values);
            total_violation(values)
        };
        constraint.project(inputs, previous);
        let mut violation = f64::NAN;
        for round in 0..LANDING_ROUNDS {
            if inputs.iter().any(|v| !v.is_finite()) {
                return Landing {
                    violation: f64::NAN,
                    non_finite: true,
                };
            }
            if !self.bounds.contains(inputs) {
                self.bounds.clamp(inputs, &self.neutral);
            }
            violation = violation_of(inputs, values);
            if violation == 0.0 || round + 1 == LANDING_ROUNDS {
                break;
            }
            constraint.project(inputs, previous);
        }
        if violation > 0.0 {
            let (anchor, point) = scratch.split_at_mut(inputs.len());
            if self.find_anchor(constraint, previous, values, anchor) {
                violation = self.bisect(constraint, inputs, previous, values, anchor, point);
            } else {
                violation = violation_of(inputs, values);
            }
        }
        Landing {
            violation,
            non_finite: false,
        }
    }

    /// Writes a feasible sequence into `anchor`, if one of the candidates is: the previous input
    /// and the neutral one, each repeated over the horizon, as they are or projected.
    fn find_anchor<K: Constraint + ?Sized>(
        &self,
        constraint: &K,
        previous: Option<&[f64]>,
        values: &mut [f64],
        anchor: &mut [f64],
    ) -> bool {
        let feasible = |anchor: &[f64], values: &mut [f64]| {
            constraint.evaluate(anchor, previous, values);
            self.bounds.contains(anchor) && total_violation(values) == 0.0
        };
        for start in [previous, Some(&self.neutral[..])].into_iter().flatten() {
            for row in anchor.chunks_exact_mut(start.len()) {
                row.copy_from_slice(start);
            }
            if feasible(anchor, values) {
                return true;
            }
            constraint.project(anchor, previous);
            if feasible(anchor, values) {
                return true;
            }
        }
        false
    }

    /// Moves `inputs` (in the box, infeasible) to the feasible point nearest it on the
    /// segment from the feasible `anchor`, found by bisection; returns its violation (0).
    fn bisect<K: Constraint + ?Sized>(
        &self,
        constraint: &K,
        inputs: &mut [f64],
        previous: Option<&[f64]>,
        values: &mut [f64],
        anchor: &[f64],
        point: &mut [f64],
    ) -> f64 {
        let at = |t: f64, point: &mut [f64], inputs: &[f64]| {
            for ((p, &a), &x) in point.iter_mut().zip(anchor).zip(inputs) {
                *p = a + t * (x - a);
            }
        };
        // `lo` is always feasible (the anchor at 0), `hi` never.
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..BISECTION_STEPS {
            let t = 0.5 * (lo + hi);
            at(t, point, inputs);
            constraint.evaluate(point, previous, values);
            if self.bounds.contains(point) && total_violation(values) == 0.0 {
                lo = t;
            } else {
                hi = t;
            }
        }
        // The same arithmetic as the accepted test: the same bits.
        at(lo, point, inputs);
        inputs.copy_from_slice(point);
        0.0
    }
}

/// How [`SafetyNet::land`] went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Landing {
    /// Total violation `sum_j max(C_j, 0)` of the landed sequence (0: in the constraint set).
    pub violation: f64,
    /// The constraint's projection wrote a non-finite value; the sequence is unusable.
    pub non_finite: bool,
}
