//! The EM-MPC options shared by `simulate`, `collect`, `faults` and `generalisation`
//! (`--controller em-mpc --model DIR --preset paper|tuned` and one option per setting), and
//! the `[em-mpc]` config section.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use serde::Deserialize;

use super::CliError;
use super::args::Switch;
use crate::control::{
    BoundHandling, CompensationKind, EmMpcError, EmMpcPreset, EmMpcSettings, HoldCommand,
    MAX_HORIZON, MAX_SAMPLES, PidGains,
};
use sampo_core::compensation::PaperCompensation;

use crate::identify::{
    IdentifyError, ModelExpectations, PlatformModel, plant_mismatch, read_model,
};
use crate::plant::PlantParams;

/// `--preset` (the command line's mirror of [`EmMpcPreset`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PresetArg {
    /// The paper's values exactly (N 6, M_I 5, M_s 50, alpha 0.4, phi 0.02, Q 10, P 0.2 on
    /// u - 50, the dual, cold start mean 50 variance 50).
    Paper,
    /// The measured best settings within 1 ms per step (N 3, M_I 6, M_s 128, variance 25, P 0.005
    /// on the PWM change, no rate limit, projected samples).
    Tuned,
}

impl From<PresetArg> for EmMpcPreset {
    fn from(p: PresetArg) -> Self {
        match p {
            PresetArg::Paper => Self::Paper,
            PresetArg::Tuned => Self::Tuned,
        }
    }
}

/// `--mpc-bounds` (mirror of [`BoundHandling`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundsArg {
    /// The paper's Lagrange dual.
    Dual,
    /// Project every sample onto the bounds and the rate limit.
    Project,
}

/// `--hold-command` (mirror of [`HoldCommand`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HoldArg {
    /// Repeat the last command.
    Last,
    /// The MPC's last usable plan.
    Plan,
    /// The command of one vibration period before.
    Period,
}

impl From<HoldArg> for HoldCommand {
    fn from(h: HoldArg) -> Self {
        match h {
            HoldArg::Last => Self::Last,
            HoldArg::Plan => Self::Plan,
            HoldArg::Period => Self::Period,
        }
    }
}

/// `--compensation` (mirror of [`CompensationKind`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CompensationArg {
    /// The model as identified.
    None,
    /// The paper's compensation stored in the model directory (identify --compensation-data).
    Paper,
    /// Ours: recursive least squares on the observed one-step errors.
    Adaptive,
    /// The paper's and ours on top.
    PaperAdaptive,
}

impl From<CompensationArg> for CompensationKind {
    fn from(c: CompensationArg) -> Self {
        match c {
            CompensationArg::None => Self::None,
            CompensationArg::Paper => Self::Paper,
            CompensationArg::Adaptive => Self::Adaptive,
            CompensationArg::PaperAdaptive => Self::PaperAdaptive,
        }
    }
}

/// Options of the EM-MPC controller (and the `[em-mpc]` config section).
#[derive(Debug, Clone, Default, Args, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct EmMpcArgs {
    /// Model directory written by identify: the EM-MPC's model (needed for the controller
    /// em-mpc; faults runs the EM-MPC beside the PID only when it is given).
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// EM-MPC settings preset [default: tuned].
    #[arg(long, value_enum)]
    pub preset: Option<PresetArg>,
    /// Prediction horizon N, steps (the help states the bounds the settings check).
    #[arg(
        long,
        value_name = "N",
        help = format!("Prediction horizon N, steps, in 1..={MAX_HORIZON} [default: paper 6, tuned 3]")
    )]
    pub mpc_horizon: Option<usize>,
    /// EM iterations per step M_I [default: paper 5, tuned 6].
    #[arg(long, value_name = "N")]
    pub mpc_iterations: Option<usize>,
    /// Samples per iteration M_s (the help states the bounds).
    #[arg(
        long,
        value_name = "N",
        help = format!("Samples per iteration M_s, in 2..={MAX_SAMPLES} [default: paper 50, tuned 128]")
    )]
    pub mpc_samples: Option<usize>,
    /// Elite fraction alpha [default: 0.4].
    #[arg(long, value_name = "X")]
    pub mpc_alpha: Option<f64>,
    /// Rank slope phi of the elite weights [default: 0.02].
    #[arg(long, value_name = "X")]
    pub mpc_phi: Option<f64>,
    /// Weight Q of the squared predicted angle [default: 10].
    #[arg(long, value_name = "X")]
    pub mpc_q: Option<f64>,
    /// Weight P of (u - 50)^2 [default: paper 0.2, tuned 0].
    #[arg(long, value_name = "X")]
    pub mpc_p_level: Option<f64>,
    /// Weight of the squared PWM change [default: paper 0, tuned 0.005].
    #[arg(long, value_name = "X")]
    pub mpc_p_change: Option<f64>,
    /// Cold-start mean of the inputs, PWM [default: 50].
    #[arg(long, value_name = "PWM")]
    pub mpc_initial_mean: Option<f64>,
    /// Cold-start variance of the inputs, PWM^2 [default: paper 50, tuned 25].
    #[arg(long = "mpc-variance", id = "initial_variance", value_name = "X")]
    pub mpc_variance: Option<f64>,
    /// Largest PWM change per step; 0 = unlimited [default: unlimited].
    #[arg(long, value_name = "PWM")]
    pub mpc_rate_limit: Option<f64>,
    /// How the PWM bounds enter the optimisation [default: paper dual, tuned project].
    #[arg(long = "mpc-bounds", id = "bounds", value_enum, value_name = "KIND")]
    pub mpc_bounds: Option<BoundsArg>,
    /// Step size of the dual update [default: 0.1].
    #[arg(long, value_name = "X")]
    pub mpc_dual_step: Option<f64>,
    /// Keep the covariance between control steps [default: off].
    #[arg(long, value_enum, value_name = "on|off")]
    pub mpc_keep_covariance: Option<Switch>,
    /// Tracked steps before the MPC may take over [default: 4].
    #[arg(long = "mpc-warmup", id = "warmup_steps", value_name = "N")]
    pub mpc_warmup: Option<usize>,
    /// Vibration compensation of the rollouts, with the vibration estimate as the condition
    /// [default: none].
    #[arg(long, visible_alias = "compensation", value_enum)]
    #[serde(alias = "compensation")]
    pub compensation_kind: Option<CompensationArg>,
    /// Forgetting factor of the adaptive compensation, in (0, 1] [default: 0.99].
    #[arg(long, value_name = "X")]
    pub compensation_forgetting: Option<f64>,
    /// Bound on the adaptive correction of the predicted rate, deg/s, > 0; inf for none
    /// [default: 20].
    #[arg(
        long,
        visible_alias = "compensation-max-correction",
        value_name = "DPS"
    )]
    #[serde(alias = "compensation-max-correction")]
    pub compensation_max_correction_dps: Option<f64>,
    /// Relative change of the estimated amplitude or frequency that resets the adaptive
    /// compensation, > 0; inf never resets it [default: 0.1].
    #[arg(long, value_name = "X")]
    pub compensation_reset_tolerance: Option<f64>,
    /// Weight on the squared PWM change while the adaptive compensation is applied [default:
    /// that of --mpc-p-change].
    #[arg(long, value_name = "W")]
    pub compensation_p_change: Option<f64>,
    /// Adaptive compensation: use the PWM feature (a correction of the model's input gain)
    /// [default: on].
    #[arg(
        value_name = "on|off",
        long = "compensation-pwm-feature",
        id = "compensation.features.pwm",
        value_enum
    )]
    pub compensation_pwm_feature: Option<Switch>,
    /// Adaptive compensation: use the base rate and base angle features [default: on].
    #[arg(
        value_name = "on|off",
        long = "compensation-base-features",
        id = "compensation.features.base",
        value_enum
    )]
    pub compensation_base_features: Option<Switch>,
    /// Adaptive compensation: PWM excursion that makes the PWM feature of order one, PWM
    /// [default: 5].
    #[arg(
        long = "compensation-pwm-scale",
        id = "compensation.features.pwm_scale",
        value_name = "PWM"
    )]
    pub compensation_pwm_scale: Option<f64>,
    /// Adaptive compensation: base rate that makes its feature of order one, deg/s [default:
    /// 100].
    #[arg(
        long = "compensation-rate-scale",
        id = "compensation.features.rate_scale",
        value_name = "DPS"
    )]
    pub compensation_rate_scale: Option<f64>,
    /// Adaptive compensation: base angle that makes its feature of order one, deg [default:
    /// 5].
    #[arg(
        long = "compensation-angle-scale",
        id = "compensation.features.angle_scale",
        value_name = "DEG"
    )]
    pub compensation_angle_scale: Option<f64>,
    /// Rollouts draw the paper's compensation from its distributions instead of adding its
    /// mean [default: off].
    #[arg(long, value_enum, value_name = "on|off")]
    pub compensation_sampled: Option<Switch>,
    /// Time budget of one optimisation, ms, in [1e-6, 1000] (1 ns to 1 s); 0 = none. The optimiser stops
    /// between batches with its best mean so far; a step that still ends late is not used
    /// (the guard holds) [default: none].
    #[arg(long = "mpc-deadline", id = "deadline_ms", value_name = "MS")]
    pub mpc_deadline: Option<f64>,
    /// Samples per batch of rollouts [default: 64].
    #[arg(long, value_name = "N")]
    pub mpc_batch_size: Option<usize>,
    /// Batches of rollouts between two deadline checks [default: 1].
    #[arg(long, value_name = "N")]
    pub mpc_batches_per_check: Option<usize>,
    /// Guard: longest hold of the last safe PWM after a bad reading or a failed or late
    /// optimisation before the PID takes over, s, in [0, 1] [default: 0.06].
    #[arg(long = "hold-time", id = "hold_time_s", value_name = "S")]
    pub hold_time: Option<f64>,
    /// Guard: the command while the MPC is held: last (repeat the last command), plan (the
    /// MPC's last usable plan), period (the command of one vibration period before)
    /// [default: period].
    #[arg(long, value_enum, value_name = "KIND")]
    pub hold_command: Option<HoldArg>,
    /// Guard: good readings in a row after a handover before the MPC may act again
    /// [default: 10].
    #[arg(long, value_name = "N")]
    pub return_steps: Option<usize>,
    /// Guard: time constant of the smooth handover to the PID, s, in [0, 10]: the PID starts
    /// at the last vibration period's mean command, its offset to the held command decaying;
    /// 0 = the PID starts at the held command itself [default: 0.1].
    #[arg(long = "handover-blend", id = "handover_blend_s", value_name = "S")]
    pub handover_blend: Option<f64>,
    /// Guard: longest platform-gyro gap bridged with the model's predicted rate, s, in [0, 2];
    /// 0 = off, the angle is held through a gap [default: 1].
    #[arg(long = "platform-bridge", id = "platform_bridge_s", value_name = "S")]
    pub platform_bridge: Option<f64>,
    /// Guard the adaptive compensation: scale it by how much of it the next one-step errors
    /// confirm, and apply it only while a closed-loop trial shows that it lowers the measured
    /// angle [default: on].
    #[arg(long, value_enum, value_name = "on|off")]
    pub compensation_guard: Option<Switch>,
    /// State estimate: correct the gyro-integrated angle by a Kalman filter on the model's
    /// one-step rate errors (offset and calibrated-bias error of the angle) [default: off].
    #[arg(long, value_enum, value_name = "on|off")]
    pub mpc_angle_filter: Option<Switch>,
    /// State estimate: random-walk density of the calibrated gyro bias, deg/s per sqrt(s)
    /// [default: 0].
    #[arg(
        long = "mpc-angle-filter-drift",
        id = "angle_filter.bias_drift_dps_per_sqrt_s",
        value_name = "X"
    )]
    pub mpc_angle_filter_drift: Option<f64>,
    /// State estimate: step of the finite difference for the model's sensitivity to its
    /// angle, deg [default: 0.01].
    #[arg(
        long = "mpc-angle-filter-step",
        id = "angle_filter.sensitivity_step_deg",
        value_name = "DEG"
    )]
    pub mpc_angle_filter_step: Option<f64>,
    /// State estimate: steps over which the variance of the one-step errors is averaged
    /// [default: 200].
    #[arg(
        long = "mpc-angle-filter-window",
        id = "angle_filter.residual_window",
        value_name = "N"
    )]
    pub mpc_angle_filter_window: Option<usize>,
    /// State estimate: one-step errors collected before the first correction [default: 25].
    #[arg(long, value_name = "N")]
    pub mpc_angle_filter_min_residuals: Option<usize>,
    /// State estimate: estimate a slowly moving bias of the model's one-step error beside the
    /// angle offset [default: off].
    #[arg(long, value_enum, value_name = "on|off")]
    pub mpc_angle_filter_model_bias: Option<Switch>,
    /// Run the model on a plant other than the one it was identified on (a robustness study):
    /// the plant check is skipped and one note on stderr names the first differing parameter
    /// [default: off, such a model is refused].
    #[arg(long)]
    #[serde(default)]
    pub allow_plant_mismatch: bool,
}

/// Invokes the macro `$then` with every optional field of [`EmMpcArgs`] (all but
/// `allow_plant_mismatch`); each field's option is its name in kebab case.
macro_rules! em_mpc_fields {
    ($then:ident) => {
        $then!(
            model,
            preset,
            mpc_horizon,
            mpc_iterations,
            mpc_samples,
            mpc_alpha,
            mpc_phi,
            mpc_q,
            mpc_p_level,
            mpc_p_change,
            mpc_initial_mean,
            mpc_variance,
            mpc_rate_limit,
            mpc_bounds,
            mpc_keep_covariance,
            mpc_dual_step,
            mpc_warmup,
            compensation_kind,
            compensation_forgetting,
            compensation_max_correction_dps,
            compensation_reset_tolerance,
            compensation_p_change,
            compensation_pwm_feature,
            compensation_base_features,
            compensation_pwm_scale,
            compensation_rate_scale,
            compensation_angle_scale,
            compensation_sampled,
            mpc_deadline,
            mpc_batch_size,
            mpc_batches_per_check,
            hold_time,
            hold_command,
            return_steps,
            handover_blend,
            platform_bridge,
            compensation_guard,
            mpc_angle_filter,
            mpc_angle_filter_drift,
            mpc_angle_filter_step,
            mpc_angle_filter_window,
            mpc_angle_filter_min_residuals,
            mpc_angle_filter_model_bias
        )
    };
}

impl EmMpcArgs {
    /// Command line over the config section.
    pub fn or(&self, file: &Self) -> Self {
        macro_rules! pick {
            ($($f:ident),*) => { Self {
                $($f: self.$f.clone().or_else(|| file.$f.clone()),)*
                allow_plant_mismatch: self.allow_plant_mismatch || file.allow_plant_mismatch,
            } };
        }
        em_mpc_fields!(pick)
    }

    /// The long name of the first option given (`model`, `mpc-samples`, ...), if any.
    pub fn first_given(&self) -> Option<String> {
        macro_rules! first {
            ($($f:ident),*) => {
                $(if self.$f.is_some() {
                    return Some(stringify!($f).replace('_', "-"));
                })*
            };
        }
        em_mpc_fields!(first);
        self.allow_plant_mismatch
            .then(|| "allow-plant-mismatch".to_owned())
    }

    /// The settings: the preset, then each option given; the PID that runs until the lock
    /// uses `pid`; `seed` seeds the optimiser.
    ///
    /// # Errors
    /// [`CliError::InvalidValue`] naming the option of an invalid setting.
    pub fn settings(&self, pid: PidGains, seed: u64) -> Result<EmMpcSettings, CliError> {
        self.settings_over(EmMpcSettings {
            pid,
            seed,
            ..EmMpcSettings::default()
        })
    }

    /// The settings over `base`: with `--preset` the preset (keeping `base`'s PID gains and
    /// seed), else `base`; then each option given.
    ///
    /// # Errors
    /// [`CliError::InvalidValue`] naming the option of an invalid setting.
    pub fn settings_over(&self, base: EmMpcSettings) -> Result<EmMpcSettings, CliError> {
        let mut s = match self.preset {
            Some(preset) => EmMpcSettings {
                pid: base.pid,
                seed: base.seed,
                ..EmMpcSettings::preset(preset.into())
            },
            None => base,
        };
        // `option => field` of `s` (or of its part `s.part`): the option's value if given;
        // `switch!` the same for on/off options.
        macro_rules! set {
            ($($arg:ident => $($field:ident).+),* $(,)?) => {
                $(if let Some(v) = self.$arg { s.$($field).+ = v; })*
            };
        }
        macro_rules! switch {
            ($($arg:ident => $($field:ident).+),* $(,)?) => {
                $(if let Some(v) = self.$arg { s.$($field).+ = v.is_on(); })*
            };
        }
        set!(
            mpc_horizon => horizon, mpc_iterations => iterations, mpc_samples => samples,
            mpc_alpha => alpha, mpc_phi => phi, mpc_q => q, mpc_p_level => p_level,
            mpc_p_change => p_change, mpc_initial_mean => initial_mean,
            mpc_variance => initial_variance, mpc_dual_step => dual_step,
            mpc_warmup => warmup_steps, mpc_batches_per_check => batches_per_check,
            mpc_batch_size => batch_size,
            hold_time => hold_time_s, return_steps => return_steps,
            handover_blend => handover_blend_s, platform_bridge => platform_bridge_s
        );
        if let Some(ms) = self.mpc_deadline {
            s.deadline_ms = (ms != 0.0).then_some(ms);
        }
        if let Some(rate) = self.mpc_rate_limit {
            s.rate_limit = (rate != 0.0).then_some(rate);
        }
        if let Some(h) = self.hold_command {
            s.hold_command = h.into();
        }
        if let Some(b) = self.mpc_bounds {
            s.bounds = match b {
                BoundsArg::Dual => BoundHandling::Dual,
                BoundsArg::Project => BoundHandling::Project,
            };
        }
        if let Some(kind) = self.compensation_kind {
            s.compensation.kind = kind.into();
        }
        if let Some(w) = self.compensation_p_change {
            s.compensation.p_change = Some(w);
        }
        set!(
            compensation_forgetting => compensation.forgetting,
            compensation_max_correction_dps => compensation.max_correction_dps,
            compensation_reset_tolerance => compensation.reset_tolerance,
            compensation_pwm_scale => compensation.features.pwm_scale,
            compensation_rate_scale => compensation.features.rate_scale,
            compensation_angle_scale => compensation.features.angle_scale,
            mpc_angle_filter_drift => angle_filter.bias_drift_dps_per_sqrt_s,
            mpc_angle_filter_step => angle_filter.sensitivity_step_deg,
            mpc_angle_filter_window => angle_filter.residual_window,
            mpc_angle_filter_min_residuals => angle_filter.min_residuals,
        );
        switch!(
            mpc_keep_covariance => keep_covariance,
            compensation_sampled => compensation.paper_sampled,
            compensation_guard => compensation.guard,
            compensation_pwm_feature => compensation.features.pwm,
            compensation_base_features => compensation.features.base,
            mpc_angle_filter => angle_filter.enabled,
            mpc_angle_filter_model_bias => angle_filter.model_bias,
        );
        s.validate().map_err(em_mpc_error)?;
        Ok(s)
    }

    /// Reads the model of `--model`, checked against `plant`.
    ///
    /// # Errors
    /// [`CliError::Missing`] without `--model`, [`CliError::Identify`] for a bad model.
    pub fn model(&self, plant: &PlantParams) -> Result<PlatformModel, CliError> {
        self.model_with_compensation(plant).map(|(model, _)| model)
    }

    /// Reads the model of `--model`, checked against `plant`, with the paper's compensation
    /// stored beside it (if any).
    ///
    /// # Errors
    /// As [`EmMpcArgs::model`].
    pub fn model_with_compensation(
        &self,
        plant: &PlantParams,
    ) -> Result<(PlatformModel, Option<PaperCompensation>), CliError> {
        let dir = self.model.as_ref().ok_or_else(|| {
            CliError::Missing(
                "--model (or em-mpc.model in the config file) for --controller em-mpc".to_owned(),
            )
        })?;
        let loaded = read_model(
            dir,
            ModelExpectations {
                formulation: None,
                plant: (!self.allow_plant_mismatch).then_some(plant),
            },
        )
        .map_err(|e| match e {
            IdentifyError::PlantMismatch { .. } => CliError::PlantMismatch(e),
            other => other.into(),
        })?;
        if self.allow_plant_mismatch
            && let Some(mismatch) = plant_mismatch(dir, &loaded.record.plant, plant)
        {
            super::note!("note (--allow-plant-mismatch): {mismatch}");
        }
        Ok((loaded.model, loaded.compensation.map(|c| c.paper)))
    }
}

/// A settings error as the option that sets it: `--mpc-<field>` in kebab case (`samples` is
/// `--mpc-samples`), except the few options named apart from their field. A rule of the
/// optimiser over several settings (sampo-core checks what needs several at once, e.g.
/// `ceil(alpha * samples) >= 2`) names the option of its field and of every setting it
/// involves ([`sampo_core::InvalidSetting::involves`]).
pub(crate) fn em_mpc_error(e: EmMpcError) -> CliError {
    let (setting, from_core) = match e {
        EmMpcError::InvalidSetting(setting) => (setting, false),
        EmMpcError::Optimizer(sampo_core::Error::InvalidSetting(setting)) => (setting, true),
        other => return CliError::EmMpc(Box::new(other)),
    };
    let field = |path: &[&'static str]| {
        if from_core {
            em_mpc_field(path)
        } else {
            path.to_vec()
        }
    };
    let mut options = vec![option_for(&field(&setting.path), setting.index)];
    for path in setting.involves.iter() {
        let option = option_for(&field(path), None);
        if !options.contains(&option) {
            options.push(option);
        }
    }
    let keys: Vec<String> = options.iter().map(|o| format!("em-mpc.{o}")).collect();
    let options: Vec<String> = options.iter().map(|o| format!("--{o}")).collect();
    CliError::InvalidValue {
        option: format!(
            "{} (config key{} {})",
            options.join(" with "),
            if keys.len() > 1 { "s" } else { "" },
            keys.join(", ")
        ),
        value: setting.value.to_string(),
        rule: setting.rule.to_owned(),
    }
}

/// The [`EmMpcSettings`] field of a field of the sampo-core settings the EM-MPC builds from
/// them: the optimiser's `optimizer.samples`, `optimizer.iterations`, ... are the EM-MPC's
/// `samples`, `iterations`, ... (the same names one level up); every other field is its own.
fn em_mpc_field(path: &[&'static str]) -> Vec<&'static str> {
    match path {
        ["optimizer", rest @ ..] if !rest.is_empty() => rest.to_vec(),
        other => other.to_vec(),
    }
}

/// The option of an [`EmMpcSettings`] field (`path`, with the element `index` if any), asked
/// of `simulate`'s clap definition (every command that runs the EM-MPC has the same options):
/// the option that declares the field as its id (`--mpc-variance` is id `initial_variance`),
/// else `--mpc-<field>` (`samples` is `--mpc-samples`, `angle_filter.min_residuals` is
/// `--mpc-angle-filter-min-residuals`), else `--<field>` (`compensation.forgetting` is
/// `--compensation-forgetting`), else the last segment (`pid.kp` is `--kp`).
fn option_for(path: &[&'static str], index: Option<usize>) -> String {
    let mut field = path.join(".");
    if let Some(index) = index {
        field.push_str(&format!("[{index}]"));
    }
    let joined = field.replace(['.', '_'], "-");
    let last = path.last().copied().unwrap_or_default();
    let names = [
        format!("mpc-{joined}"),
        joined.clone(),
        last.replace('_', "-"),
    ];
    super::error::declared_or_named("simulate", &field, &names).unwrap_or(joined)
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    use sampo_core::InvalidSetting;

    use super::*;

    /// The help of the horizon and the sample count states the range the settings check
    /// accepts: both ends accepted, one beyond either end refused naming the option.
    #[test]
    fn the_horizon_and_samples_help_states_the_bounds_the_settings_check() {
        type Set = fn(&mut EmMpcArgs, usize);
        let cases: [(&str, &str, usize, usize, Set); 2] = [
            ("mpc_horizon", "--mpc-horizon", 1, MAX_HORIZON, |a, n| {
                a.mpc_horizon = Some(n)
            }),
            ("mpc_samples", "--mpc-samples", 2, MAX_SAMPLES, |a, n| {
                a.mpc_samples = Some(n)
            }),
        ];
        for (id, option, lo, hi, set) in cases {
            let help = crate::cli::identify::tests::help_of("simulate", id);
            assert!(help.contains(&format!("in {lo}..={hi}")), "{id}: {help}");
            let settings = |n| {
                let mut args = EmMpcArgs::default();
                set(&mut args, n);
                args.settings(PidGains::default(), 1)
            };
            assert!(settings(lo).is_ok() && settings(hi).is_ok(), "{id}");
            for n in [lo - 1, hi + 1] {
                let err = settings(n).unwrap_err().to_string();
                assert!(err.contains(option), "{id} = {n}: {err}");
            }
        }
    }

    /// Each option of a nested part (compensation, angle filter) and each switch lands in its
    /// field.
    #[test]
    fn nested_and_switch_options_set_their_fields() {
        let args = EmMpcArgs {
            mpc_keep_covariance: Some(Switch::On),
            compensation_kind: Some(CompensationArg::Adaptive),
            compensation_forgetting: Some(0.95),
            compensation_max_correction_dps: Some(7.0),
            compensation_reset_tolerance: Some(0.3),
            compensation_p_change: Some(0.004),
            compensation_sampled: Some(Switch::On),
            compensation_guard: Some(Switch::Off),
            compensation_pwm_feature: Some(Switch::Off),
            compensation_base_features: Some(Switch::Off),
            compensation_pwm_scale: Some(4.0),
            compensation_rate_scale: Some(90.0),
            compensation_angle_scale: Some(6.0),
            mpc_angle_filter: Some(Switch::On),
            mpc_angle_filter_drift: Some(0.002),
            mpc_angle_filter_step: Some(0.05),
            mpc_angle_filter_window: Some(77),
            mpc_angle_filter_min_residuals: Some(33),
            mpc_angle_filter_model_bias: Some(Switch::On),
            ..EmMpcArgs::default()
        };
        let s = args.settings(PidGains::default(), 1).unwrap();
        assert!(s.keep_covariance);
        let c = &s.compensation;
        assert_eq!(c.kind, CompensationArg::Adaptive.into());
        assert_eq!(
            (c.forgetting, c.max_correction_dps, c.reset_tolerance),
            (0.95, 7.0, 0.3)
        );
        assert!(c.paper_sampled && !c.guard);
        assert_eq!(c.p_change, Some(0.004));
        let features = &c.features;
        assert!(!features.pwm && !features.base);
        assert_eq!(
            (
                features.pwm_scale,
                features.rate_scale,
                features.angle_scale
            ),
            (4.0, 90.0, 6.0)
        );
        let f = &s.angle_filter;
        assert!(f.enabled && f.model_bias);
        assert_eq!(
            (f.bias_drift_dps_per_sqrt_s, f.sensitivity_step_deg),
            (0.002, 0.05)
        );
        assert_eq!((f.residual_window, f.min_residuals), (77, 33));
    }

    /// An optimiser rule over several settings names the option of each setting it involves,
    /// from the error's fields (sampo-core's `optimizer.*` are the EM-MPC's own fields), and
    /// not the settings its text happens to mention.
    #[test]
    fn an_optimiser_rule_names_the_options_of_the_settings_it_involves() {
        let option = |setting: InvalidSetting| match em_mpc_error(EmMpcError::Optimizer(
            sampo_core::Error::InvalidSetting(setting),
        )) {
            CliError::InvalidValue { option, .. } => option,
            other => panic!("{other:?}"),
        };
        let setting = InvalidSetting::new("alpha", 0.4, "must suit the sample count")
            .involving("samples")
            .involving("batch_size")
            .involved_within("optimizer");
        assert_eq!(
            option(setting),
            "--mpc-alpha with --mpc-samples with --mpc-batch-size (config keys \
             em-mpc.mpc-alpha, em-mpc.mpc-samples, em-mpc.mpc-batch-size)"
        );
        let words_only = InvalidSetting::new("phi", 1.0, "see samples and iterations");
        assert_eq!(option(words_only), "--mpc-phi (config key em-mpc.mpc-phi)");
        // The real rule, as the EM-MPC's optimiser reports it: tests/inertial_platform/cli
        // (`an_optimiser_rule_over_two_settings_names_both_options`).
    }

    /// Every setting `validate` can name maps to an option `simulate` has.
    #[test]
    fn every_invalid_setting_names_an_existing_option() {
        type Change = fn(&mut EmMpcSettings);
        let changes: [Change; 34] = [
            |s| s.angle_filter.bias_drift_dps_per_sqrt_s = -1.0,
            |s| s.angle_filter.sensitivity_step_deg = 0.0,
            |s| s.angle_filter.residual_window = 0,
            |s| s.angle_filter.min_residuals = 0,
            |s| s.batch_size = 0,
            |s| s.deadline_ms = Some(-1.0),
            |s| s.batches_per_check = 0,
            |s| s.hold_time_s = 5.0,
            |s| s.return_steps = 0,
            |s| s.handover_blend_s = 11.0,
            |s| s.platform_bridge_s = -1.0,
            |s| s.horizon = 0,
            |s| s.iterations = 0,
            |s| s.samples = 1,
            |s| s.alpha = 2.0,
            |s| s.phi = -1.0,
            |s| s.q = -1.0,
            |s| s.p_level = f64::NAN,
            |s| s.p_change = -1.0,
            |s| s.dual_step = -1.0,
            |s| s.initial_mean = 30.0,
            |s| s.initial_variance = 0.0,
            |s| s.rate_limit = Some(-1.0),
            |s| s.warmup_steps = 0,
            |s| s.pid.kp = -1.0,
            |s| s.pid.ki = -1.0,
            |s| s.pid.kd = f64::INFINITY,
            |s| s.compensation.forgetting = 2.0,
            |s| s.compensation.max_correction_dps = 0.0,
            |s| s.compensation.reset_tolerance = f64::NAN,
            |s| s.compensation.p_change = Some(-1.0),
            |s| s.compensation.features.pwm_scale = 0.0,
            |s| s.compensation.features.rate_scale = f64::NAN,
            |s| s.compensation.features.angle_scale = -1.0,
        ];
        let cli = super::super::args::Cli::command();
        let simulate = cli.find_subcommand("simulate").unwrap();
        for change in changes {
            let mut settings = EmMpcSettings::default();
            change(&mut settings);
            let Err(EmMpcError::InvalidSetting(e)) = settings.validate() else {
                panic!("{settings:?} passed");
            };
            let option = option_for(&e.path, e.index);
            assert!(
                simulate
                    .get_arguments()
                    .any(|a| a.get_long() == Some(option.as_str())),
                "{} -> --{option}",
                e.field()
            );
        }
    }

    /// The guard's hold command: the config key `hold-command` (beside `hold-time`) and the
    /// option land in the field; the default is the period hold; an unknown kind is an error
    /// naming the line and the value.
    #[test]
    fn the_hold_command_is_read_from_the_config_and_the_option() {
        use super::super::config::ConfigFile;
        let pid = PidGains::default();
        let default = EmMpcArgs::default().settings(pid, 0).unwrap();
        assert_eq!(default.hold_command, HoldCommand::Period);
        let config =
            ConfigFile::parse("[em-mpc]\nhold-time = 0.04\nhold-command = \"plan\"\n").unwrap();
        let s = config.em_mpc.settings(pid, 0).unwrap();
        assert_eq!((s.hold_command, s.hold_time_s), (HoldCommand::Plan, 0.04));
        let args = EmMpcArgs {
            hold_command: Some(HoldArg::Last),
            ..EmMpcArgs::default()
        };
        let s = args.or(&config.em_mpc).settings(pid, 0).unwrap();
        assert_eq!(s.hold_command, HoldCommand::Last);
        let Err(e) = ConfigFile::parse("[em-mpc]\nhold-command = \"replay\"\n") else {
            panic!("an unknown hold command was accepted");
        };
        let text = e.to_string();
        assert!(text.contains("line 2") && text.contains("replay"), "{text}");
    }
}
