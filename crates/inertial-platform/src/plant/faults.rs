//! Sensor fault injection: a [`FaultSchedule`] of [`SensorFault`]s, each on one gyro over a
//! time span, applied to any [`Plant`] by the [`FaultyGyros`] wrapper.
//!
//! A fault changes what the gyro reports, never the platform: NaN, an infinity, a reading
//! stuck at its last value, spikes, a dropout (no new sample: the reading repeats and the
//! plant says so through [`Plant::sample_freshness`]), a bias step, an added delay; any of them
//! intermittent (on and off periods within its span). The relative channel `y_b` is the base
//! gyro minus the platform gyro, so a platform fault shows in `y_b` too, as on a rig that
//! derives it. In a config file, `[[faults]]` tables:
//!
//! ```toml
//! [[faults]]
//! kind = "spike"
//! gyro = "platform"
//! start-s = 20.0
//! end-s = 22.0
//! magnitude-dps = 400.0
//! probability = 0.2
//! seed = 7
//! ```
//!
//! ```
//! use inertial_platform::plant::{
//!     FaultKind, FaultSchedule, FaultyGyros, Gyro, NoiseSettings, Plant, PlantParams,
//!     SensorFault, Simulator, VibrationCondition,
//! };
//!
//! let sim = Simulator::new(PlantParams::default(), VibrationCondition::new(8.0, 4.8),
//!     NoiseSettings::OFF, 1)?;
//! let fault = SensorFault::new(FaultKind::Nan, Gyro::Platform, 0.1, 0.2);
//! let mut plant = FaultyGyros::new(sim, FaultSchedule { faults: vec![fault] })?;
//! let readings: Vec<_> = (0..10).map(|_| plant.step(50.0)).collect::<Result<_, _>>()?;
//! // The readings at the ends of steps 4..8 (t = 0.1 .. 0.18 s) are NaN.
//! assert!(readings[3].y_p.is_finite() && readings[4].y_p.is_nan() && readings[8].y_p.is_nan());
//! assert!(readings[9].y_p.is_finite());
//! # Ok::<(), inertial_platform::Error>(())
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sampo_core::setting::{InvalidSetting, check};
use serde::{Deserialize, Serialize};

use super::{
    CONTROL_STEP_S, Gyro, GyroReadings, Plant, PlantTruth, ReadingLimits, SampleFreshness,
};
use crate::error::Result;

/// Longest added delay, control steps (10 s): bounds the wrapper's history buffer.
pub const MAX_DELAY_STEPS: usize = 500;

/// What a [`SensorFault`] does to its gyro's reading while it is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// The reading is NaN.
    Nan,
    /// The reading is `+inf`.
    Inf,
    /// The reading is `-inf`.
    NegInf,
    /// The reading stays at the gyro's last reading before the fault came on.
    Stuck,
    /// On each step, with `probability`, `magnitude_dps` is added with a random sign.
    Spike,
    /// No new sample: the reading repeats the last one and the plant reports it missing.
    Dropout,
    /// `magnitude_dps` is added to the reading.
    BiasStep,
    /// The reading is the one `delay_steps` steps older.
    Delay,
}

impl FaultKind {
    /// Every kind, in the order of this enum.
    pub const ALL: [FaultKind; 8] = [
        FaultKind::Nan,
        FaultKind::Inf,
        FaultKind::NegInf,
        FaultKind::Stuck,
        FaultKind::Spike,
        FaultKind::Dropout,
        FaultKind::BiasStep,
        FaultKind::Delay,
    ];

    /// The config name, e.g. `bias-step`.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Nan => "nan",
            FaultKind::Inf => "inf",
            FaultKind::NegInf => "neg-inf",
            FaultKind::Stuck => "stuck",
            FaultKind::Spike => "spike",
            FaultKind::Dropout => "dropout",
            FaultKind::BiasStep => "bias-step",
            FaultKind::Delay => "delay",
        }
    }
}

/// On and off periods of an intermittent fault: within its span the fault is on for `on_s`,
/// off for `off_s`, on again, ... (starting on).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct Intermittent {
    /// Length of each on period, s (at least one control step after rounding).
    pub on_s: f64,
    /// Length of each off period, s (at least one control step after rounding).
    pub off_s: f64,
}

/// One scheduled fault of one gyro: on for the readings taken at times in `[start_s, end_s)`
/// (a reading is taken at the end of its control step, `t = 0.02 (k + 1)`; both ends are
/// rounded to whole steps).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct SensorFault {
    /// What the fault does.
    pub kind: FaultKind,
    /// Which gyro fails.
    pub gyro: Gyro,
    /// Time of the first faulty reading, s (finite, `>= 0`).
    pub start_s: f64,
    /// Time of the first reading after the fault, s (finite, at least one step after
    /// `start_s`).
    pub end_s: f64,
    /// Spike height or bias step, deg/s: required by `spike` (`> 0`) and `bias-step` (finite,
    /// not 0), refused by the other kinds.
    #[serde(default)]
    pub magnitude_dps: Option<f64>,
    /// Chance of a spike per step while on, in (0, 1]: `spike` only. Default 0.2.
    #[serde(default)]
    pub probability: Option<f64>,
    /// Added delay, control steps, in 1..=[`MAX_DELAY_STEPS`]: required by `delay`, refused by
    /// the other kinds.
    #[serde(default)]
    pub delay_steps: Option<usize>,
    /// On and off periods within the span (in a config file
    /// `intermittent = { on-s = 0.5, off-s = 1.0 }`); `None` (the default): on for the whole
    /// span.
    #[serde(default)]
    pub intermittent: Option<Intermittent>,
    /// Seed of the spikes' draws (occurrence, then sign, every step the fault is on).
    /// Default 0.
    #[serde(default)]
    pub seed: u64,
}

/// The default spike probability per step.
const DEFAULT_SPIKE_PROBABILITY: f64 = 0.2;

impl SensorFault {
    /// A fault of `kind` on `gyro` over `[start_s, end_s)`, on for the whole span, without
    /// parameters (set `magnitude_dps`, `delay_steps`, ... as the kind requires).
    pub fn new(kind: FaultKind, gyro: Gyro, start_s: f64, end_s: f64) -> Self {
        Self {
            kind,
            gyro,
            start_s,
            end_s,
            magnitude_dps: None,
            probability: None,
            delay_steps: None,
            intermittent: None,
            seed: 0,
        }
    }

    /// A short name for reports: the kind's, with `intermittent` appended when it is.
    pub fn label(&self) -> String {
        match self.intermittent {
            None => self.kind.name().to_owned(),
            Some(_) => format!("{} intermittent", self.kind.name()),
        }
    }

    /// The same fault `offset_s` later (for repeating it in one run).
    pub fn shifted(&self, offset_s: f64) -> Self {
        Self {
            start_s: self.start_s + offset_s,
            end_s: self.end_s + offset_s,
            ..*self
        }
    }

    /// The reading index (the control step whose end reading it is) of the first faulty
    /// reading, and of the first reading after the fault.
    pub fn step_span(&self) -> (usize, usize) {
        let index = |t: f64| ((t / CONTROL_STEP_S).round() as usize).saturating_sub(1);
        (index(self.start_s), index(self.end_s))
    }

    /// Whether the fault is on for the reading of step `k`.
    pub fn is_on(&self, k: usize) -> bool {
        let (first, after) = self.step_span();
        if !(first..after).contains(&k) {
            return false;
        }
        match self.intermittent {
            None => true,
            Some(i) => {
                let (on, off) = (steps_of(i.on_s), steps_of(i.off_s));
                (k - first) % (on + off) < on
            }
        }
    }

    /// Checks this entry.
    ///
    /// # Errors
    /// [`InvalidSetting`] naming the field.
    pub fn validate(&self) -> std::result::Result<(), InvalidSetting> {
        check::non_negative("start_s", self.start_s)?;
        check::finite("end_s", self.end_s)?;
        let (first, after) = self.step_span();
        check::rule(
            "end_s",
            self.end_s,
            after > first,
            "must leave at least one reading in [start_s, end_s): readings are taken at the \
             ends of the control steps, 0.02 s, 0.04 s, ... (the first at 0.02 s)",
        )?;
        let needs_magnitude = matches!(self.kind, FaultKind::Spike | FaultKind::BiasStep);
        match (self.magnitude_dps, needs_magnitude) {
            (None, true) => {
                return Err(InvalidSetting::new(
                    "magnitude_dps",
                    self.kind.name(),
                    "is required by this kind",
                ));
            }
            (Some(m), false) => return Err(not_used("magnitude_dps", m)),
            (Some(m), true) if self.kind == FaultKind::Spike => {
                check::positive("magnitude_dps", m)?
            }
            (Some(m), true) => check::rule(
                "magnitude_dps",
                m,
                m.is_finite() && m != 0.0,
                "must be finite and not 0",
            )?,
            (None, false) => {}
        }
        if let Some(p) = self.probability {
            if self.kind != FaultKind::Spike {
                return Err(not_used("probability", p));
            }
            check::rule("probability", p, p > 0.0 && p <= 1.0, "must be in (0, 1]")?;
        }
        match (self.delay_steps, self.kind == FaultKind::Delay) {
            (None, true) => {
                return Err(InvalidSetting::new(
                    "delay_steps",
                    self.kind.name(),
                    "is required by this kind",
                ));
            }
            (Some(d), false) => return Err(not_used("delay_steps", d)),
            (Some(d), true) => check::rule(
                "delay_steps",
                d,
                (1..=MAX_DELAY_STEPS).contains(&d),
                "must be in 1..=500",
            )?,
            (None, false) => {}
        }
        if let Some(i) = self.intermittent {
            for (field, value) in [("on_s", i.on_s), ("off_s", i.off_s)] {
                check::rule(
                    field,
                    value,
                    value.is_finite() && steps_of(value) >= 1,
                    "must be finite and at least one control step (0.02 s)",
                )?;
            }
        }
        Ok(())
    }

    fn spike_probability(&self) -> f64 {
        self.probability.unwrap_or(DEFAULT_SPIKE_PROBABILITY)
    }
}

fn not_used(field: &'static str, value: impl Into<sampo_core::SettingValue>) -> InvalidSetting {
    InvalidSetting::new(field, value, "is not used by this kind")
}

/// Whole control steps in `seconds` (rounded; 0 for anything not finite and positive).
fn steps_of(seconds: f64) -> usize {
    let steps = (seconds / CONTROL_STEP_S).round();
    if steps.is_finite() && steps > 0.0 {
        steps as usize
    } else {
        0
    }
}

/// A `[[faults]]` entry that breaks its rule: the entry's index (0-based, in file order) and
/// the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("faults[{index}] ({} fault): {setting}", .kind.name())]
pub struct InvalidFault {
    /// The entry, 0-based.
    pub index: usize,
    /// Its kind.
    pub kind: FaultKind,
    /// The field, its value and the rule.
    pub setting: InvalidSetting,
}

/// Scheduled sensor faults (empty: the gyros stay healthy). Faults may overlap; on one gyro
/// they apply in list order.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct FaultSchedule {
    /// The faults.
    pub faults: Vec<SensorFault>,
}

impl FaultSchedule {
    /// No fault.
    pub fn none() -> Self {
        Self::default()
    }

    /// Whether there is no fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Checks every entry.
    ///
    /// # Errors
    /// [`Error::InvalidFault`](crate::Error::InvalidFault) naming the first bad entry and
    /// field.
    pub fn validate(&self) -> Result<()> {
        for (index, fault) in self.faults.iter().enumerate() {
            fault.validate().map_err(|setting| InvalidFault {
                index,
                kind: fault.kind,
                setting,
            })?;
        }
        Ok(())
    }
}

/// What one fault remembers between steps.
#[derive(Debug, Clone)]
struct FaultState {
    rng: ChaCha8Rng,
    /// The value a `stuck` fault holds (the gyro's reading before the fault came on).
    frozen: f64,
    was_on: bool,
}

/// Any [`Plant`] whose gyros fail as a [`FaultSchedule`] says. Healthy steps return the inner
/// plant's readings unchanged; [`Plant::reset`] resets the inner plant and restarts the
/// schedule (the spikes' draws from each entry's `seed`).
#[derive(Debug, Clone)]
pub struct FaultyGyros<P> {
    inner: P,
    schedule: FaultSchedule,
    states: Vec<FaultState>,
    /// The healthy readings of the last `MAX delay + 1` steps per gyro (a ring, newest at
    /// `head`), for `delay` faults.
    history: [Vec<f64>; 2],
    head: usize,
    /// The last reading each gyro reported (after its faults).
    last_reported: [f64; 2],
    freshness: SampleFreshness,
    affected: bool,
}

impl<P: Plant> FaultyGyros<P> {
    /// `inner` (used as it is: reset it for a fresh run) with `schedule` on its gyros.
    ///
    /// # Errors
    /// From [`FaultSchedule::validate`].
    pub fn new(inner: P, schedule: FaultSchedule) -> Result<Self> {
        schedule.validate()?;
        let depth = schedule
            .faults
            .iter()
            .filter_map(|f| f.delay_steps)
            .max()
            .unwrap_or(0)
            + 1;
        let mut plant = Self {
            inner,
            states: Vec::with_capacity(schedule.faults.len()),
            schedule,
            history: [vec![0.0; depth], vec![0.0; depth]],
            head: 0,
            last_reported: [0.0; 2],
            freshness: SampleFreshness::BOTH,
            affected: false,
        };
        plant.restart();
        Ok(plant)
    }

    /// The plant whose gyros fail.
    pub fn inner(&self) -> &P {
        &self.inner
    }

    /// The schedule.
    pub fn schedule(&self) -> &FaultSchedule {
        &self.schedule
    }

    /// Whether a fault acted on the readings of the last step (a `spike` fault only on the
    /// steps it spiked).
    pub fn last_affected(&self) -> bool {
        self.affected
    }

    /// Whether any fault is on for the reading of step `k`.
    pub fn any_on(&self, k: usize) -> bool {
        self.schedule.faults.iter().any(|f| f.is_on(k))
    }

    fn restart(&mut self) {
        self.states = self
            .schedule
            .faults
            .iter()
            .map(|f| FaultState {
                rng: ChaCha8Rng::seed_from_u64(f.seed),
                frozen: 0.0,
                was_on: false,
            })
            .collect();
        for h in &mut self.history {
            h.fill(0.0);
        }
        self.head = 0;
        self.last_reported = [0.0; 2];
        self.freshness = SampleFreshness::BOTH;
        self.affected = false;
    }
}

impl<P: Plant> Plant for FaultyGyros<P> {
    fn step(&mut self, pwm: f64) -> Result<GyroReadings> {
        let k = self.inner.steps_taken();
        let healthy = self.inner.step(pwm)?;
        let clean = [healthy.y_p, healthy.base_rate()];
        let depth = self.history[0].len();
        self.head = (self.head + 1) % depth;
        for (h, value) in self.history.iter_mut().zip(clean) {
            h[self.head] = value;
        }
        let mut values = clean;
        let mut fresh = [true; 2];
        let mut changed = false;
        for (fault, state) in self.schedule.faults.iter().zip(&mut self.states) {
            let on = fault.is_on(k);
            let g = fault.gyro as usize;
            if on && !state.was_on {
                state.frozen = self.last_reported[g];
            }
            state.was_on = on;
            // The spikes' draws are made on every step the fault is on, so the pattern does
            // not depend on the other faults.
            let draws = (on && fault.kind == FaultKind::Spike)
                .then(|| (state.rng.random::<f64>(), state.rng.random::<bool>()));
            if !on {
                continue;
            }
            let spiked = draws.is_some_and(|(chance, _)| chance < fault.spike_probability());
            changed |= fault.kind != FaultKind::Spike || spiked;
            values[g] = match fault.kind {
                FaultKind::Nan => f64::NAN,
                FaultKind::Inf => f64::INFINITY,
                FaultKind::NegInf => f64::NEG_INFINITY,
                FaultKind::Stuck => state.frozen,
                FaultKind::Dropout => {
                    fresh[g] = false;
                    self.last_reported[g]
                }
                FaultKind::Spike => match draws {
                    Some((chance, positive)) if chance < fault.spike_probability() => {
                        let m = fault.magnitude_dps.unwrap_or(0.0);
                        values[g] + if positive { m } else { -m }
                    }
                    _ => values[g],
                },
                FaultKind::BiasStep => values[g] + fault.magnitude_dps.unwrap_or(0.0),
                FaultKind::Delay => {
                    let d = fault.delay_steps.unwrap_or(0).min(k).min(depth - 1);
                    self.history[g][(self.head + depth - d) % depth]
                }
            };
        }
        self.last_reported = values;
        self.affected = changed;
        self.freshness = SampleFreshness {
            platform: fresh[0],
            base: fresh[1],
        };
        if !changed {
            return Ok(healthy);
        }
        Ok(GyroReadings {
            y_p: values[0],
            y_b: values[1] - values[0],
        })
    }

    fn steps_taken(&self) -> usize {
        self.inner.steps_taken()
    }

    fn reset(&mut self, seed: u64) {
        self.inner.reset(seed);
        self.restart();
    }

    fn truth(&self) -> Option<PlantTruth<'_>> {
        self.inner.truth()
    }

    /// The inner plant's: an injected fault's reading beyond them is a fault to report.
    fn reading_limits(&self) -> Option<ReadingLimits> {
        self.inner.reading_limits()
    }

    fn sample_freshness(&self) -> SampleFreshness {
        let inner = self.inner.sample_freshness();
        SampleFreshness {
            platform: inner.platform && self.freshness.platform,
            base: inner.base && self.freshness.base,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{NoiseSettings, PlantParams, Simulator, VibrationCondition};

    fn sim() -> Simulator {
        let c = VibrationCondition::new(8.0, 4.8).with_phase(0.0);
        Simulator::new(PlantParams::default(), c, NoiseSettings::ON, 3).unwrap()
    }

    fn run(fault: SensorFault, steps: usize) -> (Vec<GyroReadings>, Vec<SampleFreshness>) {
        let mut plant = FaultyGyros::new(
            sim(),
            FaultSchedule {
                faults: vec![fault],
            },
        )
        .unwrap();
        let mut readings = Vec::new();
        let mut fresh = Vec::new();
        for _ in 0..steps {
            readings.push(plant.step(50.0).unwrap());
            fresh.push(plant.sample_freshness());
        }
        (readings, fresh)
    }

    fn healthy(steps: usize) -> Vec<GyroReadings> {
        let mut plant = sim();
        (0..steps).map(|_| plant.step(50.0).unwrap()).collect()
    }

    #[test]
    fn each_kind_changes_only_its_gyro_and_only_while_on() {
        // Readings 150..160 (t = 3.02 .. 3.2 s) of the platform gyro.
        let base = SensorFault::new(FaultKind::Nan, Gyro::Platform, 3.02, 3.22);
        let clean = healthy(200);
        for kind in FaultKind::ALL {
            let fault = SensorFault {
                kind,
                magnitude_dps: matches!(kind, FaultKind::Spike | FaultKind::BiasStep)
                    .then_some(50.0),
                probability: (kind == FaultKind::Spike).then_some(1.0),
                delay_steps: (kind == FaultKind::Delay).then_some(3),
                ..base
            };
            let (faulty, fresh) = run(fault, 200);
            for k in 0..200 {
                let on = (150..160).contains(&k);
                assert_eq!(fault.is_on(k), on, "{kind:?} {k}");
                let (p, c) = (faulty[k].y_p, clean[k].y_p);
                // The base gyro reads the same (to the rounding of y_p + y_b).
                let base_err = (faulty[k].base_rate() - clean[k].base_rate()).abs();
                assert!(!on || !p.is_finite() || base_err < 1e-9, "{kind:?} {k}");
                if !on {
                    assert_eq!(faulty[k], clean[k], "{kind:?} {k}");
                    assert_eq!(fresh[k], SampleFreshness::BOTH);
                    continue;
                }
                match kind {
                    FaultKind::Nan => assert!(p.is_nan()),
                    FaultKind::Inf => assert_eq!(p, f64::INFINITY),
                    FaultKind::NegInf => assert_eq!(p, f64::NEG_INFINITY),
                    FaultKind::Stuck => assert_eq!(p, clean[149].y_p),
                    FaultKind::Dropout => {
                        assert_eq!(p, clean[149].y_p);
                        assert!(!fresh[k].platform && fresh[k].base);
                    }
                    FaultKind::Spike => assert!(((p - c).abs() - 50.0).abs() < 1e-9),
                    FaultKind::BiasStep => assert_eq!(p, c + 50.0),
                    FaultKind::Delay => assert_eq!(p, clean[k - 3].y_p),
                }
            }
        }
    }

    #[test]
    fn spikes_and_intermittence_follow_the_seed_and_periods() {
        let fault = SensorFault {
            magnitude_dps: Some(100.0),
            probability: Some(0.3),
            seed: 11,
            intermittent: Some(Intermittent {
                on_s: 0.1,
                off_s: 0.06,
            }),
            ..SensorFault::new(FaultKind::Spike, Gyro::Base, 1.0, 5.0)
        };
        let (a, _) = run(fault, 300);
        let (b, _) = run(fault, 300);
        assert_eq!(a, b, "same seed, same spikes");
        let (c, _) = run(SensorFault { seed: 12, ..fault }, 300);
        assert_ne!(a, c);
        let clean = healthy(300);
        let spikes: Vec<usize> = (0..300)
            .filter(|&k| (a[k].base_rate() - clean[k].base_rate()).abs() > 50.0)
            .collect();
        // On 5 of every 8 steps from reading 49 to 249, about 30 % of them spiked.
        assert!(
            spikes
                .iter()
                .all(|&k| (49..249).contains(&k) && (k - 49) % 8 < 5)
        );
        let on_steps = (49..249).filter(|k| (k - 49) % 8 < 5).count();
        let share = spikes.len() as f64 / on_steps as f64;
        assert!((0.2..0.4).contains(&share), "{share}");
    }

    #[test]
    fn invalid_entries_name_their_index_and_field() {
        let ok = SensorFault::new(FaultKind::Nan, Gyro::Base, 1.0, 2.0);
        let bad = |fault: SensorFault, field: &str| {
            let schedule = FaultSchedule {
                faults: vec![ok, fault],
            };
            let err = FaultyGyros::new(sim(), schedule).unwrap_err();
            let text = err.to_string();
            assert!(text.starts_with("faults[1]"), "{text}");
            assert!(text.contains(field), "{text}");
        };
        bad(
            SensorFault {
                start_s: -1.0,
                ..ok
            },
            "start_s",
        );
        bad(SensorFault { end_s: 1.0, ..ok }, "end_s");
        bad(
            SensorFault {
                end_s: f64::NAN,
                ..ok
            },
            "end_s",
        );
        bad(
            SensorFault {
                magnitude_dps: Some(3.0),
                ..ok
            },
            "magnitude_dps",
        );
        bad(
            SensorFault {
                kind: FaultKind::Spike,
                ..ok
            },
            "magnitude_dps",
        );
        bad(
            SensorFault {
                kind: FaultKind::BiasStep,
                magnitude_dps: Some(0.0),
                ..ok
            },
            "magnitude_dps",
        );
        bad(
            SensorFault {
                kind: FaultKind::Spike,
                magnitude_dps: Some(3.0),
                probability: Some(1.5),
                ..ok
            },
            "probability",
        );
        bad(
            SensorFault {
                kind: FaultKind::Delay,
                ..ok
            },
            "delay_steps",
        );
        bad(
            SensorFault {
                kind: FaultKind::Delay,
                delay_steps: Some(501),
                ..ok
            },
            "delay_steps",
        );
        bad(
            SensorFault {
                intermittent: Some(Intermittent {
                    on_s: 0.001,
                    off_s: 1.0,
                }),
                ..ok
            },
            "on_s",
        );
    }
}
