//! The closed set of faults a session can meet, after quinn-proto's `transport_error.rs`:
//! every fault is a [`FaultKind`] with a stable code (what is written to session files) and
//! a policy answered by a method, so a policy is one `match` tested against every variant.
//!
//! What may be retried without a person ([`FaultKind::is_retryable`]) is decided here and
//! nowhere else: an e-stop, a disconnect, a watchdog trip, a failed save, an operator's stop
//! and an internal failure always wait for the operator.

use std::fmt;

use serde::{Deserialize, Serialize};

/// What went wrong, from a closed set: each kind has a stable code for session files
/// ([`FaultKind::code`]) and an answer to whether it may be retried ([`FaultKind::is_retryable`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum FaultKind {
    /// The arm's controller reported a fault (servo alarm, limit switch, tracking error).
    RobotFault,
    /// Emergency stop (the arm's button, the bridge, or the operator's software e-stop).
    EStop,
    /// The connection to the robot bridge was lost.
    RobotDisconnected,
    /// The bridge's heartbeat watchdog stopped the arm.
    Watchdog,
    /// The bridge refused an uploaded trajectory.
    UploadRefused,
    /// The bridge did not accept an upload in time.
    UploadTimeout,
    /// The arm did not report completion in time.
    MotionTimeout,
    /// The arm did not confirm a stop in time.
    StopTimeout,
    /// The core's safety gate refused the move back to the start pose.
    ReturnRefused,
    /// The arm is not where the trajectory starts (after a move back to the start pose).
    PoseMismatch,
    /// The scale did not answer a tare in time.
    TareTimeout,
    /// The scale answered a tare with an error.
    TareFailed,
    /// The scale reports overload or underload while taring (glass missing, something on it).
    ScaleOutOfRange,
    /// The connection to the scale was lost.
    ScaleDisconnected,
    /// The session file could not be saved: nothing moves until a save succeeds or the
    /// operator decides.
    SaveFailed,
    /// The operator stopped the trial's motion.
    OperatorStop,
    /// The core failed (a learner or trajectory generation error); the session can be saved
    /// and resumed.
    Internal,
    /// The bridge reported something that cannot be true of the motion in flight: `DONE`
    /// before `STARTED`, a pose that is not finite, outside the workspace, or (at `DONE`)
    /// away from the trajectory's end. A bridge that says so cannot be trusted without a
    /// person looking.
    BadReport,
    /// The arm did not become ready (the bridge's `READY`) within `timeouts.arm_ready_s`
    /// while a trial waited for it: a fault that does not clear, a bridge that cannot be
    /// reached, an e-stop nobody resets.
    ArmNotReady,
    /// The robot client refused an upload before it reached the wire (its check against
    /// the hardware config's and the bridge's limits, or no usable link): the same
    /// trajectory would be refused again, so it is not retried without a person.
    ClientRefused,
}

impl FaultKind {
    /// Every kind, for exhaustive tests and UIs.
    pub const ALL: [FaultKind; 20] = [
        Self::RobotFault,
        Self::EStop,
        Self::RobotDisconnected,
        Self::Watchdog,
        Self::UploadRefused,
        Self::UploadTimeout,
        Self::MotionTimeout,
        Self::StopTimeout,
        Self::ReturnRefused,
        Self::PoseMismatch,
        Self::TareTimeout,
        Self::TareFailed,
        Self::ScaleOutOfRange,
        Self::ScaleDisconnected,
        Self::SaveFailed,
        Self::OperatorStop,
        Self::Internal,
        Self::BadReport,
        Self::ArmNotReady,
        Self::ClientRefused,
    ];

    /// The stable code written to session files. Codes of format version 2 (free text
    /// then) are kept as they were, so those files load unchanged.
    pub fn code(self) -> &'static str {
        match self {
            Self::RobotFault => "robot fault",
            Self::EStop => "e-stop",
            Self::RobotDisconnected => "robot disconnected",
            Self::Watchdog => "watchdog",
            Self::UploadRefused => "trajectory refused",
            Self::UploadTimeout => "upload timeout",
            Self::MotionTimeout => "motion timeout",
            Self::StopTimeout => "stop timeout",
            Self::ReturnRefused => "return refused",
            Self::PoseMismatch => "pose mismatch",
            Self::TareTimeout => "scale tare timeout",
            Self::TareFailed => "scale tare failed",
            Self::ScaleOutOfRange => "scale out of range",
            Self::ScaleDisconnected => "scale disconnected",
            Self::SaveFailed => "save failed",
            Self::OperatorStop => "operator stop",
            Self::Internal => "internal",
            Self::BadReport => "implausible bridge report",
            Self::ArmNotReady => "arm not ready",
            Self::ClientRefused => "client refused",
        }
    }

    /// The kind with this code.
    pub fn from_code(code: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.code() == code)
    }

    /// True when the headless policy may retry the trial without a person
    /// (`Policy::auto_retry_faults`). Everything that means "something outside the
    /// program is wrong or a person acted" waits for the operator.
    pub fn is_retryable(self) -> bool {
        match self {
            Self::RobotFault
            | Self::UploadRefused
            | Self::UploadTimeout
            | Self::MotionTimeout
            | Self::TareTimeout
            | Self::TareFailed
            | Self::ScaleOutOfRange => true,
            Self::EStop
            | Self::RobotDisconnected
            | Self::Watchdog
            | Self::StopTimeout
            | Self::ReturnRefused
            | Self::PoseMismatch
            | Self::ScaleDisconnected
            | Self::SaveFailed
            | Self::OperatorStop
            | Self::Internal
            | Self::BadReport
            | Self::ArmNotReady
            | Self::ClientRefused => false,
        }
    }

    /// True when only a person may clear it (the negation of [`Self::is_retryable`]).
    pub fn needs_operator(self) -> bool {
        !self.is_retryable()
    }

    /// True for faults of the arm (the trial's motion is stopped).
    pub fn is_robot(self) -> bool {
        matches!(
            self,
            Self::RobotFault
                | Self::EStop
                | Self::RobotDisconnected
                | Self::Watchdog
                | Self::UploadRefused
                | Self::UploadTimeout
                | Self::MotionTimeout
                | Self::StopTimeout
                | Self::ReturnRefused
                | Self::PoseMismatch
                | Self::OperatorStop
                | Self::BadReport
                | Self::ArmNotReady
                | Self::ClientRefused
        )
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.code())
    }
}

impl From<FaultKind> for String {
    fn from(k: FaultKind) -> Self {
        k.code().to_string()
    }
}

impl TryFrom<String> for FaultKind {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        Self::from_code(&s).ok_or_else(|| {
            let known: Vec<&str> = Self::ALL.iter().map(|k| k.code()).collect();
            format!("unknown fault kind `{s}` (known: {})", known.join(", "))
        })
    }
}

/// Why a device's link was lost, as its driver saw it: typed so that the prompt, the hardware
/// panel and `check-session` can name and count causes without reading text.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum LinkCause {
    /// The device sent a line longer than the protocol allows.
    OverlongLine {
        /// Its length in bytes (at least this many when cut while streaming).
        len_bytes: usize,
        /// The protocol's limit in bytes (for the bridge, its `MAX_LINE_BYTES`).
        max_bytes: usize,
    },
    /// The device sent a byte that is not text (not UTF-8, not printable ASCII).
    NotText {
        /// The first offending byte; the message shows it in hex (`0xff`).
        byte: u8,
    },
    /// A `FAULT` line with a code the protocol does not define.
    UnknownFaultCode {
        /// The code as sent (cut if long).
        code: String,
    },
    /// Any other line the protocol does not define.
    Malformed {
        /// What is wrong with it.
        problem: String,
    },
    /// Nothing arrived (not even a heartbeat) for longer than the watchdog allows.
    Silence {
        /// How long it was silent (s).
        silent_s: f64,
    },
    /// A request of the driver's own (handshake, mode query) was not answered in time.
    NoAnswer {
        /// The request (`HELLO`, `STATE`, `I4` …).
        request: String,
        /// How long the driver waited for the answer (s): its reply timeout.
        timeout_s: f64,
    },
    /// The device closed the connection (end of file).
    Closed,
    /// The connection was reset or aborted by the other end or the network.
    Reset {
        /// The I/O error's message as the driver worded it, e.g. `cannot read: …`.
        error: String,
    },
    /// The connection failed some other way (refused, timed out, a failed write, or a
    /// driver error with only its text); resets, aborts and broken pipes are `Reset`.
    Io {
        /// The I/O error's message as the driver worded it, e.g. `cannot write: …`.
        error: String,
    },
    /// The driver refused the device: another protocol version or time scale, limits
    /// that disagree, a different scale, an arm moving on a new connection.
    Refused {
        /// Why, with both numbers where there are two.
        problem: String,
    },
    /// The driver's own thread failed; the device is not used again in this run.
    DriverFailed {
        /// The panic's payload as text, or `a panic without a message` when it was not a string.
        message: String,
    },
    /// A new connection replaced this one.
    Replaced,
}

impl LinkCause {
    /// The cause of a failed read or write: `Reset` for a reset, aborted or broken
    /// connection, `Io` otherwise (`error` is the system's words).
    pub fn io(kind: std::io::ErrorKind, error: String) -> Self {
        use std::io::ErrorKind as K;
        match kind {
            K::ConnectionReset | K::ConnectionAborted | K::BrokenPipe => Self::Reset { error },
            _ => Self::Io { error },
        }
    }

    /// Every cause's word, in the order of [`Self::word`]'s match (for counts and tests).
    pub const WORDS: [&'static str; 12] = [
        "overlong line",
        "not text",
        "unknown fault code",
        "malformed line",
        "silence",
        "no answer",
        "closed by the device",
        "reset",
        "I/O error",
        "refused by the driver",
        "driver failed",
        "replaced",
    ];

    /// A short word for counting causes (`check-session`, the hardware panel).
    pub fn word(&self) -> &'static str {
        let i = match self {
            Self::OverlongLine { .. } => 0,
            Self::NotText { .. } => 1,
            Self::UnknownFaultCode { .. } => 2,
            Self::Malformed { .. } => 3,
            Self::Silence { .. } => 4,
            Self::NoAnswer { .. } => 5,
            Self::Closed => 6,
            Self::Reset { .. } => 7,
            Self::Io { .. } => 8,
            Self::Refused { .. } => 9,
            Self::DriverFailed { .. } => 10,
            Self::Replaced => 11,
        };
        Self::WORDS[i]
    }
}

impl fmt::Display for LinkCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::OverlongLine { len_bytes, max_bytes } => {
                write!(f, "overlong line ({len_bytes} bytes, the maximum is {max_bytes})")
            }
            Self::NotText { byte } => write!(f, "not text (byte 0x{byte:02x})"),
            Self::UnknownFaultCode { code } => write!(f, "unknown fault code `{code}`"),
            Self::Malformed { problem } => write!(f, "malformed line: {problem}"),
            Self::Silence { silent_s } => write!(f, "silence for {silent_s:.2} s (no heartbeat)"),
            Self::NoAnswer { request, timeout_s } => write!(f, "no answer to {request} within {timeout_s} s"),
            Self::Closed => f.write_str("closed by the device (end of file)"),
            Self::Reset { error } => write!(f, "connection reset: {error}"),
            Self::Io { error } => write!(f, "I/O error: {error}"),
            Self::Refused { problem } => write!(f, "refused by the driver: {problem}"),
            Self::DriverFailed { message } => write!(f, "driver failed: {message}"),
            Self::Replaced => f.write_str("replaced by a new connection"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_unique_and_round_trip() {
        for k in FaultKind::ALL {
            assert_eq!(FaultKind::from_code(k.code()), Some(k));
            assert_eq!(FaultKind::ALL.iter().filter(|o| o.code() == k.code()).count(), 1);
        }
        assert!(FaultKind::try_from("gremlins".to_string()).unwrap_err().contains("unknown fault kind"));
    }

    #[test]
    fn e_stop_disconnect_watchdog_and_save_failure_always_need_a_person() {
        for k in [
            FaultKind::EStop,
            FaultKind::RobotDisconnected,
            FaultKind::ScaleDisconnected,
            FaultKind::Watchdog,
            FaultKind::SaveFailed,
            FaultKind::OperatorStop,
            FaultKind::Internal,
        ] {
            assert!(k.needs_operator() && !k.is_retryable(), "{k}");
        }
        for k in FaultKind::ALL {
            assert_ne!(k.is_retryable(), k.needs_operator());
        }
    }

    /// Codes of format version 2 files (free text then) still name the same kinds.
    #[test]
    fn version_2_texts_are_codes() {
        for (text, kind) in [
            ("robot fault", FaultKind::RobotFault),
            ("e-stop", FaultKind::EStop),
            ("robot disconnected", FaultKind::RobotDisconnected),
            ("scale tare timeout", FaultKind::TareTimeout),
            ("scale tare failed", FaultKind::TareFailed),
            ("upload timeout", FaultKind::UploadTimeout),
            ("motion timeout", FaultKind::MotionTimeout),
            ("trajectory refused", FaultKind::UploadRefused),
            ("internal", FaultKind::Internal),
        ] {
            assert_eq!(FaultKind::from_code(text), Some(kind));
        }
    }

    #[test]
    fn every_link_cause_has_its_own_word() {
        let causes = [
            LinkCause::OverlongLine { len_bytes: 2000, max_bytes: 1024 },
            LinkCause::NotText { byte: 0xff },
            LinkCause::UnknownFaultCode { code: "MELTDOWN".into() },
            LinkCause::Malformed { problem: "x".into() },
            LinkCause::Silence { silent_s: 1.0 },
            LinkCause::NoAnswer { request: "HELLO".into(), timeout_s: 2.0 },
            LinkCause::Closed,
            LinkCause::Reset { error: "by peer".into() },
            LinkCause::Io { error: "refused".into() },
            LinkCause::Refused { problem: "x".into() },
            LinkCause::DriverFailed { message: "x".into() },
            LinkCause::Replaced,
        ];
        let words: Vec<&str> = causes.iter().map(LinkCause::word).collect();
        assert_eq!(words, LinkCause::WORDS);
        assert!(causes[0].to_string().contains("2000 bytes"));
        assert_eq!(LinkCause::io(std::io::ErrorKind::ConnectionReset, "x".into()).word(), "reset");
        assert_eq!(LinkCause::io(std::io::ErrorKind::BrokenPipe, "x".into()).word(), "reset");
        assert_eq!(LinkCause::io(std::io::ErrorKind::PermissionDenied, "x".into()).word(), "I/O error");
    }
}
