//! Which controller an experiment runs, as data (so it can live in a config file or a
//! dataset's metadata).

use serde::{Deserialize, Serialize};

use crate::control::{Controller, Hold, Pid, PidGains};
use crate::error::Result;
use crate::plant::PWM_NEUTRAL;

/// The controllers the experiments can run. New controllers (e.g. the sampling-based MPC) are
/// added as variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum ControllerKind {
    /// The PID baseline ([`Pid`]).
    Pid,
    /// A constant command ([`Hold`]); 50 is the open-loop baseline.
    Hold,
    /// The EM-MPC on a learned model (built from a model directory by the command, not from
    /// this spec: see `control::EmMpc`).
    EmMpc,
}

impl ControllerKind {
    /// The name used in reports and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Pid => "pid",
            Self::Hold => "hold",
            Self::EmMpc => "em-mpc",
        }
    }
}

/// A controller and its settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Which controller. Default [`ControllerKind::Pid`].
    pub kind: ControllerKind,
    /// PID gains (used by `pid`). Default [`PidGains::default`] = (0.5, 1.0, 0.18).
    pub gains: PidGains,
    /// The held command (used by `hold`). Default 50.
    pub hold_pwm: f64,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        Self {
            kind: ControllerKind::Pid,
            gains: PidGains::default(),
            hold_pwm: PWM_NEUTRAL,
        }
    }
}

impl ControllerSpec {
    /// The default PID with `gains`.
    pub fn pid(gains: PidGains) -> Self {
        Self {
            kind: ControllerKind::Pid,
            gains,
            ..Self::default()
        }
    }

    /// A constant command `pwm`.
    pub fn hold(pwm: f64) -> Self {
        Self {
            kind: ControllerKind::Hold,
            hold_pwm: pwm,
            ..Self::default()
        }
    }

    /// Checks the settings the chosen controller uses.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`](crate::Error::InvalidSetting) naming `gains.*` or `pwm`.
    pub fn validate(&self) -> Result<()> {
        if self.kind == ControllerKind::EmMpc {
            return self.gains.validate();
        }
        self.build().map(|_| ())
    }

    /// Builds the controller.
    ///
    /// # Errors
    /// As [`ControllerSpec::validate`].
    pub fn build(&self) -> Result<Box<dyn Controller + Send>> {
        Ok(match self.kind {
            ControllerKind::Pid => Box::new(Pid::with_gains(self.gains)?),
            ControllerKind::Hold => Box::new(Hold::new(self.hold_pwm)?),
            ControllerKind::EmMpc => {
                return Err(sampo_core::InvalidSetting::new(
                    "controller",
                    "em-mpc",
                    "em-mpc is built from a model directory (control::EmMpc::new)",
                )
                .into());
            }
        })
    }
}
