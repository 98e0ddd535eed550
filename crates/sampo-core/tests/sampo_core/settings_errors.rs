//! (d) Every settings violation is its own typed error naming the field.

use std::time::Duration;

use sampo_core::{
    BoxRate, ControllerSettings, DualSettings, Error, Exponential, Forecast, FullGaussian,
    GaussianSettings, InputBounds, McEm, McEmSettings, Problem, QuadraticTracking, RecedingHorizon,
    SafetyNet, SigmoidRankElites, StepSchedule, Unconstrained, UniformElites, Weighting,
};
use sampo_core::{InvalidSetting, SettingValue};

use super::common::Integrator;

/// `field = value` breaks `rule`, as sampo-core reports it.
fn invalid(field: &'static str, value: impl Into<SettingValue>, rule: &'static str) -> Error {
    InvalidSetting::new(field, value, rule).into()
}

/// The dotted field an invalid-setting error names (`None` for any other error or `Ok`).
fn field<T: std::fmt::Debug>(result: Result<T, Error>) -> Option<String> {
    match result {
        Err(Error::InvalidSetting(setting)) => Some(setting.field()),
        _ => None,
    }
}

fn y(x: &f64, out: &mut [f64]) {
    out[0] = *x;
}

#[test]
fn optimizer_settings() {
    let ok = McEmSettings::default();
    assert_eq!(ok.validate(), Ok(()));
    let cases = [
        (
            McEmSettings { samples: 1, ..ok },
            invalid("samples", 1usize, "must be at least 2"),
        ),
        (
            McEmSettings {
                iterations: 0,
                ..ok
            },
            invalid("iterations", 0usize, "must be at least 1"),
        ),
        (
            McEmSettings {
                batch_size: 0,
                ..ok
            },
            invalid("batch_size", 0usize, "must be at least 1"),
        ),
        (
            McEmSettings {
                cost_threshold: f64::NAN,
                ..ok
            },
            invalid("cost_threshold", f64::NAN, "must not be NaN"),
        ),
    ];
    for (settings, error) in cases {
        let Err(Error::InvalidSetting(found)) = settings.validate() else {
            panic!("{settings:?} is not an invalid setting");
        };
        let Error::InvalidSetting(expected) = &error else {
            unreachable!()
        };
        // NaN != NaN: compare the field, the rule and the value's text.
        assert_eq!(
            (found.field(), found.rule, found.value.to_string()),
            (expected.field(), expected.rule, expected.value.to_string())
        );
        assert_eq!(
            McEm::new(settings, SigmoidRankElites::default())
                .err()
                .map(|e| e.to_string()),
            Some(error.to_string())
        );
        // Nested in the controller's settings, the field names its parent.
        let nested = ControllerSettings {
            optimizer: settings,
            ..ControllerSettings::default()
        };
        let Err(Error::InvalidSetting(nested)) = nested.validate() else {
            panic!("not an invalid setting");
        };
        assert_eq!(nested.field(), format!("optimizer.{}", expected.field()));
    }
    if let Some(samples) = (u32::MAX as usize).checked_add(1) {
        let settings = McEmSettings { samples, ..ok };
        assert_eq!(
            settings.validate(),
            Err(invalid(
                "samples",
                samples,
                "must be at most 2^32 - 1 (the random streams' sample index)"
            ))
        );
    }
}

#[test]
fn weighting_parameters() {
    let sigmoid = |alpha, phi| SigmoidRankElites { alpha, phi }.validate(50);
    assert_eq!(sigmoid(0.4, 0.02), Ok(()));
    for alpha in [0.0, -0.1, 1.5] {
        assert_eq!(
            sigmoid(alpha, 0.02),
            Err(invalid("alpha", alpha, "must lie in (0, 1]"))
        );
    }
    let too_few = "ceil(alpha * samples) must be at least 2 (the elite set needs 2 samples)";
    // The rule over alpha and the sample count names the count as a field, not only in its
    // text.
    let too_few_error =
        |alpha: f64| Error::from(InvalidSetting::new("alpha", alpha, too_few).involving("samples"));
    assert_eq!(sigmoid(0.01, 0.02), Err(too_few_error(0.01)));
    for phi in [-1.0, f64::INFINITY, f64::NAN] {
        assert_eq!(
            field(sigmoid(0.4, phi)).as_deref(),
            Some("phi"),
            "phi = {phi}"
        );
    }
    assert_eq!(
        UniformElites { alpha: 2.0 }.validate(50),
        Err(invalid("alpha", 2.0, "must lie in (0, 1]"))
    );
    assert_eq!(
        UniformElites { alpha: 0.02 }.validate(50),
        Err(too_few_error(0.02))
    );
    for lambda in [0.0, -2.0, f64::INFINITY] {
        assert_eq!(
            Exponential { lambda }.validate(50),
            Err(invalid("lambda", lambda, "must be finite and > 0"))
        );
    }
    assert_eq!(
        Exponential { lambda: 1.0 }.validate(1),
        Err(invalid("samples", 1usize, "must be at least 2"))
    );
    // The weighting is validated against the optimizer's sample count.
    let settings = McEmSettings {
        samples: 4,
        ..McEmSettings::default()
    };
    assert_eq!(
        McEm::new(
            settings,
            SigmoidRankElites {
                alpha: 0.25,
                phi: 0.02
            }
        )
        .err(),
        Some(too_few_error(0.25))
    );
}

/// A rule over several settings lists the others as fields of the settings the caller passed
/// (the controller's `optimizer.samples`, the window's `start_step`), nested with the field.
#[test]
fn a_rule_over_several_settings_names_the_others_as_fields() {
    let involved = |result: Result<(), Error>| match result {
        Err(Error::InvalidSetting(e)) => (e.field(), e.involved_fields()),
        other => panic!("{other:?}"),
    };
    let policy = FullGaussian::new(GaussianSettings {
        horizon: 3,
        initial_mean: vec![0.0],
        initial_variance: vec![1.0],
        ..GaussianSettings::default()
    })
    .unwrap();
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 4,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    let built = RecedingHorizon::new(
        Problem {
            dynamics: Integrator { dt: 0.1 },
            cost: QuadraticTracking::new(y, vec![1.0], vec![1.0], vec![0.0], 3).unwrap(),
            constraint: Unconstrained,
        },
        policy,
        SigmoidRankElites {
            alpha: 0.25,
            phi: 0.02,
        },
        SafetyNet::new(InputBounds::uniform(1, -1.0, 1.0).unwrap(), vec![0.0]).unwrap(),
        settings,
    );
    assert_eq!(
        involved(built.map(|_| ())),
        ("alpha".to_owned(), vec!["optimizer.samples".to_owned()])
    );
    assert_eq!(
        involved(InputBounds::new(vec![2.0], vec![1.0]).map(|_| ())),
        ("lower[0]".to_owned(), vec!["upper".to_owned()])
    );
    assert_eq!(
        involved(
            SafetyNet::new(InputBounds::uniform(1, -1.0, 1.0).unwrap(), vec![3.0]).map(|_| ())
        ),
        ("neutral_input[0]".to_owned(), vec!["bounds".to_owned()])
    );
    let window = sampo_core::faults::FaultWindow {
        start_step: 5,
        end_step: Some(5),
    };
    assert_eq!(
        involved(window.validate()),
        ("end_step".to_owned(), vec!["start_step".to_owned()])
    );
    // A rule on one setting involves no other.
    assert_eq!(
        involved(
            McEmSettings {
                samples: 1,
                ..McEmSettings::default()
            }
            .validate()
        ),
        ("samples".to_owned(), vec![])
    );
}

/// NaN never equals itself, so NaN-carrying errors are compared by variant.
#[test]
fn nan_alpha_is_rejected() {
    assert!(matches!(
        SigmoidRankElites {
            alpha: f64::NAN,
            phi: 0.0
        }
        .validate(50),
        Err(Error::InvalidSetting(ref setting)) if setting.field() == "alpha"
    ));
}

#[test]
fn policy_settings() {
    let ok = GaussianSettings::default();
    assert_eq!(ok.validate(), Ok(()));
    let cases = [
        (
            GaussianSettings {
                horizon: 0,
                ..ok.clone()
            },
            Error::ZeroHorizon,
        ),
        (
            GaussianSettings {
                initial_mean: vec![],
                initial_variance: vec![],
                ..ok.clone()
            },
            Error::ZeroControlDim,
        ),
        (
            GaussianSettings {
                initial_variance: vec![1.0, 1.0],
                ..ok.clone()
            },
            Error::DimensionMismatch {
                field: "initial_variance",
                expected: 1,
                found: 2,
            },
        ),
        (
            GaussianSettings {
                initial_mean: vec![f64::INFINITY],
                ..ok.clone()
            },
            Error::NonFinite {
                field: "initial_mean",
                index: 0,
            },
        ),
        (
            GaussianSettings {
                initial_variance: vec![0.0],
                ..ok.clone()
            },
            InvalidSetting::element("initial_variance", 0, 0.0, "must be finite and > 0").into(),
        ),
        (
            GaussianSettings {
                initial_variance: vec![-1.0],
                ..ok.clone()
            },
            InvalidSetting::element("initial_variance", 0, -1.0, "must be finite and > 0").into(),
        ),
        (
            GaussianSettings {
                min_variance: 0.0,
                ..ok.clone()
            },
            invalid("min_variance", 0.0, "must be finite and > 0"),
        ),
    ];
    for (settings, error) in cases {
        assert_eq!(settings.validate(), Err(error.clone()));
        assert_eq!(FullGaussian::new(settings).err(), Some(error));
    }
}

#[test]
fn bounds_rates_and_safety_net() {
    assert_eq!(
        InputBounds::new(vec![0.0], vec![f64::INFINITY]),
        Err(InvalidSetting::element("upper", 0, f64::INFINITY, "must be finite").into())
    );
    assert_eq!(
        InputBounds::new(vec![0.0, 2.0], vec![1.0, 1.0]),
        Err(
            InvalidSetting::element("lower", 1, 2.0, "must not exceed the upper bound")
                .involving("upper")
                .into()
        )
    );
    assert_eq!(
        InputBounds::new(vec![0.0], vec![1.0, 2.0]),
        Err(Error::DimensionMismatch {
            field: "upper bounds",
            expected: 1,
            found: 2
        })
    );
    assert_eq!(InputBounds::new(vec![], vec![]), Err(Error::ZeroControlDim));
    let bounds = InputBounds::uniform(2, 40.0, 60.0).unwrap();
    assert_eq!(
        BoxRate::with_rate(bounds.clone(), vec![1.0, 0.0]),
        Err(InvalidSetting::element("rate", 1, 0.0, "must be finite and > 0").into())
    );
    assert_eq!(
        BoxRate::with_rate(bounds.clone(), vec![1.0]),
        Err(Error::DimensionMismatch {
            field: "rate",
            expected: 2,
            found: 1
        })
    );
    assert_eq!(
        SafetyNet::new(bounds.clone(), vec![50.0, 61.0]),
        Err(InvalidSetting::element(
            "neutral_input",
            1,
            61.0,
            "must be finite and inside the hard bounds"
        )
        .involving("bounds")
        .into())
    );
    assert_eq!(
        SafetyNet::new(bounds, vec![50.0]),
        Err(Error::DimensionMismatch {
            field: "neutral_input",
            expected: 2,
            found: 1
        })
    );
}

#[test]
fn tracking_cost_weights() {
    let new = |q: Vec<f64>, p: Vec<f64>, u_ref: Vec<f64>, horizon| {
        QuadraticTracking::new(y, q, p, u_ref, horizon).map(|_| ())
    };
    assert_eq!(new(vec![1.0], vec![1.0], vec![50.0], 6), Ok(()));
    assert_eq!(
        new(vec![1.0, 0.0], vec![1.0], vec![0.0], 6),
        Err(Error::NotSquare { field: "q", len: 2 })
    );
    assert_eq!(
        new(vec![1.0, 0.5, 0.0, 1.0], vec![1.0], vec![0.0], 6),
        Err(Error::NotSymmetric {
            field: "q",
            row: 1,
            col: 0
        })
    );
    assert_eq!(
        new(vec![1.0], vec![-1.0], vec![0.0], 6),
        Err(Error::NegativeWeight {
            field: "p",
            index: 0
        })
    );
    assert_eq!(
        new(vec![f64::NAN], vec![1.0], vec![0.0], 6),
        Err(Error::NonFinite {
            field: "q",
            index: 0
        })
    );
    assert_eq!(
        new(vec![1.0], vec![1.0, 0.0], vec![0.0], 6),
        Err(Error::DimensionMismatch {
            field: "p",
            expected: 1,
            found: 2
        })
    );
    assert_eq!(
        new(vec![1.0], vec![1.0], vec![f64::NAN], 6),
        Err(Error::NonFinite {
            field: "u_ref",
            index: 0
        })
    );
    assert_eq!(
        new(vec![1.0], vec![1.0], vec![0.0], 0),
        Err(Error::ZeroHorizon)
    );
    assert_eq!(
        new(vec![0.0; 33 * 33], vec![1.0], vec![0.0], 1),
        Err(Error::TooManyOutputs { n_y: 33, max: 32 })
    );
    let cost = QuadraticTracking::new(y, vec![1.0], vec![1.0], vec![0.0], 2).unwrap();
    assert_eq!(
        cost.with_terminal(vec![1.0, 1.0]).map(|_| ()),
        Err(Error::DimensionMismatch {
            field: "q_terminal",
            expected: 1,
            found: 2
        })
    );
}

#[test]
fn forecast_values() {
    assert_eq!(
        Forecast::from_rows(2, 2, vec![0.0; 3]),
        Err(Error::DimensionMismatch {
            field: "forecast values",
            expected: 4,
            found: 3
        })
    );
    assert_eq!(
        Forecast::from_rows(2, 1, vec![0.0, f64::NAN]),
        Err(Error::NonFiniteForecast { index: 1 })
    );
}

#[test]
fn dual_and_controller_settings() {
    let ok = DualSettings::default();
    assert_eq!(ok.validate(), Ok(()));
    let cases = [
        (
            DualSettings {
                schedule: StepSchedule::Constant { beta: -1.0 },
                ..ok
            },
            InvalidSetting::new("beta", -1.0, "must be finite and >= 0")
                .within("schedule")
                .into(),
        ),
        (
            DualSettings {
                schedule: StepSchedule::Harmonic {
                    beta0: f64::INFINITY,
                },
                ..ok
            },
            InvalidSetting::new("beta0", f64::INFINITY, "must be finite and >= 0")
                .within("schedule")
                .into(),
        ),
        (
            DualSettings {
                schedule: StepSchedule::Geometric {
                    beta0: 1.0,
                    ratio: -0.5,
                },
                ..ok
            },
            InvalidSetting::new("ratio", -0.5, "must be finite and >= 0")
                .within("schedule")
                .into(),
        ),
        (
            DualSettings {
                max_multiplier: 0.0,
                ..ok
            },
            invalid("max_multiplier", 0.0, "must be finite and > 0"),
        ),
    ];
    for (dual, error) in cases {
        assert_eq!(dual.validate(), Err(error.clone()));
        let settings = ControllerSettings {
            dual,
            ..ControllerSettings::default()
        };
        assert_eq!(settings.validate(), Err(error.within("dual")));
    }
    let settings = ControllerSettings {
        deadline: Some(Duration::ZERO),
        ..ControllerSettings::default()
    };
    let error = settings.validate().unwrap_err();
    assert_eq!(
        error,
        invalid("deadline", Duration::ZERO, "must be positive")
    );
    assert_eq!(error.to_string(), "deadline = 0: must be positive");
}

#[test]
fn controller_checks_dimensions_and_settings_on_construction() {
    let build = |policy_inputs: usize, safety_inputs: usize, settings: ControllerSettings| {
        let cost = QuadraticTracking::new(y, vec![1.0], vec![1.0], vec![0.0], 3).unwrap();
        let policy = FullGaussian::new(GaussianSettings {
            horizon: 3,
            initial_mean: vec![0.0; policy_inputs],
            initial_variance: vec![1.0; policy_inputs],
            ..GaussianSettings::default()
        })
        .unwrap();
        let safety = SafetyNet::new(
            InputBounds::uniform(safety_inputs, -1.0, 1.0).unwrap(),
            vec![0.0; safety_inputs],
        )
        .unwrap();
        RecedingHorizon::new(
            Problem {
                dynamics: Integrator { dt: 0.1 },
                cost,
                constraint: Unconstrained,
            },
            policy,
            SigmoidRankElites::default(),
            safety,
            settings,
        )
        .map(|_| ())
    };
    assert_eq!(build(1, 1, ControllerSettings::default()), Ok(()));
    assert_eq!(
        build(2, 1, ControllerSettings::default()),
        Err(Error::DimensionMismatch {
            field: "policy control_dim (of a Gaussian policy: the length of initial_mean)",
            expected: 1,
            found: 2
        })
    );
    assert_eq!(
        build(1, 2, ControllerSettings::default()),
        Err(Error::DimensionMismatch {
            field: "safety bounds",
            expected: 1,
            found: 2
        })
    );
    let settings = ControllerSettings {
        optimizer: McEmSettings {
            samples: 1,
            ..McEmSettings::default()
        },
        ..ControllerSettings::default()
    };
    assert_eq!(
        build(1, 1, settings),
        Err(invalid("samples", 1usize, "must be at least 2").within("optimizer"))
    );
}

/// A size no machine can hold (a product that overflows `usize`, or more bytes than
/// `isize::MAX`) is a typed error naming the setting, not a wrapped product that passes the
/// checks and panics on first use, nor a "capacity overflow" panic.
#[test]
fn sizes_beyond_the_address_space_are_typed_errors() {
    let involved = |e: Error| match e {
        Error::InvalidSetting(e) => (e.field(), e.involved_fields()),
        other => panic!("{other:?}"),
    };
    // 2^63 rows of 2 values: the product wraps to 0, which the empty values matched.
    let forecast = Forecast::from_rows(1 << 63, 2, vec![]).unwrap_err();
    assert_eq!(
        involved(forecast),
        ("horizon".to_owned(), vec!["n_exo".to_owned()])
    );
    // A product that does not wrap but is still too large: no misleading expected count.
    assert!(matches!(
        Forecast::from_rows(usize::MAX, 2, vec![]),
        Err(Error::InvalidSetting(_))
    ));
    let tracking = QuadraticTracking::new(
        |x: &f64, y: &mut [f64]| {
            y[0] = *x;
            y[1] = *x;
        },
        vec![1.0, 0.0, 0.0, 1.0],
        vec![0.1],
        vec![0.0],
        1 << 63,
    )
    .err()
    .unwrap();
    assert_eq!(
        involved(tracking),
        ("horizon".to_owned(), vec!["q".to_owned()])
    );
    let huge = |horizon: usize| GaussianSettings {
        horizon,
        initial_mean: vec![0.0, 0.0],
        initial_variance: vec![1.0, 1.0],
        ..GaussianSettings::default()
    };
    for error in [
        FullGaussian::new(huge(1 << 62)).err().unwrap(),
        sampo_core::DiagonalGaussian::new(huge(1 << 62))
            .err()
            .unwrap(),
        // 2^32 means (32 GiB, allocatable) but 2^64 covariance entries.
        FullGaussian::new(huge(1 << 31)).err().unwrap(),
    ] {
        assert_eq!(
            involved(error),
            ("horizon".to_owned(), vec!["initial_mean".to_owned()])
        );
    }
}

#[test]
fn a_real_value_is_shown_short_at_any_magnitude() {
    let shown = |v: f64| SettingValue::Real(v).to_string();
    // As Rust shows it within [1e-6, 1e16) (and 0)...
    assert_eq!(shown(-0.1), "-0.1");
    assert_eq!(shown(0.0), "0");
    assert_eq!(shown(2.5e-6), "0.0000025");
    assert_eq!(shown(1234.5), "1234.5");
    // ...and in exponent form beyond, where plain decimals print hundreds of digits.
    assert_eq!(shown(1e308), "1e308");
    assert_eq!(shown(-1e-300), "-1e-300");
    assert_eq!(shown(1.5e16), "1.5e16");
    assert_eq!(shown(f64::INFINITY), "inf");
    assert_eq!(shown(f64::NAN), "NaN");
}
