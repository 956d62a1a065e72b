//! What a session records. Nothing is dropped: every raw reading, decision, fault and
//! tilt-check attempt is kept with its time.

use serde::{Deserialize, Serialize};

use super::fault::{FaultKind, LinkCause};
use super::protocol::Event;
use super::safety::Refusal;
use crate::learn::schedule::Stage;
use crate::task::DOFS;

/// Why a reading was flagged (part of the protocol's vocabulary: prompts carry it).
pub use super::protocol::Flag;

/// Where a reading came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ReadingSource {
    /// The scale, asked for a stable value (`S`).
    #[default]
    Stable,
    /// The scale, asked for the value now (`SI`).
    Immediate,
    /// Typed by the operator.
    Manual,
}

impl ReadingSource {
    /// Where a reading came from, in words.
    pub fn word(self) -> &'static str {
        match self {
            ReadingSource::Stable => "stable weighing",
            ReadingSource::Immediate => "immediate weighing",
            ReadingSource::Manual => "typed by the operator",
        }
    }
}

/// One raw reading (or failure to read) as it arrived.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawReading {
    /// When the reading (or the failure to read) arrived, in session time (s).
    pub at_s: f64,
    /// Grams, if the scale gave a value.
    pub grams: Option<f64>,
    /// Whether the scale reported it as stable.
    pub stable: bool,
    /// Error or timeout text, when there was no value.
    pub error: Option<String>,
    /// Validation flags or the scale's `Overload`/`Underload`; empty for a clean value or an error.
    pub flags: Vec<Flag>,
    /// Stable or immediate request, or typed by hand.
    pub source: ReadingSource,
}

impl Default for RawReading {
    fn default() -> Self {
        Self { at_s: 0.0, grams: None, stable: false, error: None, flags: Vec::new(), source: ReadingSource::Stable }
    }
}

impl RawReading {
    /// The value in words: `"80.5 g"`, else the error's text, else `"missing"` (flags not
    /// included: [`Flag::suffix`] adds them).
    pub fn value_text(&self) -> String {
        match (self.grams, &self.error) {
            (Some(g), _) => format!("{g:.1} g"),
            (None, Some(e)) => e.clone(),
            (None, None) => "missing".into(),
        }
    }
}

/// Who made a [`Decision`]: a person at a prompt, or the configured policy on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DecidedBy {
    /// A person, by answering a prompt.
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
    /// Read the scale again (the operator's answer, or the policy's retry of a flagged reading).
    Retry,
    /// The operator typed the value.
    Manual {
        /// The typed value (g) that went into learning: clean, or flagged and then confirmed.
        grams: f64,
    },
    /// The trial was skipped before or instead of execution.
    Skip,
    /// The trial is executed again after a fault.
    RetryTrial,
    /// The operator typed a value that was flagged; it waits for confirmation.
    Entered {
        /// The typed value (g), flagged and waiting for `ConfirmReading` or another answer.
        grams: f64,
    },
    /// A failed save is tried again.
    RetrySave,
    /// The operator chose to go on although the last save failed.
    ContinueUnsaved,
}

impl DecidedBy {
    /// The author in one word for logs and tables: `operator` or `policy`.
    pub fn word(self) -> &'static str {
        match self {
            DecidedBy::Operator => "operator",
            DecidedBy::Policy => "policy",
        }
    }
}

impl Decision {
    /// The decision in words, for logs (`accepted`, `entered 182.0 g`, …).
    pub fn words(&self) -> String {
        match self {
            Decision::Accept => "accepted".into(),
            Decision::Reject => "rejected (a gap)".into(),
            Decision::Retry => "read again".into(),
            Decision::Manual { grams } => format!("entered {grams:.1} g"),
            Decision::Skip => "skipped".into(),
            Decision::RetryTrial => "trial retried".into(),
            Decision::Entered { grams } => format!("typed {grams:.1} g (flagged, to confirm)"),
            Decision::RetrySave => "save retried".into(),
            Decision::ContinueUnsaved => "continued unsaved".into(),
        }
    }
}

/// A decision with its time and author.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecisionRecord {
    /// When it was decided, in session time (s).
    pub at_s: f64,
    /// What was decided: accept, reject, read again, a typed value, skip, a retry, …
    pub decision: Decision,
    /// A person at a prompt, or the headless policy without asking.
    pub by: DecidedBy,
    /// When the operator was asked (s): `at_s − prompted_at_s` is the think time.
    #[serde(default)]
    pub prompted_at_s: Option<f64>,
}

/// A device fault during a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultRecord {
    /// When the fault was raised, in session time (s).
    pub at_s: f64,
    /// The kind of fault; it decides whether the policy may retry the trial on its own.
    pub kind: FaultKind,
    /// What went wrong in words: a device's report or the session's own (a missed deadline).
    pub message: String,
    /// Why the link was lost, for a disconnect whose driver said why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cause: Option<LinkCause>,
}

/// One draw of a trial's trajectory: its tilt check and the safety gate's verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltAttempt {
    /// Attempt number (0 = first draw).
    pub attempt: u32,
    /// Mean tilt of the final third (rad).
    pub tail_mean_rad: f64,
    /// Whether it passed the tilt check.
    pub passed: bool,
    /// Why the safety gate refused it (`None`: not refused, or not checked because the tilt
    /// check failed first).
    #[serde(default)]
    pub refused: Option<Refusal>,
}

/// How a trial's attempts went: how many failed the tilt check and how many the safety
/// gate refused (the one count every view and report uses).
pub fn attempt_counts(attempts: &[TiltAttempt]) -> (usize, usize) {
    (attempts.iter().filter(|a| !a.passed).count(), attempts.iter().filter(|a| a.refused.is_some()).count())
}

impl TiltAttempt {
    /// True when this attempt may run: tilt check passed and the gate did not refuse.
    pub fn runs(&self) -> bool {
        self.passed && self.refused.is_none()
    }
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

impl TrialStatus {
    /// A word for logs and tables.
    pub fn word(self) -> &'static str {
        match self {
            TrialStatus::InFlight => "in flight",
            TrialStatus::Accepted => "accepted",
            TrialStatus::Rejected => "rejected",
            TrialStatus::Skipped => "skipped",
        }
    }
}

/// The complete record of one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SessionTrial {
    /// Index of the trial in the whole session, from 0 (the operator sees it plus 1).
    pub index: usize,
    /// Epoch of the trial, from 0.
    pub epoch: usize,
    /// Stage in the epoch.
    pub stage: Option<Stage>,
    /// Goals used (y, z, φ).
    pub goal: [f64; DOFS],
    /// Tilt-check attempts; the last passed one is what ran (regenerates exactly).
    pub tilt_attempts: Vec<TiltAttempt>,
    /// Every reading of the trial in arrival order, flagged and failed ones included.
    pub readings: Vec<RawReading>,
    /// Every decision about the trial, by the operator or the policy, in order.
    pub decisions: Vec<DecisionRecord>,
    /// Every fault raised during the trial, in order, whether retried or decided.
    pub faults: Vec<FaultRecord>,
    /// Grams in the glass that went into learning.
    pub accepted_g: Option<f64>,
    /// Cost (spilled grams, eq. 14) that went into learning.
    pub cost_g: Option<f64>,
    /// How the trial ended; `InFlight` only in autosaves of an interrupted session.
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
        self.tilt_attempts.iter().rev().find(|a| a.runs()).or(self.tilt_attempts.last()).map(|a| a.attempt).unwrap_or(0)
    }
}

/// Learner state after an epoch, for replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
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
    /// The best goal (y, z, φ) after the epoch: what a test trial then uses.
    pub goal: [f64; DOFS],
}

/// A device or operator event the session did not act on (a reply to nobody, an answer to
/// a prompt no longer in force): recorded, otherwise ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IgnoredEvent {
    /// When the event arrived, in session time (s).
    pub at_s: f64,
    /// The event as it arrived.
    pub event: Event,
    /// Why it was ignored.
    pub reason: String,
}

/// Which device a connection record is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DeviceKind {
    /// The robot bridge: a record of `RobotEvent::Connected` or `Disconnected`.
    Robot,
    /// The scale: a record of `ScaleEvent::Connected` or `Disconnected`.
    Scale,
}

/// A device connected (or reconnected) or lost its connection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConnectionRecord {
    /// When the connection or its loss was reported, in session time (s).
    pub at_s: f64,
    /// The robot bridge or the scale.
    pub device: DeviceKind,
    /// True for a connect, false for a loss.
    pub connected: bool,
    /// What the device reported (the scale's identity, the arm's pose), or why the link
    /// was lost.
    pub detail: String,
}

/// What a session records as it runs, apart from the learner snapshots (which a replay of
/// the trials gives again): the completed trials with their readings, decisions, faults
/// and tilt attempts, the trials cut short, faults and decisions outside any trial, the
/// events recorded and otherwise ignored, and every connection and loss of the devices.
///
/// `Session` owns one and extends it as events arrive; `SessionFile` stores it;
/// `Session::restore` rebuilds a session from one, all of it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SessionRecord {
    /// Completed trials, in order.
    pub trials: Vec<SessionTrial>,
    /// Trials that did not finish (abort, kill).
    pub interrupted: Vec<SessionTrial>,
    /// Faults outside any trial.
    pub session_faults: Vec<FaultRecord>,
    /// Decisions outside any trial (about failed saves).
    pub session_decisions: Vec<DecisionRecord>,
    /// Events recorded and otherwise ignored (replies to nobody, stale answers).
    pub ignored: Vec<IgnoredEvent>,
    /// Every connect, reconnect and loss of connection of the devices.
    pub connections: Vec<ConnectionRecord>,
}

impl SessionRecord {
    /// How the trials ended, and the readings and faults recorded: the one count the view,
    /// the front ends and `check-session` show.
    pub fn counts(&self) -> TrialCounts {
        let status = |s: TrialStatus| self.trials.iter().filter(|t| t.status == s).count();
        let all_trials = || self.trials.iter().chain(&self.interrupted);
        TrialCounts {
            accepted: status(TrialStatus::Accepted),
            rejected: status(TrialStatus::Rejected),
            skipped: status(TrialStatus::Skipped),
            interrupted: self.interrupted.len(),
            readings: self.trials.iter().map(|t| t.readings.len()).sum(),
            faults: all_trials().map(|t| t.faults.len()).sum::<usize>() + self.session_faults.len(),
        }
    }
}

/// How a session's trials ended so far ([`SessionRecord::counts`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrialCounts {
    /// Completed with an accepted reading (they taught the learners).
    pub accepted: usize,
    /// Completed with the reading rejected (a gap the learners skip).
    pub rejected: usize,
    /// Skipped by the operator.
    pub skipped: usize,
    /// Cut short (abort, kill) and to be run again on resume.
    pub interrupted: usize,
    /// Raw readings of the completed trials, re-reads included.
    pub readings: usize,
    /// Faults in completed and interrupted trials and outside any trial.
    pub faults: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reading_and_its_flags_in_words() {
        let r = RawReading { grams: Some(80.46), flags: vec![Flag::Zero, Flag::Unstable], ..RawReading::default() };
        assert_eq!(format!("{}{}", r.value_text(), Flag::suffix(&r.flags)), "80.5 g [zero, unstable]");
        let timeout = RawReading { error: Some("no answer within 5 s".into()), ..RawReading::default() };
        assert_eq!(format!("{}{}", timeout.value_text(), Flag::suffix(&timeout.flags)), "no answer within 5 s");
        assert_eq!(RawReading::default().value_text(), "missing");
        assert_eq!(Flag::words(&[Flag::AboveFill]), "above fill");
    }
}
