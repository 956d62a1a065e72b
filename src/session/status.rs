//! What a session reports of itself, to its view and its front ends: the machine's
//! [`State`], the devices as it knows them ([`ArmStatus`], [`ScaleStatus`]) and the lines
//! of its log ([`LogEntry`]). Plain data, defined apart from the machine that keeps them
//! so that the view depends on them without depending on the machine.

use super::fault::{FaultKind, LinkCause};
use super::record::RawReading;
use super::safety::Pose;

/// State of the machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum State {
    /// Waiting for `Start` (new or resumed session) or paused before the next trial.
    Idle,
    /// A trial is planned but the arm cannot move yet (not connected, not ready, e-stop,
    /// pose unknown, a stop not yet confirmed).
    WaitingForRobot,
    /// The arm moves back to the start pose (upload or motion).
    Returning,
    /// Waiting for the operator to prepare the trial.
    Preparing,
    /// Waiting for the tare.
    Taring,
    /// Waiting for the bridge to accept the trial's trajectory.
    Uploading,
    /// The trial's trajectory runs.
    Moving,
    /// Motion done; drips settle before the reading.
    Settling,
    /// Waiting for a reading.
    Reading,
    /// Waiting for the operator's decision about a reading.
    Deciding,
    /// Waiting for the operator to confirm a flagged typed value.
    Confirming,
    /// Waiting for the shell to confirm a save.
    Saving,
    /// A fault is active; no motion until the operator decides.
    Faulted,
    /// The schedule has run every epoch (live, or already in a restored file); nothing more moves.
    Finished,
    /// Aborted by the operator; the saved file resumes.
    Aborted,
}

impl State {
    /// True for the end states of this run.
    pub fn is_terminal(self) -> bool {
        matches!(self, State::Finished | State::Aborted)
    }
}

/// What the session knows about the arm, for the UIs: a summary of the machine's
/// [`ArmState`](super::machine::ArmState).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ArmStatus {
    /// Connected to the bridge.
    pub connected: bool,
    /// The bridge last said `READY` and nothing since took it back.
    pub ready: bool,
    /// An e-stop is active.
    pub estop: bool,
    /// The fault the bridge holds (until it says `READY` again).
    pub held_fault: Option<FaultKind>,
    /// Last reported pose (`None` while moving or after a disconnect, until reported).
    pub pose: Option<Pose>,
    /// Why the link to the bridge was last lost, while it is down.
    pub lost: Option<LinkCause>,
}

impl ArmStatus {
    /// The link in words, with the cause of its loss: what every front end shows.
    pub fn link_text(&self) -> String {
        match (&self.lost, self.connected) {
            (_, true) => "connected".into(),
            (Some(cause), false) => format!("NOT CONNECTED (lost: {cause})"),
            (None, false) => "NOT CONNECTED".into(),
        }
    }
}

/// What the session knows about the scale.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScaleStatus {
    /// What the scale reported about itself, once connected.
    pub device: Option<String>,
    /// Lost its connection (until it reports again), and why, as the driver saw it.
    pub lost: Option<LinkCause>,
    /// The weight the last tare took off (g), 0 after a zero; `None` before the first tare.
    pub tare_g: Option<f64>,
    /// Last reading, with its flags.
    pub last: Option<RawReading>,
}

impl ScaleStatus {
    /// The link in words (the scale's own report, or the cause of its loss).
    pub fn link_text(&self) -> String {
        match (&self.lost, &self.device) {
            (Some(cause), _) => format!("DISCONNECTED (lost: {cause})"),
            (None, Some(device)) => device.clone(),
            (None, None) => "no report yet".into(),
        }
    }
}

/// One line of the session's log (the newest [`LOG_LEN`] are kept).
#[derive(Debug, Clone, PartialEq)]
pub struct LogEntry {
    /// Session time of the entry (s): when it was noted, or its recorded time after a restore.
    pub at_s: f64,
    /// A warning or a fault (shown highlighted).
    pub warn: bool,
    /// The entry in words, e.g. `trial 3: …` or `session finished: 12 trials`.
    pub text: String,
}

/// Lines kept in the session's log.
pub const LOG_LEN: usize = 200;
