//! Vibration analysis: estimate the base vibration from the base gyro and forecast it over the
//! MPC horizon (paper Section 3.3; Algorithm 2, step 10).
//!
//! The base angle is modelled as one sinusoid, `theta_b = A sin(2 pi f t + phi)`. The
//! [`VibrationEstimator`] reads the base-gyro signal `y_p + y_b` (deg/s, one sample per control
//! step), finds `f` from a windowed, zero-padded FFT with an interpolated peak, fits amplitude,
//! phase and offset by least squares and refines `f` by Gauss-Newton, then undoes the gyro's
//! 42 Hz Butterworth ([`GyroFilterModel`]) gain and lag and the rate-to-angle relation
//! (rate amplitude `2 pi f A`). The [`VibrationEstimate`] carries a [`VibrationStatus`]
//! (`Quiet`, `Settling`, `Locked`) and fit diagnostics, and fills a caller-owned
//! [`HorizonForecast`] of base angle and rate, or the columns of an MPC's exogenous
//! [`Forecast`](sampo_core::Forecast) ([`VibrationEstimate::fill_exogenous`]).
//!
//! Behaviour while the vibration ramps in or changes (tested in `tests/inertial_platform/vibration/transients.rs`
//! with the default 1.5 s window): `Quiet` while the window holds only the still base;
//! `Settling` while it mixes the ramp, or two clearly different vibrations, since one
//! sinusoid then leaves a large residual; `Locked`, with frequency within 0.5 % and amplitude
//! within 2 %, at the latest 1.5 s + one step after the new motion is steady (the window then
//! holds only it). An earlier `Locked` (late in the ramp, or across a small amplitude step) lies
//! between the old and the new vibration. [`VibrationQuality::envelope_change`] tells a growing
//! or decaying envelope from a steady one.
//!
//! What one gyro cannot tell: its scale-factor error (sd 1 % in plant.md) scales every
//! amplitude and rate estimate. Vibrations above the Nyquist frequency of the control-rate
//! samples (25 Hz by default) alias into the band and cannot be told from slower ones. Readings
//! clipped at the gyro's range (+-500 deg/s) are left out of the fit; with more than half the
//! window clipped the estimate is not `Locked`.
//!
//! ```
//! use std::f64::consts::TAU;
//! use inertial_platform::vibration::{HorizonForecast, VibrationEstimator, VibrationSettings,
//!     VibrationStatus};
//!
//! let settings = VibrationSettings::default();
//! let mut estimator = VibrationEstimator::new(settings)?;
//! // theta_b = 6 sin(2 pi 4.8 t + 1) deg as the base gyro reports its rate: through the
//! // filter's gain and lag, plus a 0.1 deg/s bias.
//! let (amplitude, frequency, phase) = (6.0, 4.8, 1.0);
//! let filter = settings.gyro_filter.response(frequency);
//! let omega = TAU * frequency;
//! for k in 0..100 {
//!     let t = 0.02 * k as f64;
//!     let rate = omega * amplitude * (omega * t + phase + filter.phase_rad).cos();
//!     estimator.push(0.1 + filter.gain * rate);
//! }
//! let estimate = estimator.estimate()?;
//! assert_eq!(estimate.status, VibrationStatus::Locked);
//! assert!((estimate.frequency_hz - frequency).abs() < 1e-9);
//! assert!((estimate.amplitude_deg - amplitude).abs() < 1e-9);
//!
//! // Base angle and true rate now (row 0) and at the end of each of the next 6 control steps.
//! let mut forecast = HorizonForecast::new(7);
//! estimate.forecast_into(&mut forecast);
//! let t_last = 0.02 * 99.0;
//! let t_ahead = t_last + 6.0 * 0.02;
//! let expected = amplitude * (omega * t_ahead + phase).sin();
//! assert!((forecast.angle_deg()[6] - expected).abs() < 1e-9);
//! # Ok::<(), inertial_platform::vibration::VibrationError>(())
//! ```

mod error;
mod estimate;
mod estimator;
mod forecast;
mod gyro;
mod settings;
mod sinefit;
mod spectrum;

pub use error::{Result, VibrationError};
pub use estimate::{VibrationEstimate, VibrationQuality, VibrationStatus};
pub use estimator::VibrationEstimator;
pub use forecast::{BaseSignal, HorizonForecast};
pub use gyro::{FilterResponse, GyroFilterModel};
pub use settings::{MAX_FFT_LEN, MIN_WINDOW_LEN, VibrationSettings};
