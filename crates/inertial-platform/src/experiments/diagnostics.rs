//! Diagnostics of one closed-loop run at its vibration frequency (docs/inertial-platform.md,
//! vibration compensation): how the PWM uses its range over the metric window (range, share of
//! steps within [`NEAR_BOUND_PWM`] of a bound, RMS change per step), and the components at the
//! vibration frequency of the PWM's excursion from neutral and of the platform angle, each as
//! an amplitude and a phase relative to the base angle's component.
//!
//! `simulate --json` prints them under the key `diagnostics`; the adaptive compensation's
//! state is the EM-MPC's ([`crate::control::EmMpcStats::compensation`]).
//!
//! ```
//! use inertial_platform::control::MetricWindow;
//! use inertial_platform::experiments::diagnostics::RunDiagnostics;
//! use inertial_platform::experiments::simulate::{SimulateSettings, simulate};
//!
//! let settings = SimulateSettings::default(); // PID at (8 deg, 4.8 Hz), seed 1, 14 s
//! let result = simulate(&settings)?;
//! let d = RunDiagnostics::new(
//!     &result.run.trajectory,
//!     settings.run.metric_window,
//!     settings.condition.frequency_hz,
//! )
//! .expect("the window holds steps");
//! assert_eq!(d.window_steps, 450);
//! assert!(d.pwm.unwrap().amplitude > 0.0);
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use serde::{Deserialize, Serialize};

use crate::control::{MetricWindow, StepRecord};
use crate::plant::{PWM_MAX, PWM_MIN, PWM_NEUTRAL};

/// A step counts as near a PWM bound when its command is within this distance of
/// [`PWM_MIN`] or [`PWM_MAX`], PWM.
pub const NEAR_BOUND_PWM: f64 = 1.0;

/// The component of a signal at one frequency over a window of steps: the least-squares
/// sinusoid `amplitude cos(2 pi f t - phase)` for a whole number of periods, the discrete
/// Fourier coefficient `2/n sum x(t) e^(-i 2 pi f t)` in general.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrequencyComponent {
    /// Amplitude, in the signal's unit (PWM for the PWM, deg for the angle); `>= 0`.
    pub amplitude: f64,
    /// Phase relative to the base angle's component at the same frequency, deg in
    /// [-180, 180): positive when the signal's component lags the base angle's.
    pub phase_deg: f64,
}

/// The diagnostics of one run (see the module docs), over the steps of the metric window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunDiagnostics {
    /// Control steps in the window (those the diagnostics cover).
    pub window_steps: usize,
    /// Smallest command in the window, PWM.
    pub pwm_min: f64,
    /// Largest command in the window, PWM.
    pub pwm_max: f64,
    /// Share of the window's steps whose command is within [`NEAR_BOUND_PWM`] of a bound
    /// (`<= 41` or `>= 59`), in [0, 1].
    pub near_bound_fraction: f64,
    /// RMS over the window's steps of the command's change from the step before, PWM per step
    /// (a window step without a recorded step before it, i.e. the run's first, adds none; 0
    /// without any change to take).
    pub pwm_change_rms: f64,
    /// The frequency the components are taken at, Hz (the run's vibration frequency).
    pub frequency_hz: f64,
    /// Amplitude of the base angle's component, deg (`None`: no component, see
    /// [`RunDiagnostics::pwm`]).
    pub base_amplitude_deg: Option<f64>,
    /// Component of the PWM's excursion `u - 50`, PWM. `None` when the frequency is not
    /// finite and `> 0`, the trajectory lacks the base angle (a plant that does not know it),
    /// or the base angle has no component to measure the phase against.
    pub pwm: Option<FrequencyComponent>,
    /// Component of the true platform angle, deg. `None` as [`RunDiagnostics::pwm`], or
    /// when the trajectory lacks the true angle.
    pub angle_deg: Option<FrequencyComponent>,
}

impl RunDiagnostics {
    /// The diagnostics of `trajectory` (a run's recorded steps, in order) over the steps of
    /// `window` (as the run's metrics count them), at `frequency_hz`. `None` when no recorded
    /// step lies in the window (e.g. the trajectory was not recorded).
    pub fn new(trajectory: &[StepRecord], window: MetricWindow, frequency_hz: f64) -> Option<Self> {
        let first = trajectory.iter().position(|r| window.contains_step(r.k))?;
        let rows: Vec<&StepRecord> = trajectory[first..]
            .iter()
            .take_while(|r| window.contains_step(r.k))
            .collect();
        let n = rows.len() as f64;
        let (pwm_min, pwm_max) = rows
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                (lo.min(r.u), hi.max(r.u))
            });
        let near = rows
            .iter()
            .filter(|r| r.u <= PWM_MIN + NEAR_BOUND_PWM || r.u >= PWM_MAX - NEAR_BOUND_PWM)
            .count();
        // Each window step's change from the recorded step just before it (possibly before
        // the window).
        let (change_sum, changes) = trajectory[first.saturating_sub(1)..first + rows.len()]
            .windows(2)
            .filter(|w| w[0].k + 1 == w[1].k)
            .fold((0.0, 0_usize), |(sum, count), w| {
                (sum + (w[1].u - w[0].u).powi(2), count + 1)
            });
        let pwm_change_rms = if changes > 0 {
            (change_sum / changes as f64).sqrt()
        } else {
            0.0
        };
        let at = |signal: &dyn Fn(&StepRecord) -> Option<f64>| {
            (frequency_hz.is_finite() && frequency_hz > 0.0)
                .then(|| component(&rows, frequency_hz, signal))
                .flatten()
        };
        let base = at(&|r| r.theta_base_deg).filter(|(amplitude, _)| *amplitude > 0.0);
        let relative = |signal: &dyn Fn(&StepRecord) -> Option<f64>| {
            let (_, base_phase) = base?;
            at(signal).map(|(amplitude, phase)| FrequencyComponent {
                amplitude,
                phase_deg: (phase - base_phase + 540.0).rem_euclid(360.0) - 180.0,
            })
        };
        Some(Self {
            window_steps: rows.len(),
            pwm_min,
            pwm_max,
            near_bound_fraction: near as f64 / n,
            pwm_change_rms,
            frequency_hz,
            base_amplitude_deg: base.map(|(amplitude, _)| amplitude),
            pwm: relative(&|r| Some(r.u - PWM_NEUTRAL)),
            angle_deg: relative(&|r| r.theta_deg),
        })
    }
}

/// The component of `signal` over `rows` at `frequency_hz` (> 0): amplitude and absolute phase
/// (deg, of `cos(w t - phase)`); `None` if a row lacks the signal or it is not finite.
fn component(
    rows: &[&StepRecord],
    frequency_hz: f64,
    signal: &dyn Fn(&StepRecord) -> Option<f64>,
) -> Option<(f64, f64)> {
    let w = 2.0 * std::f64::consts::PI * frequency_hz;
    let (c, s) = rows.iter().try_fold((0.0, 0.0), |(c, s), r| {
        let x = signal(r).filter(|x| x.is_finite())?;
        Some((c + x * (w * r.t_s).cos(), s + x * (w * r.t_s).sin()))
    })?;
    let n = rows.len() as f64;
    let (c, s) = (2.0 * c / n, 2.0 * s / n);
    let (amplitude, phase) = (c.hypot(s), s.atan2(c).to_degrees());
    (amplitude.is_finite() && phase.is_finite()).then_some((amplitude, phase))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::CONTROL_STEP_S;
    use std::f64::consts::PI;

    /// A run of `steps` steps with the PWM `u(t)`, the angle `theta(t)` and the base angle
    /// `base(t)` at the steps' end times.
    fn trajectory(
        steps: usize,
        u: impl Fn(f64) -> f64,
        theta: impl Fn(f64) -> f64,
        base: impl Fn(f64) -> f64,
    ) -> Vec<StepRecord> {
        (0..steps)
            .map(|k| {
                let t_s = (k + 1) as f64 * CONTROL_STEP_S;
                StepRecord {
                    k,
                    t_s,
                    u: u(t_s),
                    y_p: 0.0,
                    y_b: 0.0,
                    theta_deg: Some(theta(t_s)),
                    theta_base_deg: Some(base(t_s)),
                    gyro_angle_deg: None,
                    command_source: crate::control::CommandSource::Primary,
                    hold_fault: None,
                    reading_fault: None,
                }
            })
            .collect()
    }

    /// Sines of known amplitude and lag behind the base angle come back as such: exactly
    /// (to rounding) over a whole number of periods (5 Hz over (5, 14] s: 45), to the
    /// leakage's size otherwise (4.8 Hz: 43.2 periods).
    #[test]
    fn amplitudes_and_phases_of_known_sines_are_recovered() {
        for (frequency_hz, amplitude_tol, phase_tol_deg) in [(5.0, 1e-9, 1e-7), (4.8, 0.01, 0.5)] {
            let w = 2.0 * PI * frequency_hz;
            let base_phase = 0.7;
            let (pwm_amp, pwm_lag) = (9.5, 33.0_f64.to_radians());
            let (angle_amp, angle_lag) = (0.12, (-100.0_f64).to_radians());
            let run = trajectory(
                700,
                |t| 50.0 + pwm_amp * (w * t - base_phase - pwm_lag).cos(),
                |t| angle_amp * (w * t - base_phase - angle_lag).cos(),
                |t| 9.0 * (w * t - base_phase).cos(),
            );
            let d = RunDiagnostics::new(&run, MetricWindow::default(), frequency_hz).unwrap();
            assert_eq!(d.window_steps, 450);
            let base = d.base_amplitude_deg.unwrap();
            assert!((base - 9.0).abs() < 9.0 * amplitude_tol, "{d:?}");
            let pwm = d.pwm.unwrap();
            assert!(
                (pwm.amplitude - pwm_amp).abs() < pwm_amp * amplitude_tol,
                "{d:?}"
            );
            assert!((pwm.phase_deg - 33.0).abs() < phase_tol_deg, "{d:?}");
            let angle = d.angle_deg.unwrap();
            assert!(
                (angle.amplitude - angle_amp).abs() < angle_amp * amplitude_tol,
                "{d:?}"
            );
            assert!((angle.phase_deg + 100.0).abs() < phase_tol_deg, "{d:?}");
        }
    }

    /// The range, the near-bound share and the RMS change are counts and sums over the
    /// window's steps: exact; the first window step's change is taken from the step before
    /// the window.
    #[test]
    fn range_near_bound_share_and_rms_change_are_exact() {
        // Commands cycling through 8 values, two of them exactly 1 from a bound, one at each
        // bound, one just inside the near band's edge.
        let cycle = [40.0, 41.0, 41.5, 50.0, 58.5, 59.0, 60.0, 52.0];
        let mut run = trajectory(20, |_| 0.0, |_| 0.0, |_| 0.0);
        for r in &mut run {
            r.u = cycle[r.k % cycle.len()];
        }
        // Steps 5..=12 (end times 0.12 .. 0.26 s) are in (0.1, 0.26].
        let window = MetricWindow {
            start_s: 0.1,
            end_s: 0.26,
        };
        let d = RunDiagnostics::new(&run, window, 5.0).unwrap();
        assert_eq!(d.window_steps, 8);
        assert_eq!((d.pwm_min, d.pwm_max), (40.0, 60.0));
        // Each cycle once: 40, 41, 59, 60 near.
        assert_eq!(d.near_bound_fraction, 0.5);
        // The changes into steps 5..=12, from steps 4..=11: one full cycle of differences.
        let sum: f64 = (0..8)
            .map(|i| (cycle[(i + 1) % 8] - cycle[i]).powi(2))
            .sum();
        assert_eq!(d.pwm_change_rms, (sum / 8.0).sqrt());
        // A constant base angle has no component: no phases.
        assert_eq!(
            (d.base_amplitude_deg, d.pwm, d.angle_deg),
            (None, None, None)
        );

        // A constant PWM changes by 0; the run's first step has no change to take.
        let flat = trajectory(10, |_| 47.0, |_| 0.0, |t| t.sin());
        let first = MetricWindow {
            start_s: 0.0,
            end_s: 0.2,
        };
        let d = RunDiagnostics::new(&flat, first, 5.0).unwrap();
        assert_eq!((d.window_steps, d.pwm_change_rms), (10, 0.0));
        assert_eq!(d.near_bound_fraction, 0.0);
    }

    /// No window steps: no diagnostics; no frequency or no base angle: no components.
    #[test]
    fn missing_parts_give_none() {
        let run = trajectory(100, |t| 50.0 + t.sin(), |t| t.cos(), |t| t.sin());
        assert_eq!(
            RunDiagnostics::new(&run, MetricWindow::default(), 5.0),
            None
        );
        assert_eq!(RunDiagnostics::new(&[], MetricWindow::default(), 5.0), None);
        let window = MetricWindow {
            start_s: 0.5,
            end_s: 2.0,
        };
        for f in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let d = RunDiagnostics::new(&run, window, f).unwrap();
            assert_eq!(
                (d.pwm, d.angle_deg, d.base_amplitude_deg),
                (None, None, None)
            );
        }
        let mut unknown = run.clone();
        for r in &mut unknown {
            r.theta_base_deg = None;
        }
        let d = RunDiagnostics::new(&unknown, window, 5.0).unwrap();
        assert_eq!((d.pwm, d.angle_deg), (None, None));
        assert_eq!(d.window_steps, 75);
        let mut no_angle = run;
        no_angle[40].theta_deg = None;
        let d = RunDiagnostics::new(&no_angle, window, 5.0).unwrap();
        assert!(d.pwm.is_some() && d.angle_deg.is_none());
    }
}
