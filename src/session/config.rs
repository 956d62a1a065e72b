//! Configuration of a session. Every field has a default (`#[serde(default)]`), so a
//! config file names only what differs, and files written by older versions keep loading.

use serde::{Deserialize, Serialize};

use super::protocol::ReadMode;
use super::safety::{LimitsError, SafetyLimits};
use crate::error::{self, ParamError};
use crate::learn::pi2::Pi2Config;
use crate::learn::schedule::{ScheduleConfig, ShapeConfig};
use crate::task::PourTask;

/// Everything a session is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SessionConfig {
    /// Free-form name shown to the operator.
    pub name: String,
    /// Seed of every random draw of the session (exploration noise, simulated devices).
    pub seed: u64,
    /// The learning procedure (task, learners, epochs); robot settings by default.
    pub schedule: ScheduleConfig,
    /// Liquid in the bottle at the start of every trial (g).
    pub fill_g: f64,
    /// Validation of scale readings.
    pub validation: ValidationConfig,
    /// What happens without an operator (headless runs) or before one answers.
    pub policy: Policy,
    /// The tilt check of RAS §3.3.2.
    pub tilt: TiltCheck,
    /// Deadlines for the devices.
    pub timeouts: Timeouts,
    /// How the scale is read after a pour.
    pub scale: ScaleSettings,
    /// The safety gate's limits: no trajectory outside them is ever uploaded.
    pub safety: SafetyLimits,
    /// Simulated devices (used by `--sim` runs and tests).
    pub sim: SimConfig,
    /// Where the real devices are (used by the hardware drivers).
    pub hardware: HardwareEndpoints,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            name: "pouring session".into(),
            seed: 1,
            schedule: robot_schedule(),
            fill_g: 190.0,
            validation: ValidationConfig::default(),
            policy: Policy::default(),
            tilt: TiltCheck::default(),
            timeouts: Timeouts::default(),
            scale: ScaleSettings::default(),
            safety: SafetyLimits::default(),
            sim: SimConfig::default(),
            hardware: HardwareEndpoints::default(),
        }
    }
}

/// The learning procedure with RAS Table 1's real-robot settings: T = 300, dt = 1/60 s,
/// τ = 2, robot workspace, φ hard-limited to [0, 7π/9], PI² with σ_P = 30, γ_P = 5.
pub fn robot_schedule() -> ScheduleConfig {
    let task = PourTask::robot();
    let l = task.dmp.kernels;
    ScheduleConfig {
        task,
        shape: ShapeConfig::Pi2(Pi2Config { sigma: 30.0, gamma: 5.0, ..Pi2Config::default() }),
        initial_weights: [vec![0.0; l], vec![0.0; l], vec![0.0; l]],
        ..ScheduleConfig::default()
    }
}

impl SessionConfig {
    /// Checks every value of the session's own settings, naming the first bad one; the
    /// learners' schedule is checked where it is built (`Schedule::new`, in `Session::new`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        error::positive("fill_g", self.fill_g)?;
        error::in_range("fill_g", self.fill_g, 0.0, 10_000.0, "in (0, 10000] g")?;
        self.validation.validate()?;
        self.tilt.validate()?;
        self.timeouts.validate()?;
        error::in_range("scale.settle_s", self.scale.settle_s, 0.0, 600.0, "in [0, 600] s")?;
        self.safety.validate()?;
        self.policy.validate()?;
        error::in_range("sim.noise_g", self.sim.noise_g, 0.0, 1000.0, "in [0, 1000] g")?;
        Ok(())
    }
}

/// A configuration value that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A session value out of its range; the error names it (e.g. `timeouts.tare_s`).
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The safety gate's limits (`safety`) fail their own validation.
    #[error(transparent)]
    Limits(#[from] LimitsError),
}

/// Validation of scale readings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ValidationConfig {
    /// Readings below this (g) count as zero: with a glass on the scale after a pour, a
    /// zero is a false reading, not a total spill.
    pub zero_threshold_g: f64,
    /// Allowed excess over the fill (g) and allowed disagreement between repeated
    /// readings of one trial.
    pub tolerance_g: f64,
    /// Flag readings the scale did not report as stable.
    pub require_stable: bool,
}

impl Default for ValidationConfig {
    fn default() -> Self {
        Self { zero_threshold_g: 1.0, tolerance_g: 15.0, require_stable: true }
    }
}

impl ValidationConfig {
    fn validate(&self) -> Result<(), ParamError> {
        error::in_range("validation.zero_threshold_g", self.zero_threshold_g, 0.0, 1000.0, "in [0, 1000] g")?;
        error::in_range("validation.tolerance_g", self.tolerance_g, 0.0, 1000.0, "in [0, 1000] g")?;
        Ok(())
    }
}

/// What to do with a reading without asking (headless) — or what an operator is asked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FlaggedPolicy {
    /// Ask the operator (interactive sessions).
    Ask,
    /// Re-read up to `Policy::max_reading_retries` times, then reject (a gap).
    RetryThenReject,
    /// Reject the reading at once, without re-reading: the trial becomes a gap.
    Reject,
}

/// What the session decides itself instead of asking a person (accepting, re-reading,
/// preparing, retrying); the default asks about everything.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Policy {
    /// Accept readings that pass validation without asking.
    pub auto_accept: bool,
    /// What happens to a flagged reading.
    pub on_flagged: FlaggedPolicy,
    /// Re-reads of one trial before giving up.
    pub max_reading_retries: u32,
    /// Consider bottle refilled and glass emptied without asking (simulated devices).
    pub auto_prepare: bool,
    /// Retry a trial after a fault this many times without asking (0 = always ask). Only
    /// faults that are safe to retry (`FaultKind::is_retryable`) are: an e-stop, a
    /// disconnect, a watchdog trip or a failed save always wait for a person.
    pub auto_retry_faults: u32,
}

impl Default for Policy {
    fn default() -> Self {
        Self {
            auto_accept: false,
            on_flagged: FlaggedPolicy::Ask,
            max_reading_retries: 2,
            auto_prepare: false,
            auto_retry_faults: 0,
        }
    }
}

impl Policy {
    fn validate(&self) -> Result<(), ParamError> {
        let max = |name, v: u32| error::in_range(name, f64::from(v), 0.0, 100.0, "in [0, 100]");
        max("policy.max_reading_retries", self.max_reading_retries)?;
        max("policy.auto_retry_faults", self.auto_retry_faults)?;
        Ok(())
    }

    /// The headless policy of `pourlab run --sim --auto-accept`.
    pub fn headless() -> Self {
        Self {
            auto_accept: true,
            on_flagged: FlaggedPolicy::RetryThenReject,
            max_reading_retries: 2,
            auto_prepare: true,
            auto_retry_faults: 2,
        }
    }
}

/// The tilt check (RAS §3.3.2): a trajectory whose final part has a mean tilt below
/// `min_mean_rad` cannot pour and is regenerated with fresh noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TiltCheck {
    /// Smallest accepted mean tilt of the final part (rad); 5π/8 in the paper.
    pub min_mean_rad: f64,
    /// Final fraction of the trajectory that is averaged (1/3: the last 1.67 s of 5 s).
    pub tail_fraction: f64,
    /// Attempts before the trial is given up.
    pub max_attempts: u32,
}

impl Default for TiltCheck {
    fn default() -> Self {
        Self { min_mean_rad: 5.0 * std::f64::consts::PI / 8.0, tail_fraction: 1.0 / 3.0, max_attempts: 20 }
    }
}

impl TiltCheck {
    fn validate(&self) -> Result<(), ParamError> {
        error::in_range("tilt.min_mean_rad", self.min_mean_rad, 0.0, std::f64::consts::PI, "in [0, π] rad")?;
        if !(self.tail_fraction > 0.0 && self.tail_fraction <= 1.0) {
            return Err(ParamError { name: "tilt.tail_fraction", value: self.tail_fraction, expected: "in (0, 1]" });
        }
        error::in_range("tilt.max_attempts", f64::from(self.max_attempts), 1.0, 1000.0, "in [1, 1000]")?;
        Ok(())
    }

    /// Mean tilt of the final part of `phi`.
    pub fn tail_mean(&self, phi: &[f64]) -> f64 {
        let n = phi.len();
        if n == 0 {
            return f64::NAN;
        }
        let k = ((n as f64 * self.tail_fraction).ceil() as usize).clamp(1, n);
        phi[n - k..].iter().sum::<f64>() / k as f64
    }
}

/// Deadlines of the session's waits on the devices, in session seconds: each in
/// [0.01, 600] s, `arm_ready_s` in [0.1, 3600] s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timeouts {
    /// From the tare command to the scale's answer; a miss raises `FaultKind::TareTimeout`.
    pub tare_s: f64,
    /// The bridge validating an uploaded trajectory.
    pub upload_s: f64,
    /// Extra time after the trajectory's duration before motion counts as hung.
    pub motion_margin_s: f64,
    /// From a reading request to the scale's answer; a miss is a reading without a weight.
    pub reading_s: f64,
    /// The bridge confirming a stop.
    pub stop_s: f64,
    /// A planned trial waiting for the arm to become ready (the bridge's `READY` after a
    /// connect, a fault or a reset): then a person decides (`FaultKind::ArmNotReady`).
    pub arm_ready_s: f64,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self { tare_s: 10.0, upload_s: 5.0, motion_margin_s: 5.0, reading_s: 15.0, stop_s: 3.0, arm_ready_s: 30.0 }
    }
}

impl Timeouts {
    fn validate(&self) -> Result<(), ParamError> {
        let range = |name, v| error::in_range(name, v, 0.01, 600.0, "in [0.01, 600] s");
        range("timeouts.tare_s", self.tare_s)?;
        range("timeouts.upload_s", self.upload_s)?;
        range("timeouts.motion_margin_s", self.motion_margin_s)?;
        range("timeouts.reading_s", self.reading_s)?;
        range("timeouts.stop_s", self.stop_s)?;
        error::in_range("timeouts.arm_ready_s", self.arm_ready_s, 0.1, 3600.0, "in [0.1, 3600] s")?;
        Ok(())
    }
}

/// How the scale is read after a pour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScaleSettings {
    /// Wait after the motion is done before reading (s): the last drips fall and the
    /// scale settles.
    pub settle_s: f64,
    /// Stable (`S`) or immediate (`SI`) reading.
    pub mode: ReadMode,
}

impl Default for ScaleSettings {
    fn default() -> Self {
        Self { settle_s: 1.0, mode: ReadMode::Stable }
    }
}

/// The in-process simulated devices' reading noise, false zeros and injected faults
/// (`SimDevices`; ignored by real devices and the hardware simulators).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Reading noise: uniform in ±`noise_g` (RAS §3.3: ±10 g).
    pub noise_g: f64,
    /// One false zero reading in this many (0 = never; RAS: 20).
    pub false_zero_one_in: u32,
    /// Trials (0-based) during whose motion the simulated robot reports a fault.
    pub robot_fault_trials: Vec<usize>,
    /// Trials whose first reading request times out.
    pub scale_timeout_trials: Vec<usize>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self { noise_g: 10.0, false_zero_one_in: 20, robot_fault_trials: Vec::new(), scale_timeout_trials: Vec::new() }
    }
}

/// Where the real devices are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct HardwareEndpoints {
    /// Scale URL (`serial:///dev/ttyUSB0?baud=9600` or `tcp://host:4001`).
    pub scale: Option<String>,
    /// Robot bridge URL (`tcp://host:port`).
    pub robot: Option<String>,
}
