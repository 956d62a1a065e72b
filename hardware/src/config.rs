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

/// A layer of safety limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitLayer {
    /// The session config's `safety` (what the session's gate plans against).
    Session,
    /// The hardware config's `limits` (the robot client's check).
    HardwareConfig,
    /// The bridge's own `LIMITS`.
    Bridge,
}

impl std::fmt::Display for LimitLayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Session => "session",
            Self::HardwareConfig => "hardware config",
            Self::Bridge => "bridge",
        })
    }
}

/// One number of the safety limits in every layer, and the layer whose number is in force
/// (the tightest; the session's when they are equal).
#[derive(Debug, Clone, PartialEq)]
pub struct LimitRow {
    /// Path of the field in [`SafetyLimits`] (`max_speed.y`), from [`SafetyLimits::fields`].
    pub name: &'static str,
    /// Its unit (`m/s`, `rad`, …); empty for the sample count `max_samples`.
    pub unit: &'static str,
    /// The number in the session config's `safety`.
    pub session: f64,
    /// The hardware config's number.
    pub hardware: f64,
    /// The bridge's number, once it sent `LIMITS`.
    pub bridge: Option<f64>,
    /// The number in force.
    pub effective: f64,
    /// The layer that sets it.
    pub set_by: LimitLayer,
}

impl LimitRow {
    /// The session's number allows more than the one in force: the session would plan
    /// trajectories a lower layer refuses.
    pub fn session_too_loose(&self) -> bool {
        self.set_by != LimitLayer::Session
    }

    /// Every layer's number: `max_speed.y: session 1 m/s, hardware config 1 m/s, bridge 0.5 m/s`.
    pub fn describe(&self) -> String {
        let u = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        let bridge = self.bridge.map(|b| format!(", bridge {b}{u}")).unwrap_or_default();
        format!("{}: session {}{u}, hardware config {}{u}{bridge}", self.name, self.session, self.hardware)
    }
}

/// One line for a hardware panel: which layer's numbers are in force, and the fields a
/// layer below the session sets (each with every layer's number).
pub fn limits_summary(rows: &[LimitRow]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let bridge = if rows.iter().any(|r| r.bridge.is_some()) { "" } else { " (the bridge's LIMITS not received yet)" };
    let below: Vec<String> = rows
        .iter()
        .filter(|r| r.session_too_loose())
        .map(|r| format!("{} by the {}", r.describe(), r.set_by))
        .collect();
    if below.is_empty() {
        format!("limits: the session's are in force on all {} fields{bridge}", rows.len())
    } else {
        format!("limits: tighter than the session's: {}{bridge}", below.join("; "))
    }
}

/// The safety limits of every layer side by side, field by field ([`SafetyLimits::fields`]).
pub fn limit_table(session: &SafetyLimits, hardware: &SafetyLimits, bridge: Option<&SafetyLimits>) -> Vec<LimitRow> {
    let (s, h) = (session.fields(), hardware.fields());
    let b = bridge.map(SafetyLimits::fields);
    (0..s.len())
        .map(|i| {
            let mut in_force = (s[i], LimitLayer::Session);
            let mut others = vec![(h[i], LimitLayer::HardwareConfig)];
            others.extend(b.map(|b| (b[i], LimitLayer::Bridge)));
            for (f, layer) in others {
                // tighter than the number in force: `in_force` allows more than `f`
                if f.is_looser(in_force.0.value) {
                    in_force = (f, layer);
                }
            }
            LimitRow {
                name: s[i].name,
                unit: s[i].unit,
                session: s[i].value,
                hardware: h[i].value,
                bridge: b.map(|b| b[i].value),
                effective: in_force.0.value,
                set_by: in_force.1,
            }
        })
        .collect()
}

/// A hardware config that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("reading the hardware config {path}: {source}")]
    Read {
        /// The path, as given to [`HardwareConfig::load`].
        path: String,
        /// The I/O error of reading it (missing, not readable, not UTF-8).
        source: std::io::Error,
    },
    /// It is not a valid hardware config.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The name the caller gave the text ([`HardwareConfig::from_ron`]'s `path`).
        path: String,
        /// Line (1-based) where the RON parser stopped.
        line: usize,
        /// Column (1-based) where the RON parser stopped.
        column: usize,
        /// The parser's complaint; for an unknown field, the closest known name or all of them.
        message: String,
    },
    /// Its limits are unusable.
    #[error("{path}: limits: {source}")]
    Limits {
        /// The config's name, as passed to [`HardwareConfig::validate`].
        path: String,
        /// The first field of `limits` that [`SafetyLimits::validate`] refused.
        source: LimitsError,
    },
    /// Its scale settings are unusable.
    #[error("{path}: scale: {source}")]
    Scale {
        /// The config's name, as passed to [`HardwareConfig::validate`].
        path: String,
        /// The first field of `scale` that [`ScaleSettings::validate`] refused, with its range.
        source: ScaleSettingsError,
    },
    /// Its arm model's plane is not the plane the robot client sends.
    #[error(
        "{path}: limits.arm.plane_x_m = {arm_x_m} m but robot.x_m = {robot_x_m} m: the gate would check joints for \
         another plane than the one the bridge is told"
    )]
    PlaneMismatch {
        /// The config's name, as passed to [`HardwareConfig::validate`].
        path: String,
        /// The arm model's plane (m).
        arm_x_m: f64,
        /// The robot client's plane (m).
        robot_x_m: f64,
    },
    /// Its robot settings are unusable.
    #[error("{path}: robot: {source}")]
    Robot {
        /// The config's name, as passed to [`HardwareConfig::validate`].
        path: String,
        /// The first field of `robot` that [`RobotSettings::validate`] refused.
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

    /// Checks `limits`, `scale` and `robot` in turn, then that `limits.arm` (if any) has the plane
    /// `robot.x_m`; the first problem is returned, named with `path`.
    pub fn validate(&self, path: &str) -> Result<(), ConfigError> {
        self.limits.validate().map_err(|source| ConfigError::Limits { path: path.into(), source })?;
        self.scale.validate().map_err(|source| ConfigError::Scale { path: path.into(), source })?;
        self.robot.validate().map_err(|source| ConfigError::Robot { path: path.into(), source })?;
        if let Some(arm) = &self.limits.arm
            && arm.plane_x_m != self.robot.x_m
        {
            return Err(ConfigError::PlaneMismatch {
                path: path.into(),
                arm_x_m: arm.plane_x_m,
                robot_x_m: self.robot.x_m,
            });
        }
        Ok(())
    }

    /// Checks that this config and a session's agree, before anything connects: every limit
    /// of the session's gate within this config's (otherwise the session would plan
    /// trajectories the robot client refuses, trial after trial), and the session's reading
    /// and tare deadlines longer than the scale driver's worst case (resync + the command's
    /// own timeout + polling) plus [`DEADLINE_MARGIN_S`], so that the driver always answers
    /// before the session gives up. Every problem names both layers' numbers.
    pub fn agree_with(&self, session: &SessionConfig) -> Result<(), Disagreement> {
        let mut problems: Vec<String> = limit_table(&session.safety, &self.limits, None)
            .iter()
            .filter(|r| r.session_too_loose())
            .map(|r| format!("the session's safety allows more than the hardware config: {}", r.describe()))
            .collect();
        // the arm model: the session must plan with the set-up's, or its plans would be
        // refused (or checked against another arm) by the robot client
        match (&self.limits.arm, &session.safety.arm) {
            (Some(hw), Some(own)) if hw != own => problems.push(
                "the session's safety.arm differs from the hardware config's limits.arm: copy the hardware config's \
                 arm section into the session config"
                    .into(),
            ),
            (Some(_), None) => problems.push(
                "the hardware config has a kinematic model (limits.arm) and the session's safety has none: the \
                 session would plan trajectories the robot client refuses joint by joint; copy the arm section into \
                 the session config"
                    .into(),
            ),
            _ => {}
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
        assert!(e.problems[0].contains("y_m.max: session 0.1 m, hardware config 0 m"), "{e}");
        assert!(e.problems[1].contains("max_speed.y: session 2 m/s, hardware config 1 m/s"), "{e}");
        assert!(e.problems[2].contains("10 s") && e.problems[2].contains("13.04 s"), "{e}");
    }

    #[test]
    fn the_limit_table_names_the_layer_in_force_for_every_field() {
        let session = SafetyLimits::default();
        let mut hw = SafetyLimits::default();
        hw.max_speed.z = 0.8;
        let mut bridge = SafetyLimits::default();
        bridge.max_speed.z = 0.9;
        bridge.y_m.min = -0.4;
        bridge.max_samples = 5000;
        let rows = limit_table(&session, &hw, Some(&bridge));
        assert_eq!(rows.len(), 16);
        let row = |n: &str| rows.iter().find(|r| r.name == n).unwrap();
        assert_eq!((row("max_speed.z").effective, row("max_speed.z").set_by), (0.8, LimitLayer::HardwareConfig));
        assert_eq!((row("y_m.min").effective, row("y_m.min").set_by), (-0.4, LimitLayer::Bridge));
        assert_eq!((row("max_samples").effective, row("max_samples").set_by), (5000.0, LimitLayer::Bridge));
        assert_eq!(row("y_m.max").set_by, LimitLayer::Session, "equal numbers: the session's");
        assert_eq!(rows.iter().filter(|r| r.session_too_loose()).count(), 3);
        let line = limits_summary(&rows);
        assert!(
            line.contains("max_speed.z: session 1 m/s, hardware config 0.8 m/s, bridge 0.9 m/s by the hardware config"),
            "{line}"
        );
        assert!(limits_summary(&limit_table(&session, &session, None)).contains("not received yet"));
        assert_eq!(
            row("max_speed.z").describe(),
            "max_speed.z: session 1 m/s, hardware config 0.8 m/s, bridge 0.9 m/s"
        );
        // a session tighter than every layer is in force everywhere
        let mut tight = SafetyLimits::default();
        tight.y_m.min = -0.3;
        tight.max_speed.z = 0.5;
        tight.max_samples = 100;
        let rows = limit_table(&tight, &hw, Some(&bridge));
        assert!(
            rows.iter()
                .filter(|r| ["y_m.min", "max_speed.z", "max_samples"].contains(&r.name))
                .all(|r| r.set_by == LimitLayer::Session)
        );
    }

    #[test]
    fn the_shipped_joint_config_is_the_default_with_the_pa10_model_and_sessions_must_plan_with_it() {
        let text = include_str!("../pa10-lab-joints.ron");
        let cfg = HardwareConfig::from_ron(text, "pa10-lab-joints.ron").unwrap();
        assert_eq!(cfg.limits.arm.as_deref(), Some(&pourlab::kinematics::ArmModel::pa10()));
        assert_eq!(SafetyLimits { arm: None, ..cfg.limits.clone() }, SafetyLimits::default());
        let e = cfg.agree_with(&SessionConfig::default()).unwrap_err();
        assert!(e.problems[0].contains("has a kinematic model") && e.problems[0].contains("copy the arm"), "{e}");
        let mut s = SessionConfig::default();
        s.safety.arm = cfg.limits.arm.clone();
        assert_eq!(cfg.agree_with(&s), Ok(()));
        s.safety.arm.as_mut().unwrap().margin_deg = 1.0;
        assert!(cfg.agree_with(&s).unwrap_err().problems[0].contains("differs"));
        // a model for another plane than the one uploads are sent for
        let e = HardwareConfig::from_ron(&text.replace("\n  x_m: 0.0,", "\n  x_m: 0.1,"), "hw.ron")
            .unwrap_err()
            .to_string();
        assert!(e.contains("plane_x_m = 0 m but robot.x_m = 0.1 m"), "{e}");
        // strict: a misspelt field of the arm section is named
        let e = HardwareConfig::from_ron(&text.replace("margin_deg", "margin_dg"), "hw.ron").unwrap_err().to_string();
        assert!(e.contains("margin_dg"), "{e}");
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
