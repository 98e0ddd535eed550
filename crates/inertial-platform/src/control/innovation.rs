//! A model-free one-step predictor of the platform gyro's reading, from the readings and
//! the applied commands alone: the check every controller gets, the PID (which has no
//! model) included.
//!
//! The platform obeys Newton's law: over one step its rate changes by the motor's torque
//! (the command), the cable's and the unbalance's (the relative and the platform angle),
//! friction (the relative rate) and the base's motion, all nearly linear over a short
//! stretch of time. So the change of the next reading is regressed, by exponentially
//! weighted least squares with a ridge (a Gaussian prior on the coefficients), on the
//! last two commands, the last two readings of either gyro, the two gyro-integrated
//! angles and a constant ([`PlatformPredictor`]). The forgetting follows a plant whose
//! operating point moves (friction and cogging change with the state), and the ridge
//! keeps the estimate defined when a regressor has not moved (at rest).
//!
//! The prediction's spread is `s sqrt(1 + h)`: `h = phi' (R + delta I)^-1 phi` is the
//! leverage of the regressor `phi` against the weighted Gram matrix `R` (a regressor in a
//! direction the recent readings never explored, the base starting to vibrate, is
//! uncertain and widens the spread), and `s` the running mean size of the leverage-scaled
//! residuals of the good readings.

use nalgebra::{Cholesky, Const, SMatrix, SVector};

/// Regressors of [`PlatformPredictor`]: a constant, the last two commands (PWM minus the
/// neutral 50), the platform's last reading and its last change, the base's last reading
/// and its last change, the gyro-integrated relative angle (cable) and platform angle
/// (unbalance).
pub const REGRESSORS: usize = 11;

/// Ridge of the least squares, in units of a squared regressor: the prior precision of
/// every coefficient relative to the residual's (a coefficient's prior standard deviation
/// is the residual spread itself). Small against the Gram matrix of any regressor that
/// moves (hundreds of steps of readings of several deg/s), large against one that does
/// not.
const RIDGE: f64 = 1.0;

/// What the predictor needs at one step: the readings and angles after it, and the
/// command applied over the step that follows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictorInput {
    /// The platform gyro's reading, deg/s.
    pub platform_dps: f64,
    /// The base gyro's reading (`y_p + y_b`), deg/s.
    pub base_dps: f64,
    /// The gyro-integrated platform angle, deg.
    pub platform_deg: f64,
    /// The gyro-integrated base angle, deg.
    pub base_deg: f64,
}

type Matrix = SMatrix<f64, REGRESSORS, REGRESSORS>;
type Vector = SVector<f64, REGRESSORS>;

/// Exponentially weighted ridge regression of the platform reading's next change (see the
/// module). Fixed-size state: nothing is allocated after construction.
#[derive(Debug, Clone)]
pub struct PlatformPredictor {
    forgetting: f64,
    /// The weighted Gram matrix `R` and cross vector `f` of the regressors and targets.
    gram: Matrix,
    cross: Vector,
    /// The Cholesky factor of `R + delta I` and the coefficients, after the last update.
    chol: Cholesky<f64, Const<REGRESSORS>>,
    coefficients: Vector,
    /// The previous input and the one before it (for the changes), and the command applied
    /// after each.
    last: Option<(PredictorInput, f64)>,
    before: Option<(PredictorInput, f64)>,
    /// The command applied since the last input (noted by the loop).
    command: Option<f64>,
    /// Samples learnt.
    learnt: usize,
}

/// The prediction of the next reading: its value and the leverage `h` of its regressor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Predicted platform reading, deg/s.
    pub reading_dps: f64,
    /// `phi' (R + delta I)^-1 phi` (the spread is the residual scale times
    /// `sqrt(1 + leverage)`).
    pub leverage: f64,
    regressor: Vector,
    base_reading: f64,
}

impl PlatformPredictor {
    /// A predictor forgetting with factor `1 - 1 / memory_steps` per step (`memory_steps`
    /// `> 1`, checked by the caller).
    pub fn new(memory_steps: f64) -> Self {
        Self {
            forgetting: 1.0 - 1.0 / memory_steps,
            gram: Matrix::zeros(),
            cross: Vector::zeros(),
            // The factor of the prior alone, `R = 0`: `sqrt(delta) I`.
            chol: Cholesky::pack_dirty(Matrix::identity() * RIDGE.sqrt()),
            coefficients: Vector::zeros(),
            last: None,
            before: None,
            command: None,
            learnt: 0,
        }
    }

    /// Forgets everything.
    pub fn reset(&mut self) {
        *self = Self::new(1.0 / (1.0 - self.forgetting));
    }

    /// Samples learnt so far.
    pub fn learnt(&self) -> usize {
        self.learnt
    }

    /// The command applied over the step after the last input (PWM); a non-finite one is
    /// ignored (no prediction for the next reading).
    pub fn note_command(&mut self, pwm: f64) {
        self.command = pwm.is_finite().then_some(pwm);
    }

    /// The prediction of the reading that follows the last input, `None` without the two
    /// inputs before it (good ones, see [`PlatformPredictor::push`]) or the commands after
    /// them.
    pub fn predict(&self) -> Option<Prediction> {
        let (last, _) = self.last?;
        let (before, u_before) = self.before?;
        let command = self.command?;
        let phi = Vector::from([
            1.0,
            command - crate::plant::PWM_NEUTRAL,
            u_before - crate::plant::PWM_NEUTRAL,
            last.platform_dps,
            last.platform_dps - before.platform_dps,
            last.base_dps,
            last.base_dps - before.base_dps,
            last.base_deg - last.platform_deg,
            last.platform_deg,
            (last.base_dps - last.platform_dps).signum(),
            (2.0 * (last.base_dps - last.platform_dps) - (before.base_dps - before.platform_dps))
                .signum(),
        ]);
        if !phi.iter().all(|v| v.is_finite()) {
            return None;
        }
        let change = phi.dot(&self.coefficients);
        let leverage = self.leverage(&phi);
        (change.is_finite() && leverage.is_finite()).then_some(Prediction {
            reading_dps: last.platform_dps + change,
            leverage,
            regressor: phi,
            base_reading: last.platform_dps,
        })
    }

    /// Takes the next input. `learn`: the reading was good, and `prediction` (from
    /// [`predict`](Self::predict) before it) enters the regression with it; `good: false`
    /// forgets the inputs (no prediction until two good ones followed).
    pub fn push(&mut self, input: PredictorInput, good: bool, learn: Option<Prediction>) {
        let command = self.command.take();
        if !good {
            self.last = None;
            self.before = None;
            return;
        }
        if let Some(p) = learn {
            let target = input.platform_dps - p.base_reading;
            if target.is_finite() {
                self.learn(&p.regressor, target);
            }
        }
        self.before = self.last.take();
        // The command after `last` is the one noted before this input.
        if let Some(before) = &mut self.before {
            before.1 = command.unwrap_or(f64::NAN);
        }
        self.last = Some((input, f64::NAN));
    }

    fn learn(&mut self, phi: &Vector, target: f64) {
        let lambda = self.forgetting;
        self.gram = self.gram * lambda + phi * phi.transpose();
        self.cross = self.cross * lambda + phi * target;
        // Cholesky of R + delta I (positive definite: R is a sum of outer products).
        let chol = Cholesky::new(self.gram + Matrix::identity() * RIDGE)
            .filter(|c| c.l_dirty().diagonal().iter().all(|d| d.is_finite()));
        let Some(chol) = chol else {
            // Lost to rounding: start again rather than predict from it.
            let memory = 1.0 / (1.0 - self.forgetting);
            let (last, before) = (self.last, self.before);
            *self = Self::new(memory);
            self.last = last;
            self.before = before;
            return;
        };
        self.coefficients = chol.solve(&self.cross);
        self.chol = chol;
        self.learnt = self.learnt.saturating_add(1);
    }

    /// `phi' (R + delta I)^-1 phi = |L^-1 phi|^2`.
    fn leverage(&self, phi: &Vector) -> f64 {
        self.chol
            .l_dirty()
            .solve_lower_triangular(phi)
            .map_or(f64::INFINITY, |y| y.norm_squared())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear plant in the regressors: the rate follows the command with a lag.
    fn drive(predictor: &mut PlatformPredictor, steps: usize, base: f64) -> Vec<f64> {
        let (mut rate, mut angle) = (0.0_f64, 0.0_f64);
        let mut errors = Vec::new();
        for k in 0..steps {
            let u = 50.0 + 5.0 * ((k as f64) * 0.37).sin() + 3.0 * ((k as f64) * 0.11).cos();
            predictor.note_command(u);
            let next = 0.9 * rate + 0.8 * (u - 50.0) - 0.05 * angle + 0.01 * base;
            angle += 0.02 * next;
            let prediction = predictor.predict();
            if let Some(p) = prediction {
                errors.push((next - p.reading_dps).abs());
            }
            let input = PredictorInput {
                platform_dps: next,
                base_dps: next + base,
                platform_deg: angle,
                base_deg: 0.0,
            };
            predictor.push(input, true, prediction);
            rate = next;
        }
        errors
    }

    #[test]
    fn a_linear_plant_is_predicted_exactly_and_an_unexplored_regressor_is_uncertain() {
        let mut predictor = PlatformPredictor::new(250.0);
        let errors = drive(&mut predictor, 600, 0.0);
        assert!(predictor.learnt() > 500);
        let late = errors[errors.len() - 100..]
            .iter()
            .fold(0.0_f64, |a, &e| a.max(e));
        assert!(late < 0.05, "{late}");
        // The base rate never moved: a reading with it far out has a large leverage.
        predictor.note_command(50.0);
        let quiet = predictor.predict().unwrap().leverage;
        let mut far = predictor.clone();
        if let Some((input, _)) = &mut far.last {
            input.base_dps += 100.0;
        }
        let moved = far.predict().unwrap().leverage;
        assert!(moved > 100.0 * quiet.max(1e-3), "{quiet} {moved}");
    }

    #[test]
    fn a_bad_reading_or_a_missing_command_stops_the_prediction() {
        let mut predictor = PlatformPredictor::new(250.0);
        drive(&mut predictor, 50, 0.0);
        predictor.note_command(50.0);
        assert!(predictor.predict().is_some());
        let input = PredictorInput {
            platform_dps: 0.0,
            base_dps: 0.0,
            platform_deg: 0.0,
            base_deg: 0.0,
        };
        predictor.push(input, false, None);
        predictor.note_command(50.0);
        assert!(predictor.predict().is_none());
        predictor.push(input, true, None);
        predictor.push(input, true, None);
        // No command noted since the last input.
        assert!(predictor.predict().is_none());
        predictor.note_command(f64::NAN);
        assert!(predictor.predict().is_none());
    }
}
