//! The session state machine.
//!
//! One trial goes through these states (the operator may pause between trials, abort
//! at any time, and every device failure leads to [`State::Faulted`]):
//!
//! ```text
//! Idle ─Start→ (tilt check, regenerate) → Preparing ─BottleRefilled→ Taring ─Tared→ Uploading
//!   ─Accepted→ Moving ─Done→ Reading ─Reading→ (validate) → Deciding ─Accept/Reject/…→
//!   (report to learners, Save) → next trial
//! ```
//!
//! Invariants (tested with random event sequences): no `SendTrajectory` / `StartMotion`
//! is emitted while a fault is active or a reading is pending; every event that arrives
//! out of place changes nothing and is returned as [`SessionError::Unexpected`].

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::config::{FlaggedPolicy, SessionConfig};
use super::record::{
    DecidedBy, Decision, DecisionRecord, EpochSnapshot, FaultRecord, Flag, RawReading, SessionTrial, TiltAttempt,
    TrialStatus,
};
use crate::error::ParamError;
use crate::learn::ShapeLearner;
use crate::learn::schedule::{Schedule, ScheduleError, TrialOutcome, TrialPlan};
use crate::pouring::CostTrace;
use crate::task::{Evaluator, TaskError};

/// Events from the operator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum OperatorEvent {
    /// Start (or continue a resumed) session.
    Start,
    /// Hold before the next trial (a running trial finishes).
    Pause,
    /// Continue after a pause.
    Resume,
    /// End the session now (motion is stopped).
    Abort,
    /// Bottle refilled and glass emptied (the answer to `Prompt::PrepareTrial`): the trial
    /// may start.
    BottleRefilled,
    /// Accept the last reading.
    AcceptReading,
    /// Reject the trial's reading: the trial becomes a gap.
    RejectReading,
    /// Read the scale again.
    RetryReading,
    /// Use a value typed by the operator (g).
    EnterReading {
        /// Grams in the glass.
        grams: f64,
    },
    /// Skip the current trial (no learning from it).
    SkipTrial,
    /// Run the current trial again after a fault.
    RetryTrial,
}

/// Events from the robot bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RobotEvent {
    /// The uploaded trajectory passed the bridge's checks.
    Accepted,
    /// The bridge refused the trajectory.
    Rejected {
        /// Its reason.
        reason: String,
    },
    /// The trajectory was executed to the end.
    Done,
    /// A robot fault (servo alarm, limit, tracking error, …).
    Fault {
        /// Device text.
        message: String,
    },
    /// Emergency stop.
    EStop,
    /// Connection lost.
    Disconnected,
}

/// Events from the scale.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ScaleEvent {
    /// Tare/zero done.
    Tared,
    /// A weight.
    Reading {
        /// Grams.
        grams: f64,
        /// Reported stable.
        stable: bool,
    },
    /// The scale answered with an error.
    Error {
        /// Device text.
        message: String,
    },
    /// The driver gave up waiting.
    Timeout,
}

/// Everything that can happen to a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Event {
    /// From the operator.
    Operator(OperatorEvent),
    /// From the robot.
    Robot(RobotEvent),
    /// From the scale.
    Scale(ScaleEvent),
    /// `poll_deadline()` has passed.
    Deadline,
}

/// What the operator is asked or told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Prompt {
    /// Refill the bottle, empty the glass, then confirm (`BottleRefilled`).
    PrepareTrial {
        /// Trial index.
        trial: usize,
    },
    /// Decide about a reading: accept, reject, retry, or enter a value.
    DecideReading {
        /// Trial index.
        trial: usize,
        /// The reading, if there was one.
        grams: Option<f64>,
        /// Why it was flagged (empty: it looks fine).
        flags: Vec<Flag>,
    },
    /// A fault stopped the trial: retry it, skip it, or abort.
    Fault {
        /// Trial index, if a trial was running.
        trial: Option<usize>,
        /// What happened.
        kind: String,
        /// Device text.
        message: String,
    },
    /// No trajectory passed the tilt check; the trial was skipped.
    TiltGivenUp {
        /// Trial index.
        trial: usize,
        /// Attempts made.
        attempts: u32,
    },
    /// The session is paused before the next trial.
    Paused,
}

/// A Cartesian trajectory at fixed x: samples `(t_s, y_m, z_m, phi_rad)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Sample spacing (s).
    pub dt_s: f64,
    /// Samples `(t, y, z, φ)`.
    pub samples: Vec<[f64; 4]>,
}

impl Trajectory {
    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.samples.last().map(|s| s[0]).unwrap_or(0.0)
    }
}

/// What the shell must do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Show or ask the operator something.
    Prompt(Prompt),
    /// Tare the scale (empty glass on it).
    TareScale,
    /// Upload a trajectory to the robot bridge (validated whole before motion).
    SendTrajectory {
        /// Trial index.
        trial: usize,
        /// The trajectory.
        trajectory: Trajectory,
    },
    /// Execute the uploaded trajectory.
    StartMotion {
        /// Trial index.
        trial: usize,
    },
    /// Stop the robot now.
    StopMotion,
    /// Ask the scale for a stable reading.
    RequestReading {
        /// Trial index.
        trial: usize,
    },
    /// The learners were updated at the end of an epoch.
    LearnersUpdated {
        /// Epoch finished.
        epoch: usize,
        /// Its test cost (g).
        test_cost_g: Option<f64>,
    },
    /// Save the session file now (after every trial).
    Save,
    /// The session is over.
    Finished,
}

/// State of the machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    /// Waiting for `Start` (new, resumed or paused session).
    Idle,
    /// Waiting for the operator to prepare the trial.
    Preparing,
    /// Waiting for the tare.
    Taring,
    /// Waiting for the bridge to accept the trajectory.
    Uploading,
    /// The robot is moving.
    Moving,
    /// Waiting for a reading.
    Reading,
    /// Waiting for the operator's decision about a reading.
    Deciding,
    /// A fault is active; no motion until the operator decides.
    Faulted,
    /// Done (all epochs, or aborted).
    Finished,
}

/// Errors of the session.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SessionError {
    /// An event that does not fit the state; nothing changed.
    #[error("event {event} ignored in state {state:?}")]
    Unexpected {
        /// The event, in words.
        event: String,
        /// The state it arrived in.
        state: State,
    },
    /// Invalid configuration.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Learning failed.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// Trajectory generation failed.
    #[error(transparent)]
    Task(#[from] TaskError),
    /// A saved session does not replay to the state it claims.
    #[error("session file is inconsistent: {0}")]
    Inconsistent(String),
}

/// The running session.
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
    deadline: Option<f64>,
    trials: Vec<SessionTrial>,
    interrupted: Vec<SessionTrial>,
    session_faults: Vec<FaultRecord>,
    snapshots: Vec<EpochSnapshot>,
    current: Option<SessionTrial>,
    trajectory: Option<Trajectory>,
    reading_retries: u32,
    now_s: f64,
}

impl Session {
    /// A new session, idle until `Start`.
    pub fn new(cfg: SessionConfig) -> Result<Self, SessionError> {
        cfg.validate()?;
        let schedule = Schedule::new(cfg.schedule.clone(), cfg.seed, 0)?;
        let evaluator = Evaluator::new(&cfg.schedule.task)?;
        Ok(Self {
            cfg,
            schedule,
            evaluator,
            state: State::Idle,
            started: false,
            paused: false,
            aborted: false,
            commands: VecDeque::new(),
            deadline: None,
            trials: Vec::new(),
            interrupted: Vec::new(),
            session_faults: Vec::new(),
            snapshots: Vec::new(),
            current: None,
            trajectory: None,
            reading_retries: 0,
            now_s: 0.0,
        })
    }

    /// Rebuilds a session from its records: the learners are fed the recorded outcomes in
    /// order, which reproduces them bit for bit (planning depends only on the seed and
    /// the outcomes). The in-flight trial of an interrupted session is kept as
    /// `interrupted` and will be run again.
    pub fn restore(
        cfg: SessionConfig,
        trials: Vec<SessionTrial>,
        interrupted: Vec<SessionTrial>,
        session_faults: Vec<FaultRecord>,
    ) -> Result<Self, SessionError> {
        Self::restore_with(cfg, trials, interrupted, session_faults, &mut |_, _| {})
    }

    /// [`Session::restore`], calling `on_trial` with the plan each recorded trial ran
    /// (the replay timeline regenerates trajectories from it).
    pub fn restore_with(
        cfg: SessionConfig,
        trials: Vec<SessionTrial>,
        interrupted: Vec<SessionTrial>,
        session_faults: Vec<FaultRecord>,
        on_trial: &mut dyn FnMut(&TrialPlan, &SessionTrial),
    ) -> Result<Self, SessionError> {
        let mut s = Self::new(cfg)?;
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
            let outcome = s.outcome_of(&t);
            let rep = s.schedule.report(outcome.as_ref())?;
            if let Some((epoch, test)) = rep.epoch_done {
                s.snapshots.push(s.snapshot(epoch, t.index, test));
            }
            s.now_s = s.now_s.max(t.finished_s);
            s.trials.push(t);
        }
        s.interrupted = interrupted;
        s.session_faults = session_faults;
        s.started = !s.trials.is_empty();
        if s.schedule.is_done() {
            s.state = State::Finished;
        }
        Ok(s)
    }

    fn outcome_of(&self, t: &SessionTrial) -> Option<TrialOutcome> {
        let grams = t.accepted_g?;
        let steps = self.cfg.schedule.task.dmp.steps;
        Some(TrialOutcome {
            cost: CostTrace::terminal_only(steps, crate::pouring::robot_cost_g(self.cfg.fill_g, grams)),
            reward: grams,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SessionConfig {
        &self.cfg
    }

    /// Latest session time seen (s).
    pub fn now_s(&self) -> f64 {
        self.now_s
    }

    /// Current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// True once the trial in flight has commanded the arm (upload or later), so that
    /// stopping now leaves something worth recording.
    pub fn in_flight_started(&self) -> bool {
        self.current.as_ref().is_some_and(|c| !c.faults.is_empty() || !c.readings.is_empty())
            || matches!(
                self.state,
                State::Uploading | State::Moving | State::Reading | State::Deciding | State::Faulted
            )
    }

    /// True while a pause is requested.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// The learning schedule (learners, history).
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Completed trials.
    pub fn trials(&self) -> &[SessionTrial] {
        &self.trials
    }

    /// The trial in flight, if any.
    pub fn current(&self) -> Option<&SessionTrial> {
        self.current.as_ref()
    }

    /// Trials that were interrupted (abort, or a kill before they finished).
    pub fn interrupted(&self) -> &[SessionTrial] {
        &self.interrupted
    }

    /// Faults outside any trial.
    pub fn session_faults(&self) -> &[FaultRecord] {
        &self.session_faults
    }

    /// Learner snapshots per epoch.
    pub fn snapshots(&self) -> &[EpochSnapshot] {
        &self.snapshots
    }

    /// The trajectory of the trial in flight.
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.trajectory.as_ref()
    }

    /// Next command for the shell.
    pub fn poll_command(&mut self) -> Option<Command> {
        self.commands.pop_front()
    }

    /// When the shell must call `handle(Event::Deadline, now)` at the latest.
    pub fn poll_deadline(&self) -> Option<f64> {
        self.deadline
    }

    /// Feeds one event at session time `now_s` (seconds, non-decreasing).
    pub fn handle(&mut self, event: Event, now_s: f64) -> Result<(), SessionError> {
        if now_s.is_finite() {
            self.now_s = self.now_s.max(now_s);
        }
        let unexpected =
            |s: &Self, e: &Event| Err(SessionError::Unexpected { event: format!("{e:?}"), state: s.state });
        use Event as E;
        use OperatorEvent as O;
        match (&event, self.state) {
            (_, State::Finished) => unexpected(self, &event),
            (E::Operator(O::Abort), _) => {
                self.abort();
                Ok(())
            }
            (E::Operator(O::Pause), _) => {
                self.paused = true;
                Ok(())
            }
            (E::Operator(O::Resume), _) => {
                self.paused = false;
                if self.state == State::Idle && self.started {
                    self.begin_trial()?;
                }
                Ok(())
            }
            (E::Operator(O::Start), State::Idle) => {
                self.started = true;
                self.paused = false;
                self.begin_trial()
            }
            (E::Robot(RobotEvent::Fault { message }), _) => self.fault("robot fault", message.clone()),
            (E::Robot(RobotEvent::EStop), _) => self.fault("e-stop", "emergency stop".into()),
            (E::Robot(RobotEvent::Disconnected), _) => self.fault("robot disconnected", "connection lost".into()),
            (E::Operator(O::BottleRefilled), State::Preparing) => {
                self.tare();
                Ok(())
            }
            (E::Operator(O::SkipTrial), State::Preparing | State::Faulted | State::Deciding) => {
                self.decide(Decision::Skip, DecidedBy::Operator);
                self.finish_trial(TrialStatus::Skipped, None)
            }
            (E::Scale(ScaleEvent::Tared), State::Taring) => self.upload(),
            (E::Scale(ScaleEvent::Error { message }), State::Taring) => {
                self.fault("scale tare failed", message.clone())
            }
            (E::Scale(ScaleEvent::Timeout), State::Taring) => self.fault("scale tare timeout", "no answer".into()),
            (E::Robot(RobotEvent::Accepted), State::Uploading) => {
                self.start_motion();
                Ok(())
            }
            (E::Robot(RobotEvent::Rejected { reason }), State::Uploading) => {
                self.fault("trajectory refused", reason.clone())
            }
            (E::Robot(RobotEvent::Done), State::Moving) => {
                self.request_reading();
                Ok(())
            }
            (E::Scale(ScaleEvent::Reading { grams, stable }), State::Reading) => {
                self.on_reading(Some(*grams), *stable, None)
            }
            (E::Scale(ScaleEvent::Error { message }), State::Reading) => {
                self.on_reading(None, false, Some(format!("scale error: {message}")))
            }
            (E::Scale(ScaleEvent::Timeout), State::Reading) => {
                self.on_reading(None, false, Some("scale timeout".into()))
            }
            (E::Operator(O::AcceptReading), State::Deciding) => {
                match self.last_reading_value() {
                    Some(g) => {
                        self.decide(Decision::Accept, DecidedBy::Operator);
                        self.finish_trial(TrialStatus::Accepted, Some(g))
                    }
                    // nothing to accept: ask again
                    None => unexpected(self, &event),
                }
            }
            (E::Operator(O::RejectReading), State::Deciding) => {
                self.decide(Decision::Reject, DecidedBy::Operator);
                self.finish_trial(TrialStatus::Rejected, None)
            }
            (E::Operator(O::RetryReading), State::Deciding) => {
                self.decide(Decision::Retry, DecidedBy::Operator);
                self.request_reading();
                Ok(())
            }
            (E::Operator(O::EnterReading { grams }), State::Deciding) if grams.is_finite() && *grams >= 0.0 => {
                self.decide(Decision::Manual { grams: *grams }, DecidedBy::Operator);
                self.finish_trial(TrialStatus::Accepted, Some(*grams))
            }
            (E::Operator(O::RetryTrial), State::Faulted) => {
                self.decide(Decision::RetryTrial, DecidedBy::Operator);
                self.retry_trial()
            }
            (E::Deadline, _) => self.on_deadline(),
            _ => unexpected(self, &event),
        }
    }

    // ---- transitions -------------------------------------------------------------------

    fn begin_trial(&mut self) -> Result<(), SessionError> {
        // a trial given up by the tilt check is recorded and the next one planned, in a
        // loop rather than by recursion (a long session of impossible tilts stays flat)
        while self.plan_next_trial()? {}
        Ok(())
    }

    /// Plans and starts the next trial. Returns `true` when that trial was given up at
    /// once (tilt check) and the caller should plan another.
    fn plan_next_trial(&mut self) -> Result<bool, SessionError> {
        self.deadline = None;
        if self.aborted || self.schedule.is_done() {
            self.finish_session();
            return Ok(false);
        }
        if self.paused {
            self.state = State::Idle;
            self.commands.push_back(Command::Prompt(Prompt::Paused));
            return Ok(false);
        }
        // tilt check: regenerate with fresh noise until the final third tilts enough
        let mut attempts = Vec::new();
        let tilt = self.cfg.tilt.clone();
        let limit = self.cfg.schedule.task.workspace.phi_rad;
        let mut last: Option<TrialPlan> = None;
        let mut chosen: Option<Trajectory> = None;
        for attempt in 0..tilt.max_attempts {
            let Some(plan) = self.schedule.plan_attempt(attempt) else {
                self.finish_session();
                return Ok(false);
            };
            let plan = plan.clone();
            let trajectory = trajectory_of(&mut self.evaluator, &plan, limit)?;
            let phi: Vec<f64> = trajectory.samples.iter().map(|s| s[3]).collect();
            let mean = tilt.tail_mean(&phi);
            let passed = mean >= tilt.min_mean_rad;
            attempts.push(TiltAttempt { attempt, tail_mean_rad: mean, passed });
            last = Some(plan);
            if passed {
                chosen = Some(trajectory);
                break;
            }
        }
        // the schedule's pending plan is the last attempt drawn: the one that passed, or
        // the last one tried when the trial is given up
        let Some(plan_any) = last else {
            self.finish_session();
            return Ok(false);
        };
        self.current = Some(SessionTrial {
            index: plan_any.index,
            epoch: plan_any.epoch,
            stage: Some(plan_any.stage),
            goal: plan_any.goal,
            tilt_attempts: attempts,
            started_s: self.now_s,
            ..SessionTrial::default()
        });
        self.reading_retries = 0;
        match chosen {
            None => {
                let n = tilt.max_attempts;
                self.commands.push_back(Command::Prompt(Prompt::TiltGivenUp { trial: plan_any.index, attempts: n }));
                self.decide(Decision::Skip, DecidedBy::Policy);
                self.complete_trial(TrialStatus::Skipped, None)?;
                Ok(true)
            }
            Some(trajectory) => {
                self.trajectory = Some(trajectory);
                self.prepare();
                Ok(false)
            }
        }
    }

    fn prepare(&mut self) {
        if self.cfg.policy.auto_prepare {
            self.tare();
        } else {
            self.state = State::Preparing;
            self.deadline = None;
            let trial = self.current_index();
            self.commands.push_back(Command::Prompt(Prompt::PrepareTrial { trial }));
        }
    }

    fn tare(&mut self) {
        self.state = State::Taring;
        self.deadline = Some(self.now_s + self.cfg.timeouts.tare_s);
        self.commands.push_back(Command::TareScale);
    }

    fn upload(&mut self) -> Result<(), SessionError> {
        let Some(trajectory) = self.trajectory.clone() else {
            return self.fault("internal", "no trajectory to upload".into());
        };
        self.state = State::Uploading;
        self.deadline = Some(self.now_s + self.cfg.timeouts.upload_s);
        let trial = self.current_index();
        self.commands.push_back(Command::SendTrajectory { trial, trajectory });
        Ok(())
    }

    fn start_motion(&mut self) {
        let duration = self.trajectory.as_ref().map(Trajectory::duration_s).unwrap_or(0.0);
        self.state = State::Moving;
        self.deadline = Some(self.now_s + duration + self.cfg.timeouts.motion_margin_s);
        let trial = self.current_index();
        self.commands.push_back(Command::StartMotion { trial });
    }

    fn request_reading(&mut self) {
        self.state = State::Reading;
        self.deadline = Some(self.now_s + self.cfg.timeouts.reading_s);
        let trial = self.current_index();
        self.commands.push_back(Command::RequestReading { trial });
    }

    fn on_deadline(&mut self) -> Result<(), SessionError> {
        match self.deadline {
            Some(d) if self.now_s >= d => {}
            _ => return Err(SessionError::Unexpected { event: "Deadline (not due)".into(), state: self.state }),
        }
        self.deadline = None;
        match self.state {
            State::Taring => return self.fault("scale tare timeout", "no answer before the deadline".into()),
            State::Uploading => return self.fault("upload timeout", "the bridge did not accept in time".into()),
            State::Moving => return self.fault("motion timeout", "no completion before the deadline".into()),
            State::Reading => return self.on_reading(None, false, Some("reading deadline passed".into())),
            _ => {}
        }
        Ok(())
    }

    fn flags(&self, grams: f64, stable: bool) -> Vec<Flag> {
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

    fn on_reading(&mut self, grams: Option<f64>, stable: bool, error: Option<String>) -> Result<(), SessionError> {
        self.deadline = None;
        let (grams, error) = match grams {
            Some(g) if !g.is_finite() => (None, Some(format!("non-finite reading {g}"))),
            other => (other, error),
        };
        let flags = grams.map(|g| self.flags(g, stable)).unwrap_or_default();
        let at_s = self.now_s;
        let trial = self.current_index();
        if let Some(c) = &mut self.current {
            c.readings.push(RawReading { at_s, grams, stable, error: error.clone(), flags: flags.clone() });
        }
        let good = grams.is_some_and(f64::is_finite) && flags.is_empty();
        let policy = self.cfg.policy.clone();
        if good && policy.auto_accept {
            self.decide(Decision::Accept, DecidedBy::Policy);
            return self.finish_trial(TrialStatus::Accepted, grams);
        }
        if !good {
            match policy.on_flagged {
                FlaggedPolicy::RetryThenReject if self.reading_retries < policy.max_reading_retries => {
                    self.reading_retries += 1;
                    self.decide(Decision::Retry, DecidedBy::Policy);
                    self.request_reading();
                    return Ok(());
                }
                FlaggedPolicy::RetryThenReject | FlaggedPolicy::Reject => {
                    self.decide(Decision::Reject, DecidedBy::Policy);
                    return self.finish_trial(TrialStatus::Rejected, None);
                }
                FlaggedPolicy::Ask => {}
            }
        }
        self.state = State::Deciding;
        self.commands.push_back(Command::Prompt(Prompt::DecideReading { trial, grams, flags }));
        Ok(())
    }

    fn last_reading_value(&self) -> Option<f64> {
        self.current.as_ref()?.readings.last()?.grams.filter(|g| g.is_finite())
    }

    fn decide(&mut self, decision: Decision, by: DecidedBy) {
        let at_s = self.now_s;
        if let Some(c) = &mut self.current {
            c.decisions.push(DecisionRecord { at_s, decision, by });
        }
    }

    fn fault(&mut self, kind: &str, message: String) -> Result<(), SessionError> {
        let moving = matches!(self.state, State::Moving | State::Uploading);
        if moving {
            self.commands.push_back(Command::StopMotion);
        }
        let record = FaultRecord { at_s: self.now_s, kind: kind.to_string(), message: message.clone() };
        let trial = self.current.as_ref().map(|c| c.index);
        match &mut self.current {
            Some(c) => c.faults.push(record),
            None => self.session_faults.push(record),
        }
        self.state = State::Faulted;
        self.deadline = None;
        let retries = self.current.as_ref().map(|c| c.faults.len()).unwrap_or(usize::MAX);
        if self.current.is_some() && retries <= self.cfg.policy.auto_retry_faults as usize {
            self.decide(Decision::RetryTrial, DecidedBy::Policy);
            return self.retry_trial();
        }
        self.commands.push_back(Command::Prompt(Prompt::Fault { trial, kind: kind.to_string(), message }));
        Ok(())
    }

    fn retry_trial(&mut self) -> Result<(), SessionError> {
        if self.current.is_none() {
            // a fault between trials: just continue
            self.state = State::Idle;
            if self.started && !self.paused {
                return self.begin_trial();
            }
            return Ok(());
        }
        self.reading_retries = 0;
        self.prepare();
        Ok(())
    }

    fn finish_trial(&mut self, status: TrialStatus, accepted_g: Option<f64>) -> Result<(), SessionError> {
        if self.current.is_none() {
            // skip with no trial in flight (fault between trials)
            self.state = State::Idle;
            return if self.started && !self.paused { self.begin_trial() } else { Ok(()) };
        }
        self.complete_trial(status, accepted_g)?;
        self.begin_trial()
    }

    /// Records the trial in flight, reports it to the learners and asks for a save.
    fn complete_trial(&mut self, status: TrialStatus, accepted_g: Option<f64>) -> Result<(), SessionError> {
        self.deadline = None;
        let Some(mut rec) = self.current.take() else {
            return Ok(());
        };
        rec.status = status;
        rec.accepted_g = accepted_g;
        rec.cost_g = accepted_g.map(|g| crate::pouring::robot_cost_g(self.cfg.fill_g, g));
        rec.finished_s = self.now_s;
        let outcome = self.outcome_of(&rec);
        // the pending plan must be the one that ran (the attempt that passed the tilt check)
        self.schedule.plan_attempt(rec.executed_attempt());
        let rep = self.schedule.report(outcome.as_ref())?;
        // a learner update that had to be skipped is part of the record
        rec.learner_notes.extend(rep.skipped.iter().map(|e| e.to_string()));
        if let Some((epoch, test)) = rep.epoch_done {
            let snap = self.snapshot(epoch, rec.index, test);
            self.snapshots.push(snap);
            self.commands.push_back(Command::LearnersUpdated { epoch, test_cost_g: test });
        }
        self.trials.push(rec);
        self.trajectory = None;
        self.commands.push_back(Command::Save);
        Ok(())
    }

    fn snapshot(&self, epoch: usize, after_trial: usize, test: Option<f64>) -> EpochSnapshot {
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
        if matches!(self.state, State::Moving | State::Uploading) {
            self.commands.push_back(Command::StopMotion);
        }
        self.aborted = true;
        if let Some(mut c) = self.current.take() {
            c.finished_s = self.now_s;
            c.decisions.push(DecisionRecord { at_s: self.now_s, decision: Decision::Skip, by: DecidedBy::Operator });
            self.interrupted.push(c);
        }
        self.commands.push_back(Command::Save);
        self.finish_session();
    }

    fn finish_session(&mut self) {
        self.state = State::Finished;
        self.deadline = None;
        self.commands.push_back(Command::Finished);
    }

    fn current_index(&self) -> usize {
        self.current.as_ref().map(|c| c.index).unwrap_or(self.trials.len())
    }

    /// A stable 64-bit digest of the learner state (weights, VFA θ, best goal, epoch
    /// test costs and every outcome): equal digests ⇔ bit-identical learners.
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

/// The Cartesian trajectory of `plan`, with φ hard-limited to `phi_limit` (the robot's
/// [0, 7π/9]).
pub fn trajectory_of(
    evaluator: &mut Evaluator,
    plan: &TrialPlan,
    phi_limit: crate::task::Range,
) -> Result<Trajectory, SessionError> {
    evaluator.roll(&plan.shape())?;
    let dt = evaluator.task().dmp.dt_s;
    let tracks = evaluator.tracks();
    let samples = (0..tracks[0].len())
        .map(|i| [i as f64 * dt, tracks[0].position[i], tracks[1].position[i], phi_limit.clamp(tracks[2].position[i])])
        .collect();
    Ok(Trajectory { dt_s: dt, samples })
}

/// FNV-1a, 64 bit, over little-endian bit patterns.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn finish(&self) -> u64 {
        self.0
    }
}
