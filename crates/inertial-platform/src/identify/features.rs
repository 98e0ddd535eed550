//! The platform's model layout: the formulations, their feature specs, and the series a
//! recorded run gives (what the controller measures: bias-corrected rates and gyro-integrated
//! angles).
//!
//! Signals: `v` the platform rate (deg/s, bias-corrected), `u` the PWM, `b` the bias-corrected
//! base-gyro reading (deg/s), `a` its integral (the base angle, deg); the state's integral is the
//! gyro-integrated platform angle `theta`. Exogenous rows are `[b, a]`; row `j` of a forecast is
//! time `k + j` (row 0 is the current measurement), the convention of
//! [`sampo_core::learned::NarxDynamics`].

use sampo_core::learned::{
    DerivedFeature, FeatureSpec, IntegratedRecording, IntegratedSpec, Operand, Recording, Signal,
    Target,
};

use super::error::{IdentifyError, IdentifyResult};
use crate::estimate::{GyroEstimate, GyroIntegratorSettings, IntegratedAngles};
use crate::plant::{CONTROL_STEP_S, GyroReadings, PWM_NEUTRAL};

use super::data::RecordedStep;

/// How the platform's dynamics are modelled.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Formulation {
    /// The paper's: `v(k+1) = f(v(k), u(k))` by boosted trees with the paper's settings (the
    /// model cannot see the base vibration).
    Paper,
    /// The NARX layout ([`narx_spec`]) by boosted trees with the paper's settings.
    NarxTrees,
    /// The NARX layout by least squares with fixed nonlinear features plus a small boosted
    /// residual.
    #[default]
    Hybrid,
}

impl Formulation {
    /// The name used on the command line and in model files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::NarxTrees => "narx-trees",
            Self::Hybrid => "hybrid",
        }
    }

    /// The feature spec of the formulation.
    pub fn spec(self) -> IntegratedSpec {
        match self {
            Self::Paper => paper_spec(),
            Self::NarxTrees | Self::Hybrid => narx_spec(),
        }
    }
}

/// The paper's layout: `v(k)`, `u(k)` -> `v(k+1)`; the integral (the angle) is carried for the
/// cost only.
pub fn paper_spec() -> IntegratedSpec {
    IntegratedSpec {
        narx: FeatureSpec {
            output: Signal::lags("v", 1),
            inputs: vec![Signal::lags("u", 1)],
            exogenous: vec![],
            target: Target::Absolute,
        },
        derived: vec![],
        dt: CONTROL_STEP_S,
    }
}

/// The NARX layout: `v(k..k-2)`, `u(k..k-2)`, `b(k-1..k+1)`, `a(k)`, then the derived
/// `rel(k) = theta(k) - a(k)` (the cable's angle), `w(k) = v(k) - b(k)`, `w(k+1) = v(k) -
/// b(k+1)` (rates relative to the base: friction) and `du(k) = u(k) - 50` (the drive); the
/// target is the rate increment `v(k+1) - v(k)`.
pub fn narx_spec() -> IntegratedSpec {
    let feature = |name: &str| Operand::Feature(name.to_owned());
    IntegratedSpec {
        narx: FeatureSpec {
            output: Signal::lags("v", 3),
            inputs: vec![Signal::lags("u", 3)],
            exogenous: vec![Signal::new("b", [-1, 0, 1]), Signal::new("a", [0])],
            target: Target::Increment,
        },
        derived: vec![
            DerivedFeature::new("rel(k)", Operand::Integral, Some(feature("a(k)"))),
            DerivedFeature::new("w(k)", feature("v(k)"), Some(feature("b(k)"))),
            DerivedFeature::new("w(k+1)", feature("v(k)"), Some(feature("b(k+1)"))),
            DerivedFeature::new(
                "du(k)",
                feature("u(k)"),
                Some(Operand::Constant(PWM_NEUTRAL)),
            ),
        ],
        dt: CONTROL_STEP_S,
    }
}

/// `[v, theta, b, a]` once both gyros are tracked: the platform rate and angle, the base rate
/// and angle (what the model's state and forecast rows are made of).
pub(crate) fn tracked((platform, base): (GyroEstimate, GyroEstimate)) -> Option<[f64; 4]> {
    match (platform, base) {
        (
            GyroEstimate::Tracking {
                rate_dps,
                angle_deg,
            },
            GyroEstimate::Tracking {
                rate_dps: base_rate,
                angle_deg: base_angle,
            },
        ) => Some([rate_dps, angle_deg, base_rate, base_angle]),
        _ => None,
    }
}

/// What the controller measures over one recorded run, from the first tracked reading on:
/// index `t` is the time after `start + t` control steps.
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformSeries {
    /// Bias-corrected platform rate `v(t)`, deg/s.
    pub rate: Vec<f64>,
    /// Gyro-integrated platform angle `theta(t)`, deg.
    pub angle: Vec<f64>,
    /// PWM `u(t)` applied from `t` to `t + 1`.
    pub pwm: Vec<f64>,
    /// `[b(t), a(t)]` per time: bias-corrected base rate and integrated base angle.
    pub exogenous: Vec<f64>,
}

impl PlatformSeries {
    /// The series of a run, integrated with `gyro` exactly as the controller's measurement is.
    ///
    /// # Errors
    /// Invalid gyro settings, or a run too short to leave any tracked step.
    pub fn from_steps(
        steps: &[RecordedStep],
        gyro: GyroIntegratorSettings,
    ) -> IdentifyResult<Self> {
        let mut angles =
            IntegratedAngles::new(gyro).map_err(|e| IdentifyError::Platform(Box::new(e)))?;
        let mut series = Self {
            rate: Vec::with_capacity(steps.len()),
            angle: Vec::with_capacity(steps.len()),
            pwm: Vec::with_capacity(steps.len()),
            exogenous: Vec::with_capacity(2 * steps.len()),
        };
        // The reading of step n closes time n + 1, whose command is steps[n + 1].pwm.
        for (n, step) in steps.iter().enumerate() {
            let estimate = angles.update(GyroReadings {
                y_p: step.y_p,
                y_b: step.y_b,
            });
            let Some(next) = steps.get(n + 1) else { break };
            if let Some([rate, angle, base_rate, base_angle]) = tracked(estimate) {
                series.rate.push(rate);
                series.angle.push(angle);
                series.pwm.push(next.pwm);
                series.exogenous.extend_from_slice(&[base_rate, base_angle]);
            }
        }
        if series.rate.is_empty() {
            return Err(IdentifyError::Data(format!(
                "a run of {} steps ends before the gyro calibration ({} samples)",
                steps.len(),
                gyro.calibration_samples
            )));
        }
        Ok(series)
    }

    /// Number of times.
    pub fn len(&self) -> usize {
        self.rate.len()
    }

    /// Whether the series is empty.
    pub fn is_empty(&self) -> bool {
        self.rate.is_empty()
    }

    /// The series as a recording of `formulation`'s spec (the paper's layout ignores the
    /// exogenous columns).
    pub fn recording(&self, formulation: Formulation) -> IntegratedRecording<'_> {
        let exogenous: &[f64] = if formulation.spec().narx.num_exogenous() == 0 {
            &[]
        } else {
            &self.exogenous
        };
        IntegratedRecording {
            recording: Recording {
                outputs: &self.rate,
                inputs: &self.pwm,
                exogenous,
            },
            integral: &self.angle,
        }
    }
}
