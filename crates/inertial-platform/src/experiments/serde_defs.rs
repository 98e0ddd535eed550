//! Serde mirrors of the plant and controller settings, so experiment settings and dataset
//! metadata can be written and read back (TOML config, JSON metadata) without the core types
//! depending on serde. Every mirror rejects unknown keys; missing keys take the type's default.

use serde::{Deserialize, Serialize};

use crate::control::PidGains;
use crate::plant::{GyroParams, NoiseSettings, PlantParams};

/// Declares a serde mirror of a settings struct with public fields: unknown keys are errors,
/// missing keys take the values of the struct's `Default`.
macro_rules! mirror {
    ($(#[$doc:meta])* $remote:literal, $remote_ty:ty, $def:ident {
        $($(#[serde(with = $with:literal)])? $field:ident: $ty:ty,)*
    }) => {
        $(#[$doc])*
        #[derive(Serialize, Deserialize)]
        #[serde(remote = $remote, deny_unknown_fields, default)]
        pub(crate) struct $def {
            $($(#[serde(with = $with)])? $field: $ty,)*
        }

        impl Default for $def {
            fn default() -> Self {
                let d = <$remote_ty>::default();
                Self { $($field: d.$field,)* }
            }
        }
    };
}

mirror! {
    /// Mirror of [`PlantParams`] (same field names).
    "PlantParams", PlantParams, PlantParamsDef {
        inertia: f64,
        coulomb_torque: f64,
        static_torque: f64,
        stribeck_velocity: f64,
        bristle_stiffness: f64,
        bristle_damping: f64,
        viscous_friction: f64,
        cable_stiffness: f64,
        cable_stiffening: f64,
        cable_damping: f64,
        mass_offset_horizontal: f64,
        mass_offset_below: f64,
        pivot_d: f64,
        pivot_h: f64,
        resistance: f64,
        inductance: f64,
        torque_constant: f64,
        bus_voltage: f64,
        deadband_pwm: f64,
        dead_time_voltage: f64,
        current_limit: f64,
        cogging_torque: f64,
        cogging_periods: f64,
        command_latency_s: f64,
        motor_on: bool,
        #[serde(with = "GyroParamsDef")]
        gyro: GyroParams,
    }
}

mirror! {
    /// Mirror of [`GyroParams`].
    "GyroParams", GyroParams, GyroParamsDef {
        cutoff_hz: f64,
        noise_density: f64,
        bias_sd: f64,
        scale_factor_sd: f64,
        drift_sd: f64,
        drift_tau_s: f64,
        quantum: f64,
        range: f64,
    }
}

mirror! {
    /// Mirror of [`NoiseSettings`].
    "NoiseSettings", NoiseSettings, NoiseSettingsDef {
        white_noise: bool,
        sensor_errors: bool,
    }
}

mirror! {
    /// Mirror of [`PidGains`].
    "PidGains", PidGains, PidGainsDef {
        kp: f64,
        ki: f64,
        kd: f64,
    }
}

/// `Option<PidGains>` through [`PidGainsDef`].
pub(crate) mod option_pid_gains {
    use super::{PidGains, PidGainsDef};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    struct Wrap(#[serde(with = "PidGainsDef")] PidGains);

    pub(crate) fn serialize<S: Serializer>(
        value: &Option<PidGains>,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        value.map(Wrap).serialize(serializer)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<Option<PidGains>, D::Error> {
        Ok(Option::<Wrap>::deserialize(deserializer)?.map(|w| w.0))
    }
}
