//! The problem the optimizer solves ([`Problem`]: dynamics, cost, constraint) and the
//! per-control-step inputs of one optimization ([`StepInput`]).

use std::time::Instant;

use crate::clock::Clock;
use crate::constraint::Constraint;
use crate::cost::Cost;
use crate::dynamics::{Dynamics, Forecast};
use crate::error::{Error, Result};

/// The borrowed pieces of one optimization problem.
#[derive(Clone, Copy, Debug)]
pub struct Problem<D, C, K> {
    /// The model.
    pub dynamics: D,
    /// The cost.
    pub cost: C,
    /// The constraint.
    pub constraint: K,
}

impl<D, C, K> Problem<D, C, K>
where
    D: Dynamics,
    C: Cost<D::State>,
    K: Constraint,
{
    /// Checks that the pieces agree with the model's `n_u = control_dim()` and with `horizon`:
    /// the model has at least one input, and the cost's and the constraint's declared
    /// [`control_dim`](Cost::control_dim) and the cost's declared [`horizon`](Cost::horizon)
    /// match. Each mismatch is an [`Error::DimensionMismatch`] naming the field.
    pub fn validate(&self, horizon: usize) -> Result<()> {
        if horizon == 0 {
            return Err(Error::ZeroHorizon);
        }
        let n_u = self.dynamics.control_dim();
        if n_u == 0 {
            return Err(Error::ZeroControlDim);
        }
        let declared = [
            ("cost control_dim", self.cost.control_dim(), n_u),
            ("cost horizon", self.cost.horizon(), horizon),
            ("constraint control_dim", self.constraint.control_dim(), n_u),
        ];
        for (field, found, expected) in declared {
            if let Some(found) = found
                && found != expected
            {
                return Err(Error::DimensionMismatch {
                    field,
                    expected,
                    found,
                });
            }
        }
        Ok(())
    }

    /// Checks a forecast for a horizon of `horizon` steps: its width must be the model's
    /// declared [`exogenous_dim`](Dynamics::exogenous_dim), and a forecast with exogenous inputs
    /// must have at least the rows the model reads,
    /// [`forecast_rows_needed(horizon)`](Dynamics::forecast_rows_needed) (`horizon` unless the
    /// model reads ahead; [`Forecast::row`] is empty past the end). A forecast without
    /// exogenous inputs ([`Forecast::none`]) is accepted unless the model declares some.
    pub fn check_forecast(&self, forecast: &Forecast, horizon: usize) -> Result<()> {
        if let Some(n_exo) = self.dynamics.exogenous_dim()
            && forecast.n_exo() != n_exo
        {
            return Err(Error::DimensionMismatch {
                field: "forecast n_exo",
                expected: n_exo,
                found: forecast.n_exo(),
            });
        }
        if forecast.n_exo() > 0 {
            let needed = self.dynamics.forecast_rows_needed(horizon);
            if forecast.horizon() < needed {
                return Err(Error::ForecastTooShort {
                    rows: forecast.horizon(),
                    needed,
                });
            }
        }
        Ok(())
    }
}

/// Per-control-step inputs of [`McEm::optimize`](crate::McEm::optimize).
#[derive(Clone, Copy, Debug)]
pub struct StepInput<'a, S> {
    /// The current state `x(k)`.
    pub state: &'a S,
    /// Exogenous inputs over the horizon.
    pub forecast: &'a Forecast,
    /// The input applied at the previous control step (for rate limits).
    pub previous_input: Option<&'a [f64]>,
    /// The control step (selects the random streams).
    pub control_step: u64,
    /// Absolute deadline, on `clock`: before every group of
    /// [`McEmSettings::batches_per_check`](crate::McEmSettings::batches_per_check) batches of
    /// rollouts (the first one of the first iteration too) the optimizer stops if the deadline
    /// has passed or the slowest group so far would not fit before it
    /// ([`Status::DeadlineReached`](crate::Status)); so a step ends at most one group (plus the
    /// refit) after the deadline. `None`: no deadline, and no clock read inside the optimizer.
    pub deadline: Option<Instant>,
    /// The clock the deadline is on: [`SystemClock`](crate::SystemClock) for real time, a
    /// [`VirtualClock`](crate::VirtualClock) for reproducible runs. Read only with a deadline.
    pub clock: &'a dyn Clock,
}
