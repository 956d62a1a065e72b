//! What a session records. Nothing is dropped: every raw reading, decision, fault and
//! tilt-check attempt is kept with its time.

use serde::{Deserialize, Serialize};

use crate::learn::schedule::Stage;
use crate::task::DOFS;

/// Why a reading was flagged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Flag {
    /// Below the zero threshold although the glass is on the scale.
    Zero,
    /// Negative.
    Negative,
    /// More than the fill plus tolerance.
    AboveFill,
    /// Not reported stable.
    Unstable,
    /// Differs from an earlier reading of the same trial by more than the tolerance.
    Inconsistent,
}

/// One raw reading (or failure to read) as it arrived.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawReading {
    /// Session time (s).
    pub at_s: f64,
    /// Grams, if the scale gave a value.
    pub grams: Option<f64>,
    /// Whether the scale reported it as stable.
    pub stable: bool,
    /// Error or timeout text, when there was no value.
    pub error: Option<String>,
    /// Validation flags.
    pub flags: Vec<Flag>,
}

/// Who decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DecidedBy {
    /// The operator.
    Operator,
    /// The configured policy (headless).
    Policy,
}

/// A decision about a trial's reading or the trial itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Decision {
    /// The last reading goes into learning.
    Accept,
    /// The trial is excluded from learning (a gap).
    Reject,
    /// Read again.
    Retry,
    /// The operator typed the value.
    Manual {
        /// Grams entered.
        grams: f64,
    },
    /// The trial was skipped before or instead of execution.
    Skip,
    /// The trial is executed again after a fault.
    RetryTrial,
}

/// A decision with its time and author.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionRecord {
    /// Session time (s).
    pub at_s: f64,
    /// The decision.
    pub decision: Decision,
    /// Who made it.
    pub by: DecidedBy,
}

/// A device fault during a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    /// Session time (s).
    pub at_s: f64,
    /// What happened (`robot fault`, `e-stop`, `disconnected`, `motion timeout`, …).
    pub kind: String,
    /// Device text.
    pub message: String,
}

/// One tilt-check attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TiltAttempt {
    /// Attempt number (0 = first draw).
    pub attempt: u32,
    /// Mean tilt of the final third (rad).
    pub tail_mean_rad: f64,
    /// Whether it passed.
    pub passed: bool,
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum TrialStatus {
    /// Still running (only in autosaves of an interrupted session).
    #[default]
    InFlight,
    /// A reading was accepted (or entered) and went into learning.
    Accepted,
    /// The reading was rejected: excluded from learning, a gap in the curves.
    Rejected,
    /// Skipped by the operator or given up (tilt check).
    Skipped,
}

/// The complete record of one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct SessionTrial {
    /// Global trial index.
    pub index: usize,
    /// Epoch.
    pub epoch: usize,
    /// Stage in the epoch.
    pub stage: Option<Stage>,
    /// Goals used (y, z, φ).
    pub goal: [f64; DOFS],
    /// Tilt-check attempts; the last passed one is what ran (regenerates exactly).
    pub tilt_attempts: Vec<TiltAttempt>,
    /// Every reading.
    pub readings: Vec<RawReading>,
    /// Every decision.
    pub decisions: Vec<DecisionRecord>,
    /// Every fault.
    pub faults: Vec<FaultRecord>,
    /// Grams in the glass that went into learning.
    pub accepted_g: Option<f64>,
    /// Cost (spilled grams, eq. 14) that went into learning.
    pub cost_g: Option<f64>,
    /// How it ended.
    pub status: TrialStatus,
    /// Learner updates after this trial that were skipped, with the reason.
    pub learner_notes: Vec<String>,
    /// Session time the trial started (s).
    pub started_s: f64,
    /// Session time it ended (s).
    pub finished_s: f64,
}

impl SessionTrial {
    /// The regeneration attempt that was executed (the last one if none passed).
    pub fn executed_attempt(&self) -> u32 {
        self.tilt_attempts.iter().rev().find(|a| a.passed).or(self.tilt_attempts.last()).map(|a| a.attempt).unwrap_or(0)
    }
}

/// Learner state after an epoch, for replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct EpochSnapshot {
    /// Epoch (0-based) just finished.
    pub epoch: usize,
    /// Index of the trial that ended it.
    pub after_trial: usize,
    /// Test cost of the epoch (g), if valid.
    pub test_cost_g: Option<f64>,
    /// Weights of every DOF.
    pub weights: [Vec<f64>; DOFS],
    /// VFA kernel weights θ (empty when goals are not learned).
    pub theta: Vec<f64>,
    /// Best goal.
    pub goal: [f64; DOFS],
}
