//! The closed set of faults a session can meet, after quinn-proto's `transport_error.rs`:
//! every fault is a [`FaultKind`] with a stable code (what is written to session files) and
//! a policy answered by a method, so a policy is one `match` tested against every variant.
//!
//! What may be retried without a person ([`FaultKind::is_retryable`]) is decided here and
//! nowhere else: an e-stop, a disconnect, a watchdog trip, a failed save, an operator's stop
//! and an internal failure always wait for the operator.

use std::fmt;

use serde::{Deserialize, Serialize};

/// What went wrong.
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
}

impl FaultKind {
    /// Every kind, for exhaustive tests and UIs.
    pub const ALL: [FaultKind; 19] = [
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
            | Self::ArmNotReady => false,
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
}
