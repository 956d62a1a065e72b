//! The session state machine: `handle(event, now_s)` in, `poll_command()` out,
//! `poll_deadline()` for the earliest named deadline. Nothing else: the vocabulary is in
//! [`protocol`](super::protocol), the faults in [`fault`](super::fault), the deadlines in
//! [`timer`](mod@super::timer), the gate in [`safety`](mod@super::safety), what the UIs
//! draw in [`view`](mod@super::view).
//!
//! One trial goes through these states (the operator may pause between trials, stop the
//! trial or abort at any time; every device failure leads to [`State::Faulted`]):
//!
//! ```text
//! Saving ─Saved→ plan (tilt check + safety gate, regenerate) → [Returning: move back to the
//!   start pose] → Preparing ─BottleRefilled→ Taring ─Tared→ Uploading ─Accepted→ Moving
//!   ─Done→ Settling ─(settle delay)→ Reading ─Reading→ (validate) → Deciding [─Enter→
//!   Confirming] ─Accept/Reject/…→ (report to learners) → Saving → next trial
//! ```
//!
//! Invariants (tested with random event sequences): no upload or start while a fault is
//! active, a reading is pending, a save is unconfirmed or the last save failed; every
//! reply is matched to its request by id and every answer to its prompt by id; an event
//! that is refused changes nothing but the record of ignored events
//! ([`SessionError::Refused`]); [`Session::actions`] lists exactly the operator events
//! [`Session::handle`] accepts.

mod view_model;

pub use super::status::{ArmStatus, LOG_LEN, LogEntry, ScaleStatus, State};

use std::collections::VecDeque;
use std::sync::Arc;

use thiserror::Error;

use super::config::{FlaggedPolicy, SessionConfig};
use super::fault::{FaultKind, LinkCause};
use super::protocol::{
    Action, Answer, Command, Event, GivenUp, Motion, Notice, OperatorEvent, Prompt, PromptId, PromptKind, ReadMode,
    RefusedBy, RequestId, RobotCommand, RobotEvent, ScaleCommand, ScaleEvent, ShellEvent,
};
use super::record::{
    ConnectionRecord, DecidedBy, Decision, DecisionRecord, DeviceKind, EpochSnapshot, FaultRecord, Flag, IgnoredEvent,
    RawReading, ReadingSource, SessionRecord, SessionTrial, TiltAttempt, TrialStatus,
};
use super::safety::{self, Pose, SafeTrajectory, Trajectory};
use super::timer::{Timer, TimerTable};
use super::trajectory::{Fnv, PourPrediction, trajectory_of};
use crate::error::ParamError;
use crate::kinematics::{ArmModel, JointPath};
use crate::learn::ShapeLearner;
use crate::learn::schedule::{Schedule, ScheduleError, TrialOutcome, TrialPlan};
use crate::pouring::CostTrace;
use crate::task::{Evaluator, TaskError};

/// Why an event was refused (nothing changed).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Refused {
    /// The action is not allowed now (see [`Session::actions`]).
    #[error("not allowed now")]
    NotNow,
    /// A device reply whose id is not the request in flight.
    #[error("reply {id} is not the request in flight ({})", in_flight.map(|i| i.to_string()).unwrap_or("none".into()))]
    StaleReply {
        /// The id the reply carried.
        id: RequestId,
        /// The request in flight.
        in_flight: Option<RequestId>,
    },
    /// An answer to a prompt that is not in force.
    #[error("answer to {answered}, but {}", in_force.map(|p| format!("{p} is in force")).unwrap_or("no prompt is in force".into()))]
    StalePrompt {
        /// The prompt id the answer named.
        answered: PromptId,
        /// The prompt in force.
        in_force: Option<PromptId>,
    },
    /// A value that cannot be used (a typed reading that is negative or not a number).
    #[error("bad value: {0}")]
    BadValue(String),
    /// `Deadline` before any deadline is due.
    #[error("no deadline is due")]
    NotDue,
}

/// Errors of the session.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SessionError {
    /// The event was refused; nothing changed (it may be in the record of ignored events).
    #[error("{event} refused in state {state:?}: {reason}")]
    Refused {
        /// The event, in words.
        event: String,
        /// The state it arrived in.
        state: State,
        /// Why it was refused; the message shows it after the state.
        reason: Refused,
    },
    /// The core failed while handling an accepted event (a learner or trajectory error).
    /// The session is faulted (`FaultKind::Internal`) and can be saved and resumed.
    #[error("internal failure: {0}")]
    Internal(String),
    /// A bare [`ParamError`] (the parameter's name, its value and what was expected).
    #[error(transparent)]
    Param(#[from] ParamError),
    /// [`SessionConfig::validate`] refused the configuration.
    #[error(transparent)]
    Config(#[from] super::config::ConfigError),
    /// [`Schedule::new`] refused the learning setup, or a recorded trial failed to replay.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// [`Evaluator::new`] refused the task the trajectories are rolled out from.
    #[error(transparent)]
    Task(#[from] TaskError),
    /// A saved session does not replay to the state it claims.
    #[error("session file is inconsistent: {0}")]
    Inconsistent(String),
}

impl SessionError {
    /// True for "refused, nothing changed".
    pub fn is_refusal(&self) -> bool {
        matches!(self, SessionError::Refused { .. })
    }
}

/// The arm as the session mirrors it from the bridge's reports: one state, so that "the
/// bridge last said it may move" is a single fact, never a combination of flags.
///
/// * `Connected` → [`ArmState::NotReady`]; only the bridge's `READY` (the client's
///   `Ready` event) makes it [`ArmState::Ready`].
/// * Any fault the bridge reports → [`ArmState::Faulted`]; an e-stop → [`ArmState::EStop`];
///   a reset after either → `NotReady`; a disconnect → [`ArmState::Disconnected`]. None of
///   these is left except by the bridge's `READY` (after a reset, as `hardware/PROTOCOL.md`
///   defines), so a retry after a fault waits for the arm, not for a timer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ArmState {
    /// No connection to the bridge.
    #[default]
    Disconnected,
    /// Connected, but the bridge has not said `READY` (since connecting or a reset).
    NotReady {
        /// Last reported pose: the one `Connected` gave, `None` after a reset until a report.
        pose: Option<Pose>,
    },
    /// The bridge last said `READY`; nothing since took it back.
    Ready {
        /// Last reported pose (`None` while a motion runs, until reported).
        pose: Option<Pose>,
    },
    /// The bridge reported a fault and holds the arm.
    Faulted {
        /// The reported fault; one that is not a robot kind is kept as [`FaultKind::RobotFault`].
        kind: FaultKind,
        /// When it was reported (session time, s).
        since_s: f64,
        /// Last reported pose, kept from before the fault and updated by later reports.
        pose: Option<Pose>,
    },
    /// E-stop active: nothing moves until it is released and reset.
    EStop {
        /// When it was reported (session time, s).
        since_s: f64,
    },
}

impl ArmState {
    /// The arm's last reported pose, if it is known.
    pub fn pose(&self) -> Option<Pose> {
        match self {
            Self::NotReady { pose } | Self::Ready { pose } | Self::Faulted { pose, .. } => *pose,
            Self::Disconnected | Self::EStop { .. } => None,
        }
    }

    /// Connected to the bridge.
    pub fn is_connected(&self) -> bool {
        !matches!(self, Self::Disconnected)
    }

    /// The one predicate behind every upload and start: the bridge last said `READY`,
    /// nothing took it back, and the pose is known.
    pub fn may_move(&self) -> bool {
        matches!(self, Self::Ready { pose: Some(_) })
    }

    /// A new pose report (`PROGRESS`, `DONE`, `STOPPED`); ignored while disconnected or
    /// in e-stop, where the pose is unknown.
    fn set_pose(&mut self, new: Option<Pose>) {
        match self {
            Self::NotReady { pose } | Self::Ready { pose } | Self::Faulted { pose, .. } => *pose = new,
            Self::Disconnected | Self::EStop { .. } => {}
        }
    }

    /// The summary the UIs show.
    pub fn status(&self) -> ArmStatus {
        ArmStatus {
            connected: self.is_connected(),
            ready: matches!(self, Self::Ready { .. }),
            estop: matches!(self, Self::EStop { .. }),
            held_fault: match self {
                Self::Faulted { kind, .. } => Some(*kind),
                _ => None,
            },
            pose: self.pose(),
            lost: None,
        }
    }

    /// Why the arm may not move, in words (`None` when it may).
    pub fn why_not(&self) -> Option<String> {
        Some(match self {
            Self::Disconnected => "the arm is not connected".into(),
            Self::EStop { .. } => "e-stop active: release it and reset".into(),
            Self::Faulted { kind, .. } => format!("the bridge holds a fault ({kind}): waiting for its READY"),
            Self::NotReady { .. } => "the arm is not ready (waiting for the bridge's READY)".into(),
            Self::Ready { pose: None } => "the arm's pose is unknown".into(),
            Self::Ready { pose: Some(_) } => return None,
        })
    }
}

/// What the session's trajectory ends at and how long it runs, carried by the request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MotionPlan {
    pub(super) motion: Motion,
    pub(super) duration_s: f64,
    /// The trajectory's last sample: where `DONE` must report the arm.
    pub(super) end: Pose,
}

/// The robot request in flight, with what the session observed of it. Upload, start and
/// the motion are one sequence: `Uploading` → (`ACCEPTED`) `Starting` → (`STARTED`)
/// `Moving` → (`DONE`) none; a `DONE` counts only in `Moving`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum RobotRequest {
    /// A trajectory is uploaded; waiting for `ACCEPTED`.
    Uploading { id: RequestId, plan: MotionPlan, since_s: f64 },
    /// `START` sent; waiting for `STARTED`.
    Starting { id: RequestId, plan: MotionPlan, since_s: f64 },
    /// `STARTED` observed at `started_s`; waiting for `DONE`.
    Moving { id: RequestId, plan: MotionPlan, started_s: f64 },
    /// A stop sent; waiting for `STOPPED`.
    Stopping { id: RequestId },
    /// A reset sent (after an e-stop or a held fault); waiting for `RELEASED`.
    Resetting { id: RequestId },
}

impl RobotRequest {
    pub(super) fn id(&self) -> RequestId {
        match self {
            Self::Uploading { id, .. }
            | Self::Starting { id, .. }
            | Self::Moving { id, .. }
            | Self::Stopping { id }
            | Self::Resetting { id } => *id,
        }
    }

    /// The motion it belongs to, with when that phase began (upload or start).
    pub(super) fn motion(&self) -> Option<(MotionPlan, f64)> {
        match self {
            Self::Uploading { plan, since_s, .. } | Self::Starting { plan, since_s, .. } => Some((*plan, *since_s)),
            Self::Moving { plan, started_s, .. } => Some((*plan, *started_s)),
            Self::Stopping { .. } | Self::Resetting { .. } => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum ScaleRequest {
    Tare,
    Read,
}

/// What happens once the pending save is confirmed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum AfterSave {
    BeginTrial,
    Abort,
}

/// A trial's trajectory with what the pouring model predicts for it.
#[derive(Debug, Clone, PartialEq)]
pub struct ShownTrajectory {
    /// Index of the trial, from 0 (the operator sees it plus 1).
    pub trial: usize,
    /// Its samples: as the gate passed them, or on restore regenerated from the recorded plan.
    pub trajectory: Arc<Trajectory>,
    /// The pouring model's prediction along it.
    pub pour: Option<Arc<PourPrediction>>,
    /// Its joint path, when the gate has an arm model.
    pub joints: Option<Arc<JointPath>>,
}

/// The sans-IO session: events into [`Session::handle`], commands out of [`Session::poll_command`].
#[derive(Debug, Clone)]
pub struct Session {
    cfg: SessionConfig,
    schedule: Schedule,
    evaluator: Evaluator,
    state: State,
    started: bool,
    paused: bool,
    aborted: bool,
    commands: VecDeque<Command>,
    timers: TimerTable,
    next_id: u64,
    robot_req: Option<RobotRequest>,
    scale_req: Option<(RequestId, ScaleRequest)>,
    save_req: Option<RequestId>,
    after_save: Option<AfterSave>,
    save_failed: bool,
    prompt: Option<Prompt>,
    fault: Option<FaultRecord>,
    arm: ArmState,
    /// Why the link to the bridge was last lost (until it connects again).
    arm_lost: Option<LinkCause>,
    scale: ScaleStatus,
    /// Everything recorded so far (what the session file stores).
    record: SessionRecord,
    snapshots: Vec<EpochSnapshot>,
    current: Option<SessionTrial>,
    trajectory: Option<SafeTrajectory>,
    shown: Option<ShownTrajectory>,
    initial: Option<ShownTrajectory>,
    best: Option<(f64, ShownTrajectory)>,
    reading_attempts: u32,
    reading_retries: u32,
    returns: u32,
    /// A reset (of an e-stop or a held fault) never restarts motion: after one, the arm may
    /// become ready, but nothing moves until the operator resumes or retries.
    hold_after_reset: bool,
    now_s: f64,
    log: VecDeque<LogEntry>,
    /// The gate's arm model, shared with every view (the config never changes).
    arm_model: Option<Arc<ArmModel>>,
}

type Step = Result<(), SessionError>;

impl Session {
    /// A new session, idle until `Start`.
    pub fn new(cfg: SessionConfig) -> Result<Self, SessionError> {
        cfg.validate()?;
        let schedule = Schedule::new(cfg.schedule.clone(), cfg.seed, 0)?;
        let evaluator = Evaluator::new(&cfg.schedule.task)?;
        Ok(Self {
            arm_model: cfg.safety.arm.as_deref().cloned().map(Arc::new),
            cfg,
            schedule,
            evaluator,
            state: State::Idle,
            started: false,
            paused: false,
            aborted: false,
            commands: VecDeque::new(),
            timers: TimerTable::default(),
            next_id: 1,
            robot_req: None,
            scale_req: None,
            save_req: None,
            after_save: None,
            save_failed: false,
            prompt: None,
            fault: None,
            arm: ArmState::Disconnected,
            arm_lost: None,
            scale: ScaleStatus::default(),
            record: SessionRecord::default(),
            snapshots: Vec::new(),
            current: None,
            trajectory: None,
            shown: None,
            initial: None,
            best: None,
            reading_attempts: 0,
            reading_retries: 0,
            returns: 0,
            hold_after_reset: false,
            now_s: 0.0,
            log: VecDeque::new(),
        })
    }

    /// Rebuilds a session from its records: the learners are fed the recorded outcomes in
    /// order, which reproduces them bit for bit (planning depends only on the seed and
    /// the outcomes). The in-flight trial of an interrupted session is kept as
    /// `interrupted` and will be run again; the rest of the record (faults, decisions,
    /// ignored events, connections) is kept as it is.
    pub fn restore(cfg: SessionConfig, record: SessionRecord) -> Result<Self, SessionError> {
        Self::restore_with(cfg, record, &mut |_, _| {})
    }

    /// [`Session::restore`], calling `on_trial` with the plan each recorded trial ran.
    pub fn restore_with(
        cfg: SessionConfig,
        record: SessionRecord,
        on_trial: &mut dyn FnMut(&TrialPlan, &SessionTrial),
    ) -> Result<Self, SessionError> {
        let SessionRecord { trials, interrupted, session_faults, session_decisions, ignored, connections } = record;
        let mut s = Self::new(cfg)?;
        let mut first_plan: Option<TrialPlan> = None;
        let mut last_plan: Option<TrialPlan> = None;
        let mut best_plan: Option<(f64, TrialPlan)> = None;
        for t in trials {
            let attempt = t.executed_attempt();
            let plan = s.schedule.plan_attempt(attempt).ok_or_else(|| {
                SessionError::Inconsistent(format!("trial {} is past the end of the session", t.index))
            })?;
            if plan.index != t.index {
                return Err(SessionError::Inconsistent(format!(
                    "trial {} recorded where trial {} is due",
                    t.index, plan.index
                )));
            }
            let same_goal = plan.goal.iter().zip(&t.goal).all(|(a, b)| a.to_bits() == b.to_bits());
            if !same_goal || t.stage != Some(plan.stage) {
                return Err(SessionError::Inconsistent(format!(
                    "trial {} was recorded with goal {:?} ({:?}) but replays to {:?} ({:?}): \
                     the file was edited, or written with another configuration",
                    t.index, t.goal, t.stage, plan.goal, plan.stage
                )));
            }
            on_trial(plan, &t);
            let ran = t.tilt_attempts.iter().any(TiltAttempt::runs) || t.tilt_attempts.is_empty();
            if ran {
                if first_plan.is_none() {
                    first_plan = Some(plan.clone());
                }
                last_plan = Some(plan.clone());
                if let Some(c) = t.cost_g.filter(|_| t.status == TrialStatus::Accepted)
                    && best_plan.as_ref().is_none_or(|(b, _)| c < *b)
                {
                    best_plan = Some((c, plan.clone()));
                }
            }
            let outcome = s.outcome_of(&t);
            let rep = s.schedule.report(outcome.as_ref())?;
            if let Some((epoch, test)) = rep.epoch_done {
                s.snapshots.push(s.snapshot(epoch, t.index, test));
            }
            s.now_s = s.now_s.max(t.finished_s);
            s.record.trials.push(t);
        }
        s.initial = first_plan.and_then(|p| s.shown_of(&p));
        s.shown = last_plan.and_then(|p| s.shown_of(&p));
        s.best = best_plan.and_then(|(c, p)| s.shown_of(&p).map(|sh| (c, sh)));
        // the clock goes on from the latest time anything was recorded
        for t in &interrupted {
            s.now_s = s.now_s.max(t.finished_s);
        }
        let times = session_faults.iter().map(|f| f.at_s).chain(session_decisions.iter().map(|d| d.at_s));
        for at_s in times.chain(ignored.iter().map(|e| e.at_s)).chain(connections.iter().map(|c| c.at_s)) {
            s.now_s = s.now_s.max(at_s);
        }
        s.record.interrupted = interrupted;
        s.record.session_faults = session_faults;
        s.record.session_decisions = session_decisions;
        s.record.ignored = ignored;
        s.record.connections = connections;
        s.log_the_record();
        if s.schedule.is_done() {
            s.state = State::Finished;
        }
        Ok(s)
    }

    /// The log a restored session (a replay, a resume) starts with: what its record holds
    /// — every reading with its flags, fault, decision and trial outcome, in time order —
    /// the last [`LOG_LEN`] of them.
    fn log_the_record(&mut self) {
        let mut entries: Vec<LogEntry> = Vec::new();
        let fault = |f: &FaultRecord| LogEntry {
            at_s: f.at_s,
            warn: true,
            text: match &f.cause {
                Some(cause) => format!("FAULT {}: {} ({})", f.kind, f.message, cause.word()),
                None => format!("FAULT {}: {}", f.kind, f.message),
            },
        };
        let interrupted = self.record.interrupted.iter().map(|t| (t, true));
        for (t, cut_short) in self.record.trials.iter().map(|t| (t, false)).chain(interrupted) {
            let n = t.index + 1;
            for r in &t.readings {
                let what = match (r.grams, &r.error) {
                    (Some(g), _) => format!("reading {g:.1} g"),
                    (None, Some(e)) => format!("no reading: {e}"),
                    (None, None) => "no reading".into(),
                };
                let flagged = Flag::suffix(&r.flags);
                let warn = !r.flags.is_empty() || r.grams.is_none();
                entries.push(LogEntry { at_s: r.at_s, warn, text: format!("trial {n}: {what}{flagged}") });
            }
            entries.extend(t.faults.iter().map(fault));
            for d in &t.decisions {
                entries.push(LogEntry {
                    at_s: d.at_s,
                    warn: false,
                    text: format!("trial {n}: {} ({})", d.decision.words(), d.by.word()),
                });
            }
            let end = if cut_short {
                "interrupted".to_string()
            } else {
                match t.cost_g {
                    Some(c) => format!("{}, spilled {c:.1} g", t.status.word()),
                    None => format!("{} (a gap)", t.status.word()),
                }
            };
            entries.push(LogEntry { at_s: t.finished_s, warn: cut_short, text: format!("trial {n}: {end}") });
        }
        entries.extend(self.record.session_faults.iter().map(fault));
        entries.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let skip = entries.len().saturating_sub(LOG_LEN);
        self.log = entries.into_iter().skip(skip).collect();
    }

    fn shown_of(&mut self, plan: &TrialPlan) -> Option<ShownTrajectory> {
        let t = trajectory_of(&mut self.evaluator, plan, self.cfg.schedule.task.workspace.phi_rad).ok()?;
        let pour = PourPrediction::of(&self.cfg.schedule.task.geometry, &t).map(Arc::new);
        // the gate's joint path, solved again: the same function of the same samples
        let joints = self
            .cfg
            .safety
            .arm
            .as_deref()
            .map(|arm| Arc::new(JointPath::new(arm, t.dt_s, &t.samples, &arm.solve_path(&t.samples))));
        Some(ShownTrajectory { trial: plan.index, trajectory: Arc::new(t), pour, joints })
    }

    fn outcome_of(&self, t: &SessionTrial) -> Option<TrialOutcome> {
        let grams = t.accepted_g?;
        let steps = self.cfg.schedule.task.dmp.steps;
        Some(TrialOutcome::new(
            CostTrace::terminal_only(steps, crate::pouring::robot_cost_g(self.cfg.fill_g, grams)),
            grams,
        ))
    }

    // ---- accessors -----------------------------------------------------------------------

    /// The configuration the session was created (or restored) with; it never changes.
    pub fn config(&self) -> &SessionConfig {
        &self.cfg
    }

    /// Latest session time seen (s).
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// Where the session is in the trial cycle drawn in the module docs.
    pub fn state(&self) -> State {
        self.state
    }

    /// True once the trial in flight has commanded the arm or been read, so that stopping
    /// now leaves something worth recording.
    pub fn in_flight_started(&self) -> bool {
        self.current.as_ref().is_some_and(|c| !c.faults.is_empty() || !c.readings.is_empty())
            || (self.current.is_some()
                && matches!(
                    self.state,
                    State::Uploading
                        | State::Moving
                        | State::Settling
                        | State::Reading
                        | State::Deciding
                        | State::Confirming
                        | State::Faulted
                ))
    }

    /// True after a reset until the operator resumes or retries: the arm may be ready, but
    /// nothing moves by itself.
    pub fn hold_after_reset(&self) -> bool {
        self.hold_after_reset
    }

    /// True while a pause is requested.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// True once the operator aborted this session (the file resumes).
    pub fn is_aborted(&self) -> bool {
        self.aborted
    }

    /// The learning schedule (learners, history).
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Everything recorded so far: what the session file stores besides the snapshots.
    pub fn record(&self) -> &SessionRecord {
        &self.record
    }

    /// Trials finished so far (accepted, rejected or skipped), in order; not the one in flight.
    pub fn trials(&self) -> &[SessionTrial] {
        &self.record.trials
    }

    /// The trial in flight, if any.
    pub fn current(&self) -> Option<&SessionTrial> {
        self.current.as_ref()
    }

    /// Trials that were interrupted (abort, or a kill before they finished).
    pub fn interrupted(&self) -> &[SessionTrial] {
        &self.record.interrupted
    }

    /// Faults outside any trial.
    pub fn session_faults(&self) -> &[FaultRecord] {
        &self.record.session_faults
    }

    /// Decisions outside any trial (about failed saves).
    pub fn session_decisions(&self) -> &[DecisionRecord] {
        &self.record.session_decisions
    }

    /// Events that were recorded and otherwise ignored (replies to nobody, stale answers).
    pub fn ignored(&self) -> &[IgnoredEvent] {
        &self.record.ignored
    }

    /// Every connect, reconnect and loss of connection of the devices, in order.
    pub fn connections(&self) -> &[ConnectionRecord] {
        &self.record.connections
    }

    fn connection(&mut self, device: DeviceKind, connected: bool, detail: String) {
        self.record.connections.push(ConnectionRecord { at_s: self.now_s, device, connected, detail });
    }

    /// Learner snapshots per epoch.
    pub fn snapshots(&self) -> &[EpochSnapshot] {
        &self.snapshots
    }

    /// The gated trajectory of the trial in flight.
    pub fn trajectory(&self) -> Option<&SafeTrajectory> {
        self.trajectory.as_ref()
    }

    /// The prompt in force.
    pub fn prompt(&self) -> Option<&Prompt> {
        self.prompt.as_ref()
    }

    /// The fault in force: the last raised, until an answer, the next trial or an abort clears it.
    pub fn fault(&self) -> Option<&FaultRecord> {
        self.fault.as_ref()
    }

    /// The arm as the session mirrors it.
    pub fn arm(&self) -> ArmState {
        self.arm
    }

    /// What the session knows about the scale.
    pub fn scale(&self) -> &ScaleStatus {
        &self.scale
    }

    /// True when the last save failed and no save has succeeded since.
    pub fn save_failed(&self) -> bool {
        self.save_failed
    }

    /// The robot request in flight.
    pub fn robot_request(&self) -> Option<RequestId> {
        self.robot_req.map(|r| r.id())
    }

    /// The scale request in flight.
    pub fn scale_request(&self) -> Option<RequestId> {
        self.scale_req.map(|r| r.0)
    }

    /// The save waiting for confirmation.
    pub fn save_request(&self) -> Option<RequestId> {
        self.save_req
    }

    /// Next command for the shell.
    pub fn poll_command(&mut self) -> Option<Command> {
        self.commands.pop_front()
    }

    /// When the earliest deadline passes (session time, s).
    pub fn poll_deadline(&self) -> Option<f64> {
        self.timers.next().map(|(_, at)| at)
    }

    /// The timer that is due next, with its time.
    pub fn next_timer(&self) -> Option<(Timer, f64)> {
        self.timers.next()
    }

    // ---- the operator's actions ----------------------------------------------------------

    /// The operator actions allowed now. Exactly these are accepted by
    /// [`Session::handle`] (answers with the id of the prompt in force and, for
    /// `EnterReading`, a finite non-negative value); every other operator event is refused.
    pub fn actions(&self) -> Vec<Action> {
        Action::ALL.into_iter().filter(|a| self.allows(*a)).collect()
    }

    /// Whether `action` is allowed now (the one predicate behind [`Session::actions`] and
    /// [`Session::handle`]).
    pub fn allows(&self, action: Action) -> bool {
        let terminal = self.state.is_terminal();
        match action {
            Action::Start => self.state == State::Idle && !self.paused,
            Action::Pause => self.started && !self.paused && !terminal,
            Action::Resume => (self.paused || self.hold_after_reset) && !terminal,
            Action::Stop => self.motion_in_progress(),
            Action::Abort => !terminal,
            Action::EStop => true,
            Action::ResetEStop => {
                // not while another request (a stop) is in flight: its reply must not be lost
                matches!(self.arm, ArmState::EStop { .. } | ArmState::Faulted { .. }) && self.robot_req.is_none()
            }
            answer => {
                let Some(p) = &self.prompt else { return false };
                match (&p.kind, answer) {
                    (PromptKind::PrepareTrial { .. }, Action::BottleRefilled | Action::SkipTrial) => true,
                    (PromptKind::DecideReading { .. }, Action::AcceptReading) => self.last_reading_value().is_some(),
                    (
                        PromptKind::DecideReading { .. },
                        Action::RejectReading | Action::RetryReading | Action::EnterReading | Action::SkipTrial,
                    ) => true,
                    (
                        PromptKind::ConfirmReading { .. },
                        Action::ConfirmReading
                        | Action::RejectReading
                        | Action::RetryReading
                        | Action::EnterReading
                        | Action::SkipTrial,
                    ) => true,
                    (PromptKind::Fault { .. }, Action::RetrySave | Action::ContinueUnsaved) => {
                        self.save_failed && self.save_req.is_none()
                    }
                    (PromptKind::Fault { kind, .. }, Action::RetryTrial) => {
                        *kind != FaultKind::SaveFailed
                            && !self.save_failed
                            && !matches!(self.arm, ArmState::EStop { .. })
                    }
                    (PromptKind::Fault { kind, .. }, Action::SkipTrial) => {
                        *kind != FaultKind::SaveFailed && self.current.is_some()
                    }
                    _ => false,
                }
            }
        }
    }

    fn motion_in_progress(&self) -> bool {
        matches!(
            self.robot_req,
            Some(RobotRequest::Uploading { .. } | RobotRequest::Starting { .. } | RobotRequest::Moving { .. })
        )
    }

    // ---- handle ----------------------------------------------------------------------------

    /// Handles one event at session time `now_s` (time never runs backwards: an earlier
    /// `now_s` is taken as the latest seen). A refused event changes nothing
    /// ([`SessionError::Refused`]); a stale device reply or answer is also recorded in
    /// [`Session::ignored`].
    pub fn handle(&mut self, event: Event, now_s: f64) -> Result<(), SessionError> {
        if now_s.is_finite() {
            self.now_s = self.now_s.max(now_s);
        }
        let r = match &event {
            Event::Operator(op) => self.on_operator(op, &event),
            Event::Robot(ev) => self.on_robot(ev, &event),
            Event::Scale(ev) => self.on_scale(ev, &event),
            Event::Shell(ev) => self.on_shell(ev, &event),
            Event::Deadline => self.on_deadline(&event),
        };
        if let Err(SessionError::Internal(msg)) = &r {
            let msg = msg.clone();
            self.raise(FaultKind::Internal, msg);
        }
        r
    }

    fn refuse(&self, event: &Event, reason: Refused) -> Step {
        Err(SessionError::Refused { event: describe(event), state: self.state, reason })
    }

    fn ignore(&mut self, event: &Event, reason: Refused) -> Step {
        let r = self.refuse(event, reason.clone());
        self.note(true, format!("ignored {}: {reason}", describe(event)));
        self.record.ignored.push(IgnoredEvent { at_s: self.now_s, event: event.clone(), reason: reason.to_string() });
        r
    }

    fn on_operator(&mut self, op: &OperatorEvent, event: &Event) -> Step {
        let action = op.action();
        if let OperatorEvent::Answer { prompt, answer } = op {
            let in_force = self.prompt.as_ref().map(|p| p.id);
            if in_force != Some(*prompt) {
                return self.ignore(event, Refused::StalePrompt { answered: *prompt, in_force });
            }
            if let Answer::EnterReading { grams } = answer
                && !(grams.is_finite() && *grams >= 0.0)
            {
                return self.refuse(event, Refused::BadValue(format!("{grams} g is not a weight")));
            }
        }
        if !self.allows(action) {
            return self.refuse(event, Refused::NotNow);
        }
        let prompted_at = match op {
            OperatorEvent::Answer { .. } => self.prompt.take().map(|p| p.at_s),
            _ => None,
        };
        match op {
            OperatorEvent::Start => {
                self.started = true;
                self.note(false, "session started".into());
                self.save_then(AfterSave::BeginTrial);
                Ok(())
            }
            OperatorEvent::Pause => {
                self.paused = true;
                self.note(false, "pause requested: holding before the next trial".into());
                Ok(())
            }
            OperatorEvent::Resume => {
                self.paused = false;
                self.note(false, "resumed".into());
                if std::mem::take(&mut self.hold_after_reset) && self.state == State::WaitingForRobot {
                    return self.approach();
                }
                if self.state == State::Idle && self.started {
                    self.begin_trial()?;
                }
                Ok(())
            }
            OperatorEvent::Stop => {
                self.raise(FaultKind::OperatorStop, "trial stopped by the operator".into());
                Ok(())
            }
            OperatorEvent::Abort => {
                self.abort();
                Ok(())
            }
            OperatorEvent::EStop => {
                let id = self.new_id();
                self.commands.push_back(Command::Robot(RobotCommand::EStop { id }));
                self.arm_stopped_hard();
                if !self.state.is_terminal() {
                    self.raise(FaultKind::EStop, "software e-stop by the operator".into());
                } else {
                    self.note(true, "software e-stop by the operator".into());
                }
                Ok(())
            }
            OperatorEvent::ResetEStop => {
                // a reset never restarts motion: nothing moves after it until the operator
                // resumes or retries
                self.hold_after_reset = true;
                self.note(false, "reset requested: once the arm is ready, resume or retry to move it".into());
                let id = self.new_id();
                self.robot_req = Some(RobotRequest::Resetting { id });
                self.commands.push_back(Command::Robot(RobotCommand::Reset { id }));
                Ok(())
            }
            OperatorEvent::Answer { answer, .. } => self.on_answer(answer, prompted_at),
        }
    }

    fn on_answer(&mut self, answer: &Answer, prompted_at: Option<f64>) -> Step {
        let by = DecidedBy::Operator;
        match answer {
            Answer::BottleRefilled => {
                self.tare();
                Ok(())
            }
            Answer::AcceptReading => {
                let g = self.last_reading_value();
                self.decide(Decision::Accept, by, prompted_at);
                self.finish_trial(TrialStatus::Accepted, g)
            }
            Answer::RejectReading => {
                self.decide(Decision::Reject, by, prompted_at);
                self.finish_trial(TrialStatus::Rejected, None)
            }
            Answer::RetryReading => {
                self.decide(Decision::Retry, by, prompted_at);
                self.request_reading();
                Ok(())
            }
            Answer::EnterReading { grams } => self.enter_reading(*grams, prompted_at),
            Answer::ConfirmReading => {
                let g = self.current.as_ref().and_then(|c| c.readings.last()).and_then(|r| r.grams);
                self.decide(Decision::Manual { grams: g.unwrap_or(f64::NAN) }, by, prompted_at);
                self.finish_trial(TrialStatus::Accepted, g)
            }
            Answer::SkipTrial => {
                self.decide(Decision::Skip, by, prompted_at);
                self.finish_trial(TrialStatus::Skipped, None)
            }
            Answer::RetryTrial => {
                self.decide(Decision::RetryTrial, by, prompted_at);
                // the operator's retry is the consent a reset asks for
                self.hold_after_reset = false;
                self.retry_trial()
            }
            Answer::RetrySave => {
                self.decide(Decision::RetrySave, by, prompted_at);
                self.fault = None;
                let next = self.after_save.unwrap_or(AfterSave::BeginTrial);
                self.save_then(next);
                Ok(())
            }
            Answer::ContinueUnsaved => {
                self.decide(Decision::ContinueUnsaved, by, prompted_at);
                self.fault = None;
                self.save_failed = false;
                self.note(true, "continuing although the last save failed (operator's decision)".into());
                match self.after_save.take().unwrap_or(AfterSave::BeginTrial) {
                    AfterSave::BeginTrial => self.continue_after_fault(),
                    AfterSave::Abort => {
                        self.state = State::Aborted;
                        self.commands.push_back(Command::Notice(Notice::Aborted));
                        Ok(())
                    }
                }
            }
        }
    }

    fn on_robot(&mut self, ev: &RobotEvent, event: &Event) -> Step {
        match ev {
            RobotEvent::Connected { pose } => {
                self.connection(DeviceKind::Robot, true, format!("arm at {}", fmt_pose(pose)));
                self.arm = ArmState::NotReady { pose: Some(*pose) };
                self.arm_lost = None;
                self.note(false, format!("arm connected at {}", fmt_pose(pose)));
                Ok(())
            }
            RobotEvent::Ready => {
                match self.arm {
                    ArmState::Disconnected | ArmState::EStop { .. } => return self.refuse(event, Refused::NotNow),
                    ArmState::Faulted { kind, .. } => {
                        self.note(false, format!("arm ready: the bridge cleared its fault ({kind})"))
                    }
                    ArmState::NotReady { .. } => self.note(false, "arm ready".into()),
                    ArmState::Ready { .. } => {}
                }
                self.arm = ArmState::Ready { pose: self.arm.pose() };
                self.robot_became_available()
            }
            RobotEvent::EStopReleased => {
                if !self.arm.is_connected() {
                    return self.refuse(event, Refused::NotNow);
                }
                self.arm = ArmState::NotReady { pose: None };
                if matches!(self.robot_req, Some(RobotRequest::Resetting { .. })) {
                    self.robot_req = None;
                }
                self.note(false, "reset done (waiting for the arm to be ready)".into());
                Ok(())
            }
            RobotEvent::EStop => {
                let was = matches!(self.arm, ArmState::EStop { .. });
                self.arm_stopped_hard();
                if self.state.is_terminal() || (was && self.fault.as_ref().is_some_and(|f| f.kind == FaultKind::EStop))
                {
                    self.note(true, "e-stop reported".into());
                } else {
                    self.raise(FaultKind::EStop, "emergency stop".into());
                }
                Ok(())
            }
            RobotEvent::Disconnected { cause } => {
                let message = format!("connection to the robot bridge lost: {cause}");
                self.arm_lost = Some(cause.clone());
                self.connection(DeviceKind::Robot, false, message.clone());
                self.arm = ArmState::Disconnected;
                self.robot_req = None;
                self.timers.stop(Timer::Upload);
                self.timers.stop(Timer::Motion);
                self.timers.stop(Timer::Stop);
                if self.state.is_terminal() {
                    self.note(true, message);
                } else {
                    self.raise_caused(FaultKind::RobotDisconnected, message, Some(cause.clone()));
                }
                Ok(())
            }
            RobotEvent::Fault { id, kind, message } => {
                if let Some(id) = id
                    && self.robot_request() != Some(*id)
                {
                    return self.ignore(event, Refused::StaleReply { id: *id, in_flight: self.robot_request() });
                }
                let kind = if kind.is_robot() { *kind } else { FaultKind::RobotFault };
                // a refused reset ends the reset (the client asks the bridge's mode again)
                if matches!(self.robot_req, Some(RobotRequest::Resetting { id: rid }) if Some(rid) == *id) {
                    self.robot_req = None;
                }
                // whatever the bridge reports, the arm is not ready until it says READY again
                if self.arm.is_connected() && kind != FaultKind::RobotDisconnected {
                    self.arm = ArmState::Faulted { kind, since_s: self.now_s, pose: self.arm.pose() };
                }
                self.raise(kind, message.clone());
                Ok(())
            }
            RobotEvent::Accepted { id } => {
                let Some((plan, _)) = self.expect_robot(*id, event, |r| match r {
                    RobotRequest::Uploading { plan, since_s, .. } => Some((plan, since_s)),
                    _ => None,
                })?
                else {
                    return Ok(());
                };
                self.timers.stop(Timer::Upload);
                self.start_motion(plan)
            }
            RobotEvent::Rejected { id, reason, by } => {
                if self
                    .expect_robot(*id, event, |r| matches!(r, RobotRequest::Uploading { .. }).then_some(()))?
                    .is_none()
                {
                    return Ok(());
                }
                self.robot_req = None;
                self.timers.stop(Timer::Upload);
                let kind = match by {
                    RefusedBy::Bridge => FaultKind::UploadRefused,
                    RefusedBy::Client => FaultKind::ClientRefused,
                };
                self.raise(kind, reason.clone());
                Ok(())
            }
            RobotEvent::Started { id } => {
                let Some(plan) = self.expect_robot(*id, event, |r| match r {
                    RobotRequest::Starting { plan, .. } => Some(plan),
                    _ => None,
                })?
                else {
                    return Ok(());
                };
                self.robot_req = Some(RobotRequest::Moving { id: *id, plan, started_s: self.now_s });
                Ok(())
            }
            RobotEvent::Progress { id, pose, .. } => {
                let Some(plan) = self.expect_robot(*id, event, |r| match r {
                    RobotRequest::Moving { plan, .. } => Some(plan),
                    _ => None,
                })?
                else {
                    return Ok(());
                };
                if let Some(problem) = self.implausible_pose(pose, None) {
                    self.raise(
                        FaultKind::BadReport,
                        format!("PROGRESS of {} reports the arm {problem}", motion_words(plan.motion)),
                    );
                    return Ok(());
                }
                self.arm.set_pose(Some(*pose));
                Ok(())
            }
            RobotEvent::Done { id, pose } => {
                if let Some(RobotRequest::Starting { id: rid, plan, .. }) = self.robot_req
                    && rid == *id
                {
                    self.raise(
                        FaultKind::BadReport,
                        format!(
                            "the bridge reported DONE for {} before STARTED: a motion that was not observed \
                             to start does not count",
                            motion_words(plan.motion)
                        ),
                    );
                    return Ok(());
                }
                let Some(plan) = self.expect_robot(*id, event, |r| match r {
                    RobotRequest::Moving { plan, .. } => Some(plan),
                    _ => None,
                })?
                else {
                    return Ok(());
                };
                if let Some(problem) = self.implausible_pose(pose, Some(plan.end)) {
                    self.raise(
                        FaultKind::BadReport,
                        format!("DONE of {} reports the arm {problem}", motion_words(plan.motion)),
                    );
                    return Ok(());
                }
                self.robot_req = None;
                self.timers.stop(Timer::Motion);
                self.arm.set_pose(Some(*pose));
                match plan.motion {
                    Motion::Return => self.approach(),
                    Motion::Trial(_) => {
                        self.settle();
                        Ok(())
                    }
                }
            }
            RobotEvent::Stopped { id, pose } => {
                if self
                    .expect_robot(*id, event, |r| matches!(r, RobotRequest::Stopping { .. }).then_some(()))?
                    .is_none()
                {
                    return Ok(());
                }
                self.robot_req = None;
                self.timers.stop(Timer::Stop);
                match self.implausible_pose(pose, None) {
                    Some(problem) => {
                        self.arm.set_pose(None);
                        self.note(true, format!("STOPPED reports the arm {problem}: its pose is taken as unknown"));
                    }
                    None => {
                        self.arm.set_pose(Some(*pose));
                        self.note(false, format!("arm stopped at {}", fmt_pose(pose)));
                    }
                }
                self.robot_became_available()
            }
        }
    }

    /// What is wrong with a pose the bridge reports during or at the end of a motion: not
    /// finite, outside the workspace (the safety box widened by the start tolerance), or
    /// — for `DONE` — farther from the trajectory's last sample than the start tolerance.
    fn implausible_pose(&self, pose: &Pose, end: Option<Pose>) -> Option<String> {
        let lim = &self.cfg.safety;
        let values = [("y", pose.y_m, lim.y_m, lim.start_tolerance_m, "m")];
        let values = values.into_iter().chain([
            ("z", pose.z_m, lim.z_m, lim.start_tolerance_m, "m"),
            ("φ", pose.phi_rad, lim.phi_rad, lim.start_tolerance_rad, "rad"),
        ]);
        for (axis, v, range, tol, unit) in values {
            if !v.is_finite() {
                return Some(format!("at {axis} = {v}, which is not a number"));
            }
            if v < range.min - tol || v > range.max + tol {
                return Some(format!(
                    "at {axis} = {v} {unit}, outside the workspace [{}, {}] {unit}",
                    range.min, range.max
                ));
            }
        }
        let end = end?;
        let dy = (pose.y_m - end.y_m).abs();
        let dz = (pose.z_m - end.z_m).abs();
        let dphi = (pose.phi_rad - end.phi_rad).abs();
        (dy > lim.start_tolerance_m || dz > lim.start_tolerance_m || dphi > lim.start_tolerance_rad).then(|| {
            format!(
                "at {}, {:.4} m / {:.4} m / {:.4} rad (y / z / φ) from the trajectory's last sample {} \
                 (tolerance {} m, {} rad)",
                fmt_pose(pose),
                dy,
                dz,
                dphi,
                fmt_pose(&end),
                lim.start_tolerance_m,
                lim.start_tolerance_rad
            )
        })
    }

    /// Checks that `id` is the robot request in flight and of the kind `pick` accepts;
    /// otherwise records and refuses the event.
    fn expect_robot<T>(
        &mut self,
        id: RequestId,
        event: &Event,
        pick: impl Fn(RobotRequest) -> Option<T>,
    ) -> Result<Option<T>, SessionError> {
        match self.robot_req {
            Some(r) if r.id() == id => match pick(r) {
                Some(t) => Ok(Some(t)),
                None => self.ignore(event, Refused::StaleReply { id, in_flight: Some(r.id()) }).map(|_| None),
            },
            other => self.ignore(event, Refused::StaleReply { id, in_flight: other.map(|r| r.id()) }).map(|_| None),
        }
    }

    fn expect_scale(&mut self, id: RequestId, event: &Event) -> Result<Option<ScaleRequest>, SessionError> {
        match self.scale_req {
            Some((rid, r)) if rid == id => Ok(Some(r)),
            other => self.ignore(event, Refused::StaleReply { id, in_flight: other.map(|r| r.0) }).map(|_| None),
        }
    }

    fn on_scale(&mut self, ev: &ScaleEvent, event: &Event) -> Step {
        match ev {
            ScaleEvent::Connected { device } => {
                self.connection(DeviceKind::Scale, true, device.clone());
                self.scale.device = Some(device.clone());
                self.scale.lost = None;
                self.note(false, format!("scale connected: {device}"));
                Ok(())
            }
            ScaleEvent::Disconnected { cause } => {
                let message = format!("connection to the scale lost: {cause}");
                self.connection(DeviceKind::Scale, false, message.clone());
                self.scale.lost = Some(cause.clone());
                self.scale_req = None;
                self.timers.stop(Timer::Tare);
                self.timers.stop(Timer::Reading);
                if self.state.is_terminal() {
                    self.note(true, message);
                } else {
                    self.raise_caused(FaultKind::ScaleDisconnected, message, Some(cause.clone()));
                }
                Ok(())
            }
            ScaleEvent::Tared { id, tare_g } => match self.expect_scale(*id, event)? {
                Some(ScaleRequest::Tare) => {
                    self.scale_req = None;
                    self.timers.stop(Timer::Tare);
                    self.scale.tare_g = Some(*tare_g);
                    self.upload_trial()
                }
                Some(ScaleRequest::Read) => self.ignore(event, Refused::StaleReply { id: *id, in_flight: Some(*id) }),
                None => Ok(()),
            },
            ScaleEvent::Reading { id, grams, stable, mode } => match self.expect_scale(*id, event)? {
                Some(ScaleRequest::Read) => {
                    let source = match mode {
                        ReadMode::Stable => ReadingSource::Stable,
                        ReadMode::Immediate => ReadingSource::Immediate,
                    };
                    self.on_reading(Some(*grams), *stable, source, None, Vec::new())
                }
                Some(ScaleRequest::Tare) => self.ignore(event, Refused::StaleReply { id: *id, in_flight: Some(*id) }),
                None => Ok(()),
            },
            ScaleEvent::OutOfRange { id, overload } => {
                let flag = if *overload { Flag::Overload } else { Flag::Underload };
                match self.expect_scale(*id, event)? {
                    Some(ScaleRequest::Read) => {
                        self.on_reading(None, false, self.read_source(), Some(flag.word().into()), vec![flag])
                    }
                    Some(ScaleRequest::Tare) => {
                        self.scale_req = None;
                        self.raise(FaultKind::ScaleOutOfRange, format!("{} while taring", flag.word()));
                        Ok(())
                    }
                    None => Ok(()),
                }
            }
            ScaleEvent::Error { id, message } => match self.expect_scale(*id, event)? {
                Some(ScaleRequest::Read) => {
                    self.on_reading(None, false, self.read_source(), Some(format!("scale error: {message}")), vec![])
                }
                Some(ScaleRequest::Tare) => {
                    self.scale_req = None;
                    self.raise(FaultKind::TareFailed, message.clone());
                    Ok(())
                }
                None => Ok(()),
            },
            ScaleEvent::Timeout { id } => match self.expect_scale(*id, event)? {
                Some(ScaleRequest::Read) => {
                    self.on_reading(None, false, self.read_source(), Some("scale timeout".into()), vec![])
                }
                Some(ScaleRequest::Tare) => {
                    self.scale_req = None;
                    self.raise(FaultKind::TareTimeout, "the scale did not answer the tare".into());
                    Ok(())
                }
                None => Ok(()),
            },
        }
    }

    fn on_shell(&mut self, ev: &ShellEvent, event: &Event) -> Step {
        let (ShellEvent::Saved { id } | ShellEvent::SaveFailed { id, .. }) = ev;
        if self.save_req != Some(*id) {
            return self.ignore(event, Refused::StaleReply { id: *id, in_flight: self.save_req });
        }
        self.save_req = None;
        match ev {
            ShellEvent::Saved { .. } => {
                self.save_failed = false;
                if self.state == State::Saving {
                    return match self.after_save.take() {
                        Some(AfterSave::Abort) => {
                            self.state = State::Aborted;
                            self.commands.push_back(Command::Notice(Notice::Aborted));
                            Ok(())
                        }
                        Some(AfterSave::BeginTrial) | None => self.begin_trial(),
                    };
                }
                Ok(())
            }
            ShellEvent::SaveFailed { message, .. } => {
                self.save_failed = true;
                self.raise(FaultKind::SaveFailed, message.clone());
                Ok(())
            }
        }
    }

    fn on_deadline(&mut self, event: &Event) -> Step {
        let Some(timer) = self.timers.expired(self.now_s) else {
            return self.refuse(event, Refused::NotDue);
        };
        self.timers.stop(timer);
        match timer {
            Timer::Tare => {
                self.scale_req = None;
                self.raise(FaultKind::TareTimeout, "no answer to the tare before the deadline".into());
                Ok(())
            }
            Timer::Upload => {
                self.robot_req = None;
                self.raise(FaultKind::UploadTimeout, "the bridge did not accept the upload in time".into());
                Ok(())
            }
            Timer::Arm => {
                let mut why = self.arm.why_not().unwrap_or_else(|| "waiting for a stop to be confirmed".into());
                if let ArmState::Faulted { kind, .. } = self.arm
                    && let Some(f) = self.last_fault_record().filter(|f| f.kind == kind)
                {
                    why = format!("{why}; the bridge said: {}", f.message);
                }
                let message = format!(
                    "the arm did not become ready within {} s ({why}); a person decides",
                    self.cfg.timeouts.arm_ready_s
                );
                self.raise(FaultKind::ArmNotReady, message);
                Ok(())
            }
            Timer::Motion => {
                self.raise(FaultKind::MotionTimeout, "no completion before the deadline".into());
                Ok(())
            }
            Timer::Stop => {
                self.robot_req = None;
                self.arm.set_pose(None);
                self.raise(FaultKind::StopTimeout, "the arm did not confirm the stop in time".into());
                Ok(())
            }
            Timer::Settle => {
                self.request_reading();
                Ok(())
            }
            Timer::Reading => {
                self.scale_req = None;
                self.on_reading(None, false, self.read_source(), Some("reading deadline passed".into()), vec![])
            }
        }
    }

    // ---- transitions -------------------------------------------------------------------

    fn new_id(&mut self) -> RequestId {
        let id = RequestId(self.next_id);
        self.next_id += 1;
        id
    }

    fn ask(&mut self, kind: PromptKind) {
        let id = PromptId(self.next_id);
        self.next_id += 1;
        let p = Prompt { id, at_s: self.now_s, kind };
        self.prompt = Some(p.clone());
        self.commands.push_back(Command::Operator(p));
    }

    pub(super) fn note(&mut self, warn: bool, text: String) {
        if self.log.len() == LOG_LEN {
            self.log.pop_front();
        }
        self.log.push_back(LogEntry { at_s: self.now_s, warn, text });
    }

    fn save_then(&mut self, next: AfterSave) {
        let id = self.new_id();
        self.save_req = Some(id);
        self.after_save = Some(next);
        self.state = State::Saving;
        self.commands.push_back(Command::Notice(Notice::Save { id }));
    }

    fn begin_trial(&mut self) -> Step {
        self.timers.clear();
        self.fault = None;
        self.prompt = None;
        if self.aborted {
            self.state = State::Aborted;
            return Ok(());
        }
        if self.schedule.is_done() {
            self.state = State::Finished;
            self.note(false, format!("session finished: {} trials", self.record.trials.len()));
            self.commands.push_back(Command::Notice(Notice::Finished));
            return Ok(());
        }
        if self.paused {
            self.state = State::Idle;
            self.note(false, "paused".into());
            self.commands.push_back(Command::Notice(Notice::Paused));
            return Ok(());
        }
        self.plan_trial()
    }

    /// Plans the next trial: regenerates with fresh noise until a trajectory passes both
    /// the tilt check (RAS §3.3.2) and the safety gate, within `tilt.max_attempts`.
    fn plan_trial(&mut self) -> Step {
        let tilt = self.cfg.tilt.clone();
        let phi_limit = self.cfg.schedule.task.workspace.phi_rad;
        let start = {
            let s = self.cfg.schedule.task.start;
            Pose::new(s[0], s[1], s[2])
        };
        let mut attempts = Vec::new();
        let mut chosen: Option<SafeTrajectory> = None;
        let mut last: Option<TrialPlan> = None;
        for attempt in 0..tilt.max_attempts {
            let Some(plan) = self.schedule.plan_attempt(attempt) else { break };
            let plan = plan.clone();
            let trajectory = trajectory_of(&mut self.evaluator, &plan, phi_limit)
                .map_err(|e| SessionError::Internal(format!("trajectory generation: {e}")))?;
            let phi: Vec<f64> = trajectory.samples.iter().map(|s| s[3]).collect();
            let mean = tilt.tail_mean(&phi);
            let passed = mean >= tilt.min_mean_rad;
            let mut rec = TiltAttempt { attempt, tail_mean_rad: mean, passed, refused: None };
            last = Some(plan);
            if passed {
                match safety::check(trajectory, &self.cfg.safety, start) {
                    Ok(safe) => chosen = Some(safe),
                    Err(refusal) => rec.refused = Some(refusal),
                }
            }
            attempts.push(rec);
            if chosen.is_some() {
                break;
            }
        }
        let Some(plan) = last else {
            self.state = State::Finished;
            self.commands.push_back(Command::Notice(Notice::Finished));
            return Ok(());
        };
        self.current = Some(SessionTrial {
            index: plan.index,
            epoch: plan.epoch,
            stage: Some(plan.stage),
            goal: plan.goal,
            tilt_attempts: attempts,
            started_s: self.now_s,
            ..SessionTrial::default()
        });
        self.reading_retries = 0;
        self.reading_attempts = 0;
        self.returns = 0;
        match chosen {
            None => {
                let c = self.current.as_ref().map(|c| c.tilt_attempts.as_slice()).unwrap_or_default();
                let (tilt_failures, gate_refusals) = super::record::attempt_counts(c);
                let given = GivenUp {
                    trial: plan.index,
                    tilt_failures: tilt_failures as u32,
                    gate_refusals: gate_refusals as u32,
                };
                self.note(
                    true,
                    format!(
                        "trial {} given up: {} attempts failed the tilt check, {} the safety gate",
                        plan.index + 1,
                        given.tilt_failures,
                        given.gate_refusals
                    ),
                );
                self.commands.push_back(Command::Notice(Notice::TrialGivenUp(given)));
                self.decide(Decision::Skip, DecidedBy::Policy, None);
                self.complete_trial(TrialStatus::Skipped, None)
            }
            Some(safe) => {
                let shown = ShownTrajectory {
                    trial: plan.index,
                    pour: PourPrediction::of(&self.cfg.schedule.task.geometry, safe.trajectory()).map(Arc::new),
                    trajectory: Arc::new(safe.trajectory().clone()),
                    joints: safe.joints().cloned().map(Arc::new),
                };
                if self.initial.is_none() {
                    self.initial = Some(shown.clone());
                }
                self.shown = Some(shown);
                self.trajectory = Some(safe);
                let n = self.current.as_ref().map(|c| c.tilt_attempts.len()).unwrap_or(0);
                self.note(
                    false,
                    format!("trial {} planned ({n} attempt{})", plan.index + 1, if n == 1 { "" } else { "s" }),
                );
                self.approach()
            }
        }
    }

    /// Brings the arm to the trajectory's first pose if needed, then prepares the trial.
    fn approach(&mut self) -> Step {
        if self.current.is_none() {
            return Ok(());
        }
        if !self.arm.may_move() || self.robot_req.is_some() || self.hold_after_reset {
            self.wait_for_robot();
            return Ok(());
        }
        self.timers.stop(Timer::Arm);
        let Some(first) = self.trajectory.as_ref().map(SafeTrajectory::first_pose) else {
            return Err(SessionError::Internal("no trajectory for the trial in flight".into()));
        };
        let Some(pose) = self.arm.pose() else { return Ok(()) };
        let lim = &self.cfg.safety;
        let near = (pose.y_m - first.y_m).abs() <= lim.start_tolerance_m
            && (pose.z_m - first.z_m).abs() <= lim.start_tolerance_m
            && (pose.phi_rad - first.phi_rad).abs() <= lim.start_tolerance_rad;
        if near {
            self.prepare();
            return Ok(());
        }
        if self.returns > 0 {
            self.raise(
                FaultKind::PoseMismatch,
                format!(
                    "after the move back the arm is at {}, the trial starts at {}",
                    fmt_pose(&pose),
                    fmt_pose(&first)
                ),
            );
            return Ok(());
        }
        self.returns += 1;
        let dt = self.cfg.schedule.task.dmp.dt_s;
        let back = safety::min_jerk_move(pose, first, dt, lim, 0.5, 1.0);
        match safety::check(back, lim, pose) {
            Ok(safe) => {
                self.note(false, format!("returning to the start pose from {}", fmt_pose(&pose)));
                self.upload(Motion::Return, safe);
            }
            Err(refusal) => self.raise(FaultKind::ReturnRefused, refusal.to_string()),
        }
        Ok(())
    }

    /// The trial waits for the arm (`timeouts.arm_ready_s`, then a person decides).
    fn wait_for_robot(&mut self) {
        self.state = State::WaitingForRobot;
        if self.timers.get(Timer::Arm).is_none() {
            self.timers.set(Timer::Arm, self.now_s + self.cfg.timeouts.arm_ready_s);
        }
    }

    fn robot_became_available(&mut self) -> Step {
        if self.state == State::WaitingForRobot { self.approach() } else { Ok(()) }
    }

    fn prepare(&mut self) {
        if self.cfg.policy.auto_prepare {
            self.tare();
        } else {
            self.state = State::Preparing;
            let trial = self.current_index();
            self.ask(PromptKind::PrepareTrial { trial });
        }
    }

    fn tare(&mut self) {
        let id = self.new_id();
        self.state = State::Taring;
        self.scale_req = Some((id, ScaleRequest::Tare));
        self.timers.set(Timer::Tare, self.now_s + self.cfg.timeouts.tare_s);
        self.commands.push_back(Command::Scale(ScaleCommand::Tare { id }));
    }

    fn upload_trial(&mut self) -> Step {
        let Some(safe) = self.trajectory.clone() else {
            return Err(SessionError::Internal("no trajectory to upload".into()));
        };
        // the arm must still be where the trajectory starts (it was checked before the tare)
        let Some(pose) = self.arm.pose().filter(|_| self.arm.may_move()) else {
            self.wait_for_robot();
            return Ok(());
        };
        if let Err(refusal) = safe.recheck(&self.cfg.safety, pose) {
            self.raise(FaultKind::PoseMismatch, refusal.to_string());
            return Ok(());
        }
        let trial = self.current_index();
        self.upload(Motion::Trial(trial), safe);
        Ok(())
    }

    /// The only place an upload is commanded: the arm mirrored ready, no fault, no
    /// request in flight, the last save confirmed.
    fn upload(&mut self, motion: Motion, trajectory: SafeTrajectory) {
        if let Some(why) = self.blocked() {
            self.note(true, format!("upload held back: {why}"));
            self.wait_for_robot();
            return;
        }
        self.timers.stop(Timer::Arm);
        let id = self.new_id();
        self.state = if motion == Motion::Return { State::Returning } else { State::Uploading };
        let plan = MotionPlan { motion, duration_s: trajectory.duration_s(), end: trajectory.last_pose() };
        self.robot_req = Some(RobotRequest::Uploading { id, plan, since_s: self.now_s });
        self.timers.set(Timer::Upload, self.now_s + self.cfg.timeouts.upload_s);
        self.commands.push_back(Command::Robot(RobotCommand::Upload { id, motion, trajectory }));
    }

    /// Why nothing may be commanded to move now (`None` when it may): the one check
    /// behind every upload and start.
    fn blocked(&self) -> Option<String> {
        if let Some(why) = self.arm.why_not() {
            return Some(why);
        }
        if let Some(f) = &self.fault {
            return Some(format!("a fault is active ({})", f.kind));
        }
        if self.save_failed || self.save_req.is_some() {
            return Some("the last save is not confirmed".into());
        }
        None
    }

    fn start_motion(&mut self, plan: MotionPlan) -> Step {
        if let Some(why) = self.blocked() {
            self.robot_req = None;
            self.raise(FaultKind::RobotFault, format!("START not sent after ACCEPTED: {why}"));
            return Ok(());
        }
        let id = self.new_id();
        let motion = plan.motion;
        self.state = if motion == Motion::Return { State::Returning } else { State::Moving };
        self.robot_req = Some(RobotRequest::Starting { id, plan, since_s: self.now_s });
        self.arm.set_pose(None);
        self.timers.set(Timer::Motion, self.now_s + plan.duration_s + self.cfg.timeouts.motion_margin_s);
        self.commands.push_back(Command::Robot(RobotCommand::Start { id, motion }));
        Ok(())
    }

    fn settle(&mut self) {
        if self.cfg.scale.settle_s > 0.0 {
            self.state = State::Settling;
            self.timers.set(Timer::Settle, self.now_s + self.cfg.scale.settle_s);
        } else {
            self.request_reading();
        }
    }

    fn request_reading(&mut self) {
        let id = self.new_id();
        self.state = State::Reading;
        self.reading_attempts += 1;
        self.scale_req = Some((id, ScaleRequest::Read));
        self.timers.set(Timer::Reading, self.now_s + self.cfg.timeouts.reading_s);
        self.commands.push_back(Command::Scale(ScaleCommand::Read { id, mode: self.cfg.scale.mode }));
    }

    fn read_source(&self) -> ReadingSource {
        match self.cfg.scale.mode {
            ReadMode::Stable => ReadingSource::Stable,
            ReadMode::Immediate => ReadingSource::Immediate,
        }
    }

    /// The validation flags of `grams` (device readings and typed values alike).
    pub fn flags(&self, grams: f64, stable: bool) -> Vec<Flag> {
        let v = &self.cfg.validation;
        let mut f = Vec::new();
        if grams < 0.0 {
            f.push(Flag::Negative);
        } else if grams < v.zero_threshold_g {
            f.push(Flag::Zero);
        }
        if grams > self.cfg.fill_g + v.tolerance_g {
            f.push(Flag::AboveFill);
        }
        if v.require_stable && !stable {
            f.push(Flag::Unstable);
        }
        let earlier = self
            .current
            .as_ref()
            .and_then(|c| c.readings.iter().filter(|r| r.flags.is_empty()).filter_map(|r| r.grams).next_back());
        if let Some(e) = earlier
            && (e - grams).abs() > v.tolerance_g
        {
            f.push(Flag::Inconsistent);
        }
        f
    }

    fn on_reading(
        &mut self,
        grams: Option<f64>,
        stable: bool,
        source: ReadingSource,
        error: Option<String>,
        mut flags: Vec<Flag>,
    ) -> Step {
        self.timers.stop(Timer::Reading);
        self.scale_req = None;
        let (grams, error) = match grams {
            Some(g) if !g.is_finite() => (None, Some(format!("non-finite reading {g}"))),
            other => (other, error),
        };
        if let Some(g) = grams {
            flags.extend(self.flags(g, stable));
        }
        let reading = RawReading { at_s: self.now_s, grams, stable, error, flags: flags.clone(), source };
        let trial = self.current_index();
        let line = format!("trial {}: reading {}{}", trial + 1, reading.value_text(), Flag::suffix(&flags));
        self.scale.last = Some(reading.clone());
        if let Some(c) = &mut self.current {
            c.readings.push(reading);
        }
        let good = grams.is_some() && flags.is_empty();
        self.note(!good, line);
        let policy = self.cfg.policy.clone();
        if good && policy.auto_accept {
            self.decide(Decision::Accept, DecidedBy::Policy, None);
            return self.finish_trial(TrialStatus::Accepted, grams);
        }
        if !good {
            match policy.on_flagged {
                FlaggedPolicy::RetryThenReject if self.reading_retries < policy.max_reading_retries => {
                    self.reading_retries += 1;
                    self.decide(Decision::Retry, DecidedBy::Policy, None);
                    self.request_reading();
                    return Ok(());
                }
                FlaggedPolicy::RetryThenReject | FlaggedPolicy::Reject => {
                    self.decide(Decision::Reject, DecidedBy::Policy, None);
                    return self.finish_trial(TrialStatus::Rejected, None);
                }
                FlaggedPolicy::Ask => {}
            }
        }
        self.state = State::Deciding;
        self.ask(PromptKind::DecideReading { trial, grams, flags });
        Ok(())
    }

    fn enter_reading(&mut self, grams: f64, prompted_at: Option<f64>) -> Step {
        let flags = self.flags(grams, true);
        let reading = RawReading {
            at_s: self.now_s,
            grams: Some(grams),
            stable: true,
            error: None,
            flags: flags.clone(),
            source: ReadingSource::Manual,
        };
        if let Some(c) = &mut self.current {
            c.readings.push(reading);
        }
        let by = DecidedBy::Operator;
        if flags.is_empty() {
            self.decide(Decision::Manual { grams }, by, prompted_at);
            return self.finish_trial(TrialStatus::Accepted, Some(grams));
        }
        self.decide(Decision::Entered { grams }, by, prompted_at);
        self.state = State::Confirming;
        let trial = self.current_index();
        self.note(
            true,
            format!("typed {grams:.1} g is flagged [{}]: confirm it or choose otherwise", Flag::words(&flags)),
        );
        self.ask(PromptKind::ConfirmReading { trial, grams, flags });
        Ok(())
    }

    fn last_reading_value(&self) -> Option<f64> {
        self.current.as_ref()?.readings.last()?.grams.filter(|g| g.is_finite())
    }

    fn decide(&mut self, decision: Decision, by: DecidedBy, prompted_at_s: Option<f64>) {
        let rec = DecisionRecord { at_s: self.now_s, decision, by, prompted_at_s };
        match &mut self.current {
            Some(c) => c.decisions.push(rec),
            None => self.record.session_decisions.push(rec),
        }
    }

    /// The fault recorded last (in the trial in flight, else outside any trial).
    fn last_fault_record(&self) -> Option<&FaultRecord> {
        self.current.as_ref().and_then(|c| c.faults.last()).or(self.record.session_faults.last())
    }

    /// Records a fault, stops motion in progress, and either retries (the headless policy,
    /// only for kinds that are safe to retry) or asks the operator.
    fn raise(&mut self, kind: FaultKind, message: String) {
        self.raise_caused(kind, message, None);
    }

    /// [`Self::raise`] for a lost link, with its cause.
    fn raise_caused(&mut self, kind: FaultKind, message: String, cause: Option<LinkCause>) {
        if self.motion_in_progress() && kind != FaultKind::EStop {
            let id = self.new_id();
            self.robot_req = Some(RobotRequest::Stopping { id });
            self.arm.set_pose(None);
            self.commands.push_back(Command::Robot(RobotCommand::Stop { id }));
            self.timers.clear();
            self.timers.set(Timer::Stop, self.now_s + self.cfg.timeouts.stop_s);
        } else {
            let stop = self.timers.get(Timer::Stop);
            self.timers.clear();
            if let Some(at) = stop {
                self.timers.set(Timer::Stop, at);
            }
        }
        if self.scale_req.is_some() {
            self.scale_req = None;
        }
        let record = FaultRecord { at_s: self.now_s, kind, message: message.clone(), cause };
        let trial = self.current.as_ref().map(|c| c.index);
        self.note(true, format!("FAULT {kind}: {message}"));
        match &mut self.current {
            Some(c) => c.faults.push(record.clone()),
            None => self.record.session_faults.push(record.clone()),
        }
        self.fault = Some(record);
        self.state = State::Faulted;
        let faults_this_trial = self.current.as_ref().map(|c| c.faults.len()).unwrap_or(usize::MAX);
        if kind.is_retryable()
            && self.current.is_some()
            && !self.save_failed
            && faults_this_trial <= self.cfg.policy.auto_retry_faults as usize
        {
            self.decide(Decision::RetryTrial, DecidedBy::Policy, None);
            // a retry cannot fail before it commands anything: it only waits or plans a move
            if let Err(e) = self.retry_trial() {
                self.note(true, format!("retry failed: {e}"));
            }
            return;
        }
        self.ask(PromptKind::Fault { trial, kind, message });
    }

    fn arm_stopped_hard(&mut self) {
        if !matches!(self.arm, ArmState::EStop { .. }) {
            self.arm = ArmState::EStop { since_s: self.now_s };
        }
        self.robot_req = None;
        self.timers.stop(Timer::Upload);
        self.timers.stop(Timer::Motion);
        self.timers.stop(Timer::Stop);
    }

    fn retry_trial(&mut self) -> Step {
        self.fault = None;
        self.prompt = None;
        if self.current.is_none() {
            return self.continue_after_fault();
        }
        self.reading_retries = 0;
        self.reading_attempts = 0;
        self.returns = 0;
        self.approach()
    }

    /// After a fault outside a trial: wait for a pending save, or go on with the session.
    fn continue_after_fault(&mut self) -> Step {
        self.fault = None;
        if self.save_req.is_some() {
            self.state = State::Saving;
            return Ok(());
        }
        if self.current.is_some() {
            return self.approach();
        }
        if self.started {
            return self.begin_trial();
        }
        self.state = State::Idle;
        Ok(())
    }

    fn finish_trial(&mut self, status: TrialStatus, accepted_g: Option<f64>) -> Step {
        if self.current.is_none() {
            // skip with no trial in flight (a fault between trials)
            return self.continue_after_fault();
        }
        self.complete_trial(status, accepted_g)
    }

    /// Records the trial in flight, reports it to the learners and asks for a save. All or
    /// nothing: the learners are updated on a copy that replaces them only on success.
    fn complete_trial(&mut self, status: TrialStatus, accepted_g: Option<f64>) -> Step {
        let Some(cur) = &self.current else { return Ok(()) };
        let mut rec = cur.clone();
        rec.status = status;
        rec.accepted_g = accepted_g;
        rec.cost_g = accepted_g.map(|g| crate::pouring::robot_cost_g(self.cfg.fill_g, g));
        rec.finished_s = self.now_s;
        let outcome = self.outcome_of(&rec);
        let mut schedule = self.schedule.clone();
        // the pending plan must be the one that ran (the attempt that passed the checks)
        schedule.plan_attempt(rec.executed_attempt());
        let rep =
            schedule.report(outcome.as_ref()).map_err(|e| SessionError::Internal(format!("learner update: {e}")))?;
        self.schedule = schedule;
        self.current = None;
        self.timers.clear();
        // a learner update that had to be skipped is part of the record
        rec.learner_notes.extend(rep.skipped.iter().map(|e| e.to_string()));
        if let Some((epoch, test)) = rep.epoch_done {
            let snap = self.snapshot(epoch, rec.index, test);
            self.snapshots.push(snap);
            self.commands.push_back(Command::Notice(Notice::LearnersUpdated { epoch, test_cost_g: test }));
            self.note(
                false,
                format!(
                    "epoch {} done: test cost {}",
                    epoch + 1,
                    test.map(|c| format!("{c:.1} g")).unwrap_or("missing".into())
                ),
            );
        }
        if let (Some(c), Some(shown)) = (rec.cost_g.filter(|_| status == TrialStatus::Accepted), &self.shown)
            && shown.trial == rec.index
            && self.best.as_ref().is_none_or(|(b, _)| c < *b)
        {
            self.best = Some((c, shown.clone()));
        }
        self.note(false, format!("trial {} {}", rec.index + 1, status.word()));
        self.record.trials.push(rec);
        self.trajectory = None;
        self.save_then(AfterSave::BeginTrial);
        Ok(())
    }

    pub(super) fn snapshot(&self, epoch: usize, after_trial: usize, test: Option<f64>) -> EpochSnapshot {
        EpochSnapshot {
            epoch,
            after_trial,
            test_cost_g: test,
            weights: self.schedule.weights(),
            theta: self.schedule.vfa().map(|v| v.theta().to_vec()).unwrap_or_default(),
            goal: self.schedule.best_goal(),
        }
    }

    fn abort(&mut self) {
        if self.motion_in_progress() {
            let id = self.new_id();
            self.robot_req = Some(RobotRequest::Stopping { id });
            self.commands.push_back(Command::Robot(RobotCommand::Stop { id }));
        }
        self.aborted = true;
        self.timers.clear();
        self.prompt = None;
        self.fault = None;
        if let Some(mut c) = self.current.take() {
            c.finished_s = self.now_s;
            c.decisions.push(DecisionRecord {
                at_s: self.now_s,
                decision: Decision::Skip,
                by: DecidedBy::Operator,
                prompted_at_s: None,
            });
            self.record.interrupted.push(c);
        }
        self.trajectory = None;
        self.note(true, "aborted by the operator: the saved file resumes".into());
        self.save_then(AfterSave::Abort);
    }

    pub(super) fn current_index(&self) -> usize {
        self.current.as_ref().map(|c| c.index).unwrap_or(self.record.trials.len())
    }

    /// A stable 64-bit digest of the learner state (weights, VFA θ, the GP model's next
    /// goal, best goal, epoch test costs and every outcome): equal digests ⇔ bit-identical
    /// learners.
    pub fn digest(&self) -> u64 {
        let mut h = Fnv::new();
        for w in self.schedule.weights().iter().flatten() {
            h.f64(*w);
        }
        if let Some(v) = self.schedule.vfa() {
            for t in v.theta() {
                h.f64(*t);
            }
            for c in v.current() {
                h.f64(*c);
            }
        }
        if let Some(m) = self.schedule.goal_model() {
            for c in m.current() {
                h.f64(c);
            }
        }
        for g in self.schedule.best_goal() {
            h.f64(g);
        }
        for (_, l) in self.schedule.shape_learners() {
            h.f64(l.noise_level());
        }
        for r in self.schedule.history() {
            h.u64(r.index as u64);
            h.f64(r.cost.unwrap_or(f64::NAN));
        }
        h.finish()
    }
}

fn motion_words(m: Motion) -> String {
    match m {
        Motion::Trial(t) => format!("trial {}'s motion", t + 1),
        Motion::Return => "the move back to the start pose".into(),
    }
}

fn fmt_pose(p: &Pose) -> String {
    format!("y {:+.3} m, z {:+.3} m, φ {:.2} rad", p.y_m, p.z_m, p.phi_rad)
}

/// A short description of an event for errors and logs.
pub fn describe(event: &Event) -> String {
    let pose = |p: &Pose| format!("y {:.3} m, z {:.3} m, φ {:.3} rad", p.y_m, p.z_m, p.phi_rad);
    match event {
        Event::Operator(OperatorEvent::Answer { prompt, answer }) => match answer {
            Answer::EnterReading { grams } => format!("the answer “enter reading {grams:.1} g” to prompt {prompt}"),
            a => format!("the answer “{}” to prompt {prompt}", a.action().label()),
        },
        Event::Operator(op) => format!("the operator's “{}”", op.action().label()),
        Event::Robot(r) => match r {
            RobotEvent::Connected { pose: p } => format!("the robot's connect (at {})", pose(p)),
            RobotEvent::Ready => "the robot's ready".into(),
            RobotEvent::Accepted { id } => format!("the robot's acceptance of upload {id}"),
            RobotEvent::Rejected { id, reason, by } => {
                let who = match by {
                    RefusedBy::Bridge => "the bridge",
                    RefusedBy::Client => "the robot client",
                };
                format!("the refusal of upload {id} by {who} ({reason})")
            }
            RobotEvent::Started { id } => format!("the robot's start of motion {id}"),
            RobotEvent::Progress { id, t_s, pose: p } => {
                format!("the robot's progress of {id} at {t_s:.2} s ({})", pose(p))
            }
            RobotEvent::Done { id, pose: p } => format!("the robot's end of motion {id} (at {})", pose(p)),
            RobotEvent::Stopped { id, pose: p } => format!("the robot's stop {id} (at {})", pose(p)),
            RobotEvent::Fault { kind, message, .. } => format!("the robot's fault “{kind}: {message}”"),
            RobotEvent::EStop => "the robot's e-stop".into(),
            RobotEvent::EStopReleased => "the robot's e-stop release".into(),
            RobotEvent::Disconnected { cause } => format!("the robot's disconnect ({cause})"),
        },
        Event::Scale(s) => match s {
            ScaleEvent::Connected { device } => format!("the scale's connect ({device})"),
            ScaleEvent::Tared { id, tare_g } => format!("the scale's tare {id} ({tare_g:.1} g)"),
            ScaleEvent::Reading { id, grams, stable, .. } => {
                format!("the scale's reading {id} ({grams:.1} g, {})", if *stable { "stable" } else { "not stable" })
            }
            ScaleEvent::OutOfRange { id, overload } => {
                format!("the scale's {} for {id}", if *overload { "overload" } else { "underload" })
            }
            ScaleEvent::Error { id, message } => format!("the scale's error for {id} ({message})"),
            ScaleEvent::Timeout { id } => format!("the scale's timeout of {id}"),
            ScaleEvent::Disconnected { cause } => format!("the scale's disconnect ({cause})"),
        },
        Event::Shell(ShellEvent::Saved { id }) => format!("the save {id} done"),
        Event::Shell(ShellEvent::SaveFailed { id, message }) => format!("the failed save {id} ({message})"),
        Event::Deadline => "a deadline".into(),
    }
}
