//! Helpers shared by the test modules.

use inertial_platform::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

/// The seed used where a test needs one fixed seed.
pub const SEED: u64 = 20_241_129;

/// A simulator with default parameters.
pub fn simulator(amplitude: f64, frequency: f64, noise: NoiseSettings, seed: u64) -> Simulator {
    Simulator::new(
        PlantParams::default(),
        VibrationCondition::new(amplitude, frequency),
        noise,
        seed,
    )
    .expect("valid settings")
}

/// Readings turned into measurements one step at a time, as `run_closed_loop` does, for
/// calling a controller directly.
pub struct Feed {
    pipeline: inertial_platform::control::MeasurementPipeline,
    k: usize,
}

impl Feed {
    /// A feed computing what `controller` needs, with the default settings.
    pub fn for_controller(controller: &impl inertial_platform::control::Controller) -> Self {
        let pipeline = inertial_platform::control::MeasurementPipeline::new(
            Default::default(),
            controller.needs(),
        )
        .expect("default settings are valid");
        Self { pipeline, k: 0 }
    }

    /// The measurement for the next step from `readings`.
    pub fn next(
        &mut self,
        readings: inertial_platform::plant::GyroReadings,
    ) -> &inertial_platform::control::Measurement {
        self.k += 1;
        self.pipeline.update(readings, self.k)
    }

    /// The platform angle of the latest measurement, deg (0 while calibrating).
    pub fn angle_deg(&self) -> f64 {
        match self.pipeline.measurement().platform {
            inertial_platform::estimate::GyroEstimate::Tracking { angle_deg, .. } => angle_deg,
            inertial_platform::estimate::GyroEstimate::Calibrating => 0.0,
        }
    }
}
