//! Two constraints at once: [`Intersection`].

use super::{Constraint, InputBounds};
use crate::error::{Error, Result};
use crate::setting::check;

/// The intersection of two constraint sets: `C(u) = (C_first(u), C_second(u))`, feasible when
/// both are. Nest it for more (`Intersection::new(Intersection::new(a, b)?, c)?`).
///
/// The projection alternates the two projections ([`Intersection::rounds`] times, first then
/// second) and ends with a clamp into the common box when either part has one
/// ([`Constraint::bounds`]). For two convex sets that intersect, alternating projections
/// converge to a point of the intersection, but not always in finitely many rounds, so this
/// projection can end slightly outside the first set. The controller copes with that (see
/// [`RecedingHorizon`](crate::RecedingHorizon): it checks the output with `evaluate` and moves
/// it into the set); inside the optimizer a sample that is slightly off is penalised by the
/// dual.
///
/// # Example: a disk beside a box
/// ```
/// use sampo_core::{BoxRate, Constraint, InputBounds, Intersection};
///
/// /// `||u_k - c|| <= r` for every step `k` (two inputs).
/// struct Disk { c: [f64; 2], r: f64 }
///
/// impl Constraint for Disk {
///     fn components(&self, horizon: usize) -> usize {
///         horizon
///     }
///     fn evaluate(&self, u: &[f64], _previous: Option<&[f64]>, out: &mut [f64]) {
///         for (c, step) in out.iter_mut().zip(u.chunks_exact(2)) {
///             *c = (step[0] - self.c[0]).hypot(step[1] - self.c[1]) - self.r;
///         }
///     }
///     fn project(&self, u: &mut [f64], _previous: Option<&[f64]>) {
///         for step in u.chunks_exact_mut(2) {
///             let (dx, dy) = (step[0] - self.c[0], step[1] - self.c[1]);
///             let norm = dx.hypot(dy);
///             if norm > self.r {
///                 step[0] = self.c[0] + dx * (self.r / norm);
///                 step[1] = self.c[1] + dy * (self.r / norm);
///             }
///         }
///     }
/// }
///
/// let bounds = InputBounds::uniform(2, -1.0, 1.0)?;
/// let both = Intersection::new(Disk { c: [1.0, 1.0], r: 0.5 }, BoxRate::new(bounds.clone()))?;
/// assert_eq!(both.components(3), 3 + 12);
/// assert_eq!(Constraint::bounds(&both), Some(&bounds));
/// let mut u = [3.0, -2.0];
/// both.project(&mut u, None);
/// assert!(bounds.contains(&u));
/// # Ok::<(), sampo_core::Error>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Intersection<A, B> {
    first: A,
    second: B,
    bounds: Option<InputBounds>,
    n_u: usize,
    rounds: usize,
}

/// Default of [`Intersection::rounds`].
const DEFAULT_ROUNDS: usize = 4;

impl<A: Constraint, B: Constraint> Intersection<A, B> {
    /// Both constraints. At least one must declare its number of inputs
    /// ([`Constraint::control_dim`]) and they must agree where both do; their boxes (if both
    /// have one) must overlap: the common box is their intersection.
    pub fn new(first: A, second: B) -> Result<Self> {
        let n_u = match (first.control_dim(), second.control_dim()) {
            (Some(a), Some(b)) => {
                Error::check_dimension("intersection control_dim", a, b)?;
                a
            }
            (Some(n), None) | (None, Some(n)) => n,
            (None, None) => return Err(Error::UnknownControlDim),
        };
        if n_u == 0 {
            return Err(Error::ZeroControlDim);
        }
        let bounds = match (first.bounds(), second.bounds()) {
            (Some(a), Some(b)) => {
                Error::check_dimension("intersection bounds", a.dim(), b.dim())?;
                let lower = a.lower().iter().zip(b.lower()).map(|(x, y)| x.max(*y));
                let upper = a.upper().iter().zip(b.upper()).map(|(x, y)| x.min(*y));
                Some(InputBounds::new(lower.collect(), upper.collect())?)
            }
            (a, b) => a.or(b).cloned(),
        };
        Ok(Self {
            first,
            second,
            bounds,
            n_u,
            rounds: DEFAULT_ROUNDS,
        })
    }

    /// Sets the number of alternations of the projection (`>= 1`; default 4).
    pub fn with_rounds(mut self, rounds: usize) -> Result<Self> {
        check::at_least("rounds", rounds, 1, "must be at least 1")?;
        self.rounds = rounds;
        Ok(self)
    }

    /// The number of alternations of the projection.
    pub fn rounds(&self) -> usize {
        self.rounds
    }

    /// The first constraint.
    pub fn first(&self) -> &A {
        &self.first
    }

    /// The second constraint.
    pub fn second(&self) -> &B {
        &self.second
    }
}

impl<A: Constraint, B: Constraint> Constraint for Intersection<A, B> {
    fn components(&self, horizon: usize) -> usize {
        self.first.components(horizon) + self.second.components(horizon)
    }

    fn evaluate(&self, inputs: &[f64], previous: Option<&[f64]>, out: &mut [f64]) {
        let split = self.first.components(inputs.len() / self.n_u);
        let (a, b) = out.split_at_mut(split);
        self.first.evaluate(inputs, previous, a);
        self.second.evaluate(inputs, previous, b);
    }

    fn project(&self, inputs: &mut [f64], previous: Option<&[f64]>) {
        for _ in 0..self.rounds {
            self.first.project(inputs, previous);
            self.second.project(inputs, previous);
        }
        if let Some(bounds) = &self.bounds {
            bounds.project(inputs, previous);
        }
    }

    /// The same alternation on the whole batch: each part's
    /// [`project_batch`](Constraint::project_batch) in turn, which moves every sample as the
    /// part's `project` does, so each sample goes through the same steps as in
    /// [`project`](Constraint::project).
    fn project_batch(&self, samples: &mut [f64], dim: usize, previous: Option<&[f64]>) {
        if dim == 0 {
            return;
        }
        for _ in 0..self.rounds {
            self.first.project_batch(samples, dim, previous);
            self.second.project_batch(samples, dim, previous);
        }
        if let Some(bounds) = &self.bounds {
            bounds.project_batch(samples, dim, previous);
        }
    }

    fn control_dim(&self) -> Option<usize> {
        Some(self.n_u)
    }

    fn bounds(&self) -> Option<&InputBounds> {
        self.bounds.as_ref()
    }
}
