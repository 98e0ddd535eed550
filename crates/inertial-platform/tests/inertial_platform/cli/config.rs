//! The config file sets everything the command line can; the command line overrides it.

use inertial_platform::cli::args::{CollectArgs, SimulateArgs, Switch, TuneArgs};
use inertial_platform::cli::config::ConfigFile;
use inertial_platform::cli::{CliError, collect_settings, simulate_settings, tune_settings};

#[test]
fn config_sets_tune_noise_and_window_settings() {
    let config = ConfigFile::parse(
        "[tune-pid]\ninitial-step = 3.0\nmin-step = 1.1\ndivergence-angle = 12.0\n\
         growth-ratio = 1.5\nmetric-start = 4.0\nmetric-end = 10.0\nwhite-noise = \"off\"\n\
         [simulate]\nsensor-errors = \"off\"\nmetric-start = 6.0\nmetric-end = 12.0\n\
         gyro-calibration-steps = 50\n\
         [collect]\nwhite-noise = \"off\"\nnoise = \"on\"\ndecorrelate = \"off\"\n",
    )
    .unwrap();
    let tune = tune_settings(&TuneArgs::default(), &config).unwrap();
    assert_eq!(tune.initial_step_factor, 3.0);
    assert_eq!(tune.min_step_factor, 1.1);
    assert_eq!(tune.divergence_angle_deg, 12.0);
    assert_eq!(tune.growth_ratio, 1.5);
    assert_eq!(
        (tune.metric_window.start_s, tune.metric_window.end_s),
        (4.0, 10.0)
    );
    assert!(!tune.noise.white_noise && tune.noise.sensor_errors);

    let simulate = simulate_settings(&SimulateArgs::default(), &config).unwrap();
    assert!(simulate.noise.white_noise && !simulate.noise.sensor_errors);
    assert_eq!(simulate.run.measurement.gyro.calibration_samples, 50);
    assert_eq!(
        (
            simulate.run.metric_window.start_s,
            simulate.run.metric_window.end_s
        ),
        (6.0, 12.0)
    );

    let collect = collect_settings(&CollectArgs::default(), &config).unwrap();
    assert!(!collect.noise.white_noise && collect.noise.sensor_errors);
    assert!(!collect.decorrelate_conditions);

    // The command line wins over the file.
    let args = TuneArgs {
        growth_ratio: Some(4.0),
        white_noise: Some(Switch::On),
        metric_end: Some(9.0),
        ..TuneArgs::default()
    };
    let tune = tune_settings(&args, &config).unwrap();
    assert_eq!(tune.growth_ratio, 4.0);
    assert!(tune.noise.white_noise);
    assert_eq!(tune.metric_window.end_s, 9.0);
}

#[test]
fn bad_new_settings_name_their_option_and_unknown_keys_stay_errors() {
    let config = ConfigFile::parse("[tune-pid]\nmin-step = 0.5\n").unwrap();
    let err = tune_settings(&TuneArgs::default(), &config).unwrap_err();
    assert!(err.to_string().contains("--min-step"), "{err}");
    assert!(err.to_string().contains("tune-pid.min-step"), "{err}");

    let config = ConfigFile::parse("[simulate]\nmetric-start = 14.5\nmetric-end = 20.0\n").unwrap();
    let err = simulate_settings(&SimulateArgs::default(), &config).unwrap_err();
    assert!(err.to_string().contains("--metric-start"), "{err}");

    for text in [
        "[tune-pid]\ngrowth = 2.0\n",
        "[simulate]\nwhite_noise = \"off\"\n",
        "[collect]\nmetric-window = 3\n",
    ] {
        let err = ConfigFile::parse(text).unwrap_err();
        let key = text.lines().nth(1).unwrap().split(' ').next().unwrap();
        assert!(matches!(err, CliError::Config { .. }), "{text}");
        assert!(err.to_string().contains(key), "{text}: {err}");
    }
}

#[test]
fn errors_flow_one_way() {
    // Library module errors fold into the library's error ...
    fn report(path: &std::path::Path) -> inertial_platform::Result<()> {
        inertial_platform::report::metadata::DatasetMetadata::read(path)?;
        Ok(())
    }
    let err = report(std::path::Path::new("/nonexistent/metadata.json")).unwrap_err();
    assert!(
        matches!(err, inertial_platform::Error::Report(_)),
        "{err:?}"
    );

    // ... and the command line's error wraps the library's, never the other way round.
    fn through_question_mark(text: &str) -> Result<(), CliError> {
        ConfigFile::parse(text)?;
        Err(inertial_platform::Error::NonFiniteCommand { value: f64::NAN })?
    }
    let err = through_question_mark("[simulat]\n").unwrap_err();
    assert!(matches!(err, CliError::Config { .. }), "{err:?}");
    assert!(err.to_string().contains("simulat"), "{err}");
    let err = through_question_mark("").unwrap_err();
    assert!(
        matches!(
            err,
            CliError::Run(inertial_platform::Error::NonFiniteCommand { .. })
        ),
        "{err:?}"
    );
    assert_eq!(err.exit_code(), std::process::ExitCode::from(1));

    // A settings error of the library becomes one naming the option.
    let args = SimulateArgs {
        duration: Some(1e300),
        ..SimulateArgs::default()
    };
    let err = simulate_settings(&args, &ConfigFile::default()).unwrap_err();
    assert!(matches!(err, CliError::InvalidValue { .. }), "{err:?}");
    assert!(err.to_string().contains("--duration"), "{err}");
}
