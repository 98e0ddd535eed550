//! Physical parameters of the simulated platform and its gyros.

use crate::error::{Result, check};

use super::CONTROL_STEP_S;

/// Physical parameters of the simulated single-axis platform (SI units unless noted).
///
/// The defaults are the reference model of `docs/plant.md`; the symbol used there is given in
/// each field's doc. Change fields to build harder or easier plants, then let
/// [`Simulator::new`](super::Simulator::new) (which calls [`PlantParams::validate`]) check them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantParams {
    /// `J`: platform + payload inertia, kg m^2. Default 1.5e-3.
    pub inertia: f64,
    /// `Tc`: LuGre Coulomb friction level, N m. Default 0.010.
    pub coulomb_torque: f64,
    /// `Tstat`: LuGre static friction level, N m. Default 0.013.
    pub static_torque: f64,
    /// `ws`: Stribeck velocity, rad/s. Default 0.02.
    pub stribeck_velocity: f64,
    /// `sig0`: bristle stiffness, N m/rad. Default 150.
    pub bristle_stiffness: f64,
    /// `sig1`: bristle damping, N m s/rad. Default 0.2.
    pub bristle_damping: f64,
    /// `sig2`: viscous friction, N m s/rad. Default 5e-4.
    pub viscous_friction: f64,
    /// `kc`: cable stiffness, N m/rad. Default 0.10.
    pub cable_stiffness: f64,
    /// `alc`: cubic stiffening of the cable, rad^-2. Default 20.
    pub cable_stiffening: f64,
    /// `cc`: cable damping, N m s/rad. Default 1e-3.
    pub cable_damping: f64,
    /// `mrx`: mass times horizontal centre-of-mass offset, kg m. Default 5e-5.
    pub mass_offset_horizontal: f64,
    /// `mrv`: mass times centre-of-mass offset below the pivot, kg m. Default 5e-3.
    pub mass_offset_below: f64,
    /// `d`: horizontal pivot position relative to the vibration table axis, m. Default 0.
    pub pivot_d: f64,
    /// `h`: vertical pivot position relative to the vibration table axis, m. Default 0.10.
    pub pivot_h: f64,
    /// `R`: motor winding resistance, ohm. Default 5.
    pub resistance: f64,
    /// `L`: motor winding inductance, H. Default 2e-3.
    pub inductance: f64,
    /// `Kt` (= `Ke`): motor torque and back-EMF constant, N m/A. Default 0.10.
    pub torque_constant: f64,
    /// `Vbus`: driver bus voltage, V. Default 24.
    pub bus_voltage: f64,
    /// `udb`: driver deadband, PWM units around 50. Default 0.2.
    pub deadband_pwm: f64,
    /// `Vdt`: driver dead-time voltage loss, V. Default 0.3.
    pub dead_time_voltage: f64,
    /// `Imax`: current limit, A. Default 2.
    pub current_limit: f64,
    /// `Tcog`: cogging torque amplitude, N m. Default 1.5e-3.
    pub cogging_torque: f64,
    /// `Ncog`: cogging periods per revolution. Default 84.
    pub cogging_periods: f64,
    /// `tio`: command latency, s (the new command acts from `t_k + tio`). Default 4e-3.
    pub command_latency_s: f64,
    /// `motor_on`: whether the driver is enabled; when `false` the motor current is 0.
    /// Default `true`.
    pub motor_on: bool,
    /// The two gyros. Default [`GyroParams::default`].
    pub gyro: GyroParams,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            inertia: 1.5e-3,
            coulomb_torque: 0.010,
            static_torque: 0.013,
            stribeck_velocity: 0.02,
            bristle_stiffness: 150.0,
            bristle_damping: 0.2,
            viscous_friction: 5e-4,
            cable_stiffness: 0.10,
            cable_stiffening: 20.0,
            cable_damping: 1e-3,
            mass_offset_horizontal: 5e-5,
            mass_offset_below: 5e-3,
            pivot_d: 0.0,
            pivot_h: 0.10,
            resistance: 5.0,
            inductance: 2e-3,
            torque_constant: 0.10,
            bus_voltage: 24.0,
            deadband_pwm: 0.2,
            dead_time_voltage: 0.3,
            current_limit: 2.0,
            cogging_torque: 1.5e-3,
            cogging_periods: 84.0,
            command_latency_s: 4e-3,
            motor_on: true,
            gyro: GyroParams::default(),
        }
    }
}

impl PlantParams {
    /// Checks every rule of the reference model; the error names the first violated field.
    ///
    /// Rules: every value finite; `inertia`, `stribeck_velocity`, `bristle_stiffness`,
    /// `resistance`, `inductance`, `torque_constant`, `bus_voltage`, `current_limit` > 0;
    /// `coulomb_torque` > 0 and `static_torque` >= `coulomb_torque`; `bristle_damping`,
    /// `viscous_friction`, `cable_stiffness`, `cable_stiffening`, `cable_damping`,
    /// `deadband_pwm`, `dead_time_voltage`, `cogging_torque`, `cogging_periods`,
    /// `command_latency_s` >= 0; `command_latency_s` < the control step (0.02 s);
    /// `deadband_pwm` < 10; and [`GyroParams::validate`].
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        for (field, value) in [
            ("mass_offset_horizontal", self.mass_offset_horizontal),
            ("mass_offset_below", self.mass_offset_below),
            ("pivot_d", self.pivot_d),
            ("pivot_h", self.pivot_h),
        ] {
            check::finite(field, value)?;
        }
        for (field, value) in [
            ("inertia", self.inertia),
            ("stribeck_velocity", self.stribeck_velocity),
            ("bristle_stiffness", self.bristle_stiffness),
            ("resistance", self.resistance),
            ("inductance", self.inductance),
            ("torque_constant", self.torque_constant),
            ("bus_voltage", self.bus_voltage),
            ("current_limit", self.current_limit),
            ("coulomb_torque", self.coulomb_torque),
        ] {
            check::positive(field, value)?;
        }
        check::finite("static_torque", self.static_torque)?;
        check::require(
            self.static_torque >= self.coulomb_torque,
            "static_torque",
            self.static_torque,
            "must be >= coulomb_torque",
        )?;
        for (field, value) in [
            ("bristle_damping", self.bristle_damping),
            ("viscous_friction", self.viscous_friction),
            ("cable_stiffness", self.cable_stiffness),
            ("cable_stiffening", self.cable_stiffening),
            ("cable_damping", self.cable_damping),
            ("deadband_pwm", self.deadband_pwm),
            ("dead_time_voltage", self.dead_time_voltage),
            ("cogging_torque", self.cogging_torque),
            ("cogging_periods", self.cogging_periods),
            ("command_latency_s", self.command_latency_s),
        ] {
            check::non_negative(field, value)?;
        }
        check::below(
            "command_latency_s",
            self.command_latency_s,
            CONTROL_STEP_S,
            "must be < the control step (0.02 s)",
        )?;
        check::below("deadband_pwm", self.deadband_pwm, 10.0, "must be < 10")?;
        self.gyro.validate()
    }
}

/// Error model and signal chain of the two rate gyros (both use the same parameters, with
/// independent random errors).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GyroParams {
    /// Cut-off of the 2nd-order Butterworth low-pass, Hz (sampling at 1 kHz). Default 42.
    pub cutoff_hz: f64,
    /// White-noise density, deg/s/sqrt(Hz); the per-sample standard deviation is this times
    /// sqrt(1000). Default 0.005.
    pub noise_density: f64,
    /// Standard deviation of the turn-on bias, deg/s. Default 0.1.
    pub bias_sd: f64,
    /// Standard deviation of the scale-factor error (dimensionless). Default 0.01.
    pub scale_factor_sd: f64,
    /// Stationary standard deviation of the Gauss-Markov bias drift, deg/s. Default 0.005.
    pub drift_sd: f64,
    /// Correlation time of the Gauss-Markov bias drift, s. Default 100.
    pub drift_tau_s: f64,
    /// Quantisation step of the output, deg/s. Default 1/65.5.
    pub quantum: f64,
    /// Output range: readings are clipped to +-this, deg/s. Default 500.
    pub range: f64,
}

impl Default for GyroParams {
    fn default() -> Self {
        Self {
            cutoff_hz: 42.0,
            noise_density: 0.005,
            bias_sd: 0.1,
            scale_factor_sd: 0.01,
            drift_sd: 0.005,
            drift_tau_s: 100.0,
            quantum: 1.0 / 65.5,
            range: 500.0,
        }
    }
}

impl GyroParams {
    /// Checks the gyro parameters: all finite; `cutoff_hz` in (0, 500) (below the Nyquist
    /// frequency of the 1 kHz sampling); `drift_tau_s`, `quantum`, `range` > 0; the standard
    /// deviations and the noise density >= 0.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming the field.
    pub fn validate(&self) -> Result<()> {
        check::positive("gyro.cutoff_hz", self.cutoff_hz)?;
        check::below(
            "gyro.cutoff_hz",
            self.cutoff_hz,
            500.0,
            "must be < 500 Hz (Nyquist of the 1 kHz sampling)",
        )?;
        for (field, value) in [
            ("gyro.noise_density", self.noise_density),
            ("gyro.bias_sd", self.bias_sd),
            ("gyro.scale_factor_sd", self.scale_factor_sd),
            ("gyro.drift_sd", self.drift_sd),
        ] {
            check::non_negative(field, value)?;
        }
        for (field, value) in [
            ("gyro.drift_tau_s", self.drift_tau_s),
            ("gyro.quantum", self.quantum),
            ("gyro.range", self.range),
        ] {
            check::positive(field, value)?;
        }
        Ok(())
    }
}
