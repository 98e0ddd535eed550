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
//! [`HorizonForecast`] of base angle and rate.
//!
//! Timing: with the default 1.5 s window the estimate is `Locked` once the window holds only
//! steady vibration, i.e. at most 1.5 s (75 samples) after the vibration finishes ramping in or
//! changes; while the window mixes two motions the residual is large and the status is
//! `Settling`.
//!
//! ```
//! use inertial_platform::vibration::{HorizonForecast, VibrationEstimator, VibrationSettings,
//!     VibrationStatus};
//!
//! let settings = VibrationSettings::default();
//! let mut estimator = VibrationEstimator::new(settings)?;
//! // A 6 deg, 4.8 Hz base vibration as an ideal base gyro would report it (no filter lag here,
//! // so the estimate's gyro correction makes the phase slightly off; amplitude and frequency
//! // are unaffected).
//! let (amplitude, frequency) = (6.0, 4.8);
//! let rate_amplitude = 2.0 * std::f64::consts::PI * frequency * amplitude;
//! for k in 0..100 {
//!     let t = 0.02 * k as f64;
//!     estimator.push(rate_amplitude * (2.0 * std::f64::consts::PI * frequency * t).cos());
//! }
//! let estimate = estimator.estimate()?;
//! assert_eq!(estimate.status, VibrationStatus::Locked);
//! assert!((estimate.frequency_hz - frequency).abs() < 1e-6);
//! assert!((estimate.amplitude_deg - amplitude).abs() / amplitude < 1e-3);
//!
//! let mut forecast = HorizonForecast::new(6);
//! estimate.forecast_into(&mut forecast);
//! assert_eq!(forecast.rate_dps().len(), 6);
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
pub use forecast::HorizonForecast;
pub use gyro::{FilterResponse, GyroFilterModel};
pub use settings::{MIN_WINDOW_LEN, VibrationSettings};
