//! The safety gate of a real-robot session: a pure function that turns an unchecked
//! Cartesian [`Trajectory`] into a [`SafeTrajectory`], or refuses it with every
//! [`Violation`] found.
//!
//! [`check`] tests a trajectory against [`SafetyLimits`] (by default the PA-10 column of
//! RAS Table 1) and the arm's current [`Pose`]:
//!
//! * the limits themselves are valid ([`SafetyLimits::validate`]);
//! * the sample spacing `dt_s` is finite and > 0, and sample `i` is at `t = i·dt_s`
//!   (within [`SAMPLE_TIME_TOLERANCE_S`]), starting at exactly `t = 0` and strictly increasing;
//! * there are at least 2 and at most `max_samples` samples, none later than `max_duration_s`;
//! * every value is finite;
//! * every sample lies in the workspace box (`y`, `z`) and tilt range (`φ`);
//! * the finite-difference speed and acceleration of every axis stay within the limits;
//! * the first sample is within the start tolerance of the current pose.
//!
//! A [`SafeTrajectory`] can only be made by [`check`] (private fields, no constructor, no
//! `Deserialize`), so code that takes one knows it was checked. The robot client checks it
//! once more against the limits of its hardware configuration with
//! [`SafeTrajectory::recheck`]. [`min_jerk_move`] makes a smooth move between two poses
//! (to bring the arm back to its start pose) for the caller to gate.
//!
//! ## What this module does not do
//!
//! * It is defence in depth, **not a safety-rated system**: it cannot replace the robot
//!   controller's own joint, speed and workspace limits, its collision detection or the
//!   emergency stop. It only sees the commanded Cartesian samples, not joint angles, the
//!   controller's interpolation between samples, tracking errors or obstacles.
//! * It never clamps, filters or otherwise repairs a trajectory: a bad trajectory is
//!   refused, never silently fixed.
//! * It performs no I/O, reads no clock and keeps no state; checking allocates only the
//!   fixed list of violations (one entry per kind and axis), however long the trajectory.
//!
//! All comparisons are written so that NaN counts as a violation, never as a pass.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::kinematics::{ArmModel, JOINT_NAMES, JOINTS, JointPath, joint_rates_deg};
use crate::task::Range;

/// How far (s) the time of sample `i` may be from `i·dt_s` (a robot client that plays the
/// samples every `dt_s` must move at the speeds that were checked).
pub const SAMPLE_TIME_TOLERANCE_S: f64 = 1e-9;

/// Peak speed of a minimum-jerk move over `Δ` in `T`, in units of `Δ/T` (15/8).
pub const MIN_JERK_PEAK_SPEED: f64 = 1.875;

/// Peak acceleration of a minimum-jerk move over `Δ` in `T`, in units of `Δ/T²` (10/√3 ≈ 5.7735).
pub const MIN_JERK_PEAK_ACCEL: f64 = 5.773_502_691_896_258;

/// The axes the gate checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Axis {
    /// Wrist side displacement `y` (m).
    Y,
    /// Wrist height `z` (m).
    Z,
    /// Bottle tilt `φ` (rad).
    Phi,
}

impl Axis {
    /// The three axes, in the order the gate reports them.
    pub const ALL: [Axis; 3] = [Axis::Y, Axis::Z, Axis::Phi];

    /// Column of this axis in a sample `(t, y, z, φ)`.
    pub const fn column(self) -> usize {
        match self {
            Axis::Y => 1,
            Axis::Z => 2,
            Axis::Phi => 3,
        }
    }

    /// Position in [`Axis::ALL`] (0, 1, 2).
    const fn index(self) -> usize {
        self.column() - 1
    }

    /// SI unit of a position on this axis (`"m"` or `"rad"`).
    pub const fn unit(self) -> &'static str {
        match self {
            Axis::Y | Axis::Z => "m",
            Axis::Phi => "rad",
        }
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Axis::Y => "y",
            Axis::Z => "z",
            Axis::Phi => "phi",
        })
    }
}

/// The arm's pose: wrist position (y, z) at fixed x and bottle tilt φ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Wrist side displacement (m).
    pub y_m: f64,
    /// Wrist height `z` in the task frame (m, z up): column 2 of a sample.
    pub z_m: f64,
    /// Bottle tilt `φ` about the task frame's x axis (rad): 0 upright, π upside down.
    pub phi_rad: f64,
}

impl Pose {
    /// The pose `(y, z, φ)`.
    pub const fn new(y_m: f64, z_m: f64, phi_rad: f64) -> Self {
        Self { y_m, z_m, phi_rad }
    }

    /// The pose of a sample `(t, y, z, φ)`.
    pub fn from_sample(s: &[f64; 4]) -> Self {
        Self { y_m: s[1], z_m: s[2], phi_rad: s[3] }
    }

    /// The coordinate on `axis` (m or rad).
    pub const fn get(&self, axis: Axis) -> f64 {
        match axis {
            Axis::Y => self.y_m,
            Axis::Z => self.z_m,
            Axis::Phi => self.phi_rad,
        }
    }

    /// The sample `(t_s, y, z, φ)` of this pose at time `t_s`.
    pub const fn at(&self, t_s: f64) -> [f64; 4] {
        [t_s, self.y_m, self.z_m, self.phi_rad]
    }

    /// True when every coordinate is finite.
    pub fn is_finite(&self) -> bool {
        self.y_m.is_finite() && self.z_m.is_finite() && self.phi_rad.is_finite()
    }
}

/// An unchecked Cartesian trajectory at fixed x: samples `(t_s, y_m, z_m, phi_rad)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    /// Sample spacing (s): sample `i` must be at `i·dt_s`; [`check`] needs it finite and > 0.
    pub dt_s: f64,
    /// Samples `(t, y, z, φ)`.
    pub samples: Vec<[f64; 4]>,
}

impl Trajectory {
    /// Duration (s): the time of the last sample, 0 if there is none.
    pub fn duration_s(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s[0])
    }

    /// Pose of the first sample, if any.
    pub fn first_pose(&self) -> Option<Pose> {
        self.samples.first().map(Pose::from_sample)
    }

    /// Pose of the last sample, if any.
    pub fn last_pose(&self) -> Option<Pose> {
        self.samples.last().map(Pose::from_sample)
    }
}

/// Per-axis limits (y and z in m/s or m/s², φ in rad/s or rad/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisLimits {
    /// Limit on `y` (m/s or m/s²).
    pub y: f64,
    /// Limit on `z` (m/s or m/s²).
    pub z: f64,
    /// Limit on `φ` (rad/s or rad/s²).
    pub phi: f64,
}

impl AxisLimits {
    /// Limits `(y, z, φ)`.
    pub const fn new(y: f64, z: f64, phi: f64) -> Self {
        Self { y, z, phi }
    }

    /// The limit on `axis`.
    pub const fn get(&self, axis: Axis) -> f64 {
        match axis {
            Axis::Y => self.y,
            Axis::Z => self.z,
            Axis::Phi => self.phi,
        }
    }

    const fn from_array(a: [f64; 3]) -> Self {
        Self { y: a[0], z: a[1], phi: a[2] }
    }
}

/// What a trajectory must keep to pass the gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyLimits {
    /// Allowed wrist side displacement `y` (m).
    pub y_m: Range,
    /// Allowed wrist height `z` (m).
    pub z_m: Range,
    /// Allowed tilt `φ` (rad).
    pub phi_rad: Range,
    /// Largest `|dy/dt|`, `|dz/dt|` (m/s) and `|dφ/dt|` (rad/s).
    pub max_speed: AxisLimits,
    /// Largest `|d²y/dt²|`, `|d²z/dt²|` (m/s²) and `|d²φ/dt²|` (rad/s²).
    pub max_accel: AxisLimits,
    /// Largest distance (m) of the first sample's `y` and of its `z` from the current pose.
    pub start_tolerance_m: f64,
    /// Largest distance (rad) of the first sample's `φ` from the current pose.
    pub start_tolerance_rad: f64,
    /// Latest allowed sample time (s).
    pub max_duration_s: f64,
    /// Largest allowed number of samples.
    pub max_samples: usize,
    /// The arm's kinematic model: when set, the gate also solves every sample's inverse
    /// kinematics and checks the joint path ([`crate::kinematics`]); `None` checks the
    /// task space only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arm: Option<Box<ArmModel>>,
}

impl Default for SafetyLimits {
    /// Limits for the PA-10 pouring set-up of RAS §3.3, chosen to admit every trajectory
    /// the paper's procedure generates and to refuse everything else:
    ///
    /// * box: the robot column of Table 1 (`y ∈ [−0.35, −0.1]` m, `z ∈ [−0.1, 0.1]` m) is
    ///   where *goals* may lie; the under-damped DMPs of Table 1 (D = 3 with K = 36)
    ///   overshoot it by up to 10 cm, so the box is that workspace widened by 10 cm in y
    ///   (`[−0.45, 0.0]`) and in z down to the glass rim (`[−0.2, 0.2]`, rim at −0.20 m):
    ///   the bottle's neck never goes below the rim;
    /// * `φ ∈ [0, 7π/9]`, the paper's hard limit;
    /// * speeds 1 m/s in y and z, 2π rad/s in φ (the PA-10's wrist joints' rated speed);
    /// * accelerations 10 m/s² in y and z and 500 rad/s² in φ: the paper's hard limit at
    ///   7π/9 stops the tilt within one 1/60 s step (up to ≈ 420 rad/s² with PI² noise), so
    ///   this limit catches jumps and garbage, not the clamp;
    /// * start tolerance 5 mm and 0.02 rad; at most 60 s and 10 000 samples.
    fn default() -> Self {
        Self {
            y_m: Range::new(-0.45, 0.0),
            z_m: Range::new(-0.2, 0.2),
            phi_rad: Range::new(0.0, 7.0 * std::f64::consts::PI / 9.0),
            max_speed: AxisLimits::new(1.0, 1.0, std::f64::consts::TAU),
            max_accel: AxisLimits::new(10.0, 10.0, 500.0),
            start_tolerance_m: 0.005,
            start_tolerance_rad: 0.02,
            max_duration_s: 60.0,
            max_samples: 10_000,
            arm: None,
        }
    }
}

/// One number of [`SafetyLimits`] ([`SafetyLimits::fields`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitField {
    /// Its path in the config (`max_speed.y`).
    pub name: &'static str,
    /// Its unit (`m/s`; empty for a count).
    pub unit: &'static str,
    /// Its value in these limits, in `unit` (`max_samples` converted to `f64`).
    pub value: f64,
    /// A lower bound (`y_m.min`): a smaller number allows more.
    pub lower_bound: bool,
}

impl LimitField {
    /// True when `value` allows more than this field does.
    pub fn is_looser(&self, value: f64) -> bool {
        if self.lower_bound { value < self.value } else { value > self.value }
    }
}

impl SafetyLimits {
    /// The limits both `self` and `other` allow (the tighter number of each field; the arm
    /// model of `self`, or of `other` when `self` has none), and the fields where `other`
    /// is the tighter one. Two layers of limits (a hardware
    /// config and a bridge's `LIMITS`) are enforced together by checking against this.
    pub fn intersect(&self, other: &SafetyLimits) -> (SafetyLimits, Vec<&'static str>) {
        let mut tighter = Vec::new();
        let mut lo = |name: &'static str, a: f64, b: f64| {
            if b > a {
                tighter.push(name);
            }
            a.max(b)
        };
        let (y_min, z_min, phi_min) = (
            lo("y_m.min", self.y_m.min, other.y_m.min),
            lo("z_m.min", self.z_m.min, other.z_m.min),
            lo("phi_rad.min", self.phi_rad.min, other.phi_rad.min),
        );
        let mut hi = |name: &'static str, a: f64, b: f64| {
            if b < a {
                tighter.push(name);
            }
            a.min(b)
        };
        let out = SafetyLimits {
            y_m: Range::new(y_min, hi("y_m.max", self.y_m.max, other.y_m.max)),
            z_m: Range::new(z_min, hi("z_m.max", self.z_m.max, other.z_m.max)),
            phi_rad: Range::new(phi_min, hi("phi_rad.max", self.phi_rad.max, other.phi_rad.max)),
            max_speed: AxisLimits::new(
                hi("max_speed.y", self.max_speed.y, other.max_speed.y),
                hi("max_speed.z", self.max_speed.z, other.max_speed.z),
                hi("max_speed.phi", self.max_speed.phi, other.max_speed.phi),
            ),
            max_accel: AxisLimits::new(
                hi("max_accel.y", self.max_accel.y, other.max_accel.y),
                hi("max_accel.z", self.max_accel.z, other.max_accel.z),
                hi("max_accel.phi", self.max_accel.phi, other.max_accel.phi),
            ),
            start_tolerance_m: hi("start_tolerance_m", self.start_tolerance_m, other.start_tolerance_m),
            start_tolerance_rad: hi("start_tolerance_rad", self.start_tolerance_rad, other.start_tolerance_rad),
            max_duration_s: hi("max_duration_s", self.max_duration_s, other.max_duration_s),
            max_samples: {
                if other.max_samples < self.max_samples {
                    tighter.push("max_samples");
                }
                self.max_samples.min(other.max_samples)
            },
            // one layer's arm model: a layer without one checks less, never more
            arm: match (&self.arm, &other.arm) {
                (Some(a), _) => Some(a.clone()),
                (None, Some(b)) => {
                    tighter.push("arm");
                    Some(b.clone())
                }
                (None, None) => None,
            },
        };
        (out, tighter)
    }

    /// Every number of the limits with its name and unit, and whether it is a lower bound
    /// (a smaller number allows more) — for comparing layers of limits field by field.
    pub fn fields(&self) -> [LimitField; 16] {
        let f = |name, unit, value, lower_bound| LimitField { name, unit, value, lower_bound };
        [
            f("y_m.min", "m", self.y_m.min, true),
            f("y_m.max", "m", self.y_m.max, false),
            f("z_m.min", "m", self.z_m.min, true),
            f("z_m.max", "m", self.z_m.max, false),
            f("phi_rad.min", "rad", self.phi_rad.min, true),
            f("phi_rad.max", "rad", self.phi_rad.max, false),
            f("max_speed.y", "m/s", self.max_speed.y, false),
            f("max_speed.z", "m/s", self.max_speed.z, false),
            f("max_speed.phi", "rad/s", self.max_speed.phi, false),
            f("max_accel.y", "m/s²", self.max_accel.y, false),
            f("max_accel.z", "m/s²", self.max_accel.z, false),
            f("max_accel.phi", "rad/s²", self.max_accel.phi, false),
            f("start_tolerance_m", "m", self.start_tolerance_m, false),
            f("start_tolerance_rad", "rad", self.start_tolerance_rad, false),
            f("max_duration_s", "s", self.max_duration_s, false),
            f("max_samples", "", self.max_samples as f64, false),
        ]
    }

    /// The allowed range on `axis` (m or rad).
    pub const fn range(&self, axis: Axis) -> Range {
        match axis {
            Axis::Y => self.y_m,
            Axis::Z => self.z_m,
            Axis::Phi => self.phi_rad,
        }
    }

    /// The start tolerance on `axis` (m for `y` and `z`, rad for `φ`).
    pub const fn start_tolerance(&self, axis: Axis) -> f64 {
        match axis {
            Axis::Y | Axis::Z => self.start_tolerance_m,
            Axis::Phi => self.start_tolerance_rad,
        }
    }

    /// Checks that every value is finite, every range has `min <= max`, every speed,
    /// acceleration and the duration limit is `> 0`, the tolerances are `>= 0` and
    /// `max_samples >= 2`. The error names the first offending field (`"max_speed.phi"`).
    pub fn validate(&self) -> Result<(), LimitsError> {
        for (name, range) in [("y_m", self.y_m), ("z_m", self.z_m), ("phi_rad", self.phi_rad)] {
            finite_field(name, "min", range.min)?;
            finite_field(name, "max", range.max)?;
            if !at_most(range.min, range.max) {
                return Err(LimitsError::new(
                    format!("{name}.min"),
                    range.min,
                    format!("<= {name}.max = {}", range.max),
                ));
            }
        }
        let speed_fields = ["max_speed.y", "max_speed.z", "max_speed.phi"];
        let accel_fields = ["max_accel.y", "max_accel.z", "max_accel.phi"];
        for (fields, limits) in [(speed_fields, self.max_speed), (accel_fields, self.max_accel)] {
            for axis in Axis::ALL {
                positive_field(fields[axis.index()], limits.get(axis))?;
            }
        }
        non_negative_field("start_tolerance_m", self.start_tolerance_m)?;
        non_negative_field("start_tolerance_rad", self.start_tolerance_rad)?;
        positive_field("max_duration_s", self.max_duration_s)?;
        if self.max_samples < 2 {
            return Err(LimitsError::new("max_samples".into(), self.max_samples as f64, "at least 2".into()));
        }
        if let Some(arm) = &self.arm {
            arm.validate().map_err(|e| LimitsError::new(format!("arm.{}", e.field), e.value, e.expected))?;
        }
        Ok(())
    }
}

fn finite_field(range: &str, end: &str, value: f64) -> Result<(), LimitsError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(LimitsError::new(format!("{range}.{end}"), value, "a finite number".into()))
    }
}

fn positive_field(field: &str, value: f64) -> Result<(), LimitsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(LimitsError::new(field.into(), value, "finite and > 0".into()))
    }
}

fn non_negative_field(field: &str, value: f64) -> Result<(), LimitsError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(LimitsError::new(field.into(), value, "finite and >= 0".into()))
    }
}

/// A [`SafetyLimits`] value that cannot be used, with the field's name and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[error("safety limit `{field}` = {value} is invalid: expected {expected}")]
pub struct LimitsError {
    /// Path of the field (`"max_speed.phi"`, `"y_m.min"`, `"max_samples"`).
    pub field: String,
    /// The value the field holds (a count such as `max_samples` converted to `f64`).
    pub value: f64,
    /// What a valid value looks like (`"finite and > 0"`).
    pub expected: String,
}

impl LimitsError {
    fn new(field: String, value: f64, expected: String) -> Self {
        Self { field, value, expected }
    }
}

/// One kind of violation (with the limit it breaks, where that is a number).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ViolationKind {
    /// The limits themselves are invalid ([`SafetyLimits::validate`]).
    InvalidLimits {
        /// What is wrong with them.
        error: LimitsError,
    },
    /// The sample spacing `dt_s` is not finite and > 0.
    BadSampleSpacing {
        /// The trajectory's `dt_s` (s).
        dt_s: f64,
    },
    /// Fewer than 2 samples.
    Empty,
    /// More samples than allowed.
    TooManySamples {
        /// Samples in the trajectory.
        count: usize,
        /// The limit it broke, [`SafetyLimits::max_samples`].
        max: usize,
    },
    /// A sample later than the longest allowed duration.
    TooLong {
        /// Latest (finite) sample time (s).
        duration_s: f64,
        /// Longest allowed duration (s).
        max_s: f64,
    },
    /// NaN or ±inf in any column (`t` or a coordinate).
    NonFinite,
    /// `t[0] != 0` (exactly; generated trajectories start at 0).
    StartTimeNotZero,
    /// `t[i] <= t[i−1]` (reversed or repeated time).
    TimeNotIncreasing,
    /// The time of sample `i` differs from `i·dt_s` by more than the tolerance.
    TimeOffGrid {
        /// The trajectory's `dt_s` (s).
        dt_s: f64,
        /// Allowed difference (s), [`SAMPLE_TIME_TOLERANCE_S`].
        tolerance_s: f64,
    },
    /// A value outside its range.
    OutOfWorkspace {
        /// The axis whose samples left the range (one violation per axis).
        axis: Axis,
        /// Its allowed range (m or rad).
        range: Range,
    },
    /// A finite-difference speed above the limit.
    TooFast {
        /// The axis whose speed is over the limit (one violation per axis).
        axis: Axis,
        /// Its speed limit (m/s or rad/s).
        max: f64,
    },
    /// A finite-difference acceleration above the limit.
    TooAbrupt {
        /// The axis whose acceleration is over the limit (one violation per axis).
        axis: Axis,
        /// Its acceleration limit (m/s² or rad/s²).
        max: f64,
    },
    /// The first sample differs from the current pose by more than the tolerance.
    StartPoseMismatch {
        /// The axis on which the first sample is off the current pose (one violation per axis).
        axis: Axis,
        /// Allowed difference (m or rad).
        tolerance: f64,
    },
    /// A sample's neck pose is out of the arm's reach: its inverse kinematics leaves a
    /// residual above the model's tolerances.
    Unreachable {
        /// The model's position tolerance, [`ArmModel::tolerance_m`] (m).
        tolerance_m: f64,
        /// The model's orientation tolerance, [`ArmModel::tolerance_rad`] (rad).
        tolerance_rad: f64,
    },
    /// A joint outside its position limits minus the model's margin.
    JointOutOfRange {
        /// The joint (0 = S1 … 6 = W2).
        joint: usize,
        /// The range it must keep (°): the limits minus the margin.
        range_deg: Range,
    },
    /// A joint's finite-difference speed above its limit.
    JointTooFast {
        /// The joint (0 = S1 … 6 = W2).
        joint: usize,
        /// Its speed limit (°/s).
        max_deg_s: f64,
    },
    /// A joint's finite-difference acceleration above its limit.
    JointTooAbrupt {
        /// The joint (0 = S1 … 6 = W2).
        joint: usize,
        /// Its acceleration limit (°/s²).
        max_deg_s2: f64,
    },
    /// The arm is (nearly) singular: manipulability below the model's floor.
    NearSingular {
        /// The model's floor on `√det(J Jᵀ)`, [`ArmModel::min_manipulability`].
        min: f64,
    },
    /// A joint path given with the trajectory has another number of rows than it has
    /// samples.
    JointCount {
        /// Rows in the joint path given with the trajectory.
        joints: usize,
        /// Samples in the trajectory (the number of rows expected).
        samples: usize,
    },
}

impl ViolationKind {
    /// The axis of a per-axis kind.
    pub const fn axis(&self) -> Option<Axis> {
        match self {
            ViolationKind::OutOfWorkspace { axis, .. }
            | ViolationKind::TooFast { axis, .. }
            | ViolationKind::TooAbrupt { axis, .. }
            | ViolationKind::StartPoseMismatch { axis, .. } => Some(*axis),
            _ => None,
        }
    }

    /// The joint of a per-joint kind (0 = S1 … 6 = W2).
    pub const fn joint(&self) -> Option<usize> {
        match self {
            ViolationKind::JointOutOfRange { joint, .. }
            | ViolationKind::JointTooFast { joint, .. }
            | ViolationKind::JointTooAbrupt { joint, .. } => Some(*joint),
            _ => None,
        }
    }
}

/// One kind of violation, with the first sample index where it occurs, how many samples
/// break it, and the worst value.
///
/// Per kind, `first_index` / `count` / `worst` are:
///
/// * `InvalidLimits`, `BadSampleSpacing`: 0 / 0 / the rejected value;
/// * `Empty`: 0 / number of samples / number of samples;
/// * `TooManySamples`: `max` (the first sample too many) / samples beyond `max` / number of samples;
/// * `TooLong`: first sample later than `max_s` / how many are / the latest time (s);
/// * `NonFinite`: first sample with a NaN or ±inf / how many have one / the first such value;
/// * `StartTimeNotZero`: 0 / 1 / `t[0]` (s);
/// * `TimeNotIncreasing`: first `i` with `t[i] <= t[i−1]` / how many / the most negative `t[i] − t[i−1]` (s);
/// * `TimeOffGrid`: first sample off the grid / how many / the largest `t[i] − i·dt_s` (s);
/// * `OutOfWorkspace`: first sample outside / how many / the value farthest outside;
/// * `TooFast`: first `i` whose step to `i+1` is too fast / how many steps / the fastest speed (signed);
/// * `TooAbrupt`: first interior sample too abrupt / how many / the largest acceleration (signed);
/// * `StartPoseMismatch`: 0 / 1 / first sample minus current pose (signed; NaN if the pose is not finite);
/// * `Unreachable`: first unreached sample / how many / the largest residual in units of
///   its tolerance (`max(residual_m / tolerance_m, residual_rad / tolerance_rad)`);
/// * `JointOutOfRange`: first sample outside / how many / the angle farthest outside (°);
/// * `JointTooFast`: first `i` whose step to `i+1` is too fast / how many steps / the fastest speed (°/s, signed);
/// * `JointTooAbrupt`: first interior sample too abrupt / how many / the largest acceleration (°/s², signed);
/// * `NearSingular`: first sample below the floor / how many / the lowest manipulability;
/// * `JointCount`: 0 / 1 / the number of rows of joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Violation {
    /// Which check failed, with the limit it breaks where that is a number.
    pub kind: ViolationKind,
    /// First sample index where it occurs.
    pub first_index: usize,
    /// How many samples (steps for `TooFast`) break it.
    pub count: usize,
    /// The worst value (see the type's documentation for its meaning per kind).
    pub worst: f64,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (i, n, w) = (self.first_index, self.count, Num(self.worst));
        match &self.kind {
            ViolationKind::InvalidLimits { error } => write!(f, "{error}"),
            ViolationKind::BadSampleSpacing { dt_s } => {
                write!(f, "sample spacing dt_s = {} s is not finite and > 0", Num(*dt_s))
            }
            ViolationKind::Empty => write!(f, "fewer than 2 samples ({n})"),
            ViolationKind::TooManySamples { count, max } => {
                write!(f, "{count} samples, more than the maximum {max}")
            }
            ViolationKind::TooLong { duration_s, max_s } => write!(
                f,
                "lasts {} s, longer than the maximum {} s, from sample {i} ({n} samples)",
                Num(*duration_s),
                Num(*max_s)
            ),
            ViolationKind::NonFinite => write!(f, "non-finite value at sample {i} ({n} samples, first {w})"),
            ViolationKind::StartTimeNotZero => write!(f, "first sample at t = {w} s, not at 0"),
            ViolationKind::TimeNotIncreasing => {
                write!(f, "time not increasing at sample {i} ({n} samples, worst step {w} s)")
            }
            ViolationKind::TimeOffGrid { dt_s, tolerance_s } => write!(
                f,
                "sample time off the grid i·{} s (tolerance {} s) at sample {i} ({n} samples, worst {w} s off)",
                Num(*dt_s),
                Num(*tolerance_s)
            ),
            ViolationKind::OutOfWorkspace { axis, range } => write!(
                f,
                "{axis} out of workspace [{}, {}] at sample {i} ({n} samples, worst {w})",
                Num(range.min),
                Num(range.max)
            ),
            ViolationKind::TooFast { axis, max } => {
                let unit = axis.unit();
                write!(
                    f,
                    "{axis} too fast (limit {} {unit}/s) at sample {i} ({n} steps, worst {w} {unit}/s)",
                    Num(*max)
                )
            }
            ViolationKind::TooAbrupt { axis, max } => {
                let unit = axis.unit();
                write!(
                    f,
                    "{axis} too abrupt (limit {} {unit}/s²) at sample {i} ({n} samples, worst {w} {unit}/s²)",
                    Num(*max)
                )
            }
            ViolationKind::StartPoseMismatch { axis, tolerance } => {
                let unit = axis.unit();
                write!(
                    f,
                    "{axis} of the first sample is {w} {unit} from the current pose (tolerance {} {unit})",
                    Num(*tolerance)
                )
            }
            ViolationKind::Unreachable { tolerance_m, tolerance_rad } => write!(
                f,
                "out of the arm's reach at sample {i} ({n} samples; the joints miss the pose by up to {w}× \
                 the tolerance {} m / {} rad)",
                Num(*tolerance_m),
                Num(*tolerance_rad)
            ),
            ViolationKind::JointOutOfRange { joint, range_deg } => write!(
                f,
                "joint {} outside [{}°, {}°] (its limits minus the margin) at sample {i} ({n} samples, worst {w}°)",
                joint_name(*joint),
                Num(range_deg.min),
                Num(range_deg.max)
            ),
            ViolationKind::JointTooFast { joint, max_deg_s } => write!(
                f,
                "joint {} too fast (limit {}°/s) at sample {i} ({n} steps, worst {w}°/s)",
                joint_name(*joint),
                Num(*max_deg_s)
            ),
            ViolationKind::JointTooAbrupt { joint, max_deg_s2 } => write!(
                f,
                "joint {} too abrupt (limit {}°/s²) at sample {i} ({n} samples, worst {w}°/s²)",
                joint_name(*joint),
                Num(*max_deg_s2)
            ),
            ViolationKind::JointCount { joints, samples } => {
                write!(f, "{joints} rows of joints for {samples} samples")
            }
            ViolationKind::NearSingular { min } => write!(
                f,
                "the arm is near a singularity at sample {i} ({n} samples, manipulability down to {w}, floor {})",
                Num(*min)
            ),
        }
    }
}

fn joint_name(joint: usize) -> &'static str {
    JOINT_NAMES.get(joint).copied().unwrap_or("?")
}

/// A number for people: 4 significant digits, trailing zeros dropped.
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        if !x.is_finite() || x == 0.0 {
            return write!(f, "{x}");
        }
        let magnitude = x.abs().log10().floor();
        if !(-4.0..6.0).contains(&magnitude) {
            return write!(f, "{x:.3e}");
        }
        let decimals = (3.0 - magnitude).max(0.0) as usize;
        let text = format!("{x:.decimals$}");
        let text = if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.') } else { &text };
        f.write_str(text)
    }
}

/// Every violation of one trajectory (one entry per kind and axis, in a fixed order),
/// never empty.
///
/// The order is: `InvalidLimits`, `BadSampleSpacing`, `Empty`, `TooManySamples`, `TooLong`,
/// `NonFinite`, `StartTimeNotZero`, `TimeNotIncreasing`, `TimeOffGrid`, then
/// `OutOfWorkspace`, `TooFast`, `TooAbrupt` and `StartPoseMismatch`, each for y, z, φ, then
/// (with an arm model) `JointCount` or `Unreachable`, `JointOutOfRange`, `JointTooFast`,
/// `JointTooAbrupt` (each for S1 … W2) and `NearSingular`.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[error("trajectory refused by the safety gate: {}", Joined(.violations))]
pub struct Refusal {
    /// The violations, never empty.
    pub violations: Vec<Violation>,
}

impl Refusal {
    /// The first violation whose kind satisfies `matches`.
    pub fn find(&self, matches: impl Fn(&ViolationKind) -> bool) -> Option<&Violation> {
        self.violations.iter().find(|v| matches(&v.kind))
    }
}

struct Joined<'a>(&'a [Violation]);

impl fmt::Display for Joined<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            write!(f, "{v}")?;
        }
        Ok(())
    }
}

/// A trajectory that passed [`check`].
///
/// It has private fields, no public constructor and no `Deserialize`: only [`check`] makes
/// one, so it holds at least 2 samples that kept the limits it was checked against.
/// `Serialize` is a read-only export.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SafeTrajectory {
    trajectory: Trajectory,
    peak_speed: AxisLimits,
    peak_accel: AxisLimits,
    joints: Option<Box<JointPath>>,
}

impl SafeTrajectory {
    /// The trajectory exactly as it was checked: the gate never alters a sample.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// Its samples `(t, y, z, φ)` (at least 2).
    pub fn samples(&self) -> &[[f64; 4]] {
        &self.trajectory.samples
    }

    /// Sample spacing (s), checked finite and > 0; sample `i` is at `i·dt_s`.
    pub fn dt_s(&self) -> f64 {
        self.trajectory.dt_s
    }

    /// Duration (s): the time of the last sample.
    pub fn duration_s(&self) -> f64 {
        self.trajectory.duration_s()
    }

    /// Pose of the first sample.
    pub fn first_pose(&self) -> Pose {
        // `check` only accepts at least 2 samples.
        Pose::from_sample(&self.trajectory.samples[0])
    }

    /// Pose of the last sample.
    pub fn last_pose(&self) -> Pose {
        // `check` only accepts at least 2 samples.
        Pose::from_sample(&self.trajectory.samples[self.trajectory.samples.len() - 1])
    }

    /// Largest finite-difference `|speed|` of each axis (m/s, rad/s).
    pub fn peak_speed(&self) -> AxisLimits {
        self.peak_speed
    }

    /// Largest finite-difference `|acceleration|` of each axis (m/s², rad/s²); 0 for 2 samples.
    pub fn peak_accel(&self) -> AxisLimits {
        self.peak_accel
    }

    /// The checked joint path, when the limits it was checked against had an arm model.
    pub fn joints(&self) -> Option<&JointPath> {
        self.joints.as_deref()
    }

    /// Checks again against other limits and pose (the robot client's second line of
    /// defence, with limits from a hardware config).
    pub fn recheck(&self, limits: &SafetyLimits, from: Pose) -> Result<(), Refusal> {
        self.rechecked(limits, from).map(|_| ())
    }

    /// [`SafeTrajectory::recheck`], returning the trajectory as checked against `limits`:
    /// with an arm model there, the joint path this trajectory carries is checked as given
    /// (forward kinematics against every sample, limits, speeds, accelerations,
    /// manipulability) — so what is sent on is exactly what was checked — and one is solved
    /// when it carries none.
    pub fn rechecked(&self, limits: &SafetyLimits, from: Pose) -> Result<SafeTrajectory, Refusal> {
        let given = self.joints.as_deref().map(|p| p.joints_rad.as_slice());
        checked(self.trajectory.clone(), limits, from, given)
    }
}

/// The gate: the trajectory as a [`SafeTrajectory`] if it keeps every limit and starts at
/// `from`, otherwise every violation found.
///
/// Takes the trajectory by value and moves it, unchanged, into the result.
pub fn check(trajectory: Trajectory, limits: &SafetyLimits, from: Pose) -> Result<SafeTrajectory, Refusal> {
    checked(trajectory, limits, from, None)
}

/// [`check`] of a trajectory that comes with its joint path (rad, one row per sample; a
/// bridge that receives joints): with an arm model in `limits` the given joints are
/// checked instead of solved — each must reproduce its sample's pose within the model's
/// tolerances — and a count that differs from the samples' is refused. Without an arm
/// model the joints are not looked at.
pub fn check_with_joints(
    trajectory: Trajectory,
    limits: &SafetyLimits,
    from: Pose,
    joints: &[crate::kinematics::Joints],
) -> Result<SafeTrajectory, Refusal> {
    checked(trajectory, limits, from, Some(joints))
}

fn checked(
    trajectory: Trajectory,
    limits: &SafetyLimits,
    from: Pose,
    given: Option<&[crate::kinematics::Joints]>,
) -> Result<SafeTrajectory, Refusal> {
    let (violations, peaks, joints) = inspect(&trajectory, limits, from, given);
    if violations.is_empty() {
        Ok(SafeTrajectory {
            trajectory,
            peak_speed: AxisLimits::from_array(peaks.speed),
            peak_accel: AxisLimits::from_array(peaks.accel),
            joints,
        })
    } else {
        Err(Refusal { violations })
    }
}

/// `value <= max`, false when either is NaN.
fn at_most(value: f64, max: f64) -> bool {
    value <= max
}

/// First index, count and worst value of one kind (and axis) of violation.
#[derive(Debug, Clone, Copy)]
struct Tally {
    first_index: usize,
    count: usize,
    worst: f64,
    /// How far `worst` is beyond the limit (NaN counted as +inf).
    excess: f64,
}

impl Tally {
    const CLEAR: Self = Self { first_index: 0, count: 0, worst: 0.0, excess: 0.0 };

    fn record(&mut self, index: usize, value: f64, excess: f64) {
        let excess = if excess.is_nan() { f64::INFINITY } else { excess };
        if self.count == 0 {
            *self = Self { first_index: index, count: 0, worst: value, excess };
        } else if excess > self.excess {
            self.worst = value;
            self.excess = excess;
        }
        self.count += 1;
    }

    fn push_to(&self, violations: &mut Violations, kind: ViolationKind) {
        if self.count > 0 {
            violations.push(Violation { kind, first_index: self.first_index, count: self.count, worst: self.worst });
        }
    }
}

/// Most violations one trajectory can have: 9 whole-trajectory kinds, 4 per-axis kinds,
/// 3 whole-path joint kinds and 3 per-joint kinds.
const MAX_VIOLATIONS: usize = 9 + 4 * Axis::ALL.len() + 3 + 3 * JOINTS;

/// The list of violations: allocated once, at the first one, with room for all.
struct Violations(Vec<Violation>);

impl Violations {
    fn push(&mut self, v: Violation) {
        if self.0.capacity() == 0 {
            self.0.reserve_exact(MAX_VIOLATIONS);
        }
        self.0.push(v);
    }
}

/// Largest `|speed|` and `|acceleration|` per axis.
#[derive(Debug, Clone, Copy, Default)]
struct Peaks {
    speed: [f64; 3],
    accel: [f64; 3],
}

/// Every violation of `trajectory` (fixed order), its peaks, and its joint path when the
/// limits have an arm model and the trajectory is well-formed enough to solve.
fn inspect(
    trajectory: &Trajectory,
    limits: &SafetyLimits,
    from: Pose,
    given: Option<&[crate::kinematics::Joints]>,
) -> (Vec<Violation>, Peaks, Option<Box<JointPath>>) {
    let samples = &trajectory.samples;
    let dt_s = trajectory.dt_s;
    let dt_ok = dt_s.is_finite() && dt_s > 0.0;

    let mut non_finite = Tally::CLEAR;
    let mut start_time = Tally::CLEAR;
    let mut too_long = Tally::CLEAR;
    let mut not_increasing = Tally::CLEAR;
    let mut off_grid = Tally::CLEAR;
    let mut workspace = [Tally::CLEAR; 3];
    let mut too_fast = [Tally::CLEAR; 3];
    let mut too_abrupt = [Tally::CLEAR; 3];
    let mut start_pose = [Tally::CLEAR; 3];
    let mut peaks = Peaks::default();

    for (i, s) in samples.iter().enumerate() {
        if let Some(&bad) = s.iter().find(|v| !v.is_finite()) {
            non_finite.record(i, bad, 0.0);
        }
        let t = s[0];
        if t.is_finite() {
            if i == 0 && t != 0.0 {
                start_time.record(0, t, t.abs());
            }
            if !at_most(t, limits.max_duration_s) {
                too_long.record(i, t, t - limits.max_duration_s);
            }
            if dt_ok {
                let off_s = t - i as f64 * dt_s;
                if !at_most(off_s.abs(), SAMPLE_TIME_TOLERANCE_S) {
                    off_grid.record(i, off_s, off_s.abs());
                }
            }
        }
        for axis in Axis::ALL {
            let x = s[axis.column()];
            let range = limits.range(axis);
            if x.is_finite() && !range.contains(x) {
                workspace[axis.index()].record(i, x, (range.min - x).max(x - range.max));
            }
        }
        if i >= 1 {
            let p = &samples[i - 1];
            if p[0].is_finite() && t.is_finite() {
                if t > p[0] {
                    for axis in Axis::ALL {
                        let c = axis.column();
                        if p[c].is_finite() && s[c].is_finite() {
                            let v = (s[c] - p[c]) / (t - p[0]);
                            let k = axis.index();
                            peaks.speed[k] = peaks.speed[k].max(v.abs());
                            let max = limits.max_speed.get(axis);
                            if !at_most(v.abs(), max) {
                                too_fast[k].record(i - 1, v, v.abs() - max);
                            }
                        }
                    }
                } else {
                    let step_s = t - p[0];
                    not_increasing.record(i, step_s, -step_s);
                }
            }
        }
        if i >= 2 {
            let (a, b) = (&samples[i - 2], s);
            let m = &samples[i - 1];
            let times_ok = a[0].is_finite() && m[0].is_finite() && b[0].is_finite() && m[0] > a[0] && b[0] > m[0];
            if times_ok {
                for axis in Axis::ALL {
                    let c = axis.column();
                    if a[c].is_finite() && m[c].is_finite() && b[c].is_finite() {
                        let v_before = (m[c] - a[c]) / (m[0] - a[0]);
                        let v_after = (b[c] - m[c]) / (b[0] - m[0]);
                        let acc = (v_after - v_before) / ((b[0] - a[0]) / 2.0);
                        let k = axis.index();
                        peaks.accel[k] = peaks.accel[k].max(acc.abs());
                        let max = limits.max_accel.get(axis);
                        if !at_most(acc.abs(), max) {
                            too_abrupt[k].record(i - 1, acc, acc.abs() - max);
                        }
                    }
                }
            }
        }
    }
    if let Some(first) = samples.first() {
        for axis in Axis::ALL {
            let x = first[axis.column()];
            if x.is_finite() {
                let off = x - from.get(axis);
                let tolerance = limits.start_tolerance(axis);
                if !at_most(off.abs(), tolerance) {
                    start_pose[axis.index()].record(0, off, off.abs() - tolerance);
                }
            }
        }
    }

    let mut violations = Violations(Vec::new());
    if let Err(error) = limits.validate() {
        let worst = error.value;
        violations.push(Violation { kind: ViolationKind::InvalidLimits { error }, first_index: 0, count: 0, worst });
    }
    if !dt_ok {
        let kind = ViolationKind::BadSampleSpacing { dt_s };
        violations.push(Violation { kind, first_index: 0, count: 0, worst: dt_s });
    }
    let n = samples.len();
    if n < 2 {
        violations.push(Violation { kind: ViolationKind::Empty, first_index: 0, count: n, worst: n as f64 });
    }
    if n > limits.max_samples {
        let kind = ViolationKind::TooManySamples { count: n, max: limits.max_samples };
        violations.push(Violation {
            kind,
            first_index: limits.max_samples,
            count: n - limits.max_samples,
            worst: n as f64,
        });
    }
    too_long
        .push_to(&mut violations, ViolationKind::TooLong { duration_s: too_long.worst, max_s: limits.max_duration_s });
    non_finite.push_to(&mut violations, ViolationKind::NonFinite);
    start_time.push_to(&mut violations, ViolationKind::StartTimeNotZero);
    not_increasing.push_to(&mut violations, ViolationKind::TimeNotIncreasing);
    off_grid.push_to(&mut violations, ViolationKind::TimeOffGrid { dt_s, tolerance_s: SAMPLE_TIME_TOLERANCE_S });
    for axis in Axis::ALL {
        workspace[axis.index()]
            .push_to(&mut violations, ViolationKind::OutOfWorkspace { axis, range: limits.range(axis) });
    }
    for axis in Axis::ALL {
        too_fast[axis.index()]
            .push_to(&mut violations, ViolationKind::TooFast { axis, max: limits.max_speed.get(axis) });
    }
    for axis in Axis::ALL {
        let max = limits.max_accel.get(axis);
        too_abrupt[axis.index()].push_to(&mut violations, ViolationKind::TooAbrupt { axis, max });
    }
    for axis in Axis::ALL {
        let tolerance = limits.start_tolerance(axis);
        start_pose[axis.index()].push_to(&mut violations, ViolationKind::StartPoseMismatch { axis, tolerance });
    }
    // the joint path needs finite samples on an increasing time grid and a valid model
    let solvable = violations.0.is_empty()
        || violations.0.iter().all(|v| {
            !matches!(
                v.kind,
                ViolationKind::InvalidLimits { .. }
                    | ViolationKind::BadSampleSpacing { .. }
                    | ViolationKind::Empty
                    | ViolationKind::TooManySamples { .. }
                    | ViolationKind::NonFinite
                    | ViolationKind::TimeNotIncreasing
            )
        });
    let joints = match (&limits.arm, given) {
        (Some(_), Some(g)) if g.len() != samples.len() => {
            let kind = ViolationKind::JointCount { joints: g.len(), samples: samples.len() };
            violations.push(Violation { kind, first_index: 0, count: 1, worst: g.len() as f64 });
            None
        }
        (Some(arm), _) if solvable => Some(Box::new(inspect_joints(arm, trajectory, given, &mut violations))),
        _ => None,
    };
    (violations.0, peaks, joints)
}

/// The joint checks of [`check`] with an arm model: inverse kinematics of every sample
/// (warm-started, [`ArmModel::solve_path`]), then reach, position limits minus the
/// margin, finite-difference speeds and accelerations (as the task-space checks compute
/// them) and manipulability.
fn inspect_joints(
    arm: &ArmModel,
    trajectory: &Trajectory,
    given: Option<&[crate::kinematics::Joints]>,
    violations: &mut Violations,
) -> JointPath {
    let samples = &trajectory.samples;
    let path = match given {
        Some(joints) => arm.evaluate_path(samples, joints),
        None => arm.solve_path(samples),
    };
    let mut unreached = Tally::CLEAR;
    let mut range = [Tally::CLEAR; JOINTS];
    let mut fast = [Tally::CLEAR; JOINTS];
    let mut abrupt = [Tally::CLEAR; JOINTS];
    let mut singular = Tally::CLEAR;
    let allowed: [Range; JOINTS] = std::array::from_fn(|j| {
        let l = &arm.joints[j];
        Range::new(l.min_deg + arm.margin_deg, l.max_deg - arm.margin_deg)
    });
    for (i, p) in path.iter().enumerate() {
        let (miss_m, miss_rad) = (p.residual_m / arm.tolerance_m, p.residual_rad / arm.tolerance_rad);
        // NaN in either is a miss (f64::max would drop it)
        let miss = if miss_m.is_nan() || miss_rad.is_nan() { f64::NAN } else { miss_m.max(miss_rad) };
        if !at_most(miss, 1.0) {
            unreached.record(i, miss, miss - 1.0);
        }
        if !at_most(arm.min_manipulability, p.manipulability) {
            singular.record(i, p.manipulability, arm.min_manipulability - p.manipulability);
        }
        for j in 0..JOINTS {
            let q = p.joints[j].to_degrees();
            if !allowed[j].contains(q) {
                range[j].record(i, q, (allowed[j].min - q).max(q - allowed[j].max));
            }
            let (speed, accel) = joint_rates_deg(samples, &path, i, j);
            if let Some(v) = speed {
                let max = arm.joints[j].max_speed_deg_s;
                if !at_most(v.abs(), max) {
                    fast[j].record(i - 1, v, v.abs() - max);
                }
            }
            if let Some(acc) = accel {
                let max = arm.joints[j].max_accel_deg_s2;
                if !at_most(acc.abs(), max) {
                    abrupt[j].record(i - 1, acc, acc.abs() - max);
                }
            }
        }
    }
    unreached.push_to(
        violations,
        ViolationKind::Unreachable { tolerance_m: arm.tolerance_m, tolerance_rad: arm.tolerance_rad },
    );
    for (joint, tally) in range.iter().enumerate() {
        tally.push_to(violations, ViolationKind::JointOutOfRange { joint, range_deg: allowed[joint] });
    }
    for (joint, tally) in fast.iter().enumerate() {
        tally.push_to(violations, ViolationKind::JointTooFast { joint, max_deg_s: arm.joints[joint].max_speed_deg_s });
    }
    for (joint, tally) in abrupt.iter().enumerate() {
        let max_deg_s2 = arm.joints[joint].max_accel_deg_s2;
        tally.push_to(violations, ViolationKind::JointTooAbrupt { joint, max_deg_s2 });
    }
    singular.push_to(violations, ViolationKind::NearSingular { min: arm.min_manipulability });
    JointPath::new(arm, trajectory.dt_s, samples, &path)
}

/// True when a minimum-jerk move over `distance` (per axis, absolute) in `duration_s`
/// keeps its peak speed and acceleration at or below `fraction` of the limits and lasts at
/// least `min_duration_s`.
fn min_jerk_fits(
    distance: [f64; 3],
    duration_s: f64,
    limits: &SafetyLimits,
    fraction: f64,
    min_duration_s: f64,
) -> bool {
    duration_s >= min_duration_s
        && Axis::ALL.iter().all(|&axis| {
            let d = distance[axis.index()];
            MIN_JERK_PEAK_SPEED * d <= fraction * limits.max_speed.get(axis) * duration_s
                && MIN_JERK_PEAK_ACCEL * d <= fraction * limits.max_accel.get(axis) * duration_s * duration_s
        })
}

/// Number of steps `k` (duration `k·dt_s`) of [`min_jerk_move`], `None` if the inputs
/// cannot make a move (see there).
fn min_jerk_steps(
    from: Pose,
    to: Pose,
    dt_s: f64,
    limits: &SafetyLimits,
    fraction: f64,
    min_duration_s: f64,
) -> Option<usize> {
    let inputs_ok = from.is_finite()
        && to.is_finite()
        && dt_s.is_finite()
        && dt_s > 0.0
        && fraction.is_finite()
        && fraction > 0.0
        && min_duration_s.is_finite()
        && limits.validate().is_ok();
    if !inputs_ok {
        return None;
    }
    let distance = Axis::ALL.map(|axis| (to.get(axis) - from.get(axis)).abs());
    let mut needed_s = min_duration_s.max(0.0);
    for axis in Axis::ALL {
        let d = distance[axis.index()];
        needed_s = needed_s
            .max(MIN_JERK_PEAK_SPEED * d / (fraction * limits.max_speed.get(axis)))
            .max((MIN_JERK_PEAK_ACCEL * d / (fraction * limits.max_accel.get(axis))).sqrt());
    }
    let max_steps = limits.max_samples - 1;
    let estimate = (needed_s / dt_s).ceil().max(1.0);
    if !at_most(estimate, max_steps as f64) {
        return None;
    }
    let fits = |k: usize| min_jerk_fits(distance, k as f64 * dt_s, limits, fraction, min_duration_s);
    // The estimate is the answer up to rounding; step to the smallest k that fits.
    let mut k = estimate as usize;
    for _ in 0..4 {
        if k > 1 && fits(k - 1) {
            k -= 1;
        }
    }
    for _ in 0..4 {
        if !fits(k) {
            k += 1;
        }
    }
    (fits(k) && k <= max_steps).then_some(k)
}

/// Duration (s) of [`min_jerk_move`] with these arguments, `None` if they cannot make a move.
pub fn min_jerk_duration_s(
    from: Pose,
    to: Pose,
    dt_s: f64,
    limits: &SafetyLimits,
    fraction: f64,
    min_duration_s: f64,
) -> Option<f64> {
    min_jerk_steps(from, to, dt_s, limits, fraction, min_duration_s).map(|k| k as f64 * dt_s)
}

/// A smooth move from `from` to `to`: minimum-jerk, `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` (zero
/// velocity and acceleration at both ends), sampled at `t = i·dt_s`.
///
/// The duration is the smallest multiple of `dt_s` such that the peak speed and peak
/// acceleration of every axis stay at or below `fraction` (e.g. 0.5) of the limits (closed
/// form: peak speed [`MIN_JERK_PEAK_SPEED`]`·Δ/T`, peak acceleration
/// [`MIN_JERK_PEAK_ACCEL`]`·Δ/T²`), and at least `min_duration_s`. The first sample is
/// exactly `from`, the last exactly `to`; every sample lies between them on every axis.
///
/// Returns the unchecked trajectory: the caller gates it with [`check`]. When the inputs
/// cannot make a move (a pose, `dt_s`, `fraction` or `min_duration_s` not finite, `dt_s` or
/// `fraction` not > 0, invalid `limits`, or more than `limits.max_samples` samples needed;
/// see [`min_jerk_duration_s`]) the trajectory has no samples, which [`check`] refuses.
pub fn min_jerk_move(
    from: Pose,
    to: Pose,
    dt_s: f64,
    limits: &SafetyLimits,
    fraction: f64,
    min_duration_s: f64,
) -> Trajectory {
    let Some(steps) = min_jerk_steps(from, to, dt_s, limits, fraction, min_duration_s) else {
        return Trajectory { dt_s, samples: Vec::new() };
    };
    let samples = (0..=steps)
        .map(|i| {
            if i == 0 {
                return from.at(0.0);
            }
            if i == steps {
                return to.at(steps as f64 * dt_s);
            }
            let tau = i as f64 / steps as f64;
            let s = (tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))).clamp(0.0, 1.0);
            let blend = |a: f64, b: f64| (a + (b - a) * s).clamp(a.min(b), a.max(b));
            [i as f64 * dt_s, blend(from.y_m, to.y_m), blend(from.z_m, to.z_m), blend(from.phi_rad, to.phi_rad)]
        })
        .collect();
    Trajectory { dt_s, samples }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.01;

    fn limits() -> SafetyLimits {
        // the hand computations below use these round numbers
        SafetyLimits {
            y_m: Range::new(-0.35, -0.1),
            z_m: Range::new(-0.1, 0.1),
            phi_rad: Range::new(0.0, 7.0 * std::f64::consts::PI / 9.0),
            max_speed: AxisLimits::new(0.5, 0.5, 4.0),
            max_accel: AxisLimits::new(5.0, 5.0, 40.0),
            ..SafetyLimits::default()
        }
    }

    /// Samples at `t = i·DT` from poses `(y, z, φ)`.
    fn traj(poses: &[(f64, f64, f64)]) -> Trajectory {
        let samples = poses.iter().enumerate().map(|(i, &(y, z, phi))| [i as f64 * DT, y, z, phi]).collect();
        Trajectory { dt_s: DT, samples }
    }

    fn refusal(t: Trajectory, from: Pose) -> Refusal {
        check(t, &limits(), from).expect_err("must be refused")
    }

    fn kinds(r: &Refusal) -> Vec<ViolationKind> {
        r.violations.iter().map(|v| v.kind.clone()).collect()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + b.abs())
    }

    #[test]
    fn defaults_are_the_pa10_set_up_and_valid() {
        let l = SafetyLimits::default();
        assert_eq!(l.validate(), Ok(()));
        assert_eq!(l.y_m, Range::new(-0.45, 0.0));
        assert_eq!(l.z_m, Range::new(-0.2, 0.2));
        assert!(close(l.phi_rad.max, 2.443_460_952_792_061));
        assert_eq!(l.max_speed, AxisLimits::new(1.0, 1.0, std::f64::consts::TAU));
        assert_eq!(l.max_accel, AxisLimits::new(10.0, 10.0, 500.0));
        assert_eq!(limits().validate(), Ok(()));
    }

    #[test]
    fn validate_names_the_field() {
        let cases: [(SafetyLimits, &str); 7] = [
            (SafetyLimits { max_speed: AxisLimits::new(0.5, 0.5, -1.0), ..limits() }, "max_speed.phi"),
            (SafetyLimits { max_accel: AxisLimits::new(f64::INFINITY, 5.0, 40.0), ..limits() }, "max_accel.y"),
            (SafetyLimits { y_m: Range::new(-0.1, -0.35), ..limits() }, "y_m.min"),
            (SafetyLimits { z_m: Range::new(f64::NAN, 0.1), ..limits() }, "z_m.min"),
            (SafetyLimits { start_tolerance_rad: f64::NAN, ..limits() }, "start_tolerance_rad"),
            (SafetyLimits { max_duration_s: 0.0, ..limits() }, "max_duration_s"),
            (SafetyLimits { max_samples: 1, ..limits() }, "max_samples"),
        ];
        for (l, field) in cases {
            let err = l.validate().expect_err(field);
            assert_eq!(err.field, field);
            assert!(err.to_string().contains(field), "{err}");
        }
        let zero_tolerance = SafetyLimits { start_tolerance_m: 0.0, ..limits() };
        assert_eq!(zero_tolerance.validate(), Ok(()));
    }

    #[test]
    fn valid_three_samples_pass_with_hand_computed_peaks() {
        // dt = 0.1: y steps 0.01 then 0.02 (0.1 and 0.2 m/s), z 0.01 twice (0.1 m/s), φ 0.1 then 0
        // (1 and 0 rad/s). Accelerations at sample 1 over (t2 − t0)/2 = 0.1 s: y 1, z 0, φ −10.
        let samples = vec![[0.0, -0.2, 0.0, 1.0], [0.1, -0.19, 0.01, 1.1], [0.2, -0.17, 0.02, 1.1]];
        let t = Trajectory { dt_s: 0.1, samples: samples.clone() };
        let safe = check(t, &limits(), Pose::new(-0.2, 0.0, 1.0)).expect("valid");
        assert_eq!(safe.samples(), &samples[..]);
        let (v, a) = (safe.peak_speed(), safe.peak_accel());
        assert!(close(v.y, 0.2) && close(v.z, 0.1) && close(v.phi, 1.0), "{v:?}");
        assert!(close(a.y, 1.0) && close(a.z, 0.0) && close(a.phi, 10.0), "{a:?}");
        assert!(close(safe.duration_s(), 0.2));
        assert_eq!(safe.dt_s(), 0.1);
        assert_eq!(safe.first_pose(), Pose::new(-0.2, 0.0, 1.0));
        assert_eq!(safe.last_pose(), Pose::new(-0.17, 0.02, 1.1));
        assert_eq!(safe.recheck(&limits(), Pose::new(-0.2, 0.0, 1.0)), Ok(()));
    }

    #[test]
    fn repeated_time_is_refused_without_a_speed_from_it() {
        // Sample 2 repeats t = 0.1 and jumps y by 0.1 m: no speed is computed over zero time.
        let samples = vec![[0.0, -0.2, 0.0, 1.0], [0.1, -0.2, 0.0, 1.0], [0.1, -0.3, 0.0, 1.0], [0.3, -0.3, 0.0, 1.0]];
        let t = Trajectory { dt_s: 0.1, samples };
        let r = refusal(t, Pose::new(-0.2, 0.0, 1.0));
        assert_eq!(
            kinds(&r),
            [ViolationKind::TimeNotIncreasing, ViolationKind::TimeOffGrid { dt_s: 0.1, tolerance_s: 1e-9 }]
        );
        let not_increasing = &r.violations[0];
        assert_eq!((not_increasing.first_index, not_increasing.count, not_increasing.worst), (2, 1, 0.0));
        assert_eq!((r.violations[1].first_index, r.violations[1].count), (2, 1));
        assert!(close(r.violations[1].worst, -0.1));
    }

    #[test]
    fn reversed_time_is_refused() {
        let samples = vec![[0.0, -0.2, 0.0, 1.0], [0.02, -0.2, 0.0, 1.0], [0.01, -0.2, 0.0, 1.0]];
        let r = refusal(Trajectory { dt_s: 0.01, samples }, Pose::new(-0.2, 0.0, 1.0));
        let v = r.find(|k| *k == ViolationKind::TimeNotIncreasing).expect("reported");
        assert_eq!((v.first_index, v.count), (2, 1));
        assert!(close(v.worst, -0.01));
    }

    #[test]
    fn nan_is_reported_once_as_non_finite() {
        let t = traj(&[(-0.2, 0.0, 1.0), (-0.2, f64::NAN, 1.0), (-0.2, 0.0, 1.0)]);
        let r = refusal(t, Pose::new(-0.2, 0.0, 1.0));
        assert_eq!(kinds(&r), [ViolationKind::NonFinite]);
        assert_eq!((r.violations[0].first_index, r.violations[0].count), (1, 1));
        assert!(r.violations[0].worst.is_nan());
    }

    #[test]
    fn infinite_time_is_non_finite_only() {
        let mut t = traj(&[(-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0)]);
        t.samples[2][0] = f64::INFINITY;
        let r = refusal(t, Pose::new(-0.2, 0.0, 1.0));
        assert_eq!(kinds(&r), [ViolationKind::NonFinite]);
        assert_eq!(r.violations[0].worst, f64::INFINITY);
    }

    #[test]
    fn too_fast_jump_is_refused() {
        // y: −0.2, −0.2, −0.19, −0.19 at dt 0.01: speeds 0, 1, 0 m/s (limit 0.5), so
        // accelerations +100 and −100 m/s² at samples 1 and 2 (limit 5).
        let t = traj(&[(-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0), (-0.19, 0.0, 1.0), (-0.19, 0.0, 1.0)]);
        let r = refusal(t, Pose::new(-0.2, 0.0, 1.0));
        assert_eq!(
            kinds(&r),
            [ViolationKind::TooFast { axis: Axis::Y, max: 0.5 }, ViolationKind::TooAbrupt { axis: Axis::Y, max: 5.0 }]
        );
        let (fast, abrupt) = (&r.violations[0], &r.violations[1]);
        assert_eq!((fast.first_index, fast.count), (1, 1));
        assert!(close(fast.worst, 1.0), "{}", fast.worst);
        assert_eq!((abrupt.first_index, abrupt.count), (1, 2));
        assert!(close(abrupt.worst.abs(), 100.0), "{}", abrupt.worst);
    }

    #[test]
    fn first_sample_off_the_pose_is_refused() {
        let t = traj(&[(-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0)]);
        // Inside the tolerance (4 mm, 0.019 rad): passes.
        assert!(check(t.clone(), &limits(), Pose::new(-0.204, 0.004, 1.019)).is_ok());
        // y 1 cm off, φ 0.05 rad off.
        let r = refusal(t, Pose::new(-0.21, 0.0, 1.05));
        assert_eq!(
            kinds(&r),
            [
                ViolationKind::StartPoseMismatch { axis: Axis::Y, tolerance: 0.005 },
                ViolationKind::StartPoseMismatch { axis: Axis::Phi, tolerance: 0.02 }
            ]
        );
        assert!(close(r.violations[0].worst, 0.01));
        assert!(close(r.violations[1].worst, -0.05));
        // A non-finite current pose never passes.
        let t = traj(&[(-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0)]);
        let r = refusal(t, Pose::new(f64::NAN, 0.0, 1.0));
        assert_eq!(kinds(&r), [ViolationKind::StartPoseMismatch { axis: Axis::Y, tolerance: 0.005 }]);
    }

    #[test]
    fn several_violations_are_all_reported_in_order() {
        let l = SafetyLimits { max_samples: 3, ..limits() };
        let mut t = traj(&[(-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0), (-0.2, 0.0, 3.0), (-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0)]);
        t.samples[0][0] = 0.001; // start time and grid
        t.samples[3][1] = f64::NAN; // non-finite y
        t.samples[4][2] = 0.2; // z out of the box, and jumps
        let r = check(t, &l, Pose::new(-0.3, 0.0, 1.0)).expect_err("refused");
        let phi = Axis::Phi;
        assert_eq!(
            kinds(&r),
            [
                ViolationKind::TooManySamples { count: 5, max: 3 },
                ViolationKind::NonFinite,
                ViolationKind::StartTimeNotZero,
                ViolationKind::TimeOffGrid { dt_s: DT, tolerance_s: SAMPLE_TIME_TOLERANCE_S },
                ViolationKind::OutOfWorkspace { axis: Axis::Z, range: l.z_m },
                ViolationKind::OutOfWorkspace { axis: phi, range: l.phi_rad },
                ViolationKind::TooFast { axis: Axis::Z, max: 0.5 },
                ViolationKind::TooFast { axis: phi, max: 4.0 },
                ViolationKind::TooAbrupt { axis: Axis::Z, max: 5.0 },
                ViolationKind::TooAbrupt { axis: phi, max: 40.0 },
                ViolationKind::StartPoseMismatch { axis: Axis::Y, tolerance: 0.005 },
            ]
        );
        let many = &r.violations[0];
        assert_eq!((many.first_index, many.count, many.worst), (3, 2, 5.0));
        let phi_fast = r.find(|k| *k == ViolationKind::TooFast { axis: phi, max: 4.0 }).expect("reported");
        // φ goes 1 → 3 → 1: 200 rad/s between samples 1–2 and 2–3 (sample 0 is at 0.001 s,
        // so 0–1 is a step of 0 over 0.009 s).
        assert_eq!((phi_fast.first_index, phi_fast.count), (1, 2));
        assert!(close(phi_fast.worst.abs(), 200.0));
        let message = r.to_string();
        assert!(message.starts_with("trajectory refused by the safety gate: 5 samples, more than the maximum 3; "));
        assert!(message.contains("phi out of workspace [0, 2.443] at sample 2 (1 samples, worst 3)"), "{message}");
    }

    #[test]
    fn display_names_axis_limit_index_count_and_worst() {
        let v = Violation {
            kind: ViolationKind::OutOfWorkspace { axis: Axis::Phi, range: limits().phi_rad },
            first_index: 12,
            count: 40,
            worst: 2.9,
        };
        assert_eq!(v.to_string(), "phi out of workspace [0, 2.443] at sample 12 (40 samples, worst 2.9)");
        let v = Violation {
            kind: ViolationKind::TooFast { axis: Axis::Y, max: 0.5 },
            first_index: 3,
            count: 1,
            worst: -0.75,
        };
        assert_eq!(v.to_string(), "y too fast (limit 0.5 m/s) at sample 3 (1 steps, worst -0.75 m/s)");
        assert_eq!(Num(1.0e-7).to_string(), "1.000e-7");
        assert_eq!(Num(123_456.789).to_string(), "123457");
        assert_eq!(Num(f64::NAN).to_string(), "NaN");
    }

    #[test]
    fn empty_bad_spacing_and_invalid_limits_are_refused() {
        let r = refusal(Trajectory { dt_s: f64::NAN, samples: vec![[0.0, -0.2, 0.0, 1.0]] }, Pose::new(-0.2, 0.0, 1.0));
        assert!(matches!(r.violations[0].kind, ViolationKind::BadSampleSpacing { dt_s } if dt_s.is_nan()));
        assert_eq!(r.violations[1].kind, ViolationKind::Empty);
        assert_eq!(r.violations.len(), 2);

        // A trajectory that is fine except that the limits allow anything.
        let t = traj(&[(-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0)]);
        let l = SafetyLimits { max_speed: AxisLimits::new(f64::INFINITY, 0.5, 4.0), ..limits() };
        let r = check(t, &l, Pose::new(-0.2, 0.0, 1.0)).expect_err("refused");
        assert_eq!(r.violations.len(), 1);
        assert!(
            matches!(&r.violations[0].kind, ViolationKind::InvalidLimits { error } if error.field == "max_speed.y")
        );
    }

    #[test]
    fn too_long_reports_the_latest_time() {
        let l = SafetyLimits { max_duration_s: 0.015, ..limits() };
        let t = traj(&[(-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0), (-0.2, 0.0, 1.0)]);
        let r = check(t, &l, Pose::new(-0.2, 0.0, 1.0)).expect_err("refused");
        assert_eq!(r.violations.len(), 1);
        let v = &r.violations[0];
        assert!(
            matches!(v.kind, ViolationKind::TooLong { duration_s, max_s } if close(duration_s, 0.03) && max_s == 0.015)
        );
        assert_eq!((v.first_index, v.count), (2, 2));
    }

    #[test]
    fn recheck_uses_the_new_limits_and_pose() {
        // Speeds 0.1 and 0.2 m/s (dt 0.1 s), acceleration 1 m/s².
        let t = Trajectory {
            dt_s: 0.1,
            samples: vec![[0.0, -0.2, 0.0, 1.0], [0.1, -0.19, 0.0, 1.0], [0.2, -0.17, 0.0, 1.0]],
        };
        let from = Pose::new(-0.2, 0.0, 1.0);
        let safe = check(t, &limits(), from).expect("valid");
        assert_eq!(safe.recheck(&limits(), from), Ok(()));
        let tight = SafetyLimits { max_speed: AxisLimits::new(0.15, 0.5, 4.0), ..limits() };
        let r = safe.recheck(&tight, from).expect_err("0.2 m/s > 0.15 m/s");
        assert_eq!(kinds(&r), [ViolationKind::TooFast { axis: Axis::Y, max: 0.15 }]);
        let r = safe.recheck(&limits(), Pose::new(-0.2, 0.05, 1.0)).expect_err("z 5 cm off");
        assert_eq!(kinds(&r), [ViolationKind::StartPoseMismatch { axis: Axis::Z, tolerance: 0.005 }]);
    }

    /// Smallest `k` with the closed form kept at `T = k·dt`, computed the plain way.
    fn closed_form_fits(from: Pose, to: Pose, duration_s: f64, l: &SafetyLimits, fraction: f64, min_s: f64) -> bool {
        let speed = [l.max_speed.y, l.max_speed.z, l.max_speed.phi];
        let accel = [l.max_accel.y, l.max_accel.z, l.max_accel.phi];
        let delta = [to.y_m - from.y_m, to.z_m - from.z_m, to.phi_rad - from.phi_rad];
        let mut ok = duration_s >= min_s;
        for a in 0..3 {
            ok &= 1.875 * delta[a].abs() / duration_s <= fraction * speed[a] * (1.0 + 1e-12);
            ok &= 5.7735 * delta[a].abs() / (duration_s * duration_s) <= fraction * accel[a] * (1.0 + 1e-4);
        }
        ok
    }

    #[test]
    fn min_jerk_move_passes_the_gate_and_keeps_the_closed_form() {
        let l = limits();
        let dt = 1.0 / 60.0;
        let cases = [
            (Pose::new(-0.3, -0.05, 0.2), Pose::new(-0.15, 0.08, 2.0), 0.5, 0.0),
            (Pose::new(-0.11, 0.09, 2.4), Pose::new(-0.34, -0.09, 0.01), 0.5, 0.5),
            (Pose::new(-0.2, 0.0, 0.0), Pose::new(-0.2, 0.0, 7.0 * std::f64::consts::PI / 9.0), 1.0, 0.0),
            (Pose::new(-0.2, 0.0, 1.0), Pose::new(-0.201, 0.0, 1.0), 0.5, 2.0),
            (Pose::new(-0.2, 0.0, 1.0), Pose::new(-0.2, 0.0, 1.0), 0.5, 0.0),
        ];
        for (from, to, fraction, min_s) in cases {
            let t = min_jerk_move(from, to, dt, &l, fraction, min_s);
            let k = t.samples.len() - 1;
            let duration_s = k as f64 * dt;
            assert_eq!(t.dt_s, dt);
            assert_eq!(t.duration_s(), duration_s);
            assert_eq!(min_jerk_duration_s(from, to, dt, &l, fraction, min_s), Some(duration_s));
            assert!(closed_form_fits(from, to, duration_s, &l, fraction, min_s), "{from:?} → {to:?}: {k} steps");
            if k > 1 {
                let shorter = (k - 1) as f64 * dt;
                assert!(!closed_form_fits(from, to, shorter, &l, fraction, min_s), "{from:?} → {to:?}: {k} steps");
            }
            let safe = check(t, &l, from).expect("a min-jerk move within the limits passes");
            assert_eq!(safe.first_pose(), from);
            assert_eq!(safe.last_pose(), to);
            let (v, a) = (safe.peak_speed(), safe.peak_accel());
            for axis in Axis::ALL {
                assert!(v.get(axis) <= fraction * l.max_speed.get(axis), "{axis}: {v:?}");
                assert!(a.get(axis) <= fraction * l.max_accel.get(axis), "{axis}: {a:?}");
            }
        }
        // y 0.15 m at half of 0.5 m/s: speed needs T ≥ 1.875·0.15/0.25 = 1.125 s, acceleration
        // T ≥ √(5.7735·0.15/2.5) = 0.589 s; 1.125 s is 67.5 steps of 1/60 s, so 68 steps.
        let t = min_jerk_move(Pose::new(-0.3, 0.0, 1.0), Pose::new(-0.15, 0.0, 1.0), dt, &l, 0.5, 0.0);
        assert_eq!(t.samples.len(), 69);
        // From rest: the first and last steps are tiny.
        assert!((t.samples[1][1] - t.samples[0][1]).abs() < 1e-4);
        // The minimum duration dominates a tiny move: 2 s = 120 steps.
        let t = min_jerk_move(Pose::new(-0.2, 0.0, 1.0), Pose::new(-0.201, 0.0, 1.0), dt, &l, 0.5, 2.0);
        assert_eq!(t.samples.len(), 121);
    }

    #[test]
    fn min_jerk_move_without_a_possible_move_is_refused() {
        let l = limits();
        let from = Pose::new(-0.2, 0.0, 1.0);
        for (to, dt, fraction) in [
            (Pose::new(f64::NAN, 0.0, 1.0), 0.01, 0.5),
            (Pose::new(-0.3, 0.0, 1.0), 0.0, 0.5),
            (Pose::new(-0.3, 0.0, 1.0), 0.01, f64::NAN),
            (Pose::new(-0.3, 0.0, 1.0), 1e-6, 0.5), // needs far more than 10 000 samples
        ] {
            let t = min_jerk_move(from, to, dt, &l, fraction, 0.0);
            assert!(t.samples.is_empty());
            assert_eq!(min_jerk_duration_s(from, to, dt, &l, fraction, 0.0), None);
            let r = check(t, &l, from).expect_err("refused");
            assert!(r.violations.iter().any(|v| v.kind == ViolationKind::Empty));
        }
    }
}
