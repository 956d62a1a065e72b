//! The RON session file.
//!
//! One file per session: format version, the full configuration, every completed trial
//! (with raw readings, decisions, faults, tilt attempts, timestamps), trials that were
//! interrupted, faults outside trials, and the learner snapshots per epoch. Trajectories
//! are not stored: the seed, the configuration and the recorded outcomes regenerate every
//! trial exactly (`Session::restore`), which keeps a 1000-trial file small.
//!
//! Compatibility: every struct is `#[serde(default)]`; [`FORMAT_VERSION`] is bumped when
//! the meaning of a field changes and [`SessionFile::migrate`] upgrades older files.
//! Version 1 files (no snapshots, no tilt attempts) load and are upgraded by replaying
//! their trials. Version 2 wrote fault kinds as free text (today's codes are those texts,
//! see [`FaultKind::code`](super::fault::FaultKind::code)) and marked an aborted session
//! `Finished`; the migration marks it `Aborted`, so it resumes. Parse errors name line and
//! column; nothing panics on bad input.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::config::SessionConfig;
use super::machine::{Session, SessionError};
use super::record::{
    ConnectionRecord, DecisionRecord, EpochSnapshot, FaultRecord, IgnoredEvent, SessionRecord, SessionTrial,
};

/// Version written into every file; older files are migrated on load, newer ones refused.
pub const FORMAT_VERSION: u32 = 3;

/// The latest time a session file may record (s): 10⁹ s, about 30 years.
pub const MAX_TIME_S: f64 = 1e9;

/// Whether the session was still going when saved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum SessionStatus {
    /// More trials to go (resumable).
    #[default]
    Running,
    /// Every epoch of the schedule is done: nothing is left to resume.
    Finished,
    /// Aborted by the operator before the end (resumable).
    Aborted,
}

impl SessionStatus {
    /// True when `pourlab run --resume` can continue the session.
    pub fn is_resumable(self) -> bool {
        self != SessionStatus::Finished
    }
}

/// The saved session: the configuration, the record and the learner snapshots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "FileForm", into = "FileForm")]
pub struct SessionFile {
    /// Version the file was written in; [`FORMAT_VERSION`] once loaded (older ones migrated).
    pub format_version: u32,
    /// Session status at save time.
    pub status: SessionStatus,
    /// Session time of the save (s).
    pub saved_at_s: f64,
    /// The whole configuration, seed included: with the record it regenerates every trial.
    pub config: SessionConfig,
    /// Everything the session recorded.
    pub record: SessionRecord,
    /// Learner state after every epoch.
    pub snapshots: Vec<EpochSnapshot>,
}

impl Default for SessionFile {
    fn default() -> Self {
        Self {
            format_version: FORMAT_VERSION,
            status: SessionStatus::Running,
            saved_at_s: 0.0,
            config: SessionConfig::default(),
            record: SessionRecord::default(),
            snapshots: Vec::new(),
        }
    }
}

/// The file as it is written: the record's lists at the top level, beside the
/// configuration, as every format version has had them. (RON cannot flatten a struct
/// into another, so the layout is spelled out here, once.)
#[derive(Serialize, Deserialize)]
#[serde(rename = "SessionFile", deny_unknown_fields, default)]
struct FileForm {
    format_version: u32,
    status: SessionStatus,
    saved_at_s: f64,
    config: SessionConfig,
    trials: Vec<SessionTrial>,
    interrupted: Vec<SessionTrial>,
    session_faults: Vec<FaultRecord>,
    session_decisions: Vec<DecisionRecord>,
    ignored: Vec<IgnoredEvent>,
    connections: Vec<ConnectionRecord>,
    snapshots: Vec<EpochSnapshot>,
}

impl Default for FileForm {
    fn default() -> Self {
        SessionFile::default().into()
    }
}

impl From<FileForm> for SessionFile {
    fn from(f: FileForm) -> Self {
        let record = SessionRecord {
            trials: f.trials,
            interrupted: f.interrupted,
            session_faults: f.session_faults,
            session_decisions: f.session_decisions,
            ignored: f.ignored,
            connections: f.connections,
        };
        Self {
            format_version: f.format_version,
            status: f.status,
            saved_at_s: f.saved_at_s,
            config: f.config,
            record,
            snapshots: f.snapshots,
        }
    }
}

impl From<SessionFile> for FileForm {
    fn from(f: SessionFile) -> Self {
        let SessionRecord { trials, interrupted, session_faults, session_decisions, ignored, connections } = f.record;
        Self {
            format_version: f.format_version,
            status: f.status,
            saved_at_s: f.saved_at_s,
            config: f.config,
            trials,
            interrupted,
            session_faults,
            session_decisions,
            ignored,
            connections,
            snapshots: f.snapshots,
        }
    }
}

/// Errors of reading a session file.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FileError {
    /// Not valid RON for a session (truncated, corrupt, wrong types).
    #[error("line {line}, column {column}: {message}")]
    Parse {
        /// Line (1-based) where the RON parser stopped.
        line: usize,
        /// Column (1-based) where the RON parser stopped.
        column: usize,
        /// The parser's complaint; for an unknown field, the closest known name or all of them.
        message: String,
    },
    /// Written by a newer pourlab.
    #[error("format version {found} is newer than this pourlab understands ({FORMAT_VERSION})")]
    TooNew {
        /// Version in the file.
        found: u32,
    },
    /// Parsed, but does not replay.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// [`SessionFile::to_ron`] failed; holds the RON serialiser's message.
    #[error("could not serialise the session: {0}")]
    Serialize(String),
    /// A recorded number out of its range.
    #[error("`{field}` = {value} is invalid: expected {expected}")]
    Field {
        /// The field's path in the file (`trials[3].readings[1].at_s`).
        field: String,
        /// The recorded value, which is out of range (NaN and infinities included).
        value: f64,
        /// What a valid value looks like.
        expected: String,
    },
}

impl SessionFile {
    /// Parses a session file (any supported version) and migrates it to the current one.
    pub fn from_ron(text: &str) -> Result<Self, FileError> {
        let mut file: SessionFile = ron::from_str(text).map_err(|e| {
            let (line, column, message) = crate::error::ron_error(&e, text);
            FileError::Parse { line, column, message }
        })?;
        if file.format_version > FORMAT_VERSION {
            return Err(FileError::TooNew { found: file.format_version });
        }
        file.validate()?;
        file.migrate()?;
        Ok(file)
    }

    /// Checks every number the file records: times finite and in `[0, 10⁹]` s (a session
    /// of 30 years), weights finite, the configuration valid. The error names the field
    /// (`trials[3].readings[1].at_s`). Nothing out of range is clamped or dropped.
    pub fn validate(&self) -> Result<(), FileError> {
        let bad =
            |field: String, value: f64, expected: &str| FileError::Field { field, value, expected: expected.into() };
        let time = |field: String, v: f64| {
            if v.is_finite() && (0.0..=MAX_TIME_S).contains(&v) {
                Ok(())
            } else {
                Err(bad(field, v, "a time in [0, 1e9] s"))
            }
        };
        let finite = |field: String, v: f64| if v.is_finite() { Ok(()) } else { Err(bad(field, v, "a finite number")) };
        self.config.validate().map_err(|e| FileError::Session(SessionError::Config(e)))?;
        // the learners' parameters (σ, γ, c, …) are checked where the learners are made
        crate::learn::schedule::Schedule::new(self.config.schedule.clone(), self.config.seed, 0)
            .map_err(|e| FileError::Session(SessionError::Schedule(e)))?;
        time("saved_at_s".into(), self.saved_at_s)?;
        let r = &self.record;
        for (list, trials) in [("trials", &r.trials), ("interrupted", &r.interrupted)] {
            for (i, t) in trials.iter().enumerate() {
                let at = |f: &str| format!("{list}[{i}].{f}");
                time(at("started_s"), t.started_s)?;
                time(at("finished_s"), t.finished_s)?;
                for (k, g) in t.goal.iter().enumerate() {
                    finite(at(&format!("goal[{k}]")), *g)?;
                }
                for (k, r) in t.readings.iter().enumerate() {
                    time(at(&format!("readings[{k}].at_s")), r.at_s)?;
                    if let Some(g) = r.grams {
                        finite(at(&format!("readings[{k}].grams")), g)?;
                    }
                }
                for (k, d) in t.decisions.iter().enumerate() {
                    time(at(&format!("decisions[{k}].at_s")), d.at_s)?;
                    if let Some(p) = d.prompted_at_s {
                        time(at(&format!("decisions[{k}].prompted_at_s")), p)?;
                    }
                }
                for (k, f) in t.faults.iter().enumerate() {
                    time(at(&format!("faults[{k}].at_s")), f.at_s)?;
                }
                for (name, v) in [("accepted_g", t.accepted_g), ("cost_g", t.cost_g)] {
                    if let Some(v) = v {
                        finite(at(name), v)?;
                    }
                }
            }
        }
        for (k, f) in r.session_faults.iter().enumerate() {
            time(format!("session_faults[{k}].at_s"), f.at_s)?;
        }
        for (k, d) in r.session_decisions.iter().enumerate() {
            time(format!("session_decisions[{k}].at_s"), d.at_s)?;
        }
        for (k, e) in r.ignored.iter().enumerate() {
            time(format!("ignored[{k}].at_s"), e.at_s)?;
        }
        for (k, c) in r.connections.iter().enumerate() {
            time(format!("connections[{k}].at_s"), c.at_s)?;
        }
        Ok(())
    }

    /// Serialises as pretty RON (stable: the same file always gives the same text).
    pub fn to_ron(&self) -> Result<String, FileError> {
        let cfg = ron::ser::PrettyConfig::new().depth_limit(4).indentor(" ".to_string());
        ron::ser::to_string_pretty(self, cfg).map_err(|e| FileError::Serialize(e.to_string()))
    }

    /// Upgrades an older format in place.
    pub fn migrate(&mut self) -> Result<(), FileError> {
        if self.format_version < 2 {
            // v1 had no snapshots: rebuild them by replaying the trials.
            self.snapshots = self.replay()?.snapshots().to_vec();
            self.format_version = 2;
        }
        if self.format_version < 3 {
            // v2 called an aborted session finished; only a completed one is
            if self.status == SessionStatus::Finished && !self.replay()?.schedule().is_done() {
                self.status = SessionStatus::Aborted;
            }
            self.format_version = 3;
        }
        Ok(())
    }

    fn replay(&self) -> Result<Session, SessionError> {
        Session::restore(self.config.clone(), self.record.clone())
    }

    /// Rebuilds the session; checks that the stored snapshots match the replay.
    pub fn restore(&self) -> Result<Session, FileError> {
        let s = self.replay()?;
        if s.snapshots().len() < self.snapshots.len() {
            return Err(SessionError::Inconsistent(format!(
                "{} snapshots stored, the trials give {}",
                self.snapshots.len(),
                s.snapshots().len()
            ))
            .into());
        }
        for (stored, replayed) in self.snapshots.iter().zip(s.snapshots()) {
            if stored != replayed {
                return Err(SessionError::Inconsistent(format!(
                    "learner snapshot of epoch {} does not match the replayed trials",
                    stored.epoch + 1
                ))
                .into());
            }
        }
        Ok(s)
    }
}

impl Session {
    /// The session as a file, to save at session time `now_s`.
    pub fn to_file(&self, now_s: f64) -> SessionFile {
        let mut record = self.record().clone();
        // a trial that got as far as moving the arm is part of the record even if the
        // session dies now; one that was only planned is simply planned again on resume
        if let Some(c) = self.current().filter(|_| self.in_flight_started()) {
            record.interrupted.push(c.clone());
        }
        SessionFile {
            format_version: FORMAT_VERSION,
            status: if self.schedule().is_done() {
                SessionStatus::Finished
            } else if self.is_aborted() {
                SessionStatus::Aborted
            } else {
                SessionStatus::Running
            },
            saved_at_s: now_s,
            config: self.config().clone(),
            record,
            snapshots: self.snapshots().to_vec(),
        }
    }
}
