//! The hardware config file: the limits the robot client enforces as the second line of
//! defence, and the settings of the scale driver and the bridge client.
//!
//! It is deliberately a separate file from the session config an operator edits for each
//! experiment: the session's own gate limits may be widened for an experiment, but every
//! trajectory still has to pass these before a byte reaches the bridge. It lives with the
//! set-up (`hardware/pa10-lab.ron` is the shipped one) and is parsed strictly: an unknown
//! field is an error naming it and the closest known field.

use std::path::Path;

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
    fn unknown_fields_and_bad_values_are_errors_naming_them() {
        let e = HardwareConfig::from_ron("(\n limits: (max_sped: ()),\n)", "hw.ron").unwrap_err().to_string();
        assert!(e.starts_with("hw.ron:2:") && e.contains("did you mean `max_speed`"), "{e}");
        let e = HardwareConfig::from_ron("(robot: (watchdog_s: -1.0))", "hw.ron").unwrap_err().to_string();
        assert!(e.contains("robot") && e.contains("watchdog_s"), "{e}");
        let e = HardwareConfig::from_ron("(limits: (max_samples: 1))", "hw.ron").unwrap_err().to_string();
        assert!(e.contains("limits") && e.contains("max_samples"), "{e}");
    }
}
