//! The session's vocabulary: what comes in ([`Event`]), what goes out ([`Command`]), and
//! the ids that tie a reply to its request and an answer to its prompt.
//!
//! Events and commands are split by who is on the other side: the operator, the robot
//! bridge, the scale, and the shell that saves files. Every device command carries a
//! [`RequestId`] that its reply echoes; a reply whose id is not the request in flight is
//! recorded and otherwise ignored (a late `Done` of a stopped motion can never complete
//! the retry). Every [`Prompt`] has a [`PromptId`]; an [`OperatorEvent::Answer`] names the
//! prompt it answers, so a stale "accept" cannot land on a newer reading.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::fault::{FaultKind, LinkCause};
use super::safety::{Pose, SafeTrajectory};

/// Why a reading was flagged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Flag {
    /// Below the zero threshold although the glass is on the scale.
    Zero,
    /// Below 0 g; such a value is flagged `Negative` rather than `Zero`.
    Negative,
    /// More than the fill plus tolerance.
    AboveFill,
    /// The scale did not report it stable while `validation.require_stable` is set.
    Unstable,
    /// Differs from an earlier reading of the same trial by more than the tolerance.
    Inconsistent,
    /// The scale reported overload (`S +`).
    Overload,
    /// The scale reported underload (`S -`).
    Underload,
}

impl Flag {
    /// A short word for UIs and logs.
    pub fn word(self) -> &'static str {
        match self {
            Flag::Zero => "zero",
            Flag::Negative => "negative",
            Flag::AboveFill => "above fill",
            Flag::Unstable => "unstable",
            Flag::Inconsistent => "inconsistent",
            Flag::Overload => "overload",
            Flag::Underload => "underload",
        }
    }

    /// The flags in words, comma-separated (`"zero, unstable"`); empty for none: what
    /// every log line, prompt and panel shows.
    pub fn words(flags: &[Flag]) -> String {
        flags.iter().map(|f| f.word()).collect::<Vec<_>>().join(", ")
    }

    /// ` [zero, unstable]` to follow a value, or nothing when there are no flags.
    pub fn suffix(flags: &[Flag]) -> String {
        if flags.is_empty() { String::new() } else { format!(" [{}]", Self::words(flags)) }
    }
}

/// Id of a device or shell request; its reply carries the same id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct RequestId(pub u64);

impl fmt::Display for RequestId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// Id of a prompt; the operator's answer names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct PromptId(pub u64);

impl fmt::Display for PromptId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "prompt {}", self.0)
    }
}

/// Everything that can happen to a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Event {
    /// From the operator's UI: a control, or an answer to a [`Prompt`].
    Operator(OperatorEvent),
    /// From the robot bridge.
    Robot(RobotEvent),
    /// From the scale driver: replies to [`ScaleCommand`]s and connection changes.
    Scale(ScaleEvent),
    /// From the shell (saving files).
    Shell(ShellEvent),
    /// Sent by the shell once `poll_deadline()` has passed; refused when no timer is due yet.
    Deadline,
}

/// Events from the operator: controls that need no prompt, and answers to a prompt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum OperatorEvent {
    /// Start a new session, or continue a resumed one.
    Start,
    /// Hold before the next trial (a running trial finishes).
    Pause,
    /// Continue after a pause.
    Resume,
    /// Stop this trial's motion now and keep the session (the trial can be retried or
    /// skipped).
    Stop,
    /// End this run of the session: motion is stopped, the file is saved, and
    /// `pourlab run --resume` continues it.
    Abort,
    /// Software e-stop: a protective stop of the arm through the bridge. Never asks, never
    /// refused. It is no substitute for the arm's hard-wired e-stop.
    EStop,
    /// Reset the bridge after an e-stop has been released (the arm reports
    /// `EStopReleased` and `Ready`).
    ResetEStop,
    /// The answer to a prompt.
    Answer {
        /// The id of the prompt in force; an answer naming any other is recorded and ignored.
        prompt: PromptId,
        /// What the operator chose.
        answer: Answer,
    },
}

/// What an operator can answer to a prompt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Answer {
    /// Bottle refilled and glass emptied (to `PrepareTrial`).
    BottleRefilled,
    /// Accept the last reading (to `DecideReading`).
    AcceptReading,
    /// Reject the trial's reading: the trial becomes a gap.
    RejectReading,
    /// Read the scale again.
    RetryReading,
    /// Use a value typed by the operator (g); validated like a device reading.
    EnterReading {
        /// Grams in the glass.
        grams: f64,
    },
    /// Confirm a typed value that was flagged (to `ConfirmReading`).
    ConfirmReading,
    /// Skip the current trial (no learning from it).
    SkipTrial,
    /// Run the current trial again after a fault (the arm first returns to the start pose).
    RetryTrial,
    /// Try the failed save again (to a `SaveFailed` fault).
    RetrySave,
    /// Go on although the last save failed (to a `SaveFailed` fault): the operator's call.
    ContinueUnsaved,
}

/// What the operator can do, without payload: the vocabulary of
/// [`Session::actions`](crate::session::Session::actions), which UIs show as buttons and keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Action {
    /// [`OperatorEvent::Start`]: begin a new session, or continue a resumed one.
    Start,
    /// [`OperatorEvent::Pause`]: hold before the next trial (a running trial finishes).
    Pause,
    /// [`OperatorEvent::Resume`]: go on after a pause or after an e-stop reset.
    Resume,
    /// [`OperatorEvent::Stop`]: stop the trial's motion; only while an upload or motion runs.
    Stop,
    /// [`OperatorEvent::Abort`]: end this run, resumable; allowed until the session has ended.
    Abort,
    /// [`OperatorEvent::EStop`]: the software e-stop; always allowed.
    EStop,
    /// [`OperatorEvent::ResetEStop`]: allowed in an e-stop or a held fault, with no robot
    /// request in flight.
    ResetEStop,
    /// [`Answer::BottleRefilled`]: the answer to a `PrepareTrial` prompt.
    BottleRefilled,
    /// [`Answer::AcceptReading`]: to `DecideReading`, only when the last reading has a value.
    AcceptReading,
    /// [`Answer::RejectReading`]: to `DecideReading` or `ConfirmReading`; the trial is a gap.
    RejectReading,
    /// [`Answer::RetryReading`]: read the scale again (to `DecideReading` or `ConfirmReading`).
    RetryReading,
    /// [`Answer::EnterReading`]: type a value; its grams are the `grams` of [`Action::event`].
    EnterReading,
    /// [`Answer::ConfirmReading`]: keep a flagged typed value (to `ConfirmReading`).
    ConfirmReading,
    /// [`Answer::SkipTrial`]: to `PrepareTrial`, `DecideReading`, `ConfirmReading`, or a fault
    /// during a trial other than `SaveFailed`.
    SkipTrial,
    /// [`Answer::RetryTrial`]: to a fault prompt, unless a save failed or an e-stop is active.
    RetryTrial,
    /// [`Answer::RetrySave`]: to a fault prompt while the last save has failed and none is pending.
    RetrySave,
    /// [`Answer::ContinueUnsaved`]: allowed when `RetrySave` is; the operator's call to go on.
    ContinueUnsaved,
}

impl Action {
    /// Every action, controls first, then answers: the order `Session::actions` lists them in.
    pub const ALL: [Action; 17] = [
        Self::Start,
        Self::Pause,
        Self::Resume,
        Self::Stop,
        Self::Abort,
        Self::EStop,
        Self::ResetEStop,
        Self::BottleRefilled,
        Self::AcceptReading,
        Self::RejectReading,
        Self::RetryReading,
        Self::EnterReading,
        Self::ConfirmReading,
        Self::SkipTrial,
        Self::RetryTrial,
        Self::RetrySave,
        Self::ContinueUnsaved,
    ];

    /// A short label for buttons and help screens.
    pub fn label(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::Pause => "pause",
            Self::Resume => "resume",
            Self::Stop => "stop trial",
            Self::Abort => "abort (resumable)",
            Self::EStop => "e-stop",
            Self::ResetEStop => "reset e-stop",
            Self::BottleRefilled => "bottle refilled",
            Self::AcceptReading => "accept reading",
            Self::RejectReading => "reject reading",
            Self::RetryReading => "read again",
            Self::EnterReading => "enter reading",
            Self::ConfirmReading => "confirm value",
            Self::SkipTrial => "skip trial",
            Self::RetryTrial => "retry trial",
            Self::RetrySave => "retry save",
            Self::ContinueUnsaved => "continue unsaved",
        }
    }

    /// True for answers (they need the id of the prompt in force).
    pub fn is_answer(self) -> bool {
        !matches!(
            self,
            Self::Start | Self::Pause | Self::Resume | Self::Stop | Self::Abort | Self::EStop | Self::ResetEStop
        )
    }

    /// The event of this action: controls directly; answers to `prompt`, with `grams`
    /// for [`Action::EnterReading`].
    pub fn event(self, prompt: Option<PromptId>, grams: f64) -> OperatorEvent {
        let answer = match self {
            Self::Start => return OperatorEvent::Start,
            Self::Pause => return OperatorEvent::Pause,
            Self::Resume => return OperatorEvent::Resume,
            Self::Stop => return OperatorEvent::Stop,
            Self::Abort => return OperatorEvent::Abort,
            Self::EStop => return OperatorEvent::EStop,
            Self::ResetEStop => return OperatorEvent::ResetEStop,
            Self::BottleRefilled => Answer::BottleRefilled,
            Self::AcceptReading => Answer::AcceptReading,
            Self::RejectReading => Answer::RejectReading,
            Self::RetryReading => Answer::RetryReading,
            Self::EnterReading => Answer::EnterReading { grams },
            Self::ConfirmReading => Answer::ConfirmReading,
            Self::SkipTrial => Answer::SkipTrial,
            Self::RetryTrial => Answer::RetryTrial,
            Self::RetrySave => Answer::RetrySave,
            Self::ContinueUnsaved => Answer::ContinueUnsaved,
        };
        OperatorEvent::Answer { prompt: prompt.unwrap_or(PromptId(0)), answer }
    }
}

impl Answer {
    /// The [`Action`] that sends this answer (for `EnterReading`, without its grams).
    pub fn action(&self) -> Action {
        match self {
            Self::BottleRefilled => Action::BottleRefilled,
            Self::AcceptReading => Action::AcceptReading,
            Self::RejectReading => Action::RejectReading,
            Self::RetryReading => Action::RetryReading,
            Self::EnterReading { .. } => Action::EnterReading,
            Self::ConfirmReading => Action::ConfirmReading,
            Self::SkipTrial => Action::SkipTrial,
            Self::RetryTrial => Action::RetryTrial,
            Self::RetrySave => Action::RetrySave,
            Self::ContinueUnsaved => Action::ContinueUnsaved,
        }
    }
}

impl OperatorEvent {
    /// The [`Action`] this event is; for an answer, the action of its [`Answer`].
    pub fn action(&self) -> Action {
        match self {
            Self::Start => Action::Start,
            Self::Pause => Action::Pause,
            Self::Resume => Action::Resume,
            Self::Stop => Action::Stop,
            Self::Abort => Action::Abort,
            Self::EStop => Action::EStop,
            Self::ResetEStop => Action::ResetEStop,
            Self::Answer { answer, .. } => answer.action(),
        }
    }
}

/// Events from the robot bridge. Replies echo the id of the command they answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RobotEvent {
    /// Connected to the bridge; the arm is at `pose`.
    Connected {
        /// The arm's reported pose.
        pose: Pose,
    },
    /// The arm is enabled and may move (after connecting, or after an e-stop reset).
    Ready,
    /// The uploaded trajectory passed the bridge's own checks (reply to `Upload`).
    Accepted {
        /// The id of the `Upload` the bridge accepted (`ACCEPTED <id>`).
        id: RequestId,
    },
    /// The trajectory was refused (reply to `Upload`), by the bridge or by the client's own
    /// check before it reached the wire.
    Rejected {
        /// The id of the refused `Upload`.
        id: RequestId,
        /// Why, in words: `bridge: <CODE> <text>`, or the client's own refusal (`client check …`).
        reason: String,
        /// Who refused it, which decides the fault kind; `Bridge` when a saved file lacks it.
        #[serde(default)]
        by: RefusedBy,
    },
    /// Motion began (reply to `Start`).
    Started {
        /// The id of the `Start` whose motion began (`STARTED <id>`).
        id: RequestId,
    },
    /// Where the arm is during a motion (optional).
    Progress {
        /// The id of the `Start` whose motion this is; any other id is recorded and ignored.
        id: RequestId,
        /// Time into the trajectory (s).
        t_s: f64,
        /// The arm's pose at `t_s`; a non-finite one or one outside the workspace is a `BadReport`.
        pose: Pose,
    },
    /// The trajectory was executed to the end (reply to `Start`).
    Done {
        /// The id of the `Start` whose motion ended; a `Done` before `Started` is a `BadReport`.
        id: RequestId,
        /// Pose at the end.
        pose: Pose,
    },
    /// The arm stopped (reply to `Stop`).
    Stopped {
        /// The id of the `Stop` this answers (`STOPPED <id>`).
        id: RequestId,
        /// Where the arm holds; an implausible pose is logged and the arm's pose taken as unknown.
        pose: Pose,
    },
    /// A fault of the arm or the bridge (servo alarm, limit, tracking error, watchdog).
    Fault {
        /// The request it belongs to, if any.
        id: Option<RequestId>,
        /// Which fault (robot kinds: `RobotFault`, `Watchdog`, …).
        kind: FaultKind,
        /// What went wrong in words: the bridge's `<CODE> <text>`, or the client's own account.
        message: String,
    },
    /// Emergency stop pressed (or the software e-stop took effect).
    EStop,
    /// The e-stop was released and reset.
    EStopReleased,
    /// The bridge link is lost: the request in flight is dropped and a running session faults.
    Disconnected {
        /// Why, as the client saw it.
        cause: LinkCause,
    },
}

/// Who refused an upload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum RefusedBy {
    /// The bridge (`REJECTED`, or an `ERR` to the upload): its own checks, which a retry
    /// may pass (the arm was busy).
    #[default]
    Bridge,
    /// The robot client, before a byte reached the wire: its check against the hardware
    /// config's and the bridge's limits, or no usable link. The same trajectory would be
    /// refused again, so a person decides ([`FaultKind::ClientRefused`]).
    Client,
}

/// How the scale was asked for a weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ReadMode {
    /// `S`: wait for a stable value.
    #[default]
    Stable,
    /// `SI`: the value now, stable or not.
    Immediate,
}

/// Events from the scale. Replies echo the id of the command they answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ScaleEvent {
    /// Connected to the scale.
    Connected {
        /// What it reported about itself (serial number, type).
        device: String,
    },
    /// Tare done (reply to `Tare`): the weight taken off.
    Tared {
        /// The id of the `Tare` this answers.
        id: RequestId,
        /// The weight the scale took off (g), from `T S <w>`; 0 after a zero (`Z A`).
        tare_g: f64,
    },
    /// A weight (reply to `Read`).
    Reading {
        /// The id of the `Read` this answers.
        id: RequestId,
        /// Net weight (g), tare already subtracted by the scale; the driver converts kg and mg.
        grams: f64,
        /// The scale marked the value stable (`S S`); false for `S D` (only to an immediate read).
        stable: bool,
        /// Stable or immediate request.
        mode: ReadMode,
    },
    /// Overload (`S +`) or underload (`S -`) instead of a weight (reply to `Read` or `Tare`).
    OutOfRange {
        /// The id of the `Read` or `Tare` this answers.
        id: RequestId,
        /// Overload (true) or underload (false).
        overload: bool,
    },
    /// The scale answered with an error (reply to `Read` or `Tare`).
    Error {
        /// The id of the `Read` or `Tare` this answers.
        id: RequestId,
        /// The driver's error text: a refused read (not tared), a bad unit, an `ES`/`EL` reply, …
        message: String,
    },
    /// The driver gave up waiting for the reply.
    Timeout {
        /// The id of the `Read` or `Tare` that got no reply in time.
        id: RequestId,
    },
    /// The scale link is lost: the request in flight is dropped and a running session faults.
    Disconnected {
        /// Why, as the driver saw it.
        cause: LinkCause,
    },
}

/// Events from the shell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ShellEvent {
    /// The file of `Notice::Save` was written.
    Saved {
        /// The id of the [`Notice::Save`] this confirms.
        id: RequestId,
    },
    /// It could not be written.
    SaveFailed {
        /// The id of the [`Notice::Save`] that failed.
        id: RequestId,
        /// Why the file could not be written (the shell's words); shown in the `SaveFailed` fault.
        message: String,
    },
}

/// What the operator is asked. Every prompt has an id; the answer names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prompt {
    /// Never reused while the session runs; the answer must name it ([`OperatorEvent::Answer`]).
    pub id: PromptId,
    /// Session time it was asked (s).
    pub at_s: f64,
    /// What is asked; it decides which answers `Session::actions` offers.
    pub kind: PromptKind,
}

impl Prompt {
    /// The event answering this prompt with `answer`.
    pub fn answer(&self, answer: Answer) -> OperatorEvent {
        OperatorEvent::Answer { prompt: self.id, answer }
    }
}

/// What a prompt asks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PromptKind {
    /// Refill the bottle, empty the glass, then confirm.
    PrepareTrial {
        /// Index of the trial, from 0 (the operator sees it plus 1).
        trial: usize,
    },
    /// Decide about a reading: accept, reject, retry, or enter a value.
    DecideReading {
        /// Index of the trial, from 0 (the operator sees it plus 1).
        trial: usize,
        /// The reading, if there was one.
        grams: Option<f64>,
        /// Why it was flagged (empty: it looks fine).
        flags: Vec<Flag>,
    },
    /// A typed value was flagged: confirm it, or choose otherwise.
    ConfirmReading {
        /// Index of the trial, from 0 (the operator sees it plus 1).
        trial: usize,
        /// The value the operator typed (g).
        grams: f64,
        /// Why the typed value was flagged (never empty: an unflagged value is taken at once).
        flags: Vec<Flag>,
    },
    /// A fault is active; no motion until the operator decides.
    Fault {
        /// Trial index, if a trial was running.
        trial: Option<usize>,
        /// The kind of fault; after a `SaveFailed` neither `RetryTrial` nor `SkipTrial` is offered.
        kind: FaultKind,
        /// What went wrong in words: a device's report or the session's own (a missed deadline).
        message: String,
    },
}

/// A device command bound for the robot bridge.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum RobotCommand {
    /// Upload a whole trajectory (validated by the bridge before any motion). Only a
    /// [`SafeTrajectory`] can be uploaded: it exists only after the safety gate passed it.
    Upload {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
        /// What the motion is for.
        motion: Motion,
        /// The trajectory as the safety gate passed it; sent as `TRAJ`, `PT` … and `END`.
        trajectory: SafeTrajectory,
    },
    /// Execute the uploaded trajectory.
    Start {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
        /// What the motion is for.
        motion: Motion,
    },
    /// Stop the arm now (controlled stop, the session goes on).
    Stop {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// Protective stop (software e-stop).
    EStop {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// Reset after a released e-stop.
    Reset {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
}

/// What a motion is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Motion {
    /// The pouring trajectory of trial n.
    Trial(usize),
    /// Back to the start pose before a trial.
    Return,
}

/// A device command bound for the scale.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ScaleCommand {
    /// Tare (empty glass on the scale).
    Tare {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// Ask for a weight.
    Read {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
        /// `S` (wait for a stable value) or `SI` (the value now): the config's `scale.mode`.
        mode: ReadMode,
    },
}

/// Why a trial was given up before it moved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GivenUp {
    /// Index of the trial, from 0 (the operator sees it plus 1).
    pub trial: usize,
    /// Attempts that failed the tilt check.
    pub tilt_failures: u32,
    /// Attempts the safety gate refused.
    pub gate_refusals: u32,
}

/// Notices for the shell: things to do or show that are no device command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Notice {
    /// Save the session file now, then report `ShellEvent::Saved` / `SaveFailed` with
    /// this id. No motion is commanded until the save is confirmed.
    Save {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// The learners were updated at the end of an epoch.
    LearnersUpdated {
        /// The epoch just finished, from 0 (as in its `EpochSnapshot`).
        epoch: usize,
        /// Its test cost (g).
        test_cost_g: Option<f64>,
    },
    /// No trajectory passed the tilt check and the gate; the trial was skipped.
    TrialGivenUp(GivenUp),
    /// The session holds before the next trial.
    Paused,
    /// All epochs are done.
    Finished,
    /// The operator aborted; the saved file resumes.
    Aborted,
}

/// What the shell must do, by destination.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Command {
    /// To the robot bridge.
    Robot(RobotCommand),
    /// To the scale driver: a tare or a read, answered by a [`ScaleEvent`].
    Scale(ScaleCommand),
    /// To the operator: a prompt to show; the answer names its id.
    Operator(Prompt),
    /// To the shell itself: a save to carry out (answered by a [`ShellEvent`]) or news to show.
    Notice(Notice),
}

impl Command {
    /// True for commands that make the arm move (upload or start).
    pub fn is_motion(&self) -> bool {
        matches!(self, Command::Robot(RobotCommand::Upload { .. } | RobotCommand::Start { .. }))
    }
}
