//! The one view model both operator UIs draw: [`Session::view`](super::machine::Session::view) gives everything a GUI or
//! a TUI shows — phase, progress, the prompt in force, the actions allowed now, the
//! current trial with its trajectory and the pouring model's prediction, the cost curve
//! with gaps, epoch test costs, the goal path, the learner (weights, goals, the value
//! function sampled on a grid with its gradient arrows already scaled), the devices and a
//! log. The replay timeline ([`super::replay::Timeline::view`]) returns the same type for
//! trial n of a saved session, so live and replay are drawn by one code path, and nothing
//! is computed in a UI.
//!
//! The value field is the only costly part (a grid of VFA evaluations); it is cached per
//! learner state and slice, so a view of a 1,000-trial session costs well under a
//! millisecond when the learners have not changed.

use std::sync::Arc;

use super::fault::FaultKind;
pub use super::field::{ARROW_EVERY, FIELD_GRID, FieldCache, FieldView};
use super::protocol::{Action, Prompt, RequestId};
use super::record::{
    DecisionRecord, FaultRecord, Flag, IgnoredEvent, RawReading, TiltAttempt, TrialCounts, TrialStatus,
};
use super::safety::Trajectory;
use super::status::{ArmStatus, LogEntry, ScaleStatus, State};
use super::timer::Timer;
use super::trajectory::PourPrediction;
use crate::kinematics::{ArmModel, JointPath};
use crate::learn::schedule::Stage;
use crate::pouring::PourGeometry;
use crate::task::{DOFS, Range, Workspace};

/// What the machine is doing, with the details a UI shows.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Not started (or resumed and not started yet).
    Idle,
    /// Holding before the next trial.
    Paused,
    /// A trial is planned but the arm cannot move yet.
    WaitingForRobot {
        /// Why the arm cannot move yet, for the operator (not ready, e-stop, a stop unconfirmed).
        why: String,
    },
    /// Moving back to the start pose.
    Returning {
        /// When the current step began (s): the upload, the `START` sent, or `STARTED` seen.
        since_s: f64,
        /// Length of the return trajectory (s); 0 while no motion request is in flight.
        duration_s: f64,
    },
    /// Waiting for the operator to refill the bottle and empty the glass.
    Preparing,
    /// Waiting for the scale to answer the tare (empty glass on the scale).
    Taring,
    /// Uploading the trial's trajectory.
    Uploading,
    /// The trial's trajectory runs.
    Moving {
        /// When the current step began (s): the `START` sent, then the bridge's `STARTED`.
        since_s: f64,
        /// Duration of the trajectory (s).
        duration_s: f64,
    },
    /// Waiting for drips to settle.
    Settling {
        /// Session time the settle delay ends and the scale is read (s).
        until_s: f64,
    },
    /// Waiting for the scale.
    Reading {
        /// Reading request number within the trial (1-based).
        attempt: u32,
    },
    /// The operator decides about a reading.
    Deciding {
        /// The reading, if any.
        grams: Option<f64>,
        /// Why the last reading was flagged; empty for a clean value and for a timeout or error.
        flags: Vec<Flag>,
    },
    /// The operator confirms a flagged typed value.
    Confirming {
        /// The value the operator typed (g).
        grams: f64,
        /// Why the typed value was flagged (at least one flag).
        flags: Vec<Flag>,
    },
    /// Waiting for the shell to save.
    Saving,
    /// A fault is active.
    Faulted {
        /// The kind of the active fault (`Internal` if its record is missing).
        kind: FaultKind,
        /// What went wrong in words, as recorded with the fault.
        message: String,
    },
    /// Every epoch has run; the session is over.
    Finished,
    /// Aborted; the file resumes.
    Aborted,
    /// A saved session, shown after `trials_done` of its trials.
    Replay {
        /// How many of the file's completed trials the view includes (0 to `of`).
        trials_done: usize,
        /// Trials in the file.
        of: usize,
    },
}

impl Phase {
    /// A short title ("moving", "deciding", …).
    pub fn title(&self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Paused => "paused",
            Phase::WaitingForRobot { .. } => "waiting for the arm",
            Phase::Returning { .. } => "returning to start",
            Phase::Preparing => "prepare the trial",
            Phase::Taring => "taring",
            Phase::Uploading => "uploading",
            Phase::Moving { .. } => "pouring",
            Phase::Settling { .. } => "settling",
            Phase::Reading { .. } => "reading the scale",
            Phase::Deciding { .. } => "decide about the reading",
            Phase::Confirming { .. } => "confirm the typed value",
            Phase::Saving => "saving",
            Phase::Faulted { .. } => "FAULT",
            Phase::Finished => "finished",
            Phase::Aborted => "aborted (resumable)",
            Phase::Replay { .. } => "replay",
        }
    }
}

/// Where the session is.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Epoch in progress (0-based; equals `epochs` when done).
    pub epoch: usize,
    /// Epochs in the session.
    pub epochs: usize,
    /// Trial within the epoch (0-based).
    pub trial_in_epoch: usize,
    /// Trials in one epoch as the schedule lays it out (at least 1).
    pub trials_per_epoch: usize,
    /// Stage of the trial in flight (or next).
    pub stage: Option<Stage>,
    /// Trials completed in the whole session (accepted, rejected or skipped).
    pub trials_done: usize,
    /// Trials in the whole session (estimated from the current epoch layout).
    pub trials_total: usize,
    /// Session time since the first trial started (s).
    pub elapsed_s: f64,
    /// Completed trials per minute of session time.
    pub trials_per_minute: Option<f64>,
    /// Estimated session time left (s).
    pub eta_s: Option<f64>,
}

/// One point of the cost curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CostPoint {
    /// Index of the trial, from 0 (the operator sees it plus 1).
    pub trial: usize,
    /// Epoch of the trial, from 0.
    pub epoch: usize,
    /// Cost (g); `None` for rejected or skipped trials (a gap).
    pub cost_g: Option<f64>,
    /// True for a noise-free test trial (`Stage::Test`); false for exploration and probing.
    pub test: bool,
    /// How the trial ended; only an `Accepted` one has a cost on the curve.
    pub status: TrialStatus,
    /// Faults recorded in it (each retried or decided before the trial ended).
    pub faults: usize,
    /// Readings of it that were not taken: flagged (a false zero, unstable, …) or failed
    /// (timeout, error), each read again or rejected.
    pub refused_readings: usize,
}

/// The test cost of an epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct EpochTest {
    /// The epoch, from 0.
    pub epoch: usize,
    /// Trial that ended it.
    pub trial: usize,
    /// Its test cost (g).
    pub cost_g: Option<f64>,
}

/// The goal one trial used (completed, or the one in flight): a point on the goal path.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalPoint {
    /// Index of the trial, from 0 (the operator sees it plus 1).
    pub trial: usize,
    /// Goal (y, z, φ).
    pub goal: [f64; DOFS],
    /// True for a noise-free test trial (`Stage::Test`); false for exploration and probing.
    pub test: bool,
}

/// The current trial (in flight), or the last completed one.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialView {
    /// Index of the trial, from 0 (the operator sees it plus 1).
    pub index: usize,
    /// Epoch of the trial, from 0.
    pub epoch: usize,
    /// Explore, probe or test, as the schedule planned it; `None` only in a record without it.
    pub stage: Option<Stage>,
    /// Goal (y, z, φ).
    pub goal: [f64; DOFS],
    /// True for the trial in flight; false when this is the last completed one.
    pub in_flight: bool,
    /// How it ended (or `InFlight`).
    pub status: TrialStatus,
    /// Cost (g), when accepted.
    pub cost_g: Option<f64>,
    /// The trajectory the safety gate passed for it; `None` until planned, or if it never ran.
    pub trajectory: Option<Arc<Trajectory>>,
    /// The pouring model's prediction along it.
    pub pour: Option<Arc<PourPrediction>>,
    /// Its joint path (with an arm model in the gate): what the hardware panel shows
    /// against the limits, and the stick figure of the side view.
    pub joints: Option<Arc<JointPath>>,
    /// Time into the trajectory now (s), while it runs.
    pub motion_t_s: Option<f64>,
    /// Tilt-check and gate attempts.
    pub attempts: Vec<TiltAttempt>,
    /// Every reading of the trial so far, in arrival order, flagged and failed ones included.
    pub readings: Vec<RawReading>,
    /// Every decision about the trial so far, by the operator or the policy, in order.
    pub decisions: Vec<DecisionRecord>,
    /// Every fault raised during the trial so far, in order.
    pub faults: Vec<FaultRecord>,
}

impl SessionView {
    /// Where to mark trials with faults on the cost curve: (trial number from 1, its cost
    /// or 0 for a gap), one per trial that met a fault.
    pub fn fault_marks(&self) -> Vec<(f64, f64)> {
        self.costs.iter().filter(|c| c.faults > 0).map(|c| ((c.trial + 1) as f64, c.cost_g.unwrap_or(0.0))).collect()
    }

    /// Where to mark trials with refused readings (flagged or failed, read again or
    /// rejected) on the cost curve: (trial number from 1, its cost or 0 for a gap).
    pub fn refused_reading_marks(&self) -> Vec<(f64, f64)> {
        self.costs
            .iter()
            .filter(|c| c.refused_readings > 0)
            .map(|c| ((c.trial + 1) as f64, c.cost_g.unwrap_or(0.0)))
            .collect()
    }
}

impl TrialView {
    /// Every fault of the trial in words, one line each, as every front end shows them:
    /// `FAULT robot fault at 812.4 s: SERVO_ALARM joint 4 (silence)`.
    pub fn fault_lines(&self) -> Vec<String> {
        self.faults
            .iter()
            .map(|f| {
                let cause = f.cause.as_ref().map(|c| format!(" ({})", c.word())).unwrap_or_default();
                format!("FAULT {} at {:.1} s: {}{cause}", f.kind, f.at_s, f.message)
            })
            .collect()
    }
}

/// A trajectory to compare the current one with.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceTrajectory {
    /// Index of the trial, from 0 (the operator sees it plus 1).
    pub trial: usize,
    /// Its cost (g), for the best trial.
    pub cost_g: Option<f64>,
    /// That trial's trajectory, as the safety gate passed it.
    pub trajectory: Arc<Trajectory>,
}

/// The learners as of the view: weights, goals, exploration noise and the value field.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerView {
    /// Weights of every DOF.
    pub weights: [Vec<f64>; DOFS],
    /// The goal learner's next goal (the VFA's or the GP model's: where exploration
    /// stands) while goals are learned; `None` for the goal by CMA (a random draw), once
    /// goal learning has ended (every trial then runs at `best_goal`, with a restart
    /// from the best test at that test's goal) and when goals are not learned.
    pub current_goal: Option<Vec<f64>>,
    /// Best goal so far.
    pub best_goal: [f64; DOFS],
    /// Exploration noise level of each shape learner `(dof, σ)`.
    pub noise: Vec<(usize, f64)>,
    /// The value function, when goals are learned.
    pub field: Option<Arc<FieldView>>,
}

/// The devices as the session knows them.
#[derive(Debug, Clone, PartialEq)]
pub struct DevicesView {
    /// The arm as the session mirrors it, with why its link was last lost.
    pub arm: ArmStatus,
    /// The robot request in flight.
    pub robot_request: Option<RequestId>,
    /// The scale as the session knows it: identity, link loss, last tare and last reading.
    pub scale: ScaleStatus,
    /// The scale request in flight.
    pub scale_request: Option<RequestId>,
    /// The save waiting for confirmation.
    pub save_request: Option<RequestId>,
    /// The last save failed.
    pub save_failed: bool,
    /// The next deadline and what it is for.
    pub deadline: Option<(Timer, f64)>,
    /// Events recorded and ignored so far.
    pub ignored: usize,
    /// The last of them.
    pub last_ignored: Option<IgnoredEvent>,
}

/// Limits and set-up a UI draws against.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupView {
    /// The config's free-form `name`, shown in the UIs' title line.
    pub name: String,
    /// Liquid per trial (g).
    pub fill_g: f64,
    /// Tilt-check threshold: smallest mean φ of the final part (rad), 5π/8.
    pub tilt_threshold_rad: f64,
    /// Final fraction averaged by the tilt check.
    pub tilt_tail_fraction: f64,
    /// The φ hard limit of trajectory generation (rad).
    pub phi_limit_rad: Range,
    /// The task's workspace (goals are clamped into it).
    pub workspace: Workspace,
    /// The pouring model's geometry (glass, bottle) for the side view.
    pub geometry: PourGeometry,
    /// Sample spacing of trajectories (s).
    pub dt_s: f64,
    /// The arm's kinematic model of the gate, if it has one.
    pub arm: Option<Arc<ArmModel>>,
}

/// Everything an operator UI draws.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionView {
    /// Session time of the view (s).
    pub now_s: f64,
    /// The machine's [`State`]; `phase` adds the details a UI shows.
    pub state: State,
    /// What the machine is doing, with its times and values; `Replay` in a replay.
    pub phase: Phase,
    /// Epoch and trial counts, elapsed time, pace and the estimated time left.
    pub progress: Progress,
    /// A pause is requested.
    pub paused: bool,
    /// The prompt in force.
    pub prompt: Option<Prompt>,
    /// Operator actions allowed now (exactly what `handle` accepts).
    pub actions: Vec<Action>,
    /// The current trial, or the last completed one.
    pub trial: Option<TrialView>,
    /// The first trial's trajectory.
    pub initial: Option<ReferenceTrajectory>,
    /// The best accepted trial's trajectory.
    pub best: Option<ReferenceTrajectory>,
    /// Cost per completed trial (gaps as `None`).
    pub costs: Vec<CostPoint>,
    /// Test cost per finished epoch.
    pub epoch_tests: Vec<EpochTest>,
    /// The goal of every completed trial and of the one in flight, in order.
    pub goals: Vec<GoalPoint>,
    /// The learners' weights, goals, exploration noise and value field as of the view.
    pub learner: LearnerView,
    /// Arm and scale, requests in flight, the save, the next deadline and the ignored events.
    pub devices: DevicesView,
    /// Config values the UIs draw against: fill, tilt threshold, workspace, geometry, arm.
    pub setup: SetupView,
    /// Recent log lines, oldest first.
    pub log: Vec<LogEntry>,
    /// How the trials ended so far, readings and faults.
    pub counts: TrialCounts,
}

/// What a view is computed with.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ViewOptions {
    /// For a 3-D goal space: the φ slice of the value field (default: the current goal's).
    pub field_slice_phi_rad: Option<f64>,
    /// Session time to draw at (a shell's clock between events, for the motion's
    /// progress); default: the time of the last event.
    pub now_s: Option<f64>,
}

/// Log lines in a view.
pub const VIEW_LOG: usize = 50;
