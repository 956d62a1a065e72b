//! The PA-10 bridge line protocol (`hardware/PROTOCOL.md`): message types, their encoding
//! as one ASCII line each, strict parsers for both directions, the error and fault codes,
//! and a [`LineBuffer`] that cuts a byte stream into lines with a length cap.
//!
//! Encoding is [`Display`](std::fmt::Display): one line without its terminator (the sender
//! appends `\n`). Numbers are written with Rust's shortest round-trip form (`{:?}` of an
//! `f64`), so a value parses back to the very same `f64`. Encoding does not check values:
//! a non-finite number is written as `NaN`/`inf`, which every parser refuses (the bridge
//! simulator uses that to inject a bad line). Free text (the tail of `ERR`, `FAULT`,
//! `REJECTED`, `WELCOME`) is made printable ASCII and cut so that the line fits
//! [`MAX_LINE_BYTES`].
//!
//! The parsers never panic; they refuse a line that is too long, empty, not printable
//! ASCII, has double or stray spaces between fields, names an unknown message, has the
//! wrong number of fields, or holds a number that is malformed or not finite, with a
//! [`ProtocolError`] naming the message, the field and the token.
//!
//! ## What this module does not do
//!
//! No I/O, no clock and no state beyond the [`LineBuffer`]: who sends what when (the
//! handshake, heartbeats, the watchdog, the safety re-check) is the client's
//! ([`crate::robot`]) and the bridge's ([`crate::sim_bridge`]) business. It does not check
//! that a trajectory is safe; [`encode_upload`] takes a [`SafeTrajectory`] the caller has
//! re-checked.

use std::fmt;

use crate::framing::{Endings, FrameError, Framing, LineFramer};
use pourlab::session::fault::FaultKind;
use pourlab::session::protocol::RequestId;
use pourlab::session::safety::{AxisLimits, Pose, SafeTrajectory, SafetyLimits};
use pourlab::task::Range;

/// The highest version of the protocol this crate speaks: 2 adds the joint path to an
/// upload (`JT` after every `PT`) and the joint state (`JOINTS`) to the bridge's reports.
pub const PROTOCOL_VERSION: u32 = 2;

/// The version without joints (Cartesian samples only; the bridge does its own inverse
/// kinematics): what a client without an arm model speaks, and what a version-2 client
/// falls back to when a bridge refuses version 2.
pub const CARTESIAN_VERSION: u32 = 1;

/// Joint angles (rad), S1 … W2.
pub type Joints = pourlab::kinematics::Joints;

/// Longest line either side may send, in bytes, without its `\n` or `\r\n` terminator.
pub const MAX_LINE_BYTES: usize = 512;

/// Longest token quoted in an error message (longer ones are cut and marked `…`).
const QUOTE_BYTES: usize = 40;

/// The mode the bridge reports in `STATE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ArmMode {
    /// Connected, drives off: `ENABLE` first.
    Disabled,
    /// Enabled and idle: a trajectory may be uploaded and started.
    Ready,
    /// Executing a started trajectory; `DONE` or `STOPPED` brings it back to `READY`.
    Moving,
    /// Holding after a fault; `READY` follows when the fault has cleared.
    Fault,
    /// Emergency stop: holding, refusing motion until `RESET`.
    EStop,
}

impl ArmMode {
    /// Every mode, for [`ArmMode::from_token`] and tests.
    pub const ALL: [ArmMode; 5] = [Self::Disabled, Self::Ready, Self::Moving, Self::Fault, Self::EStop];

    /// Its token on the wire.
    pub const fn token(self) -> &'static str {
        match self {
            Self::Disabled => "DISABLED",
            Self::Ready => "READY",
            Self::Moving => "MOVING",
            Self::Fault => "FAULT",
            Self::EStop => "ESTOP",
        }
    }

    /// The mode of a token.
    pub fn from_token(token: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.token() == token)
    }
}

/// Why the bridge refused a request or a line (`ERR <id|-> <CODE> <text>`,
/// `REJECTED <id> <CODE> <text>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorCode {
    /// Malformed line, unknown message, wrong number of fields, or an upload interrupted
    /// by another message.
    Syntax,
    /// A line longer than [`MAX_LINE_BYTES`].
    Overlong,
    /// The protocol version in `HELLO` is not spoken.
    Version,
    /// Not allowed in this mode (before `HELLO`, while disabled or holding after a fault,
    /// `RESET` without an e-stop).
    State,
    /// A motion is running.
    Busy,
    /// The e-stop is active: `RESET` first.
    EStop,
    /// Outside the bridge's workspace box, tilt range, speed or acceleration limits, or
    /// not in the bridge's x plane.
    Limit,
    /// The first sample is not at `t = 0`, time does not increase strictly, a sample is
    /// off the `k·dt_s` grid, or `dt_s` is not > 0.
    TimeOrder,
    /// The first sample is not at the arm's current pose (within tolerance).
    StartPose,
    /// A number is NaN or infinite.
    NonFinite,
    /// The samples do not match `TRAJ`'s count, index or id.
    Count,
    /// Fewer than 2 samples.
    Empty,
    /// More samples or a longer duration than the bridge allows.
    TooLong,
    /// `START` without an accepted trajectory.
    NoTrajectory,
}

impl ErrorCode {
    /// Every code, for [`ErrorCode::from_token`] and tests.
    pub const ALL: [ErrorCode; 14] = [
        Self::Syntax,
        Self::Overlong,
        Self::Version,
        Self::State,
        Self::Busy,
        Self::EStop,
        Self::Limit,
        Self::TimeOrder,
        Self::StartPose,
        Self::NonFinite,
        Self::Count,
        Self::Empty,
        Self::TooLong,
        Self::NoTrajectory,
    ];

    /// Its token on the wire.
    pub const fn token(self) -> &'static str {
        match self {
            Self::Syntax => "SYNTAX",
            Self::Overlong => "OVERLONG",
            Self::Version => "VERSION",
            Self::State => "STATE",
            Self::Busy => "BUSY",
            Self::EStop => "ESTOP",
            Self::Limit => "LIMIT",
            Self::TimeOrder => "TIME_ORDER",
            Self::StartPose => "START_POSE",
            Self::NonFinite => "NON_FINITE",
            Self::Count => "COUNT",
            Self::Empty => "EMPTY",
            Self::TooLong => "TOO_LONG",
            Self::NoTrajectory => "NO_TRAJECTORY",
        }
    }

    /// The code of a token.
    pub fn from_token(token: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.token() == token)
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.token())
    }
}

/// A fault of the arm or the bridge (`FAULT <id|-> <CODE> <text>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FaultCode {
    /// A servo amplifier alarm.
    ServoAlarm,
    /// A joint's limit switch.
    LimitSwitch,
    /// The deadman switch was released.
    Deadman,
    /// The arm could not follow the trajectory (tracking error beyond tolerance).
    TrackingError,
    /// The bridge's heartbeat watchdog: the client was silent too long.
    Watchdog,
    /// Any other fault of the controller or the bridge (its link to the servos, its model).
    Controller,
}

impl FaultCode {
    /// Every code, for [`FaultCode::from_token`] and tests.
    pub const ALL: [FaultCode; 6] =
        [Self::ServoAlarm, Self::LimitSwitch, Self::Deadman, Self::TrackingError, Self::Watchdog, Self::Controller];

    /// Its token on the wire.
    pub const fn token(self) -> &'static str {
        match self {
            Self::ServoAlarm => "SERVO_ALARM",
            Self::LimitSwitch => "LIMIT_SWITCH",
            Self::Deadman => "DEADMAN",
            Self::TrackingError => "TRACKING_ERROR",
            Self::Watchdog => "WATCHDOG",
            Self::Controller => "CONTROLLER",
        }
    }

    /// The code of a token.
    pub fn from_token(token: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.token() == token)
    }

    /// The session's fault kind: [`FaultKind::Watchdog`] for the watchdog, otherwise
    /// [`FaultKind::RobotFault`].
    pub const fn kind(self) -> FaultKind {
        match self {
            Self::Watchdog => FaultKind::Watchdog,
            Self::ServoAlarm | Self::LimitSwitch | Self::Deadman | Self::TrackingError | Self::Controller => {
                FaultKind::RobotFault
            }
        }
    }
}

impl fmt::Display for FaultCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.token())
    }
}

/// A line from the client to the bridge.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientMsg {
    /// `HELLO <id> <version>`: opens the conversation; answered by `WELCOME` or
    /// `ERR <id> VERSION`.
    Hello {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
        /// Protocol version the client speaks.
        version: u32,
    },
    /// `LIMITS <id>`: asks for the bridge's own limits.
    Limits {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// `STATE <id>`: asks for the mode and pose.
    State {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// `ENABLE <id>`: drives on (from `DISABLED`).
    Enable {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// `DISABLE <id>`: drives off (when not moving).
    Disable {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// `TRAJ <id> <n> <dt_s> <x_m>`: an upload of `n` samples follows, then `END <id>`.
    Traj {
        /// Request id of the upload.
        id: RequestId,
        /// Number of `PT` lines that follow.
        n: u64,
        /// Time between samples (s): > 0, and sample `k` must be at `k·dt_s` (`TIME_ORDER`).
        dt_s: f64,
        /// The fixed x of the wrist plane (m).
        x_m: f64,
    },
    /// `PT <id> <k> <t_s> <y_m> <z_m> <phi_rad>`: sample `k` (from 0) of upload `id`.
    Pt {
        /// Request id of the upload.
        id: RequestId,
        /// Index of the sample, from 0.
        k: u64,
        /// Time of the sample (s).
        t_s: f64,
        /// Wrist side displacement (m).
        y_m: f64,
        /// Wrist height (m); outside the bridge's z range the upload is refused (`LIMIT`).
        z_m: f64,
        /// Bottle tilt (rad); outside the bridge's tilt range the upload is refused (`LIMIT`).
        phi_rad: f64,
    },
    /// `JT <id> <k> <q1> … <q7>` (version 2): the joints (rad) of sample `k` of upload
    /// `id`, right after its `PT`.
    Jt {
        /// Request id of the upload.
        id: RequestId,
        /// Index of the sample, from 0.
        k: u64,
        /// S1 … W2 (rad).
        joints_rad: Joints,
    },
    /// `END <id>`: the upload is complete; answered by `ACCEPTED` or `REJECTED`.
    End {
        /// Request id of the upload.
        id: RequestId,
    },
    /// `START <id>`: execute the accepted trajectory.
    Start {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// `STOP <id>`: controlled stop now; answered by `STOPPED` (also when idle).
    Stop {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// `ESTOP <id>`: protective stop; accepted in every state, even before `HELLO`.
    EStop {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// `RESET <id>`: reset after a released e-stop; answered by `RELEASED`.
    Reset {
        /// The request's id, which every reply to it echoes.
        id: RequestId,
    },
    /// `HB <seq>`: heartbeat, about every 0.1 s and unanswered; it feeds the bridge's watchdog.
    Heartbeat {
        /// Sequence number (the sender's own count).
        seq: u64,
    },
}

impl ClientMsg {
    /// The request id the line carries (none for a heartbeat).
    pub fn id(&self) -> Option<RequestId> {
        match self {
            Self::Hello { id, .. }
            | Self::Limits { id }
            | Self::State { id }
            | Self::Enable { id }
            | Self::Disable { id }
            | Self::Traj { id, .. }
            | Self::Pt { id, .. }
            | Self::Jt { id, .. }
            | Self::End { id }
            | Self::Start { id }
            | Self::Stop { id }
            | Self::EStop { id }
            | Self::Reset { id } => Some(*id),
            Self::Heartbeat { .. } => None,
        }
    }

    /// The line's first word on the wire (`"TRAJ"` for a [`ClientMsg::Traj`]).
    pub fn keyword(&self) -> &'static str {
        match self {
            Self::Hello { .. } => "HELLO",
            Self::Limits { .. } => "LIMITS",
            Self::State { .. } => "STATE",
            Self::Enable { .. } => "ENABLE",
            Self::Disable { .. } => "DISABLE",
            Self::Traj { .. } => "TRAJ",
            Self::Pt { .. } => "PT",
            Self::Jt { .. } => "JT",
            Self::End { .. } => "END",
            Self::Start { .. } => "START",
            Self::Stop { .. } => "STOP",
            Self::EStop { .. } => "ESTOP",
            Self::Reset { .. } => "RESET",
            Self::Heartbeat { .. } => "HB",
        }
    }
}

/// A line from the bridge to the client.
#[derive(Debug, Clone, PartialEq)]
pub enum BridgeMsg {
    /// `WELCOME <id> <version> [text]`: reply to `HELLO`; `text` describes the bridge.
    Welcome {
        /// The id of the `HELLO` this answers.
        id: RequestId,
        /// Protocol version the bridge speaks (equal to the client's).
        version: u32,
        /// What the bridge is (free text, may be empty).
        text: String,
    },
    /// `LIMITS <id> <y_min> <y_max> <z_min> <z_max> <phi_min> <phi_max> <v_y> <v_z> <v_phi>
    /// <a_y> <a_z> <a_phi> <start_tol_m> <start_tol_rad> <max_duration_s> <max_samples>`:
    /// the bridge's own limits.
    Limits {
        /// The `LIMITS` request's id.
        id: RequestId,
        /// The limits the bridge enforces.
        limits: SafetyLimits,
    },
    /// `STATE <id> <mode> <y_m> <z_m> <phi_rad>`: reply to `STATE`.
    State {
        /// The id of the `STATE` request this answers.
        id: RequestId,
        /// The bridge's mode now (a bridge must not report `MOVING` to a new connection).
        mode: ArmMode,
        /// The arm's pose now.
        pose: Pose,
    },
    /// `ENABLED <id>`: reply to `ENABLE`.
    Enabled {
        /// The id of the `ENABLE` this answers.
        id: RequestId,
    },
    /// `DISABLED <id>`: reply to `DISABLE`.
    Disabled {
        /// The id of the `DISABLE` this answers.
        id: RequestId,
    },
    /// `ACCEPTED <id>`: the upload passed the bridge's checks.
    Accepted {
        /// The id of the upload (`TRAJ` … `END`) that passed.
        id: RequestId,
    },
    /// `REJECTED <id> <code> [text]`: the upload failed the bridge's checks.
    Rejected {
        /// The id of the refused upload (also of an unfinished one a new `TRAJ` replaced).
        id: RequestId,
        /// The first problem found (`LIMIT`, `START_POSE`, …; `SYNTAX` for an interrupted upload).
        code: ErrorCode,
        /// The bridge's explanation, printable ASCII; may be empty.
        text: String,
    },
    /// `STARTED <id>`: motion began.
    Started {
        /// The id of the `START` whose motion began.
        id: RequestId,
    },
    /// `PROGRESS <id> <t_s> <y_m> <z_m> <phi_rad>`: where the arm is during a motion.
    Progress {
        /// The id of the `START` whose motion this is.
        id: RequestId,
        /// Time into the trajectory (s).
        t_s: f64,
        /// The arm's pose at `t_s`; the last one before a `FAULT` or `ESTOP` is where it holds.
        pose: Pose,
    },
    /// `DONE <id> <y_m> <z_m> <phi_rad>`: the trajectory ran to its end.
    Done {
        /// The id of the `START` whose trajectory ran to its end.
        id: RequestId,
        /// Pose at the end.
        pose: Pose,
    },
    /// `STOPPED <id> <y_m> <z_m> <phi_rad>`: reply to `STOP`.
    Stopped {
        /// The id of the `STOP` this answers (answered also when the arm was idle).
        id: RequestId,
        /// Where the arm holds.
        pose: Pose,
    },
    /// `ESTOP <id|->`: the e-stop took effect (the id of the `ESTOP` that caused it, `-`
    /// for the arm's own button or circuit).
    EStop {
        /// The request that caused it, if any.
        id: Option<RequestId>,
    },
    /// `RELEASED <id>`: reply to `RESET`; the client then asks `STATE`.
    Released {
        /// The id of the `RESET` this answers.
        id: RequestId,
    },
    /// `READY`: a fault has cleared; the arm may move again.
    Ready,
    /// `FAULT <id|-> <code> [text]`: a fault of the arm or the bridge; the arm holds.
    Fault {
        /// The request it belongs to (the running `START`), if any.
        id: Option<RequestId>,
        /// Which fault; [`FaultCode::kind`] gives the session's fault kind.
        code: FaultCode,
        /// The bridge's description, printable ASCII; may be empty.
        text: String,
    },
    /// `ERR <id|-> <code> [text]`: a request or a line was refused (`-`: the line's id
    /// could not be read).
    Err {
        /// The refused request, if its id could be read.
        id: Option<RequestId>,
        /// Why the request or line was refused (`SYNTAX`, `STATE`, `BUSY`, `ESTOP`, …).
        code: ErrorCode,
        /// The bridge's explanation, printable ASCII; may be empty.
        text: String,
    },
    /// `JOINTS <id|-> <q1> … <q7>` (version 2): the arm's joints (rad) now, right after
    /// the `STATE`, `PROGRESS`, `DONE` or `STOPPED` it belongs to (that line's id; `-`
    /// for an unsolicited report).
    Joints {
        /// The id of the report it follows, if any.
        id: Option<RequestId>,
        /// S1 … W2 (rad).
        joints_rad: Joints,
    },
    /// `HB <seq>`: heartbeat, about every 0.1 s; a silent bridge trips the client's watchdog.
    Heartbeat {
        /// Sequence number (the bridge's own count).
        seq: u64,
    },
}

/// The one list of which bridge messages carry which kind of request id, for
/// [`BridgeMsg::id`] and [`BridgeMsg::with_id`]: `required` runs with `$id` bound to the id
/// of a message that always has one, `optional` with `$id` bound to the `Option` of one
/// that may (`-` on the wire), `none` for a message without.
macro_rules! match_request_id {
    ($msg:expr, |$id:ident| required => $required:expr, optional => $optional:expr, none => $none:expr $(,)?) => {
        match $msg {
            BridgeMsg::Welcome { id: $id, .. }
            | BridgeMsg::Limits { id: $id, .. }
            | BridgeMsg::State { id: $id, .. }
            | BridgeMsg::Enabled { id: $id }
            | BridgeMsg::Disabled { id: $id }
            | BridgeMsg::Accepted { id: $id }
            | BridgeMsg::Rejected { id: $id, .. }
            | BridgeMsg::Started { id: $id }
            | BridgeMsg::Progress { id: $id, .. }
            | BridgeMsg::Done { id: $id, .. }
            | BridgeMsg::Stopped { id: $id, .. }
            | BridgeMsg::Released { id: $id } => $required,
            BridgeMsg::EStop { id: $id }
            | BridgeMsg::Fault { id: $id, .. }
            | BridgeMsg::Err { id: $id, .. }
            | BridgeMsg::Joints { id: $id, .. } => $optional,
            BridgeMsg::Ready | BridgeMsg::Heartbeat { .. } => $none,
        }
    };
}

impl BridgeMsg {
    /// The request id the line carries, if any.
    pub fn id(&self) -> Option<RequestId> {
        match_request_id!(self, |id| required => Some(*id), optional => *id, none => None)
    }

    /// The line's first word on the wire (`"DONE"` for a [`BridgeMsg::Done`]).
    pub fn keyword(&self) -> &'static str {
        match self {
            Self::Welcome { .. } => "WELCOME",
            Self::Limits { .. } => "LIMITS",
            Self::State { .. } => "STATE",
            Self::Enabled { .. } => "ENABLED",
            Self::Disabled { .. } => "DISABLED",
            Self::Accepted { .. } => "ACCEPTED",
            Self::Rejected { .. } => "REJECTED",
            Self::Started { .. } => "STARTED",
            Self::Progress { .. } => "PROGRESS",
            Self::Done { .. } => "DONE",
            Self::Stopped { .. } => "STOPPED",
            Self::EStop { .. } => "ESTOP",
            Self::Released { .. } => "RELEASED",
            Self::Ready => "READY",
            Self::Fault { .. } => "FAULT",
            Self::Err { .. } => "ERR",
            Self::Joints { .. } => "JOINTS",
            Self::Heartbeat { .. } => "HB",
        }
    }

    /// This message with its request id replaced by `id` (fault injection: a wrong id).
    /// Messages without an id are returned unchanged.
    pub fn with_id(mut self, new: RequestId) -> Self {
        match_request_id!(&mut self,
            |id| required => *id = new,
            optional => {
                if id.is_some() {
                    *id = Some(new);
                }
            },
            none => {},
        );
        self
    }
}

/// A line that could not be read. Every variant names what and where.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// The line is longer than [`MAX_LINE_BYTES`] (terminator not counted).
    #[error("line of {len} bytes is longer than the maximum {max} bytes")]
    Overlong {
        /// Its length in bytes (at least this many when cut while streaming).
        len: usize,
        /// The cap it broke (bytes): [`MAX_LINE_BYTES`], or a [`LineBuffer`]'s own.
        max: usize,
    },
    /// The line is empty.
    #[error("empty line")]
    Empty,
    /// A byte that is not printable ASCII (0x20–0x7e).
    #[error("byte {index} of the line is 0x{byte:02x}, not printable ASCII")]
    NotPrintable {
        /// Its position in the line (from 0).
        index: usize,
        /// The offending byte: a control character, or 0x7f and above.
        byte: u8,
    },
    /// The first word is no message of this direction.
    #[error("unknown message `{word}`")]
    UnknownMessage {
        /// The word (cut if long).
        word: String,
    },
    /// The wrong number of fields.
    #[error("`{message}` takes `{usage}`, got {got} field(s)")]
    Arity {
        /// Keyword of the line whose field count is wrong (`"PT"`).
        message: &'static str,
        /// The line's expected form, e.g. `PT <id> <k> <t_s> <y_m> <z_m> <phi_rad>`.
        usage: &'static str,
        /// How many fields followed the keyword.
        got: usize,
    },
    /// Two spaces in a row, or a space at the start or end.
    #[error("`{message}`: empty field at byte {index} (fields are separated by single spaces)")]
    Spacing {
        /// Keyword of the line with the empty field.
        message: &'static str,
        /// Byte position of the empty field.
        index: usize,
    },
    /// A field that is not what it should be.
    #[error("`{message}` field `{field}` is `{token}`, not {expected}")]
    BadField {
        /// Keyword of the line with the bad field.
        message: &'static str,
        /// The field's name as in the usage (`"k"`, `"dt_s"`, `"code"`).
        field: &'static str,
        /// The token (cut if long).
        token: String,
        /// What the field should hold, in words (`"an unsigned integer"`).
        expected: &'static str,
    },
    /// A number that is NaN or infinite (or overflows to infinity).
    #[error("`{message}` field `{field}` is `{token}`, not a finite number")]
    NonFinite {
        /// Keyword of the line with the non-finite number.
        message: &'static str,
        /// The field's name as in the usage (`"z_m"`).
        field: &'static str,
        /// The token (cut if long).
        token: String,
    },
}

impl ProtocolError {
    /// The code a bridge answers this error with (`ERR <id|-> <code> <text>`).
    pub fn code(&self) -> ErrorCode {
        match self {
            Self::Overlong { .. } => ErrorCode::Overlong,
            Self::NonFinite { .. } => ErrorCode::NonFinite,
            Self::Empty
            | Self::NotPrintable { .. }
            | Self::UnknownMessage { .. }
            | Self::Arity { .. }
            | Self::Spacing { .. }
            | Self::BadField { .. } => ErrorCode::Syntax,
        }
    }
}

// ---------------------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------------------

/// An `f64` in its shortest round-trip form (`0.1`, `-0.45`, `1e-7`).
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.0)
    }
}

/// Seven joint angles, space-separated, each exactly (shortest round-trip form).
struct JointFields<'a>(&'a Joints);

impl fmt::Display for JointFields<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, q) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(" ")?;
            }
            write!(f, "{}", Num(*q))?;
        }
        Ok(())
    }
}

/// `-` or the id.
struct OptId(Option<RequestId>);

impl fmt::Display for OptId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(id) => write!(f, "{}", id.0),
            None => f.write_str("-"),
        }
    }
}

struct PoseFields<'a>(&'a Pose);

impl fmt::Display for PoseFields<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {} {}", Num(self.0.y_m), Num(self.0.z_m), Num(self.0.phi_rad))
    }
}

/// Makes `text` printable ASCII (a few common symbols spelt out, others `?`) and cuts it
/// to `max` bytes.
pub fn sanitize_text(text: &str, max: usize) -> String {
    let mut out = String::with_capacity(text.len().min(max));
    for c in text.chars() {
        let piece: &str = match c {
            ' '..='~' => {
                let mut buf = [0u8; 4];
                let s: &str = c.encode_utf8(&mut buf);
                if out.len() + s.len() > max {
                    break;
                }
                out.push_str(s);
                continue;
            }
            '²' => "^2",
            'φ' => "phi",
            '·' => "*",
            '—' | '–' | '−' => "-",
            '…' => "...",
            '≥' => ">=",
            '≤' => "<=",
            '\t' | '\n' | '\r' => " ",
            _ => "?",
        };
        if out.len() + piece.len() > max {
            break;
        }
        out.push_str(piece);
    }
    out
}

/// Writes `prefix` and, if `text` is not empty, a space and `text` made to fit the line.
fn with_text(f: &mut fmt::Formatter<'_>, prefix: &str, text: &str) -> fmt::Result {
    f.write_str(prefix)?;
    if text.is_empty() {
        return Ok(());
    }
    let room = MAX_LINE_BYTES.saturating_sub(prefix.len() + 1);
    write!(f, " {}", sanitize_text(text, room))
}

impl fmt::Display for ClientMsg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let k = self.keyword();
        match self {
            Self::Hello { id, version } => write!(f, "{k} {} {version}", id.0),
            Self::Limits { id }
            | Self::State { id }
            | Self::Enable { id }
            | Self::Disable { id }
            | Self::End { id }
            | Self::Start { id }
            | Self::Stop { id }
            | Self::EStop { id }
            | Self::Reset { id } => write!(f, "{k} {}", id.0),
            Self::Traj { id, n, dt_s, x_m } => write!(f, "{k} {} {n} {} {}", id.0, Num(*dt_s), Num(*x_m)),
            Self::Pt { id, k: index, t_s, y_m, z_m, phi_rad } => {
                write!(f, "{k} {} {index} {} {} {} {}", id.0, Num(*t_s), Num(*y_m), Num(*z_m), Num(*phi_rad))
            }
            Self::Jt { id, k: index, joints_rad } => write!(f, "{k} {} {index} {}", id.0, JointFields(joints_rad)),
            Self::Heartbeat { seq } => write!(f, "{k} {seq}"),
        }
    }
}

impl fmt::Display for BridgeMsg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let k = self.keyword();
        match self {
            Self::Welcome { id, version, text } => with_text(f, &format!("{k} {} {version}", id.0), text),
            Self::Limits { id, limits: l } => write!(
                f,
                "{k} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {}",
                id.0,
                Num(l.y_m.min),
                Num(l.y_m.max),
                Num(l.z_m.min),
                Num(l.z_m.max),
                Num(l.phi_rad.min),
                Num(l.phi_rad.max),
                Num(l.max_speed.y),
                Num(l.max_speed.z),
                Num(l.max_speed.phi),
                Num(l.max_accel.y),
                Num(l.max_accel.z),
                Num(l.max_accel.phi),
                Num(l.start_tolerance_m),
                Num(l.start_tolerance_rad),
                Num(l.max_duration_s),
                l.max_samples
            ),
            Self::State { id, mode, pose } => write!(f, "{k} {} {} {}", id.0, mode.token(), PoseFields(pose)),
            Self::Enabled { id }
            | Self::Disabled { id }
            | Self::Accepted { id }
            | Self::Started { id }
            | Self::Released { id } => write!(f, "{k} {}", id.0),
            Self::Rejected { id, code, text } => with_text(f, &format!("{k} {} {code}", id.0), text),
            Self::Progress { id, t_s, pose } => write!(f, "{k} {} {} {}", id.0, Num(*t_s), PoseFields(pose)),
            Self::Done { id, pose } | Self::Stopped { id, pose } => write!(f, "{k} {} {}", id.0, PoseFields(pose)),
            Self::EStop { id } => write!(f, "{k} {}", OptId(*id)),
            Self::Ready => f.write_str(k),
            Self::Fault { id, code, text } => with_text(f, &format!("{k} {} {code}", OptId(*id)), text),
            Self::Err { id, code, text } => with_text(f, &format!("{k} {} {code}", OptId(*id)), text),
            Self::Joints { id, joints_rad } => write!(f, "{k} {} {}", OptId(*id), JointFields(joints_rad)),
            Self::Heartbeat { seq } => write!(f, "{k} {seq}"),
        }
    }
}

/// Every line of one upload: `TRAJ <id> <n> <dt_s> <x_m>`, `n` lines
/// `PT <id> <k> <t_s> <y_m> <z_m> <phi_rad>` — each followed by its `JT <id> <k> <q1> …
/// <q7>` when `with_joints` is set and the trajectory carries its checked joint path —
/// then `END <id>`.
pub fn encode_upload(id: RequestId, x_m: f64, traj: &SafeTrajectory, with_joints: bool) -> Vec<String> {
    let samples = traj.samples();
    let joints = traj.joints().filter(|_| with_joints).map(|p| &p.joints_rad);
    let mut lines = Vec::with_capacity(samples.len() * if joints.is_some() { 2 } else { 1 } + 2);
    lines.push(ClientMsg::Traj { id, n: samples.len() as u64, dt_s: traj.dt_s(), x_m }.to_string());
    for (k, s) in samples.iter().enumerate() {
        lines.push(ClientMsg::Pt { id, k: k as u64, t_s: s[0], y_m: s[1], z_m: s[2], phi_rad: s[3] }.to_string());
        if let Some(q) = joints.and_then(|j| j.get(k)) {
            lines.push(ClientMsg::Jt { id, k: k as u64, joints_rad: *q }.to_string());
        }
    }
    lines.push(ClientMsg::End { id }.to_string());
    lines
}

// ---------------------------------------------------------------------------------------
// Parsing
// ---------------------------------------------------------------------------------------

/// `token`, cut to [`QUOTE_BYTES`] (at a character boundary) for an error message.
fn quote(token: &str) -> String {
    if token.len() <= QUOTE_BYTES {
        return token.to_string();
    }
    let mut end = QUOTE_BYTES;
    while !token.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &token[..end])
}

/// Strips one `\n` and then one `\r` at the end, and checks length and bytes.
fn clean(line: &str) -> Result<&str, ProtocolError> {
    let line = line.strip_suffix('\n').unwrap_or(line);
    let line = line.strip_suffix('\r').unwrap_or(line);
    if line.len() > MAX_LINE_BYTES {
        return Err(ProtocolError::Overlong { len: line.len(), max: MAX_LINE_BYTES });
    }
    if line.is_empty() {
        return Err(ProtocolError::Empty);
    }
    if let Some((index, &byte)) = line.as_bytes().iter().enumerate().find(|(_, b)| !(b' '..=b'~').contains(*b)) {
        return Err(ProtocolError::NotPrintable { index, byte });
    }
    Ok(line)
}

/// The fields of one line after its keyword.
struct Fields<'a> {
    message: &'static str,
    fields: Vec<&'a str>,
    text: &'a str,
}

/// Splits `rest` (after the keyword and its space, at byte `offset` of the line) into
/// `n` fields, and the rest as free text when `text` is set.
fn fields<'a>(
    message: &'static str,
    usage: &'static str,
    rest: Option<&'a str>,
    offset: usize,
    n: usize,
    text: bool,
) -> Result<Fields<'a>, ProtocolError> {
    let mut out = Fields { message, fields: Vec::with_capacity(n), text: "" };
    let Some(rest) = rest else {
        return if n == 0 { Ok(out) } else { Err(ProtocolError::Arity { message, usage, got: 0 }) };
    };
    if n == 0 && !text {
        // Something follows a keyword that takes nothing.
        let got = rest.split(' ').count();
        return Err(ProtocolError::Arity { message, usage, got });
    }
    let mut at = offset;
    let mut remaining = rest;
    for i in 0..n {
        let (token, tail) = match remaining.split_once(' ') {
            Some((t, tail)) => (t, Some(tail)),
            None => (remaining, None),
        };
        if token.is_empty() {
            return Err(ProtocolError::Spacing { message, index: at });
        }
        out.fields.push(token);
        at += token.len() + 1;
        match tail {
            Some(tail) if i + 1 < n => remaining = tail,
            Some(tail) => {
                if text {
                    out.text = tail;
                } else {
                    let extra = tail.split(' ').count();
                    return Err(ProtocolError::Arity { message, usage, got: n + extra });
                }
            }
            None if i + 1 < n => return Err(ProtocolError::Arity { message, usage, got: i + 1 }),
            None => {}
        }
    }
    Ok(out)
}

impl Fields<'_> {
    fn token(&self, i: usize) -> &str {
        self.fields.get(i).copied().unwrap_or("")
    }

    fn bad(&self, i: usize, field: &'static str, expected: &'static str) -> ProtocolError {
        ProtocolError::BadField { message: self.message, field, token: quote(self.token(i)), expected }
    }

    fn u64(&self, i: usize, field: &'static str) -> Result<u64, ProtocolError> {
        let t = self.token(i);
        if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
            return Err(self.bad(i, field, "an unsigned integer"));
        }
        t.parse().map_err(|_| self.bad(i, field, "an integer below 2^64"))
    }

    fn id(&self, i: usize) -> Result<RequestId, ProtocolError> {
        self.u64(i, "id").map(RequestId)
    }

    fn opt_id(&self, i: usize) -> Result<Option<RequestId>, ProtocolError> {
        if self.token(i) == "-" {
            Ok(None)
        } else {
            self.u64(i, "id").map(|n| Some(RequestId(n))).map_err(|_| self.bad(i, "id", "an unsigned integer or `-`"))
        }
    }

    fn f64(&self, i: usize, field: &'static str) -> Result<f64, ProtocolError> {
        let t = self.token(i);
        let lower = t.to_ascii_lowercase();
        let nonfinite = || ProtocolError::NonFinite { message: self.message, field, token: quote(t) };
        if ["nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"]
            .contains(&lower.as_str())
        {
            return Err(nonfinite());
        }
        if !is_decimal(t) {
            return Err(self.bad(i, field, "a decimal number"));
        }
        let x: f64 = t.parse().map_err(|_| self.bad(i, field, "a decimal number"))?;
        if x.is_finite() { Ok(x) } else { Err(nonfinite()) }
    }

    fn joints(&self, i: usize) -> Result<Joints, ProtocolError> {
        const NAMES: [&str; 7] = ["q1", "q2", "q3", "q4", "q5", "q6", "q7"];
        let mut q = [0.0; 7];
        for (k, v) in q.iter_mut().enumerate() {
            *v = self.f64(i + k, NAMES[k])?;
        }
        Ok(q)
    }

    fn pose(&self, i: usize) -> Result<Pose, ProtocolError> {
        Ok(Pose::new(self.f64(i, "y_m")?, self.f64(i + 1, "z_m")?, self.f64(i + 2, "phi_rad")?))
    }

    fn text(&self) -> String {
        self.text.to_string()
    }
}

/// True if `t` is a plain decimal, `-?digits(.digits)?([eE][+-]?digits)?`: no `+`, no `.5`.
fn is_decimal(t: &str) -> bool {
    let b = t.as_bytes();
    let mut i = 0;
    let digits = |i: &mut usize| {
        let start = *i;
        while *i < b.len() && b[*i].is_ascii_digit() {
            *i += 1;
        }
        *i > start
    };
    if b.first() == Some(&b'-') {
        i += 1;
    }
    if !digits(&mut i) {
        return false;
    }
    if i < b.len() && b[i] == b'.' {
        i += 1;
        if !digits(&mut i) {
            return false;
        }
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        i += 1;
        if i < b.len() && (b[i] == b'+' || b[i] == b'-') {
            i += 1;
        }
        if !digits(&mut i) {
            return false;
        }
    }
    i == b.len()
}

/// Keyword and the rest of a cleaned line (`None` when nothing follows the keyword), and
/// the byte offset of the rest.
fn keyword(line: &str) -> (&str, Option<&str>, usize) {
    match line.split_once(' ') {
        Some((k, rest)) => (k, Some(rest), k.len() + 1),
        None => (line, None, line.len()),
    }
}

/// Reads one line from the client (a terminator at its end is allowed). Never panics.
pub fn parse_client(line: &str) -> Result<ClientMsg, ProtocolError> {
    let line = clean(line)?;
    let (word, rest, at) = keyword(line);
    let f = |message, usage, n| fields(message, usage, rest, at, n, false);
    Ok(match word {
        "HELLO" => {
            let x = f("HELLO", "HELLO <id> <version>", 2)?;
            let version = x.u64(1, "version")?;
            let version = u32::try_from(version).map_err(|_| x.bad(1, "version", "a version below 2^32"))?;
            ClientMsg::Hello { id: x.id(0)?, version }
        }
        "LIMITS" => ClientMsg::Limits { id: f("LIMITS", "LIMITS <id>", 1)?.id(0)? },
        "STATE" => ClientMsg::State { id: f("STATE", "STATE <id>", 1)?.id(0)? },
        "ENABLE" => ClientMsg::Enable { id: f("ENABLE", "ENABLE <id>", 1)?.id(0)? },
        "DISABLE" => ClientMsg::Disable { id: f("DISABLE", "DISABLE <id>", 1)?.id(0)? },
        "TRAJ" => {
            let x = f("TRAJ", "TRAJ <id> <n> <dt_s> <x_m>", 4)?;
            ClientMsg::Traj { id: x.id(0)?, n: x.u64(1, "n")?, dt_s: x.f64(2, "dt_s")?, x_m: x.f64(3, "x_m")? }
        }
        "JT" => {
            let x = f("JT", "JT <id> <k> <q1> <q2> <q3> <q4> <q5> <q6> <q7>", 9)?;
            ClientMsg::Jt { id: x.id(0)?, k: x.u64(1, "k")?, joints_rad: x.joints(2)? }
        }
        "PT" => {
            let x = f("PT", "PT <id> <k> <t_s> <y_m> <z_m> <phi_rad>", 6)?;
            ClientMsg::Pt {
                id: x.id(0)?,
                k: x.u64(1, "k")?,
                t_s: x.f64(2, "t_s")?,
                y_m: x.f64(3, "y_m")?,
                z_m: x.f64(4, "z_m")?,
                phi_rad: x.f64(5, "phi_rad")?,
            }
        }
        "END" => ClientMsg::End { id: f("END", "END <id>", 1)?.id(0)? },
        "START" => ClientMsg::Start { id: f("START", "START <id>", 1)?.id(0)? },
        "STOP" => ClientMsg::Stop { id: f("STOP", "STOP <id>", 1)?.id(0)? },
        "ESTOP" => ClientMsg::EStop { id: f("ESTOP", "ESTOP <id>", 1)?.id(0)? },
        "RESET" => ClientMsg::Reset { id: f("RESET", "RESET <id>", 1)?.id(0)? },
        "HB" => ClientMsg::Heartbeat { seq: f("HB", "HB <seq>", 1)?.u64(0, "seq")? },
        other => return Err(ProtocolError::UnknownMessage { word: quote(other) }),
    })
}

/// Reads one line from the bridge (a terminator at its end is allowed). Never panics.
pub fn parse_bridge(line: &str) -> Result<BridgeMsg, ProtocolError> {
    let line = clean(line)?;
    let (word, rest, at) = keyword(line);
    let f = |message, usage, n| fields(message, usage, rest, at, n, false);
    let t = |message, usage, n| fields(message, usage, rest, at, n, true);
    Ok(match word {
        "WELCOME" => {
            let x = t("WELCOME", "WELCOME <id> <version> [text]", 2)?;
            let version = x.u64(1, "version")?;
            let version = u32::try_from(version).map_err(|_| x.bad(1, "version", "a version below 2^32"))?;
            BridgeMsg::Welcome { id: x.id(0)?, version, text: x.text() }
        }
        "LIMITS" => {
            let x = f(
                "LIMITS",
                "LIMITS <id> <y_min> <y_max> <z_min> <z_max> <phi_min> <phi_max> <v_y> <v_z> <v_phi> <a_y> <a_z> \
                 <a_phi> <start_tol_m> <start_tol_rad> <max_duration_s> <max_samples>",
                17,
            )?;
            let max_samples = x.u64(16, "max_samples")?;
            let max_samples =
                usize::try_from(max_samples).map_err(|_| x.bad(16, "max_samples", "a count this machine can hold"))?;
            let limits = SafetyLimits {
                y_m: Range::new(x.f64(1, "y_min")?, x.f64(2, "y_max")?),
                z_m: Range::new(x.f64(3, "z_min")?, x.f64(4, "z_max")?),
                phi_rad: Range::new(x.f64(5, "phi_min")?, x.f64(6, "phi_max")?),
                max_speed: AxisLimits::new(x.f64(7, "v_y")?, x.f64(8, "v_z")?, x.f64(9, "v_phi")?),
                max_accel: AxisLimits::new(x.f64(10, "a_y")?, x.f64(11, "a_z")?, x.f64(12, "a_phi")?),
                start_tolerance_m: x.f64(13, "start_tol_m")?,
                start_tolerance_rad: x.f64(14, "start_tol_rad")?,
                max_duration_s: x.f64(15, "max_duration_s")?,
                max_samples,
                arm: None,
            };
            BridgeMsg::Limits { id: x.id(0)?, limits }
        }
        "STATE" => {
            let x = f("STATE", "STATE <id> <mode> <y_m> <z_m> <phi_rad>", 5)?;
            let mode = ArmMode::from_token(x.token(1))
                .ok_or_else(|| x.bad(1, "mode", "DISABLED, READY, MOVING, FAULT or ESTOP"))?;
            BridgeMsg::State { id: x.id(0)?, mode, pose: x.pose(2)? }
        }
        "ENABLED" => BridgeMsg::Enabled { id: f("ENABLED", "ENABLED <id>", 1)?.id(0)? },
        "DISABLED" => BridgeMsg::Disabled { id: f("DISABLED", "DISABLED <id>", 1)?.id(0)? },
        "ACCEPTED" => BridgeMsg::Accepted { id: f("ACCEPTED", "ACCEPTED <id>", 1)?.id(0)? },
        "REJECTED" => {
            let x = t("REJECTED", "REJECTED <id> <code> [text]", 2)?;
            BridgeMsg::Rejected { id: x.id(0)?, code: error_code(&x, 1)?, text: x.text() }
        }
        "STARTED" => BridgeMsg::Started { id: f("STARTED", "STARTED <id>", 1)?.id(0)? },
        "JOINTS" => {
            let x = f("JOINTS", "JOINTS <id|-> <q1> <q2> <q3> <q4> <q5> <q6> <q7>", 8)?;
            BridgeMsg::Joints { id: x.opt_id(0)?, joints_rad: x.joints(1)? }
        }
        "PROGRESS" => {
            let x = f("PROGRESS", "PROGRESS <id> <t_s> <y_m> <z_m> <phi_rad>", 5)?;
            BridgeMsg::Progress { id: x.id(0)?, t_s: x.f64(1, "t_s")?, pose: x.pose(2)? }
        }
        "DONE" => {
            let x = f("DONE", "DONE <id> <y_m> <z_m> <phi_rad>", 4)?;
            BridgeMsg::Done { id: x.id(0)?, pose: x.pose(1)? }
        }
        "STOPPED" => {
            let x = f("STOPPED", "STOPPED <id> <y_m> <z_m> <phi_rad>", 4)?;
            BridgeMsg::Stopped { id: x.id(0)?, pose: x.pose(1)? }
        }
        "ESTOP" => BridgeMsg::EStop { id: f("ESTOP", "ESTOP <id|->", 1)?.opt_id(0)? },
        "RELEASED" => BridgeMsg::Released { id: f("RELEASED", "RELEASED <id>", 1)?.id(0)? },
        "READY" => {
            f("READY", "READY", 0)?;
            BridgeMsg::Ready
        }
        "FAULT" => {
            let x = t("FAULT", "FAULT <id|-> <code> [text]", 2)?;
            let code = FaultCode::from_token(x.token(1)).ok_or_else(|| {
                x.bad(1, "code", "SERVO_ALARM, LIMIT_SWITCH, DEADMAN, TRACKING_ERROR, WATCHDOG or CONTROLLER")
            })?;
            BridgeMsg::Fault { id: x.opt_id(0)?, code, text: x.text() }
        }
        "ERR" => {
            let x = t("ERR", "ERR <id|-> <code> [text]", 2)?;
            BridgeMsg::Err { id: x.opt_id(0)?, code: error_code(&x, 1)?, text: x.text() }
        }
        "HB" => BridgeMsg::Heartbeat { seq: f("HB", "HB <seq>", 1)?.u64(0, "seq")? },
        other => return Err(ProtocolError::UnknownMessage { word: quote(other) }),
    })
}

fn error_code(x: &Fields<'_>, i: usize) -> Result<ErrorCode, ProtocolError> {
    ErrorCode::from_token(x.token(i)).ok_or_else(|| x.bad(i, "code", "a known error code (SYNTAX, LIMIT, …)"))
}

/// The request id a line probably carries (its second word, if that is an unsigned
/// integer): what a bridge echoes in `ERR <id> …` for a line it could not read.
pub fn request_id_hint(line: &str) -> Option<RequestId> {
    let mut words = line.split(' ');
    words.next()?;
    let t = words.next()?.trim_end_matches(['\r', '\n']);
    if t.is_empty() || t.len() > 20 || !t.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    t.parse().ok().map(RequestId)
}

// ---------------------------------------------------------------------------------------
// Line framing
// ---------------------------------------------------------------------------------------

/// Cuts a byte stream into lines ([`crate::framing`] with [`Endings::Lf`]): `\n`-terminated,
/// a `\r` right before the `\n` dropped (a `\r` elsewhere is part of the line, and its
/// parser refuses it), at most `max_line_bytes` bytes each (terminator not counted).
///
/// A line that grows past the cap is reported once as [`ProtocolError::Overlong`] and its
/// bytes are dropped up to its `\n`; a line with a byte that is not ASCII is reported as
/// [`ProtocolError::NotPrintable`]. However long a line, at most `max_line_bytes` of its
/// bytes are kept (pushed bytes wait until [`LineBuffer::next_line`] reads them).
#[derive(Debug, Clone)]
pub struct LineBuffer {
    framer: LineFramer,
    max: usize,
}

impl Default for LineBuffer {
    fn default() -> Self {
        Self::new(MAX_LINE_BYTES)
    }
}

impl LineBuffer {
    /// A buffer for lines of at most `max_line_bytes` bytes.
    pub fn new(max_line_bytes: usize) -> Self {
        let framing = Framing { endings: Endings::Lf, max_line_bytes, skip_blank: false, allowed: |b| b.is_ascii() };
        Self { framer: LineFramer::new(framing), max: max_line_bytes }
    }

    /// Appends bytes as received, split anywhere; [`LineBuffer::next_line`] cuts the lines.
    pub fn push(&mut self, bytes: &[u8]) {
        self.framer.push(bytes);
    }

    /// Bytes held that do not make a complete line yet.
    pub fn buffered(&self) -> usize {
        self.framer.buffered()
    }

    /// The next complete line (without terminator), or the next problem; `None` when more
    /// bytes are needed.
    pub fn next_line(&mut self) -> Option<Result<String, ProtocolError>> {
        let max = self.max;
        self.framer.next_line().map(|r| {
            r.map_err(|e| match e {
                // the kept bytes and the one that passed the cap
                FrameError::TooLong { start } => ProtocolError::Overlong { len: start.len() + 1, max },
                FrameError::Bad { index, byte, .. } => ProtocolError::NotPrintable { index, byte },
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pourlab::session::safety::{Trajectory, check};

    fn id(n: u64) -> RequestId {
        RequestId(n)
    }

    #[test]
    fn client_lines_encode_as_documented() {
        assert_eq!(ClientMsg::Hello { id: id(1), version: 1 }.to_string(), "HELLO 1 1");
        assert_eq!(ClientMsg::Traj { id: id(7), n: 3, dt_s: 1.0 / 60.0, x_m: 0.0 }.to_string(), {
            format!("TRAJ 7 3 {:?} 0.0", 1.0 / 60.0)
        });
        let pt = ClientMsg::Pt { id: id(7), k: 2, t_s: 0.1, y_m: -0.2, z_m: 1e-7, phi_rad: 2.0 };
        assert_eq!(pt.to_string(), "PT 7 2 0.1 -0.2 1e-7 2.0");
        assert_eq!(ClientMsg::Heartbeat { seq: 42 }.to_string(), "HB 42");
        assert_eq!(ClientMsg::EStop { id: id(9) }.to_string(), "ESTOP 9");
    }

    #[test]
    fn bridge_lines_encode_as_documented() {
        let p = Pose::new(-0.2, 0.05, 1.5);
        assert_eq!(BridgeMsg::Done { id: id(3), pose: p }.to_string(), "DONE 3 -0.2 0.05 1.5");
        assert_eq!(
            BridgeMsg::State { id: id(3), mode: ArmMode::Ready, pose: p }.to_string(),
            "STATE 3 READY -0.2 0.05 1.5"
        );
        assert_eq!(BridgeMsg::EStop { id: None }.to_string(), "ESTOP -");
        assert_eq!(BridgeMsg::Ready.to_string(), "READY");
        let f = BridgeMsg::Fault { id: None, code: FaultCode::Watchdog, text: "client silent".into() };
        assert_eq!(f.to_string(), "FAULT - WATCHDOG client silent");
        let e = BridgeMsg::Err { id: Some(id(4)), code: ErrorCode::Syntax, text: String::new() };
        assert_eq!(e.to_string(), "ERR 4 SYNTAX");
        assert_eq!(parse_bridge("ERR 4 SYNTAX"), Ok(e));
    }

    #[test]
    fn limits_round_trip_and_fit_the_line() {
        let l = SafetyLimits::default();
        let m = BridgeMsg::Limits { id: id(u64::MAX), limits: l };
        let line = m.to_string();
        assert_eq!(parse_bridge(&line), Ok(m));
        // The longest numbers there are: every field 24 characters long.
        let x = -1.234_567_890_123_456_7e-300;
        let worst = SafetyLimits {
            y_m: Range::new(x, x),
            z_m: Range::new(x, x),
            phi_rad: Range::new(x, x),
            max_speed: AxisLimits::new(x, x, x),
            max_accel: AxisLimits::new(x, x, x),
            start_tolerance_m: x,
            start_tolerance_rad: x,
            max_duration_s: x,
            max_samples: usize::MAX,
            arm: None,
        };
        let line = BridgeMsg::Limits { id: id(u64::MAX), limits: worst }.to_string();
        assert!(line.len() <= MAX_LINE_BYTES, "{} bytes", line.len());
        assert!(parse_bridge(&line).is_ok());
    }

    #[test]
    fn errors_name_message_field_and_token() {
        let e = parse_bridge("DONE 3 -0.2 NaN 1.5").unwrap_err();
        assert_eq!(e, ProtocolError::NonFinite { message: "DONE", field: "z_m", token: "NaN".into() });
        assert_eq!(e.code(), ErrorCode::NonFinite);
        assert!(e.to_string().contains("`DONE` field `z_m` is `NaN`"), "{e}");
        let e = parse_bridge("PROGRESS 3 0.1 -0.2 0.0 1e999").unwrap_err();
        assert!(matches!(e, ProtocolError::NonFinite { field: "phi_rad", .. }), "{e}");
        let e = parse_client("PT 1 x 0.0 0.0 0.0 0.0").unwrap_err();
        assert!(matches!(e, ProtocolError::BadField { message: "PT", field: "k", .. }), "{e}");
        let e = parse_client("PT 1 0 0.0 0.0 0.0").unwrap_err();
        assert!(matches!(e, ProtocolError::Arity { message: "PT", got: 5, .. }), "{e}");
        let e = parse_client("PT 1 0 0.0 0.0 0.0 0.0 9").unwrap_err();
        assert!(matches!(e, ProtocolError::Arity { message: "PT", got: 7, .. }), "{e}");
        let e = parse_client("START  1").unwrap_err();
        assert!(matches!(e, ProtocolError::Spacing { message: "START", index: 6 }), "{e}");
        let e = parse_client("START 1 ").unwrap_err();
        assert!(matches!(e, ProtocolError::Arity { .. }), "{e}");
        let e = parse_client("FLY 1").unwrap_err();
        assert_eq!(e, ProtocolError::UnknownMessage { word: "FLY".into() });
        assert_eq!(parse_client(""), Err(ProtocolError::Empty));
        assert_eq!(parse_client("\r\n"), Err(ProtocolError::Empty));
        assert!(matches!(parse_client("HB 1\u{7}"), Err(ProtocolError::NotPrintable { index: 4, byte: 7 })));
        assert!(matches!(parse_client("HB 99999999999999999999"), Err(ProtocolError::BadField { .. })));
        assert!(matches!(parse_client("HB -1"), Err(ProtocolError::BadField { .. })));
        assert!(matches!(parse_client("TRAJ 1 2 +0.1 0.0"), Err(ProtocolError::BadField { field: "dt_s", .. })));
        assert!(matches!(parse_client("TRAJ 1 2 .1 0.0"), Err(ProtocolError::BadField { .. })));
        assert!(matches!(parse_client("TRAJ 1 2 0x10 0.0"), Err(ProtocolError::BadField { .. })));
        assert!(matches!(parse_client("TRAJ 1 2 inf 0.0"), Err(ProtocolError::NonFinite { field: "dt_s", .. })));
        assert!(matches!(parse_bridge("READY now"), Err(ProtocolError::Arity { message: "READY", got: 1, .. })));
        assert!(matches!(parse_bridge("FAULT - GREMLINS x"), Err(ProtocolError::BadField { field: "code", .. })));
        assert!(matches!(parse_bridge("STATE 1 DANCING 0.0 0.0 0.0"), Err(ProtocolError::BadField { .. })));
        let long = format!("HB {}", "1".repeat(MAX_LINE_BYTES));
        assert!(matches!(parse_client(&long), Err(ProtocolError::Overlong { .. })));
        // Direction matters: the client does not send DONE, the bridge does not send START.
        assert!(matches!(parse_client("DONE 1 0.0 0.0 0.0"), Err(ProtocolError::UnknownMessage { .. })));
        assert!(matches!(parse_bridge("START 1"), Err(ProtocolError::UnknownMessage { .. })));
        // A terminator is allowed at the end only.
        assert_eq!(parse_client("STOP 5\r\n"), Ok(ClientMsg::Stop { id: id(5) }));
        assert!(parse_client("STOP 5\r\nSTOP 6").is_err());
    }

    #[test]
    fn long_tokens_are_quoted_short() {
        let e = parse_client(&format!("{} 1", "X".repeat(300))).unwrap_err();
        let ProtocolError::UnknownMessage { word } = e else { panic!("{e:?}") };
        assert!(word.len() < 50, "{word}");
    }

    #[test]
    fn text_is_made_printable_and_cut_to_the_line() {
        let e =
            BridgeMsg::Rejected { id: id(1), code: ErrorCode::Limit, text: "y too abrupt (limit 10 m/s²) φ".into() };
        assert_eq!(e.to_string(), "REJECTED 1 LIMIT y too abrupt (limit 10 m/s^2) phi");
        let long = BridgeMsg::Err { id: None, code: ErrorCode::Syntax, text: "é".repeat(1000) };
        let line = long.to_string();
        assert_eq!(line.len(), MAX_LINE_BYTES);
        assert!(parse_bridge(&line).is_ok());
        assert_eq!(sanitize_text("a\tb\u{0}c", 10), "a b?c");
    }

    #[test]
    fn upload_lines_parse_back_to_the_trajectory() {
        let samples = vec![[0.0, -0.2, 0.0, 1.0], [0.1, -0.19, 0.01, 1.1], [0.2, -0.17, 0.02, 1.1]];
        let safe = check(Trajectory { dt_s: 0.1, samples: samples.clone() }, &SafetyLimits::default(), {
            Pose::new(-0.2, 0.0, 1.0)
        })
        .unwrap();
        let lines = encode_upload(id(12), 0.25, &safe, false);
        assert_eq!(lines.len(), 5);
        assert_eq!(lines[0], "TRAJ 12 3 0.1 0.25");
        assert_eq!(lines[4], "END 12");
        for (k, line) in lines[1..4].iter().enumerate() {
            let s = samples[k];
            let expected = ClientMsg::Pt { id: id(12), k: k as u64, t_s: s[0], y_m: s[1], z_m: s[2], phi_rad: s[3] };
            assert_eq!(parse_client(line), Ok(expected));
        }
    }

    #[test]
    fn fault_codes_map_to_session_kinds() {
        for c in FaultCode::ALL {
            let expected = if c == FaultCode::Watchdog { FaultKind::Watchdog } else { FaultKind::RobotFault };
            assert_eq!(c.kind(), expected);
            assert_eq!(FaultCode::from_token(c.token()), Some(c));
        }
        for c in ErrorCode::ALL {
            assert_eq!(ErrorCode::from_token(c.token()), Some(c));
        }
        for m in ArmMode::ALL {
            assert_eq!(ArmMode::from_token(m.token()), Some(m));
        }
    }

    #[test]
    fn line_buffer_splits_joins_and_caps() {
        let mut b = LineBuffer::new(8);
        b.push(b"HB 1\r\nHB");
        assert_eq!(b.next_line(), Some(Ok("HB 1".into())));
        assert_eq!(b.next_line(), None);
        b.push(b" 2\n");
        assert_eq!(b.next_line(), Some(Ok("HB 2".into())));
        // Exactly 8 bytes and a CR LF is fine, also when the CR arrives alone.
        b.push(b"12345678\r");
        assert_eq!(b.next_line(), None);
        b.push(b"\n");
        assert_eq!(b.next_line(), Some(Ok("12345678".into())));
        // 9 bytes: reported once, dropped up to the LF.
        b.push(b"123456789abcdef");
        assert_eq!(b.next_line(), Some(Err(ProtocolError::Overlong { len: 9, max: 8 })));
        b.push(b"more\nok\n");
        assert_eq!(b.next_line(), Some(Ok("ok".into())));
        assert_eq!(b.next_line(), None);
        // Non-ASCII bytes are reported with their position.
        b.push(b"a\xffb\n");
        assert_eq!(b.next_line(), Some(Err(ProtocolError::NotPrintable { index: 1, byte: 0xff })));
        // A bare CR is part of the line (the parser refuses it).
        b.push(b"a\rb\n");
        assert_eq!(b.next_line(), Some(Ok("a\rb".into())));
        assert!(parse_client("a\rb").is_err());
        assert_eq!(b.buffered(), 0);
    }

    #[test]
    fn request_id_hint_reads_the_second_word() {
        assert_eq!(request_id_hint("START 17"), Some(id(17)));
        assert_eq!(request_id_hint("PT 5 x y"), Some(id(5)));
        assert_eq!(request_id_hint("START"), None);
        assert_eq!(request_id_hint("START x"), None);
        assert_eq!(request_id_hint("HB 99999999999999999999999"), None);
    }
}
