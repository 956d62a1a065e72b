//! The hardware config file: the limits the robot client enforces as the second line of
//! defence, and the settings of the scale driver and the bridge client.
//!
//! It is deliberately a separate file from the session config an operator edits for each
//! experiment: the session's own gate limits may be widened for an experiment, but every
//! trajectory still has to pass these before a byte reaches the bridge. It lives with the
//! set-up (`hardware/pa10-lab.ron` is the shipped one) and is parsed strictly: an unknown
//! field is an error naming it and the closest known field.

use std::path::Path;

use pourlab::session::config::SessionConfig;
use pourlab::session::safety::{LimitsError, SafetyLimits};
use serde::{Deserialize, Serialize};

use crate::robot::{RobotError, RobotSettings};
use crate::scale::{ScaleSettings, ScaleSettingsError};

/// What the hardware config holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct HardwareConfig {
    /// What set-up this is (shown in logs and the hardware panel).
    pub name: String,
    /// Limits every uploaded trajectory must keep (checked by the robot client against the
    /// arm's last reported pose, whatever the session's own gate allowed).
    pub limits: SafetyLimits,
    /// The scale driver's timeouts.
    pub scale: ScaleSettings,
    /// The bridge client's heartbeat, watchdog and wrist plane.
    pub robot: RobotSettings,
}

/// How much longer than the driver's worst case a session deadline must be (s).
pub const DEADLINE_MARGIN_S: f64 = 1.0;

/// A session config and a hardware config that would disagree at run time.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the session config and the hardware config disagree:\n  {}", problems.join("\n  "))]
pub struct Disagreement {
    /// Every problem, naming both layers' numbers.
    pub problems: Vec<String>,
}

/// A hardware config that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("reading the hardware config {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// It is not a valid hardware config.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// Its limits are unusable.
    #[error("{path}: limits: {source}")]
    Limits {
        /// The file.
        path: String,
        /// Why.
        source: LimitsError,
    },
    /// Its scale settings are unusable.
    #[error("{path}: scale: {source}")]
    Scale {
        /// The file.
        path: String,
        /// Why.
        source: ScaleSettingsError,
    },
    /// Its robot settings are unusable.
    #[error("{path}: robot: {source}")]
    Robot {
        /// The file.
        path: String,
        /// Why.
        source: RobotError,
    },
}

impl HardwareConfig {
    /// Parses and validates a config; `path` names it in errors.
    pub fn from_ron(text: &str, path: &str) -> Result<Self, ConfigError> {
        let cfg: HardwareConfig = ron::from_str(text).map_err(|e| {
            let (line, column, message) = pourlab::error::ron_error(&e, text);
            ConfigError::Parse { path: path.into(), line, column, message }
        })?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Reads, parses and validates the config at `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: p.clone(), source })?;
        Self::from_ron(&text, &p)
    }

    /// Checks every section.
    pub fn validate(&self, path: &str) -> Result<(), ConfigError> {
        self.limits.validate().map_err(|source| ConfigError::Limits { path: path.into(), source })?;
        self.scale.validate().map_err(|source| ConfigError::Scale { path: path.into(), source })?;
        self.robot.validate().map_err(|source| ConfigError::Robot { path: path.into(), source })?;
        Ok(())
    }

    /// Checks that this config and a session's agree, before anything connects: every limit
    /// of the session's gate within this config's (otherwise the session would plan
    /// trajectories the robot client refuses, trial after trial), and the session's reading
    /// and tare deadlines longer than the scale driver's worst case (resync + the command's
    /// own timeout + polling) plus [`DEADLINE_MARGIN_S`], so that the driver always answers
    /// before the session gives up. Every problem names both layers' numbers.
    pub fn agree_with(&self, session: &SessionConfig) -> Result<(), Disagreement> {
        let mut problems = Vec::new();
        let (s, h) = (&session.safety, &self.limits);
        for (axis, unit, sr, hr) in
            [("y", "m", s.y_m, h.y_m), ("z", "m", s.z_m, h.z_m), ("φ", "rad", s.phi_rad, h.phi_rad)]
        {
            if sr.min < hr.min || sr.max > hr.max {
                problems.push(format!(
                    "{axis}: the session's safety allows [{}, {}] {unit}, the hardware config only [{}, {}] {unit}",
                    sr.min, sr.max, hr.min, hr.max
                ));
            }
        }
        let pairs = [
            ("max_speed.y", "m/s", s.max_speed.y, h.max_speed.y),
            ("max_speed.z", "m/s", s.max_speed.z, h.max_speed.z),
            ("max_speed.phi", "rad/s", s.max_speed.phi, h.max_speed.phi),
            ("max_accel.y", "m/s²", s.max_accel.y, h.max_accel.y),
            ("max_accel.z", "m/s²", s.max_accel.z, h.max_accel.z),
            ("max_accel.phi", "rad/s²", s.max_accel.phi, h.max_accel.phi),
            ("start_tolerance_m", "m", s.start_tolerance_m, h.start_tolerance_m),
            ("start_tolerance_rad", "rad", s.start_tolerance_rad, h.start_tolerance_rad),
            ("max_duration_s", "s", s.max_duration_s, h.max_duration_s),
            ("max_samples", "", s.max_samples as f64, h.max_samples as f64),
        ];
        for (field, unit, sv, hv) in pairs {
            if sv > hv {
                problems
                    .push(format!("{field}: the session's safety allows {sv} {unit}, the hardware config {hv} {unit}"));
            }
        }
        let read_worst = self.scale.worst_case_reply_s(session.scale.mode);
        if session.timeouts.reading_s < read_worst + DEADLINE_MARGIN_S {
            problems.push(format!(
                "timeouts.reading_s = {} s in the session, but the scale driver may take {read_worst:.2} s to answer \
                 a reading (resync + timeout + polling): give the session at least {:.2} s",
                session.timeouts.reading_s,
                read_worst + DEADLINE_MARGIN_S
            ));
        }
        let tare_worst = self.scale.worst_case_tare_s();
        if session.timeouts.tare_s < tare_worst + DEADLINE_MARGIN_S {
            problems.push(format!(
                "timeouts.tare_s = {} s in the session, but the scale driver may take {tare_worst:.2} s to answer a \
                 tare: give the session at least {:.2} s",
                session.timeouts.tare_s,
                tare_worst + DEADLINE_MARGIN_S
            ));
        }
        if problems.is_empty() { Ok(()) } else { Err(Disagreement { problems }) }
    }

    /// The config as RON, every field spelled out.
    pub fn to_ron(&self) -> String {
        let pretty = ron::ser::PrettyConfig::default().struct_names(false);
        ron::ser::to_string_pretty(self, pretty).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_config_is_the_default_spelled_out() {
        let text = include_str!("../pa10-lab.ron");
        let cfg = HardwareConfig::from_ron(text, "pa10-lab.ron").unwrap();
        assert_eq!(cfg.limits, SafetyLimits::default());
        assert_eq!(cfg.scale, ScaleSettings::default());
        assert_eq!(cfg.robot, RobotSettings::default());
    }

    #[test]
    fn the_default_session_and_hardware_configs_agree_and_a_disagreement_names_both_numbers() {
        let hw = HardwareConfig::default();
        assert_eq!(hw.agree_with(&SessionConfig::default()), Ok(()));
        let mut s = SessionConfig::default();
        s.timeouts.reading_s = 10.0;
        s.safety.max_speed.y = 2.0;
        s.safety.y_m.max = 0.1;
        let e = hw.agree_with(&s).unwrap_err();
        assert_eq!(e.problems.len(), 3, "{e}");
        assert!(e.problems[0].contains("[-0.45, 0.1]") && e.problems[0].contains("[-0.45, 0]"), "{e}");
        assert!(e.problems[1].contains("max_speed.y") && e.problems[1].contains("2 m/s"), "{e}");
        assert!(e.problems[2].contains("10 s") && e.problems[2].contains("13.04 s"), "{e}");
    }

    #[test]
    fn unknown_fields_and_bad_values_are_errors_naming_them() {
        let e = HardwareConfig::from_ron("(\n limits: (max_sped: ()),\n)", "hw.ron").unwrap_err().to_string();
        assert!(e.starts_with("hw.ron:2:") && e.contains("did you mean `max_speed`"), "{e}");
        let e = HardwareConfig::from_ron("(robot: (watchdog_s: -1.0))", "hw.ron").unwrap_err().to_string();
        assert!(e.contains("robot") && e.contains("watchdog_s"), "{e}");
        let e = HardwareConfig::from_ron("(limits: (max_samples: 1))", "hw.ron").unwrap_err().to_string();
        assert!(e.contains("limits") && e.contains("max_samples"), "{e}");
    }
}
