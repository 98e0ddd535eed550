//! The receding-horizon controller [`RecedingHorizon`]: warm start, the MC-EM optimization, the
//! dual, the safety net, and a [`StepReport`] per control step.
//!
//! Each control step: check the forecast and every dimension (a mismatch is
//! [`Status::InvalidInput`] with the typed error in the report, never a panic), shift the
//! previous mean by one step (the tail filled as configured),
//! optionally reset the covariance, run [`McEm::optimize`], move the mean into the constraint
//! set and the hard bounds ([`SafetyNet`]: the constraint's projection, the clamp only for what
//! is outside the box, see [`SafetyNet`]), take its first element (the
//! paper's `u(k)`), and fall back to the previous or neutral input if anything is non-finite.

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::clock::{Clock, SystemClock};
use crate::constraint::Constraint;
use crate::cost::Cost;
use crate::dual::{Dual, DualSettings, total_violation};
use crate::dynamics::{Dynamics, Forecast};
use crate::error::{Error, Result};
use crate::mcem::{McEm, McEmSettings, McEmWorkspace, NoObserver, Observer, Outcome, Status};
use crate::policy::{Policy, TailFill};
use crate::problem::{Problem, StepInput};
use crate::safety::SafetyNet;
use crate::setting::check;
use crate::weighting::Weighting;

/// How the last step of the shifted mean is filled at a warm start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum WarmStartTail {
    /// Repeat the last element of the previous mean (default).
    #[default]
    RepeatLast,
    /// Use the neutral input of the [`SafetyNet`].
    Neutral,
    /// Use the cost's input reference `u_ref` ([`Cost::input_reference`]; e.g. PWM 50 with
    /// [`QuadraticTracking`](crate::QuadraticTracking)). [`RecedingHorizon::new`] rejects it for
    /// a cost without one.
    Reference,
}

/// What happens to the covariance between control steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum CovarianceReset {
    /// Reset to the policy's initial covariance at every control step (default): the warm start
    /// keeps the mean, while the exploration stays as wide as configured.
    #[default]
    Initial,
    /// Keep the shifted covariance of the previous step (the last step gets its initial
    /// variance).
    Keep,
}

/// Settings of the controller.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ControllerSettings {
    /// The optimizer; default [`McEmSettings::default`] (paper: `M_s = 50`, `M_I = 5`).
    pub optimizer: McEmSettings,
    /// The dual update; default [`DualSettings::default`].
    pub dual: DualSettings,
    /// Warm-start tail; default [`WarmStartTail::RepeatLast`].
    pub tail: WarmStartTail,
    /// Covariance between steps; default [`CovarianceReset::Initial`].
    pub covariance_reset: CovarianceReset,
    /// Time budget per control step, on the controller's [`Clock`]
    /// ([`RecedingHorizon::set_clock`]; the real clock by default); default `None` (no
    /// deadline). The optimizer checks it between groups of batches
    /// ([`McEmSettings::batches_per_check`]) and stops with the best mean so far
    /// ([`Status::DeadlineReached`]), so a step ends within the budget plus one group; a step
    /// that ends after its budget anyway is reported ([`StepReport::overran`]) and counted
    /// ([`RecedingHorizon::deadline_counts`]).
    pub deadline: Option<Duration>,
}

impl ControllerSettings {
    /// The paper's constraint handling ([`McEmSettings::paper`]: samples as drawn;
    /// [`DualSettings::paper`]: `nu += beta * sum_m max(C, 0)`), otherwise the defaults: for
    /// reproducing Algorithm 1. A new design wants the defaults (README, "Constraint handling").
    pub fn paper() -> Self {
        Self {
            optimizer: McEmSettings::paper(),
            dual: DualSettings::paper(),
            ..Self::default()
        }
    }

    /// Checks every field; one error per violated field.
    pub fn validate(&self) -> Result<()> {
        self.optimizer
            .validate()
            .map_err(|e| e.within("optimizer"))?;
        self.dual.validate().map_err(|e| e.within("dual"))?;
        if let Some(deadline) = self.deadline {
            check::rule(
                "deadline",
                deadline,
                !deadline.is_zero(),
                "must be positive",
            )?;
        }
        Ok(())
    }
}

/// What one control step reports.
#[derive(Clone, Copy, Debug)]
pub struct StepReport<'a> {
    /// The input to apply now, `u(k)`: finite and inside the hard bounds (the first step of
    /// the whole plan, [`RecedingHorizon::plan`]).
    pub input: &'a [f64],
    /// How the step's optimization ended. Its `status` is the step's: the optimizer's, except
    /// [`Status::NumericalError`] when the controller fell back to a safe input and
    /// [`Status::InvalidInput`] (with nothing run) when the step's inputs were rejected.
    pub outcome: Outcome,
    /// Total violation `sum_j max(C_j, 0)` of the policy mean before projection
    /// ([`total_violation`]: a `-inf` component adds 0, `+inf`
    /// makes it `+inf`, `NaN` makes it `NaN`).
    pub mean_violation: f64,
    /// Total violation `sum_j max(C_j, 0)` of the sequence the input was taken from, after the
    /// projection and the hard bounds: 0 when the output is in the constraint set (always, for
    /// a constraint whose projection is exact and reachable; a `-inf` component is satisfied),
    /// `NaN` when the step fell back because the projection wrote a non-finite value
    /// ([`Status::NumericalError`]) or the constraint evaluates to `NaN` there, `+inf` when a
    /// component is `+inf` there (no feasible point was found).
    pub output_violation: f64,
    /// The input was changed by the projection or the clamp (or replaced by the fallback).
    pub projected: bool,
    /// The Lagrange multipliers after this step.
    pub multipliers: &'a [f64],
    /// Time of the step on the controller's clock (wall-clock time with the default
    /// [`SystemClock`]).
    pub elapsed: Duration,
    /// The step ended after its budget ([`ControllerSettings::deadline`]): its optimization
    /// was cut, but its last group of batches (or the step's own work) took longer than
    /// the budget left. Always `false` without a deadline.
    pub overran: bool,
    /// Why the step was rejected, with [`Status::InvalidInput`]; `None` otherwise.
    pub error: Option<&'a Error>,
}

/// What the deadline did since the controller was built (kept by [`RecedingHorizon::reset`]:
/// these are statistics, not history).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeadlineCounts {
    /// Steps whose optimization the deadline stopped ([`Status::DeadlineReached`]).
    pub stopped: u64,
    /// Steps that ended after their budget ([`StepReport::overran`]).
    pub overruns: u64,
}

/// A receding-horizon controller over a [`Problem`], with an MC-EM optimizer.
///
/// # Example
/// ```
/// use sampo_core::{
///     BoxRate, ControllerSettings, Dynamics, Forecast, FullGaussian, GaussianSettings, InputBounds,
///     Problem, QuadraticTracking, RecedingHorizon, SafetyNet, SigmoidRankElites,
/// };
///
/// /// x_{k+1} = 0.9 x_k + 0.5 u_k
/// struct Scalar;
/// impl Dynamics for Scalar {
///     type State = f64;
///     fn control_dim(&self) -> usize {
///         1
///     }
///     fn step(&self, x: &mut f64, u: &[f64], _k: usize, _w: &Forecast) {
///         *x = 0.9 * *x + 0.5 * u[0];
///     }
/// }
///
/// let horizon = 6;
/// let cost = QuadraticTracking::new(|x: &f64, y: &mut [f64]| y[0] = *x, vec![1.0], vec![0.01], vec![0.0], horizon)?;
/// let bounds = InputBounds::uniform(1, -1.0, 1.0)?;
/// let problem = Problem { dynamics: Scalar, cost, constraint: BoxRate::new(bounds.clone()) };
/// let policy = FullGaussian::new(GaussianSettings { horizon, ..GaussianSettings::default() })?;
/// let safety = SafetyNet::new(bounds, vec![0.0])?;
/// let mut controller = RecedingHorizon::new(
///     problem,
///     policy,
///     SigmoidRankElites::default(),
///     safety,
///     ControllerSettings::default(),
/// )?;
///
/// let mut x = 2.0;
/// for _ in 0..20 {
///     let u = controller.step(&x, &Forecast::none()).input[0];
///     assert!((-1.0..=1.0).contains(&u));
///     Scalar.step(&mut x, &[u], 0, &Forecast::none());
/// }
/// assert!(x.abs() < 0.5);
/// # Ok::<(), sampo_core::Error>(())
/// ```
#[derive(Debug)]
pub struct RecedingHorizon<D: Dynamics, C, K, P, W> {
    problem: Problem<D, C, K>,
    policy: P,
    optimizer: McEm<W>,
    dual: Dual,
    safety: SafetyNet,
    settings: ControllerSettings,
    workspace: McEmWorkspace<D::State>,
    control_step: u64,
    input: Vec<f64>,
    previous: Option<Vec<f64>>,
    projected_mean: Vec<f64>,
    /// `projected_mean` is the plan of the last step that ran ([`RecedingHorizon::plan`]).
    plan_ready: bool,
    /// Scratch of the output's landing in the constraint set: `2 x dim`.
    landing_scratch: Vec<f64>,
    constraint_values: Vec<f64>,
    horizon: usize,
    last_error: Option<Error>,
    clock: Arc<dyn Clock>,
    deadline_counts: DeadlineCounts,
}

impl<D, C, K, P, W> RecedingHorizon<D, C, K, P, W>
where
    D: Dynamics,
    C: Cost<D::State>,
    K: Constraint,
    P: Policy,
    W: Weighting,
{
    /// Builds the controller; validates the settings and checks that all dimensions agree with
    /// the model's `n_u = control_dim()` and the policy's horizon: the policy, the safety net's
    /// bounds, and what the cost and the constraint declare ([`Problem::validate`]). Each
    /// mismatch is an [`Error::DimensionMismatch`] naming the field.
    pub fn new(
        problem: Problem<D, C, K>,
        policy: P,
        weighting: W,
        safety: SafetyNet,
        settings: ControllerSettings,
    ) -> Result<Self> {
        settings.validate()?;
        let n_u = problem.dynamics.control_dim();
        if n_u == 0 {
            return Err(Error::ZeroControlDim);
        }
        if safety.bounds().dim() != n_u {
            return Err(Error::DimensionMismatch {
                field: "safety bounds",
                expected: n_u,
                found: safety.bounds().dim(),
            });
        }
        if policy.horizon() == 0 {
            return Err(Error::ZeroHorizon);
        }
        check_pieces(
            &problem,
            &policy,
            &settings,
            &safety,
            policy.horizon(),
            None,
        )?;
        // The weighting's rules over the optimizer's settings (`alpha` with `samples`) name
        // them as fields of these settings: `optimizer.samples`.
        let optimizer =
            McEm::new(settings.optimizer, weighting).map_err(involved_within_optimizer)?;
        let n_c = problem.constraint.components(policy.horizon());
        let dual = Dual::new(settings.dual, n_c)?;
        let d = policy.dim();
        Ok(Self {
            problem,
            optimizer,
            dual,
            settings,
            workspace: McEmWorkspace::new(),
            control_step: 0,
            input: safety.neutral().to_vec(),
            previous: None,
            projected_mean: vec![0.0; d],
            plan_ready: false,
            landing_scratch: vec![0.0; 2 * d],
            constraint_values: vec![0.0; n_c],
            horizon: policy.horizon(),
            last_error: None,
            clock: Arc::new(SystemClock),
            deadline_counts: DeadlineCounts::default(),
            policy,
            safety,
        })
    }

    /// One control step from state `x(k)` with the exogenous `forecast`; returns `u(k)` and the
    /// report.
    ///
    /// The step first checks its inputs: the forecast ([`Problem::check_forecast`]: a forecast
    /// with exogenous inputs must have the rows the model reads over the horizon, with the
    /// model's declared width), and
    /// again every dimension checked by [`RecedingHorizon::new`], since
    /// [`problem_mut`](Self::problem_mut) and [`policy_mut`](Self::policy_mut) can change them.
    /// A failed check is never silently accepted: the report has [`Status::InvalidInput`] and
    /// the typed error in [`StepReport::error`], the input is the safe fallback (the previous
    /// input, or the neutral one), and the controller's state (warm start, multipliers, control
    /// step) is left as it was.
    ///
    /// The state `x(k)` is not among the checked inputs: it is the model's to read. A
    /// non-finite state (a failed sensor) typically makes every rollout's cost non-finite;
    /// the step then returns the safe fallback input with [`Status::NumericalError`] and no
    /// [`StepReport::error`]. Check the state before the step if a bad measurement should be
    /// told apart from a model that failed.
    pub fn step(&mut self, state: &D::State, forecast: &Forecast) -> StepReport<'_> {
        self.step_observed(state, forecast, &mut NoObserver)
    }

    /// [`RecedingHorizon::step`] with an observer called after every iteration.
    pub fn step_observed(
        &mut self,
        state: &D::State,
        forecast: &Forecast,
        observer: &mut dyn Observer,
    ) -> StepReport<'_> {
        let started = self.clock.now();
        let n_u = self.safety.bounds().dim();
        let checked = check_pieces(
            &self.problem,
            &self.policy,
            &self.settings,
            &self.safety,
            self.horizon,
            Some(forecast),
        )
        .and_then(|()| {
            let n_c = self.problem.constraint.components(self.horizon);
            Error::check_dimension("constraint components", self.constraint_values.len(), n_c)
        });
        if let Err(error) = checked {
            return self.rejected(error, started);
        }
        self.last_error = None;
        if self.control_step > 0 {
            let tail = match self.settings.tail {
                WarmStartTail::RepeatLast => TailFill::RepeatLast,
                WarmStartTail::Neutral => TailFill::Value(self.safety.neutral()),
                WarmStartTail::Reference => TailFill::Value(
                    self.problem
                        .cost
                        .input_reference()
                        .unwrap_or(self.safety.neutral()),
                ),
            };
            if self.settings.covariance_reset == CovarianceReset::Initial {
                self.policy.shift_mean(tail);
                self.policy.reset_covariance();
            } else {
                self.policy.shift(tail);
            }
        }
        let deadline = self.settings.deadline.and_then(|d| started.checked_add(d));
        let input = StepInput {
            state,
            forecast,
            previous_input: self.previous.as_deref(),
            control_step: self.control_step,
            deadline,
            clock: &*self.clock,
        };
        let outcome = self.optimizer.optimize(
            &self.problem,
            &mut self.policy,
            &mut self.dual,
            &mut self.workspace,
            &input,
            observer,
        );
        // Every dimension was checked above; should the optimizer still disagree, the step is
        // rejected like any other invalid input rather than ending in a panic.
        let mut outcome = match outcome {
            Ok(outcome) => outcome,
            Err(error) => return self.rejected(error, started),
        };

        // The mean's violation before projection, then the landing in the constraint set and
        // the hard bounds.
        let mean = self.policy.mean();
        let mean_finite = mean.iter().all(|v| v.is_finite());
        let previous = self.previous.as_deref();
        self.problem
            .constraint
            .evaluate(mean, previous, &mut self.constraint_values);
        let mean_violation = total_violation(&self.constraint_values);
        self.projected_mean.copy_from_slice(mean);
        let fallback: &[f64] = previous.unwrap_or(self.safety.neutral());
        if !mean_finite || outcome.status == Status::NumericalError {
            // Fall back to the previous (or neutral) input, landed like any other.
            outcome.status = Status::NumericalError;
            for row in self.projected_mean.chunks_exact_mut(n_u) {
                row.copy_from_slice(fallback);
            }
        }
        let landing = self.safety.land(
            &self.problem.constraint,
            &mut self.projected_mean,
            previous,
            &mut self.constraint_values,
            &mut self.landing_scratch,
        );
        let output_violation = if landing.non_finite {
            // The projection wrote a non-finite value: reported, and the fallback (inside the
            // hard bounds) replaces its result.
            outcome.status = Status::NumericalError;
            for row in self.projected_mean.chunks_exact_mut(n_u) {
                row.copy_from_slice(fallback);
            }
            self.safety
                .bounds()
                .clamp(&mut self.projected_mean, self.safety.neutral());
            self.problem.constraint.evaluate(
                &self.projected_mean,
                previous,
                &mut self.constraint_values,
            );
            total_violation(&self.constraint_values)
        } else {
            landing.violation
        };
        let first = &self.projected_mean[..n_u];
        let projected = outcome.status == Status::NumericalError
            || first
                .iter()
                .zip(&mean[..n_u])
                .any(|(a, b)| a.to_bits() != b.to_bits());
        self.input.copy_from_slice(first);
        self.plan_ready = true;
        if !mean_finite {
            // Do not warm-start the next step from a poisoned mean.
            self.policy.reset();
        }
        match &mut self.previous {
            Some(p) => p.copy_from_slice(&self.input),
            None => self.previous = Some(self.input.clone()),
        }
        self.control_step += 1;
        let ended = self.clock.now();
        let overran = deadline.is_some_and(|deadline| ended > deadline);
        self.deadline_counts.stopped += u64::from(outcome.status == Status::DeadlineReached);
        self.deadline_counts.overruns += u64::from(overran);
        StepReport {
            input: &self.input,
            outcome,
            mean_violation,
            output_violation,
            projected,
            multipliers: self.dual.multipliers(),
            elapsed: ended.saturating_duration_since(started),
            overran,
            error: None,
        }
    }

    /// The report of a step whose inputs failed the checks: the safe fallback input, nothing
    /// else changed.
    fn rejected(&mut self, error: Error, started: Instant) -> StepReport<'_> {
        let fallback = self.previous.as_deref().unwrap_or(self.safety.neutral());
        self.input.copy_from_slice(fallback);
        self.plan_ready = false;
        // A previous input told by `set_previous_input` may lie outside the box.
        self.safety
            .bounds()
            .clamp(&mut self.input, self.safety.neutral());
        self.last_error = Some(error);
        StepReport {
            input: &self.input,
            outcome: Outcome::not_run(Status::InvalidInput),
            mean_violation: f64::NAN,
            output_violation: f64::NAN,
            projected: true,
            multipliers: self.dual.multipliers(),
            elapsed: self.clock.now().saturating_duration_since(started),
            overran: false,
            error: self.last_error.as_ref(),
        }
    }

    /// Forgets the history: initial policy, zero multipliers, control step 0, no previous input
    /// (so the first step after it has no rate limit; see [`reset_to`](Self::reset_to)).
    pub fn reset(&mut self) {
        self.policy.reset();
        self.dual.reset();
        self.control_step = 0;
        self.previous = None;
        self.plan_ready = false;
        self.input.copy_from_slice(self.safety.neutral());
    }

    /// Tells the controller the input the actuator applies now (e.g. at a handover from another
    /// controller, or after [`reset`](Self::reset)): the next step's rate limits hold relative
    /// to it. `input` has `n_u` finite values; it may lie outside the hard bounds (the actuator
    /// is where it is; the next output is still inside them, as near as the rate allows).
    pub fn set_previous_input(&mut self, input: &[f64]) -> Result<()> {
        self.check_actuator_input(input)?;
        match &mut self.previous {
            Some(p) => p.copy_from_slice(input),
            None => self.previous = Some(input.to_vec()),
        }
        Ok(())
    }

    /// [`reset`](Self::reset), then start from the actuator's current `input`: the previous
    /// input is `input` ([`set_previous_input`](Self::set_previous_input)) and the policy mean
    /// is `input` (clamped into the hard bounds) at every step of the horizon, so the first
    /// step neither jumps nor warm-starts from elsewhere. On an error nothing changes.
    pub fn reset_to(&mut self, input: &[f64]) -> Result<()> {
        self.check_actuator_input(input)?;
        self.reset();
        self.set_previous_input(input)?;
        let n_u = input.len();
        if self.policy.dim() == self.projected_mean.len() && self.policy.control_dim() == n_u {
            for row in self.projected_mean.chunks_exact_mut(n_u) {
                row.copy_from_slice(input);
            }
            self.safety
                .bounds()
                .clamp(&mut self.projected_mean, self.safety.neutral());
            self.policy.set_mean(&self.projected_mean);
        }
        Ok(())
    }

    /// `n_u` finite values, or the error naming `previous_input`.
    fn check_actuator_input(&self, input: &[f64]) -> Result<()> {
        Error::check_dimension("previous_input", self.safety.bounds().dim(), input.len())?;
        match input.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(Error::NonFinite {
                field: "previous_input",
                index,
            }),
            None => Ok(()),
        }
    }

    /// Reads the time (for the deadline and [`StepReport::elapsed`]) from `clock` from now
    /// on, e.g. a [`VirtualClock`](crate::VirtualClock) shared with a model that advances it.
    /// The default is the [`SystemClock`].
    pub fn set_clock(&mut self, clock: Arc<dyn Clock>) {
        self.clock = clock;
    }

    /// The clock in use.
    pub fn clock(&self) -> &Arc<dyn Clock> {
        &self.clock
    }

    /// What the deadline did since the controller was built.
    pub fn deadline_counts(&self) -> DeadlineCounts {
        self.deadline_counts
    }

    /// The problem (dynamics, cost, constraint).
    pub fn problem(&self) -> &Problem<D, C, K> {
        &self.problem
    }

    /// The problem, mutable: e.g. to refresh the cost's reference before a step. Dimensions are
    /// checked again at the next step (a mismatch gives [`Status::InvalidInput`]).
    pub fn problem_mut(&mut self) -> &mut Problem<D, C, K> {
        &mut self.problem
    }

    /// The policy.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// The policy, mutable (e.g. to set an initial mean). Dimensions are checked again at the
    /// next step (a mismatch gives [`Status::InvalidInput`]).
    pub fn policy_mut(&mut self) -> &mut P {
        &mut self.policy
    }

    /// The dual (multipliers).
    pub fn dual(&self) -> &Dual {
        &self.dual
    }

    /// The safety net.
    pub fn safety(&self) -> &SafetyNet {
        &self.safety
    }

    /// The settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// Replaces the settings from the next step on: e.g. another deadline, seed, number of
    /// samples or dual step. Checked as [`RecedingHorizon::new`] checks them (every field, the
    /// weighting's rules over `optimizer.samples`, a [`WarmStartTail::Reference`] against the
    /// cost); on an error nothing changes. The warm start, the multipliers (lowered to a
    /// smaller `dual.max_multiplier`), the previous input and the control step are kept, so
    /// the next step goes on from where the controller is.
    pub fn set_settings(&mut self, settings: ControllerSettings) -> Result<()> {
        settings.validate()?;
        check_pieces(
            &self.problem,
            &self.policy,
            &settings,
            &self.safety,
            self.horizon,
            None,
        )?;
        // The weighting's rules over the optimizer's settings, named as in `new`.
        self.optimizer
            .weighting()
            .validate(settings.optimizer.samples)
            .map_err(involved_within_optimizer)?;
        // Every rule held above, so neither of these fails (and the first leaves nothing
        // changed if it did).
        self.optimizer.set_settings(settings.optimizer)?;
        self.dual.set_settings(settings.dual)?;
        self.settings = settings;
        Ok(())
    }

    /// The next control step's index.
    pub fn control_step(&self) -> u64 {
        self.control_step
    }

    /// The input applied at the last step, if any.
    pub fn previous_input(&self) -> Option<&[f64]> {
        self.previous.as_deref()
    }

    /// The whole input sequence the last step's input was taken from: `horizon x n_u` values,
    /// row-major, the applied `u(k)` first, then the inputs planned for the following steps.
    /// It is the policy mean after the landing in the constraint set and the hard bounds (or
    /// the fallback input repeated, after [`Status::NumericalError`]): finite, inside the hard
    /// bounds, and with the violation [`StepReport::output_violation`] reports. The policy
    /// mean itself ([`policy`](Self::policy)) is the unprojected optimum, which may lie outside
    /// both.
    ///
    /// `None` before the first step, after [`reset`](Self::reset) and
    /// [`reset_to`](Self::reset_to), and after a step whose inputs were rejected
    /// ([`Status::InvalidInput`]: its input is the fallback, taken from no plan).
    pub fn plan(&self) -> Option<&[f64]> {
        self.plan_ready.then_some(&self.projected_mean[..])
    }

    /// The optimizer's workspace (the last iteration's samples, costs and weights).
    pub fn workspace(&self) -> &McEmWorkspace<D::State> {
        &self.workspace
    }
}

/// A rule of the weighting over the optimizer's settings (`alpha` with `samples`) names them as
/// fields of the controller's settings: `optimizer.samples`.
fn involved_within_optimizer(error: Error) -> Error {
    match error {
        Error::InvalidSetting(e) => Error::InvalidSetting(e.involved_within("optimizer")),
        other => other,
    }
}

/// The checks shared by [`RecedingHorizon::new`] and every step: the policy and the problem
/// against `n_u` and `horizon`, the warm-start tail's reference, and the forecast if given.
fn check_pieces<D, C, K, P>(
    problem: &Problem<D, C, K>,
    policy: &P,
    settings: &ControllerSettings,
    safety: &SafetyNet,
    horizon: usize,
    forecast: Option<&Forecast>,
) -> Result<()>
where
    D: Dynamics,
    C: Cost<D::State>,
    K: Constraint,
    P: Policy,
{
    let mismatch = Error::check_dimension;
    let n_u = safety.bounds().dim();
    mismatch("dynamics control_dim", n_u, problem.dynamics.control_dim())?;
    mismatch(
        "policy control_dim (of a Gaussian policy: the length of initial_mean)",
        n_u,
        policy.control_dim(),
    )?;
    mismatch("policy horizon", horizon, policy.horizon())?;
    // A user policy may override `horizon` or `dim`: its mean must still be the whole
    // sequence, or the copies of it below would panic.
    let d = horizon.saturating_mul(n_u);
    mismatch("policy mean length (horizon * n_u)", d, policy.mean().len())?;
    mismatch("policy dim (horizon * n_u)", d, policy.dim())?;
    problem.validate(horizon)?;
    safety.check_agrees(&problem.constraint)?;
    if settings.tail == WarmStartTail::Reference {
        let found = problem.cost.input_reference().map_or(0, <[f64]>::len);
        mismatch("cost input_reference", n_u, found)?;
    }
    if let Some(forecast) = forecast {
        problem.check_forecast(forecast, horizon)?;
    }
    Ok(())
}
