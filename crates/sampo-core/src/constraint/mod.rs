//! Input constraints `C(u) <= 0` over the whole input sequence: the [`Constraint`] trait and the
//! provided sets, which compose.
//!
//! - [`InputBounds`]: the box `lower <= u_k <= upper` (the paper's `B u <= g` with
//!   `B = [I, -I]^T`, `g = [u_max, -u_min]`); also the hard bounds of the
//!   [`SafetyNet`](crate::SafetyNet).
//! - [`RateLimit`]: `|u_k - u_{k-1}| <= rate`, with `u_{-1}` the input applied at the previous
//!   control step.
//! - [`BoxRate`]: the box and (optionally) the rate limits composed, with the exact projection
//!   onto their intersection.
//! - [`Intersection`]: any two constraints at once (e.g. a nonlinear set beside a [`BoxRate`]),
//!   projected by alternating the two projections.
//!
//! How the optimizer handles a constraint is chosen in its settings: [`SampleHandling`] (project
//! the samples, the default, or roll them out as drawn) and the dual's rule
//! ([`DualUpdate`](crate::DualUpdate)).

mod bounds;
mod box_rate;
mod intersection;
mod rate;

pub use bounds::InputBounds;
pub use box_rate::BoxRate;
pub use intersection::Intersection;
pub use rate::RateLimit;

/// Constraints `C(u) <= 0` on an input sequence `u` (`horizon x n_u`, row-major).
///
/// Each component of `C` gets its own Lagrange multiplier. Only [`components`](Self::components)
/// and [`evaluate`](Self::evaluate) are required.
pub trait Constraint: Send + Sync {
    /// Number of components of `C(u)` for a horizon of `horizon` steps.
    fn components(&self, horizon: usize) -> usize;

    /// Writes `C(u)` into `out` (`out.len() == components(horizon)`); a component `> 0` is a
    /// violation by that amount. `previous` is the input applied at the last control step (for
    /// rate limits), `None` before the first one.
    ///
    /// # Non-finite components
    /// - `-inf` is satisfied by an unbounded amount (e.g. `lower - u` overflowing for bounds
    ///   near `f64::MAX`, or the distance to an obstacle that is absent): it counts as
    ///   satisfied everywhere, adds 0 to every violation
    ///   ([`total_violation`](crate::dual::total_violation),
    ///   [`StepReport::output_violation`](crate::StepReport::output_violation)); in its
    ///   multiplier's update ([`Dual::update`](crate::Dual::update)) it does not raise the
    ///   multiplier, and under the default rule it lowers it to 0, as a very large margin does.
    /// - `+inf` is an infinite violation: a sample with one gets no weight (it is invalid), and
    ///   a reported violation is `+inf`.
    /// - `NaN` is unknown: the sample gets no weight, a reported violation is `NaN`.
    ///
    /// Called from several threads at once (one call per sample, `&self`), so it must not
    /// depend on the order of the calls.
    fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]);

    /// Moves `inputs` into the feasible set, in place. The contract: a finite result is one
    /// [`evaluate`](Self::evaluate) accepts (every component `<= 0`, exactly, in floating
    /// point), and a feasible input is left unchanged; a non-finite input may stay non-finite
    /// (the controller reports it). A projection that can only come close (e.g. alternating
    /// projections, [`Intersection`]) documents it. The default leaves the inputs unchanged (a
    /// constraint handled by the dual alone).
    fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
        let _ = (inputs, previous);
    }

    /// Projects many samples at once: `samples` holds consecutive input sequences of `dim`
    /// elements each (a trailing shorter one too), each moved as
    /// [`project`](Self::project) moves it, with the same `previous`. The optimizer calls this
    /// once per batch of samples. The default calls `project` on each sample (nothing when
    /// `dim == 0`); an override must give the same values, bit for bit (the provided box and
    /// rate constraints do, in one pass over the batch).
    fn project_batch(&self, samples: &mut [f64], dim: usize, previous: Option<&[f64]>) {
        if dim == 0 {
            return;
        }
        for sample in samples.chunks_mut(dim) {
            self.project(sample, previous);
        }
    }

    /// The number of inputs `n_u` the constraint is built for, if fixed (default `None`: any).
    /// The controller checks it against the model's
    /// [`control_dim`](crate::Dynamics::control_dim).
    fn control_dim(&self) -> Option<usize> {
        None
    }

    /// The box the feasible set lies in, if the constraint includes one: every result of
    /// [`project`](Self::project) lies inside it. Default `None`. The controller checks that its
    /// [`SafetyNet`](crate::SafetyNet) has the same bounds
    /// ([`SafetyNet::from_constraint`](crate::SafetyNet::from_constraint) takes them from here),
    /// so the hard bounds are written once and cannot disagree.
    fn bounds(&self) -> Option<&InputBounds> {
        None
    }
}

/// A reference or a box of a constraint is the constraint.
macro_rules! forward_constraint {
    ($($wrapper:ty),*) => {$(
        impl<K: Constraint + ?Sized> Constraint for $wrapper {
            fn components(&self, horizon: usize) -> usize {
                (**self).components(horizon)
            }
            fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]) {
                (**self).evaluate(inputs, previous, out);
            }
            fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
                (**self).project(inputs, previous);
            }
            fn project_batch(&self, samples: &mut [f64], dim: usize, previous: Option<&[f64]>) {
                (**self).project_batch(samples, dim, previous);
            }
            fn control_dim(&self) -> Option<usize> {
                (**self).control_dim()
            }
            fn bounds(&self) -> Option<&InputBounds> {
                (**self).bounds()
            }
        }
    )*};
}

forward_constraint!(&K, Box<K>);

/// What the optimizer does with a drawn sample before its rollout (the other half of constraint
/// handling, beside the dual's [`DualUpdate`](crate::DualUpdate)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SampleHandling {
    /// Project every sample with [`Constraint::project`] (default). The rollouts and the
    /// ranking see feasible inputs only, so a constraint with an exact projection (box, rate
    /// limits, a disk) costs the optimizer nothing; the dual handles what the projection leaves.
    /// The policy is refitted to the samples as drawn and its mean is then projected: fitting
    /// the projected samples collapses the variance along an active bound. Measured on a
    /// box-constrained LQ problem, the first input converges to the exact optimum as `M_s`
    /// grows, with every weighting (README, "Constraint handling").
    #[default]
    Project,
    /// Project every sample in place: the rollouts, the ranking and the refit all see the
    /// projected samples. The distribution's variance shrinks along active bounds, which holds
    /// CEM and MPPI short of a box optimum on the LQ problem, but keeps the policy close to the
    /// feasible set when the constraint depends on the previous input (tight rate limits: the
    /// inertial platform's EM-MPC measures better with it).
    ProjectAndFitProjected,
    /// Roll the samples out as drawn and let the dual penalise violations (the paper). For
    /// constraints without a projection, or to reproduce the paper.
    AsDrawn,
}

/// No constraint at all (zero components).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Unconstrained;

impl Constraint for Unconstrained {
    fn components(&self, _horizon: usize) -> usize {
        0
    }
    fn evaluate(&self, _inputs: &[f64], _previous: Option<&[f64]>, _out: &mut [f64]) {}
}
