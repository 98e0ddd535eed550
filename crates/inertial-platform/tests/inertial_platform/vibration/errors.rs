//! Bad settings and bad data give typed errors, never panics.

use inertial_platform::vibration::{
    GyroFilterModel, VibrationError, VibrationEstimator, VibrationSettings, VibrationStatus,
};

fn rejected_field(settings: VibrationSettings) -> String {
    match VibrationEstimator::new(settings) {
        Err(VibrationError::InvalidSetting(setting)) => setting.field(),
        other => panic!("expected InvalidSetting, got {other:?}"),
    }
}

#[test]
fn every_settings_violation_names_its_field() {
    let base = VibrationSettings::default();
    let cases: Vec<(VibrationSettings, &str)> = vec![
        (
            VibrationSettings {
                sample_period_s: 0.0,
                ..base
            },
            "sample_period_s",
        ),
        (
            VibrationSettings {
                sample_period_s: f64::NAN,
                ..base
            },
            "sample_period_s",
        ),
        (
            VibrationSettings {
                min_window_len: 4,
                ..base
            },
            "min_window_len",
        ),
        (
            VibrationSettings {
                window_len: 20,
                ..base
            },
            "window_len",
        ),
        (
            VibrationSettings {
                fft_len: 64,
                ..base
            },
            "fft_len",
        ),
        (
            VibrationSettings {
                min_frequency_hz: 0.0,
                ..base
            },
            "min_frequency_hz",
        ),
        (
            VibrationSettings {
                min_frequency_hz: f64::INFINITY,
                ..base
            },
            "min_frequency_hz",
        ),
        (
            VibrationSettings {
                max_frequency_hz: 25.0,
                ..base
            },
            "max_frequency_hz",
        ),
        (
            VibrationSettings {
                max_frequency_hz: 1.0,
                ..base
            },
            "max_frequency_hz",
        ),
        (
            VibrationSettings {
                min_frequency_hz: 5.0,
                max_frequency_hz: 5.01,
                ..base
            },
            "max_frequency_hz",
        ),
        (
            VibrationSettings {
                quiet_rate_amplitude_dps: -1.0,
                ..base
            },
            "quiet_rate_amplitude_dps",
        ),
        (
            VibrationSettings {
                noise_allowance_dps: f64::NAN,
                ..base
            },
            "noise_allowance_dps",
        ),
        (
            VibrationSettings {
                min_cycles: -0.5,
                ..base
            },
            "min_cycles",
        ),
        (
            VibrationSettings {
                gyro_range_dps: 0.0,
                ..base
            },
            "gyro_range_dps",
        ),
        (
            VibrationSettings {
                gyro_range_dps: f64::NAN,
                ..base
            },
            "gyro_range_dps",
        ),
        (
            VibrationSettings {
                lock_residual_ratio: 0.0,
                ..base
            },
            "lock_residual_ratio",
        ),
        (
            VibrationSettings {
                max_imputed_share: 0.6,
                ..base
            },
            "max_imputed_share",
        ),
        (
            VibrationSettings {
                max_imputed_share: -0.1,
                ..base
            },
            "max_imputed_share",
        ),
        (
            VibrationSettings {
                max_imputed_share: f64::NAN,
                ..base
            },
            "max_imputed_share",
        ),
        (
            VibrationSettings {
                gyro_filter: GyroFilterModel {
                    cutoff_hz: 500.0,
                    ..Default::default()
                },
                ..base
            },
            "gyro_filter.cutoff_hz",
        ),
        (
            VibrationSettings {
                gyro_filter: GyroFilterModel {
                    sample_rate_hz: -1.0,
                    ..Default::default()
                },
                ..base
            },
            "gyro_filter.sample_rate_hz",
        ),
    ];
    for (settings, field) in cases {
        assert_eq!(rejected_field(settings), field);
    }
    assert!(base.validate().is_ok());
    let unlimited = VibrationSettings {
        gyro_range_dps: f64::INFINITY,
        ..base
    };
    assert!(unlimited.validate().is_ok());
}

#[test]
fn window_length_is_checked() {
    let mut estimator = VibrationEstimator::new(VibrationSettings::default()).expect("valid");
    let short = vec![1.0; 24];
    assert_eq!(
        estimator.estimate_window(&short),
        Err(VibrationError::WindowTooShort {
            samples: 24,
            required: 25
        })
    );
    let max = estimator.settings().fft_len;
    let long = vec![1.0; max + 1];
    assert_eq!(
        estimator.estimate_window(&long),
        Err(VibrationError::WindowTooLong {
            samples: max + 1,
            max
        })
    );
    assert!(estimator.estimate_window(&[]).is_err());
}

#[test]
fn a_non_finite_reading_is_reported_until_it_leaves_the_window() {
    let mut estimator = VibrationEstimator::new(VibrationSettings::default()).expect("valid");
    let window_len = estimator.settings().window_len;
    let reading = |k: usize| 150.0 * (0.6 * k as f64).cos();
    for k in 0..100 {
        estimator.push(reading(k));
    }
    estimator.push(f64::NAN);
    for age in 0..window_len {
        match estimator.estimate() {
            Err(VibrationError::NonFiniteSample { index, value }) => {
                assert_eq!(index, window_len - 1 - age);
                assert!(value.is_nan());
            }
            other => panic!("age {age}: expected NonFiniteSample, got {other:?}"),
        }
        estimator.push(reading(101 + age));
    }
    assert_eq!(
        estimator.estimate().expect("clean again").status,
        VibrationStatus::Locked
    );

    estimator.clear();
    assert!(estimator.is_empty());
    let mut window = vec![0.5; 50];
    window[17] = f64::NEG_INFINITY;
    assert!(matches!(
        estimator.estimate_window(&window),
        Err(VibrationError::NonFiniteSample { index: 17, .. })
    ));
}

#[test]
fn constant_and_extreme_windows_stay_finite() {
    let mut estimator = VibrationEstimator::new(VibrationSettings::default()).expect("valid");
    let constant = estimator
        .estimate_window(&[3.0; 75])
        .expect("constant is fine");
    assert_eq!(constant.status, VibrationStatus::Quiet);
    assert!(constant.amplitude_deg.abs() < 1e-12);
    assert!((constant.offset_dps - 3.0).abs() < 1e-12);

    // Finite but overflowing: a typed error, not a NaN estimate.
    let mut huge = vec![f64::MAX; 75];
    huge[3] = -f64::MAX;
    assert!(matches!(
        estimator.estimate_window(&huge),
        Err(VibrationError::NumericalFailure { .. })
    ));
}

/// Settings load from TOML (missing keys take their defaults; unknown keys are errors) and are
/// validated when the estimator is built.
#[test]
fn settings_from_toml() {
    let settings: VibrationSettings =
        toml::from_str("window_len = 100\n[gyro_filter]\ncutoff_hz = 60.0\n").expect("valid toml");
    assert_eq!(settings.window_len, 100);
    assert_eq!(settings.gyro_filter.cutoff_hz, 60.0);
    assert_eq!(settings.fft_len, VibrationSettings::default().fft_len);
    let text = toml::to_string(&settings).expect("serialises");
    assert_eq!(
        toml::from_str::<VibrationSettings>(&text).expect("round trip"),
        settings
    );

    assert!(toml::from_str::<VibrationSettings>("window_length = 100").is_err());
    let too_short: VibrationSettings = toml::from_str("window_len = 10").expect("valid toml");
    assert_eq!(rejected_field(too_short), "window_len");
}

/// The MPC's exogenous forecast is filled column by column, or rejected if its shape differs.
#[test]
fn exogenous_forecast_columns() {
    use inertial_platform::vibration::{BaseSignal, HorizonForecast};
    use sampo_core::Forecast;

    let mut estimator = VibrationEstimator::new(VibrationSettings::default()).expect("valid");
    let window: Vec<f64> = (0..75)
        .map(|k| 0.2 + 150.0 * (0.6 * k as f64).cos())
        .collect();
    let estimate = estimator.estimate_window(&window).expect("finite");
    let mut horizon = HorizonForecast::new(6);
    estimate.forecast_into(&mut horizon);

    let signals = [
        BaseSignal::RateDps,
        BaseSignal::AngleDeg,
        BaseSignal::MeasuredRateDps,
    ];
    let mut forecast = Forecast::zeros(6, 3);
    estimate
        .fill_exogenous(&mut forecast, &signals)
        .expect("matching shape");
    for k in 0..6 {
        let expected = [
            horizon.rate_dps()[k],
            horizon.angle_deg()[k],
            horizon.measured_rate_dps()[k],
        ];
        assert_eq!(forecast.row(k), expected.as_slice(), "row {k}");
    }
    let mut wrong = Forecast::zeros(6, 2);
    assert_eq!(
        estimate.fill_exogenous(&mut wrong, &signals),
        Err(VibrationError::ForecastColumns {
            signals: 3,
            n_exo: 2
        })
    );
    estimate
        .fill_exogenous(&mut Forecast::none(), &[])
        .expect("no columns is fine");
}

/// Vibration errors convert into the crate's error, keeping their message.
#[test]
fn vibration_errors_convert_into_the_crate_error() {
    fn build(settings: VibrationSettings) -> inertial_platform::Result<VibrationEstimator> {
        Ok(VibrationEstimator::new(settings)?)
    }
    let error = build(VibrationSettings {
        window_len: 3,
        ..Default::default()
    })
    .expect_err("invalid window_len");
    assert!(matches!(error, inertial_platform::Error::Vibration(_)));
    assert!(error.to_string().contains("window_len"), "{error}");
}
