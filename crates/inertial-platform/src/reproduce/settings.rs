//! [`ReproduceSettings`]: what `reproduce` runs, with the full and quick presets.

use serde::{Deserialize, Serialize};

use super::error::ReproduceResult;
use crate::experiments::{CollectSettings, Condition, TuneSettings};
use crate::identify::{CompensationFitSettings, Formulation, IdentifySettings};

/// The paper's condition, A = 8 deg, f = 4.8 Hz (Section 4.1).
pub const PAPER_CONDITION: Condition = Condition {
    amplitude_deg: 8.0,
    frequency_hz: 4.8,
};

/// The sweeps of Fig. 5 (Section 4.2): the cost per EM iteration from recorded situations,
/// one parameter changed at a time, the rest at the paper's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSettings {
    /// EM iterations per optimisation (`>= 1`). Full and quick: 10 (the paper's M_s sweep).
    pub iterations: usize,
    /// Sample numbers M_s of the first sweep, each `>= elites_of_sample_sweep`. Full: 25, 50,
    /// 100, 200 with 20 elites and phi 0.02 (the paper's).
    pub samples: Vec<usize>,
    /// The elite number of the M_s sweep (`>= 2`). Full: 20 (the paper's).
    pub elites_of_sample_sweep: usize,
    /// Elite numbers of the second sweep, with M_s = 50 and phi 0.02 (the paper's), each in
    /// [2, 50]. Full: 10, 20, 30, 40.
    pub elites: Vec<usize>,
    /// Rank slopes phi of the third sweep, with M_s = 50 and 40 elites (the paper's), each
    /// finite and `>= 0`. Full: 0, 0.02, 0.1, 0.5.
    pub phis: Vec<f64>,
    /// Recorded situations per seed: control steps of a tuned EM-MPC run at the paper's
    /// condition, evenly spaced from `first_situation_s` to the end (`>= 1`). Full: 12.
    pub situations_per_seed: usize,
    /// Time of the first situation, s (after the vibration lock; finite, `> 0`). Full: 5.
    pub first_situation_s: f64,
}

impl SweepSettings {
    /// The full sweep.
    pub fn full() -> Self {
        Self {
            iterations: 10,
            samples: vec![25, 50, 100, 200],
            elites_of_sample_sweep: 20,
            elites: vec![10, 20, 30, 40],
            phis: vec![0.0, 0.02, 0.1, 0.5],
            situations_per_seed: 12,
            first_situation_s: 5.0,
        }
    }
}

/// The generalisation experiment's plant change: the model of the paper's condition alone at
/// `condition` on a plant whose friction is multiplied by `scale` from `at_s` on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionChange {
    /// The vibration condition.
    pub condition: Condition,
    /// Time of the change, s (in `(0, duration_s)`).
    pub at_s: f64,
    /// Factor on the friction (finite, `> 0`).
    pub scale: f64,
}

/// The fault section (issue 11): every sensor fault of
/// [`FaultSettings::default_scenarios`](crate::experiments::FaultSettings::default_scenarios)
/// and every controller fault of
/// [`FaultSettings::default_controller_faults`](crate::experiments::FaultSettings::default_controller_faults)
/// against the PID (tune-pid's gains at the paper's condition) and the tuned EM-MPC on the
/// grid's hybrid model, at the paper's condition, with noise; one job per fault and
/// controller. The wall-clock columns are left out (the deadline is shown on a virtual
/// clock), so the section is bit-identical for any thread count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSection {
    /// Control steps per run, in 1..=180000. Full: 10^4 (200 s); quick: 2500.
    pub steps: usize,
    /// Time of each fault's first repetition, s (the default scenarios, which start at
    /// 20 s, shifted there; after the vibration lock and the pre-fault window). Full: 20;
    /// quick: 10.
    pub first_fault_s: f64,
    /// Each fault repeats this often, s (`None`: once). Full and quick: 20.
    pub repeat_every_s: Option<f64>,
    /// Seed of the plant. Full and quick: 1.
    pub seed: u64,
}

impl FaultSection {
    /// The full run's section.
    pub fn full() -> Self {
        Self {
            steps: 10_000,
            first_fault_s: 20.0,
            repeat_every_s: Some(20.0),
            seed: 1,
        }
    }

    /// The experiment's settings for one scenario list (the caller sets `scenarios` and
    /// `controller_faults`), timing off.
    pub fn experiment(&self) -> crate::experiments::FaultSettings {
        crate::experiments::FaultSettings {
            condition: PAPER_CONDITION,
            seed: self.seed,
            steps: self.steps,
            scenarios: Vec::new(),
            controller_faults: Vec::new(),
            repeat_every_s: self.repeat_every_s,
            timing: false,
            ..crate::experiments::FaultSettings::default()
        }
    }

    /// The sensor faults, shifted to `first_fault_s`.
    pub fn sensor_faults(&self) -> Vec<crate::plant::SensorFault> {
        crate::experiments::FaultSettings::default_scenarios()
            .iter()
            .map(|f| f.shifted(self.first_fault_s - 20.0))
            .collect()
    }

    /// The controller faults, shifted to `first_fault_s`.
    pub fn controller_faults(&self) -> Vec<crate::experiments::faults::ControllerFault> {
        crate::experiments::FaultSettings::default_controller_faults()
            .iter()
            .map(|f| f.shifted(self.first_fault_s - 20.0))
            .collect()
    }

    /// Checks the section through the experiment's own checks, with its scenarios.
    ///
    /// # Errors
    /// [`ReproduceError::InvalidSetting`](super::ReproduceError::InvalidSetting) naming `reproduce.faults.first_fault_s`, or the
    /// experiment's own error.
    pub fn validate(&self) -> ReproduceResult<()> {
        if !(self.first_fault_s.is_finite() && self.first_fault_s >= 0.0) {
            return invalid(
                "reproduce.faults.first_fault_s",
                self.first_fault_s,
                "must be finite and >= 0",
            );
        }
        let settings = crate::experiments::FaultSettings {
            scenarios: self.sensor_faults(),
            controller_faults: self.controller_faults(),
            ..self.experiment()
        };
        settings.validate()?;
        Ok(())
    }
}

/// Settings of a `reproduce` run. Every random draw comes from the seeds listed here; the
/// settings (with the crate version) are the fingerprint shards must share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReproduceSettings {
    /// Seeds of the closed-loop runs (each row is the mean over them). Full: 1, 2, 3.
    pub seeds: Vec<u64>,
    /// Duration of each closed-loop run, s (metrics over (5, 14] s clipped to it). Full: 14.
    pub duration_s: f64,
    /// The grid dataset (PID with a seeded excitation over the collect grid). Full: `collect`'s
    /// default, 16 conditions x 4 seeds x 14 s.
    pub collect: CollectSettings,
    /// The dataset at the paper's condition alone, for the model of the generalisation
    /// experiment (Section 4.3). Full: (8, 4.8), seeds 1-6, 30 s.
    pub paper_condition_collect: CollectSettings,
    /// The identification (its `formulation` is set per model). Full: `identify`'s default.
    pub identify: IdentifySettings,
    /// The paper's compensation of the model of the paper's condition, fitted on the grid
    /// data. Full: [`CompensationFitSettings::default`] (N_e = 20).
    pub compensation: CompensationFitSettings,
    /// The formulations compared with the paper preset at the paper's condition (the hybrid
    /// is always identified). Full: narx-trees and paper.
    pub formulations: Vec<Formulation>,
    /// The PID search, run once per condition (its `condition` is set per run). Full:
    /// `tune-pid`'s default.
    pub tune: TuneSettings,
    /// Conditions of the PID vs EM-MPC comparison; the first must be the paper's. Full:
    /// (8, 4.8), (6, 4.8), (5, 3.2).
    pub conditions: Vec<Condition>,
    /// Conditions of the generalisation experiment (the model identified at the paper's
    /// condition alone). Full: (5, 3.2) (the paper's), (7, 4.0) and (9, 5.6) (off the grid).
    pub generalisation: Vec<Condition>,
    /// The generalisation rows on a plant whose friction changes during the run (`None`: no
    /// such rows). Full and quick: the paper's condition, friction x1.5 from half the run.
    pub friction_change: Option<FrictionChange>,
    /// The learning curves of Fig. 5.
    pub sweeps: SweepSettings,
    /// Measure the controller's step times (wall clock). Everything else in the report is
    /// bit-identical for any thread count; with `false` the time fields are `null` and the
    /// whole report is. Default `true`.
    pub timing: bool,
    /// The fault section (`None`: none). Full: [`FaultSection::full`]; quick: 2500 steps
    /// with the first faults at 10 s.
    pub faults: Option<FaultSection>,
}

impl ReproduceSettings {
    /// The full run (127 jobs on 2026-12-25; 68 s on a quiet 2-core machine on 2026-12-24,
    /// 6 min 9 s at load 7.3-7.8 on 2026-12-25: docs/inertial-platform.md, "`reproduce`").
    pub fn full() -> Self {
        Self {
            seeds: vec![1, 2, 3],
            duration_s: 14.0,
            collect: CollectSettings::default(),
            paper_condition_collect: CollectSettings {
                conditions: vec![PAPER_CONDITION],
                seeds: (1..=6).collect(),
                duration_s: 30.0,
                ..CollectSettings::default()
            },
            identify: IdentifySettings::default(),
            compensation: CompensationFitSettings::default(),
            formulations: vec![Formulation::NarxTrees, Formulation::Paper],
            tune: TuneSettings::default(),
            conditions: vec![
                PAPER_CONDITION,
                Condition::new(6.0, 4.8),
                Condition::new(5.0, 3.2),
            ],
            generalisation: vec![
                Condition::new(5.0, 3.2),
                Condition::new(7.0, 4.0),
                Condition::new(9.0, 5.6),
            ],
            friction_change: Some(FrictionChange {
                condition: PAPER_CONDITION,
                at_s: 7.0,
                scale: 1.5,
            }),
            sweeps: SweepSettings::full(),
            timing: true,
            faults: Some(FaultSection::full()),
        }
    }

    /// The quick run (`--quick`, 53 jobs; 11 s on a quiet 2-core machine, 65 s at load 7.3):
    /// one seed, half the grid data, a smaller PID search, the hybrid model only, shorter sweeps.
    pub fn quick() -> Self {
        let full = Self::full();
        Self {
            seeds: vec![1],
            collect: CollectSettings {
                seeds: vec![1, 2],
                ..full.collect
            },
            paper_condition_collect: CollectSettings {
                seeds: (1..=4).collect(),
                duration_s: 20.0,
                ..full.paper_condition_collect
            },
            formulations: Vec::new(),
            tune: TuneSettings {
                seeds: vec![1],
                kp_grid: vec![1.0, 4.0],
                ki_grid: vec![0.0625],
                kd_grid: vec![0.09, 0.18],
                refine_budget: 24,
                ..full.tune
            },
            conditions: vec![PAPER_CONDITION, Condition::new(5.0, 3.2)],
            generalisation: vec![Condition::new(5.0, 3.2)],
            sweeps: SweepSettings {
                samples: vec![25, 50, 200],
                elites: vec![10, 40],
                phis: vec![0.0, 0.02, 0.5],
                situations_per_seed: 6,
                ..full.sweeps
            },
            faults: Some(FaultSection {
                steps: 2500,
                first_fault_s: 10.0,
                ..FaultSection::full()
            }),
            ..full
        }
    }

    /// Checks what the parts' own checks do not.
    ///
    /// # Errors
    /// [`ReproduceError::InvalidSetting`](super::ReproduceError::InvalidSetting) naming the field, or a part's own error.
    pub fn validate(&self) -> ReproduceResult<()> {
        if self.seeds.is_empty() {
            return invalid(
                "reproduce.seeds",
                self.seeds.len(),
                "must list at least one seed",
            );
        }
        if let Some(seed) = crate::error::check::first_repeated(&self.seeds) {
            return invalid(
                "reproduce.seeds",
                seed as f64,
                crate::error::check::REPEATED_SEED_RULE,
            );
        }
        if !(self.duration_s.is_finite() && self.duration_s > 1.0 && self.duration_s <= 600.0) {
            return invalid(
                "reproduce.duration_s",
                self.duration_s,
                "must be in (1, 600] s",
            );
        }
        if self.conditions.first() != Some(&PAPER_CONDITION) {
            return invalid(
                "reproduce.conditions",
                format!("{:?}", self.conditions.first()),
                "must start with the paper's condition (8, 4.8)",
            );
        }
        for c in self.conditions.iter().chain(&self.generalisation) {
            c.vibration().validate()?;
        }
        if let Some(f) = &self.friction_change {
            f.condition.vibration().validate()?;
            if !(f.at_s > 0.0 && f.at_s < self.duration_s) {
                return invalid(
                    "reproduce.friction_change.at_s",
                    f.at_s,
                    "must be in (0, duration_s)",
                );
            }
            if !(f.scale.is_finite() && f.scale > 0.0) {
                return invalid(
                    "reproduce.friction_change.scale",
                    f.scale,
                    "must be finite and > 0",
                );
            }
        }
        if self.formulations.contains(&Formulation::Hybrid) {
            return invalid(
                "reproduce.formulations",
                format!("{:?}", self.formulations),
                "lists the formulations besides the hybrid (which is always identified)",
            );
        }
        self.collect.validate()?;
        self.paper_condition_collect.validate()?;
        self.identify.validate()?;
        self.tune.validate()?;
        let s = &self.sweeps;
        if s.iterations == 0 {
            return invalid("reproduce.sweeps.iterations", s.iterations, "must be >= 1");
        }
        if s.situations_per_seed == 0 {
            return invalid(
                "reproduce.sweeps.situations_per_seed",
                s.situations_per_seed,
                "must be >= 1",
            );
        }
        if !(s.first_situation_s.is_finite()
            && s.first_situation_s > 0.0
            && s.first_situation_s < self.duration_s)
        {
            return invalid(
                "reproduce.sweeps.first_situation_s",
                s.first_situation_s,
                "must be in (0, duration_s)",
            );
        }
        if s.elites_of_sample_sweep < 2 || s.samples.iter().any(|&m| m < s.elites_of_sample_sweep) {
            return invalid(
                "reproduce.sweeps.samples",
                format!("{:?} with {} elites", s.samples, s.elites_of_sample_sweep),
                "each sample number must be >= the elite number (>= 2)",
            );
        }
        if s.elites.iter().any(|&e| !(2..=50).contains(&e)) {
            return invalid(
                "reproduce.sweeps.elites",
                format!("{:?}", s.elites),
                "each must be in [2, 50]",
            );
        }
        if s.phis.iter().any(|&p| !(p.is_finite() && p >= 0.0)) {
            return invalid(
                "reproduce.sweeps.phis",
                format!("{:?}", s.phis),
                "each must be finite and >= 0",
            );
        }
        if let Some(faults) = &self.faults {
            faults.validate()?;
        }
        Ok(())
    }
}

/// `Err` of the shared [`InvalidSetting`](sampo_core::InvalidSetting) for the dotted `field`
/// (`reproduce.sweeps.elites`: one path segment per level).
pub(crate) fn invalid<T>(
    field: &'static str,
    value: impl Into<sampo_core::SettingValue>,
    rule: &'static str,
) -> ReproduceResult<T> {
    let mut setting = sampo_core::InvalidSetting::new(field, value, rule);
    setting.path = field.split('.').collect();
    Err(setting.into())
}
