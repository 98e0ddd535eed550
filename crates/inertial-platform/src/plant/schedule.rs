//! Scripted parameter changes during a run: a [`PlantSchedule`] of [`ParameterChange`]s and
//! the [`ScheduledSimulator`] that applies them (e.g. friction +50 % at half the run, the
//! generalisation experiment of `experiments::generalisation`).
//!
//! Each change holds from its time on and scales the run's base parameters (changes do not
//! compound). In a config file, `[[plant-schedule]]` tables:
//!
//! ```toml
//! [[plant-schedule]]
//! at-s = 7.0
//! friction-scale = 1.5
//! ```
//!
//! ```
//! use inertial_platform::plant::{
//!     NoiseSettings, ParameterChange, Plant, PlantParams, PlantSchedule, ScheduledSimulator,
//!     Simulator, VibrationCondition,
//! };
//!
//! let schedule = PlantSchedule::friction_step(0.1, 1.5);
//! let sim = Simulator::new(PlantParams::default(), VibrationCondition::new(8.0, 4.8),
//!     NoiseSettings::OFF, 1)?;
//! let mut plant = ScheduledSimulator::new(sim, schedule)?;
//! for _ in 0..10 {
//!     plant.step(50.0)?;
//! }
//! assert_eq!(plant.simulator().params().coulomb_torque, 1.5 * 0.010);
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use serde::{Deserialize, Serialize};

use super::params::PlantParams;
use super::simulator::Simulator;
use super::{CONTROL_STEP_S, GyroReadings, Plant, PlantTruth, ReadingLimits};
use crate::error::{Result, check};

/// One scripted change: from `at_s` on, the friction parameters are the base ones times
/// `friction_scale`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct ParameterChange {
    /// Time from which the change holds, s (finite, `>= 0`); applied before the first control
    /// step starting at or after it.
    pub at_s: f64,
    /// Factor on every friction parameter of the base plant: Coulomb and static levels,
    /// viscous friction and bristle damping (finite, `> 0`; 1.5 = friction +50 %).
    #[serde(default = "one")]
    pub friction_scale: f64,
}

fn one() -> f64 {
    1.0
}

impl ParameterChange {
    /// `base` with this change applied.
    pub fn apply(&self, base: &PlantParams) -> PlantParams {
        let s = self.friction_scale;
        PlantParams {
            coulomb_torque: s * base.coulomb_torque,
            static_torque: s * base.static_torque,
            viscous_friction: s * base.viscous_friction,
            bristle_damping: s * base.bristle_damping,
            ..*base
        }
    }
}

/// Scripted changes in time order (empty: the plant stays as built).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PlantSchedule {
    /// The changes, strictly increasing in `at_s`.
    pub changes: Vec<ParameterChange>,
}

impl PlantSchedule {
    /// No change.
    pub fn none() -> Self {
        Self::default()
    }

    /// Friction times `scale` from `at_s` on.
    pub fn friction_step(at_s: f64, scale: f64) -> Self {
        Self {
            changes: vec![ParameterChange {
                at_s,
                friction_scale: scale,
            }],
        }
    }

    /// Whether there is no change.
    pub fn is_empty(&self) -> bool {
        self.changes.is_empty()
    }

    /// Checks every change, their order, and that each gives valid parameters from `base`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming
    /// `plant_schedule.at_s` / `plant_schedule.friction_scale` or the plant field a change
    /// makes invalid.
    pub fn validate(&self, base: &PlantParams) -> Result<()> {
        let mut last = f64::NEG_INFINITY;
        for change in &self.changes {
            check::non_negative("plant_schedule.at_s", change.at_s)?;
            check::require(
                change.at_s > last,
                "plant_schedule.at_s",
                change.at_s,
                "changes must be in strictly increasing time order",
            )?;
            check::positive("plant_schedule.friction_scale", change.friction_scale)?;
            change.apply(base).validate()?;
            last = change.at_s;
        }
        Ok(())
    }
}

/// A [`Simulator`] whose parameters follow a [`PlantSchedule`]; [`Plant::reset`] returns to
/// the base parameters.
#[derive(Debug, Clone)]
pub struct ScheduledSimulator {
    sim: Simulator,
    base: PlantParams,
    schedule: PlantSchedule,
    /// Changes applied so far.
    applied: usize,
}

impl ScheduledSimulator {
    /// `sim` (at its start) with `schedule` on its parameters.
    ///
    /// # Errors
    /// From [`PlantSchedule::validate`].
    pub fn new(sim: Simulator, schedule: PlantSchedule) -> Result<Self> {
        let base = *sim.params();
        schedule.validate(&base)?;
        Ok(Self {
            sim,
            base,
            schedule,
            applied: 0,
        })
    }

    /// The simulator (its parameters are the ones in effect).
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// The schedule.
    pub fn schedule(&self) -> &PlantSchedule {
        &self.schedule
    }

    /// The base parameters.
    pub fn base_params(&self) -> &PlantParams {
        &self.base
    }
}

impl Plant for ScheduledSimulator {
    fn step(&mut self, pwm: f64) -> Result<GyroReadings> {
        // Half a step of tolerance: a change at 7 s applies from step 350 despite rounding.
        let t = self.sim.time_s() + 0.5 * CONTROL_STEP_S;
        while let Some(change) = self.schedule.changes.get(self.applied)
            && change.at_s <= t
        {
            self.sim.set_mechanics(change.apply(&self.base))?;
            self.applied += 1;
        }
        self.sim.step(pwm)
    }

    fn steps_taken(&self) -> usize {
        self.sim.steps_taken()
    }

    fn reset(&mut self, seed: u64) {
        // The base parameters were valid when the simulator was built.
        let _ = self.sim.set_mechanics(self.base);
        self.applied = 0;
        self.sim.reset(seed);
    }

    fn truth(&self) -> Option<PlantTruth<'_>> {
        self.sim.truth()
    }

    fn reading_limits(&self) -> Option<ReadingLimits> {
        self.sim.reading_limits()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{NoiseSettings, VibrationCondition};

    fn sim() -> Simulator {
        let c = VibrationCondition::new(8.0, 4.8).with_phase(0.0);
        Simulator::new(PlantParams::default(), c, NoiseSettings::OFF, 1).unwrap()
    }

    #[test]
    fn the_change_applies_at_its_time_and_reset_restores_the_base() {
        let mut plant =
            ScheduledSimulator::new(sim(), PlantSchedule::friction_step(0.2, 1.5)).unwrap();
        let mut plain = sim();
        for k in 0..20 {
            let (a, b) = (plant.step(52.0).unwrap(), plain.step(52.0).unwrap());
            // Identical before the change (step 10 starts at 0.2 s), different after.
            if k < 10 {
                assert_eq!(a, b, "step {k}");
            }
        }
        assert_eq!(plant.simulator().params().static_torque, 1.5 * 0.013);
        assert_ne!(
            plant.truth().unwrap().theta_deg,
            plain.truth().unwrap().theta_deg
        );
        plant.reset(1);
        assert_eq!(plant.simulator().params(), &PlantParams::default());
    }

    #[test]
    fn invalid_schedules_name_their_field() {
        let bad = |schedule: PlantSchedule, field: &str| {
            let err = ScheduledSimulator::new(sim(), schedule).unwrap_err();
            assert!(err.to_string().contains(field), "{err}");
        };
        bad(
            PlantSchedule::friction_step(-1.0, 1.5),
            "plant_schedule.at_s",
        );
        bad(
            PlantSchedule::friction_step(f64::NAN, 1.5),
            "plant_schedule.at_s",
        );
        bad(
            PlantSchedule::friction_step(1.0, 0.0),
            "plant_schedule.friction_scale",
        );
        bad(
            PlantSchedule::friction_step(1.0, f64::INFINITY),
            "plant_schedule.friction_scale",
        );
        let twice = PlantSchedule {
            changes: vec![
                ParameterChange {
                    at_s: 2.0,
                    friction_scale: 1.2,
                },
                ParameterChange {
                    at_s: 2.0,
                    friction_scale: 1.5,
                },
            ],
        };
        bad(twice, "plant_schedule.at_s");
    }

    #[test]
    fn the_gyros_cannot_change_during_a_run() {
        let mut s = sim();
        let mut p = PlantParams::default();
        p.gyro.cutoff_hz = 30.0;
        assert!(s.set_mechanics(p).unwrap_err().to_string().contains("gyro"));
        assert_eq!(s.params(), &PlantParams::default());
    }
}
